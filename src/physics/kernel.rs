//! The Lucy kernel of MODEL.md section 2.
//!
//! `W(r) = C_D (1 + 3 r/h) (1 - r/h)^3` for `r < h`, zero beyond, normalised to one in
//! `D` dimensions, and the positive function `F` defined by `W'(r) = -r F(r)`:
//! `F(r) = 12 C_D / h^2 (1 - r/h)^2`.

use std::f64::consts::PI;

/// The Lucy kernel of range `h` in `dim` (2 or 3) dimensions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lucy {
    dim: usize,
    h: f64,
    /// The normalisation `C_D`: `5/(pi h^2)` in 2D, `105/(16 pi h^3)` in 3D.
    c: f64,
}

impl Lucy {
    /// A kernel of range `h > 0` in `dim` dimensions (2 or 3; a validated scene ensures it).
    pub fn new(dim: usize, h: f64) -> Self {
        let c = match dim {
            2 => 5.0 / (PI * h * h),
            3 => 105.0 / (16.0 * PI * h * h * h),
            _ => panic!("Lucy kernel: dim must be 2 or 3, got {dim}"),
        };
        Lucy { dim, h, c }
    }

    /// The range `h`: `W` and `F` vanish for `r >= h`.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// The space dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// `W(r)`, in 1/length^D.
    pub fn w(&self, r: f64) -> f64 {
        if r >= self.h {
            return 0.0;
        }
        let u = r / self.h;
        let v = 1.0 - u;
        self.c * (1.0 + 3.0 * u) * v * v * v
    }

    /// `F(r) = -W'(r) / r`, in 1/length^(D+2); finite at `r = 0`.
    pub fn f(&self, r: f64) -> f64 {
        if r >= self.h {
            return 0.0;
        }
        let v = 1.0 - r / self.h;
        12.0 * self.c / (self.h * self.h) * v * v
    }

    /// The exact integral of `F` over space: `10/h^2` in 2D, `10.5/h^2` in 3D.
    ///
    /// MODEL.md section 4 scales the surface-tension constants by it.
    pub fn integral_f(&self) -> f64 {
        // 2D: 12 C_2/h^2 * 2 pi h^2 * int_0^1 u (1-u)^2 du = 12 C_2 * 2 pi / 12.
        // 3D: 12 C_3/h^2 * 4 pi h^3 * int_0^1 u^2 (1-u)^2 du = 12 C_3 * 4 pi h / 30.
        match self.dim {
            2 => 12.0 * self.c * 2.0 * PI / 12.0,
            _ => 12.0 * self.c * 4.0 * PI * self.h / 30.0,
        }
    }
}

#[cfg(test)]
mod tests {
    //! The Lucy kernel (MODEL.md section 2): normalisation, `F = -W'/r`, the integral of `F`.

    use super::Lucy;
    use std::f64::consts::PI;

    /// Composite Simpson rule on [0, h] with 2000 intervals.
    fn simpson(h: f64, f: impl Fn(f64) -> f64) -> f64 {
        let n = 2000;
        let dx = h / n as f64;
        let mut s = f(0.0) + f(h);
        for k in 1..n {
            s += if k % 2 == 1 { 4.0 } else { 2.0 } * f(k as f64 * dx);
        }
        s * dx / 3.0
    }

    #[test]
    fn w_integrates_to_one_in_2d_and_3d() {
        for h in [0.7, 3.0, 14.0625] {
            let k2 = Lucy::new(2, h);
            let i2 = simpson(h, |r| k2.w(r) * 2.0 * PI * r);
            assert!((i2 - 1.0).abs() < 1e-10, "2D integral of W = {i2}");
            let k3 = Lucy::new(3, h);
            let i3 = simpson(h, |r| k3.w(r) * 4.0 * PI * r * r);
            assert!((i3 - 1.0).abs() < 1e-10, "3D integral of W = {i3}");
        }
    }

    #[test]
    fn f_is_minus_w_prime_over_r() {
        for dim in [2, 3] {
            let k = Lucy::new(dim, 2.0);
            for r in [0.05, 0.3, 0.9, 1.5, 1.99] {
                let e = 1e-6;
                let wp = (k.w(r + e) - k.w(r - e)) / (2.0 * e);
                let f = -wp / r;
                assert!(
                    (k.f(r) - f).abs() < 1e-7 * k.f(0.0),
                    "dim {dim}, r {r}: F = {}, -W'/r = {f}",
                    k.f(r)
                );
            }
            assert_eq!(k.w(2.0), 0.0);
            assert_eq!(k.f(2.5), 0.0);
        }
    }

    #[test]
    fn integral_of_f_matches_quadrature() {
        let h = 5.0;
        let k2 = Lucy::new(2, h);
        let q2 = simpson(h, |r| k2.f(r) * 2.0 * PI * r);
        assert!((k2.integral_f() - q2).abs() < 1e-10 * q2);
        assert!((k2.integral_f() - 10.0 / (h * h)).abs() < 1e-14);
        let k3 = Lucy::new(3, h);
        let q3 = simpson(h, |r| k3.f(r) * 4.0 * PI * r * r);
        assert!((k3.integral_f() - q3).abs() < 1e-10 * q3);
    }
}
