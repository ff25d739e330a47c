//! A CSV file that grows by appending: the trace and the run's structure factor.
//!
//! Its first write puts the whole file (header and any lines kept from a resumed run) in
//! place atomically; every later write appends the new lines and syncs them, so an output
//! costs the same however many came before. Lines cut short by a crash lie after the lines
//! the last checkpoint counts, and a resume drops them.

use crate::error::{Error, Refusal, ResumeProblem};
use crate::io::atomic::write_atomic;
use std::io::Write;
use std::path::Path;

/// An append-only CSV file being written.
#[derive(Debug)]
pub struct AppendCsv {
    /// Text not yet in the file: the whole file before the first write, then new lines.
    pending: String,
    /// Whether the file holds everything up to `pending`.
    started: bool,
}

impl AppendCsv {
    /// A new file with this header line (no newline).
    pub fn new(header: &str) -> Self {
        AppendCsv {
            pending: format!("{header}\n"),
            started: false,
        }
    }

    /// The text of the file at `path` when its first line is `header`: the lines after
    /// the header. Refuses (for a resume) an unreadable file or another header.
    pub fn read_lines(path: &Path, header: &str) -> Result<Vec<String>, Error> {
        let refuse = |problem| Error::Refused(Refusal::Resume(problem));
        let text = std::fs::read_to_string(path).map_err(|error| {
            refuse(ResumeProblem::TraceUnreadable {
                path: path.to_path_buf(),
                error,
            })
        })?;
        let mut lines = text.lines();
        if lines.next().unwrap_or_default() != header {
            return Err(refuse(ResumeProblem::TraceHeader(path.to_path_buf())));
        }
        Ok(lines.map(str::to_string).collect())
    }

    /// A file with this header whose first lines are `kept` (from [`Self::read_lines`]):
    /// its first write replaces the file with them, dropping whatever came after.
    pub fn resumed(header: &str, kept: &[String]) -> Self {
        let mut f = AppendCsv::new(header);
        for l in kept {
            f.line(l);
        }
        f
    }

    /// Appends one line (without its newline) to what is pending.
    pub fn line(&mut self, text: &str) {
        self.pending.push_str(text);
        self.pending.push('\n');
    }

    /// The pending text: the whole file before its first write, then the lines since.
    pub fn pending(&self) -> &str {
        &self.pending
    }

    /// The pending text, to append to directly (each line ending in a newline).
    pub fn pending_mut(&mut self) -> &mut String {
        &mut self.pending
    }

    /// Brings the file at `path` up to date: the whole file atomically the first time,
    /// then the lines pushed since, appended and synced.
    pub fn write(&mut self, path: &Path) -> Result<(), Error> {
        if self.started {
            let what = || format!("appending to {}", path.display());
            let mut f = std::fs::OpenOptions::new()
                .append(true)
                .open(path)
                .map_err(|e| Error::io(what(), e))?;
            f.write_all(self.pending.as_bytes())
                .map_err(|e| Error::io(what(), e))?;
            f.sync_data().map_err(|e| Error::io(what(), e))?;
        } else {
            write_atomic(path, self.pending.as_bytes())?;
            self.started = true;
        }
        self.pending.clear();
        Ok(())
    }
}
