//! Shared helpers of the integration tests.
#![allow(dead_code)]

use demix::integrate::rk4::Rk4;
use demix::physics::model::Model;
use demix::physics::observe::Observables;
use demix::scene::{self, ValidScene};

pub mod cli;
pub mod mpi;

/// A small 2D scene (16x16, L = 90, so N0 = 9.49 as in E1-E4) with `overrides` applied.
pub fn scene(overrides: &[&str]) -> ValidScene {
    let base = r#"{
        "name": "test",
        "lattice": { "dim": 2, "particles_per_side": 16, "box": 90, "overlap": 2.5 },
        "initial": { "mass_fraction": 0.5, "temperature": 0.6 },
        "run": { "t_end": 1000, "outputs": 10, "spacing": "linear", "snapshots": 0 }
    }"#;
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    scene::parse(base, &o)
        .expect("test scene parses")
        .validate()
        .expect("test scene is valid")
}

/// Integrates `y` with RK4 of step `dt` through `times`, observing at each.
pub fn integrate(model: &Model, y: &mut [f64], dt: f64, times: &[f64]) -> Vec<Observables> {
    let mut rk = Rk4::new(model, dt);
    let mut s = model.scratch();
    let mut obs = vec![model.observe(y, &mut s).expect("physical start")];
    let mut t = 0.0;
    for &t1 in times {
        rk.advance(model, y, t, t1).expect("physical run");
        t = t1;
        obs.push(model.observe(y, &mut s).expect("physical state"));
    }
    obs
}

/// `n` equally spaced times up to `t_end`.
pub fn linspace(t_end: f64, n: usize) -> Vec<f64> {
    (1..=n).map(|k| t_end * k as f64 / n as f64).collect()
}
