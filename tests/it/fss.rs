//! `demix fss`: a study of two sizes at two bath temperatures runs its children, writes
//! its report, is complete when run again (nothing redone, the same files), and refuses
//! what it cannot do by name.

use crate::common::cli;

fn fss_args(out: &std::path::Path) -> Vec<String> {
    [
        "fss",
        "quickstart",
        "--set",
        "fluctuations.k_B=1",
        "--set",
        "run.snapshots=0",
        "--sizes",
        "8,16",
        "--temperatures",
        "0.64,0.70",
        "--sweeps",
        "1500",
        "--jobs",
        "2",
        "--quiet",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([out.display().to_string()])
    .collect()
}

#[test]
fn a_study_of_two_sizes_reports_their_crossing_and_is_complete_when_run_again() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fss");
    cli::ok(&cli::run(&fss_args(&out)));
    for f in [
        "fss.md",
        "fss.csv",
        "fss_binder.png",
        "fss_xi.png",
        "fss_collapse.png",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    for child in ["L8-T-0.64", "L8-T-0.7", "L16-T-0.64", "L16-T-0.7"] {
        let s = std::fs::read_to_string(out.join(child).join("summary.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert_eq!(v["kind"], "semigrand", "{child}");
        // The child's side and box at the scene's spacing (quickstart: 64 in 360).
        let side = v["side"].as_u64().unwrap();
        let scene = std::fs::read_to_string(out.join(child).join("scene.json")).unwrap();
        let sc: serde_json::Value = serde_json::from_str(&scene).unwrap();
        let boxed = sc["lattice"]["box"].as_f64().unwrap();
        assert!(
            (boxed / side as f64 - 360.0 / 64.0).abs() < 1e-12,
            "{child}: {boxed}"
        );
    }
    let csv = std::fs::read_to_string(out.join("fss.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "L,T,U,U_err,xi_over_L,xi_over_L_err,chi,chi_err,abs_m,abs_m_err,dU_dT,dU_dT_err"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2 * 41);
    for r in &rows {
        // U_L lies between the disordered 0 (Gaussian m) and the ordered 2/3, within errors.
        assert!(
            r[2] > -3.0 * r[3] - 0.05 && r[2] < 2.0 / 3.0 + 3.0 * r[3],
            "{r:?}"
        );
        // The cumulant falls with T (the reweighted curve is smooth).
        assert!(r[10] < 3.0 * r[11], "dU/dT {r:?}");
    }
    // Below T_c the larger size is more ordered, above it less: the curves cross.
    let u = |l: f64, k: usize| rows.iter().filter(|r| r[0] == l).nth(k).unwrap()[2];
    assert!(u(16.0, 0) > u(8.0, 0) && u(16.0, 40) < u(8.0, 40));
    let md = std::fs::read_to_string(out.join("fss.md")).unwrap();
    let row = md
        .lines()
        .find(|l| l.starts_with("| 8, 16 | 0."))
        .expect("the pair's row");
    let t_u: f64 = row
        .split('|')
        .nth(2)
        .unwrap()
        .split('±')
        .next()
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(t_u > 0.64 && t_u < 0.70, "{row}");
    // Again: every child complete, the report unchanged.
    let before: Vec<Vec<u8>> = ["fss.md", "fss.csv"]
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    let t0 = std::time::Instant::now();
    cli::ok(&cli::run(&fss_args(&out)));
    let after: Vec<Vec<u8>> = ["fss.md", "fss.csv"]
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    assert_eq!(before, after);
    assert!(t0.elapsed().as_secs_f64() < 30.0);
}

#[test]
fn fss_refuses_what_it_cannot_do_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let o = out.to_str().unwrap();
    let base = [
        "fss",
        "quickstart",
        "--set",
        "fluctuations.k_B=1",
        "--out",
        o,
    ];
    let with = |extra: &[&str]| -> Vec<String> {
        base.iter().chain(extra).map(|s| s.to_string()).collect()
    };
    for (extra, names) in [
        (
            &["--sizes", "8", "--temperatures", "0.6,0.7"][..],
            &["--sizes", "at least two"][..],
        ),
        (
            &["--sizes", "8,16", "--temperatures", "0.6"][..],
            &["--temperatures", "at least two"][..],
        ),
        (
            &["--sizes", "2,8", "--temperatures", "0.6,0.7"][..],
            &["--sizes", "at least 4"][..],
        ),
        (
            &[
                "--sizes",
                "8,16",
                "--temperatures",
                "0.6,0.7",
                "--ranks",
                "2",
            ][..],
            &["--ranks", "one process"][..],
        ),
        (
            &[
                "--sizes",
                "8,16",
                "--temperatures",
                "0.6,0.7",
                "--jobs",
                "0",
            ][..],
            &["--jobs", ">= 1"][..],
        ),
    ] {
        let args = with(extra);
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        cli::refused(&a, names);
    }
    let out = cli::run(&[
        "fss",
        "quickstart",
        "--sizes",
        "8,16",
        "--temperatures",
        "0.6,0.7",
        "--out",
        o,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("fluctuations.k_B"));
}

#[test]
fn relaxation_takes_t_c_from_an_fss_directory_of_the_same_fluid_only() {
    // An fss.json as `demix fss` writes it for the quickstart fluid at k_B = 1 (N0 =
    // 0.3 * 5.625^2 molecules a particle, 2D), with an isolated T_c of 0.7: a relaxation
    // from 0.8 (below the mean-field T_c = 1) is then above T_c and refused by name.
    let dir = tempfile::tempdir().unwrap();
    let fss = dir.path().join("fss");
    std::fs::create_dir(&fss).unwrap();
    let json = |k_b: f64, tc: &str| {
        format!(
            r#"{{"k_b": {k_b}, "dim": 2, "n_mol": {}, "tc": {{"value": 0.63, "error": 0.001}},
                "tc_particles": {tc}}}"#,
            0.3 * 5.625 * 5.625
        )
    };
    let out = dir.path().join("relax");
    let args = |extra: &[&str]| -> Vec<String> {
        [
            "relaxation",
            "quickstart",
            "--set",
            "fluctuations.k_B=1",
            "--temperatures",
            "0.8",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .chain(extra)
        .map(|s| s.to_string())
        .collect()
    };
    let f = fss.to_str().unwrap();
    std::fs::write(
        fss.join("fss.json"),
        json(1.0, r#"{"value": 0.7, "error": 0.001}"#),
    )
    .unwrap();
    let a = args(&["--tc", f]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    cli::refused(&a, &["--temperatures[0]", "0.8", "T_c = 0.7", "--tc"]);
    // Another k_B's T_c is refused, naming both.
    std::fs::write(
        fss.join("fss.json"),
        json(0.1, r#"{"value": 0.7, "error": 0.001}"#),
    )
    .unwrap();
    cli::refused(&a, &["--tc", "k_b = 1", "k_b = 0.1"]);
    // A study without T_c (fewer than two pairs), and a number out of range.
    std::fs::write(fss.join("fss.json"), json(1.0, "null")).unwrap();
    cli::refused(&a, &["--tc", "has none"]);
    let a = args(&["--tc", "-1"]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    cli::refused(&a, &["--tc", "-1", "> 0"]);
    // As a number, 0.9 admits 0.8: the check is against the T_c given (the temperatures
    // are checked before the fraction, which is then refused).
    let a = args(&["--tc", "0.9", "--fraction", "2"]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let o = cli::refused(&a, &["--fraction"]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("--temperatures"));
}
