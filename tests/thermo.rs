//! Equations of state, coexistence and spinodal (MODEL.md sections 3 and 7).

use demix::physics::initial::SplitMix64;
use demix::physics::thermo::Fluid;

fn fluids() -> Vec<Fluid> {
    vec![
        Fluid::new(2, 0.3, 1.0, 0.0, 9.4921875, 0.06),
        Fluid::new(2, 0.45, 0.6, 0.3, 3.2, 0.1),
        Fluid::new(3, 0.2, 1.7, -0.4, 20.0, 0.05),
    ]
}

#[test]
fn entropy_derivatives_by_finite_differences() {
    let mut rng = SplitMix64::new(7);
    for f in fluids() {
        for _ in 0..200 {
            let x = 0.02 + 0.96 * (0.5 + 0.5 * rng.symmetric());
            let t = 0.2 + 1.5 * (0.5 + 0.5 * rng.symmetric());
            let u = f.energy(x, t);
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
