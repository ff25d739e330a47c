//! Checkpoints: everything a run needs to continue where it stopped, written atomically.
//!
//! A checkpoint names the exact resolved scene it belongs to (a digest of `scene.json`) and
//! carries a checksum of its own contents, so a truncated, edited or foreign checkpoint is
//! refused before anything in the run's directory changes; so is one whose state is not
//! physical (a mass fraction outside (0, 1) or a temperature <= 0, or any value not
//! finite), even with a valid checksum.
//!
//! The file is binary ([`FILE`], format 2): the state's values as they are in memory, so
//! writing one costs a copy and a CRC-32 rather than printing every value in decimal.
//! Layout, all integers little-endian:
//!
//! | bytes | what |
//! |---|---|
//! | 8 | the magic `demixckp` |
//! | 4 | the format, `u32` (2) |
//! | 8 | `h`, the header's length, `u64` |
//! | `h` | the header: the [`Checkpoint`]'s other fields as JSON (`y` empty, `checksum` empty) |
//! | 8 | `n`, the state's length, `u64` |
//! | `8 n` | the state `y`, `f64` |
//! | 4 | CRC-32 (IEEE) of every byte before it, `u32` |
//!
//! Earlier demix wrote JSON ([`LEGACY_FILE`], format 1, with an FNV-1a checksum of its
//! text); such a checkpoint still resumes, and the run's next checkpoint replaces it by a
//! binary one.

use crate::error::{CheckpointProblem, Error, Refusal, ResumeProblem};
use crate::io::atomic::write_atomic;
use crate::io::trace::Counters;
use crate::physics::model::physical_state;
use crate::physics::observe::Observables;
use crate::physics::Params;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File name of the checkpoint in a run's directory.
pub const FILE: &str = "checkpoint.bin";
/// File name of the JSON checkpoint that demix wrote before format 2: still read.
pub const LEGACY_FILE: &str = "checkpoint.json";
/// The binary format.
const FORMAT: u32 = 2;
/// The JSON format of [`LEGACY_FILE`].
const LEGACY_FORMAT: u32 = 1;
/// The first bytes of a binary checkpoint.
const MAGIC: &[u8; 8] = b"demixckp";

/// Whether `dir` holds a checkpoint, of either format.
pub fn exists(dir: &Path) -> bool {
    dir.join(FILE).is_file() || dir.join(LEGACY_FILE).is_file()
}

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
    /// A semigrand sampler's settings and chain (left out otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub semigrand: Option<crate::physics::semigrand::SemigrandState>,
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
            semigrand: None,
            checksum: String::new(),
        }
    }

    fn compute_checksum(&self) -> String {
        let mut c = self.clone();
        c.checksum = String::new();
        let text = serde_json::to_string(&c).expect("checkpoint serialises");
        format!("{:016x}", fnv1a(text.as_bytes()))
    }

    /// Seals the checkpoint in the JSON format of [`LEGACY_FILE`] and returns its text,
    /// serialising it once (into a buffer sized for the state up front): the text with an
    /// empty checksum is what the checksum covers, and the checksum (hex digits, the last
    /// field) is then filled in, giving the text of the sealed checkpoint itself.
    fn seal_json(&mut self) -> Vec<u8> {
        self.format = LEGACY_FORMAT;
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

    /// Seals the checkpoint in the binary format and returns its bytes (see the module's
    /// layout); `checksum` is then the CRC's eight hex digits.
    fn seal(&mut self) -> Vec<u8> {
        self.format = FORMAT;
        self.checksum = String::new();
        let y = std::mem::take(&mut self.y);
        let header = serde_json::to_vec(&*self).expect("checkpoint serialises");
        let mut out = Vec::with_capacity(MAGIC.len() + 4 + 8 + header.len() + 8 + 8 * y.len() + 4);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT.to_le_bytes());
        out.extend_from_slice(&(header.len() as u64).to_le_bytes());
        out.extend_from_slice(&header);
        out.extend_from_slice(&(y.len() as u64).to_le_bytes());
        for v in &y {
            out.extend_from_slice(&v.to_le_bytes());
        }
        let sum = crc32fast::hash(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        self.y = y;
        self.checksum = format!("{sum:08x}");
        out
    }

    /// The checkpoint in the bytes of a binary checkpoint, its integrity checked (magic,
    /// format, checksum, lengths, finite values); not yet its scene.
    fn from_binary(bytes: &[u8]) -> Result<Self, CheckpointProblem> {
        let malformed = |what: &str| CheckpointProblem::Malformed(what.to_string());
        let fixed = MAGIC.len() + 4;
        if bytes.len() < fixed || &bytes[..MAGIC.len()] != MAGIC {
            return Err(malformed("not a demix binary checkpoint (no magic bytes)"));
        }
        let format = u32::from_le_bytes(word(&bytes[MAGIC.len()..fixed]));
        if format != FORMAT {
            return Err(CheckpointProblem::Format {
                found: format,
                expected: FORMAT,
            });
        }
        // The lengths first, so that a truncated file says so.
        let length = |at: usize| {
            (bytes.get(at..at + 8))
                .map(|b| u64::from_le_bytes(word(b)))
                .and_then(|v| usize::try_from(v).ok())
                .ok_or_else(|| malformed("truncated"))
        };
        let h = length(fixed)?;
        let header_end = (fixed + 8)
            .checked_add(h)
            .ok_or_else(|| malformed("a header longer than any file"))?;
        let n = length(header_end)?;
        let whole = (n.checked_mul(8))
            .and_then(|v| v.checked_add(header_end + 8 + 4))
            .ok_or_else(|| malformed("a state longer than any file"))?;
        if bytes.len() != whole {
            return Err(CheckpointProblem::Malformed(format!(
                "{} bytes where its lengths make {whole}",
                bytes.len()
            )));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 4);
        if crc32fast::hash(body) != u32::from_le_bytes(word(tail)) {
            return Err(CheckpointProblem::Checksum);
        }
        let header = &body[fixed + 8..header_end];
        let values = &body[header_end + 8..];
        let mut c: Checkpoint = serde_json::from_slice(header)
            .map_err(|e| CheckpointProblem::Malformed(format!("its header: {e}")))?;
        if c.format != FORMAT || !c.y.is_empty() {
            return Err(malformed("its header is not a binary checkpoint's"));
        }
        c.y = values
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(word(b)))
            .collect();
        if c.y.iter().any(|v| !v.is_finite()) {
            return Err(malformed("a value of the state is not finite"));
        }
        c.checksum = format!("{:08x}", u32::from_le_bytes(word(tail)));
        Ok(c)
    }

    /// The checkpoint in the text of a JSON checkpoint (format 1), its integrity checked.
    fn from_json(text: &[u8]) -> Result<Self, CheckpointProblem> {
        let c: Checkpoint = serde_json::from_slice(text)
            .map_err(|e| CheckpointProblem::Malformed(e.to_string()))?;
        if c.format != LEGACY_FORMAT {
            return Err(CheckpointProblem::Format {
                found: c.format,
                expected: LEGACY_FORMAT,
            });
        }
        if c.checksum != c.compute_checksum() {
            return Err(CheckpointProblem::Checksum);
        }
        Ok(c)
    }

    /// Seals the checkpoint and writes it into `dir` atomically, in the binary format; a
    /// JSON checkpoint left there by an earlier demix is then removed (the binary one,
    /// already whole on disk, supersedes it).
    pub fn seal_and_write(mut self, dir: &Path) -> Result<(), Error> {
        let bytes = self.seal();
        write_atomic(&dir.join(FILE), &bytes)?;
        let legacy = dir.join(LEGACY_FILE);
        match std::fs::remove_file(&legacy) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(
                format!("removing the superseded {}", legacy.display()),
                e,
            )),
            _ => Ok(()),
        }
    }

    /// Seals the checkpoint in the JSON format of earlier demix and writes it into `dir`
    /// as [`LEGACY_FILE`], atomically: for tests and tools that make a checkpoint as an
    /// earlier version would have.
    pub fn seal_and_write_json(mut self, dir: &Path) -> Result<(), Error> {
        let text = self.seal_json();
        write_atomic(&dir.join(LEGACY_FILE), &text)
    }

    /// The checkpoint of `dir` and the file it came from, binary if there is one, else
    /// JSON, its integrity checked but not its scene or state: for tools and tests that
    /// inspect a run; a resume uses [`Checkpoint::read`].
    pub fn load(dir: &Path) -> Result<(PathBuf, Self), (PathBuf, CheckpointProblem)> {
        let binary = dir.join(FILE);
        let (path, binary) = if binary.is_file() {
            (binary, true)
        } else {
            (dir.join(LEGACY_FILE), false)
        };
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) => return Err((path, CheckpointProblem::Unreadable(e))),
        };
        let c = if binary {
            Self::from_binary(&bytes)
        } else {
            Self::from_json(&bytes)
        };
        match c {
            Ok(c) => Ok((path, c)),
            Err(problem) => Err((path, problem)),
        }
    }

    /// Reads and checks the checkpoint of `dir` ([`Checkpoint::load`]) against its
    /// `scene.json` text and the scene's physics `p`: its integrity, its scene, its length,
    /// and a physical state.
    pub fn read(dir: &Path, scene_text: &str, p: &Params) -> Result<Self, Error> {
        let particles = p.lattice.len();
        let unknowns = 2 * particles + p.baths.len();
        let refuse = |path: PathBuf, problem| {
            Error::Refused(Refusal::Resume(ResumeProblem::Checkpoint { path, problem }))
        };
        let (path, c) = Self::load(dir).map_err(|(path, problem)| refuse(path, problem))?;
        if c.scene_digest != digest(scene_text) {
            return Err(refuse(path, CheckpointProblem::OtherScene));
        }
        if c.y.len() != unknowns {
            return Err(refuse(
                path,
                CheckpointProblem::Unknowns {
                    found: c.y.len(),
                    expected: unknowns,
                },
            ));
        }
        physical_state(&p.fluid, &p.transport, &c.y, particles)
            .map_err(|e| refuse(path.clone(), CheckpointProblem::Unphysical(e)))?;
        Ok(c)
    }
}

/// The fixed-size word in `b` (its length checked by the caller's slicing; zeros if not).
fn word<const N: usize>(b: &[u8]) -> [u8; N] {
    b.try_into().unwrap_or([0; N])
}

/// Digest of a resolved scene's text.
pub fn digest(scene_text: &str) -> String {
    format!("{:016x}", fnv1a(scene_text.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> Checkpoint {
        Checkpoint {
            format: 0,
            scene_digest: "0123abcd".into(),
            next_output: 3,
            t: 12.5,
            interval_start: 10.0,
            step_in_interval: 7,
            y: vec![0.25, 1.5e-300, -3.0, 0.1, f64::MIN_POSITIVE, 1.0 / 3.0],
            work: Counters::default(),
            history: History::default(),
            trace_rows: 4,
            noise_step: 9,
            equilibrium: None,
            sampler: None,
            semigrand: None,
            checksum: "stale".into(),
        }
    }

    /// The one serialisation of a sealed JSON checkpoint is the text of the sealed
    /// checkpoint, and its checksum is that of the text with the checksum left empty.
    #[test]
    fn the_sealed_text_is_the_sealed_checkpoint() {
        let mut c = example();
        let text = c.seal_json();
        assert_eq!(text, serde_json::to_string(&c).unwrap().as_bytes());
        assert_eq!(c.format, LEGACY_FORMAT);
        assert_eq!(c.checksum, c.compute_checksum());
        assert_eq!(c.checksum.len(), 16);
        let back = Checkpoint::from_json(&text).unwrap();
        assert_eq!(
            serde_json::to_string(&back).unwrap(),
            serde_json::to_string(&c).unwrap()
        );
    }

    /// A binary checkpoint reads back to the same fields and the same bits of the state;
    /// every byte flipped, a truncation, a foreign file and another format are refused.
    #[test]
    fn binary_checkpoints_round_trip_and_refuse_damage() {
        let mut c = example();
        let bytes = c.seal();
        let back = Checkpoint::from_binary(&bytes).unwrap();
        let bits = |y: &[f64]| y.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
        assert_eq!(bits(&back.y), bits(&c.y));
        assert_eq!(
            serde_json::to_string(&back).unwrap(),
            serde_json::to_string(&c).unwrap()
        );
        assert_eq!(back.format, FORMAT);
        assert_eq!(back.checksum.len(), 8);
        for k in 0..bytes.len() {
            let mut bad = bytes.clone();
            bad[k] ^= 0x10;
            assert!(Checkpoint::from_binary(&bad).is_err(), "byte {k} flipped");
        }
        for cut in [0, 5, 12, 20, bytes.len() / 2, bytes.len() - 1] {
            assert!(
                Checkpoint::from_binary(&bytes[..cut]).is_err(),
                "cut at {cut}"
            );
        }
        assert!(matches!(
            Checkpoint::from_binary(b"{\"format\": 1}"),
            Err(CheckpointProblem::Malformed(_))
        ));
        let mut other = bytes.clone();
        other[MAGIC.len()..MAGIC.len() + 4].copy_from_slice(&3u32.to_le_bytes());
        assert!(matches!(
            Checkpoint::from_binary(&other),
            Err(CheckpointProblem::Format {
                found: 3,
                expected: FORMAT
            })
        ));
        // A NaN with a valid checksum is refused too.
        let mut nan = example();
        nan.y[2] = f64::NAN;
        let nan_bytes = nan.seal();
        assert!(matches!(
            Checkpoint::from_binary(&nan_bytes),
            Err(CheckpointProblem::Malformed(_))
        ));
    }
}
