//! A tolerance a user sets delivers: `solver.rtol` alone tightens the run, because the
//! default `solver.atol` follows it (`atol = 1e-3 rtol`, `scene::ATOL_PER_RTOL`).

use crate::common::scene;
use demix::app::run::Stepper;
use demix::app::studies::study::state_error;
use demix::scene::ValidScene;

/// A 16x16 quench with surface tension to t = 2000 (the case the rule was measured on).
fn quench(extra: &[&str]) -> ValidScene {
    let mut set = vec![
        "solver.method=cvode",
        "solver.linear=faer",
        "surface_tension=1",
        "run.t_end=2000",
        "initial.noise=0.05",
    ];
    set.extend_from_slice(extra);
    scene(&set)
}

/// The state at `t_end` with the scene's own solver settings.
fn final_state(sc: &ValidScene) -> Vec<f64> {
    let model = sc.model();
    let mut y = sc.initial_state();
    let mut st = Stepper::new(sc, &model, &y, 0.0).expect("CVODE set up");
    let t_end = *sc.output_times().last().unwrap();
    st.advance(&model, &mut y, 0.0, t_end)
        .unwrap_or_else(|e| panic!("CVODE: {e}"));
    y
}

#[test]
fn rtol_alone_tightens_the_run() {
    let reference = final_state(&quench(&["solver.rtol=1e-13", "solver.atol=1e-16"]));
    let mut errors = Vec::new();
    for rtol in ["1e-9", "1e-11"] {
        let sc = quench(&[&format!("solver.rtol={rtol}")]);
        let e = state_error(&sc.model(), &final_state(&sc), &reference);
        eprintln!(
            "rtol {rtol} alone (atol {:e}): max |dx| {:.2e}, max |dT| {:.2e}",
            sc.scene().solver.atol.unwrap(),
            e[0],
            e[2]
        );
        errors.push(e[0].max(e[2]));
    }
    let gain = errors[0] / errors[1];
    eprintln!("100x tighter rtol alone: {gain:.0}x smaller error");
    assert!(
        gain > 20.0,
        "rtol 1e-11 alone is only {gain:.1}x closer than rtol 1e-9"
    );
}
