//! `demix critical`: the block analysis of the fluctuating model, against the van der Waals
//! coexistence curve in the mean-field limit (small `k_B`), and its refusals.

use crate::common::cli::{ok, refused, run};
use crate::linear_theory::{base, Theory};
use demix::scene;
use std::path::{Path, PathBuf};

/// An `n x n` lattice with surface tension (the spacing of E1, 5.625) below `T_c`, in two
/// slabs at compositions `stripes` (the slabs' interfaces on block edges), `k_B` = `k_b`;
/// written as a scene file in `dir`.
fn scene_file(dir: &Path, n: usize, k_b: f64, stripes: [f64; 2]) -> PathBuf {
    let th = Theory {
        q: 1.0,
        t0: 0.8,
        n,
        side: 5.625 * n as f64,
        ..base()
    };
    let mut o = th.overrides();
    o.push(format!("fluctuations.k_B={k_b}"));
    o.push("solver.method=euler_maruyama".into());
    o.push(format!("initial.stripes=[{},{}]", stripes[0], stripes[1]));
    o.push("initial.noise=0".into());
    let text = r#"{ "name": "critical", "run": { "t_end": 1000, "snapshots": 0 } }"#;
    let sc = scene::parse(text, &o).unwrap().validate().unwrap();
    let path = dir.join(format!("critical-{n}.json"));
    std::fs::write(&path, serde_json::to_string_pretty(sc.scene()).unwrap()).unwrap();
    path
}

/// The rows of `critical.csv` as maps from column to value (empty cells absent).
fn rows(path: &Path) -> Vec<std::collections::BTreeMap<String, f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            head.iter()
                .zip(l.split(','))
                .filter_map(|(h, v)| Some((h.to_string(), v.parse::<f64>().ok()?)))
                .collect()
        })
        .collect()
}

/// The mean-field limit. At small `k_B` the peaks of `P_l(x)` of two slabs are the
/// coexisting compositions of the finite box: the van der Waals (`demix thermo`) ones at
/// the equilibrium's own temperature, shifted by the interfaces' surface energy, which
/// the fixed total energy pays, by an amount that falls as `1 / L` (measured: 0.057,
/// 0.030, 0.015 at n = 16, 32, 64). So the shift on 32x32 is half that on 16x16 (within
/// 20 %), and extrapolated in `1 / L` the peaks are `demix thermo`'s within 0.005, at two
/// temperatures. The same command again finds every child complete and writes the same
/// `critical.csv`.
#[test]
fn at_small_kb_the_peaks_reach_the_van_der_waals_coexistence_as_one_over_the_box() {
    let dir = tempfile::TempDir::new().unwrap();
    let mut shift = Vec::new();
    for n in [16, 32] {
        let file = scene_file(dir.path(), n, 1e-3, [0.2, 0.8]);
        let out = dir.path().join(format!("study-{n}"));
        let args = [
            "critical",
            file.to_str().unwrap(),
            "--temperatures",
            "0.8,0.9",
            "--sweeps",
            "3000",
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ];
        let err = ok(&run(&args));
        assert!(err.contains("block analysis of 2 temperatures"), "{err}");
        for f in [
            "critical.csv",
            "critical.md",
            "coexistence.png",
            "cumulants.png",
        ] {
            assert!(out.join(f).exists(), "{f}");
        }
        let csv = std::fs::read_to_string(out.join("critical.csv")).unwrap();
        assert!(!csv.contains("NaN") && !csv.contains("inf"), "{csv}");
        let rows = rows(&out.join("critical.csv"));
        assert_eq!(rows.len(), 2);
        let fluid = Theory { q: 1.0, ..base() }.scene();
        let mut here = Vec::new();
        for (r, t) in rows.iter().zip([0.8, 0.9]) {
            assert_eq!(r["T_start"], t);
            let (xd, xl) = fluid.fluid().coexistence(r["T"]).unwrap();
            assert_eq!(r["mean_field_x_d"], xd);
            // Symmetric fluid at x = 1/2: both peaks shifted alike, towards 1/2.
            let (dd, dl) = (r["x_d"] - xd, xl - r["x_l"]);
            assert!(
                dd > 0.0 && dl > 0.0 && (dd - dl).abs() < 0.002,
                "T = {t}: {dd} {dl}"
            );
            here.push(dd);
        }
        shift.push(here);
        if n == 16 {
            // Again: nothing to run, the same numbers.
            let err = ok(&run(&args));
            assert!(err.contains("block analysis of 2 temperatures"), "{err}");
            assert_eq!(
                std::fs::read_to_string(out.join("critical.csv")).unwrap(),
                csv
            );
        }
    }
    for (&s16, &s32) in shift[0].iter().zip(&shift[1]) {
        let ratio = s32 / s16;
        assert!(
            (ratio - 0.5).abs() < 0.1,
            "shift {s16} at n = 16, {s32} at 32"
        );
        let limit = 2.0 * s32 - s16;
        assert!(limit.abs() < 0.005, "extrapolated shift {limit}");
    }
}

/// Every input the study cannot use is refused by name with exit status 2, before any run.
#[test]
fn bad_arguments_are_refused_by_name_and_nothing_is_run() {
    let dir = tempfile::TempDir::new().unwrap();
    let file = scene_file(dir.path(), 16, 0.1, [0.2, 0.8]);
    let f = file.to_str().unwrap();
    let out = dir.path().join("never");
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["--set", "fluctuations.k_B=0"],
            vec!["fluctuations.k_B", "0"],
        ),
        (vec!["--set", "surface_tension=0"], vec!["surface_tension"]),
        (vec!["--method", "dynamics"], vec!["run.average_from"]),
        (vec!["--fit", "0.1"], vec!["--fit", "0.1"]),
        (vec!["--fit", "0.2,0.1"], vec!["--fit", "0.2,0.1"]),
        (vec!["--sweeps", "0"], vec!["--sweeps", "0"]),
        (vec!["--ranks", "2"], vec!["--ranks", "2"]),
        (vec!["--ranks", "0"], vec!["--ranks", "0"]),
        (
            vec!["--set", "lattice.particles_per_side=12"],
            vec!["lattice.particles_per_side", "12"],
        ),
    ];
    for (extra, names) in cases {
        let mut args = vec!["critical", f, "--temperatures", "0.8,0.9", "--out", o];
        args.extend_from_slice(&extra);
        let r = refused(&args, &names);
        assert_eq!(r.status.code(), Some(2), "{args:?}");
        assert!(!out.exists(), "{args:?} made the study directory");
    }
    for temps in ["0.8", "0.8,0.8", "0.8,-1"] {
        let args = ["critical", f, "--temperatures", temps, "--out", o];
        let r = refused(&args, &["--temperatures"]);
        assert_eq!(r.status.code(), Some(2), "{args:?}");
    }
}

/// `T_c` of `demix critical` on the quickstart's fluid and spacing (`n x n`, surface
/// tension 1) at `k_B` = `k_b`, from the sampler at `temperatures`, as stderr states it.
fn critical_temperature(dir: &Path, n: usize, k_b: f64, temperatures: &str, sweeps: u32) -> f64 {
    let out = dir.join(format!("tc-{n}-{k_b}"));
    let sets = [
        format!("lattice.particles_per_side={n}"),
        format!("lattice.box={}", 5.625 * n as f64),
        "solver.method=euler_maruyama".into(),
        "run.snapshots=0".into(),
        format!("fluctuations.k_B={k_b}"),
    ];
    let mut args = vec!["critical".to_string(), "quickstart".into()];
    for s in &sets {
        args.extend(["--set".into(), s.clone()]);
    }
    let sweeps = sweeps.to_string();
    args.extend(
        [
            "--temperatures",
            temperatures,
            "--sweeps",
            &sweeps,
            "--quiet",
            "--out",
        ]
        .map(String::from),
    );
    args.push(out.to_str().unwrap().into());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let err = ok(&run(&args));
    let tail = err
        .split("T_c = ")
        .nth(1)
        .unwrap_or_else(|| panic!("no T_c at k_B = {k_b}: {err}"));
    tail.split(' ').next().unwrap().parse().unwrap()
}

/// `T_c(k_B) -> 1`, the mean-field (van der Waals) value, as `k_B` shrinks: at `k_B = 1`
/// the cumulants of blocks 2 and 4 cross far below it (0.745 on 32x32; the committed
/// report's 0.749 +- 0.002), at `k_B = 0.03` within a few hundredths of it (16x16:
/// 0.990 +- 0.060, 1.002 +- 0.012, 1.024 +- 0.004 for three seeds; the Ginzburg window
/// narrows with `k_B`).
#[test]
fn the_critical_temperature_reaches_the_mean_field_one_as_kb_shrinks() {
    let dir = tempfile::TempDir::new().unwrap();
    let strong = critical_temperature(dir.path(), 32, 1.0, "0.55,0.6,0.65,0.7", 6000);
    let weak = critical_temperature(dir.path(), 16, 0.03, "0.95,0.97,0.99,1.01,1.03", 10000);
    assert!(strong > 0.7 && strong < 0.8, "T_c(1) = {strong}");
    assert!((weak - 1.0).abs() < 0.05, "T_c(0.03) = {weak}");
}
