//! Running a test's work on several MPI ranks.
//!
//! A test that needs ranks starts its own test binary under the MPI launcher
//! ([`on_ranks`]), asking it to run one `#[ignore]`d worker test by its full name; the worker finds its
//! rank through `demix::parallel::comm::World::from_environment` and asserts there. The
//! launcher (the same rule as `demix::parallel::comm::launcher`, which this file cannot
//! name: the vector tests include it into the library) is `DEMIX_MPIEXEC` if set, else MPICH's `mpiexec.mpich` (the MPI `make deps`
//! installs and `make` builds against), else `mpiexec`.

use std::path::Path;
use std::process::Command;

/// The MPI launcher: `DEMIX_MPIEXEC`, `mpiexec.mpich` or `mpiexec`.
pub fn launcher() -> String {
    if let Ok(l) = std::env::var("DEMIX_MPIEXEC") {
        return l;
    }
    let on_path = |name: &str| {
        std::env::var_os("PATH")
            .map(|p| std::env::split_paths(&p).any(|d| d.join(name).is_file()))
            .unwrap_or(false)
    };
    if on_path("mpiexec.mpich") {
        "mpiexec.mpich".into()
    } else {
        "mpiexec".into()
    }
}

/// A command running `program args` on `ranks` MPI ranks.
pub fn mpiexec(ranks: usize, program: &Path) -> Command {
    let mut c = Command::new(launcher());
    c.arg("-n").arg(ranks.to_string()).arg(program);
    c
}

/// Runs the ignored worker test `worker` of the calling test module (`module`, its
/// `module_path!()`) of this test binary on `ranks` ranks and fails unless every rank
/// passed it.
pub fn on_ranks(ranks: usize, module: &str, worker: &str) {
    let exe = std::env::current_exe().expect("the test binary");
    // libtest names a test by its path below the crate root.
    let within = module.split_once("::").map_or("", |(_, m)| m);
    let worker = &format!("{within}::{worker}");
    let out = mpiexec(ranks, &exe)
        .args([
            worker.as_str(),
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("DEMIX_TEST_RANKS", ranks.to_string())
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot start the MPI launcher `{}`: {e} (make deps installs MPICH)",
                launcher()
            )
        });
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "{worker} on {ranks} ranks failed:\n{text}"
    );
    // The ranks' outputs interleave, so their reports cannot be counted; every rank
    // asserts its rank count (a launcher of another MPI starts singletons, which fail
    // that), and the launcher fails if any rank did. Here: the worker exists and ran.
    assert!(
        text.contains("1 passed") && !text.contains(" 0 passed"),
        "{worker}: the worker did not run on {ranks} ranks:\n{text}"
    );
}

/// The number of ranks the driving test asked for (in a worker).
pub fn asked_ranks() -> usize {
    std::env::var("DEMIX_TEST_RANKS")
        .ok()
        .and_then(|s| s.parse().ok())
        .expect("a worker started by on_ranks")
}
