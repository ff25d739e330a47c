//! What the reproduction reads from a run's `summary.json`: every string key in one place,
//! so that reading a typed summary instead changes this file only.

use crate::error::Error;
use serde_json::Value;
use std::path::Path;

/// The invariants of a finished run.
pub struct Invariants {
    /// The largest decrease of the total entropy between two outputs.
    pub largest_entropy_decrease: f64,
    /// `|E(t_end) - E(0) - heat| / |E(0)|`.
    pub energy_drift_relative: f64,
    /// The total entropy at `t_end`.
    pub entropy_final: f64,
    /// The heat each bath gave, as the summary's JSON text.
    pub bath_heat: String,
}

/// The final state of a run, measured against the coexistence curve.
pub struct Equilibrium {
    /// The two sets of the final state are distinct phases.
    pub phase_separated: bool,
    /// The mean final temperature.
    pub t_mean: f64,
    /// Mean `x` of the B-rich set, `x_d`.
    pub x_d: f64,
    /// Mean `x` of the A-rich set, `x_l`.
    pub x_l: f64,
    /// `(x_d, x_l)` of the coexistence curve at `t_mean`.
    pub coexistence: (f64, f64),
}

/// The parts of a run's summary the reproduction uses (missing numbers read as NaN).
pub struct Summary {
    /// Molecules in the whole system, `N_mic`.
    pub molecules: f64,
    /// The invariants.
    pub invariants: Invariants,
    /// The final state.
    pub equilibrium: Equilibrium,
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// Whether `dir` holds the summary of a run that reached its `t_end`.
pub fn is_complete(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .is_some_and(|v| v["status"] == "complete")
}

/// Reads the summary of the run in `dir`.
pub fn read(dir: &Path) -> Result<Summary, Error> {
    let v: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json"))
            .map_err(|e| Error::io("reading a summary", e))?,
    )
    .map_err(|e| Error::Run(e.to_string()))?;
    let inv = &v["invariants"];
    let eq = &v["equilibrium"];
    Ok(Summary {
        molecules: num(&v["derived"]["molecules"]),
        invariants: Invariants {
            largest_entropy_decrease: num(&inv["largest_entropy_decrease"]),
            energy_drift_relative: num(&inv["energy_drift_relative"]),
            entropy_final: num(&inv["entropy_final"]),
            bath_heat: inv["bath_heat"].to_string(),
        },
        equilibrium: Equilibrium {
            phase_separated: eq["phase_separated"] == true,
            t_mean: num(&eq["T_mean"]),
            x_d: num(&eq["b_rich"]["x_mean"]),
            x_l: num(&eq["a_rich"]["x_mean"]),
            coexistence: (
                num(&eq["coexistence_predicted"]["x_d"]),
                num(&eq["coexistence_predicted"]["x_l"]),
            ),
        },
    })
}
