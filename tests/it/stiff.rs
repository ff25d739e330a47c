//! Stiff and extreme scenes (data/scenes/stiff/), each with its documented outcome
//! (docs/performance.md, "Stiff and extreme cases") asserted exactly: every one finishes
//! with its invariants intact under CVODE (faer and GMRES/FFT) and RK4, except
//! `stiff/cold`, which stops under all three when the mass fraction of particle 912 leaves
//! (0, 1) at t = 2158. Never a silent wrong result.

use demix::app::run::{run, RunOptions};
use demix::app::studies::study::rk4_dt_max;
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

/// How a run ended: complete with its invariants intact, or stopped with this message.
#[derive(Debug)]
enum Outcome {
    Complete,
    Stopped(String),
}

fn check_run(name: &str, text: &str, sets: &[String]) -> Outcome {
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
            Outcome::Complete
        }
        Err(e) => {
            assert_eq!(summary.status, Status::Failed, "{name} {sets:?}");
            Outcome::Stopped(e.to_string())
        }
    }
}

/// Which integrator ran: CVODE's messages wrap the cause in CVODE's own report.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Integrator {
    Cvode,
    Rk4,
}

/// Where `stiff/cold` stops: particle 912, at t = 2158 to 0.5 %, with x just above 1
/// (CVODE retries smaller steps, so its trial state crosses 1 by little, 1e-8 to 1e-5 as
/// run here; RK4's fixed last step lands further past, by up to 1e-2: its overshoot moved
/// from 1e-3 to 1.8e-3 when the step shrank by 1 %). At T ~ 0.02 the coexisting mass
/// fraction lies within 1e-40 of 1, which double precision cannot hold next to 1.
const COLD_PARTICLE: usize = 912;
const COLD_T: f64 = 2158.0;

/// Asserts that `msg` is exactly the documented stop of `stiff/cold`: for RK4,
/// `mass fraction of particle 912 left (0, 1): x = X at t = T`; for CVODE the same wrapped
/// as `CVODE stopped at t = T0 (CV_REPTD_RHSFUNC_ERR: repeated recoverable right-hand-side
/// failures): ...; cvHandleFailure: At t = T0 repeated recoverable right-hand side function
/// errors.`
fn assert_cold_stop(msg: &str, integrator: Integrator, what: &str) {
    let head = "mass fraction of particle ";
    let start = msg
        .find(head)
        .unwrap_or_else(|| panic!("{what}: not the documented stop: {msg}"));
    let (prefix, rest) = msg.split_at(start);
    let rest = &rest[head.len()..];
    let (particle, rest) = rest.split_once(" left (0, 1): x = ").expect(msg);
    let (x, rest) = rest.split_once(" at t = ").expect(msg);
    let (t, suffix) = rest.split_once(';').unwrap_or((rest, ""));
    assert_eq!(particle, COLD_PARTICLE.to_string(), "{what}: {msg}");
    let (xv, tv): (f64, f64) = (x.parse().expect(msg), t.parse().expect(msg));
    let overshoot = match integrator {
        Integrator::Cvode => 1e-4,
        Integrator::Rk4 => 1e-2,
    };
    assert!(xv > 1.0 && xv < 1.0 + overshoot, "{what}: x = {x}: {msg}");
    assert!(
        (tv - COLD_T).abs() <= 5e-3 * COLD_T,
        "{what}: t = {t}, not 2158 to 0.5 %: {msg}"
    );
    match integrator {
        Integrator::Rk4 => assert_eq!((prefix, suffix), ("", ""), "{what}: {msg}"),
        Integrator::Cvode => {
            let t0: f64 = prefix
                .strip_prefix("CVODE stopped at t = ")
                .and_then(|p| {
                    p.strip_suffix(
                        " (CV_REPTD_RHSFUNC_ERR: repeated recoverable right-hand-side \
                         failures): ",
                    )
                })
                .unwrap_or_else(|| panic!("{what}: not CVODE's report: {msg}"))
                .parse()
                .expect(msg);
            assert!((t0 - tv).abs() <= 1e-6 * tv, "{what}: {msg}");
            assert_eq!(
                suffix,
                format!(
                    " cvHandleFailure: At t = {t0:.2} repeated recoverable right-hand side \
                     function errors."
                ),
                "{what}: {msg}"
            );
        }
    }
}

/// The documented outcome of scene `name` under `integrator`.
fn assert_documented(name: &str, integrator: Integrator, what: &str, got: Outcome) {
    match (name, got) {
        ("stiff/cold", Outcome::Stopped(msg)) => assert_cold_stop(&msg, integrator, what),
        ("stiff/cold", Outcome::Complete) => panic!("{what}: completed, documented to stop"),
        (_, Outcome::Complete) => {}
        (_, Outcome::Stopped(msg)) => panic!("{what}: stopped, documented to complete: {msg}"),
    }
}

/// One test per stiff scene (so they run side by side), and the list of them all.
macro_rules! stiff_scenes {
    ($($test:ident => $name:literal,)*) => {
        /// Every stiff scene shipped, each with an outcome above: a new one must be added here.
        const STIFF_SCENES: &[&str] = &[$($name),*];
        $(
            #[test]
            fn $test() {
                gives_its_documented_outcome($name);
            }
        )*
    };
}

stiff_scenes! {
    cold => "stiff/cold",
    deep_quench => "stiff/deep_quench",
    fast_heat => "stiff/fast_heat",
    fine_lattice => "stiff/fine_lattice",
    long_horizon => "stiff/long_horizon",
    near_bounds => "stiff/near_bounds",
    near_critical_0999 => "stiff/near_critical_0999",
    off_critical_high => "stiff/off_critical_high",
    off_critical_low => "stiff/off_critical_low",
    smallest_lattice => "stiff/smallest_lattice",
    strong_surface => "stiff/strong_surface",
}

/// Most RK4 steps a scene's run takes: `stiff/cold` stops within its first 150.
const RK4_STEPS: f64 = 1000.0;

#[test]
fn every_stiff_scene_has_a_documented_outcome() {
    let mut shipped: Vec<&str> = BUILTIN_SCENES
        .iter()
        .map(|(n, _)| *n)
        .filter(|n| n.starts_with("stiff/"))
        .collect();
    shipped.sort_unstable();
    assert_eq!(
        shipped, STIFF_SCENES,
        "a stiff scene without a documented outcome"
    );
}

/// Scene `name` under CVODE (faer and GMRES/FFT) and RK4, each outcome the documented one.
fn gives_its_documented_outcome(name: &str) {
    let text = BUILTIN_SCENES.iter().find(|(n, _)| *n == name).unwrap().1;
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
    let what = format!("{name}: CVODE to {t_cv}");
    let r = check_run(name, text, &sets);
    eprintln!("{what}: {r:?}");
    assert_documented(name, Integrator::Cvode, &what, r);
    // The same with the scalable solver: GMRES with the FFT preconditioner.
    let mut fft = sets.clone();
    fft.push("solver.linear=gmres_fft".into());
    let what = format!("{name}: CVODE/GMRES-FFT to {t_cv}");
    let r = check_run(name, text, &fft);
    eprintln!("{what}: {r:?}");
    assert_documented(name, Integrator::Cvode, &what, r);
    // RK4 where its step limit allows: at most RK4_STEPS steps.
    let dt = rk4_dt_max(&sc).unwrap();
    let t_rk = t_end.min(RK4_STEPS * 0.8 * dt);
    let sets = vec![
        format!("run.t_end={t_rk}"),
        format!("run.first_output={}", t_rk / 100.0),
        "run.outputs=6".into(),
        "solver.method=rk4".into(),
    ];
    let what = format!("{name}: RK4 to {t_rk}");
    let r = check_run(name, text, &sets);
    eprintln!("{what}: {r:?}");
    assert_documented(name, Integrator::Rk4, &what, r);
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
