//! One writer per run directory: while a process writes a run, a second `demix resume`,
//! `demix run --force` or `demix analyze --force` on it is refused (exit 2, naming the
//! directory and the holder's pid) and changes nothing; a SIGKILLed holder leaves no
//! stale lock; a directory nobody may write is locked all the same.

use demix::io::lock::DirLock;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// An RK4 run of some seconds with an output every 100 time units.
const RUN: &[&str] = &[
    "e3",
    "--set",
    "solver.method=rk4",
    "--set",
    "solver.dt=10",
    "--set",
    "run.t_end=20000",
    "--set",
    "run.outputs=200",
    "--set",
    "run.spacing=linear",
    "--set",
    "lattice.particles_per_side=32",
    "--set",
    "lattice.box=180",
    "--quiet",
];

fn demix() -> Command {
    Command::new(env!("CARGO_BIN_EXE_demix"))
}

fn start(out: &Path) -> Child {
    demix()
        .arg("run")
        .args(RUN)
        .arg("--out")
        .arg(out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn rows(out: &Path) -> usize {
    std::fs::read_to_string(out.join("trace.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

/// Waits until the run in `out` has written `n` outputs, failing if `child` ends first.
fn wait_rows(child: &mut Child, out: &Path, n: usize) {
    let t0 = Instant::now();
    while rows(out) < n {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(t0.elapsed() < Duration::from_secs(120), "no {n} outputs");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `out` must be a refusal with exit status 2 naming `dir` and, if given, the `pid`.
fn assert_locked(o: &Output, dir: &Path, pid: Option<u32>) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&dir.display().to_string()), "{err}");
    assert!(
        err.contains("being written by another demix process"),
        "{err}"
    );
    if let Some(pid) = pid {
        assert!(err.contains(&format!("(pid {pid})")), "{err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

/// The file names in `dir` and whether each is a directory, for "changed nothing". The
/// live run's own `*.tmp` files (an atomic write in flight) come and go; they are left out.
fn listing(dir: &Path) -> Vec<(String, bool)> {
    let mut v: Vec<(String, bool)> = std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            !e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".tmp")
        })
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                e.path().is_dir(),
            )
        })
        .collect();
    v.sort();
    v
}

/// The two cases of the issue on a live run: `demix resume` and `demix run --force` on
/// it are refused, naming the directory and the run's pid, and the run finishes as if
/// alone (its files stay; it exits 0 with every output). `analyze --force` likewise.
#[test]
fn a_second_writer_on_a_live_run_is_refused() {
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("r");
    let mut child = start(&out);
    wait_rows(&mut child, &out, 3);
    let pid = child.id();
    let before = listing(&out);

    let resumed = demix()
        .arg("resume")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    assert_locked(&resumed, &out, Some(pid));
    let forced = demix()
        .arg("run")
        .args(RUN)
        .arg("--force")
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_locked(&forced, &out, Some(pid));
    let analysed = demix()
        .args(["analyze", "--force"])
        .arg(&out)
        .output()
        .unwrap();
    assert_locked(&analysed, &out, Some(pid));
    assert!(out.join("scene.json").is_file() && out.join("checkpoint.bin").is_file());
    let after = listing(&out);
    assert!(
        before.iter().all(|f| after.contains(f)),
        "a refused writer removed files: {before:?} then {after:?}"
    );

    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(rows(&out), 201, "the first run lost outputs");
    assert!(
        !out.join(demix::io::lock::PID_FILE).exists(),
        "the ended run left its pid file"
    );
    // Ended, the directory is free: `analyze --force` now proceeds.
    let analysed = demix()
        .args(["analyze", "--force"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        analysed.status.success(),
        "{}",
        String::from_utf8_lossy(&analysed.stderr)
    );
}

/// A run killed by SIGKILL cannot release anything itself; the kernel drops its lock,
/// so the next `demix resume` proceeds (past the dead holder's pid file) to the end.
#[test]
fn a_killed_holder_leaves_no_stale_lock() {
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("r");
    let mut child = start(&out);
    wait_rows(&mut child, &out, 3);
    let pid = child.id();
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let left = std::fs::read_to_string(out.join(demix::io::lock::PID_FILE)).unwrap();
    assert_eq!(left.trim(), pid.to_string(), "the killed run's pid file");
    let r = demix()
        .arg("resume")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(rows(&out), 201);
}

/// `setpriv` running a command as the unprivileged user nobody (65534), no groups.
fn as_nobody() -> Command {
    let mut c = Command::new("setpriv");
    c.args(["--reuid=65534", "--regid=65534", "--clear-groups"]);
    c
}

/// The lock needs no write into the directory: a run directory nobody may write
/// (0555; the writers run as nobody, as root writes anywhere) is locked all the same.
/// Held by this process, a `demix resume` there as nobody is refused as locked, naming
/// this process's pid; released, the same command takes the lock and gets as far as
/// finding the run complete. Skipped, saying so, only where `setpriv` cannot run demix
/// as nobody.
#[test]
fn a_read_only_directory_is_locked_all_the_same() {
    use std::os::unix::fs::PermissionsExt;
    let runs = as_nobody()
        .arg(env!("CARGO_BIN_EXE_demix"))
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !runs {
        eprintln!("SKIPPED a_read_only_directory_is_locked_all_the_same: no setpriv here");
        return;
    }
    let dir = tempfile::TempDir::new().unwrap();
    let mode = |p: &Path, m: u32| std::fs::set_permissions(p, std::fs::Permissions::from_mode(m));
    mode(dir.path(), 0o755).unwrap();
    let out = dir.path().join("r");
    let o = demix()
        .arg("run")
        .args([
            "e3",
            "--set",
            "run.t_end=100",
            "--set",
            "run.outputs=2",
            "--quiet",
        ])
        .args(["--set", "run.snapshots=2"])
        .args([
            "--set",
            "lattice.particles_per_side=8",
            "--set",
            "lattice.box=45",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut stack = vec![out.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                mode(&p, 0o444).unwrap();
            }
        }
        mode(&d, 0o555).unwrap();
    }
    let resume = || {
        as_nobody()
            .arg(env!("CARGO_BIN_EXE_demix"))
            .arg("resume")
            .arg(&out)
            .arg("--quiet")
            .output()
            .unwrap()
    };
    let held = DirLock::acquire(&out).unwrap();
    assert_locked(&resume(), &out, Some(std::process::id()));
    drop(held);
    let free = resume();
    let err = String::from_utf8_lossy(&free.stderr);
    assert!(
        err.contains("is complete; there is nothing to resume"),
        "{err}"
    );
    assert!(!err.contains("being written"), "{err}");
    mode(&out, 0o755).unwrap();
}
