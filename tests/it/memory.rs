//! The memory estimate (`demix::app::memory`) against the peak resident set (`VmHWM` of
//! `/proc/<pid>/status`, read every few milliseconds while the child runs) of child `demix`
//! processes: it must be an upper bound, and not a loose one, between 1.0 and 1.3 times
//! the peak, for 2D and 3D, each linear solver, IDA with a bath, RK4, a fluctuating run,
//! both samplers and a rank of a run on 2 MPI ranks.
//!
//! The lattices are the smallest whose arrays dominate the process's fixed part (13 MB
//! serially, 25 MB a rank), and the runs short (the peak is reached in the first steps;
//! the FFT runs go to t = 10^4, where GMRES iterates deepest): every case is a second or
//! two.

use crate::common::mpi::mpiexec;
use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;
use tempfile::TempDir;

/// `VmHWM` of process `pid`, bytes (0 once it is gone).
fn peak_of(pid: u32) -> u64 {
    let Ok(s) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
        return 0;
    };
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        .map_or(0, |kib| kib * 1024)
}

/// The `demix` processes descending from `root` (itself included), by `/proc/*/stat`'s
/// parent field.
fn demix_descendants(root: u32) -> Vec<u32> {
    let mut parent = HashMap::new();
    let mut name = HashMap::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let ppid = stat[close + 1..].split_whitespace().nth(1);
        if let Some(ppid) = ppid.and_then(|p| p.parse::<u32>().ok()) {
            parent.insert(pid, ppid);
            name.insert(pid, stat[open + 1..close].to_string());
        }
    }
    let descends = |mut p: u32| loop {
        if p == root {
            return true;
        }
        match parent.get(&p) {
            Some(&q) if q != p && q != 0 => p = q,
            _ => return false,
        }
    };
    parent
        .keys()
        .copied()
        .filter(|&p| name.get(&p).is_some_and(|n| n == "demix") && descends(p))
        .collect()
}

/// Runs `cmd` to its end, reading the peaks of its `demix` processes (itself, or the
/// ranks below an MPI launcher when `launcher`); the peaks, largest first, and stderr.
fn measured(mut cmd: Command, launcher: bool) -> (Vec<u64>, String) {
    let mut child = cmd
        .env("RAYON_NUM_THREADS", "2")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("demix starts");
    let mut err = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut err, &mut s).ok();
        s
    });
    let mut peaks: HashMap<u32, u64> = HashMap::new();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        let pids = if launcher {
            demix_descendants(child.id())
        } else {
            vec![child.id()]
        };
        for p in pids {
            let v = peak_of(p);
            let e = peaks.entry(p).or_default();
            *e = (*e).max(v);
        }
        std::thread::sleep(Duration::from_millis(4));
    };
    let err = reader.join().expect("stderr read");
    assert!(status.success(), "{err}");
    let mut v: Vec<u64> = peaks.into_values().filter(|&p| p > 0).collect();
    v.sort_unstable_by(|a, b| b.cmp(a));
    (v, err)
}

/// The estimate a run wrote to `derived.json`: its total and rank 0's extra.
fn run_estimate(out: &Path) -> (u64, u64) {
    let text = std::fs::read_to_string(out.join("derived.json")).expect("derived.json");
    let d: serde_json::Value = serde_json::from_str(&text).unwrap();
    let e = &d["memory_estimate"];
    (
        e["total_bytes"].as_u64().unwrap(),
        e["root_bytes"].as_u64().unwrap(),
    )
}

/// The estimate a sampler printed (`demix: memory estimate X MB`), bytes.
fn printed_estimate(err: &str) -> u64 {
    let at = err.find("memory estimate ").expect("the estimate printed") + 16;
    let mb: f64 = err[at..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    (mb * 1e6) as u64
}

/// Asserts `1.0 <= estimate / peak <= 1.3`, naming the case.
fn within(case: &str, estimate: u64, peak: u64) {
    let r = estimate as f64 / peak as f64;
    eprintln!(
        "{case}: estimate {:.1} MB, VmHWM {:.1} MB, ratio {r:.3}",
        estimate as f64 / 1e6,
        peak as f64 / 1e6
    );
    assert!(
        (1.0..=1.3).contains(&r),
        "{case}: the estimate {estimate} B is {r:.3} times the peak {peak} B"
    );
}

/// `--set` arguments of a lattice of side `n` (at the quickstart spacing) and `sets`.
fn args(n: usize, sets: &[&str]) -> Vec<String> {
    let mut v = vec![
        format!("lattice.particles_per_side={n}"),
        format!("lattice.box={}", n as f64 * 5.625),
    ];
    v.extend(sets.iter().map(|s| s.to_string()));
    v.into_iter()
        .flat_map(|s| ["--set".to_string(), s])
        .collect()
}

/// `demix run scene` on a lattice of side `n` with `sets`, to `t_end` (one output), its
/// estimate against its peak.
fn run_case(case: &str, scene: &str, n: usize, t_end: u32, sets: &[&str]) {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    let t = format!("run.t_end={t_end}");
    let mut all = vec![t.as_str(), "run.outputs=1", "run.snapshots=2"];
    all.extend_from_slice(sets);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_demix"));
    cmd.args(["run", scene])
        .args(args(n, &all))
        .arg("--out")
        .arg(&out);
    let (peaks, _) = measured(cmd, false);
    within(case, run_estimate(&out).0, peaks[0]);
}

/// `demix sample quickstart` at `k_B = 1` on a lattice of side `n`, with `flags`.
fn sample_case(case: &str, n: usize, flags: &[&str]) {
    let dir = TempDir::new().unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_demix"));
    cmd.args(["sample", "quickstart"])
        .args(args(n, &["fluctuations.k_B=1"]))
        .args(["--sweeps", "2", "--every", "1"])
        .args(flags)
        .arg("--out")
        .arg(dir.path().join("sample"));
    let (peaks, err) = measured(cmd, false);
    within(case, printed_estimate(&err), peaks[0]);
}

#[test]
fn cvode_gmres_fft_2d_and_3d() {
    run_case(
        "cvode gmres_fft 512^2",
        "quickstart",
        512,
        10_000,
        &["solver.linear=gmres_fft"],
    );
    run_case(
        "cvode gmres_fft 40^3",
        "coarsening_64cube",
        40,
        10_000,
        &["solver.linear=gmres_fft"],
    );
}

#[test]
fn cvode_faer_gmres_and_dense() {
    run_case(
        "cvode faer 48^2",
        "quickstart",
        48,
        10,
        &["solver.linear=faer", "surface_tension=0"],
    );
    run_case(
        "cvode gmres 48^2",
        "quickstart",
        48,
        10,
        &["solver.linear=gmres"],
    );
    run_case(
        "cvode dense 24^2",
        "quickstart",
        24,
        10,
        &["solver.linear=dense", "surface_tension=0"],
    );
}

#[test]
fn ida_with_a_bath_rk4_and_a_fluctuating_run() {
    run_case(
        "ida fixed baths 48^2",
        "fig11",
        48,
        10,
        &["surface_tension=0"],
    );
    run_case("rk4 512^2", "quickstart", 512, 10, &["solver.method=rk4"]);
    run_case(
        "euler_maruyama k_B = 1 384^2",
        "quickstart",
        384,
        10,
        &[
            "fluctuations.k_B=1",
            "solver.method=euler_maruyama",
            "solver.dt=1",
        ],
    );
}

#[test]
fn the_isolated_and_the_semigrand_sampler() {
    sample_case("sample 512^2", 512, &[]);
    sample_case(
        "sample --ensemble semigrand 512^2",
        512,
        &["--ensemble", "semigrand", "--temperature", "0.67"],
    );
}

/// Each of 2 ranks: rank 0 (the larger peak) against its slab's estimate and the whole
/// state it holds besides, rank 1 against its slab's.
#[test]
fn a_run_on_two_mpi_ranks_per_rank() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    let mut cmd = mpiexec(2, Path::new(env!("CARGO_BIN_EXE_demix")));
    cmd.arg("run")
        .arg("quickstart")
        .args(args(
            512,
            &[
                "run.t_end=10",
                "run.outputs=1",
                "run.snapshots=2",
                "solver.linear=gmres_fft",
            ],
        ))
        .arg("--out")
        .arg(&out);
    let (peaks, err) = measured(cmd, true);
    assert_eq!(peaks.len(), 2, "two ranks' peaks: {peaks:?}\n{err}");
    let (rank, root) = run_estimate(&out);
    within("rank 0 of 2, gmres_fft 512^2", rank + root, peaks[0]);
    within("rank 1 of 2, gmres_fft 512^2", rank, peaks[1]);
}
