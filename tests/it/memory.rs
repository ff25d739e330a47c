//! The memory estimate (`demix::app::memory`) against the peak resident set (`VmHWM` of
//! `/proc/<pid>/status`, read every few milliseconds while the child runs) of child `demix`
//! processes: it must be an upper bound, and not a loose one, between 1.0 and 1.3 times
//! the peak, for 2D and 3D, each linear solver, IDA with a bath, RK4, the fluctuating
//! schemes (Euler-Maruyama, the pair scheme), both samplers and a rank of a run on 2 MPI
//! ranks. A sampler or a study too big for the machine is refused before it allocates or
//! writes anything.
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
    // Past some 30 reaches a side, the LU's fill grows as the logarithm of the side.
    run_case(
        "cvode faer 80^2",
        "quickstart",
        80,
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

#[test]
fn the_pair_scheme_2d_and_3d() {
    let pairs = ["fluctuations.k_B=1", "solver.method=metropolis_pairs"];
    run_case(
        "metropolis_pairs k_B = 1 384^2",
        "quickstart",
        384,
        10,
        &pairs,
    );
    run_case(
        "metropolis_pairs k_B = 1 32^3",
        "coarsening_64cube",
        32,
        10,
        &pairs,
    );
}

/// A fluctuating lattice no machine holds: 4096^2 particles at overlap 1000, whose
/// neighbour graph alone (a `u32` per neighbour) is hundreds of terabytes.
const NO_MACHINE: [&str; 4] = [
    "lattice.particles_per_side=4096",
    "lattice.box=23040",
    "lattice.overlap=1000",
    "fluctuations.k_B=1",
];

/// Lattice offsets of a 2D lattice shorter than `h` spacings (the origin aside), counted
/// here.
fn offsets_2d_within(h: i64) -> u64 {
    let mut count = 0;
    for a in -h..=h {
        for b in -h..=h {
            count += u64::from((a, b) != (0, 0) && a * a + b * b < h * h);
        }
    }
    count
}

/// `MemAvailable` of `/proc/meminfo`, GB.
fn available_gb() -> f64 {
    let text = std::fs::read_to_string("/proc/meminfo").expect("/proc/meminfo");
    let line = text
        .lines()
        .find(|l| l.starts_with("MemAvailable:"))
        .unwrap();
    line.split_whitespace()
        .nth(1)
        .unwrap()
        .parse::<f64>()
        .unwrap()
        * 1024.0
        / 1e9
}

/// The number after `before` in `text`, up to the next space.
fn number_after(text: &str, before: &str) -> f64 {
    let at = text
        .find(before)
        .unwrap_or_else(|| panic!("{before:?} in {text}"))
        + before.len();
    text[at..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

/// `demix args` on [`NO_MACHINE`] into `out`, under an address-space limit of 1 GiB where
/// prlimit can set one (a process that allocated anything big would fail there, not
/// refuse); it must exit 2 before writing anything, naming an estimate of at least the
/// neighbour graph (`runs` times one child's `estimate`, bytes) and the memory this
/// machine has available.
fn refused(args: &[&str], out: &Path, estimate: u64, runs: u64) {
    let limit = 1u64 << 30;
    let capped = Command::new("prlimit")
        .arg(format!("--as={limit}"))
        .arg("true")
        .output()
        .is_ok_and(|o| o.status.success());
    let mut cmd = if capped {
        let mut c = Command::new("prlimit");
        c.arg(format!("--as={limit}"))
            .arg(env!("CARGO_BIN_EXE_demix"));
        c
    } else {
        eprintln!("prlimit cannot limit memory here: the refusals run unlimited");
        Command::new(env!("CARGO_BIN_EXE_demix"))
    };
    let sets = NO_MACHINE.iter().flat_map(|s| ["--set", s]);
    cmd.args(args).args(sets).arg("--out").arg(out);
    let before = available_gb();
    let o = cmd
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .expect("demix starts");
    let after = available_gb();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    let neighbours = offsets_2d_within(1000);
    let particles = 4096u64 * 4096;
    assert!(
        err.contains(&format!(
            "{particles} particles with {neighbours} neighbours each"
        )),
        "{err}"
    );
    let needs = number_after(&err, "the scene needs ");
    let available = number_after(&err, "this machine has ");
    assert!(
        err.contains(&format!("{available:.2} GB available")),
        "{err}"
    );
    // At least the graph, a u32 per neighbour, of every run at once; the estimate's own
    // figure to the message's precision.
    assert!(
        needs >= (runs * 4 * neighbours * particles) as f64 / 1e9,
        "{err}"
    );
    let want = (runs * estimate) as f64 / 1e9;
    assert!(
        (needs - want).abs() <= 0.005 + 1e-6 * want,
        "{needs} GB for {want}: {err}"
    );
    // What this machine had available while the command ran, and less than it needs.
    assert!(
        available >= 0.8 * before.min(after) && available <= 1.2 * before.max(after),
        "{available} GB available against {before} and {after} here: {err}"
    );
    assert!(needs > available, "{err}");
    if runs > 1 {
        assert!(
            err.contains(&format!("{runs} runs at once (--jobs)")),
            "{err}"
        );
    }
    assert!(!out.exists(), "{args:?} wrote {}", out.display());
}

/// The scene of [`NO_MACHINE`] as a child of a study or a sampler sees it.
fn no_machine_scene() -> demix::scene::ValidScene {
    let text = demix::scene::load_text("quickstart").unwrap();
    let sets: Vec<String> = NO_MACHINE.iter().map(|s| s.to_string()).collect();
    demix::scene::parse(&text, &sets)
        .unwrap()
        .validate()
        .unwrap()
}

/// Both samplers, and a study whose children would not fit side by side (`--jobs 2`),
/// are refused up front on a lattice no machine holds: exit 2, the estimate and the
/// available memory named, nothing written.
#[test]
fn a_sampler_and_a_study_too_big_for_the_machine_are_refused_up_front() {
    use demix::app::memory::MemoryEstimate;
    let dir = TempDir::new().unwrap();
    let sc = no_machine_scene();
    let pairs = MemoryEstimate::sampler(&sc, false).on_machine(1);
    let semigrand = MemoryEstimate::sampler(&sc, true).on_machine(1);
    let sample = ["sample", "quickstart", "--sweeps", "2"];
    refused(&sample, &dir.path().join("pairs"), pairs, 1);
    let semi = [
        &sample[..],
        &["--ensemble", "semigrand", "--temperature", "0.67"],
    ]
    .concat();
    refused(&semi, &dir.path().join("semigrand"), semigrand, 1);
    let critical = [
        "critical",
        "quickstart",
        "--sweeps",
        "2",
        "--temperatures",
        "0.6,0.7",
        "--jobs",
        "2",
    ];
    refused(&critical, &dir.path().join("critical"), pairs, 2);
    let ensemble = MemoryEstimate::for_run(&sc, false, 1).on_machine(1);
    let seeds = ["ensemble", "quickstart", "--seeds", "2", "--jobs", "2"];
    refused(&seeds, &dir.path().join("ensemble"), ensemble, 2);
}
