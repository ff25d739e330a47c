//! `demix tolerance` end to end: small real runs at three tolerances, every number of
//! `tolerance.csv` recomputed here from the runs' own files (trace, summary, scene), the
//! tolerances the runs used, a second call that runs nothing, and bad arguments refused by
//! name.

use crate::common::cli::{close, log_slope, ok, refused, run};
use std::path::Path;

/// The quickstart on 16 x 16 to t = 20000 with 20 log-spaced outputs.
const SMALL: &[&str] = &[
    "quickstart",
    "--set",
    "lattice.particles_per_side=16",
    "--set",
    "lattice.box=90",
    "--set",
    "run.t_end=20000",
    "--set",
    "run.spacing=log",
    "--set",
    "run.outputs=20",
    "--set",
    "run.first_output=10",
    "--set",
    "run.snapshots=0",
];

fn args<'a>(scene: &[&'a str], out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["tolerance"];
    v.extend_from_slice(scene);
    v.extend_from_slice(&["--out", out, "--quiet"]);
    v.extend_from_slice(extra);
    v
}

/// A CSV file as a list of rows, each a map from column to cell.
fn rows(path: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let mut rdr = csv::Reader::from_path(path).expect("csv");
    let head: Vec<String> = rdr
        .headers()
        .expect("header")
        .iter()
        .map(String::from)
        .collect();
    rdr.records()
        .map(|r| {
            let r = r.expect("row");
            head.iter()
                .cloned()
                .zip(r.iter().map(String::from))
                .collect()
        })
        .collect()
}

fn num(cell: &str) -> f64 {
    cell.parse()
        .unwrap_or_else(|_| panic!("a number: {cell:?}"))
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json")
}

/// A run's trace columns `t` and `L1` (`None` where the cell is empty).
fn l1_of(dir: &Path) -> (Vec<f64>, Vec<Option<f64>>) {
    let r = rows(&dir.join("trace.csv"));
    let t = r.iter().map(|m| num(&m["t"])).collect();
    let l = r
        .iter()
        .map(|m| (!m["L1"].is_empty()).then(|| num(&m["L1"])))
        .collect();
    (t, l)
}

#[test]
fn every_tolerance_is_held_against_the_tightest_from_the_runs_own_files() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("tol");
    let o = out.to_str().unwrap();
    let extra = ["--rtols", "1e-3,1e-5,1e-7", "--window-t", "100,20000"];
    let err = ok(&run(&args(SMALL, o, &extra)));
    assert!(err.contains("tolerance study of 3 runs"), "{err}");
    let table = rows(&out.join("tolerance.csv"));
    assert_eq!(table.len(), 3);
    let reference = out.join("rtol-1e-7");
    let (t_ref, l_ref) = l1_of(&reference);
    let window: Vec<usize> = (0..t_ref.len())
        .filter(|&i| (100.0..=20000.0).contains(&t_ref[i]))
        .collect();
    let fit = |l: &[Option<f64>]| {
        let t: Vec<f64> = window.iter().map(|&i| t_ref[i]).collect();
        let v: Vec<f64> = window
            .iter()
            .map(|&i| l[i].expect("L1 in the window"))
            .collect();
        log_slope(&t, &v)
    };
    let a_ref = fit(&l_ref);
    let mut steps = Vec::new();
    for (row, rtol) in table.iter().zip([1e-3, 1e-5, 1e-7]) {
        let run_dir = out.join(&row["run"]);
        assert_eq!(num(&row["rtol"]), rtol);
        // The run used the tolerance asked, with atol following it.
        let scene = json(&run_dir.join("scene.json"));
        assert_eq!(scene["solver"]["rtol"].as_f64(), Some(rtol));
        close(
            scene["solver"]["atol"].as_f64().unwrap(),
            1e-3 * rtol,
            "atol",
        );
        close(num(&row["atol"]), 1e-3 * rtol, "atol in the table");
        let summary = json(&run_dir.join("summary.json"));
        let s = summary["solver"]["statistics"]["steps"].as_u64().unwrap();
        assert_eq!(num(&row["steps"]) as u64, s);
        steps.push(s);
        close(
            num(&row["energy_drift"]),
            summary["invariants"]["energy_drift_relative"]
                .as_f64()
                .unwrap(),
            "energy drift",
        );
        let trace = rows(&run_dir.join("trace.csv"));
        let last = trace.last().unwrap();
        close(num(&row["wall_s"]), num(&last["wall_s"]), "wall");
        close(num(&row["cpu_s"]), num(&last["cpu_s"]), "cpu");
        // The deviations and the exponent, from the traces.
        let (t, l) = l1_of(&run_dir);
        assert_eq!(t, t_ref);
        let dev = |at: &[usize]| {
            at.iter()
                .filter_map(|&i| Some((l[i]? / l_ref[i]? - 1.0).abs()))
                .fold(0.0, f64::max)
        };
        let all: Vec<usize> = (0..t.len()).filter(|&i| t[i] > 0.0).collect();
        close(
            num(&row["l1_dev_window"]),
            dev(&window),
            "L1 deviation, window",
        );
        close(num(&row["l1_dev_all"]), dev(&all), "L1 deviation, all");
        let a = fit(&l);
        assert!(
            (num(&row["a"]) - a).abs() < 1e-12,
            "a {} against {a}",
            row["a"]
        );
        assert!((num(&row["a_shift"]) - (a - a_ref)).abs() < 1e-12);
    }
    // The reference against itself.
    let r = &table[2];
    assert_eq!((num(&r["l1_dev_window"]), num(&r["a_shift"])), (0.0, 0.0));
    // A looser tolerance takes fewer steps.
    assert!(steps[0] < steps[2], "steps {steps:?}");
    let md = std::fs::read_to_string(out.join("tolerance.md")).unwrap();
    assert!(
        md.contains("the tightest, rtol 1e-7, is the reference"),
        "{md}"
    );
    assert_eq!(
        md.lines().filter(|l| l.starts_with("| 1e-")).count(),
        3,
        "{md}"
    );
    // The same command again runs nothing and changes nothing.
    let before = std::fs::read(out.join("tolerance.csv")).unwrap();
    let mtime = |p: &Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let trace_time = mtime(&reference.join("trace.csv"));
    ok(&run(&args(SMALL, o, &extra)));
    assert_eq!(std::fs::read(out.join("tolerance.csv")).unwrap(), before);
    assert_eq!(mtime(&reference.join("trace.csv")), trace_time);
}

#[test]
fn a_tolerance_the_scene_gives_stays_fixed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("tol");
    let mut scene = SMALL.to_vec();
    scene.extend_from_slice(&["--set", "solver.atol=1e-10"]);
    let extra = ["--rtols", "1e-4,1e-6", "--window-t", "100,20000"];
    ok(&run(&args(&scene, out.to_str().unwrap(), &extra)));
    for name in ["rtol-1e-4", "rtol-1e-6"] {
        let s = json(&out.join(name).join("scene.json"));
        assert_eq!(s["solver"]["atol"].as_f64(), Some(1e-10), "{name}");
    }
    let md = std::fs::read_to_string(out.join("tolerance.md")).unwrap();
    assert!(md.contains("fixed at 1e-10, as the scene gives it"), "{md}");
}

#[test]
fn bad_arguments_are_refused_by_name_and_nothing_is_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("tol");
    let o = out.to_str().unwrap();
    let w = ["--window-t", "100,20000"];
    let with = |r: &'static str| {
        let mut v = vec!["--rtols", r];
        v.extend_from_slice(&w);
        v
    };
    refused(
        &args(SMALL, o, &with("1e-6")),
        &["`--rtols` = 1e-6", "two or more"],
    );
    refused(
        &args(SMALL, o, &with("1e-6,1e-6")),
        &["`--rtols[1]` = 1e-6", "not given before"],
    );
    refused(
        &args(SMALL, o, &with("0,1e-6")),
        &["`--rtols[0]` = 0", "(0, 1)"],
    );
    refused(
        &args(SMALL, o, &with("1e-6,2")),
        &["`--rtols[1]` = 2", "(0, 1)"],
    );
    let mut rk4 = SMALL.to_vec();
    rk4.extend_from_slice(&["--set", "solver.method=rk4"]);
    refused(
        &args(&rk4, o, &with("1e-4,1e-6")),
        &["`solver.method` = rk4", "cvode or ida"],
    );
    refused(
        &args(
            SMALL,
            o,
            &["--rtols", "1e-4,1e-6", "--window-t", "15000,20000"],
        ),
        &["`--window-t` = 15000,20000", "at least 3"],
    );
    assert!(!out.exists(), "a refused study made {}", out.display());
}
