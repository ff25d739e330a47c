//! `demix tolerance`: what the integrator's tolerance costs a coarsening study, and what
//! it changes in the study's observables. A pointwise error at `t_end` says little of a
//! coarsening run, whose domains sit wherever its noise put them; what a study measures is
//! the domain size `L1(t)` and the exponent fitted to it. So the scene is run at each of
//! several relative tolerances, one child run at a time (`DIR/rtol-<rtol>/`,
//! [`batch`](crate::app::studies::batch)), and each run is held against the tightest one, the
//! reference: its steps, wall and CPU time, energy drift, the largest relative deviation of
//! its `L1` from the reference's, and its exponent `L1 ~ t^a` fitted over the reference's
//! window, with the shift from the reference's exponent in units of that fit's regression
//! standard error.
//!
//! `solver.atol` follows each `rtol` (`ATOL_PER_RTOL * rtol`) unless the scene gives it,
//! when it stays as given: the study varies the one setting its name says. Written into
//! `DIR`: `tolerance.csv` (one row per tolerance, see [`csv_text`]) and `tolerance.md`.

use crate::app::analyze;
use crate::app::report::curves::Curves;
use crate::app::report::figures::sig;
use crate::app::studies::batch::{cell, write_texts, Batch, BatchOptions, Done, Job};
use crate::app::studies::ensemble_report::{self as report, check_window, Fit, Window};
use crate::app::summary::{SolverReport, Summary};
use crate::error::{Error, SceneError, SnapshotProblem, StudyProblem};
use crate::number::fmt_f64;
use crate::scene::{Method, SolverChange, ValidScene};
use crate::stats::LineFit;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What `demix tolerance` is asked.
pub struct ToleranceOptions {
    /// The relative tolerances, at least two; the tightest is the reference.
    pub rtols: Vec<f64>,
    /// The fit window, taken on the reference's `L1`.
    pub window: Window,
    /// The study directory and how its runs are run.
    pub batch: BatchOptions,
}

/// One tolerance's run, held against the reference.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance the run used.
    pub atol: f64,
    /// Its run directory's name.
    pub run: String,
    /// Integrator steps.
    pub steps: u64,
    /// The run's wall seconds at its last output.
    pub wall_s: f64,
    /// Its CPU seconds (all threads) at its last output.
    pub cpu_s: f64,
    /// Relative drift of the total energy, `(E_end - E_0) / E_0` (exactly conserved by the
    /// model, so the integrator's).
    pub energy_drift: f64,
    /// Largest `|L1 / L1_ref - 1|` over the fit window's outputs.
    pub l1_window: f64,
    /// Largest `|L1 / L1_ref - 1|` over every output after `t = 0` where both have a
    /// domain size.
    pub l1_all: f64,
    /// The fit of `ln L1` against `ln t` over the reference's window.
    pub fit: LineFit,
}

/// What [`study`] found.
pub struct Study {
    /// One point per tolerance, in the order asked.
    pub points: Vec<Point>,
    /// The index of the reference (the tightest tolerance) in `points`.
    pub reference: usize,
    /// The fit window, from the reference's curve.
    pub window: Fit,
    /// How each run was brought to completion.
    pub done: Vec<Done>,
    /// The files written (or found up to date), by name.
    pub files: Vec<String>,
}

impl Study {
    /// The reference point.
    pub fn reference(&self) -> &Point {
        &self.points[self.reference]
    }

    /// `(a - a_ref) / stderr_ref` of point `p` (`None` when the reference fit has no
    /// standard error).
    pub fn shift_in_stderr(&self, p: &Point) -> Option<f64> {
        let r = &self.reference().fit;
        r.slope_stderr
            .filter(|&e| e > 0.0)
            .map(|e| (p.fit.slope - r.slope) / e)
    }

    /// The loosest tolerance whose exponent lies within `k` of the reference fit's standard
    /// errors of the reference's, other than the reference itself.
    pub fn loosest_within(&self, k: f64) -> Option<&Point> {
        (self.points.iter().enumerate())
            .filter(|&(i, p)| {
                i != self.reference && self.shift_in_stderr(p).is_some_and(|d| d.abs() <= k)
            })
            .map(|(_, p)| p)
            .max_by(|a, b| a.rtol.total_cmp(&b.rtol))
    }
}

/// The run directory name of tolerance `rtol`: `rtol-1e-6`.
pub fn run_name(rtol: f64) -> String {
    format!("rtol-{rtol:e}")
}

/// The scene at tolerance `rtol`, validated as a scene file is (its `atol` following `rtol`
/// unless the scene gives one).
fn at_rtol(scene: &ValidScene, rtol: f64) -> Result<ValidScene, SceneError> {
    scene.with_solver(&SolverChange {
        method: scene.scene().solver.method,
        linear: None,
        rtol: Some(rtol),
        atol: None,
        dt: None,
    })
}

/// Checks the method (an implicit one, which has a tolerance), the tolerances (at least
/// two, distinct, each valid for the scene) and the window against the scene's output
/// times.
pub fn check_options(scene: &ValidScene, opts: &ToleranceOptions) -> Result<(), SceneError> {
    if scene.scene().solver.method == Method::Rk4 {
        return Err(SceneError::new(
            "solver.method",
            "rk4",
            "cvode or ida: the study varies solver.rtol, which fixed-step RK4 does not have \
             (give --set solver.method=cvode)",
        ));
    }
    if opts.rtols.len() < 2 {
        return Err(SceneError::new(
            "--rtols",
            opts.rtols
                .iter()
                .map(|r| fmt_f64(*r))
                .collect::<Vec<_>>()
                .join(","),
            "two or more relative tolerances, comma-separated (the tightest is the reference)",
        ));
    }
    for (k, &r) in opts.rtols.iter().enumerate() {
        let key = format!("--rtols[{k}]");
        if !(r > 0.0 && r < 1.0) {
            return Err(SceneError::new(&key, fmt_f64(r), "in (0, 1)"));
        }
        if opts.rtols[..k].contains(&r) {
            return Err(SceneError::new(
                &key,
                fmt_f64(r),
                "a tolerance not given before",
            ));
        }
        at_rtol(scene, r)?;
    }
    check_window(&opts.window, scene.output_times())
}

/// The jobs: one run per tolerance, with its `rtol` and the `atol` it validates to.
fn jobs(scene: &ValidScene, rtols: &[f64]) -> Result<Vec<Job>, SceneError> {
    rtols
        .iter()
        .map(|&r| {
            let atol = at_rtol(scene, r)?.scene().solver.absolute_tolerance();
            Ok(Job {
                name: run_name(r),
                sets: vec![
                    format!("solver.rtol={}", fmt_f64(r)),
                    format!("solver.atol={}", fmt_f64(atol)),
                ],
            })
        })
        .collect()
}

/// The wall and CPU seconds in the last row of a run's `trace.csv`.
fn last_times(dir: &Path) -> Result<(f64, f64), Error> {
    let path = dir.join("trace.csv");
    let cols = crate::app::report::curves::trace_numbers(&path, &["wall_s", "cpu_s"])?;
    match (cols[0].last(), cols[1].last()) {
        (Some(&w), Some(&c)) => Ok((w, c)),
        _ => Err(Error::ReadBack {
            path,
            problem: SnapshotProblem::Csv("no rows".into()),
        }),
    }
}

/// Steps of an implicit run's summary.
fn steps_of(solver: Option<&SolverReport>) -> Option<u64> {
    match solver? {
        SolverReport::Cvode { statistics, .. } | SolverReport::Ida { statistics, .. } => {
            Some(statistics.steps)
        }
        SolverReport::EulerMaruyama(r) | SolverReport::Trapezoidal(r) => Some(r.statistics.steps),
        SolverReport::MetropolisPairs(r) => Some(r.steps),
        SolverReport::Rk4 { .. } => None,
    }
}

/// Largest `|a_i / b_i - 1|` over the indices `at` where both are defined.
fn largest_deviation(a: &Curves, b: &Curves, at: impl Iterator<Item = usize>) -> f64 {
    at.filter_map(|i| Some(a.l1[i]?.value / b.l1[i]?.value - 1.0))
        .fold(0.0, |m, d| m.max(d.abs()))
}

/// Runs (or completes) the study, holds every run against the reference and writes
/// `tolerance.csv` and `tolerance.md`.
pub fn study(scene: &ValidScene, opts: &ToleranceOptions) -> Result<Study, Error> {
    check_options(scene, opts)?;
    let batch = Batch::of(
        &opts.batch,
        "tolerance",
        scene,
        &["solver.rtol", "solver.atol"],
    );
    let jobs = jobs(scene, &opts.rtols)?;
    let _lock = batch.prepare(&jobs)?;
    let done = batch.run(&jobs)?;
    let dirs: Vec<PathBuf> = jobs.iter().map(|j| batch.run_dir(j)).collect();
    let curves: Vec<Curves> = (dirs.iter())
        .map(|d| analyze::run_curves(d, None))
        .collect::<Result<_, _>>()?;
    let reference = (0..opts.rtols.len())
        .min_by(|&a, &b| opts.rtols[a].total_cmp(&opts.rtols[b]))
        .expect("two or more tolerances");
    let ref_curves = &curves[reference];
    for (c, d) in curves.iter().zip(&dirs) {
        if c.t != ref_curves.t {
            return Err(Error::Refused(crate::error::Refusal::Study(
                StudyProblem::Inconsistent {
                    dir: d.clone(),
                    what: "output times",
                },
            )));
        }
    }
    let window = report::fit(scene, &opts.window, ref_curves, &curves).map_err(|no| no.error())?;
    let mut points = Vec::new();
    for (k, (job, dir)) in jobs.iter().zip(&dirs).enumerate() {
        let summary = Summary::read(&dir.join("summary.json"))?;
        let missing = |what: &str| {
            Error::Report(crate::error::ReportProblem::Missing {
                what: format!("{what} in {}", dir.join("summary.json").display()),
            })
        };
        let steps = steps_of(summary.solver.as_ref()).ok_or_else(|| missing("the steps"))?;
        let energy_drift = (summary.invariants.as_ref())
            .map(|i| i.energy_drift_relative)
            .ok_or_else(|| missing("the invariants"))?;
        let (wall_s, cpu_s) = last_times(dir)?;
        let c = &curves[k];
        let all = (0..c.t.len()).filter(|&i| c.t[i] > 0.0);
        points.push(Point {
            rtol: opts.rtols[k],
            atol: at_rtol(scene, opts.rtols[k])?
                .scene()
                .solver
                .absolute_tolerance(),
            run: job.name.clone(),
            steps,
            wall_s,
            cpu_s,
            energy_drift,
            l1_window: largest_deviation(c, ref_curves, window.indices.iter().copied()),
            l1_all: largest_deviation(c, ref_curves, all),
            fit: window.per_seed[k],
        });
    }
    let mut study = Study {
        points,
        reference,
        window,
        done,
        files: Vec::new(),
    };
    let texts = [
        ("tolerance.csv", csv_text(&study)),
        ("tolerance.md", markdown(scene, &study, &opts.batch.command)),
    ];
    write_texts(&opts.batch.out, &texts, opts.batch.force)?;
    study.files = texts.iter().map(|t| t.0.to_string()).collect();
    Ok(study)
}

/// `tolerance.csv`: `rtol,atol,run,steps,wall_s,cpu_s,energy_drift,l1_dev_window,
/// l1_dev_all,a,a_stderr,a_shift,a_shift_in_stderr`, one row per tolerance in the order
/// asked; `a_shift` is `a - a_ref`, the last column that shift over the reference fit's
/// standard error.
pub fn csv_text(study: &Study) -> String {
    let mut s = String::from(
        "rtol,atol,run,steps,wall_s,cpu_s,energy_drift,l1_dev_window,l1_dev_all,a,a_stderr,\
         a_shift,a_shift_in_stderr\n",
    );
    let a_ref = study.reference().fit.slope;
    for p in &study.points {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            fmt_f64(p.rtol),
            fmt_f64(p.atol),
            p.run,
            p.steps,
            fmt_f64(p.wall_s),
            fmt_f64(p.cpu_s),
            fmt_f64(p.energy_drift),
            fmt_f64(p.l1_window),
            fmt_f64(p.l1_all),
            fmt_f64(p.fit.slope),
            cell(p.fit.slope_stderr),
            fmt_f64(p.fit.slope - a_ref),
            cell(study.shift_in_stderr(p)),
        );
    }
    s
}

/// The window's description, as the reference sets it.
fn window_line(f: &Fit) -> String {
    let (lo, hi) = f.bounds;
    let rule = match f.window {
        Window::Default => format!(
            "the default, the outputs where the reference's L1 lies between {} interface widths \
             ({}) and {} of the box side ({})",
            report::WINDOW_INTERFACE_WIDTHS,
            sig(lo, 4),
            report::WINDOW_BOX_FRACTION,
            sig(hi, 4)
        ),
        Window::Length(..) => format!(
            "the outputs where the reference's L1 lies in [{}, {}] (`--window-l`)",
            sig(lo, 4),
            sig(hi, 4)
        ),
        Window::Time(..) => format!(
            "the outputs with t in [{}, {}] (`--window-t`)",
            sig(lo, 4),
            sig(hi, 4)
        ),
    };
    format!(
        "Fit window: {rule}: {} outputs, t from {} to {}.",
        f.indices.len(),
        sig(f.span.0, 4),
        sig(f.span.1, 4)
    )
}

/// `tolerance.md`: the command, the set-up, the table and the loosest tolerances whose
/// exponent stays within one and two of the reference fit's standard errors.
pub fn markdown(scene: &ValidScene, study: &Study, command: &str) -> String {
    let sc = scene.scene();
    let lat = scene.lattice();
    let r = study.reference();
    let mut s = format!("# Tolerance of a coarsening study: {}\n\n", sc.name);
    let _ = writeln!(
        s,
        "Written by `{command}`: one run per tolerance, one at a time on this machine; the \
         tightest, rtol {:e}, is the reference.\n",
        r.rtol
    );
    let atol = if scene_gives_atol(study) {
        format!("fixed at {}, as the scene gives it", tol(r.atol))
    } else {
        "following rtol (1e-3 rtol)".to_string()
    };
    let n_side = lat.n;
    let _ = writeln!(
        s,
        "- Scene: {n_side}^{} particles, box side {}, {} with its linear solver `{}`, to t = \
         {}; atol {atol}.",
        lat.dim,
        sig(lat.side, 5),
        if sc.solver.method == Method::Ida {
            "IDA"
        } else {
            "CVODE"
        },
        serde_json::to_value(sc.solver.linear)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default(),
        sig(sc.run.t_end, 4),
    );
    let _ = writeln!(s, "- {}", window_line(&study.window));
    let _ = writeln!(
        s,
        "- L1 deviation: the largest |L1 / L1_ref - 1| over the window's outputs and over \
         every output; a: the fit of ln L1 against ln t over the window, +- its regression \
         standard error; shift: a - a_ref, and over the reference fit's standard error.\n"
    );
    s.push_str(
        "| rtol | atol | steps | wall s | wall / reference | CPU s | energy drift | L1 deviation \
         in window | L1 deviation, all outputs | a | a - a_ref | shift / stderr |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut order: Vec<&Point> = study.points.iter().collect();
    order.sort_by(|a, b| b.rtol.total_cmp(&a.rtol));
    for p in order {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {:.1e} | {:.1e} | {:.1e} | {}{} | {} | {} |",
            tol(p.rtol),
            tol(p.atol),
            p.steps,
            sig(p.wall_s, 3),
            sig(p.wall_s / r.wall_s, 3),
            sig(p.cpu_s, 3),
            p.energy_drift,
            p.l1_window,
            p.l1_all,
            sig(p.fit.slope, 4),
            p.fit
                .slope_stderr
                .map_or(String::new(), |e| format!(" +- {}", sig(e, 2))),
            sig(p.fit.slope - r.fit.slope, 2),
            study
                .shift_in_stderr(p)
                .map_or("-".to_string(), |v| format!("{v:.2}")),
        );
    }
    s.push('\n');
    for k in [1.0, 2.0] {
        let line = match study.loosest_within(k) {
            Some(p) => format!(
                "- The loosest tolerance whose exponent lies within {k} standard error{} of the \
                 reference's: rtol {:e}, {} steps against {}, {} of the reference's wall time; \
                 its L1 deviates by at most {:.1e} in the window.",
                if k == 1.0 { "" } else { "s" },
                p.rtol,
                p.steps,
                r.steps,
                sig(p.wall_s / r.wall_s, 3),
                p.l1_window
            ),
            None => format!(
                "- No looser tolerance has its exponent within {k} standard error{} of the \
                 reference's.",
                if k == 1.0 { "" } else { "s" }
            ),
        };
        s.push_str(&line);
        s.push('\n');
    }
    s
}

/// A tolerance in scientific notation to 12 significant digits (`1e-7`, not the product's
/// `1.0000000000000001e-7`).
fn tol(v: f64) -> String {
    let rounded: f64 = format!("{v:.11e}").parse().unwrap_or(v);
    format!("{rounded:e}")
}

/// Whether the runs' `atol` stayed fixed (the scene gives it) rather than following `rtol`.
fn scene_gives_atol(study: &Study) -> bool {
    let p = &study.points;
    p.iter().all(|q| q.atol == p[0].atol) && p.iter().any(|q| q.rtol != p[0].rtol)
}
