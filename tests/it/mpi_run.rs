//! `demix run` under `mpiexec -n N`: RK4 distributed over 1, 2 and 3 ranks writes the
//! serial run's trace, structure, snapshots and checkpoint state bit for bit (2D with
//! surface tension on a side 3 does not divide, with penalty baths, and 3D); a run
//! stopped on 2 ranks and resumed on 3 ends as the uninterrupted serial run; a run from a
//! snapshot, whose step comes from power iteration on the slabs, is the serial run too; a
//! lattice too thin for the ranks and CVODE with a direct solver on more than one rank are
//! refused by name.

use crate::common;
use crate::common::mpi::mpiexec;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// 17 x 17 with surface tension (q = 1), 10 steps of RK4 to 5 outputs.
const TWO_D: &[&str] = &[
    "quickstart",
    "--set",
    "lattice.particles_per_side=17",
    "--set",
    "lattice.box=95.625",
    "--set",
    "solver.method=rk4",
    "--set",
    "solver.dt=10",
    "--set",
    "run.t_end=100",
    "--set",
    "run.outputs=5",
    "--set",
    "run.snapshots=2",
];

/// 17 x 17 (3 does not divide it) with surface tension at the physical `k_B = 1`,
/// Euler-Maruyama: particles reach `x = 0` and are reflected, each step's energy error is
/// removed, and the noise of pairs across a slab edge is drawn on both sides.
const FLUCTUATING: &[&str] = &[
    "quickstart",
    "--set",
    "lattice.particles_per_side=17",
    "--set",
    "lattice.box=95.625",
    "--set",
    "initial.temperature=1.3",
    "--set",
    "fluctuations.k_B=1",
    "--set",
    "solver.method=euler_maruyama",
    "--set",
    "run.spacing=linear",
    "--set",
    "run.snapshots=2",
    "--set",
    "run.snapshot_format=csv",
];

/// 32x32 with surface tension at the physical `k_B = 1`, the default pair scheme (4x4
/// blocks in 4 colours, shared out among the ranks) at a small step, so that a run is long
/// enough to be stopped between outputs.
const PAIRS: &[&str] = &[
    "quickstart",
    "--set",
    "lattice.particles_per_side=32",
    "--set",
    "lattice.box=180",
    "--set",
    "initial.temperature=1.3",
    "--set",
    "fluctuations.k_B=1",
    "--set",
    "solver.dt=0.5",
    "--set",
    "run.spacing=linear",
    "--set",
    "run.snapshots=2",
    "--set",
    "run.snapshot_format=csv",
];

/// 10^3 with surface tension (q = 0.5), 5 steps of RK4 to 5 outputs.
const THREE_D: &[&str] = &[
    "coarsening_64cube",
    "--set",
    "lattice.particles_per_side=10",
    "--set",
    "lattice.box=56.25",
    "--set",
    "solver.method=rk4",
    "--set",
    "solver.dt=10",
    "--set",
    "run.t_end=50",
    "--set",
    "run.outputs=5",
    "--set",
    "run.spacing=linear",
    "--set",
    "run.snapshots=1",
];

/// 7^3 with surface tension (q = 0.5), 5 steps of RK4 to 5 outputs: slabs on up to 3
/// ranks, 2 x 2 pencils on 4 (slabs of one plane are thinner than the halo).
const PENCILS: &[&str] = &[
    "coarsening_64cube",
    "--set",
    "lattice.particles_per_side=7",
    "--set",
    "lattice.box=39.375",
    "--set",
    "solver.method=rk4",
    "--set",
    "solver.dt=10",
    "--set",
    "run.t_end=50",
    "--set",
    "run.outputs=5",
    "--set",
    "run.spacing=linear",
    "--set",
    "run.snapshots=2",
    "--set",
    "run.snapshot_format=npy",
];

/// 17 x 17 with surface tension and two penalty baths, 10 steps of RK4 to 5 outputs.
const BATHS: &str = r#"{
  "name": "baths",
  "lattice": { "dim": 2, "particles_per_side": 17, "box": 95.625, "overlap": 2.5 },
  "surface_tension": 1,
  "initial": { "mass_fraction": 0.5, "temperature": 1.3, "noise": 0.002, "seed": 1 },
  "baths": [
    { "name": "cold", "shape": { "line": { "orientation": "horizontal", "at": 40 } },
      "temperature": 0.5, "mode": "penalty" },
    { "name": "hot", "shape": { "line": { "orientation": "horizontal", "at": 0 } },
      "temperature": 1.3, "mode": "penalty" }
  ],
  "run": { "t_end": 20, "outputs": 5, "snapshots": 2 },
  "solver": { "method": "rk4", "dt": 2 }
}"#;

fn demix() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_demix"))
}

/// `demix run SCENE --out out --quiet`, serial (`ranks` = 0) or on `ranks` MPI ranks of
/// one thread each.
fn run_cmd(ranks: usize, scene: &[&str], out: &Path) -> Command {
    let mut c = if ranks == 0 {
        Command::new(demix())
    } else {
        let mut c = mpiexec(ranks, demix());
        c.args(["--threads", "1"]);
        c
    };
    c.arg("run")
        .args(scene)
        .arg("--out")
        .arg(out)
        .arg("--quiet");
    c
}

fn ok(o: Output) {
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The trace without its timing columns.
pub(crate) fn trace_without_timing(out: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..head.len())
        .filter(|&k| head[k] != "cpu_s" && head[k] != "wall_s")
        .collect();
    text.lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&k| f[k]).collect::<Vec<_>>().join(",")
        })
        .collect()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The run in `b` wrote what the serial run in `a` wrote: trace (but its timings),
/// structure, the final snapshot, the checkpoint's state and position.
fn same_run(a: &Path, b: &Path, last_snapshot: &str) {
    let (ta, tb) = (trace_without_timing(a), trace_without_timing(b));
    assert!(ta.len() > 2);
    assert_eq!(ta, tb, "trace.csv of {}", b.display());
    for f in ["structure.csv", last_snapshot] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} of {}",
            b.display()
        );
    }
    let (ca, cb) = (
        crate::resume::checkpoint_json(a),
        crate::resume::checkpoint_json(b),
    );
    for key in ["y", "t", "next_output", "history", "trace_rows"] {
        assert_eq!(ca[key], cb[key], "checkpoint {key} of {}", b.display());
    }
}

fn ranks_of(out: &Path) -> u64 {
    json(&out.join("summary.json"))["ranks"].as_u64().unwrap()
}

#[test]
fn rk4_on_1_to_4_ranks_is_the_serial_run_in_2d_and_3d_on_slabs_and_pencils() {
    let dir = tempfile::TempDir::new().unwrap();
    // Two penalty baths (rows 7 and 0): their heat is folded in member order over ranks.
    let baths = dir.path().join("baths.json");
    std::fs::write(&baths, BATHS).unwrap();
    let baths = [baths.to_str().unwrap()];
    // npy snapshots, which the ranks write in parallel, each its slab at its offset.
    let npy = |scene: &[&'static str]| {
        let mut v = scene.to_vec();
        v.extend(["--set", "run.snapshot_format=npy"]);
        v
    };
    let (two_d_npy, three_d_npy) = (npy(TWO_D), npy(THREE_D));
    let (slabs, pencils) = (&[1, 2, 3][..], &[4][..]);
    for (name, scene, last, counts) in [
        ("2d", TWO_D, "snapshots/0005.csv", slabs),
        ("3d", THREE_D, "snapshots/0005.csv", slabs),
        ("baths", &baths[..], "snapshots/0005.csv", slabs),
        ("2d-npy", &two_d_npy[..], "snapshots/0005.npy", slabs),
        ("3d-npy", &three_d_npy[..], "snapshots/0005.npy", slabs),
        ("3d-pencils", PENCILS, "snapshots/0005.npy", pencils),
    ] {
        let serial = dir.path().join(format!("{name}-serial"));
        ok(run_cmd(0, scene, &serial).output().unwrap());
        assert_eq!(ranks_of(&serial), 1);
        for &ranks in counts {
            let out = dir.path().join(format!("{name}-{ranks}"));
            ok(run_cmd(ranks, scene, &out).output().unwrap());
            same_run(&serial, &out, last);
            assert_eq!(ranks_of(&out), ranks as u64);
            // The cut: slabs, and pencils 2 x 2 on 4 ranks.
            let grid = json(&out.join("summary.json"))["distributed"]["grid"].clone();
            let want = if ranks == 4 { [2, 2] } else { [1, ranks] };
            assert_eq!(grid, serde_json::json!(want), "{name} on {ranks}");
            // The memory estimate is one rank's: its arrays (the process's fixed part aside)
            // smaller than the serial run's from 2 on.
            let est =
                |d: &Path| json(&d.join("summary.json"))["derived"]["memory_estimate"].clone();
            let (one, mine) = (est(&serial), est(&out));
            assert_eq!(mine["ranks"], ranks as u64);
            if ranks > 1 {
                let total = |e: &serde_json::Value| {
                    e["total_bytes"].as_u64().unwrap() - e["fixed_bytes"].as_u64().unwrap()
                };
                assert!(total(&mine) < total(&one), "{mine} against {one}");
            }
            if last.ends_with(".npy") {
                // Every snapshot, the layout beside them and the pictures: the same files.
                let names = |d: &Path| {
                    let mut v: Vec<_> = std::fs::read_dir(d.join("snapshots"))
                        .unwrap()
                        .map(|e| e.unwrap().file_name())
                        .collect();
                    v.sort();
                    v
                };
                assert_eq!(names(&serial), names(&out), "{}", out.display());
                for f in names(&serial) {
                    let f = Path::new("snapshots").join(f);
                    let (a, b) = (serial.join(&f), out.join(&f));
                    assert_eq!(
                        std::fs::read(a).unwrap(),
                        std::fs::read(&b).unwrap(),
                        "{} of {}",
                        f.display(),
                        out.display()
                    );
                }
                assert!(!out.join("snapshots/0005.npy.part").exists());
            }
        }
    }
}

#[test]
fn rk4_from_a_snapshot_on_2_and_3_ranks_takes_the_serial_step_and_is_the_serial_run() {
    let dir = tempfile::TempDir::new().unwrap();
    let first = dir.path().join("first");
    ok(run_cmd(0, TWO_D, &first).output().unwrap());
    let init = first.join("snapshots/0005.csv");
    // Without solver.dt: the step is 0.8 of the limit power iteration finds at the
    // snapshot's (non-uniform) state.
    let free: Vec<&str> = TWO_D
        .iter()
        .copied()
        .filter(|a| !a.starts_with("solver.dt"))
        .collect();
    let free: Vec<&str> = free
        .iter()
        .enumerate()
        .filter(|&(k, a)| !(*a == "--set" && free.get(k + 1) == Some(&"--set")))
        .map(|(_, a)| *a)
        .collect();
    assert_eq!(free.len(), TWO_D.len() - 2);
    let from = |ranks: usize, out: &Path| {
        let mut c = run_cmd(ranks, &free, out);
        c.arg("--init").arg(&init);
        ok(c.output().unwrap());
    };
    let serial = dir.path().join("serial");
    from(0, &serial);
    let spectral = |out: &Path| json(&out.join("derived.json"));
    let s = spectral(&serial);
    let dt = s["rk4_dt_max"].as_f64().expect("a step limit");
    assert!(dt > 0.0 && dt.is_finite());
    assert!(s["power_iterations"].as_u64().unwrap() > 20, "{s}");
    for ranks in [2, 3] {
        let out = dir.path().join(format!("ranks-{ranks}"));
        from(ranks, &out);
        let d = spectral(&out);
        for key in ["rk4_dt_max", "spectral_radius", "power_iterations"] {
            assert_eq!(d[key], s[key], "{key} on {ranks} ranks");
        }
        // The rates from the lattice-averaged blocks, summed per rank: to round-off.
        for key in ["fastest_decay", "slowest_decay"] {
            let (a, b) = (&d["lattice_spectrum"][key], &s["lattice_spectrum"][key]);
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            assert!((a - b).abs() <= 1e-10 * b.abs(), "{key}: {a} {b}");
        }
        same_run(&serial, &out, "snapshots/0005.csv");
    }
}

fn rows(out: &Path) -> usize {
    std::fs::read_to_string(out.join("trace.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

#[test]
fn stopped_on_2_ranks_and_resumed_on_3_is_the_uninterrupted_serial_run() {
    stopped_and_resumed(TWO_D, 2, 3, "snapshots/0040.csv");
}

#[test]
fn stopped_on_pencils_and_resumed_on_slabs_is_the_uninterrupted_serial_run() {
    // 7^3: 2 x 2 pencils on 4 ranks, slabs on 3.
    stopped_and_resumed(PENCILS, 4, 3, "snapshots/0040.npy");
}

/// `scene` to 40 outputs one step apart, stopped by SIGINT on `first` ranks after a few
/// outputs and resumed on `then` ranks: the serial run, its last snapshot `last` too.
fn stopped_and_resumed(scene: &[&str], first: usize, then: usize, last: &str) {
    let mut scene = scene.to_vec();
    scene.extend(["--set", "run.t_end=400", "--set", "run.outputs=40"]);
    let dir = tempfile::TempDir::new().unwrap();
    let (a, b) = (dir.path().join("serial"), dir.path().join("stopped"));
    ok(run_cmd(0, &scene, &a).output().unwrap());
    // Every rank on one core: slow enough to be stopped between outputs.
    let mut c = Command::new("taskset");
    c.args(["-c", "0"])
        .arg(common::mpi::launcher())
        .args(["-n", &first.to_string()]);
    c.arg(demix()).args(["--threads", "1", "run"]).args(&scene);
    let child = c
        .arg("--out")
        .arg(&b)
        .arg("--quiet")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while rows(&b) < 3 {
        assert!(t0.elapsed() < Duration::from_secs(60), "no outputs");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Rank 0 holds the directory's lock: a second writer is refused, naming its pid.
    let holder = std::fs::read_to_string(b.join(demix::io::lock::PID_FILE)).unwrap();
    let second = Command::new(demix())
        .arg("resume")
        .arg(&b)
        .arg("--quiet")
        .output()
        .unwrap();
    let refusal = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{refusal}");
    assert!(
        refusal.contains(&format!(
            "being written by another demix process (pid {})",
            holder.trim()
        )),
        "{refusal}"
    );
    // The launcher passes SIGINT on to every rank.
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    // Rank 0 says it stopped (each rank exits with 130; MPICH's launcher, itself
    // interrupted, does not always pass that status on).
    assert!(err.contains("interrupted at t ="), "{err}");
    assert!(err.contains("demix resume"), "{err}");
    assert_ne!(o.status.code(), Some(1), "{err}");
    assert!(rows(&b) < 41, "stopped before the end");
    assert!(!b.join("summary.json").exists());
    let mut c = mpiexec(then, demix());
    c.args(["--threads", "1", "resume"]).arg(&b).arg("--quiet");
    ok(c.output().unwrap());
    same_run(&a, &b, last);
    assert_eq!(ranks_of(&b), then as u64);
}

#[test]
fn euler_maruyama_on_1_2_and_3_ranks_is_the_serial_run() {
    let dir = tempfile::TempDir::new().unwrap();
    let mut scene = FLUCTUATING.to_vec();
    scene.extend(["--set", "run.t_end=1500", "--set", "run.outputs=10"]);
    let serial = dir.path().join("serial");
    ok(run_cmd(0, &scene, &serial).output().unwrap());
    let s = json(&serial.join("summary.json"));
    let stats = &s["solver"]["statistics"];
    assert!(
        stats["reflections"].as_u64().unwrap() > 0,
        "no reflection: {stats}"
    );
    assert!(stats["energy_corrected"].as_f64().unwrap() > 0.0, "{stats}");
    for ranks in 1..=3 {
        let out = dir.path().join(format!("ranks-{ranks}"));
        ok(run_cmd(ranks, &scene, &out).output().unwrap());
        same_run(&serial, &out, "snapshots/0010.csv");
        let d = json(&out.join("summary.json"));
        assert_eq!(
            d["solver"]["statistics"], s["solver"]["statistics"],
            "{ranks} ranks"
        );
        assert_eq!(ranks_of(&out), ranks as u64);
    }
}

/// The pair scheme on 1, 2 and 3 ranks (each rank the whole state, a colour's blocks
/// shared out) is the serial run: trace, snapshot, checkpoint and moves.
#[test]
fn pair_steps_on_1_2_and_3_ranks_are_the_serial_run() {
    let dir = tempfile::TempDir::new().unwrap();
    let mut scene = PAIRS.to_vec();
    scene.extend(["--set", "run.t_end=100", "--set", "run.outputs=10"]);
    let serial = dir.path().join("serial");
    ok(run_cmd(0, &scene, &serial).output().unwrap());
    let s = json(&serial.join("summary.json"));
    assert_eq!(s["solver"]["method"], "metropolis_pairs");
    for ranks in 1..=3 {
        let out = dir.path().join(format!("ranks-{ranks}"));
        ok(run_cmd(ranks, &scene, &out).output().unwrap());
        same_run(&serial, &out, "snapshots/0010.csv");
        let d = json(&out.join("summary.json"));
        assert_eq!(d["solver"]["moves"], s["solver"]["moves"], "{ranks} ranks");
        assert_eq!(ranks_of(&out), ranks as u64);
    }
}

#[test]
fn pair_steps_stopped_on_2_ranks_and_resumed_on_3_are_the_uninterrupted_serial_run() {
    stopped_and_resumed(PAIRS, 2, 3, "snapshots/0040.csv");
}

#[test]
fn a_fluctuating_run_stopped_on_2_ranks_and_resumed_on_3_is_the_uninterrupted_serial_run() {
    stopped_and_resumed(FLUCTUATING, 2, 3, "snapshots/0040.csv");
}

#[test]
fn thin_slabs_and_cvode_on_many_ranks_are_refused_by_name() {
    let dir = tempfile::TempDir::new().unwrap();
    // Side 8 with h = 3.5 spacings: 3 ghost layers, so at most 2 ranks.
    let out = dir.path().join("thin");
    let mut scene = TWO_D.to_vec();
    scene.extend([
        "--set",
        "lattice.particles_per_side=8",
        "--set",
        "lattice.box=45",
        "--set",
        "lattice.overlap=3.5",
    ]);
    let o = run_cmd(3, &scene, &out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("side 8 over 3 ranks") && err.contains("at most 2 ranks"),
        "{err}"
    );
    assert_eq!(
        err.matches("demix: error").count(),
        1,
        "rank 0 alone: {err}"
    );
    assert!(!out.exists(), "nothing written");
    // The same lattice runs on 2.
    ok(run_cmd(2, &scene, &dir.path().join("two"))
        .output()
        .unwrap());

    // CVODE with faer's LU (the whole Jacobian on one process) on 2 ranks.
    let out = dir.path().join("cvode");
    let mut scene = TWO_D[..5].to_vec();
    scene.extend(["--set", "run.t_end=10", "--set", "solver.linear=faer"]);
    let o = run_cmd(2, &scene, &out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("solver cvode with solver.linear = faer")
            && err.contains("2 ranks")
            && err.contains("gmres_fft"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
}

#[test]
fn a_lattice_whose_two_slabs_do_not_fit_this_machine_is_refused() {
    use demix::app::memory::{available_bytes, MemoryEstimate};
    let Some(available) = available_bytes() else {
        return; // No /proc/meminfo: nothing is refused, nothing to test.
    };
    // A 2D lattice (the side, up to the largest allowed, then the kernel's reach) whose
    // two ranks on this machine need more than is available though one rank's slab
    // alone would fit: the refusal counts every rank here (each its slab, rank 0 the
    // whole state besides), not one rank's share.
    let sets = |n: usize, overlap: f64| {
        vec![
            format!("lattice.particles_per_side={n}"),
            format!("lattice.box={}", n as f64 * 5.625),
            format!("lattice.overlap={overlap}"),
        ]
    };
    let estimate = |n: usize, overlap: f64| {
        let text = demix::scene::load_text("quickstart").unwrap();
        let mut s = sets(n, overlap);
        s.extend(["solver.method=rk4".to_string(), "solver.dt=10".to_string()]);
        let sc = demix::scene::parse(&text, &s).unwrap().validate().unwrap();
        MemoryEstimate::distributed(&sc, 2)
    };
    let (mut n, mut overlap) = (64, 2.5);
    while n < 4096 && estimate(n, overlap).on_machine(2) < available {
        n *= 2;
    }
    while overlap < 40.0 && estimate(n, overlap).on_machine(2) < available {
        overlap += 0.5;
    }
    let e = estimate(n, overlap);
    if !(e.on_machine(2) > available && e.total_bytes < available) {
        return; // This machine's memory is out of the lattices' range.
    }
    // Each rank holds well under the whole run's estimate.
    let whole = {
        let text = demix::scene::load_text("quickstart").unwrap();
        let mut s = sets(n, overlap);
        s.extend(["solver.method=rk4".to_string(), "solver.dt=10".to_string()]);
        let sc = demix::scene::parse(&text, &s).unwrap().validate().unwrap();
        MemoryEstimate::of(&sc).total_bytes
    };
    assert!(2 * e.total_bytes < whole, "{e:?} against {whole}");
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("big");
    let sets = sets(n, overlap);
    let mut scene = vec![
        "quickstart",
        "--set",
        "solver.method=rk4",
        "--set",
        "solver.dt=10",
    ];
    for s in &sets {
        scene.extend(["--set", s.as_str()]);
    }
    let o = run_cmd(2, &scene, &out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("for its 2 ranks on this machine") && err.contains("GB available"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
}
