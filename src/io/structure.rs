//! `structure.csv`: the radially averaged structure factor `S(k, t)`, one block of rows
//! per output, `t,k,S,count` (`k` a shell centre in 1 / length, `count` its lattice
//! wavevectors; see [`crate::physics::structure`]).
//!
//! A run appends one block at every output (an [`AppendCsv`], so a resume drops blocks
//! written after its checkpoint); `demix analyze` writes the same format from snapshots.

use crate::error::{Error, Refusal, ResumeProblem};
use crate::io::append::AppendCsv;
use crate::number::fmt_f64;
use crate::physics::structure::{Shell, StructureFactor};
use std::path::Path;

/// The header of `structure.csv`.
pub const STRUCTURE_HEADER: &str = "t,k,S,count";

/// Appends the rows of `sf` at time `t` to `out`.
pub fn push_rows(out: &mut String, t: f64, sf: &StructureFactor) {
    let t = fmt_f64(t);
    for sh in &sf.shells {
        out.push_str(&t);
        out.push(',');
        out.push_str(&fmt_f64(sh.k));
        out.push(',');
        out.push_str(&fmt_f64(sh.s));
        out.push(',');
        out.push_str(&sh.count.to_string());
        out.push('\n');
    }
}

/// The structure factor of a run, written as it goes.
#[derive(Debug)]
pub struct StructureLog {
    file: AppendCsv,
    /// Outputs so far, in the file and pending.
    outputs: usize,
}

impl Default for StructureLog {
    fn default() -> Self {
        StructureLog {
            file: AppendCsv::new(STRUCTURE_HEADER),
            outputs: 0,
        }
    }
}

impl StructureLog {
    /// The first `outputs` blocks of the file at `path` (one block per distinct
    /// consecutive `t`); blocks written after the checkpoint are dropped.
    pub fn read(path: &Path, outputs: usize) -> Result<Self, Error> {
        let lines = AppendCsv::read_lines(path, STRUCTURE_HEADER)?;
        let (mut blocks, mut keep, mut last) = (0, 0, None);
        for l in &lines {
            let t = l.split(',').next().unwrap_or_default();
            if last != Some(t) {
                if blocks == outputs {
                    break;
                }
                blocks += 1;
                last = Some(t);
            }
            keep += 1;
        }
        if blocks < outputs {
            return Err(Error::Refused(Refusal::Resume(ResumeProblem::TraceRows {
                path: path.to_path_buf(),
                found: blocks,
                expected: outputs,
            })));
        }
        Ok(StructureLog {
            file: AppendCsv::resumed(STRUCTURE_HEADER, &lines[..keep]),
            outputs,
        })
    }

    /// Appends the block of `sf` at time `t`.
    pub fn push(&mut self, t: f64, sf: &StructureFactor) {
        push_rows(self.file.pending_mut(), t, sf);
        self.outputs += 1;
    }

    /// Outputs so far.
    pub fn outputs(&self) -> usize {
        self.outputs
    }

    /// Brings the file at `path` up to date (see [`AppendCsv::write`]).
    pub fn write(&mut self, path: &Path) -> Result<(), Error> {
        self.file.write(path)
    }
}

/// `S(k)` at one time, as read from `structure.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct StructureAt {
    /// The time of the block.
    pub t: f64,
    /// Its shells, in file order.
    pub shells: Vec<Shell>,
}

/// Reads `structure.csv` at `path` into its blocks, in file order. The error says which
/// line is wrong and why.
pub fn read_structure(path: &Path) -> Result<Vec<StructureAt>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let mut lines = text.lines();
    if lines.next() != Some(STRUCTURE_HEADER) {
        return Err(format!("the header is not `{STRUCTURE_HEADER}`"));
    }
    let mut blocks: Vec<StructureAt> = Vec::new();
    for (i, line) in lines.enumerate() {
        let bad = |what: &str| format!("line {}: {what}: `{line}`", i + 2);
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 4 {
            return Err(bad("not 4 fields"));
        }
        let real = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite());
        let (Some(t), Some(k), Some(s), Ok(count)) =
            (real(f[0]), real(f[1]), real(f[2]), f[3].parse::<usize>())
        else {
            return Err(bad("not numbers"));
        };
        let shell = Shell { k, s, count };
        match blocks.last_mut() {
            Some(b) if b.t == t => b.shells.push(shell),
            _ => blocks.push(StructureAt {
                t,
                shells: vec![shell],
            }),
        }
    }
    Ok(blocks)
}
