//! `demix analyze`: the coarsening observables of a finished (or interrupted) run, from
//! its snapshots (issue 13).
//!
//! A run writes the same observables at every output as it goes (`structure.csv` and the
//! trace's coarsening columns); this recomputes them from the snapshots, so a run made by
//! an earlier version, or one whose files are in doubt, can be analysed.
//!
//! Snapshot `snapshots/NNNN.csv` (or `.npy`, `.vti`) is the state at output index `NNNN`
//! (0: the initial state), whose time is the `t` of data row `NNNN` of `trace.csv` (the
//! run writes one trace row per output, the snapshot after it). Written into
//! `RUN_DIR/analysis/`:
//!
//! - `structure.csv`: `t,k,S,count`, one row per snapshot and shell of
//!   [`structure_factor`](crate::physics::structure::structure_factor) (`k` the shell
//!   centre, 1 / length), the format of the run's own `structure.csv`;
//! - `domains.csv`: `t,k1,k2,L1,L2,interface_density,domains` per snapshot, as the
//!   trace's columns of the same names (see [`crate::physics::domains`]; the interface
//!   density and domains at the snapshot's mean temperature); a cell is empty where the
//!   observable does not exist (no moments of a uniform field, no phases at or above
//!   `T_c`);
//! - `domains.png`: `L1(t)` and `L2(t)` log-log, with a `t^(1/3)` guide through the last
//!   point (drawn only when some snapshot at `t > 0` has a domain size).

use crate::app::report::curves::{self, Curves};
use crate::app::report::figures;
use crate::error::{AnalysisProblem, Error, Refusal};
use crate::io::atomic::write_atomic;
use crate::io::plot::{plot, Axis, Frame, Series, Style};
use crate::io::snapshot::{index_of, read_snapshot, Format};
use crate::io::structure::{push_rows, STRUCTURE_HEADER};
use crate::number::fmt_f64;
use crate::physics::domains::Coarsening;
use crate::scene::ValidScene;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The directory of a run that `demix analyze` writes into.
pub const ANALYSIS_DIR: &str = "analysis";

/// The files `demix analyze` writes into [`ANALYSIS_DIR`] (the last three from the
/// run's own observables at every output when it has them: see [`run_curves`]).
pub const ANALYSIS_OUTPUTS: &[&str] = &[
    "structure.csv",
    "domains.csv",
    "domains.png",
    "coarsening.png",
    "collapse.png",
    "relaxation.png",
];

/// The structure factor of one snapshot.
#[derive(Clone, Debug, PartialEq)]
pub struct SnapshotStructure {
    /// Output index (the `NNNN` of the file name).
    pub index: usize,
    /// Its time, from the trace.
    pub t: f64,
    /// `S(k)` in shells and its moments, the interface density and the domains.
    pub coarsening: Coarsening,
}

/// What [`analyze`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct Analysis {
    /// Per snapshot, in order of output index.
    pub snapshots: Vec<SnapshotStructure>,
    /// Whether `domains.png` was drawn (it needs a domain size at some `t > 0`).
    pub picture: bool,
    /// Which of `coarsening.png`, `collapse.png` and `relaxation.png` were drawn (see
    /// [`figures::draw_all`]).
    pub pictures: Vec<&'static str>,
}

fn refuse(problem: AnalysisProblem) -> Error {
    Error::Refused(Refusal::Analysis(problem))
}

/// The validated scene of the run in `dir`.
pub fn run_scene(dir: &Path) -> Result<ValidScene, Error> {
    let path = dir.join("scene.json");
    let text = std::fs::read_to_string(&path).map_err(|error| {
        refuse(AnalysisProblem::NotARun {
            dir: dir.to_path_buf(),
            error,
        })
    })?;
    crate::scene::parse(&text, &[])
        .and_then(|s| s.validate())
        .map_err(|error| refuse(AnalysisProblem::Scene { path, error }))
}

/// The snapshots `NNNN.csv`, `NNNN.npy` or `NNNN.vti` in `dir/snapshots`, by output
/// index. A run writes one format, but a directory may hold another's files for an index
/// too (a CSV converted, an older run resumed): a binary snapshot is taken over a CSV one
/// (it is the exact dump, and cheaper to read), and an index with both an npy and a vti
/// snapshot is refused, as neither can be told to be the run's.
pub fn snapshot_files(dir: &Path) -> Result<Vec<(usize, PathBuf)>, Error> {
    let snaps = dir.join("snapshots");
    let entries = match std::fs::read_dir(&snaps) {
        Ok(e) => e,
        Err(_) => return Err(refuse(AnalysisProblem::NoSnapshots(snaps))),
    };
    let mut found: BTreeMap<usize, Vec<(Format, PathBuf)>> = BTreeMap::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(format!("reading {}", snaps.display()), e))?;
        if let Some((k, format)) = index_of(&entry.file_name().to_string_lossy()) {
            found.entry(k).or_default().push((format, entry.path()));
        }
    }
    if found.is_empty() {
        return Err(refuse(AnalysisProblem::NoSnapshots(snaps)));
    }
    let mut files = Vec::new();
    for (index, mut of_index) in found {
        of_index.sort();
        let binary: Vec<PathBuf> = of_index
            .iter()
            .filter(|(f, _)| *f != Format::Csv)
            .map(|(_, p)| p.clone())
            .collect();
        if binary.len() > 1 {
            return Err(refuse(AnalysisProblem::Ambiguous {
                index,
                files: binary,
            }));
        }
        let (_, path) = of_index.pop().expect("each index has a file");
        files.push((index, path));
    }
    Ok(files)
}

/// The structure factor of every snapshot of the run in `dir`, read and checked against
/// the run's scene (lattice and fluid), each with its time from the trace.
pub fn measure(dir: &Path) -> Result<Vec<SnapshotStructure>, Error> {
    let scene = run_scene(dir)?;
    let (lattice, fluid) = (scene.lattice(), scene.fluid());
    let trace = dir.join("trace.csv");
    if !trace.is_file() {
        return Err(refuse(AnalysisProblem::Trace {
            path: trace,
            message: "no such file".into(),
        }));
    }
    let times = curves::trace_times(&trace)?;
    let model = scene.model();
    let mut scratch = model.scratch();
    let mut out = Vec::new();
    for (index, path) in snapshot_files(dir)? {
        let Some(&t) = times.get(index) else {
            return Err(refuse(AnalysisProblem::NoTime {
                path,
                index,
                rows: times.len(),
            }));
        };
        let y = read_snapshot(&path, &lattice, &fluid)?;
        let x: Vec<f64> = y.iter().step_by(2).copied().collect();
        // The run's own mean temperature (the trace's `T_mean`), bit for bit.
        let t_mean = model
            .observe(&y, &mut scratch)
            .map_err(Error::SnapshotState)?
            .t_mean;
        out.push(SnapshotStructure {
            index,
            t,
            coarsening: Coarsening::of(&lattice, &fluid, &x, t_mean),
        });
    }
    Ok(out)
}

/// The coarsening curves of the run in `dir`: from its own trace columns and
/// `structure.csv` (every output) when it has them, else from `snapshots` (measured here
/// when `None`; see [`measure`]).
pub fn run_curves(dir: &Path, snapshots: Option<&[SnapshotStructure]>) -> Result<Curves, Error> {
    let dim = run_scene(dir)?.lattice().dim;
    let (mut c, own) = curves::from_trace(&dir.join("trace.csv"), dim)?;
    let structure = dir.join("structure.csv");
    if own && structure.is_file() {
        c.structure = curves::read_structure(&structure)?;
        return Ok(c);
    }
    let measured;
    let snaps = match snapshots {
        Some(s) => s,
        None => match measure(dir) {
            Ok(s) => {
                measured = s;
                &measured
            }
            // With its own observables, a run without snapshots just has no S(k).
            Err(Error::Refused(Refusal::Analysis(AnalysisProblem::NoSnapshots(_)))) if own => {
                return Ok(c)
            }
            Err(e) => return Err(e),
        },
    };
    curves::add_snapshots(
        &mut c,
        snaps.iter().map(|s| (s.index, s.t, &s.coarsening)),
        own,
    );
    Ok(c)
}

/// `structure.csv`: `t,k,S,count`.
pub fn structure_csv(snapshots: &[SnapshotStructure]) -> String {
    let mut text = format!("{STRUCTURE_HEADER}\n");
    for s in snapshots {
        push_rows(&mut text, s.t, &s.coarsening.structure);
    }
    text
}

/// `domains.csv`: `t,k1,k2,L1,L2,interface_density,domains`, empty cells where an
/// observable does not exist.
pub fn domains_csv(snapshots: &[SnapshotStructure]) -> String {
    let mut text = String::from("t,k1,k2,L1,L2,interface_density,domains\n");
    for s in snapshots {
        let co = &s.coarsening;
        text.push_str(&fmt_f64(s.t));
        match co.moments() {
            Some(m) => {
                for v in [m.k1, m.k2, m.l1(), m.l2()] {
                    text.push(',');
                    text.push_str(&fmt_f64(v));
                }
            }
            None => text.push_str(",,,,"),
        }
        text.push(',');
        if let Some(v) = co.interface_density {
            text.push_str(&fmt_f64(v));
        }
        text.push(',');
        if let Some(n) = co.domains {
            text.push_str(&n.to_string());
        }
        text.push('\n');
    }
    text
}

/// Draws `domains.png`; false (nothing drawn) when no snapshot at `t > 0` has a domain
/// size.
fn draw(path: &Path, title: &str, snapshots: &[SnapshotStructure]) -> Result<bool, Error> {
    let at = |f: fn(&crate::physics::structure::Moments) -> f64| -> Vec<(f64, f64)> {
        snapshots
            .iter()
            .filter(|s| s.t > 0.0)
            .filter_map(|s| s.coarsening.moments().map(|m| (s.t, f(&m))))
            .filter(|p| p.1.is_finite() && p.1 > 0.0)
            .collect()
    };
    let l1 = at(|m| m.l1());
    let l2 = at(|m| m.l2());
    let (Some(&first), Some(&last)) = (l1.first(), l1.last()) else {
        return Ok(false);
    };
    // A t^(1/3) guide through the last L1, over the times shown.
    let (guide, (lo, hi)) = figures::cube_root_guide(&l1, &l2);
    // Padded ranges: a log axis spanning less than a decade gets no tick labels.
    let mut frame = Frame::new(title, Axis::log("t"), Axis::log("domain size (length)"));
    frame.x.range = Some((first.0 / 1.5, last.0 * 1.5));
    frame.y.range = Some((lo / 2.0, hi * 2.0));
    let series = [
        Series {
            label: "L1 = 2 pi / k1".into(),
            points: l1,
            style: Style::LineAndMarkers,
        },
        Series {
            label: "L2 = 2 pi / sqrt(k2)".into(),
            points: l2,
            style: Style::LineAndMarkers,
        },
        Series::line("t^(1/3)", guide),
    ];
    plot(path, &frame, &series)?;
    Ok(true)
}

/// Analyses the run in `dir`: refuses earlier analysis files unless `force`, measures
/// every snapshot, then writes `structure.csv`, `domains.csv` and `domains.png` into
/// `dir/analysis/`, each atomically, and draws the coarsening, collapse and relaxation
/// pictures there from [`run_curves`] (a picture of an earlier analysis is removed when
/// there is nothing to draw).
pub fn analyze(dir: &Path, force: bool) -> Result<Analysis, Error> {
    if !dir.is_dir() {
        return Err(refuse(AnalysisProblem::NotARun {
            dir: dir.to_path_buf(),
            error: if dir.exists() {
                std::io::Error::new(std::io::ErrorKind::NotADirectory, "not a directory")
            } else {
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such directory")
            },
        }));
    }
    let out = dir.join(ANALYSIS_DIR);
    // Replacing an analysis writes the run's directory: one writer at a time (a run still
    // writing it, or another analysis, holds its lock).
    let _lock = match force {
        true => Some(crate::io::lock::DirLock::acquire(dir)?),
        false => None,
    };
    if !force {
        if let Some(p) = ANALYSIS_OUTPUTS
            .iter()
            .map(|n| out.join(n))
            .find(|p| p.exists())
        {
            return Err(refuse(AnalysisProblem::Exists(p)));
        }
    }
    let snapshots = measure(dir)?;
    std::fs::create_dir_all(&out)
        .map_err(|e| Error::io(format!("creating {}", out.display()), e))?;
    write_atomic(
        &out.join("structure.csv"),
        structure_csv(&snapshots).as_bytes(),
    )?;
    write_atomic(&out.join("domains.csv"), domains_csv(&snapshots).as_bytes())?;
    let png = out.join("domains.png");
    let name = run_scene(dir)?.scene().name.clone();
    let picture = draw(&png, &format!("{name}: domain size"), &snapshots)?;
    if !picture && png.exists() {
        std::fs::remove_file(&png)
            .map_err(|e| Error::io(format!("removing {}", png.display()), e))?;
    }
    let curves = run_curves(dir, Some(&snapshots))?;
    let (pictures, _) = figures::draw_all(&out, &name, &curves, None, None)?;
    Ok(Analysis {
        snapshots,
        picture,
        pictures,
    })
}
