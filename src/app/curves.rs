//! The coarsening and relaxation curves of a run, output by output, as the study plots
//! and the ensemble averages use them: the entropy, the domain sizes `L1`, `L2`, the
//! interface density and the domain count, and the radially averaged `S(k)`.
//!
//! A run that writes them itself has them in its `trace.csv` (columns `L1`, `L2`,
//! `interface_density`, `domains`, empty when the field is uniform) and its
//! `structure.csv` (`t,k,S,count`, every output); a run that does not has only its
//! snapshots, which are measured instead ([`analyze::measure`]): then the domain sizes are
//! known at the snapshots alone, and the interface density and domain count not at all.

use crate::app::analyze;
use crate::error::{AnalysisProblem, Error, Refusal};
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

/// `S(k)` in shells at one output time.
#[derive(Clone, Debug, PartialEq)]
pub struct StructureAt {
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
    pub structure: Vec<StructureAt>,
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

/// The named columns of a CSV file, as numbers per data row (`None`: empty cell, or no
/// such column in the header). A cell that is neither empty nor a finite number is an
/// error naming the file, row and column.
pub fn csv_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<Option<f64>>>, Error> {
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
    Ok(out)
}

/// Whether the CSV file at `path` has a column `name` in its header.
fn has_column(path: &Path, name: &str) -> Result<bool, Error> {
    let mut rdr = csv::Reader::from_path(path).map_err(|e| trace_problem(path, e.to_string()))?;
    let header = rdr
        .headers()
        .map_err(|e| trace_problem(path, e.to_string()))?;
    Ok(header.iter().any(|h| h == name))
}

/// `structure.csv` (`t,k,S,count`) grouped by output time, in file order.
pub fn read_structure(path: &Path) -> Result<Vec<StructureAt>, Error> {
    let cols = csv_columns(path, &["t", "k", "S", "count"])?;
    let mut out: Vec<StructureAt> = Vec::new();
    for row in 0..cols[0].len() {
        let get = |c: usize| {
            cols[c][row].ok_or_else(|| {
                trace_problem(path, format!("data row {}: empty or missing cell", row + 1))
            })
        };
        let (t, k, s, count) = (get(0)?, get(1)?, get(2)?, get(3)?);
        let shell = ShellPoint {
            k,
            s: Estimate::exact(s),
            count: count as usize,
        };
        match out.last_mut() {
            Some(last) if last.t == t => last.shells.push(shell),
            _ => out.push(StructureAt {
                t,
                shells: vec![shell],
            }),
        }
    }
    Ok(out)
}

/// The curves of the run in `dir`: from its own trace columns and `structure.csv` when
/// the trace has an `L1` column, else from its snapshots.
pub fn load(dir: &Path) -> Result<Curves, Error> {
    let scene = analyze::run_scene(dir)?;
    let trace = dir.join("trace.csv");
    if !trace.is_file() {
        return Err(trace_problem(&trace, "no such file".into()));
    }
    let names = ["t", "entropy", "L1", "L2", "interface_density", "domains"];
    let cols = csv_columns(&trace, &names)?;
    let t: Vec<f64> = cols[0]
        .iter()
        .enumerate()
        .map(|(row, v)| {
            v.ok_or_else(|| trace_problem(&trace, format!("data row {}: bad `t`", row + 1)))
        })
        .collect::<Result<_, _>>()?;
    let exact = |c: &Vec<Option<f64>>| c.iter().map(|v| v.map(Estimate::exact)).collect();
    let mut curves = Curves {
        dim: scene.lattice().dim,
        entropy: exact(&cols[1]),
        l1: exact(&cols[2]),
        l2: exact(&cols[3]),
        interface_density: exact(&cols[4]),
        domains: exact(&cols[5]),
        t,
        structure: Vec::new(),
        source: Source::Trace,
    };
    let structure = dir.join("structure.csv");
    let own = has_column(&trace, "L1")?;
    if own && structure.is_file() {
        curves.structure = read_structure(&structure)?;
        return Ok(curves);
    }
    // The snapshots: `S(k)`, and without the trace's own columns the domain sizes at the
    // snapshot outputs only.
    if !own {
        curves.source = Source::Snapshots;
        curves.l1 = vec![None; curves.t.len()];
        curves.l2 = vec![None; curves.t.len()];
    }
    let snapshots = match analyze::measure(dir) {
        Ok(s) => s,
        // With its own domain sizes, a run without snapshots just has no S(k).
        Err(Error::Refused(Refusal::Analysis(AnalysisProblem::NoSnapshots(_)))) if own => {
            Vec::new()
        }
        Err(e) => return Err(e),
    };
    for snap in snapshots {
        let shells = snap
            .structure
            .shells
            .iter()
            .map(|s| ShellPoint {
                k: s.k,
                s: Estimate::exact(s.s),
                count: s.count,
            })
            .collect();
        curves.structure.push(StructureAt { t: snap.t, shells });
        if let (Some(m), false) = (snap.structure.moments, own) {
            curves.l1[snap.index] = Some(Estimate::exact(m.l1()));
            curves.l2[snap.index] = Some(Estimate::exact(m.l2()));
        }
    }
    Ok(curves)
}
