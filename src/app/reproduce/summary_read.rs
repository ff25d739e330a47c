//! What the reproduction uses of a run's typed summary ([`crate::app::summary::Summary`]):
//! the few numbers the figures print, a missing one (a run that did not get that far, or
//! a final state without two phases) read as NaN.

use crate::app::summary::{self, Status};
use crate::error::Error;
use std::path::Path;

/// The invariants of a finished run.
pub struct Invariants {
    /// The largest decrease of the total entropy between two outputs.
    pub largest_entropy_decrease: f64,
    /// `|E(t_end) - E(0) - heat| / |E(0)|`.
    pub energy_drift_relative: f64,
    /// The total entropy at `t_end`.
    pub entropy_final: f64,
    /// The heat each bath gave, as JSON text.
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

/// The parts of a run's summary the reproduction uses.
pub struct Summary {
    /// Molecules in the whole system, `N_mic`.
    pub molecules: f64,
    /// The invariants.
    pub invariants: Invariants,
    /// The final state.
    pub equilibrium: Equilibrium,
}

fn file(dir: &Path) -> std::path::PathBuf {
    dir.join("summary.json")
}

/// Whether `dir` holds the summary of a run that reached its `t_end`.
pub fn is_complete(dir: &Path) -> bool {
    summary::Summary::read(&file(dir)).is_ok_and(|s| s.status == Status::Complete)
}

/// Reads the summary of the run in `dir`.
pub fn read(dir: &Path) -> Result<Summary, Error> {
    Ok(Summary::of(&summary::Summary::read(&file(dir))?))
}

impl Summary {
    fn of(s: &summary::Summary) -> Self {
        let nan = f64::NAN;
        let inv = s.invariants.as_ref();
        let eq = s.equilibrium.as_ref();
        let mean = |p: Option<&summary::Phase>| p.map_or(nan, |p| p.x_mean);
        let coexistence = eq.and_then(|e| e.coexistence_predicted.as_ref());
        Summary {
            molecules: s.derived.as_ref().map_or(nan, |d| d.molecules),
            invariants: Invariants {
                largest_entropy_decrease: inv.map_or(nan, |i| i.largest_entropy_decrease),
                energy_drift_relative: inv.map_or(nan, |i| i.energy_drift_relative),
                entropy_final: inv.map_or(nan, |i| i.entropy_final),
                bath_heat: inv.map_or_else(
                    || "null".to_string(),
                    |i| serde_json::to_string(&i.bath_heat).expect("a map of numbers"),
                ),
            },
            equilibrium: Equilibrium {
                phase_separated: eq.is_some_and(|e| e.phase_separated),
                t_mean: eq.map_or(nan, |e| e.t_mean),
                x_d: mean(eq.and_then(|e| e.b_rich.as_ref())),
                x_l: mean(eq.and_then(|e| e.a_rich.as_ref())),
                coexistence: coexistence.map_or((nan, nan), |c| (c.x_d, c.x_l)),
            },
        }
    }
}
