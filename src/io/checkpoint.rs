//! Checkpoints: everything a run needs to continue where it stopped, written atomically.
//!
//! A checkpoint names the exact resolved scene it belongs to (a digest of `scene.json`) and
//! carries a checksum of its own contents, so a truncated, edited or foreign checkpoint is
//! refused before anything in the run's directory changes; so is one whose state is not
//! physical (a mass fraction outside (0, 1) or a temperature <= 0), even with a valid
//! checksum. (JSON holds no NaN or infinity: such a file does not parse.)

use crate::error::{CheckpointProblem, Error, Refusal, ResumeProblem};
use crate::io::atomic::write_atomic;
use crate::io::trace::Counters;
use crate::physics::model::physical_state;
use crate::physics::observe::Observables;
use crate::physics::Params;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// File name of the checkpoint in a run's directory.
pub const FILE: &str = "checkpoint.json";
const FORMAT: u32 = 1;

/// What the outputs so far say about the invariants.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct History {
    /// The first output's observables.
    pub first: Option<Observables>,
    /// The last output's observables.
    pub last: Option<Observables>,
    /// Largest entropy decrease between two outputs.
    pub largest_entropy_decrease: f64,
    /// Number of entropy decreases between outputs.
    pub entropy_decreases: usize,
}

impl History {
    /// Records an output.
    pub fn push(&mut self, o: &Observables) {
        if let Some(prev) = &self.last {
            let d = prev.entropy - o.entropy;
            if d > 0.0 {
                self.entropy_decreases += 1;
                self.largest_entropy_decrease = self.largest_entropy_decrease.max(d);
            }
        }
        if self.first.is_none() {
            self.first = Some(*o);
        }
        self.last = Some(*o);
    }
}

/// A run's state between two steps.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    /// Format version.
    pub format: u32,
    /// Digest of the run's `scene.json`.
    pub scene_digest: String,
    /// Outputs `0..next_output` are written.
    pub next_output: usize,
    /// Time of the state.
    pub t: f64,
    /// Start of the current output interval (the time of output `next_output - 1`).
    pub interval_start: f64,
    /// RK4 steps already taken in the current interval (0 at an output, and for CVODE).
    pub step_in_interval: u64,
    /// The state `[x_0, U_0, ...]`.
    pub y: Vec<f64>,
    /// Cumulative work and time so far.
    pub work: Counters,
    /// Invariants so far.
    pub history: History,
    /// Rows of `trace.csv` that belong to this checkpoint.
    pub trace_rows: usize,
    /// A stochastic scheme's next step, counted from the run's start: what its noise is
    /// keyed on. Left out when 0 (every deterministic run), so their checkpoints read and
    /// seal as before fluctuations existed.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub noise_step: u64,
    /// The equilibrium window's sums so far (`run.average_from`; left out without one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub equilibrium: Option<crate::physics::equilibrium::Accumulated>,
    /// A `demix sample` chain's settings and state (left out for a run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampler: Option<crate::physics::sampler::SamplerState>,
    /// Checksum of the fields above.
    pub checksum: String,
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

/// FNV-1a, 64 bits: a small, fixed digest (integrity, not security).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

impl Checkpoint {
    /// A run's (or a sampler's) state `y` at its start, nothing done yet, for the scene
    /// whose `scene.json` is `scene_json`.
    pub fn start(scene_json: &str, y: Vec<f64>) -> Self {
        Checkpoint {
            format: 0,
            scene_digest: digest(scene_json),
            next_output: 0,
            t: 0.0,
            interval_start: 0.0,
            step_in_interval: 0,
            y,
            work: Counters::default(),
            history: History::default(),
            trace_rows: 0,
            noise_step: 0,
            equilibrium: None,
            sampler: None,
            checksum: String::new(),
        }
    }

    fn compute_checksum(&self) -> String {
        let mut c = self.clone();
        c.checksum = String::new();
        let text = serde_json::to_string(&c).expect("checkpoint serialises");
        format!("{:016x}", fnv1a(text.as_bytes()))
    }

    /// Seals the checkpoint with its checksum.
    pub fn sealed(mut self) -> Self {
        self.seal();
        self
    }

    /// Seals the checkpoint and returns its text, serialising it once (into a buffer sized
    /// for the state up front): the text with an empty checksum is what the checksum
    /// covers, and the checksum (hex digits, the last field) is then filled in, giving the
    /// text of the sealed checkpoint itself.
    fn seal(&mut self) -> Vec<u8> {
        self.format = FORMAT;
        self.checksum = String::new();
        // At most 24 characters and a comma per value, the rest a few hundred.
        let mut text = Vec::with_capacity(25 * self.y.len() + 4096);
        serde_json::to_writer(&mut text, &*self).expect("checkpoint serialises");
        let sum = format!("{:016x}", fnv1a(&text));
        debug_assert!(text.ends_with(b"\"checksum\":\"\"}"));
        text.truncate(text.len() - b"\"}".len());
        text.extend_from_slice(sum.as_bytes());
        text.extend_from_slice(b"\"}");
        self.checksum = sum;
        text
    }

    /// Seals the checkpoint and writes it into `dir` atomically.
    pub fn seal_and_write(mut self, dir: &Path) -> Result<(), Error> {
        let text = self.seal();
        write_atomic(&dir.join(FILE), &text)
    }

    /// Reads and checks the checkpoint of `dir` against its `scene.json` text and the
    /// scene's physics `p`: its integrity, its scene, its length, and a physical state.
    pub fn read(dir: &Path, scene_text: &str, p: &Params) -> Result<Self, Error> {
        let particles = p.lattice.len();
        let unknowns = 2 * particles + p.baths.len();
        let path = dir.join(FILE);
        let refuse = |problem| {
            Error::Refused(Refusal::Resume(ResumeProblem::Checkpoint {
                path: path.clone(),
                problem,
            }))
        };
        let text =
            std::fs::read_to_string(&path).map_err(|e| refuse(CheckpointProblem::Unreadable(e)))?;
        let c: Checkpoint = serde_json::from_str(&text)
            .map_err(|e| refuse(CheckpointProblem::Malformed(e.to_string())))?;
        if c.format != FORMAT {
            return Err(refuse(CheckpointProblem::Format {
                found: c.format,
                expected: FORMAT,
            }));
        }
        if c.checksum != c.compute_checksum() {
            return Err(refuse(CheckpointProblem::Checksum));
        }
        if c.scene_digest != digest(scene_text) {
            return Err(refuse(CheckpointProblem::OtherScene));
        }
        if c.y.len() != unknowns {
            return Err(refuse(CheckpointProblem::Unknowns {
                found: c.y.len(),
                expected: unknowns,
            }));
        }
        physical_state(&p.fluid, &p.transport, &c.y, particles)
            .map_err(|e| refuse(CheckpointProblem::Unphysical(e)))?;
        Ok(c)
    }
}

/// Digest of a resolved scene's text.
pub fn digest(scene_text: &str) -> String {
    format!("{:016x}", fnv1a(scene_text.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one serialisation of a sealed checkpoint is the text of the sealed checkpoint,
    /// and its checksum is that of the text with the checksum left empty.
    #[test]
    fn the_sealed_text_is_the_sealed_checkpoint() {
        let mut c = Checkpoint {
            format: 0,
            scene_digest: "0123abcd".into(),
            next_output: 3,
            t: 12.5,
            interval_start: 10.0,
            step_in_interval: 7,
            y: vec![0.25, 1.5e-300, -3.0, 0.1],
            work: Counters::default(),
            history: History::default(),
            trace_rows: 4,
            noise_step: 0,
            equilibrium: None,
            sampler: None,
            checksum: "stale".into(),
        };
        let text = c.seal();
        assert_eq!(text, serde_json::to_string(&c).unwrap().as_bytes());
        assert_eq!(c.format, FORMAT);
        assert_eq!(c.checksum, c.compute_checksum());
        assert_eq!(c.checksum.len(), 16);
    }
}
