//! `demix study`: the reference check, the sweep and its three outputs.

use crate::common::scene;
use demix::app::studies::study::{read_csv, study, StudyOptions};
use std::process::Command;

#[test]
fn study_writes_csv_png_and_a_table() {
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("s");
    let o = Command::new(env!("CARGO_BIN_EXE_demix"))
        .args([
            "study",
            "e2",
            "--set",
            "run.t_end=500",
            "--set",
            "run.outputs=5",
            "--set",
            "lattice.particles_per_side=12",
            "--set",
            "lattice.box=67.5",
        ])
        .args([
            "--rtols",
            "1e-4,1e-8",
            "--dts",
            "10,5",
            "--linear",
            "faer,dense,gmres",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("| method |") && stdout.contains("| rk4 |"),
        "{stdout}"
    );
    let png = std::fs::read(out.join("study.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let mut r = csv::Reader::from_path(out.join("study.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    for c in [
        "method",
        "setting",
        "cpu_s",
        "steps",
        "rhs_evals",
        "jac_evals",
        "factorisations",
        "err_x_max",
        "err_x_rms",
        "err_T_max",
        "err_T_rms",
        "entropy_rel_err",
        "energy_drift",
        "entropy_decreased",
    ] {
        assert!(h.iter().any(|x| x == c), "no column {c}");
    }
    let rows = read_csv(&out.join("study.csv")).unwrap();
    assert_eq!(rows.len(), 3 * 2 + 2);
    let err = |k: usize| rows[k].err_x_max;
    // Tighter tolerance, smaller error; the three linear solvers agree at rtol 1e-8.
    assert!(err(1) < err(0), "faer: {} then {}", err(0), err(1));
    assert!(err(1) < 1e-6 && err(3) < 1e-6 && err(5) < 1e-6);
    for row in &rows {
        assert!(!row.entropy_decreased);
        assert!(row.cpu_s > 0.0);
        assert_eq!(row.failure, "");
    }
}

#[test]
fn study_refuses_an_untrustworthy_reference() {
    let sc = scene(&["run.t_end=200", "run.outputs=2"]);
    let opts = StudyOptions {
        reference_agreement: 1e-300,
        rtols: vec![1e-4],
        ..Default::default()
    };
    let err = study(&sc, &opts, |_| {}).unwrap_err().to_string();
    assert!(err.contains("reference is not trustworthy"), "{err}");
}
