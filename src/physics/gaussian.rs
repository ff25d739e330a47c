//! The Gaussian theory of equilibrium fluctuations (MODEL.md section 9 at small `k_B`).
//!
//! About a uniform state `(x, T)` the law `exp(S / k_B)` at fixed totals is, to second
//! order, Gaussian in each lattice mode `k != 0` of `(x, U)`, with precision
//!
//! ```text
//! P(k) = (-H + diag(N0^2 (-c) phi(k) / T, 0)) / k_B,    phi(k) = sum_r F(r) (1 - cos k.r)
//! ```
//!
//! `H` the Hessian of one particle's `S(x, U)`, `c < 0` the surface-tension constant of
//! MODEL.md section 4 (the energy that `E_st` takes from the `U`'s costs `E_st / T` of
//! entropy). So `S(k) = <|x(k)|^2>` is `k_B [P(k)^-1]_xx`: flat in `k` without surface
//! tension, rising towards small `k` with it; the per-particle variances of `x` and `T`
//! within one state are the means over the `N - 1` modes.

use crate::physics::lattice::{Lattice, OffsetWeights};
use crate::physics::thermo::Fluid;
use std::f64::consts::PI;

/// The Gaussian theory of a lattice about one uniform state.
#[derive(Clone, Debug)]
pub struct Gaussian {
    lattice: Lattice,
    weights: OffsetWeights,
    fluid: Fluid,
    /// `N0 mu_hat`'s coefficient: `N0^2 (-c)` (0 without surface tension).
    surface: f64,
    x: f64,
    t: f64,
    k_b: f64,
}

impl Gaussian {
    /// The theory of `lattice` (its kernel's `weights`) for `fluid` about `(x, t)` at
    /// `k_b`, with `mu_hat`'s coefficient `mu_hat_coef` (`-N0 c`; 0 without surface
    /// tension).
    pub fn new(
        lattice: Lattice,
        weights: OffsetWeights,
        fluid: Fluid,
        mu_hat_coef: f64,
        x: f64,
        t: f64,
        k_b: f64,
    ) -> Self {
        Gaussian {
            surface: fluid.n_mol() * mu_hat_coef,
            lattice,
            weights,
            fluid,
            x,
            t,
            k_b,
        }
    }

    /// `(dT/dx, dT/dU)`.
    fn t_grad(&self) -> [f64; 2] {
        [self.fluid.dt_dx(self.x), self.fluid.dt_du()]
    }

    /// `phi(k) = sum_r F(r) (1 - cos k.r)` of the wavevector with integer indices `m`.
    pub fn phi(&self, m: [i64; 3]) -> f64 {
        let n = self.lattice.n as f64;
        (self.weights.offsets().iter().zip(self.weights.f()))
            .map(|(o, f)| {
                let arg = 2.0 * PI * (m[0] * o[0] + m[1] * o[1] + m[2] * o[2]) as f64 / n;
                f * (1.0 - arg.cos())
            })
            .sum()
    }

    /// The covariance of mode `m`'s `(x, U)` amplitudes (2x2).
    pub fn covariance(&self, m: [i64; 3]) -> [[f64; 2]; 2] {
        let (x, t, f) = (self.x, self.t, &self.fluid);
        let mass = f.n_mol();
        let [tx, tu] = self.t_grad();
        // dS/dx = -m mu / T and dS/dU = 1 / T, differentiated at fixed U and x.
        let sxx = -mass * (f.dmu_dx(x, t) / t - 2.0 * f.eps(x) * tx / (t * t));
        let sxu = -tx / (t * t);
        let suu = -tu / (t * t);
        let p = [[-sxx + self.surface * self.phi(m) / t, -sxu], [-sxu, -suu]];
        let det = p[0][0] * p[1][1] - p[0][1] * p[1][0];
        let kb = self.k_b;
        [
            [kb * p[1][1] / det, -kb * p[0][1] / det],
            [-kb * p[1][0] / det, kb * p[0][0] / det],
        ]
    }

    /// Every lattice wavevector `m != 0`, each coordinate in `0..n`.
    pub fn modes(&self) -> Vec<[i64; 3]> {
        let n = self.lattice.n as i64;
        let z = if self.lattice.dim == 3 { n } else { 1 };
        let mut v = Vec::new();
        for c in 0..z {
            for b in 0..n {
                for a in 0..n {
                    if (a, b, c) != (0, 0, 0) {
                        v.push([a, b, c]);
                    }
                }
            }
        }
        v
    }

    /// The per-particle variances of `x` and `T` within one state.
    pub fn variances(&self) -> (f64, f64) {
        let [tx, tu] = self.t_grad();
        let modes = self.modes();
        let n = (modes.len() + 1) as f64;
        let (mut vx, mut vt) = (0.0, 0.0);
        for m in modes {
            let c = self.covariance(m);
            vx += c[0][0];
            vt += tx * tx * c[0][0] + 2.0 * tx * tu * c[0][1] + tu * tu * c[1][1];
        }
        (vx / n, vt / n)
    }

    /// `S` averaged over each shell `s = round(|m|)` (the minimal alias of `m`, as
    /// [`crate::physics::structure`] bins it): `(k_s, S)` by shell.
    pub fn shells(&self) -> Vec<(f64, f64)> {
        let n = self.lattice.n as i64;
        let dk = 2.0 * PI / self.lattice.side;
        let mut sums: std::collections::BTreeMap<usize, (f64, usize)> = Default::default();
        for m in self.modes() {
            let alias = |c: i64| c.min(n - c);
            let m2: i64 = (m.iter().take(self.lattice.dim))
                .map(|&c| alias(c) * alias(c))
                .sum();
            let shell = (m2 as f64).sqrt().round() as usize;
            let e = sums.entry(shell).or_default();
            e.0 += self.covariance(m)[0][0];
            e.1 += 1;
        }
        sums.into_iter()
            .map(|(s, (v, c))| (s as f64 * dk, v / c as f64))
            .collect()
    }
}
