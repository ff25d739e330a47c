//! `demix relaxation`: critical slowing down. The scene is run at each of several initial
//! temperatures below the fluid's critical temperature `T_c`, each a child run
//! `DIR/T-<T>/` ([`batch`](crate::app::studies::batch)), and each run's relaxation is measured on
//! its entropy ([`crate::stats::relaxation`]): the deficit `S_eq - S(t)`, `S_eq` the final
//! entropy; whether the run reached equilibrium; `tau` from an exponential fit of the
//! deficit's late part; `t_F`, the first time the deficit is below a fraction `F` of the
//! total change. Written into `DIR`:
//!
//! - `relaxation.csv`: one row per temperature (see [`csv_text`]);
//! - `relaxation.md`: the command, the rule, the table, and with at least three relaxation
//!   times the power law `tau ~ (T_c - T)^(-z nu)` fitted in log-log;
//! - `relaxation.png`: `tau` against `T_c - T`, log-log, with the fitted power law.

use crate::app::report::curves;
use crate::app::report::figures::{log_ticks, sig};
use crate::app::studies::batch::{cell, write_texts, Batch, BatchOptions, Done, Job};
use crate::error::{Error, SceneError};
use crate::io::plot::{plot, Axis, Frame, Series, Style};
use crate::number::fmt_f64;
use crate::scene::ValidScene;
use crate::stats::{fit_power_law, relaxation, LineFit, Relaxation, RelaxationRule};
use std::fmt::Write as _;
use std::path::Path;

/// What `demix relaxation` is asked.
pub struct RelaxationOptions {
    /// The initial temperatures, each below `T_c`.
    pub temperatures: Vec<f64>,
    /// The fraction `F` of `t_F`.
    pub fraction: f64,
    /// The study directory and how its runs are run.
    pub batch: BatchOptions,
    /// `T_c` measured elsewhere (`--tc`, e.g. by `demix fss` for a fluctuating scene), in
    /// the particles' temperature; `None`: the fluid's mean-field critical temperature.
    pub tc: Option<f64>,
}

impl RelaxationOptions {
    /// The `T_c` of the study: the one given, else the scene's fluid's.
    pub fn tc(&self, scene: &ValidScene) -> f64 {
        self.tc
            .unwrap_or_else(|| scene.fluid().critical_temperature())
    }
}

/// One temperature's run and its relaxation.
#[derive(Clone, Debug)]
pub struct Point {
    /// The initial temperature.
    pub t_init: f64,
    /// `T_c - T_init`.
    pub distance: f64,
    /// The run directory's name.
    pub run: String,
    /// The entropy at the first output.
    pub s_initial: f64,
    /// What was measured.
    pub relaxation: Relaxation,
}

/// What [`study`] found.
pub struct Study {
    /// The critical temperature: the scene's fluid's, or the one given (`--tc`).
    pub tc: f64,
    /// Whether `tc` was given (`--tc`) rather than the fluid's.
    pub tc_given: bool,
    /// One point per temperature, in the order given.
    pub points: Vec<Point>,
    /// How each run was brought to completion.
    pub done: Vec<Done>,
    /// `ln tau` against `ln (T_c - T)` over the points with a `tau`, when there are 3.
    pub power_law: Option<LineFit>,
    /// The files written (or found up to date).
    pub files: Vec<String>,
}

/// Checks the temperatures (each finite, in `(0, T_c)`, none repeated), the fraction and
/// the number of jobs.
pub fn check_options(scene: &ValidScene, opts: &RelaxationOptions) -> Result<(), SceneError> {
    let tc = opts.tc(scene);
    if opts.temperatures.is_empty() {
        return Err(SceneError::new(
            "--temperatures",
            "(none)",
            "one or more initial temperatures, comma-separated",
        ));
    }
    for (k, &t) in opts.temperatures.iter().enumerate() {
        let key = format!("--temperatures[{k}]");
        if !(t > 0.0 && t < tc) {
            return Err(SceneError::new(
                &key,
                fmt_f64(t),
                format!(
                    "in (0, T_c) with T_c = {}, {} (above it the mixture does not demix)",
                    fmt_f64(tc),
                    if opts.tc.is_some() {
                        "given by --tc"
                    } else {
                        "the critical temperature of the scene's fluid"
                    }
                ),
            ));
        }
        if opts.temperatures[..k].contains(&t) {
            return Err(SceneError::new(
                &key,
                fmt_f64(t),
                "a temperature not given before",
            ));
        }
    }
    if !(opts.fraction > 0.0 && opts.fraction < 1.0) {
        return Err(SceneError::new(
            "--fraction",
            fmt_f64(opts.fraction),
            "in (0, 1)",
        ));
    }
    if opts.batch.jobs == 0 {
        return Err(SceneError::new("--jobs", "0", "a whole number >= 1"));
    }
    Ok(())
}

/// `relaxation.csv`: `T_init,Tc_minus_T,tau,tau_stderr,t_F,equilibrated,residual,
/// fit_points,fit_t0,fit_t1,S_initial,S_eq,run`. `tau`, `tau_stderr` and `t_F` are empty
/// for a run that is not equilibrated (`equilibrated` = `no`), `tau` also when its late
/// part holds fewer than 3 outputs; `residual` is the largest deficit over the run's
/// second half as a fraction of the total change.
pub fn csv_text(points: &[Point]) -> String {
    let mut text = String::from(
        "T_init,Tc_minus_T,tau,tau_stderr,t_F,equilibrated,residual,fit_points,fit_t0,fit_t1,\
         S_initial,S_eq,run\n",
    );
    for p in points {
        let r = &p.relaxation;
        let fit = r.tau.as_ref();
        let _ = writeln!(
            text,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            fmt_f64(p.t_init),
            fmt_f64(p.distance),
            cell(fit.map(|f| f.tau)),
            cell(fit.and_then(|f| f.tau_stderr)),
            cell(r.t_fraction),
            if r.equilibrated { "yes" } else { "no" },
            cell(Some(r.residual)),
            fit.map_or(String::new(), |f| f.line.points.to_string()),
            cell(fit.map(|f| f.span.0)),
            cell(fit.map(|f| f.span.1)),
            cell(Some(p.s_initial)),
            cell(Some(r.s_eq)),
            p.run
        );
    }
    text
}

/// The power law `tau ~ (T_c - T)^slope` over the points with a `tau`; `None` below 3.
pub fn power_law(points: &[Point]) -> Option<LineFit> {
    let (x, y): (Vec<f64>, Vec<f64>) = points
        .iter()
        .filter_map(|p| p.relaxation.tau.map(|f| (p.distance, f.tau)))
        .unzip();
    (x.len() >= 3).then(|| fit_power_law(&x, &y)).flatten()
}

/// `relaxation.md`.
pub fn markdown(scene: &ValidScene, study: &Study, rule: &RelaxationRule, command: &str) -> String {
    let sc = scene.scene();
    let lat = scene.lattice();
    let side = vec![lat.n.to_string(); lat.dim].join("x");
    let times = scene.output_times();
    let mut out = format!(
        "# Relaxation against the distance to T_c: {}\n\nWritten by `{command}`.\n\n## Setup\n\n",
        sc.name
    );
    let _ = writeln!(
        out,
        "- Scene `{}`: {side} lattice, box side {}, surface tension q = {}, mean mass \
         fraction {}; each temperature a run in `T-<T>/` to t = {} ({} outputs after t = 0).",
        sc.name,
        sig(lat.side, 6),
        sig(sc.surface_tension, 4),
        sig(sc.initial.mass_fraction, 4),
        sig(times[times.len() - 1], 4),
        times.len()
    );
    let _ = writeln!(
        out,
        "- T_c = {} ({}).",
        sig(study.tc, 6),
        if study.tc_given {
            "given by --tc"
        } else {
            "the fluid's critical temperature"
        }
    );
    let _ = writeln!(
        out,
        "- S_eq is the entropy at the last output. A run counts as equilibrated when the \
         deficit S_eq - S over its second half stays below {:e} of the total change; tau \
         comes from a least-squares line through ln(S_eq - S) against t on the outputs whose \
         deficit lies between {:e} and {:e} of the total change (the late part); t_F is the \
         first time the deficit falls below F = {:e} of the total change, interpolated in ln \
         of the deficit between outputs.",
        rule.tolerance, rule.tail.0, rule.tail.1, rule.fraction
    );
    out.push_str(
        "- The entropy deficit is quadratic in a mode's amplitude, so a mode relaxing as \
         exp(-t / tau_m) gives a deficit decaying as exp(-2 t / tau_m): tau here is tau_m / 2 \
         of the slowest mode.\n\n",
    );
    out.push_str(
        "| T_init | T_c - T | tau | tau stderr | t_F | equilibrated | residual | outputs fitted |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for p in &study.points {
        let r = &p.relaxation;
        let (tau, err, tf) = match (&r.tau, r.equilibrated) {
            (Some(f), _) => (
                sig(f.tau, 4),
                f.tau_stderr.map_or("-".into(), |e| sig(e, 2)),
                r.t_fraction.map_or("-".into(), |t| sig(t, 4)),
            ),
            (None, true) => (
                "no fit".into(),
                "-".into(),
                r.t_fraction.map_or("-".into(), |t| sig(t, 4)),
            ),
            (None, false) => ("not equilibrated".into(), "-".into(), "-".into()),
        };
        let _ = writeln!(
            out,
            "| {} | {} | {tau} | {err} | {tf} | {} | {} | {} |",
            sig(p.t_init, 6),
            sig(p.distance, 4),
            if r.equilibrated { "yes" } else { "no" },
            sig(r.residual, 2),
            r.tau.map_or("-".into(), |f| f.line.points.to_string())
        );
    }
    let notes: Vec<String> = study
        .points
        .iter()
        .filter_map(|p| {
            p.relaxation
                .note
                .as_ref()
                .map(|n| format!("- T_init = {}: {n}.", sig(p.t_init, 6)))
        })
        .collect();
    if !notes.is_empty() {
        out.push('\n');
        out.push_str(&notes.join("\n"));
        out.push('\n');
    }
    out.push_str("\n## Power law\n\n");
    let with_tau = study
        .points
        .iter()
        .filter(|p| p.relaxation.tau.is_some())
        .count();
    match &study.power_law {
        Some(f) => {
            let _ = writeln!(
                out,
                "A line through ln tau against ln(T_c - T) over the {with_tau} temperatures with a \
                 relaxation time: tau ~ (T_c - T)^(-z nu) with z nu = {}{} (regression standard \
                 error); see relaxation.png.",
                sig(-f.slope, 4),
                f.slope_stderr
                    .map_or(String::new(), |e| format!(" +- {}", sig(e, 2)))
            );
        }
        None => {
            let _ = writeln!(
                out,
                "{with_tau} temperatures have a relaxation time; a power law needs at least 3, so \
                 none is fitted."
            );
        }
    }
    out
}

/// Draws `relaxation.png`: `tau` against `T_c - T`; false when no point has a `tau`.
fn draw(path: &Path, title: &str, study: &Study) -> Result<bool, Error> {
    let points: Vec<(f64, f64)> = study
        .points
        .iter()
        .filter_map(|p| p.relaxation.tau.map(|f| (p.distance, f.tau)))
        .collect();
    if points.is_empty() {
        return Ok(false);
    }
    let mut series = vec![Series {
        label: "tau (exponential fit of the entropy deficit)".into(),
        points: points.clone(),
        style: Style::Markers,
    }];
    let (x0, x1) = points.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), p| {
        (a.min(p.0), b.max(p.0))
    });
    if let Some(f) = &study.power_law {
        let at = |x: f64| (x, (f.intercept + f.slope * x.ln()).exp());
        series.push(Series::line(
            format!("tau ~ (T_c - T)^(-{})", sig(-f.slope, 3)),
            vec![at(x0), at(x1)],
        ));
    }
    let (y0, y1) = series
        .iter()
        .flat_map(|s| s.points.iter())
        .fold((f64::INFINITY, 0.0_f64), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    let mut frame = Frame::new(title, Axis::log("T_c - T_init"), Axis::log("tau"));
    // Padded: a log axis spanning less than a decade gets no tick labels.
    frame.x.range = Some((x0 / 3.0, x1 * 3.0));
    frame.y.range = Some((y0 / 3.0, y1 * 3.0));
    frame.y_ticks = Some(&log_ticks);
    plot(path, &frame, &series)?;
    Ok(true)
}

/// Runs (or completes) the study, measures each run's relaxation and writes the outputs.
pub fn study(scene: &ValidScene, opts: &RelaxationOptions) -> Result<Study, Error> {
    check_options(scene, opts)?;
    let tc = opts.tc(scene);
    let batch = Batch::of(
        &opts.batch,
        "relaxation",
        scene,
        &["initial.temperature", "initial.energy_per_molecule"],
    );
    let jobs: Vec<Job> = opts
        .temperatures
        .iter()
        .map(|&t| Job::at_temperature(t))
        .collect();
    let _lock = batch.prepare(&jobs)?;
    let done = batch.run(&jobs)?;
    let rule = RelaxationRule {
        fraction: opts.fraction,
        ..RelaxationRule::default()
    };
    let mut points = Vec::new();
    for (job, &t_init) in jobs.iter().zip(&opts.temperatures) {
        let trace = batch.run_dir(job).join("trace.csv");
        let (c, _) = curves::from_trace(&trace, scene.lattice().dim)?;
        let s: Vec<f64> = c
            .entropy
            .iter()
            .map(|e| e.map_or(f64::NAN, |e| e.value))
            .collect();
        points.push(Point {
            t_init,
            distance: tc - t_init,
            run: job.name.clone(),
            s_initial: s.first().copied().unwrap_or(f64::NAN),
            relaxation: relaxation(&c.t, &s, &rule),
        });
    }
    let mut study = Study {
        tc,
        tc_given: opts.tc.is_some(),
        power_law: power_law(&points),
        points,
        done,
        files: Vec::new(),
    };
    let texts = [
        ("relaxation.csv", csv_text(&study.points)),
        (
            "relaxation.md",
            markdown(scene, &study, &rule, &opts.batch.command),
        ),
    ];
    let wrote = write_texts(&opts.batch.out, &texts, opts.batch.force)?;
    study.files = texts.iter().map(|t| t.0.to_string()).collect();
    let png = opts.batch.out.join("relaxation.png");
    if wrote || !png.exists() {
        let title = format!("{}: relaxation time against T_c - T", scene.scene().name);
        if !draw(&png, &title, &study)? && png.exists() {
            std::fs::remove_file(&png)
                .map_err(|e| Error::io(format!("removing {}", png.display()), e))?;
        }
    }
    if png.exists() {
        study.files.push("relaxation.png".into());
    }
    Ok(study)
}
