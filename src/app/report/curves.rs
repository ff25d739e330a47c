//! The coarsening and relaxation curves of a run, output by output, as the study plots
//! and the ensemble averages use them: the entropy, the domain sizes `L1`, `L2`, the
//! interface density and the domain count, and the radially averaged `S(k)`.
//!
//! A run that writes them itself has them in its `trace.csv` (columns `L1`, `L2`,
//! `interface_density`, `domains`, empty when the field is uniform) and its
//! `structure.csv` (`t,k,S,count`, every output); a run made before the run wrote them
//! has only its snapshots, which are measured instead (`demix analyze`'s measurement), so
//! its observables are known at the snapshot outputs alone.

use crate::error::{AnalysisProblem, Error, Refusal};
use crate::physics::domains::Coarsening;
use crate::physics::structure::Shell;
use std::path::Path;

/// A value, or the mean of several, with its standard error when there is one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The value (a mean across runs for an ensemble).
    pub value: f64,
    /// Its standard error (an ensemble of at least two runs).
    pub stderr: Option<f64>,
}

impl Estimate {
    /// A single measured value.
    pub fn exact(value: f64) -> Estimate {
        Estimate {
            value,
            stderr: None,
        }
    }
}

/// One shell of `S(k)` at one output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShellPoint {
    /// The shell centre, 1 / length.
    pub k: f64,
    /// `S` of the shell (a mean across runs for an ensemble).
    pub s: Estimate,
    /// Wavevectors in the shell.
    pub count: usize,
}

impl ShellPoint {
    /// One run's shell.
    pub fn exact(sh: &Shell) -> ShellPoint {
        ShellPoint {
            k: sh.k,
            s: Estimate::exact(sh.s),
            count: sh.count,
        }
    }
}

/// `S(k)` in shells at one output time.
#[derive(Clone, Debug, PartialEq)]
pub struct Spectrum {
    /// The output time.
    pub t: f64,
    /// The shells, by increasing `k`.
    pub shells: Vec<ShellPoint>,
}

/// Where the domain sizes of a run came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The run's own trace columns and `structure.csv`, at every output.
    Trace,
    /// Its snapshots, measured: at the snapshot outputs only.
    Snapshots,
}

/// The curves of one run, or the means of an ensemble, at every output time.
#[derive(Clone, Debug, PartialEq)]
pub struct Curves {
    /// The lattice dimension `D`.
    pub dim: usize,
    /// Output times, the initial one (0) first.
    pub t: Vec<f64>,
    /// The total entropy.
    pub entropy: Vec<Option<Estimate>>,
    /// `L1 = 2 pi / k1`.
    pub l1: Vec<Option<Estimate>>,
    /// `L2 = 2 pi / sqrt(k2)`.
    pub l2: Vec<Option<Estimate>>,
    /// The interface density.
    pub interface_density: Vec<Option<Estimate>>,
    /// The number of domains.
    pub domains: Vec<Option<Estimate>>,
    /// `S(k)` at the outputs that have it.
    pub structure: Vec<Spectrum>,
    /// Where the domain sizes came from.
    pub source: Source,
}

impl Curves {
    /// `(t, value)` of the outputs at `t > 0` where `column` is defined.
    pub fn points(&self, column: &[Option<Estimate>]) -> Vec<(f64, f64)> {
        self.t
            .iter()
            .zip(column)
            .filter(|(t, _)| **t > 0.0)
            .filter_map(|(t, v)| v.map(|v| (*t, v.value)))
            .collect()
    }

    /// `L1` at output time `t`, if that output has one.
    pub fn l1_at(&self, t: f64) -> Option<f64> {
        let k = self.t.iter().position(|&s| s == t)?;
        self.l1[k].map(|e| e.value)
    }
}

fn trace_problem(path: &Path, message: String) -> Error {
    Error::Refused(Refusal::Analysis(AnalysisProblem::Trace {
        path: path.to_path_buf(),
        message,
    }))
}

/// A CSV file's columns: per column, its numbers per data row (`None`: an empty cell).
type Columns = Vec<Vec<Option<f64>>>;

/// The named columns of a CSV file, as numbers per data row (`None`: empty cell, or no
/// such column in the header), and whether the header has each. A cell that is neither
/// empty nor a finite number is an error naming the file, row and column.
fn csv_columns(path: &Path, names: &[&str]) -> Result<(Vec<bool>, Columns), Error> {
    // Flexible: a row cut short by a crash still has its time first.
    let mut rdr = csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(path)
        .map_err(|e| trace_problem(path, e.to_string()))?;
    let header = rdr
        .headers()
        .map_err(|e| trace_problem(path, e.to_string()))?
        .clone();
    let at: Vec<Option<usize>> = names
        .iter()
        .map(|n| header.iter().position(|h| h == *n))
        .collect();
    let mut out = vec![Vec::new(); names.len()];
    for (row, rec) in rdr.records().enumerate() {
        let rec = rec.map_err(|e| trace_problem(path, e.to_string()))?;
        for (c, col) in at.iter().enumerate() {
            let cell = col.and_then(|j| rec.get(j)).unwrap_or("").trim();
            let v = if cell.is_empty() {
                None
            } else {
                Some(
                    cell.parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| {
                            trace_problem(path, format!("data row {}: bad `{}`", row + 1, names[c]))
                        })?,
                )
            };
            out[c].push(v);
        }
    }
    Ok((at.iter().map(Option::is_some).collect(), out))
}

/// The times of a trace's `t` column, one per data row: every row must have one.
fn times(path: &Path, present: bool, column: &[Option<f64>]) -> Result<Vec<f64>, Error> {
    if !present {
        return Err(trace_problem(path, "no column `t`".into()));
    }
    column
        .iter()
        .enumerate()
        .map(|(row, v)| {
            v.ok_or_else(|| trace_problem(path, format!("data row {}: bad `t`", row + 1)))
        })
        .collect()
}

/// The named columns of the trace at `path`, one entry per data row: every row must have
/// a finite number in each (else an error naming the row and the column).
pub fn trace_numbers(path: &Path, names: &[&'static str]) -> Result<Vec<Vec<f64>>, Error> {
    let (present, cols) = csv_columns(path, names)?;
    (names.iter().zip(present).zip(cols))
        .map(|((name, present), col)| {
            if !present {
                return Err(trace_problem(path, format!("no column `{name}`")));
            }
            (col.iter().enumerate())
                .map(|(row, v)| {
                    v.ok_or_else(|| {
                        trace_problem(path, format!("data row {}: bad `{name}`", row + 1))
                    })
                })
                .collect()
        })
        .collect()
}

/// The `t` column of the trace at `path`, one entry per data row (= output index).
pub fn trace_times(path: &Path) -> Result<Vec<f64>, Error> {
    let (present, cols) = csv_columns(path, &["t"])?;
    times(path, present[0], &cols[0])
}

/// The run's own `structure.csv` at `path` (`t,k,S,count`), by output time.
pub fn read_structure(path: &Path) -> Result<Vec<Spectrum>, Error> {
    let blocks = crate::io::structure::read_structure(path)
        .map_err(|message| trace_problem(path, message))?;
    Ok(blocks
        .into_iter()
        .map(|b| Spectrum {
            t: b.t,
            shells: b.shells.iter().map(ShellPoint::exact).collect(),
        })
        .collect())
}

/// The curves in the trace at `trace` of a run on a `dim`-dimensional lattice, and
/// whether the run wrote its own coarsening observables (the trace has an `L1` column;
/// if not, those columns are all `None` and `source` is [`Source::Snapshots`]). The
/// structure factor is not read: see [`read_structure`] and [`add_snapshots`].
pub fn from_trace(trace: &Path, dim: usize) -> Result<(Curves, bool), Error> {
    if !trace.is_file() {
        return Err(trace_problem(trace, "no such file".into()));
    }
    let names = ["t", "entropy", "L1", "L2", "interface_density", "domains"];
    let (present, cols) = csv_columns(trace, &names)?;
    let t = times(trace, present[0], &cols[0])?;
    let own = present[2];
    let exact = |c: &Vec<Option<f64>>| c.iter().map(|v| v.map(Estimate::exact)).collect();
    let curves = Curves {
        dim,
        entropy: exact(&cols[1]),
        l1: exact(&cols[2]),
        l2: exact(&cols[3]),
        interface_density: exact(&cols[4]),
        domains: exact(&cols[5]),
        t,
        structure: Vec::new(),
        source: if own {
            Source::Trace
        } else {
            Source::Snapshots
        },
    };
    Ok((curves, own))
}

/// Adds the snapshots' measurements `(output index, t, observables)` to `curves`: their
/// `S(k)`, and, unless `own` (the run wrote its own), their domain sizes, interface
/// density and domain count at their outputs.
pub fn add_snapshots<'a>(
    curves: &mut Curves,
    snapshots: impl IntoIterator<Item = (usize, f64, &'a Coarsening)>,
    own: bool,
) {
    for (k, t, co) in snapshots {
        curves.structure.push(Spectrum {
            t,
            shells: co.structure.shells.iter().map(ShellPoint::exact).collect(),
        });
        if own || k >= curves.t.len() {
            continue;
        }
        if let Some(m) = co.moments() {
            curves.l1[k] = Some(Estimate::exact(m.l1()));
            curves.l2[k] = Some(Estimate::exact(m.l2()));
        }
        curves.interface_density[k] = co.interface_density.map(Estimate::exact);
        curves.domains[k] = co.domains.map(|d| Estimate::exact(d as f64));
    }
}
