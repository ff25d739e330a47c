//! What `demix run` writes: the files, their columns, and numbers that read back exactly.

use demix::app::summary::{Derived, Reach, SolverReport, Status, Summary};
use demix::integrate::rk4::Rk4;
use demix::io::snapshot::read_snapshot;
use demix::io::trace::TRACE_COLUMNS;
use demix::number::fmt_f64;
use demix::physics::initial::SplitMix64;
use demix::scene;
use std::path::Path;
use std::process::Command;

const SCENE: &str = r#"{
    "name": "outputs",
    "lattice": { "dim": 2, "particles_per_side": 16, "box": 90 },
    "surface_tension": 1,
    "initial": { "mass_fraction": 0.5, "temperature": 0.6, "noise": 0.2 },
    "run": { "t_end": 2000, "outputs": 5, "spacing": "linear", "snapshots": 3 },
    "solver": { "method": "rk4" }
}"#;

fn demix(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_demix"))
        .args(args)
        .output()
        .expect("demix runs")
}

fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let head = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|rec| {
            rec.unwrap()
                .iter()
                .map(|v| v.parse::<f64>().unwrap())
                .collect()
        })
        .collect();
    (head, rows)
}

#[test]
fn floats_are_written_in_round_trip_form() {
    let mut rng = SplitMix64::new(3);
    for _ in 0..100_000 {
        let v = f64::from_bits(rng.next_u64());
        if !v.is_finite() {
            continue;
        }
        let s = fmt_f64(v);
        assert_eq!(
            s.parse::<f64>().unwrap().to_bits(),
            v.to_bits(),
            "{v:e} as {s}"
        );
    }
    for v in [0.0, -0.0, 1.0, 0.1, 1e-300, 123456.789, 2.5e17] {
        assert_eq!(fmt_f64(v).parse::<f64>().unwrap().to_bits(), v.to_bits());
    }
}

/// Runs [`SCENE`] with `sets` (`--set` overrides) into `dir/run`; that directory.
fn run_scene(dir: &Path, sets: &[&str]) -> std::path::PathBuf {
    let scene_path = dir.join("outputs.json");
    std::fs::write(&scene_path, SCENE).unwrap();
    let out = dir.join("run");
    let mut args = vec!["run", scene_path.to_str().unwrap()];
    for s in sets {
        args.extend(["--set", s]);
    }
    args.extend(["--out", out.to_str().unwrap(), "--quiet"]);
    let o = demix(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

#[test]
fn run_writes_scene_trace_snapshots_and_summary() {
    let dir = tempfile::TempDir::new().unwrap();
    let out = run_scene(dir.path(), &[]);

    // scene.json: the resolved scene, which validates and carries the step used.
    let resolved = std::fs::read_to_string(out.join("scene.json")).unwrap();
    let sc = scene::parse(&resolved, &[]).unwrap().validate().unwrap();
    let dt = sc.scene().solver.dt.expect("resolved dt");
    assert_eq!(sc.scene().lattice.overlap, 2.5, "defaults are filled in");

    // trace.csv: the required columns, one row per output time plus the initial one.
    let (head, rows) = read_csv(&out.join("trace.csv"));
    assert_eq!(head, TRACE_COLUMNS);
    for required in [
        "t",
        "entropy",
        "energy",
        "mass_a",
        "T_mean",
        "T_min",
        "T_max",
        "x_min",
        "x_max",
        "mu_min",
        "mu_max",
        "entropy_production",
        "steps",
        "rhs_evals",
        "cpu_s",
    ] {
        assert!(head.iter().any(|h| h == required), "no column {required}");
    }
    assert_eq!(rows.len(), 6);
    let t: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(t, vec![0.0, 400.0, 800.0, 1200.0, 1600.0, 2000.0]);
    for w in rows.windows(2) {
        assert!(w[1][1] >= w[0][1], "entropy decreased");
        assert!(w[1][12] > w[0][12], "steps grow");
        assert_eq!(
            w[1][13],
            4.0 * w[1][12],
            "four RHS evaluations per RK4 step"
        );
    }

    // Snapshots 0000 (initial), one in the middle, and the last; CSV and PNG each.
    for k in ["0000", "0003", "0005"] {
        let csv = out.join("snapshots").join(format!("{k}.csv"));
        let (h, r) = read_csv(&csv);
        assert_eq!(h, ["i", "px", "py", "x", "U", "T", "mu", "mu_hat"]);
        assert_eq!(r.len(), 256);
        let png = std::fs::read(out.join("snapshots").join(format!("{k}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        // IHDR width and height: 16 particles enlarged 16 times, the colour scale's 84
        // pixels right of them and the caption's 30 above.
        assert_eq!(
            u32::from_be_bytes(png[16..20].try_into().unwrap()),
            256 + 84
        );
        assert_eq!(
            u32::from_be_bytes(png[20..24].try_into().unwrap()),
            256 + 30
        );
        // The picture read alone says what it shows: the caption strip holds text, the
        // bar runs from white (x = 1) at the top to black (x = 0) at the bottom, and the
        // field's pixels are the snapshot's x in grey.
        let dec = png::Decoder::new(std::io::Cursor::new(png));
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        let w = info.width as usize;
        let grey = |row: usize, col: usize| buf[3 * (row * w + col)];
        assert!(
            (0..30).any(|row| (0..w).any(|c| grey(row, c) < 100)),
            "{k}: no caption"
        );
        assert_eq!(
            (grey(30, 256 + 8), grey(30 + 255, 256 + 8)),
            (255, 0),
            "{k}: bar"
        );
        // Particle (0, 15), top left (y points up): its x from the CSV.
        let x = r.iter().find(|row| row[0] == 240.0).unwrap()[3];
        assert_eq!(
            grey(30, 0),
            (x.clamp(0.0, 1.0) * 255.0).round() as u8,
            "{k}"
        );
    }

    // The snapshot reads back bit-identical to the state, which RK4 reproduces exactly.
    let model = sc.model();
    let y0 = read_snapshot(
        &out.join("snapshots/0000.csv"),
        model.lattice(),
        model.fluid(),
    )
    .unwrap();
    assert_eq!(y0, sc.initial_state());
    let mut y = y0.clone();
    let mut rk = Rk4::new(&model, dt);
    let mut t0 = 0.0;
    for &t1 in sc.output_times() {
        rk.advance(&model, &mut y, t0, t1).unwrap();
        t0 = t1;
    }
    let y5 = read_snapshot(
        &out.join("snapshots/0005.csv"),
        model.lattice(),
        model.fluid(),
    )
    .unwrap();
    assert_eq!(y5, y, "the final snapshot is the final state, bit for bit");

    // summary.json: complete, with invariants, solver statistics and the equilibrium check.
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary.status, Status::Complete);
    let Some(SolverReport::Rk4 { steps, .. }) = summary.solver else {
        panic!("an RK4 run reports RK4: {:?}", summary.solver)
    };
    // RK4's step is four RHS evaluations by construction: no cost per step is reported.
    let raw: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(raw["solver"].get("rhs_equivalents_per_step").is_none());
    assert_eq!(steps as f64, rows[5][12]);
    let inv = summary.invariants.expect("invariants");
    assert_eq!(inv.energy_initial, rows[0][2]);
    assert!(inv.energy_drift_relative.abs() < 1e-9);
    assert!(summary
        .equilibrium
        .expect("equilibrium")
        .t_spread
        .is_finite());
    let derived = summary.derived.expect("derived");
    assert_eq!(derived.neighbours, 20);
    assert_eq!(derived.jacobian_reach, Reach::TwoH);

    // Running the resolved scene again gives the same trace, bit for bit, but for timings.
    let again = dir.path().join("again");
    let scene2 = out.join("scene.json");
    let o = demix(&[
        "run",
        scene2.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success());
    let (_, rows2) = read_csv(&again.join("trace.csv"));
    for (a, b) in rows.iter().zip(&rows2) {
        assert_eq!(a[..14], b[..14]);
        assert_eq!(a[15..18], b[15..18]);
    }
}

/// A CVODE run reports the wall time of a step in RHS evaluations: a finite number at
/// least its RHS evaluations per step (their time is part of the step's), from the
/// integrator's wall time and the RHS time it reports beside it.
#[test]
fn a_cvode_summary_reports_the_cost_of_a_step_in_rhs_evaluations() {
    let dir = tempfile::TempDir::new().unwrap();
    let out = run_scene(dir.path(), &["solver.method=cvode"]);
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let raw: serde_json::Value = serde_json::from_str(&text).unwrap();
    let solver = &raw["solver"];
    assert_eq!(solver["method"], "cvode");
    let per_step = solver["rhs_equivalents_per_step"]
        .as_f64()
        .expect("rhs_equivalents_per_step is a number");
    let stats = &solver["statistics"];
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    let steps = num(&stats["steps"]);
    let calls = num(&stats["rhs_evals"]) + num(&stats["lin_rhs_evals"]);
    assert!(steps > 0.0);
    assert!(
        per_step.is_finite() && per_step >= calls / steps,
        "{per_step} vs {calls} / {steps}"
    );
    let wall = num(&solver["integrator_wall_s"]);
    let rhs_s = num(&solver["timing"]["rhs_s"]);
    let want = (wall / steps) / (rhs_s / calls);
    assert!(
        (per_step - want).abs() <= 1e-12 * want,
        "{per_step} vs {want}"
    );
    // The integrator's vector work: every step predicts and takes at least one norm, and
    // the vector operations, RHS evaluations and preconditioner solves are disjoint parts
    // of the integrator's wall time.
    let timing = &solver["timing"];
    let (ops, vector_s) = (num(&timing["vector_ops"]), num(&timing["vector_s"]));
    assert!(
        ops >= 2.0 * steps,
        "{ops} vector operations in {steps} steps"
    );
    // Every operation passes over one vector at least, over few at most; the summary
    // gives their count per step.
    let passes = num(&timing["vector_passes"]);
    assert!(
        passes >= ops && passes <= 30.0 * ops,
        "{passes} passes in {ops} operations"
    );
    let per_step_passes = num(&solver["vector_passes_per_step"]);
    assert!(
        (per_step_passes - passes / steps).abs() <= 1e-12 * per_step_passes,
        "{per_step_passes} vs {passes} / {steps}"
    );
    let parts = vector_s
        + rhs_s
        + ["solve_s", "jacobian_s", "factor_s", "jtimes_s"]
            .iter()
            .map(|k| num(&timing[*k]))
            .sum::<f64>();
    assert!(
        vector_s > 0.0 && parts <= wall * (1.0 + 1e-9),
        "vector {vector_s} s, parts {parts} s, integrator {wall} s"
    );
    let summary: Summary = serde_json::from_str(&text).unwrap();
    assert_eq!(
        summary.solver.and_then(|s| s.rhs_equivalents_per_step()),
        Some(per_step)
    );
}

#[test]
fn check_reports_derived_parameters() {
    let o = demix(&["check", "e3"]);
    assert!(o.status.success());
    let v: Derived = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v.particles, 4096);
    assert_eq!(v.neighbours, 20);
    assert_eq!(v.unknowns, 8192);
    assert_eq!(v.jacobian_reach, Reach::H);
    assert!(!v.terms.surface_tension);
    // N0 = n0 L^2 / N_T = 0.3 * 360^2 / 4096; h = 2.5 * 360 / 64.
    assert!((v.molecules_per_particle - 9.4921875).abs() < 1e-12);
    assert!((v.h - 14.0625).abs() < 1e-12);
    assert!(v.rk4_dt_max > 0.0);
    // e3 starts uniform up to its noise: the limit comes from the Fourier symbol.
    assert!(v.rk4_dt_max_method.contains("Fourier symbols"));
    assert_eq!(v.power_iterations, 0);
}

#[test]
fn thermo_prints_the_phase_diagram() {
    let o = demix(&["thermo", "--points", "11"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "T,x_coex_low,x_coex_high,x_spin_low,x_spin_high"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 11);
    for r in &rows[..10] {
        let (t, cl, ch, sl, sh) = (r[0], r[1], r[2], r[3], r[4]);
        assert!(cl < sl && sl < 0.5 && 0.5 < sh && sh < ch);
        assert!((2.0 * (2.0 * ch - 1.0) / (ch / (1.0 - ch)).ln() - t).abs() < 1e-10);
        assert!((4.0 * sl * (1.0 - sl) - t).abs() < 1e-12);
    }
    assert_eq!(rows[10], vec![1.0, 0.5, 0.5, 0.5, 0.5]);
}
