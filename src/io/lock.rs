//! One writer per run directory: an advisory lock on the directory itself (`flock` on its
//! descriptor), held while a process writes it.
//!
//! The kernel releases the lock when the process ends, however it ends (a SIGKILLed run
//! leaves nothing stale), and the lock needs nothing written into the directory, so a
//! read-only directory can be locked too. The holder writes its pid into `.demix.lock`
//! where it can, for a second writer's refusal to name it.

use crate::error::{Error, Refusal};
use std::fs::File;
use std::path::{Path, PathBuf};

/// The file naming the lock's holder.
pub const PID_FILE: &str = ".demix.lock";

/// The lock on a directory, held until dropped (or the process ends).
#[derive(Debug)]
pub struct DirLock {
    _dir: File,
    path: PathBuf,
}

impl DirLock {
    /// Locks the existing directory `dir` for this process, or refuses (exit status 2)
    /// naming it and, when it can tell, the holder's pid.
    pub fn acquire(dir: &Path) -> Result<DirLock, Error> {
        let f = File::open(dir).map_err(|e| Error::io(format!("opening {}", dir.display()), e))?;
        match f.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let pid = std::fs::read_to_string(dir.join(PID_FILE))
                    .ok()
                    .and_then(|t| t.trim().parse().ok());
                return Err(Refusal::Locked {
                    dir: dir.to_path_buf(),
                    pid,
                }
                .into());
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(Error::io(format!("locking {}", dir.display()), e))
            }
        }
        // Best effort: a read-only directory is locked all the same, without a name.
        let _ = std::fs::write(dir.join(PID_FILE), format!("{}\n", std::process::id()));
        Ok(DirLock {
            _dir: f,
            path: dir.to_path_buf(),
        })
    }

    /// The locked directory.
    pub fn dir(&self) -> &Path {
        &self.path
    }
}

impl Drop for DirLock {
    /// Removes the pid file (best effort; the lock itself goes with the descriptor).
    fn drop(&mut self) {
        let file = self.path.join(PID_FILE);
        let ours = std::fs::read_to_string(&file)
            .is_ok_and(|t| t.trim() == std::process::id().to_string());
        if ours {
            let _ = std::fs::remove_file(file);
        }
    }
}

/// Whether the directory `dir` holds anything but its lock's pid file (a directory a
/// refused or ended writer left only that in counts as empty).
pub fn holds_anything(dir: &Path) -> Result<bool, Error> {
    let entries =
        std::fs::read_dir(dir).map_err(|e| Error::io(format!("reading {}", dir.display()), e))?;
    Ok(entries.flatten().any(|e| e.file_name() != PID_FILE))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A second lock of the same directory in the same process is refused (flock locks
    /// belong to the open file, so a second open conflicts), and taken once the first
    /// is dropped.
    #[test]
    fn a_second_lock_is_refused_until_the_first_is_dropped() {
        let d = tempfile::TempDir::new().unwrap();
        let first = DirLock::acquire(d.path()).unwrap();
        let e = DirLock::acquire(d.path()).unwrap_err().to_string();
        assert!(e.contains(&d.path().display().to_string()), "{e}");
        assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
        drop(first);
        assert!(DirLock::acquire(d.path()).is_ok());
    }
}
