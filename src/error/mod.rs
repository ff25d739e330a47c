//! Errors, each with the exit status the command line gives it.

use std::fmt;
use std::path::PathBuf;

mod problems;

pub use problems::{
    AnalysisProblem, CheckpointProblem, DistributedProblem, ResumeProblem, SnapshotProblem,
    StudyProblem,
};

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
        // A command-line option (`--seeds`, `--set`) is not part of the scene.
        let what = if self.key.starts_with("--") {
            "invalid argument"
        } else {
            "invalid scene"
        };
        write!(
            f,
            "{what}: `{}` = {}; allowed: {}",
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
    /// The memory the scene needs (an upper bound) exceeds what the machine has.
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
        /// Runs at once (a study's children running side by side; 1 otherwise).
        runs: usize,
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
                runs,
            } => {
                let ranks = if *ranks_here > 1 {
                    format!(
                        " for its {ranks_here} ranks on this machine (each rank holds its slab, \
                         rank 0 the whole state besides)"
                    )
                } else {
                    String::new()
                };
                let runs = if *runs > 1 {
                    format!(", {runs} runs at once (--jobs)")
                } else {
                    String::new()
                };
                write!(
                    f,
                    "the scene needs {:.2} GB of memory{ranks}{runs} (an upper bound; {particles} \
                     particles with {neighbours} neighbours each; `demix check` itemises it) and \
                     this machine has {:.2} GB available; allowed: a scene that fits (fewer \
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
