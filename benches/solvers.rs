//! Solver comparison: CPU seconds, steps and final-state error against a tight reference,
//! for CVODE with each linear solver and RK4 at its largest stable step, and the cost of a
//! CVODE step in RHS evaluations (`rhs_equivalents_per_step` of `summary.json`).
//!
//! `cargo bench --bench solvers -- SCENE [--set KEY=VALUE]... [--rtols 1e-4,1e-6]
//! [--linear faer,gmres,dense] [--no-rk4] [--out DIR]`. Prints a markdown table and, with
//! `--out`, writes it with the command that made it to `DIR/SCENE.md` (the committed reports
//! under docs/solvers). A benchmark, not a test: the numbers are this machine's, measured in
//! one run.

use demix::app::studies::study::{rk4_dt_max, solve, state_error, Setting};
use demix::newton::circulant::Precision;
use demix::newton::slab_fft::transpose_volume;
use demix::parallel::blocks::Blocks;
use demix::scene::{self, LinearSpec};
use std::fmt::Write as _;

/// The reference's relative tolerance (CVODE with faer).
const REFERENCE_RTOL: f64 = 1e-12;

fn main() {
    let mut args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let command = format!("cargo bench --bench solvers -- {}", args.join(" "));
    let mut take = |flag: &str| -> Option<String> {
        let k = args.iter().position(|a| a == flag)?;
        let v = args.get(k + 1).cloned();
        args.drain(k..(k + 2).min(args.len()));
        v
    };
    let rtols: Vec<f64> = take("--rtols")
        .unwrap_or_else(|| "1e-4,1e-5,1e-6,1e-7,1e-8".into())
        .split(',')
        .map(|v| v.parse().expect("rtol"))
        .collect();
    let linears: Vec<LinearSpec> = take("--linear")
        .unwrap_or_else(|| "faer,gmres".into())
        .split(',')
        .map(|v| serde_json::from_value(serde_json::Value::String(v.into())).expect("linear"))
        .collect();
    let mut sets = Vec::new();
    while let Some(s) = take("--set") {
        sets.push(s);
    }
    let out = take("--out");
    let no_rk4 = args.iter().any(|a| a == "--no-rk4");
    args.retain(|a| a != "--no-rk4");
    let name = args.first().cloned().unwrap_or_else(|| "e3".into());
    let sc = scene::parse(&scene::load_text(&name).expect("scene"), &sets)
        .expect("scene parses")
        .validate()
        .expect("scene valid");
    let model = sc.model();
    let t_end = *sc.output_times().last().unwrap();
    eprintln!("{name}: {} particles, t_end {t_end}", model.particles());
    let lat = model.lattice();
    for ranks in [2, 4].into_iter().filter(|&r| r <= lat.n) {
        let volume = |p| transpose_volume(&Blocks::slabs(lat.n, lat.dim, ranks), p);
        eprintln!(
            "slab FFT preconditioner on {ranks} ranks: f64 values sent per rank per solve \
             {:?} (double), {:?} (single)",
            volume(Precision::Double),
            volume(Precision::Single)
        );
    }
    let load = demix::bench::load_average();
    let reference = solve(
        &sc,
        &Setting::Cvode {
            linear: LinearSpec::Faer,
            rtol: REFERENCE_RTOL,
        },
    )
    .expect("reference");
    eprintln!("reference: {:.1} CPU s", reference.cpu_s);
    let mut settings: Vec<Setting> = Vec::new();
    for l in &linears {
        for &r in &rtols {
            settings.push(Setting::Cvode {
                linear: *l,
                rtol: r,
            });
        }
    }
    if !no_rk4 {
        settings.push(Setting::Rk4 {
            dt: 0.95 * rk4_dt_max(&sc).unwrap(),
        });
    }
    let mut md = format!(
        "# Solvers on `{name}`\n\nWritten by `{command}`, one run of each setting on this machine. Error: max over particles at t_end = {t_end} against CVODE (faer) at rtol {REFERENCE_RTOL:e} ({:.1} CPU s); `atol = 1e-3 rtol`. The split is RHS / Jacobian / factorisation / solve wall seconds; RHS-equivalents per step is the wall time per step over the mean time of one RHS. One-minute load average at the start: {} (2 cores).\n\n",
        reference.cpu_s,
        load.map_or("unknown".into(), |l| format!("{l:.1}"))
    );
    writeln!(md, "| {name} ({} particles, t = {t_end}) | CPU s | steps | RHS evals | factorisations | max err x | max err T | RHS / Jac / factor / solve s | RHS-equivalents / step |", model.particles()).unwrap();
    writeln!(md, "|---|---|---|---|---|---|---|---|---|").unwrap();
    for s in settings {
        match solve(&sc, &s) {
            Ok(r) => {
                let e = state_error(&model, &r.y, &reference.y);
                let t = r.report.timing();
                let split = match t {
                    None => "-".to_string(),
                    Some(t) => format!(
                        "{:.2} / {:.2} / {:.2} / {:.2}",
                        t.rhs_s,
                        t.jacobian_s,
                        t.factor_s,
                        t.solve_s + t.jtimes_s
                    ),
                };
                let per_step = r
                    .report
                    .rhs_equivalents_per_step()
                    .map_or("-".into(), |v| format!("{v:.1}"));
                writeln!(
                    md,
                    "| {} | {:.2} | {} | {} | {} | {:.1e} | {:.1e} | {} | {} |",
                    s.label(),
                    r.cpu_s,
                    r.counters.steps,
                    r.counters.rhs_evals,
                    t.map_or("-".into(), |t| t.factorisations.to_string()),
                    e[0],
                    e[2],
                    split,
                    per_step
                )
                .unwrap();
            }
            Err(e) => writeln!(md, "| {} | failed: {e} | | | | | | | |", s.label()).unwrap(),
        }
    }
    print!("{md}");
    if let Some(dir) = out {
        let path = std::path::Path::new(&dir).join(format!("{name}.md"));
        std::fs::create_dir_all(&dir).expect("creating the report's directory");
        demix::io::atomic::write_atomic(&path, md.as_bytes()).expect("writing the report");
        eprintln!("wrote {}", path.display());
    }
}
