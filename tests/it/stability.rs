//! The RK4 stability estimate `rk4_dt_max` against what RK4 actually does.

use crate::common::scene;
use demix::integrate::rk4::Rk4;
use demix::integrate::stability::spectral_radius;
use demix::physics::model::Model;

/// Runs RK4 at `dt` for `t_end`; true if it stayed physical.
fn survives(model: &Model, y0: &[f64], dt: f64, t_end: f64) -> bool {
    let mut y = y0.to_vec();
    Rk4::new(model, dt)
        .advance(model, &mut y, 0.0, t_end)
        .is_ok()
}

#[test]
fn rk4_is_stable_below_the_estimate_and_unstable_above_it() {
    for set in [
        &["surface_tension=0"][..],
        &["surface_tension=1"],
        &["initial.temperature=1.1"],
    ] {
        let sc = scene(set);
        let model = sc.model();
        let y0 = sc.initial_state();
        let sp = spectral_radius(&model, &y0, 2000).unwrap();
        assert!(sp.converged_to < 1e-4);
        assert!(
            survives(&model, &y0, 0.95 * sp.rk4_dt_max, 5000.0),
            "{set:?}: 0.95 dt_max failed"
        );
        assert!(
            !survives(&model, &y0, 1.1 * sp.rk4_dt_max, 5000.0),
            "{set:?}: 1.1 dt_max survived"
        );
    }
}

#[test]
fn unphysical_state_is_reported_with_particle_and_time() {
    let sc = scene(&[]);
    let model = sc.model();
    let y0 = sc.initial_state();
    let dt = 2.0 * spectral_radius(&model, &y0, 2000).unwrap().rk4_dt_max;
    let mut y = y0.clone();
    let (what, t) = Rk4::new(&model, dt)
        .advance(&model, &mut y, 0.0, 1e5)
        .unwrap_err();
    let msg = format!("{what} at t = {t}");
    assert!(msg.contains("particle") && t > 0.0 && t < 1e5, "{msg}");
    // The state handed back is the last good one: physical.
    assert!(model.thermo_pass(&y, &mut model.scratch()).is_ok());
}
