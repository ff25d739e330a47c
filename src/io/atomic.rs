//! Atomic writes: a file is written to a temporary name beside its target, synced, and
//! renamed, so a reader never sees half of it.

use crate::error::{Error, Refusal};
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// Writes `bytes` to `path` atomically: temporary file, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Writes to `path` atomically what `fill` writes into the (buffered) temporary file, so a
/// large output is streamed, not first assembled in memory.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), Error> {
    let tmp = path.with_extension(match path.extension() {
        Some(e) => format!("{}.tmp", e.to_string_lossy()),
        None => "tmp".into(),
    });
    let what = || format!("writing {}", path.display());
    let f = std::fs::File::create(&tmp).map_err(|e| Error::io(what(), e))?;
    let mut w = std::io::BufWriter::new(f);
    fill(&mut w).map_err(|e| Error::io(what(), e))?;
    let f = w
        .into_inner()
        .map_err(|e| Error::io(what(), e.into_error()))?;
    f.sync_all().map_err(|e| Error::io(what(), e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| Error::io(what(), e))
}

/// Writes `value` as pretty JSON with a final newline to `path`, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), Error> {
    let text = serde_json::to_string_pretty(value).expect("demix's outputs serialise") + "\n";
    write_atomic(path, text.as_bytes())
}

/// Makes `dir` (and its parents) a directory demix can write into, or refuses it: a path
/// that is a file, or one that cannot be created or written (a read-only mount, `/proc`).
pub fn writable_dir(dir: &Path) -> Result<(), Error> {
    refuse_non_directory(dir)?;
    let refuse = |error| Refusal::OutputDir {
        dir: dir.to_path_buf(),
        error,
    };
    std::fs::create_dir_all(dir).map_err(refuse)?;
    // Creating a directory that exists succeeds on a read-only mount: probe a write.
    let probe = dir.join(".demix-write-probe");
    std::fs::write(&probe, b"").map_err(refuse)?;
    std::fs::remove_file(&probe).map_err(refuse)?;
    Ok(())
}

/// Refuses an output directory that demix could not create or write, without creating
/// it: a probe file is written and removed in `dir` if it exists, else in its nearest
/// existing ancestor (where `dir` would be created). For a command that does its work
/// before it makes its directory, so that an unusable `--out` is refused before the work.
pub fn refuse_unwritable(dir: &Path) -> Result<(), Error> {
    refuse_non_directory(dir)?;
    let refuse = |error| Refusal::OutputDir {
        dir: dir.to_path_buf(),
        error,
    };
    let absolute = std::path::absolute(dir).map_err(refuse)?;
    let Some(base) = absolute.ancestors().find(|a| a.exists()) else {
        return Ok(());
    };
    if !base.is_dir() {
        // A file where a parent directory would be: creating `dir` fails as it will later.
        return std::fs::create_dir_all(dir).map_err(|e| refuse(e).into());
    }
    // A name of this process and call alone: demix runs may probe one parent at once.
    static PROBES: AtomicU64 = AtomicU64::new(0);
    let k = PROBES.fetch_add(1, Ordering::Relaxed);
    let probe = base.join(format!(".demix-write-probe.{}.{k}", std::process::id()));
    std::fs::write(&probe, b"").map_err(refuse)?;
    std::fs::remove_file(&probe).map_err(refuse)?;
    Ok(())
}

/// Refuses an output path that exists but is not a directory (a file is in the way).
pub fn refuse_non_directory(dir: &Path) -> Result<(), Error> {
    if dir.exists() && !dir.is_dir() {
        return Err(Refusal::OutputDir {
            dir: dir.to_path_buf(),
            error: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "a file is in the way, not a directory",
            ),
        }
        .into());
    }
    Ok(())
}
