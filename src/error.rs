//! Errors, each with the exit status the command line gives it.

use std::fmt;
use std::path::PathBuf;

/// An invalid scene or command-line value: names the key, the value and what is allowed.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneError {
    /// Dotted key, e.g. `lattice.overlap`.
    pub key: String,
    /// The offending value as given.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

impl SceneError {
    /// An error for `key = value`, which must be `allowed`.
    pub fn new(key: &str, value: impl Into<String>, allowed: impl Into<String>) -> Self {
        SceneError {
            key: key.to_string(),
            value: value.into(),
            allowed: allowed.into(),
        }
    }
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid scene: `{}` = {}; allowed: {}",
            self.key, self.value, self.allowed
        )
    }
}

impl std::error::Error for SceneError {}

/// A state that left the physical domain `0 < x < 1`, `T > 0`, or became non-finite.
#[derive(Clone, Debug, PartialEq)]
pub struct Unphysical {
    /// Particle index.
    pub particle: usize,
    /// Its mass fraction.
    pub x: f64,
    /// Its temperature.
    pub temperature: f64,
}

impl fmt::Display for Unphysical {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (x, t) = (self.x, self.temperature);
        if !(t > 0.0) {
            write!(f, "temperature of particle {} fell to {t:e}", self.particle)
        } else if !(x > 0.0 && x < 1.0) {
            write!(
                f,
                "mass fraction of particle {} left (0, 1): x = {x:e}",
                self.particle
            )
        } else {
            write!(
                f,
                "state of particle {} is not finite (x = {x}, T = {t})",
                self.particle
            )
        }
    }
}

pub use crate::sundials::Integrator;
use crate::sundials::SetupError;

/// A failure of CVODE or IDA during a run.
#[derive(Clone, Debug, PartialEq)]
pub enum SolverError {
    /// The model could not be packaged for the solver (pattern, factorisation, ...).
    Problem(String),
    /// The solver refused its set-up.
    Setup {
        /// Which solver.
        solver: Integrator,
        /// What failed.
        message: SetupError,
    },
    /// The solver stopped with a failure flag.
    Stopped {
        /// Which solver.
        solver: Integrator,
        /// The time reached.
        t: f64,
        /// SUNDIALS' return flag name, e.g. `CV_TOO_MUCH_WORK`.
        flag: &'static str,
        /// What the callbacks and SUNDIALS said.
        detail: String,
    },
    /// CVODE reached its stop time before the requested output time.
    StopTime {
        /// Where CVODE stopped.
        t: f64,
        /// The output time asked for.
        target: f64,
    },
}

impl fmt::Display for SolverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SolverError::Problem(m) => write!(f, "{m}"),
            SolverError::Setup { solver, message } => write!(f, "setting up {solver}: {message}"),
            SolverError::Stopped {
                solver,
                t,
                flag,
                detail,
            } => write!(f, "{solver} stopped at t = {t} ({flag}): {detail}"),
            SolverError::StopTime { t, target } => write!(
                f,
                "CVODE stopped at its stop time t = {t} before t = {target}"
            ),
        }
    }
}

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

/// Which command refuses an existing output directory (the advice differs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputOf {
    /// `demix run`.
    Run,
    /// `demix study`.
    Study,
}

/// A request refused for a reason the user can change (exit status 2).
#[derive(Debug)]
pub enum Refusal {
    /// Even a lower bound of the memory the scene needs exceeds what the machine has.
    TooBig {
        /// The estimate, in bytes.
        needs: u64,
        /// Available memory, in bytes.
        available: u64,
        /// Particles of the scene.
        particles: u64,
        /// Neighbours per particle.
        neighbours: u64,
        /// Ranks of the run on this machine, each holding its slab (1 serially).
        ranks_here: usize,
    },
    /// The output directory (`--out`) cannot be created or written, or is not a directory.
    OutputDir {
        /// The directory.
        dir: PathBuf,
        /// What the system said.
        error: std::io::Error,
    },
    /// Another process is writing the directory (it holds its lock).
    Locked {
        /// The directory.
        dir: PathBuf,
        /// The holder's pid, where it could be read.
        pid: Option<u32>,
    },
    /// The output directory holds something already.
    OutputExists {
        /// The directory.
        dir: PathBuf,
        /// The command that would write into it.
        of: OutputOf,
    },
    /// The initial state leaves the physical domain.
    InitialState(Unphysical),
    /// IDA could not find a consistent start (its message).
    ConsistentStart(String),
    /// The RK4 stability estimate failed.
    Stability(Unphysical),
    /// The initial-state snapshot (`--init`) cannot be used.
    Snapshot {
        /// The snapshot file.
        path: PathBuf,
        /// Why.
        problem: SnapshotProblem,
    },
    /// The run directory cannot be resumed.
    Resume(ResumeProblem),
    /// The run directory cannot be analysed.
    Analysis(AnalysisProblem),
    /// The directory of a study of many runs cannot be used.
    Study(StudyProblem),
    /// The run cannot be distributed over its ranks.
    Distributed(DistributedProblem),
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refusal::TooBig {
                needs,
                available,
                particles,
                neighbours,
                ranks_here,
            } => {
                let ranks = if *ranks_here > 1 {
                    format!(
                        " for its {ranks_here} ranks on this machine (each rank holds its slab, \
                         rank 0 the whole state besides)"
                    )
                } else {
                    String::new()
                };
                write!(
                    f,
                    "the scene needs at least {:.1} GB of memory{ranks} ({particles} particles \
                     with {neighbours} neighbours each; `demix check` itemises it) and this \
                     machine has {:.1} GB available; allowed: a scene that fits (fewer \
                     particles, a smaller lattice.overlap, or solver.linear = gmres_fft)",
                    *needs as f64 / 1e9,
                    *available as f64 / 1e9
                )
            }
            Refusal::OutputDir { dir, error } => write!(
                f,
                "`--out` = {}: {error}; allowed: a directory demix can create and write",
                dir.display()
            ),
            Refusal::Locked { dir, pid } => write!(
                f,
                "{} is being written by another demix process{}; allowed: one writer at a \
                 time (wait for it to end, or write another directory)",
                dir.display(),
                pid.map_or(String::new(), |p| format!(" (pid {p})"))
            ),
            Refusal::OutputExists { dir, of } => write!(
                f,
                "output directory {} exists and is not empty; choose another with --out, or {}",
                dir.display(),
                match of {
                    OutputOf::Run => "pass --force to replace the outputs of the earlier run",
                    OutputOf::Study => "pass --force",
                }
            ),
            Refusal::InitialState(e) => write!(f, "the initial state is not physical: {e}"),
            Refusal::ConsistentStart(m) => write!(f, "{m}"),
            Refusal::Stability(e) => write!(f, "stability estimate failed: {e}"),
            Refusal::Snapshot { path, problem } => {
                write!(f, "reading snapshot {}: {problem}", path.display())
            }
            Refusal::Resume(problem) => write!(f, "{problem}"),
            Refusal::Analysis(problem) => write!(f, "{problem}"),
            Refusal::Study(problem) => write!(f, "{problem}"),
            Refusal::Distributed(problem) => write!(f, "{problem}"),
        }
    }
}

/// Any failure of a command.
#[derive(Debug)]
pub enum Error {
    /// Invalid input (exit status 2).
    Scene(SceneError),
    /// Refused for a reason the user can change, e.g. an existing output dir (exit status 2).
    Refused(Refusal),
    /// The integration left the physical domain (exit status 1).
    Unphysical {
        /// What happened.
        what: Unphysical,
        /// When.
        t: f64,
    },
    /// CVODE or IDA failed (exit status 1).
    Integrator(SolverError),
    /// The RK4 stability estimate failed (`demix check`, `demix study`; exit status 1).
    Stability(Unphysical),
    /// A snapshot was asked of an unphysical state (exit status 1).
    SnapshotState(Unphysical),
    /// The study's CVODE reference and its RK4 cross-check disagree (exit status 1).
    UntrustedReference {
        /// The RK4 step of the cross-check.
        dt: f64,
        /// Max difference in `x` at `t_end`.
        x: f64,
        /// Max difference in `T` at `t_end`.
        temperature: f64,
        /// The agreement asked for.
        tolerance: f64,
    },
    /// A picture could not be drawn or encoded (exit status 1).
    Picture {
        /// The picture file.
        path: PathBuf,
        /// What the drawing or encoding library said.
        message: String,
        /// Whether encoding (a PNG) or drawing (a plot) failed.
        encoding: bool,
    },
    /// A plot has no point to show (exit status 1).
    NothingToPlot,
    /// File or system failure (exit status 1).
    Io(String, std::io::Error),
    /// A CSV file demix wrote (a run's trace or snapshot, read back by `demix reproduce`)
    /// cannot be read (exit status 1).
    ReadBack {
        /// The file.
        path: PathBuf,
        /// Why.
        problem: SnapshotProblem,
    },
    /// The scaling report cannot be made from the bench's measurements.
    Report(ReportProblem),
    /// A child run of a study failed (exit status 1).
    RunFailed {
        /// Its run directory.
        dir: PathBuf,
        /// How it ended.
        message: String,
    },
    /// A study of many runs was stopped by SIGINT or SIGTERM (exit status 130); its runs
    /// wrote checkpoints.
    StudyInterrupted {
        /// The study directory.
        dir: PathBuf,
        /// Runs complete.
        finished: usize,
        /// Runs of the study.
        total: usize,
    },
    /// Stopped by SIGINT or SIGTERM after writing a checkpoint (exit status 130).
    Interrupted {
        /// Time of the checkpoint.
        t: f64,
        /// The run's directory.
        dir: PathBuf,
    },
}

impl Error {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Scene(_) | Error::Refused(_) => 2,
            Error::Interrupted { .. } | Error::StudyInterrupted { .. } => 130,
            _ => 1,
        }
    }

    /// An I/O error while doing `what` (e.g. "writing runs/e3/trace.csv").
    pub fn io(what: impl Into<String>, e: std::io::Error) -> Self {
        Error::Io(what.into(), e)
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Scene(e) => write!(f, "{e}"),
            Error::Report(r) => write!(f, "{r}"),
            Error::Refused(r) => write!(f, "{r}"),
            Error::Unphysical { what, t } => write!(f, "{what} at t = {t}"),
            Error::Integrator(e) => write!(f, "{e}"),
            Error::Stability(e) => write!(f, "stability estimate failed: {e}"),
            Error::SnapshotState(e) => write!(f, "snapshot of an unphysical state: {e}"),
            Error::UntrustedReference {
                dt,
                x,
                temperature,
                tolerance,
            } => write!(
                f,
                "the reference is not trustworthy: CVODE at rtol 1e-12 and RK4 at dt = {} differ \
                 by {x:e} in x and {temperature:e} in T at t_end (more than {tolerance:e}); \
                 shorten run.t_end or check the scene",
                crate::number::fmt_f64(*dt)
            ),
            Error::Picture {
                path,
                message,
                encoding,
            } => {
                let verb = if *encoding { "encoding" } else { "drawing" };
                write!(f, "{verb} {}: {message}", path.display())
            }
            Error::NothingToPlot => f.write_str("no successful point to plot"),
            Error::Io(what, e) => write!(f, "{what}: {e}"),
            Error::ReadBack { path, problem } => write!(f, "reading {}: {problem}", path.display()),
            Error::RunFailed { dir, message } => {
                write!(f, "the run in {} failed: {message}", dir.display())
            }
            Error::StudyInterrupted {
                dir,
                finished,
                total,
            } => write!(
                f,
                "interrupted with {finished} of {total} runs complete in {}; the others wrote \
                 checkpoints: run the same command again to continue",
                dir.display()
            ),
            Error::Interrupted { t, dir } => write!(
                f,
                "interrupted at t = {t}; a checkpoint is written: continue with `demix resume {}`",
                dir.display()
            ),
        }
    }
}

impl std::error::Error for Error {}

impl From<SceneError> for Error {
    fn from(e: SceneError) -> Self {
        Error::Scene(e)
    }
}

impl From<Refusal> for Error {
    fn from(r: Refusal) -> Self {
        Error::Refused(r)
    }
}

impl From<SolverError> for Error {
    fn from(e: SolverError) -> Self {
        Error::Integrator(e)
    }
}

/// Why `demix-maint scaling-report` cannot make its report.
#[derive(Debug)]
pub enum ReportProblem {
    /// No bench estimates under the criterion directory.
    NoEstimates(PathBuf),
    /// An estimates file is not in criterion's format.
    Format {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A memory-probe run of demix failed.
    Probe {
        /// The run.
        what: String,
        /// Its exit status.
        status: String,
        /// The peak memory seen, in bytes.
        peak: f64,
    },
    /// A child run of a report failed.
    Child {
        /// The run.
        what: String,
        /// Its exit status.
        status: String,
    },
    /// A child run's summary lacks what the report reads.
    Missing {
        /// What is missing, and where.
        what: String,
    },
}

impl fmt::Display for ReportProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReportProblem::NoEstimates(dir) => write!(
                f,
                "no benchmark estimates under {}: run `cargo bench --bench kernels` first",
                dir.display()
            ),
            ReportProblem::Format { path, message } => {
                write!(f, "{}: not criterion's format: {message}", path.display())
            }
            ReportProblem::Probe { what, status, peak } => {
                write!(f, "{what}: {status}, peak memory {peak} B")
            }
            ReportProblem::Child { what, status } => write!(f, "{what} failed: {status}"),
            ReportProblem::Missing { what } => write!(f, "no {what}"),
        }
    }
}
