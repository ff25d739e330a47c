//! Equations of state of one fluid particle (MODEL.md section 3), the coexistence curve and
//! the spinodal (section 7).
//!
//! Units are the paper's molecular units: `k_B = 1`, `m0 = 1`, `T_c = 1`.

/// The van der Waals binary fluid of one particle holding `n_mol` molecules.
///
/// The fields are read through accessors: `a` must equal `1 / (alpha n0)` (MODEL.md
/// section 1), which [`Fluid::new`] establishes and nothing can change afterwards.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fluid {
    dim: usize,
    n0: f64,
    alpha: f64,
    delta: f64,
    a: f64,
    n_mol: f64,
    lambda_c: f64,
}

impl Fluid {
    /// The fluid of MODEL.md section 1 in `dim` dimensions, with reduced density `n0` in
    /// (0, 1), `alpha` in (0, 2), `delta` in (-1, 1), `n_mol = N0` molecules per particle
    /// and thermal wavelength `lambda_c`; the attraction is `a = 1/(alpha n0)`.
    pub fn new(dim: usize, n0: f64, alpha: f64, delta: f64, n_mol: f64, lambda_c: f64) -> Self {
        Fluid {
            dim,
            n0,
            alpha,
            delta,
            a: 1.0 / (alpha * n0),
            n_mol,
            lambda_c,
        }
    }

    /// Space dimension `D`.
    #[inline]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Reduced number density `n0 = n0* b`, in (0, 1).
    #[inline]
    pub fn n0(&self) -> f64 {
        self.n0
    }

    /// `alpha = 1 - a_AB / a`, in (0, 2).
    #[inline]
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// `delta = (a_BB - a_AA) / (a_AA + a_BB)`, in (-1, 1).
    #[inline]
    pub fn delta(&self) -> f64 {
        self.delta
    }

    /// Attraction `a = 1 / (alpha n0)`, so that `T_c = alpha a n0 = 1`.
    #[inline]
    pub fn a(&self) -> f64 {
        self.a
    }

    /// Molecules per fluid particle `N0` (also its mass `m`, since `m0 = 1`).
    #[inline]
    pub fn n_mol(&self) -> f64 {
        self.n_mol
    }

    /// Thermal wavelength at `T = 1`; shifts the entropy by a constant only.
    #[inline]
    pub fn lambda_c(&self) -> f64 {
        self.lambda_c
    }

    /// `g(x) = 2 alpha x^2 - 2 (alpha + delta) x + 1 + delta`.
    #[inline]
    pub fn g(&self, x: f64) -> f64 {
        2.0 * self.alpha * x * x - 2.0 * (self.alpha + self.delta) * x + 1.0 + self.delta
    }

    /// Temperature `T(x, U) = (2/D) (U/N0 + n0 a g(x))`.
    #[inline]
    pub fn temperature(&self, x: f64, u: f64) -> f64 {
        (2.0 / self.dim as f64) * (u / self.n_mol + self.n0 * self.a * self.g(x))
    }

    /// `(dT/dx)_U = (2/D) n0 a g'(x)`, `g'(x) = 4 alpha x - 2 (alpha + delta)`.
    #[inline]
    pub fn dt_dx(&self, x: f64) -> f64 {
        (2.0 / self.dim as f64)
            * self.n0
            * self.a
            * (4.0 * self.alpha * x - 2.0 * (self.alpha + self.delta))
    }

    /// `(dT/dU)_x = 2 / (D N0)`, the same for every state.
    #[inline]
    pub fn dt_du(&self) -> f64 {
        2.0 / (self.dim as f64 * self.n_mol)
    }

    /// Internal energy `U(x, T) = N0 ((D/2) T - n0 a g(x))`.
    #[inline]
    pub fn energy(&self, x: f64, t: f64) -> f64 {
        self.n_mol * (0.5 * self.dim as f64 * t - self.n0 * self.a * self.g(x))
    }

    /// `eps(x) = n0 a (alpha + delta - 2 alpha x)`, the "epsilon-bar" `(e_A - e_B)/m0`.
    #[inline]
    pub fn eps(&self, x: f64) -> f64 {
        self.n0 * self.a * (self.alpha + self.delta - 2.0 * self.alpha * x)
    }

    /// `d eps / d x = -2 alpha n0 a`, the same for every state.
    #[inline]
    pub fn deps_dx(&self) -> f64 {
        -2.0 * self.alpha * self.n0 * self.a
    }

    /// Chemical potential per unit mass `mu(x, T) = -T ln((1-x)/x) + 2 eps(x)`.
    #[inline]
    pub fn mu(&self, x: f64, t: f64) -> f64 {
        self.mu_with_log(x, t, ((1.0 - x) / x).ln())
    }

    /// [`Fluid::mu`] given its logarithm `ln_ratio = ln((1-x)/x)` (the same bits when it
    /// is that value): for callers that take the logarithms of many particles apart from
    /// the rest, which then vectorises.
    #[inline(always)]
    pub fn mu_with_log(&self, x: f64, t: f64, ln_ratio: f64) -> f64 {
        -t * ln_ratio + 2.0 * self.eps(x)
    }

    /// `(d mu / d x)_T = T / (x (1-x)) - 4 alpha n0 a`.
    #[inline]
    pub fn dmu_dx(&self, x: f64, t: f64) -> f64 {
        t / (x * (1.0 - x)) - 4.0 * self.alpha * self.n0 * self.a
    }

    /// Entropy of one particle `S(x, U)`, with `Lambda = lambda_c T^(-1/2)`.
    pub fn entropy(&self, x: f64, u: f64) -> f64 {
        let t = self.temperature(x, u);
        self.entropy_xt(x, t)
    }

    /// Entropy of one particle at `(x, T)`.
    pub fn entropy_xt(&self, x: f64, t: f64) -> f64 {
        let d = self.dim as f64;
        // ln(n0 Lambda^D / (1 - n0)) with Lambda^D = lambda_c^D T^(-D/2).
        let ln_arg = (self.n0 / (1.0 - self.n0)).ln() + d * self.lambda_c.ln() - 0.5 * d * t.ln();
        self.n_mol * (0.5 * (d + 2.0) - ln_arg) - self.n_mol * mixing(x)
    }

    /// Critical temperature `T_c = alpha a n0` (equal to 1 by the choice of `a`).
    pub fn critical_temperature(&self) -> f64 {
        self.alpha * self.a * self.n0
    }

    /// Spinodal mass fractions at temperature `t`: the roots of `(d mu/d x)_T = 0`,
    /// `T = 4 alpha a n0 x (1 - x)`. `None` above the critical temperature.
    pub fn spinodal(&self, t: f64) -> Option<(f64, f64)> {
        let tc = self.critical_temperature();
        if !(t > 0.0 && t < tc) {
            return None;
        }
        let r = (1.0 - t / tc).sqrt();
        Some((0.5 * (1.0 - r), 0.5 * (1.0 + r)))
    }

    /// Coexisting mass fractions `(x_d, x_l)` at temperature `t`, `x_d < 1/2 < x_l`.
    ///
    /// The free energy per particle minus a linear function of `x` is symmetric about
    /// `x = 1/2` for every `alpha` and `delta` (its non-linear part is
    /// `T [x ln x + (1-x) ln(1-x)] + 2 x^2` once `a = 1/(alpha n0)`), so the common tangent
    /// touches at `x_d = 1 - x_l`, and `x_l` is the root in (1/2, 1) of
    /// `mu(x, T) = mu(1 - x, T)`, found by bisection to round-off. `None` at or above `T_c`.
    pub fn coexistence(&self, t: f64) -> Option<(f64, f64)> {
        if !(t > 0.0 && t < self.critical_temperature()) {
            return None;
        }
        let phi = |x: f64| self.mu(x, t) - self.mu(1.0 - x, t);
        // phi < 0 just above 1/2 (inside the spinodal), phi -> +inf as x -> 1.
        let (_, spin_hi) = self.spinodal(t)?;
        let mut lo = 0.5 * (0.5 + spin_hi);
        let mut hi = 1.0;
        if phi(lo) >= 0.0 {
            lo = 0.5;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            let p = phi(mid);
            if p.is_nan() || p > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let xl = 0.5 * (lo + hi);
        Some((1.0 - xl, xl))
    }
}

/// The ideal mixing term `x ln x + (1-x) ln(1-x)`.
#[inline]
pub fn mixing(x: f64) -> f64 {
    x * x.ln() + (1.0 - x) * (1.0 - x).ln()
}

#[cfg(test)]
mod tests {
    //! Equations of state, coexistence and spinodal (MODEL.md sections 3 and 7).

    use super::Fluid;
    use crate::physics::initial::SplitMix64;

    fn fluids() -> Vec<Fluid> {
        vec![
            Fluid::new(2, 0.3, 1.0, 0.0, 9.4921875, 0.06),
            Fluid::new(2, 0.45, 0.6, 0.3, 3.2, 0.1),
            Fluid::new(3, 0.2, 1.7, -0.4, 20.0, 0.05),
        ]
    }

    /// `count` random states `(fluid, x, T, U)` per fluid, `x` in (0.02, 0.98) and `T` in
    /// (0.2, 1.7).
    fn states(seed: u64, count: usize) -> Vec<(Fluid, f64, f64, f64)> {
        let mut rng = SplitMix64::new(seed);
        let mut out = Vec::new();
        for f in fluids() {
            for _ in 0..count {
                let x = 0.02 + 0.96 * (0.5 + 0.5 * rng.symmetric());
                let t = 0.2 + 1.5 * (0.5 + 0.5 * rng.symmetric());
                out.push((f, x, t, f.energy(x, t)));
            }
        }
        out
    }

    #[test]
    fn entropy_derivatives_by_finite_differences() {
        for (f, x, t, u) in states(7, 200) {
            assert!((f.temperature(x, u) - t).abs() < 1e-12 * t.max(1.0));
            let hu = 1e-5 * f.n_mol();
            let ds_du = (f.entropy(x, u + hu) - f.entropy(x, u - hu)) / (2.0 * hu);
            assert!(
                (ds_du - 1.0 / t).abs() < 1e-6 / t,
                "dS/dU = {ds_du}, 1/T = {}",
                1.0 / t
            );
            let hx = 1e-6;
            let ds_dx = (f.entropy(x + hx, u) - f.entropy(x - hx, u)) / (2.0 * hx);
            let want = -f.n_mol() * f.mu(x, t) / t;
            assert!(
                (ds_dx - want).abs() < 1e-5 * (1.0 + want.abs()),
                "dS/dx = {ds_dx}, -m mu/T = {want} at x {x}, T {t}"
            );
        }
    }

    #[test]
    fn critical_temperature_is_one() {
        for f in fluids() {
            assert!((f.critical_temperature() - 1.0).abs() < 1e-14);
            assert!(f.coexistence(1.0).is_none());
            assert!(f.coexistence(1.2).is_none());
            let (lo, hi) = f.coexistence(0.9999).unwrap();
            assert!(hi - lo < 0.04 && lo < 0.5 && hi > 0.5);
        }
    }

    #[test]
    fn coexistence_solves_equal_mu_and_the_closed_form() {
        for f in fluids() {
            for k in 0..60 {
                let t = 0.3 + 0.69 * k as f64 / 59.0;
                let (xd, xl) = f.coexistence(t).unwrap();
                // Equal chemical potentials at the two mass fractions.
                let (md, ml) = (f.mu(xd, t), f.mu(xl, t));
                assert!(
                    (md - ml).abs() < 1e-10,
                    "T {t}: mu(x_d) {md} != mu(x_l) {ml}"
                );
                // MODEL.md section 7: T = 2 (2x - 1) / ln(x / (1 - x)), for every alpha, delta.
                for x in [xd, xl] {
                    let tt = 2.0 * (2.0 * x - 1.0) / (x / (1.0 - x)).ln();
                    assert!(
                        (tt - t).abs() < 1e-10,
                        "T {t}: closed form gives {tt} at x {x}"
                    );
                }
                // The coexisting mu is 2 n0 a delta.
                let mu_c = 2.0 * f.n0() * f.a() * f.delta();
                assert!((ml - mu_c).abs() < 1e-9, "coexisting mu {ml}, want {mu_c}");
                // Common tangent: equal "grand potential" s - x ds/dx per molecule as well.
                let s = |x: f64| f.entropy_xt(x, t) / f.n_mol() + f.mu(x, t) * x / t;
                let u = |x: f64| f.energy(x, t) / f.n_mol() / t;
                assert!(
                    ((s(xl) - u(xl)) - (s(xd) - u(xd))).abs() < 1e-9,
                    "no common tangent at T {t}"
                );
            }
        }
    }

    #[test]
    fn spinodal_is_where_dmu_dx_vanishes() {
        for f in fluids() {
            for t in [0.35, 0.6, 0.95] {
                let (lo, hi) = f.spinodal(t).unwrap();
                for x in [lo, hi] {
                    assert!((4.0 * x * (1.0 - x) - t).abs() < 1e-12);
                    assert!(f.dmu_dx(x, t).abs() < 1e-9);
                }
                let (cl, ch) = f.coexistence(t).unwrap();
                assert!(
                    cl < lo && ch > hi,
                    "spinodal lies inside the coexistence curve"
                );
            }
            assert!(f.spinodal(1.0).is_none());
        }
    }

    /// `dT/dx`, `dT/dU` and `d eps/dx`, which the Jacobian and the DAE read, against central
    /// differences of `T(x, U)` and `eps(x)`.
    #[test]
    fn temperature_derivatives_by_finite_differences() {
        for (f, x, _, u) in states(11, 100) {
            let (hx, hu) = (1e-6, 1e-5 * f.n_mol());
            let t_x = (f.temperature(x + hx, u) - f.temperature(x - hx, u)) / (2.0 * hx);
            let t_u = (f.temperature(x, u + hu) - f.temperature(x, u - hu)) / (2.0 * hu);
            let e_x = (f.eps(x + hx) - f.eps(x - hx)) / (2.0 * hx);
            assert!(
                (t_x - f.dt_dx(x)).abs() < 1e-6 * (1.0 + t_x.abs()),
                "dT/dx at {x}"
            );
            assert!((t_u - f.dt_du()).abs() < 1e-6 * t_u.abs(), "dT/dU at {x}");
            assert!(
                (e_x - f.deps_dx()).abs() < 1e-6 * (1.0 + e_x.abs()),
                "deps/dx"
            );
        }
    }
}
