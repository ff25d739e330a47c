//! `demix ensemble` and `demix relaxation` end to end: small real runs, their averages
//! and fits against numbers computed here from the runs' own files, resumption, and every
//! bad argument refused by name.

use crate::common;
use crate::common::cli::{close, log_slope, ok, run};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn demix() -> Command {
    Command::new(env!("CARGO_BIN_EXE_demix"))
}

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
];

fn ensemble_args<'a>(scene: &[&'a str], out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["ensemble"];
    v.extend_from_slice(scene);
    v.extend_from_slice(&["--out", out]);
    v.extend_from_slice(extra);
    v
}

/// A CSV file as its header and rows of cells.
fn table(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut rdr = csv::Reader::from_path(path).expect("csv");
    let head = rdr
        .headers()
        .expect("header")
        .iter()
        .map(String::from)
        .collect();
    let rows = rdr
        .records()
        .map(|r| r.expect("row").iter().map(String::from).collect())
        .collect();
    (head, rows)
}

/// Column `name` of a CSV file, `None` for an empty cell.
fn column(path: &Path, name: &str) -> Vec<Option<f64>> {
    let (head, rows) = table(path);
    let k = head.iter().position(|h| h == name).expect("column");
    rows.iter()
        .map(|r| (!r[k].is_empty()).then(|| r[k].parse().expect("number")))
        .collect()
}

/// Mean and standard error (sample sd / sqrt n), written out here.
fn mean_se(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

/// Width and height of a PNG file.
fn png_size(path: &Path) -> (u32, u32) {
    let png = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    (
        u32::from_be_bytes(png[16..20].try_into().unwrap()),
        u32::from_be_bytes(png[20..24].try_into().unwrap()),
    )
}

#[test]
fn three_seeds_average_to_the_means_of_their_own_traces() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("ens");
    let d = dir.to_str().expect("utf-8");
    let args = ensemble_args(
        SMALL,
        d,
        &["--seeds", "3", "--jobs", "2", "--window-t", "100,20000"],
    );
    let out = run(&args);
    ok(&out);
    let seeds: Vec<_> = (1..=3).map(|s| dir.join(format!("seed-{s:04}"))).collect();
    for s in &seeds {
        let summary = std::fs::read_to_string(s.join("summary.json")).expect("summary");
        assert!(summary.contains("\"complete\""), "{}", s.display());
    }
    let cols = ["L1", "L2", "interface_density", "domains", "entropy"];
    let ens = dir.join("ensemble.csv");
    let (head, rows) = table(&ens);
    assert_eq!(head[..2], ["t", "seeds"]);
    let traces: Vec<_> = seeds.iter().map(|s| s.join("trace.csv")).collect();
    let t0 = column(&traces[0], "t");
    assert_eq!(rows.len(), 21);
    assert_eq!(column(&ens, "t"), t0, "every seed's output times");
    for name in cols {
        let per: Vec<Vec<Option<f64>>> = traces.iter().map(|p| column(p, name)).collect();
        let mean = column(&ens, &format!("{name}_mean"));
        let se = column(&ens, &format!("{name}_stderr"));
        for i in 0..rows.len() {
            let v: Option<Vec<f64>> = per.iter().map(|c| c[i]).collect();
            match v {
                Some(v) => {
                    let (m, e) = mean_se(&v);
                    close(mean[i].expect("a mean"), m, &format!("{name}_mean row {i}"));
                    close(
                        se[i].expect("a stderr"),
                        e,
                        &format!("{name}_stderr row {i}"),
                    );
                }
                None => assert!(mean[i].is_none() && se[i].is_none(), "{name} row {i}"),
            }
        }
        assert!(mean.iter().any(Option::is_some), "{name} is measured");
    }
    assert!(rows.iter().all(|r| r[1] == "3"));
    // S(k): the three runs' structure.csv, shell by shell.
    let structures: Vec<_> = seeds
        .iter()
        .map(|s| table(&s.join("structure.csv")).1)
        .collect();
    let (shead, srows) = table(&dir.join("ensemble_structure.csv"));
    assert_eq!(shead, ["t", "k", "S_mean", "S_stderr", "count"]);
    assert_eq!(srows.len(), structures[0].len());
    for (j, r) in srows.iter().enumerate() {
        let v: Vec<f64> = structures
            .iter()
            .map(|s| s[j][2].parse().unwrap())
            .collect();
        let (m, e) = mean_se(&v);
        assert_eq!(r[0], structures[0][j][0]);
        assert_eq!(r[1], structures[0][j][1]);
        assert_eq!(r[4], structures[0][j][3]);
        close(r[2].parse().unwrap(), m, "S_mean");
        close(r[3].parse().unwrap(), e, "S_stderr");
    }
    // The per-seed exponents of the report, against fits made here over t in [100, 2e4].
    let md = std::fs::read_to_string(dir.join("ensemble.md")).expect("report");
    assert!(
        md.contains(&format!("Written by `demix {}`", args.join(" "))),
        "{md}"
    );
    let inside: Vec<usize> = (0..t0.len())
        .filter(|&i| t0[i].is_some_and(|t| (100.0..=20000.0).contains(&t)))
        .collect();
    assert!(inside.len() >= 3);
    let mut slopes = Vec::new();
    for (k, trace) in traces.iter().enumerate() {
        let l1 = column(trace, "L1");
        let t: Vec<f64> = inside.iter().map(|&i| t0[i].unwrap()).collect();
        let l: Vec<f64> = inside.iter().map(|&i| l1[i].unwrap()).collect();
        let a = log_slope(&t, &l);
        slopes.push(a);
        let row = md
            .lines()
            .find(|line| line.starts_with(&format!("| {} |", k + 1)))
            .expect("a table row per seed");
        let printed: f64 = row.split('|').nth(2).unwrap().trim().parse().unwrap();
        assert!(
            (printed - a).abs() <= 5e-4 * a.abs(),
            "seed {}: {row} vs {a}",
            k + 1
        );
    }
    let (m, e) = mean_se(&slopes);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains(&format!("({} outputs)", inside.len())),
        "{stdout}"
    );
    assert!(md.contains("standard errors"), "{md}");
    let line = md
        .lines()
        .find(|l| l.starts_with("- Per-seed fits"))
        .expect("line");
    let nums: Vec<f64> = line
        .split([' ', '('])
        .filter_map(|w| w.parse().ok())
        .collect();
    assert!((nums[0] - m).abs() <= 5e-4 * m.abs(), "{line} vs {m}");
    assert!((nums[1] - e).abs() <= 0.05 * e, "{line} vs {e}");
    // The pictures of the means; no relaxation.png for a run still coarsening.
    assert_eq!(png_size(&dir.join("coarsening.png")), (800, 960));
    assert_eq!(png_size(&dir.join("collapse.png")), (800, 520));
    assert!(!dir.join("relaxation.png").exists());
    // `demix analyze` draws the same pictures of one seed from its own files.
    ok(&run(&[Path::new("analyze"), &seeds[0]]));
    let analysis = seeds[0].join("analysis");
    assert_eq!(png_size(&analysis.join("coarsening.png")), (800, 960));
    assert_eq!(png_size(&analysis.join("collapse.png")), (800, 520));
    assert!(
        !analysis.join("relaxation.png").exists(),
        "still coarsening"
    );

    // A directory made for another scene is refused, naming it.
    let mut other: Vec<&str> = SMALL.to_vec();
    other.extend_from_slice(&["--set", "surface_tension=0.5"]);
    let refused = run(&ensemble_args(&other, d, &["--seeds", "3"]));
    assert_eq!(refused.status.code(), Some(2));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("`--out`") && err.contains("another scene"),
        "{err}"
    );
    // Another seed range of the same scene is the same study: seed 4 is added.
    let more = run(&ensemble_args(
        SMALL,
        d,
        &[
            "--seeds",
            "2",
            "--first-seed",
            "3",
            "--window-t",
            "100,20000",
            "--force",
        ],
    ));
    let err = ok(&more);
    assert!(err.contains("1 run now, 1 complete earlier"), "{err}");
    assert!(dir.join("seed-0004").join("summary.json").is_file());
}

/// The quickstart with RK4 at a fixed step: a resumed run is bit-identical to an
/// uninterrupted one, and slow enough (10^4 steps) to be interrupted.
fn rk4_scene() -> Vec<&'static str> {
    let mut v = SMALL.to_vec();
    v.extend_from_slice(&["--set", "solver.method=rk4", "--set", "solver.dt=2"]);
    v
}

fn rows(trace: &Path) -> usize {
    std::fs::read_to_string(trace)
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.is_file())
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).expect("read"))
        })
        .collect()
}

#[test]
fn an_interrupted_ensemble_resumes_and_a_finished_one_does_nothing() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let scene = rk4_scene();
    let extra = ["--seeds", "2", "--jobs", "1", "--window-t", "100,20000"];
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let (a_s, b_s) = (a.to_str().unwrap(), b.to_str().unwrap());
    ok(&run(&ensemble_args(&scene, a_s, &extra)));

    // Interrupt b while its first seed runs: the seed checkpoints, the ensemble stops with
    // status 130 and says how to continue.
    let args = ensemble_args(&scene, b_s, &extra);
    let child = demix()
        .args(&args)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn");
    let trace = b.join("seed-0001").join("trace.csv");
    let start = Instant::now();
    while rows(&trace) < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "seed 1 never started"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(killed.success());
    let out = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("run the same command again"), "{err}");
    assert!(rows(&trace) < 21, "interrupted before its end");
    assert!(b.join("seed-0001").join("checkpoint.bin").is_file());
    assert!(!b.join("seed-0001").join("summary.json").exists());
    assert!(!b.join("seed-0002").exists(), "seed 2 not started");

    // The same command completes it: seed 1 resumed, seed 2 run; the averages are those of
    // the uninterrupted ensemble, to the bit.
    let err = ok(&run(&args));
    assert!(err.contains("seed-0001 resumed and finished"), "{err}");
    assert!(err.contains("2 run now, 0 complete earlier"), "{err}");
    for f in ["ensemble.csv", "ensemble_structure.csv"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }

    // Once more: nothing runs and no file changes.
    let before = files(&b);
    let err = ok(&run(&args));
    assert!(err.contains("0 run now, 2 complete earlier"), "{err}");
    assert_eq!(files(&b), before);
    // A different window would change the report: refused without --force.
    let other = ensemble_args(&scene, b_s, &["--seeds", "2", "--window-t", "1000,20000"]);
    let refused = run(&other);
    assert_eq!(refused.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&refused.stderr);
    assert!(
        msg.contains("ensemble.md") && msg.contains("--force"),
        "{msg}"
    );
}

/// Refused by name, and with the exit status of a refusal.
/// A box too small for the default window (16 x 16 at L = 90: 3 h = 42.2 above a tenth of
/// the side, 9) is a finding, not bad input: the ensemble ends with status 0 and says, in
/// ensemble.md and on stderr, that no exponent was fitted and why; a window given then
/// fits one from the same runs.
#[test]
fn an_empty_default_window_fits_no_exponent_and_says_why() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path().join("small");
    let d = d.to_str().unwrap();
    let out = run(&ensemble_args(SMALL, d, &["--seeds", "2", "--quiet"]));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    for said in [
        "no exponent fitted: the default window",
        "is empty: the box side is under 30 interface widths",
        "--window-l LO,HI or --window-t T0,T1",
    ] {
        assert!(stderr.contains(said), "stderr lacks {said:?}: {stderr}");
    }
    let dir = Path::new(d);
    let md = std::fs::read_to_string(dir.join("ensemble.md")).expect("ensemble.md");
    assert!(
        md.contains("No exponent fitted: the default window"),
        "{md}"
    );
    assert!(
        md.contains("## Coarsening exponent of L1 ~ t^a\n\nNone fitted"),
        "{md}"
    );
    assert!(!md.contains("a = "), "{md}");
    let (_, rows) = table(&dir.join("ensemble.csv"));
    assert_eq!(rows.len(), 21, "t = 0 and 20 outputs");
    assert!(dir.join("coarsening.png").is_file());
    // A window given: the same two runs (not rerun) and an exponent.
    let before = std::fs::read(dir.join("seed-0001/trace.csv")).unwrap();
    let refit = run(&ensemble_args(
        SMALL,
        d,
        &[
            "--seeds",
            "2",
            "--quiet",
            "--window-t",
            "100,20000",
            "--force",
        ],
    ));
    ok(&refit);
    assert!(String::from_utf8_lossy(&refit.stderr).contains("0 run now"));
    assert_eq!(
        std::fs::read(dir.join("seed-0001/trace.csv")).unwrap(),
        before
    );
    let md = std::fs::read_to_string(dir.join("ensemble.md")).unwrap();
    assert!(
        md.contains("Per-seed fits of ln L1 against ln t over the window: a = "),
        "{md}"
    );
}

fn assert_refused(args: &[&str], names: &[&str]) {
    let out = common::cli::refused(args, names);
    assert_eq!(out.status.code(), Some(2), "{args:?}");
}

#[test]
fn bad_arguments_are_refused_by_flag_and_value() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path().join("never");
    let d = d.to_str().unwrap();
    assert_refused(
        &ensemble_args(SMALL, d, &["--seeds", "0"]),
        &["`--seeds` = 0", ">= 1"],
    );
    assert_refused(
        &ensemble_args(SMALL, d, &["--seeds", "2", "--jobs", "0"]),
        &["`--jobs` = 0"],
    );
    // Outputs after t = 10^4 of 2 10^4: only the last three are at t >= 9000, two at
    // t >= 13000.
    assert_refused(
        &ensemble_args(SMALL, d, &["--seeds", "2", "--window-t", "13000,20000"]),
        &["`--window-t` = 13000,20000", "at least 3", "it holds 2"],
    );
    assert_refused(
        &ensemble_args(SMALL, d, &["--seeds", "2", "--window-l", "5,2"]),
        &["`--window-l` = 5,2", "0 < LO < HI"],
    );
    assert_refused(
        &ensemble_args(SMALL, d, &["--seeds", "2", "--window-l", "5"]),
        &["`--window-l` = 5", "two numbers"],
    );
    let relax = |extra: &[&'static str]| -> Vec<&str> {
        let mut v = vec!["relaxation", "near_critical", "--out", d];
        v.extend_from_slice(extra);
        v
    };
    assert_refused(
        &relax(&["--temperatures", "0.9,1.02"]),
        &["`--temperatures[1]` = 1.02", "T_c = 1"],
    );
    assert_refused(
        &relax(&["--temperatures", "0.9,0.9"]),
        &["`--temperatures[1]` = 0.9"],
    );
    assert_refused(
        &relax(&["--temperatures", "0.9", "--fraction", "2"]),
        &["`--fraction` = 2"],
    );
    assert_refused(
        &relax(&["--temperatures", "0.9", "--jobs", "0"]),
        &["`--jobs` = 0"],
    );
    assert!(!Path::new(d).exists(), "nothing was run");
    // A directory that is neither empty nor a study.
    let full = tmp.path().join("full");
    std::fs::create_dir(&full).unwrap();
    std::fs::write(full.join("notes.txt"), "mine").unwrap();
    assert_refused(
        &ensemble_args(SMALL, full.to_str().unwrap(), &["--seeds", "1"]),
        &["`--out`", "ensemble-scene.json"],
    );
}

/// An independent exponential fit: the relaxation time of `ln(S_eq - S)` against `t` over
/// the outputs with `t` in `[t0, t1]`.
fn tau_between(trace: &Path, t0: f64, t1: f64) -> f64 {
    let t = column(trace, "t");
    let s = column(trace, "entropy");
    let s_eq = s.last().unwrap().unwrap();
    let (x, y): (Vec<f64>, Vec<f64>) = t
        .iter()
        .zip(&s)
        .map(|(t, s)| (t.unwrap(), s.unwrap()))
        .filter(|(t, _)| *t >= t0 && *t <= t1)
        .map(|(t, s)| (t, (s_eq - s).ln()))
        .unzip();
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    -sxx / sxy
}

#[test]
fn relaxation_times_slow_down_towards_tc_and_unfinished_runs_say_so() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("relax");
    let d = dir.to_str().unwrap();
    let lattice = [
        "--set",
        "lattice.particles_per_side=16",
        "--set",
        "lattice.box=90",
    ];
    let mut args = vec!["relaxation", "near_critical"];
    args.extend_from_slice(&lattice);
    args.extend_from_slice(&["--temperatures", "0.9,0.95,0.98", "--jobs", "2", "--out", d]);
    let out = run(&args);
    ok(&out);
    let csv = dir.join("relaxation.csv");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout),
        std::fs::read_to_string(&csv).unwrap()
    );
    let (head, rows) = table(&csv);
    assert_eq!(
        head[..6],
        [
            "T_init",
            "Tc_minus_T",
            "tau",
            "tau_stderr",
            "t_F",
            "equilibrated"
        ]
    );
    let at = |r: &Vec<String>, name: &str| -> f64 {
        r[head.iter().position(|h| h == name).unwrap()]
            .parse()
            .unwrap()
    };
    let mut taus = Vec::new();
    for r in &rows {
        assert_eq!(r[5], "yes", "{r:?}");
        let tau = at(r, "tau");
        let trace = dir.join(&r[12]).join("trace.csv");
        let here = tau_between(&trace, at(r, "fit_t0"), at(r, "fit_t1"));
        assert!((tau - here).abs() <= 1e-9 * here, "{tau} vs {here}");
        assert!(at(r, "t_F") > 0.0 && at(r, "tau_stderr") < 0.1 * tau);
        taus.push(tau);
    }
    assert!(
        taus[0] < taus[1] && taus[1] < taus[2],
        "slower towards T_c: {taus:?}"
    );
    let md = std::fs::read_to_string(dir.join("relaxation.md")).unwrap();
    assert!(
        md.contains(&format!("Written by `demix {}`", args.join(" "))),
        "{md}"
    );
    assert!(md.contains("z nu = "), "{md}");
    assert_eq!(png_size(&dir.join("relaxation.png")), (800, 520));
    // `demix analyze` on one run draws its relaxation too.
    ok(&run(&[Path::new("analyze"), &dir.join("T-0.9")]));
    assert_eq!(
        png_size(&dir.join("T-0.9/analysis/relaxation.png")),
        (800, 520)
    );

    // Stopped at t = 10^5, long before equilibrium: no relaxation time, no power law.
    let short = tmp.path().join("short");
    let mut args = vec!["relaxation", "near_critical"];
    args.extend_from_slice(&lattice);
    args.extend_from_slice(&["--set", "run.t_end=100000", "--temperatures", "0.95"]);
    args.extend_from_slice(&["--out", short.to_str().unwrap()]);
    ok(&run(&args));
    let (_, rows) = table(&short.join("relaxation.csv"));
    assert_eq!(rows[0][5], "no");
    assert!(rows[0][2].is_empty() && rows[0][3].is_empty() && rows[0][4].is_empty());
    let md = std::fs::read_to_string(short.join("relaxation.md")).unwrap();
    assert!(
        md.contains("not equilibrated") && md.contains("none is fitted"),
        "{md}"
    );
    assert!(!short.join("relaxation.png").exists());
}
