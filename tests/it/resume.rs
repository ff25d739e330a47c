//! Long runs that lose nothing: checkpoints, `demix resume`, SIGINT/SIGTERM/SIGKILL.
//! These tests start real `demix` processes and signal them.

use demix::app::summary::{SolverReport, Summary};
use demix::io::checkpoint::Checkpoint;

/// The checkpoint of the run in `dir`, of either format, its integrity checked.
pub fn checkpoint(dir: &Path) -> Checkpoint {
    Checkpoint::load(dir)
        .unwrap_or_else(|(p, e)| panic!("{}: {e}", p.display()))
        .1
}

/// The same as JSON, to compare fields by name.
pub fn checkpoint_json(dir: &Path) -> serde_json::Value {
    serde_json::to_value(checkpoint(dir)).unwrap()
}
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const RK4: &[&str] = &[
    "e3",
    "--set",
    "solver.method=rk4",
    "--set",
    "solver.dt=10",
    "--set",
    "run.t_end=40000",
    "--set",
    "run.outputs=40",
    "--set",
    "run.spacing=linear",
    "--set",
    "run.snapshots=5",
    "--set",
    "lattice.particles_per_side=48",
    "--set",
    "lattice.box=270",
    "--quiet",
];

fn demix() -> Command {
    Command::new(env!("CARGO_BIN_EXE_demix"))
}

fn start(args: &[&str], out: &Path) -> Child {
    demix()
        .arg("run")
        .args(args)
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

/// Waits until the trace has `n` rows.
fn wait_rows(out: &Path, n: usize) {
    let t0 = Instant::now();
    while rows(out) < n {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the run did not reach {n} outputs"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
}

fn run_to_end(args: &[&str], out: &Path) {
    let o = demix()
        .arg("run")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn resume(out: &Path) -> std::process::Output {
    demix()
        .arg("resume")
        .arg(out)
        .arg("--quiet")
        .output()
        .unwrap()
}

/// The trace without its timing columns.
fn trace_without_timing(out: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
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

fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                m.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    m
}

/// Sends `sig` to `child` and waits: it must checkpoint and exit with status 130. Its
/// stderr.
fn interrupt(child: Child, sig: &str) -> String {
    signal(&child, sig);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(130), "{err}");
    err
}

/// Resumes `b` to its end; its trace and snapshots must be `a`'s, bit for bit.
fn resume_to_end_identical(a: &Path, b: &Path) {
    let r = resume(b);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        trace_without_timing(a),
        trace_without_timing(b),
        "no duplicate, no missing row"
    );
    assert_eq!(
        std::fs::read(a.join("structure.csv")).unwrap(),
        std::fs::read(b.join("structure.csv")).unwrap(),
        "structure.csv: no duplicate, no missing block"
    );
    for s in ["0000", "0010", "0020", "0030", "0040"] {
        assert_eq!(
            std::fs::read(a.join(format!("snapshots/{s}.csv"))).unwrap(),
            std::fs::read(b.join(format!("snapshots/{s}.csv"))).unwrap(),
            "snapshot {s}"
        );
    }
}

#[test]
fn rk4_interrupted_by_sigint_resumes_bit_identical() {
    let dir = tempfile::TempDir::new().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run_to_end(RK4, &a);
    let child = start(RK4, &b);
    wait_rows(&b, 8);
    let err = interrupt(child, "-INT");
    assert!(err.contains("demix resume"), "{err}");
    assert!(rows(&b) < 41, "interrupted before the end");
    resume_to_end_identical(&a, &b);
}

/// `demix resume DIR` as a child process.
fn start_resume(out: &Path) -> Child {
    demix()
        .arg("resume")
        .arg(out)
        .arg("--quiet")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Interrupted while writing timed checkpoints (one every 10 ms of wall time, between
/// outputs), then the resumed run interrupted again: the final trace and snapshots are
/// still those of an uninterrupted run, bit for bit.
#[test]
fn interrupted_during_timed_checkpoints_and_again_after_resuming() {
    let dir = tempfile::TempDir::new().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let mut args: Vec<&str> = RK4.to_vec();
    args.extend([
        "--set",
        "run.checkpoint_seconds=0.01",
        "--set",
        "run.checkpoint_outputs=1000",
    ]);
    run_to_end(&args, &a);
    let child = start(&args, &b);
    wait_rows(&b, 6);
    interrupt(child, "-INT");
    let interrupted_at = rows(&b);
    let again = start_resume(&b);
    wait_rows(&b, interrupted_at + 6);
    let err = interrupt(again, "-INT");
    assert!(err.contains("demix resume"), "{err}");
    assert!(rows(&b) < 41, "interrupted again before the end");
    resume_to_end_identical(&a, &b);
}

/// A JSON checkpoint, as demix wrote before the binary format, still resumes, to the
/// bits of the uninterrupted run, and the resumed run's next checkpoint replaces it by a
/// binary one.
#[test]
fn a_json_checkpoint_of_an_earlier_demix_still_resumes() {
    let dir = tempfile::TempDir::new().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run_to_end(RK4, &a);
    let child = start(RK4, &b);
    wait_rows(&b, 10);
    interrupt(child, "-INT");
    let binary = b.join(demix::io::checkpoint::FILE);
    let json = b.join(demix::io::checkpoint::LEGACY_FILE);
    let cp = checkpoint(&b);
    let y = cp.y.clone();
    cp.seal_and_write_json(&b).unwrap();
    std::fs::remove_file(&binary).unwrap();
    let text = std::fs::read_to_string(&json).unwrap();
    assert!(
        text.starts_with('{') && text.contains("\"format\":1"),
        "{text:.80}"
    );
    // The JSON reads back to the same state, bit for bit.
    let bits = |y: &[f64]| y.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
    assert_eq!(bits(&checkpoint(&b).y), bits(&y));
    resume_to_end_identical(&a, &b);
    assert!(
        binary.is_file() && !json.exists(),
        "the JSON checkpoint was not replaced"
    );
    assert_eq!(bits(&checkpoint(&a).y), bits(&checkpoint(&b).y));
}

#[test]
fn sigkill_loses_at_most_one_checkpoint_interval() {
    let dir = tempfile::TempDir::new().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run_to_end(RK4, &a);
    let child = start(RK4, &b);
    wait_rows(&b, 10);
    let mut child = child;
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let seen = rows(&b);
    let cp = checkpoint(&b);
    let kept = cp.trace_rows;
    assert!(
        kept + 1 >= seen,
        "checkpoint at {kept} rows, trace had {seen}: lost more than one interval"
    );
    let r = resume(&b);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(trace_without_timing(&a), trace_without_timing(&b));
    // A block cut short by the kill is dropped, and the rest written once.
    assert_eq!(
        std::fs::read(a.join("structure.csv")).unwrap(),
        std::fs::read(b.join("structure.csv")).unwrap()
    );
}

/// A fluctuating run (Euler-Maruyama and the trapezoidal scheme, with surface tension and
/// an equilibrium window) killed by SIGKILL and resumed ends as the uninterrupted run, bit
/// for bit: its trace, structure, the window's files (the block analysis' too) and the
/// final state.
#[test]
fn a_fluctuating_run_killed_and_resumed_is_the_uninterrupted_run() {
    for method in ["euler_maruyama", "trapezoidal", "metropolis_pairs"] {
        let m = format!("solver.method={method}");
        let args: &[&str] = &[
            "quickstart",
            "--set",
            "lattice.particles_per_side=32",
            "--set",
            "lattice.box=180",
            "--set",
            "initial.temperature=1.3",
            "--set",
            "fluctuations.k_B=0.1",
            "--set",
            &m,
            "--set",
            "run.t_end=2000",
            "--set",
            "run.outputs=40",
            "--set",
            "run.spacing=linear",
            "--set",
            "run.average_from=500",
            "--set",
            "run.snapshots=0",
            "--quiet",
        ];
        let dir = tempfile::TempDir::new().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        run_to_end(args, &a);
        let mut child = start(args, &b);
        wait_rows(&b, 20);
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        assert!(
            !b.join("summary.json").exists(),
            "{method}: killed after the end"
        );
        let r = resume(&b);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert_eq!(
            trace_without_timing(&a),
            trace_without_timing(&b),
            "{method}"
        );
        for f in [
            "structure.csv",
            "structure_mean.csv",
            "histograms.csv",
            "modes.csv",
            "autocorrelation.csv",
            "blocks.json",
            "block_moments.csv",
            "block_histograms.csv",
        ] {
            assert_eq!(
                std::fs::read(a.join(f)).unwrap(),
                std::fs::read(b.join(f)).unwrap(),
                "{method}: {f}"
            );
        }
        let y = |d: &Path| -> Vec<f64> { checkpoint(d).y };
        assert_eq!(y(&a), y(&b), "{method}: the final state");
    }
}

#[test]
fn cvode_resumed_by_sigterm_agrees_within_tolerance() {
    let args: &[&str] = &[
        "near_critical",
        "--set",
        "run.t_end=1e6",
        "--set",
        "run.outputs=60",
        "--set",
        "run.snapshots=2",
        "--set",
        "solver.rtol=1e-8",
        "--set",
        "solver.atol=1e-11",
        "--quiet",
    ];
    let dir = tempfile::TempDir::new().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run_to_end(args, &a);
    let child = start(args, &b);
    wait_rows(&b, 30);
    interrupt(child, "-TERM");
    let r = resume(&b);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let ta = trace_without_timing(&a);
    let tb = trace_without_timing(&b);
    assert_eq!(ta.len(), tb.len());
    let d = max_snapshot_difference(&a, &b, "0060", 3);
    assert!(d < 1e-5, "final x differs by {d:e} after a resume");
}

#[test]
fn corrupt_or_foreign_checkpoints_are_refused_and_nothing_changes() {
    let dir = tempfile::TempDir::new().unwrap();
    let b = dir.path().join("b");
    let child = start(RK4, &b);
    wait_rows(&b, 6);
    signal(&child, "-INT");
    child.wait_with_output().unwrap();
    let before = files(&b);
    // Truncated checkpoint.
    let cp = b.join("checkpoint.bin");
    let good = std::fs::read(&cp).unwrap();
    std::fs::write(&cp, &good[..good.len() / 2]).unwrap();
    let mut expect = files(&b);
    let r = resume(&b);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("not a whole checkpoint"));
    assert_eq!(files(&b), expect, "a refused resume changed the directory");
    // An edited value (a bit of the last value of the state): the checksum catches it.
    let mut edited = good.clone();
    let at = edited.len() - 4 - 3;
    edited[at] ^= 0x04;
    std::fs::write(&cp, edited).unwrap();
    expect = files(&b);
    let r = resume(&b);
    assert_eq!(r.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("checksum"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert_eq!(files(&b), expect);
    // A sealed checkpoint (valid checksum) whose state is not physical: x of particle 3
    // outside (0, 1), then a negative temperature of particle 5.
    for (entry, value, says) in [(6, 1.5, "particle 3"), (11, -1e9, "particle 5")] {
        std::fs::write(&cp, &good).unwrap();
        let mut c = checkpoint(&b);
        c.y[entry] = value;
        c.seal_and_write(&b).unwrap();
        expect = files(&b);
        let r = resume(&b);
        let err = String::from_utf8_lossy(&r.stderr).to_string();
        assert_eq!(r.status.code(), Some(2), "{err}");
        assert!(
            err.contains("its state is not physical") && err.contains(says),
            "{err}"
        );
        assert_eq!(files(&b), expect);
    }
    // A checkpoint of another scene.
    std::fs::write(&cp, &good).unwrap();
    let scene = b.join("scene.json");
    let text = std::fs::read_to_string(&scene).unwrap();
    std::fs::write(&scene, text.replace("40000", "50000")).unwrap();
    expect = files(&b);
    let r = resume(&b);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("another scene"));
    assert_eq!(files(&b), expect);
    // Restored, it resumes; afterwards there is nothing left to resume.
    std::fs::write(&scene, text).unwrap();
    assert_eq!(files(&b), before);
    assert!(resume(&b).status.success());
    let r = resume(&b);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("nothing to resume"));
}

#[test]
fn ida_resumed_agrees_within_tolerance() {
    let bath = r#"baths=[{"shape": {"line": {"orientation": "horizontal", "at": 0}}, "temperature": 0.5, "mode": "fixed"}]"#;
    let args: &[&str] = &[
        "e2",
        "--set",
        bath,
        "--set",
        "lattice.particles_per_side=32",
        "--set",
        "lattice.box=180",
        "--set",
        "initial.temperature=1.0",
        "--set",
        "run.t_end=1e5",
        "--set",
        "run.outputs=200",
        "--set",
        "run.spacing=linear",
        "--set",
        "run.snapshots=2",
        "--set",
        "solver.rtol=1e-8",
        "--set",
        "solver.atol=1e-11",
        "--quiet",
    ];
    let dir = tempfile::TempDir::new().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run_to_end(args, &a);
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    assert!(
        matches!(summary.solver, Some(SolverReport::Ida { .. })),
        "{:?}",
        summary.solver
    );
    let child = start(args, &b);
    wait_rows(&b, 40);
    interrupt(child, "-INT");
    let r = resume(&b);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        trace_without_timing(&a).len(),
        trace_without_timing(&b).len()
    );
    let d = max_snapshot_difference(&a, &b, "0200", 5);
    assert!(d < 1e-5, "final T differs by {d:e} after a resume");
}

/// Largest difference in column `col` of snapshot `name` between runs `a` and `b`.
fn max_snapshot_difference(a: &Path, b: &Path, name: &str, col: usize) -> f64 {
    let read = |dir: &Path| -> Vec<f64> {
        let mut r = csv::Reader::from_path(dir.join(format!("snapshots/{name}.csv"))).unwrap();
        r.records()
            .map(|x| x.unwrap()[col].parse::<f64>().unwrap())
            .collect()
    };
    let (va, vb) = (read(a), read(b));
    assert_eq!(va.len(), vb.len());
    va.iter()
        .zip(&vb)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}
