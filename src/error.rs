//! Errors, each with the exit status the command line gives it.

use std::fmt;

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

/// Any failure of a command.
#[derive(Debug)]
pub enum Error {
    /// Invalid input (exit status 2).
    Scene(SceneError),
    /// Refused for a reason the user can change, e.g. an existing output dir (exit status 2).
    Refused(String),
    /// The integration left the physical domain (exit status 1).
    Unphysical {
        /// What happened.
        what: Unphysical,
        /// When.
        t: f64,
    },
    /// File or system failure (exit status 1).
    Io(String, std::io::Error),
    /// Anything else that went wrong during a run (exit status 1).
    Run(String),
    /// Stopped by SIGINT or SIGTERM after writing a checkpoint (exit status 130).
    Interrupted {
        /// Time of the checkpoint.
        t: f64,
        /// The run's directory.
        dir: std::path::PathBuf,
    },
}

impl Error {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Scene(_) | Error::Refused(_) => 2,
            Error::Interrupted { .. } => 130,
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
            Error::Refused(m) => write!(f, "{m}"),
            Error::Unphysical { what, t } => write!(f, "{what} at t = {t}"),
            Error::Io(what, e) => write!(f, "{what}: {e}"),
            Error::Run(m) => write!(f, "{m}"),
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
