//! Penalty baths (paper eq. 34): energy balance, heat columns, and the approach to the
//! held temperature as the rate grows.

use crate::common::{integrate, scene};
use demix::app::run::Stepper;
use demix::integrate::stability::spectral_radius;
use demix::physics::model::Model;

const TWO_BATHS: &str = r#"baths=[
    {"name": "cold", "shape": {"line": {"orientation": "horizontal", "at": 45}}, "temperature": 0.5, "rate": 10},
    {"name": "hot", "shape": {"point": {"position": [0, 0]}}, "temperature": 1.3, "rate": 10}]"#;

/// Energy, the baths' heat, and the heat's share of the energy change.
fn balance(model: &Model, y0: &[f64], y: &[f64]) -> (f64, Vec<f64>, f64) {
    let mut s = model.scratch();
    let o0 = model.observe(y0, &mut s).unwrap();
    let o1 = model.observe(y, &mut s).unwrap();
    let heats = y[model.state_len()..].to_vec();
    let err = (o1.energy - o0.energy - heats.iter().sum::<f64>()).abs() / o0.energy_scale;
    (o1.energy - o0.energy, heats, err)
}

#[test]
fn energy_balance_holds_for_rk4_and_cvode() {
    for extra in [&["surface_tension=0"][..], &["surface_tension=1"]] {
        let mut set = vec![TWO_BATHS, "initial.temperature=1.0", "run.t_end=2000"];
        set.extend_from_slice(extra);
        let sc = scene(&set);
        let model = sc.model();
        assert_eq!(model.baths().len(), 2);
        assert_eq!(model.len(), model.state_len() + 2);
        let y0 = sc.initial_state();
        // The bath's first transient (T 1.0 -> 0.5) would take RK4's intermediate stages
        // below T = 0 at 0.8 of the stability limit: stability is not positivity.
        let dt = 0.2 * spectral_radius(&model, &y0, 2000).unwrap().rk4_dt_max;
        let mut y = y0.clone();
        integrate(&model, &mut y, dt, &[500.0, 2000.0]);
        let (de, heats, err) = balance(&model, &y0, &y);
        assert!(
            heats[0] < 0.0 && heats[1] > 0.0,
            "cold takes heat, hot gives it: {heats:?}"
        );
        assert!(de.abs() > 1.0, "the baths change the energy: {de}");
        // Energy is linear in the state without surface tension: RK4 keeps the balance to
        // round-off; with it, to RK4's truncation error (the surface energy is quadratic).
        let tol = if extra[0].ends_with("=0") {
            1e-12
        } else {
            1e-8
        };
        assert!(err < tol, "{extra:?} RK4 balance error {err:e}");
        let mut yc = y0.clone();
        let mut st = Stepper::new(&sc, &model, &yc, 0.0).unwrap();
        st.advance(&model, &mut yc, 0.0, 2000.0).unwrap();
        let (_, hc, errc) = balance(&model, &y0, &yc);
        let tol = if extra[0].ends_with("=0") {
            1e-12
        } else {
            1e-5
        };
        assert!(errc < tol, "{extra:?} CVODE balance error {errc:e}");
        for (a, b) in heats.iter().zip(&hc) {
            assert!(
                (a - b).abs() < 1e-4 * a.abs(),
                "RK4 heat {a}, CVODE heat {b}"
            );
        }
    }
}

#[test]
fn held_temperature_approaches_the_target_as_the_rate_grows() {
    // The deviation of a held particle from T* shrinks like 1/rate: the penalty bath tends
    // to the fixed-temperature one.
    let mut dev = Vec::new();
    for rate in [1.0, 10.0, 100.0] {
        let b = format!(
            r#"baths=[{{"shape": {{"point": {{"position": [45, 45]}}}}, "temperature": 0.5, "rate": {rate}}}]"#
        );
        let sc = scene(&[&b, "initial.temperature=1.0", "surface_tension=0"]);
        let model = sc.model();
        let mut y = sc.initial_state();
        let mut st = Stepper::new(&sc, &model, &y, 0.0).unwrap();
        st.advance(&model, &mut y, 0.0, 300.0).unwrap();
        let i = model.baths()[0].members[0] as usize;
        let t = model.fluid().temperature(y[2 * i], y[2 * i + 1]);
        dev.push((t - 0.5).abs());
    }
    assert!(dev[0] > dev[1] && dev[1] > dev[2], "{dev:?}");
    for w in dev.windows(2) {
        let r = w[0] / w[1];
        assert!(
            (5.0..15.0).contains(&r),
            "deviation ratio {r} per tenfold rate ({dev:?})"
        );
    }
}

#[test]
fn bath_scenes_are_validated() {
    let parse = |b: &str| {
        let text = format!(
            r#"{{"name": "b", "lattice": {{"particles_per_side": 16, "box": 90}}, "initial": {{"temperature": 1}}, "baths": {b}}}"#
        );
        demix::scene::parse(&text, &[]).unwrap().validate()
    };
    let err = |b: &str| parse(b).unwrap_err().to_string();
    assert!(
        err(r#"[{"shape": {"point": {"position": [0, 0]}}, "temperature": -1}]"#)
            .contains("`baths[0].temperature` = -1")
    );
    assert!(
        err(r#"[{"shape": {"point": {"position": [0, 0]}}, "temperature": 1, "rate": 0}]"#)
            .contains("`baths[0].rate` = 0")
    );
    assert!(parse(
        r#"[{"shape": {"point": {"position": [0, 0]}}, "temperature": 1, "mode": "fixed"}]"#
    )
    .is_ok());
    assert!(
        err(r#"[{"shape": {"box": {"min": [1, 1], "max": [2, 2]}}, "temperature": 1}]"#)
            .contains("at least one particle")
    );
    assert!(
        err(r#"[{"shape": {"point": {"position": [0]}}, "temperature": 1}]"#)
            .contains("2 finite coordinates")
    );
    let overlap = r#"[{"shape": {"line": {"orientation": "vertical", "at": 0}}, "temperature": 1},
                      {"shape": {"point": {"position": [0, 30]}}, "temperature": 1}]"#;
    assert!(err(overlap).contains("does not overlap baths[0]"));
    // Membership: a line is n particles, a disk of radius 1.1 spacings holds 5.
    let sc = parse(r#"[{"shape": {"line": {"orientation": "vertical", "at": 30, "width": 2}}, "temperature": 1},
                      {"shape": {"disk": {"center": [56.25, 56.25], "radius": 6.2}}, "temperature": 1}]"#)
        .unwrap();
    let m = sc.model();
    assert_eq!(m.baths()[0].members.len(), 32);
    assert_eq!(m.baths()[1].members.len(), 5);
    // No baths, no bath variables.
    let none = scene(&[]).model();
    assert!(none.baths().is_empty() && none.len() == none.state_len());
}

fn bath_scene(mode: &str, rate: f64) -> demix::scene::ValidScene {
    let b = format!(
        r#"baths=[{{"name": "cold", "shape": {{"line": {{"orientation": "horizontal", "at": 45}}}}, "temperature": 0.5, "mode": "{mode}", "rate": {rate}}},
                  {{"name": "hot", "shape": {{"point": {{"position": [0, 0]}}}}, "temperature": 1.3, "mode": "{mode}", "rate": {rate}}}]"#
    );
    scene(&[
        &b,
        "initial.temperature=1.0",
        "surface_tension=0",
        "run.t_end=2000",
        "solver.rtol=1e-8",
        "solver.atol=1e-11",
    ])
}

fn solve(sc: &demix::scene::ValidScene) -> (Model, Vec<f64>, Vec<f64>) {
    let model = sc.model();
    let y0 = demix::app::run::start_state(sc, &model, None).unwrap();
    let mut y = y0.clone();
    let mut st = Stepper::new(sc, &model, &y, 0.0).unwrap();
    st.advance(&model, &mut y, 0.0, 2000.0).unwrap();
    (model, y0, y)
}

#[test]
fn fixed_baths_hold_t_exactly_and_balance_the_energy_with_ida() {
    let sc = bath_scene("fixed", 1.0);
    assert_eq!(
        sc.scene().solver.method,
        demix::scene::Method::Ida,
        "IDA is chosen automatically"
    );
    let (model, y0, y) = solve(&sc);
    let f = model.fluid();
    for bath in model.baths() {
        for &i in &bath.members {
            let i = i as usize;
            let t = f.temperature(y[2 * i], y[2 * i + 1]);
            assert!(
                (t - bath.target).abs() < 1e-9,
                "held T {t}, target {}",
                bath.target
            );
        }
    }
    let (de, heats, err) = balance(&model, &y0, &y);
    assert!(heats[0] < 0.0 && heats[1] > 0.0, "{heats:?}");
    assert!(de.abs() > 1.0);
    assert!(err < 1e-9, "energy balance error {err:e}");
}

#[test]
fn penalty_converges_to_fixed_as_the_rate_grows() {
    let (model, yf0, yf) = solve(&bath_scene("fixed", 1.0));
    let f = model.fluid();
    let mut dist = Vec::new();
    for rate in [1.0, 10.0, 100.0] {
        let (_, yp0, yp) = solve(&bath_scene("penalty", rate));
        let d = (0..model.particles())
            .map(|i| {
                let tf = f.temperature(yf[2 * i], yf[2 * i + 1]);
                let tp = f.temperature(yp[2 * i], yp[2 * i + 1]);
                (tf - tp).abs()
            })
            .fold(0.0, f64::max);
        // The fixed run starts with its held particles already at T*: the penalty's first
        // transient takes out that energy as heat.
        let jump: f64 = model.baths()[0]
            .members
            .iter()
            .map(|&i| yf0[2 * i as usize + 1] - yp0[2 * i as usize + 1])
            .sum();
        let n2 = model.state_len();
        let dq = (yp[n2] - (yf[n2] + jump)).abs() / (yf[n2] + jump).abs();
        dist.push((d, dq));
    }
    eprintln!("max |T_penalty - T_fixed| and heat difference for rates 1, 10, 100: {dist:?}");
    for w in dist.windows(2) {
        let r = w[0].0 / w[1].0;
        assert!(
            (5.0..20.0).contains(&r),
            "tenfold rate cut the distance by {r} ({dist:?})"
        );
        assert!(w[1].1 < w[0].1, "heat converges ({dist:?})");
    }
    assert!(dist[2].0 < 1e-2);
}
