//! Stiff and extreme scenes (data/scenes/stiff/): each finishes with its invariants intact,
//! or stops with an error that names the cause. Never a silent wrong result.

use demix::app::run::{run, RunOptions};
use demix::app::study::rk4_dt_max;
use demix::app::summary::{Status, Summary};
use demix::scene::{self, BUILTIN_SCENES};
use std::path::Path;

/// Every number in a CSV file is finite.
fn all_finite(path: &Path) -> bool {
    let mut r = csv::Reader::from_path(path).unwrap();
    r.records().all(|rec| {
        rec.unwrap()
            .iter()
            .all(|v| v.parse::<f64>().map(f64::is_finite).unwrap_or(true))
    })
}

fn check_run(name: &str, text: &str, sets: &[String]) -> String {
    let sc = scene::parse(text, sets).unwrap().validate().unwrap();
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("run");
    let opts = RunOptions {
        out: out.clone(),
        quiet: true,
        ..Default::default()
    };
    let q = sc.scene().surface_tension;
    let linear = sc.scene().solver.linear;
    let rtol = sc.scene().solver.rtol;
    let result = run(sc, &opts);
    let trace = out.join("trace.csv");
    assert!(trace.is_file(), "{name} {sets:?}: no trace");
    assert!(
        all_finite(&trace),
        "{name} {sets:?}: a non-finite number in the trace"
    );
    for e in std::fs::read_dir(out.join("snapshots")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "csv") {
            assert!(all_finite(&p), "{name}: non-finite number in {p:?}");
        }
    }
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    match result {
        Ok(_) => {
            assert_eq!(summary.status, Status::Complete);
            let inv = summary.invariants.expect("invariants");
            let de = inv.energy_drift_relative.abs();
            let dm = inv.mass_a_drift_relative.abs();
            let gmres = matches!(
                linear,
                scene::LinearSpec::Gmres | scene::LinearSpec::GmresFft
            );
            // With surface tension the energy is quadratic in x: kept to the integration
            // tolerance, not to round-off.
            let e_tol = if q > 0.0 {
                10.0 * rtol
            } else if gmres {
                1e-9
            } else {
                1e-12
            };
            assert!(de <= e_tol, "{name} {sets:?}: energy drift {de:e}");
            // Krylov solves keep the linear invariants to their tolerance only (MODEL.md 5).
            let m_tol = if gmres { rtol } else { 1e-12 };
            assert!(dm <= m_tol, "{name} {sets:?}: mass_a drift {dm:e}");
            // Entropy never decreases but by what the integration's energy error can account
            // for (|dE| / T; round-off when the energy is conserved exactly).
            let s_final = inv.entropy_final.abs();
            let dec = inv.largest_entropy_decrease;
            let de_abs = (inv.energy_final - inv.energy_initial).abs();
            let eq = summary.equilibrium.expect("equilibrium");
            let t_min = eq.t_mean - eq.t_spread;
            let allowed = 1e-12 * s_final + de_abs / t_min;
            assert!(
                dec <= allowed,
                "{name} {sets:?}: entropy decreased by {dec:e} (allowed {allowed:e})"
            );
            let mut r = csv::Reader::from_path(&trace).unwrap();
            let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
            let col = |n: &str| h.iter().position(|c| c == n).unwrap();
            for rec in r.records() {
                let rec = rec.unwrap();
                let v = |n: &str| rec[col(n)].parse::<f64>().unwrap();
                assert!(
                    v("x_min") > 0.0 && v("x_max") < 1.0 && v("T_min") > 0.0,
                    "{name}: left the domain"
                );
            }
            "complete".into()
        }
        Err(e) => {
            let msg = e.to_string();
            assert_eq!(summary.status, Status::Failed);
            assert!(
                msg.contains("particle") || msg.contains("CVODE stopped"),
                "{name} {sets:?}: an error that does not name its cause: {msg}"
            );
            format!("stopped: {msg}")
        }
    }
}

#[test]
fn every_stiff_scene_finishes_intact_or_names_its_cause() {
    let mut n = 0;
    for (name, text) in BUILTIN_SCENES
        .iter()
        .filter(|(n, _)| n.starts_with("stiff/"))
    {
        n += 1;
        let sc = scene::parse(text, &[]).unwrap().validate().unwrap();
        let t_end = *sc.output_times().last().unwrap();
        // CVODE: the whole horizon (at most 1e5 for 4096 particles and more).
        let t_cv = if sc.lattice().len() > 1024 {
            t_end.min(1e5)
        } else {
            t_end
        };
        let sets = vec![
            format!("run.t_end={t_cv}"),
            "run.first_output=1".into(),
            "run.outputs=12".into(),
        ];
        let r = check_run(name, text, &sets);
        eprintln!("{name}: CVODE to {t_cv}: {r}");
        // The same with the scalable solver: GMRES with the FFT preconditioner.
        let mut fft = sets.clone();
        fft.push("solver.linear=gmres_fft".into());
        let r = check_run(name, text, &fft);
        eprintln!("{name}: CVODE/GMRES-FFT to {t_cv}: {r}");
        // RK4 where its step limit allows: at most 5000 steps.
        let dt = rk4_dt_max(&sc).unwrap();
        let t_rk = t_end.min(5000.0 * 0.8 * dt);
        let sets = vec![
            format!("run.t_end={t_rk}"),
            format!("run.first_output={}", t_rk / 100.0),
            "run.outputs=6".into(),
            "solver.method=rk4".into(),
        ];
        let r = check_run(name, text, &sets);
        eprintln!("{name}: RK4 to {t_rk}: {r}");
    }
    assert!(n >= 11, "only {n} stiff scenes");
}

#[test]
fn a_lattice_below_the_smallest_is_refused_with_the_reason() {
    let text = std::fs::read_to_string("data/invalid/below_smallest.json").unwrap();
    let err = scene::parse(&text, &[]).unwrap().validate().unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("`lattice.particles_per_side` = 5"), "{msg}");
    assert!(msg.contains("half the periodic box"), "{msg}");
    // And the smallest accepted one is exactly one above it.
    let ok = scene::parse(&text, &["lattice.particles_per_side=6".into()]).unwrap();
    assert!(ok.validate().is_ok());
}
