//! Why an input a run reads cannot be used: a checkpoint, a run or study directory, a
//! snapshot, or the ranks a run was started on. Each names the path, row or field.

use super::{SceneError, Unphysical};
use std::fmt;
use std::path::PathBuf;

/// Why the checkpoint of a run directory cannot be used.
#[derive(Debug)]
pub enum CheckpointProblem {
    /// It cannot be read.
    Unreadable(std::io::Error),
    /// It is not a whole checkpoint (truncated, or not demix's).
    Malformed(String),
    /// Written by another checkpoint format.
    Format {
        /// The file's format.
        found: u32,
        /// This demix's format.
        expected: u32,
    },
    /// Its checksum does not match its contents.
    Checksum,
    /// It belongs to another scene than the directory's `scene.json`.
    OtherScene,
    /// Its state has the wrong length.
    Unknowns {
        /// Unknowns in the checkpoint.
        found: usize,
        /// Unknowns of the scene.
        expected: usize,
    },
    /// Its state leaves the physical domain.
    Unphysical(Unphysical),
}

impl fmt::Display for CheckpointProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckpointProblem::Unreadable(e) => write!(f, "{e}"),
            CheckpointProblem::Malformed(e) => write!(f, "not a whole checkpoint ({e})"),
            CheckpointProblem::Format { found, expected } => {
                write!(f, "format {found} is not {expected}")
            }
            CheckpointProblem::Checksum => {
                f.write_str("its checksum does not match its contents (corrupt or edited)")
            }
            CheckpointProblem::OtherScene => {
                f.write_str("it belongs to another scene than this directory's scene.json")
            }
            CheckpointProblem::Unknowns { found, expected } => {
                write!(f, "it holds {found} unknowns, the scene has {expected}")
            }
            CheckpointProblem::Unphysical(e) => write!(f, "its state is not physical: {e}"),
        }
    }
}

/// Why a run directory cannot be resumed.
#[derive(Debug)]
pub enum ResumeProblem {
    /// No readable `scene.json` in the run directory `dir`.
    NoScene {
        /// The run directory.
        dir: PathBuf,
        /// Why it cannot be read.
        error: std::io::Error,
    },
    /// The run in `dir` has written all its outputs.
    Complete(PathBuf),
    /// The checkpoint at `path` cannot be used.
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// Why.
        problem: CheckpointProblem,
    },
    /// The trace at `path` cannot be read.
    TraceUnreadable {
        /// The trace file.
        path: PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// The trace at this path does not start with demix's header.
    TraceHeader(PathBuf),
    /// The trace holds fewer rows than the checkpoint expects.
    TraceRows {
        /// The trace file.
        path: PathBuf,
        /// Rows it holds.
        found: usize,
        /// Rows the checkpoint expects.
        expected: usize,
    },
}

impl fmt::Display for ResumeProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ResumeProblem::NoScene { dir, error } => write!(
                f,
                "cannot resume {}: no readable scene.json ({error})",
                dir.display()
            ),
            ResumeProblem::Complete(dir) => write!(
                f,
                "the run in {} is complete; there is nothing to resume",
                dir.display()
            ),
            ResumeProblem::Checkpoint { path, problem } => {
                write!(f, "cannot resume from {}: {problem}", path.display())
            }
            ResumeProblem::TraceUnreadable { path, error } => {
                write!(f, "cannot resume: {} ({error})", path.display())
            }
            ResumeProblem::TraceHeader(path) => write!(
                f,
                "cannot resume: {} does not start with demix's header",
                path.display()
            ),
            ResumeProblem::TraceRows {
                path,
                found,
                expected,
            } => write!(
                f,
                "cannot resume: {} holds {found} rows, the checkpoint expects {expected}",
                path.display()
            ),
        }
    }
}

/// Why a directory cannot be analysed by `demix analyze` (each names the path).
#[derive(Debug)]
pub enum AnalysisProblem {
    /// `dir` is missing, not a directory, or holds no readable `scene.json`.
    NotARun {
        /// The directory given.
        dir: PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// The run's `scene.json` is not a valid scene.
    Scene {
        /// The scene file.
        path: PathBuf,
        /// Why.
        error: SceneError,
    },
    /// The run's `trace.csv` cannot be read, or a row has no time.
    Trace {
        /// The trace file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The run's `snapshots/` holds no `NNNN.csv`, `NNNN.npy` or `NNNN.vti`.
    NoSnapshots(PathBuf),
    /// One output index has both an npy and a vti snapshot: which is the run's is unclear.
    Ambiguous {
        /// The output index.
        index: usize,
        /// The snapshot files of that index.
        files: Vec<PathBuf>,
    },
    /// A snapshot's output index has no row in the trace, so no time.
    NoTime {
        /// The snapshot.
        path: PathBuf,
        /// Its output index.
        index: usize,
        /// Data rows in the trace.
        rows: usize,
    },
    /// An analysis file of an earlier `demix analyze` is in the way (no `--force`).
    Exists(PathBuf),
}

impl fmt::Display for AnalysisProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AnalysisProblem::NotARun { dir, error } => write!(
                f,
                "{} is not a run directory: no readable scene.json ({error}); allowed: the \
                 output directory of `demix run`",
                dir.display()
            ),
            AnalysisProblem::Scene { path, error } => {
                write!(f, "{}: not a valid scene: {error}", path.display())
            }
            AnalysisProblem::Trace { path, message } => {
                write!(f, "cannot read the trace {}: {message}", path.display())
            }
            AnalysisProblem::NoSnapshots(dir) => write!(
                f,
                "{} holds no snapshot NNNN.csv, NNNN.npy or NNNN.vti; allowed: a run with \
                 run.snapshots >= 1",
                dir.display()
            ),
            AnalysisProblem::Ambiguous { index, files } => write!(
                f,
                "output {index} has two binary snapshots ({}); allowed: one of NNNN.npy or \
                 NNNN.vti per output (remove the one that is not the run's)",
                files
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            AnalysisProblem::NoTime { path, index, rows } => write!(
                f,
                "snapshot {} is output {index}, but the trace has {rows} rows (no time for it)",
                path.display()
            ),
            AnalysisProblem::Exists(path) => write!(
                f,
                "{} exists; pass --force to replace the earlier analysis",
                path.display()
            ),
        }
    }
}

/// Why a snapshot (CSV, npy or vti) cannot be a run's initial state (each names the row,
/// particle or header field), or a CSV file demix wrote cannot be read back.
#[derive(Debug)]
pub enum SnapshotProblem {
    /// The CSV reader failed.
    Csv(String),
    /// The file cannot be opened or read.
    Unreadable(std::io::Error),
    /// The file's extension is not that of a snapshot format.
    Extension,
    /// The header of an npy or vti file is not one demix reads.
    Header {
        /// `npy` or `vti`.
        format: &'static str,
        /// What is wrong, and what is allowed.
        what: String,
    },
    /// The array's shape (npy) or the grid's extent (vti) is not this scene's lattice.
    Shape {
        /// `shape` or `WholeExtent`.
        what: &'static str,
        /// As the file gives it.
        found: String,
        /// What this scene's lattice needs.
        expected: String,
    },
    /// The data holds another number of bytes than the header declares.
    Length {
        /// Bytes the header declares.
        expected: u64,
        /// Bytes the file holds.
        found: u64,
    },
    /// The vti grid's `Origin` or `Spacing` is not this scene's lattice.
    Grid {
        /// `Origin` or `Spacing`.
        what: &'static str,
        /// As the file gives it.
        found: String,
        /// What this scene's lattice has.
        expected: String,
    },
    /// A vti snapshot has no point-data array of this name.
    NoArray(&'static str),
    /// A column is missing.
    NoColumn(&'static str),
    /// It holds another number of particles than the scene.
    Count {
        /// Rows in the snapshot.
        found: usize,
        /// Particles of the scene.
        expected: usize,
    },
    /// A field does not parse as a number.
    Bad {
        /// 1-based line of the file.
        line: usize,
        /// The column.
        column: &'static str,
    },
    /// A particle index out of range or repeated.
    Index {
        /// 1-based line of the file.
        line: usize,
        /// The index given.
        index: usize,
        /// Particles of the scene.
        particles: usize,
    },
    /// A particle sits elsewhere than on this scene's lattice.
    Position {
        /// The particle.
        particle: usize,
        /// The axis column (`px`, `py`, `pz`).
        axis: &'static str,
        /// Where the snapshot puts it.
        found: f64,
        /// Where the scene puts it.
        expected: f64,
    },
    /// A particle's state is not physical: `x` outside (0, 1), or `x` or `U` not finite.
    State {
        /// The particle.
        particle: usize,
        /// The column, `x` or `U`.
        column: &'static str,
        /// Its value.
        value: f64,
    },
    /// Its `T` column disagrees with `T(x, U)` of this scene's fluid.
    Temperature {
        /// The particle.
        particle: usize,
        /// `T` in the snapshot.
        found: f64,
        /// `T(x, U)` of the scene.
        expected: f64,
    },
    /// A particle has no row.
    Missing {
        /// The particle.
        particle: usize,
        /// Particles of the scene.
        particles: usize,
    },
}

impl fmt::Display for SnapshotProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use crate::number::fmt_f64;
        match self {
            SnapshotProblem::Csv(e) => write!(f, "{e}"),
            SnapshotProblem::Unreadable(e) => write!(f, "{e}"),
            SnapshotProblem::Extension => f.write_str(
                "not a snapshot file name; allowed: a name ending in .csv, .npy or .vti",
            ),
            SnapshotProblem::Header { format, what } => write!(f, "bad {format} header: {what}"),
            SnapshotProblem::Shape {
                what,
                found,
                expected,
            } => write!(
                f,
                "its {what} is {found}, but this scene's lattice needs {expected}; the snapshot \
                 was written on another lattice (dim or particles_per_side)"
            ),
            SnapshotProblem::Length { expected, found } if found < expected => write!(
                f,
                "truncated: {found} bytes of data where its header declares {expected}"
            ),
            SnapshotProblem::Length { expected, found } => write!(
                f,
                "{} bytes after the {expected} bytes of data its header declares",
                found - expected
            ),
            SnapshotProblem::Grid {
                what,
                found,
                expected,
            } => write!(
                f,
                "its {what} is {found}, but this scene's lattice has {expected}; the snapshot \
                 was written on another lattice (box or particles_per_side)"
            ),
            SnapshotProblem::NoArray(name) => write!(f, "no point-data array `{name}`"),
            SnapshotProblem::NoColumn(c) => write!(f, "no column `{c}`"),
            SnapshotProblem::Count { found, expected } => write!(
                f,
                "it holds {found} particles, but the scene has {expected} particles (particle {} \
                 is {})",
                found.min(expected),
                if found < expected {
                    "missing"
                } else {
                    "out of range"
                }
            ),
            SnapshotProblem::Bad { line, column } => write!(f, "row {line}: bad `{column}`"),
            SnapshotProblem::State {
                particle,
                column,
                value,
            } => write!(
                f,
                "particle {particle} has {column} = {}; allowed: {}",
                fmt_f64(*value),
                if *column == "x" {
                    "a mass fraction in (0, 1)"
                } else {
                    "a finite energy"
                }
            ),
            SnapshotProblem::Index {
                line,
                index,
                particles,
            } => write!(
                f,
                "row {line}: particle index {index} is out of range or repeated (the scene has \
                 {particles} particles)"
            ),
            SnapshotProblem::Position {
                particle,
                axis,
                found,
                expected,
            } => write!(
                f,
                "particle {particle} is at {axis} = {found}, but this scene puts it at {}; the \
                 snapshot was written on another lattice (box or particles_per_side)",
                fmt_f64(*expected)
            ),
            SnapshotProblem::Temperature {
                particle,
                found,
                expected,
            } => write!(
                f,
                "particle {particle} has T = {found} in the snapshot but T(x, U) = {} with this \
                 scene's fluid; the snapshot was written with other fluid parameters",
                fmt_f64(*expected)
            ),
            SnapshotProblem::Missing {
                particle,
                particles,
            } => write!(
                f,
                "particle {particle} is missing (the scene has {particles} particles)"
            ),
        }
    }
}

/// Why the directory of a study of many runs (`demix ensemble`, `demix relaxation`)
/// cannot be used (each names the path).
#[derive(Debug)]
pub enum StudyProblem {
    /// `dir` holds a study of another scene: its scene file differs from this one in more
    /// than the key the study varies.
    OtherScene {
        /// The study directory.
        dir: PathBuf,
        /// Its scene file.
        file: PathBuf,
    },
    /// `dir` is not empty but holds no study scene file of this command.
    NotAStudy {
        /// The study directory.
        dir: PathBuf,
        /// The scene file it would have.
        file: String,
    },
    /// A run directory of the study holds a run of another scene.
    OtherRun {
        /// The run directory.
        dir: PathBuf,
    },
    /// A run of the study does not match the others (its output times or shells).
    Inconsistent {
        /// The run directory.
        dir: PathBuf,
        /// What differs.
        what: &'static str,
    },
    /// A study output differs from what would be written now (no `--force`).
    Exists(PathBuf),
}

impl fmt::Display for StudyProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StudyProblem::OtherScene { dir, file } => write!(
                f,
                "`--out` = {}: it holds a study of another scene ({} differs); allowed: an \
                 empty or new directory, or the one made by the same command",
                dir.display(),
                file.display()
            ),
            StudyProblem::NotAStudy { dir, file } => write!(
                f,
                "`--out` = {}: not empty and without {file}, so not a directory this command \
                 made; allowed: an empty or new directory, or the one made by the same command",
                dir.display()
            ),
            StudyProblem::OtherRun { dir } => write!(
                f,
                "{} holds a run of another scene than the study's; remove it or choose another \
                 --out",
                dir.display()
            ),
            StudyProblem::Inconsistent { dir, what } => write!(
                f,
                "the run in {}: {what}; it does not belong with the study's other runs",
                dir.display()
            ),
            StudyProblem::Exists(path) => write!(
                f,
                "{} exists and would change; pass --force to replace it",
                path.display()
            ),
        }
    }
}

/// Why a run cannot be distributed over the ranks it was started on.
#[derive(Clone, Debug, PartialEq)]
pub enum DistributedProblem {
    /// No cut of the lattice over the ranks gives every rank the halo the kernel needs
    /// along each cut axis (slabs; in 3D pencils too).
    ThinSlab {
        /// Ranks the run was started on.
        ranks: usize,
        /// The lattice side.
        side: usize,
        /// Space dimension.
        dim: usize,
        /// Ghost layers each rank needs on each side of a cut axis.
        halo: usize,
        /// The most ranks this lattice allows (`side / halo`, squared in 3D).
        max_ranks: usize,
    },
    /// The scene's integrator does not run distributed (yet).
    Method {
        /// Ranks the run was started on.
        ranks: usize,
        /// The integrator asked for, as the scene names it.
        method: String,
        /// What does run distributed, or what the method needs.
        allowed: String,
    },
    /// Launched by an MPI launcher, but there is no MPI world (its reason).
    NoWorld(String),
    /// Another rank failed; it reports why.
    OtherRank,
}

impl fmt::Display for DistributedProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DistributedProblem::ThinSlab {
                ranks,
                side,
                dim,
                halo,
                max_ranks,
            } => {
                let per_axis = side / halo.max(&1);
                write!(
                    f,
                    "cannot split a lattice of side {side} over {ranks} ranks: each rank needs \
                     at least {halo} layers (the kernel's reach, its halo) along each axis it \
                     is cut along, so allowed: at most {per_axis} ranks as slabs"
                )?;
                if *dim == 3 {
                    write!(
                        f,
                        ", or as pencils a product of two factors each at most {per_axis} \
                         (at most {max_ranks} ranks for this lattice)"
                    )?;
                }
                Ok(())
            }
            DistributedProblem::Method {
                ranks,
                method,
                allowed,
            } => write!(
                f,
                "solver {method} does not run on {ranks} ranks; allowed: {allowed}"
            ),
            DistributedProblem::NoWorld(why) => write!(f, "{why}"),
            DistributedProblem::OtherRank => {
                write!(f, "another rank of this run failed (rank 0 says why)")
            }
        }
    }
}
