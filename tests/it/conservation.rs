//! Conservation laws of the RK4 integration (MODEL.md sections 5 and 7).

use crate::common::{integrate, linspace, scene};
use demix::integrate::stability::spectral_radius;
use demix::physics::model::Model;

fn dt_max(model: &Model, y: &[f64]) -> f64 {
    spectral_radius(model, y, 2000).unwrap().rk4_dt_max
}

#[test]
fn energy_and_mass_conserved_without_surface_tension() {
    // A quench that phase separates during the run: the state changes by O(1).
    let sc = scene(&["lattice.particles_per_side=24", "lattice.box=135"]);
    let model = sc.model();
    let mut y = sc.initial_state();
    let dt = 0.8 * dt_max(&model, &y);
    let obs = integrate(&model, &mut y, dt, &linspace(30_000.0, 30));
    let (first, last) = (obs[0], obs[obs.len() - 1]);
    assert!(last.x_max - last.x_min > 0.5, "the run must phase separate");
    let de = (last.energy - first.energy).abs() / first.energy_scale;
    let dm = (last.mass_a - first.mass_a).abs() / first.mass_a;
    eprintln!("q = 0: energy drift {de:e}, mass_a drift {dm:e}");
    assert!(de <= 1e-12, "energy drift {de:e}");
    assert!(dm <= 1e-12, "mass_a drift {dm:e}");
    for w in obs.windows(2) {
        assert!(
            w[1].entropy >= w[0].entropy,
            "entropy decreased: {} -> {}",
            w[0].entropy,
            w[1].entropy
        );
        assert!(w[1].entropy_production >= 0.0);
    }
    // MODEL.md section 7: separation at fixed U raises the mean temperature by
    // (2/D) 2 alpha n0 a Var(x_i).
    let x: Vec<f64> = y.iter().step_by(2).copied().collect();
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let x0: Vec<f64> = sc.initial_state().iter().step_by(2).copied().collect();
    let var = |v: &[f64]| v.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / v.len() as f64;
    let f = model.fluid();
    let rise = (2.0 / 2.0) * 2.0 * f.alpha() * f.n0() * f.a() * (var(&x) - var(&x0));
    assert!(
        (last.t_mean - first.t_mean - rise).abs() < 1e-10,
        "T rise {} against (2/D) 2 alpha n0 a dVar = {rise}",
        last.t_mean - first.t_mean
    );
}

#[test]
fn energy_drift_with_surface_tension_shrinks_like_dt4() {
    // A strongly perturbed start gives fast, large changes, so the RK4 error in the
    // (quadratic) surface energy is well above round-off.
    let sc = scene(&[
        "surface_tension=2",
        "initial.noise=0.4",
        "initial.temperature=0.8",
    ]);
    let model = sc.model();
    let y0 = sc.initial_state();
    let dt0 = 0.8 * dt_max(&model, &y0);
    let mut drifts = Vec::new();
    for k in 0..3 {
        let mut y = y0.clone();
        let dt = dt0 / f64::from(1 << k);
        let obs = integrate(&model, &mut y, dt, &[200.0]);
        drifts.push((obs[1].energy - obs[0].energy).abs() / obs[0].energy_scale);
    }
    eprintln!("energy drift at dt, dt/2, dt/4: {drifts:?}");
    assert!(
        drifts[2] > 1e-13,
        "drift {:e} must be above round-off",
        drifts[2]
    );
    for w in drifts.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (10.0..24.0).contains(&ratio),
            "halving dt divided the drift by {ratio}, want about 16 (drifts {drifts:?})"
        );
    }
}

#[test]
fn entropy_never_decreases_with_surface_tension_and_soret() {
    // S0 at 90 % of its bound sqrt(4 D0 kappa / T).
    let s0 = 0.9 * (4.0 * 0.01 * 0.45 / 0.7f64).sqrt();
    let set = format!("transport.soret={s0}");
    let sc = scene(&[
        "surface_tension=1",
        &set,
        "initial.temperature=0.7",
        "initial.noise=0.1",
    ]);
    let model = sc.model();
    assert!(model.terms().soret && model.terms().surface_tension);
    let mut y = sc.initial_state();
    let dt = 0.5 * dt_max(&model, &y);
    let obs = integrate(&model, &mut y, dt, &linspace(20_000.0, 40));
    for w in obs.windows(2) {
        assert!(w[1].entropy >= w[0].entropy);
        assert!(w[1].entropy_production >= 0.0);
    }
    let dm = (obs[40].mass_a - obs[0].mass_a).abs() / obs[0].mass_a;
    assert!(dm <= 1e-12, "mass_a drift {dm:e}");
    assert!(obs[40].entropy > obs[0].entropy);
}

#[test]
fn entropy_production_matches_the_rate_of_entropy_change() {
    // dS/dt reported from the pair sum equals the time derivative of sum_i S_i.
    let sc = scene(&["surface_tension=1", "initial.noise=0.3"]);
    let model = sc.model();
    let y0 = sc.initial_state();
    let mut s = model.scratch();
    let o = model.observe(&y0, &mut s).unwrap();
    let h = 0.01;
    let (mut yp, mut ym) = (y0.clone(), y0.clone());
    let dt = 0.5 * dt_max(&model, &y0);
    let _ = dt;
    let mut rk = demix::integrate::rk4::Rk4::new(&model, h);
    rk.step(&model, &mut yp, h).unwrap();
    rk.step(&model, &mut ym, -h).unwrap();
    let sp = model.observe(&yp, &mut s).unwrap().entropy;
    let sm = model.observe(&ym, &mut s).unwrap().entropy;
    let rate = (sp - sm) / (2.0 * h);
    assert!(
        (rate - o.entropy_production).abs() < 1e-6 * o.entropy_production,
        "dS/dt by differences {rate}, pair sum {}",
        o.entropy_production
    );
}

/// The right-hand side refuses an unphysical state naming the lowest-index offender with
/// its own mass fraction and temperature (what a failed run reports), past one parallel
/// chunk and with a second offender further on.
#[test]
fn an_unphysical_state_is_named_by_its_first_particle() {
    let sc = scene(&["lattice.particles_per_side=24", "lattice.box=135"]);
    let model = sc.model();
    let mut y = sc.initial_state();
    let (i, j) = (530, 560);
    y[2 * i + 1] = -1e6;
    y[2 * j] = 1.25;
    let mut dy = vec![0.0; model.len()];
    let e = model.rhs(&y, &mut dy, &mut model.scratch()).unwrap_err();
    assert_eq!(e.particle, i);
    assert_eq!(e.x, y[2 * i]);
    let t = model.fluid().temperature(y[2 * i], -1e6);
    assert!(t < 0.0, "{t}");
    assert_eq!(e.temperature, t);
}
