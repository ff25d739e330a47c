//! Accuracy against cost: one scene solved to its `t_end` by different integrators, each
//! timed in process CPU seconds and compared with a reference final state.

use crate::error::Error;
use crate::initial::initial_state;
use crate::model::Model;
use crate::run::Stepper;
use crate::scene::{LinearSpec, Method, ValidScene};
use crate::stability::spectral_radius;
use serde_json::Value;

/// One integrator setting of a study.
#[derive(Clone, Debug, PartialEq)]
pub enum Setting {
    /// RK4 at this step.
    Rk4 {
        /// Step.
        dt: f64,
    },
    /// CVODE with this linear solver and relative tolerance (`atol = rtol * 1e-3`).
    Cvode {
        /// Linear solver.
        linear: LinearSpec,
        /// Relative tolerance.
        rtol: f64,
    },
}

impl Setting {
    /// A short label, e.g. `cvode/faer rtol=1e-6`.
    pub fn label(&self) -> String {
        match self {
            Setting::Rk4 { dt } => format!("rk4 dt={}", crate::output::fmt_f64(*dt)),
            Setting::Cvode { linear, rtol } => {
                format!(
                    "cvode/{} rtol={:e}",
                    format!("{linear:?}").to_lowercase(),
                    rtol
                )
            }
        }
    }
}

/// What one solve cost and produced.
#[derive(Clone, Debug)]
pub struct Solve {
    /// The setting.
    pub setting: Setting,
    /// Final state at `t_end`.
    pub y: Vec<f64>,
    /// Process CPU seconds of the integration (set-up included, outputs excluded).
    pub cpu_s: f64,
    /// Solver report (statistics, timing split).
    pub report: Value,
    /// Steps taken.
    pub steps: u64,
    /// RHS evaluations.
    pub rhs_evals: u64,
}

/// The scene with `setting` applied.
pub fn configure(scene: &ValidScene, setting: &Setting) -> ValidScene {
    let mut s = scene.clone();
    match setting {
        Setting::Rk4 { dt } => s.set_solver(Method::Rk4, None, None, None, Some(*dt)),
        Setting::Cvode { linear, rtol } => s.set_solver(
            Method::Cvode,
            Some(*linear),
            Some(*rtol),
            Some(rtol * 1e-3),
            None,
        ),
    }
    s
}

/// Solves `scene` from its initial state to `t_end` (straight through, no intermediate
/// outputs) with `setting`.
pub fn solve(scene: &ValidScene, setting: &Setting) -> Result<Solve, Error> {
    let sc = configure(scene, setting);
    let model = Model::new(&sc);
    let mut y = initial_state(&sc);
    let t_end = *sc.output_times().last().expect("outputs");
    let dt = match setting {
        Setting::Rk4 { dt } => *dt,
        Setting::Cvode { .. } => 0.0,
    };
    let cpu0 = cpu_time::ProcessTime::now();
    let mut st = Stepper::new(&sc, &model, &y, dt)?;
    st.advance(&model, &mut y, 0.0, t_end)?;
    let cpu_s = cpu0.elapsed().as_secs_f64();
    let c = st.counters();
    Ok(Solve {
        setting: setting.clone(),
        y,
        cpu_s,
        report: st.report(&sc),
        steps: c.steps,
        rhs_evals: c.rhs_evals,
    })
}

/// Max and RMS differences of `x` and of `T` between two states of `model`.
pub fn state_error(model: &Model, y: &[f64], reference: &[f64]) -> [f64; 4] {
    let f = model.fluid();
    let n = model.particles();
    let (mut mx, mut sx, mut mt, mut stt) = (0.0f64, 0.0, 0.0f64, 0.0);
    for i in 0..n {
        let dx = (y[2 * i] - reference[2 * i]).abs();
        let t = f.temperature(y[2 * i], y[2 * i + 1]);
        let tr = f.temperature(reference[2 * i], reference[2 * i + 1]);
        let dt = (t - tr).abs();
        mx = mx.max(dx);
        sx += dx * dx;
        mt = mt.max(dt);
        stt += dt * dt;
    }
    [mx, (sx / n as f64).sqrt(), mt, (stt / n as f64).sqrt()]
}

/// The largest stable RK4 step of the scene at its initial state.
pub fn rk4_dt_max(scene: &ValidScene) -> Result<f64, Error> {
    let model = Model::new(scene);
    let y = initial_state(scene);
    spectral_radius(&model, &y, crate::run::POWER_ITERATIONS)
        .map(|s| s.rk4_dt_max)
        .map_err(|e| Error::Run(format!("stability estimate failed: {e}")))
}
