//! CVODE (BDF, analytic Jacobian) against the laws of MODEL.md section 7 and against RK4.

use crate::common::{integrate, scene};
use demix::app::run::Stepper;
use demix::integrate::stability::spectral_radius;
use demix::physics::observe::Observables;
use demix::scene::ValidScene;

/// Integrates with the scene's CVODE settings through `times`, observing at each.
fn cvode(sc: &ValidScene, y: &mut [f64], times: &[f64]) -> Vec<Observables> {
    let model = sc.model();
    let mut st = Stepper::new(sc, &model, y, 0.0).expect("CVODE set up");
    let mut s = model.scratch();
    let mut obs = vec![model.observe(y, &mut s).unwrap()];
    let mut t = 0.0;
    for &t1 in times {
        st.advance(&model, y, t, t1)
            .unwrap_or_else(|e| panic!("CVODE: {e}"));
        t = t1;
        obs.push(model.observe(y, &mut s).unwrap());
    }
    obs
}

fn with_cvode<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["solver.method=cvode", "run.t_end=1e6"];
    v.extend_from_slice(extra);
    v
}

#[test]
fn cvode_conserves_energy_and_mass_without_surface_tension() {
    for linear in [
        "solver.linear=faer",
        "solver.linear=dense",
        "solver.linear=gmres",
    ] {
        let sc = scene(&with_cvode(&[
            linear,
            "lattice.particles_per_side=12",
            "lattice.box=67.5",
        ]));
        let mut y = sc.initial_state();
        let times: Vec<f64> = (1..=20)
            .map(|k| 10f64.powf(1.0 + 0.25 * k as f64))
            .collect();
        let obs = cvode(&sc, &mut y, &times);
        let (first, last) = (obs[0], obs[obs.len() - 1]);
        assert!(last.x_max - last.x_min > 0.5, "{linear}: phase separated");
        let de = (last.energy - first.energy).abs() / first.energy_scale;
        let dm = (last.mass_a - first.mass_a).abs() / first.mass_a;
        eprintln!("{linear}: energy drift {de:e}, mass_a drift {dm:e}");
        // GMRES solves only to its tolerance: energy is then kept to that, not round-off.
        let tol = if linear.ends_with("gmres") {
            1e-9
        } else {
            1e-12
        };
        assert!(de <= tol, "{linear}: energy drift {de:e}");
        assert!(dm <= 1e-12, "{linear}: mass_a drift {dm:e}");
        for w in obs.windows(2) {
            assert!(w[1].entropy >= w[0].entropy, "{linear}: entropy decreased");
        }
    }
}

#[test]
fn cvode_agrees_with_rk4_to_1e_8() {
    for extra in [
        &[][..],
        &["surface_tension=1"],
        &["transport.soret=0.05", "initial.temperature=0.8"],
    ] {
        let mut set = with_cvode(&[
            "solver.rtol=1e-10",
            "solver.atol=1e-13",
            "initial.noise=0.05",
        ]);
        set.extend_from_slice(extra);
        let sc = scene(&set);
        let model = sc.model();
        let y0 = sc.initial_state();
        let t_end = 10_000.0;
        let mut yc = y0.clone();
        cvode(&sc, &mut yc, &[t_end]);
        let mut yr = y0.clone();
        let dt = 0.1 * spectral_radius(&model, &y0, 2000).unwrap().rk4_dt_max;
        integrate(&model, &mut yr, dt, &[t_end]);
        let f = model.fluid();
        let (mut dx, mut dtemp) = (0.0f64, 0.0f64);
        for i in 0..model.particles() {
            dx = dx.max((yc[2 * i] - yr[2 * i]).abs());
            let tc = f.temperature(yc[2 * i], yc[2 * i + 1]);
            let tr = f.temperature(yr[2 * i], yr[2 * i + 1]);
            dtemp = dtemp.max((tc - tr).abs());
        }
        let moved = (0..model.particles())
            .map(|i| (yr[2 * i] - y0[2 * i]).abs())
            .fold(0.0, f64::max);
        eprintln!("{extra:?}: max |dx| {dx:e}, max |dT| {dtemp:e} (x moved by {moved:e})");
        assert!(moved > 1e-3, "the state must change");
        assert!(
            dx < 1e-8 && dtemp < 1e-8,
            "{extra:?}: CVODE and RK4 differ by {dx:e} in x, {dtemp:e} in T"
        );
    }
}

#[test]
fn cvode_equilibrium_on_the_coexistence_curve() {
    let sc = scene(&with_cvode(&["solver.rtol=1e-8", "solver.atol=1e-12"]));
    let model = sc.model();
    let mut y = sc.initial_state();
    let obs = cvode(&sc, &mut y, &[1e3, 1e4, 1e5, 1e6]);
    let last = obs[4];
    assert!(
        last.t_max - last.t_min < 1e-8,
        "T spread {}",
        last.t_max - last.t_min
    );
    assert!(
        last.mu_max - last.mu_min < 1e-8,
        "mu spread {}",
        last.mu_max - last.mu_min
    );
    let (xd, xl) = model.fluid().coexistence(last.t_mean).unwrap();
    let x: Vec<f64> = y.iter().step_by(2).copied().collect();
    let rich: Vec<f64> = x.iter().copied().filter(|&v| v > 0.5).collect();
    let poor: Vec<f64> = x.iter().copied().filter(|&v| v <= 0.5).collect();
    let ml = rich.iter().sum::<f64>() / rich.len() as f64;
    let md = poor.iter().sum::<f64>() / poor.len() as f64;
    let f = model.fluid();
    assert!((f.mu(ml, last.t_mean) - f.mu(md, last.t_mean)).abs() < 1e-8);
    assert!(((ml - md) / (xl - xd) - 1.0).abs() < 1e-2);
    for w in obs.windows(2) {
        assert!(w[1].entropy >= w[0].entropy);
    }
}

#[test]
fn cvode_supercritical_and_surface_tension_equilibria() {
    let sc = scene(&with_cvode(&[
        "initial.temperature=1.1",
        "initial.noise=0.05",
    ]));
    let mut y = sc.initial_state();
    let obs = cvode(&sc, &mut y, &[1e6]);
    assert!(obs[1].x_max - obs[1].x_min < 1e-3 * (obs[0].x_max - obs[0].x_min));
    assert!(obs[1].t_max - obs[1].t_min < 1e-8);

    let sc = scene(&with_cvode(&[
        "initial.temperature=0.7",
        "surface_tension=1",
        "solver.rtol=1e-8",
        "solver.atol=1e-12",
    ]));
    let model = sc.model();
    let f = *model.fluid();
    let lat = *model.lattice();
    let mut y = sc.initial_state();
    for i in 0..lat.len() {
        let x = if lat.coords(i)[1] < 8 { 0.8 } else { 0.2 };
        y[2 * i] = x;
        y[2 * i + 1] = f.energy(x, 0.7);
    }
    let obs = cvode(&sc, &mut y, &[1e4, 1e5, 1e6]);
    let last = obs[3];
    assert!(
        last.mu_total_max - last.mu_total_min < 1e-8,
        "mu + mu_hat spread {}",
        last.mu_total_max - last.mu_total_min
    );
    assert!(last.t_max - last.t_min < 1e-8);
    assert!(last.mu_max - last.mu_min > 1e-3);
}

#[test]
fn unphysical_start_of_a_cvode_step_is_retried_not_reported() {
    // A deep quench with a big first step: CVODE's trial states leave (0, 1), which the RHS
    // reports as recoverable; CVODE shrinks the step and finishes.
    let sc = scene(&with_cvode(&[
        "initial.temperature=0.35",
        "initial.noise=0.3",
        "solver.initial_step=1e4",
    ]));
    let mut y = sc.initial_state();
    let obs = cvode(&sc, &mut y, &[1e5]);
    assert!(obs[1].x_min > 0.0 && obs[1].x_max < 1.0 && obs[1].t_min > 0.0);
}
