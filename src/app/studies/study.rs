//! Accuracy against cost: one scene solved to its `t_end` by different integrators, each
//! timed in process CPU seconds and compared with a reference final state.

use crate::app::run::Stepper;
use crate::app::summary::SolverReport;
use crate::error::{Error, SceneError};
use crate::io::trace::Counters;
use crate::physics::model::Model;
use crate::scene::{LinearSpec, Method, SolverChange, ValidScene};
use serde::{Deserialize, Deserializer, Serialize};

/// One integrator setting of a study.
#[derive(Clone, Debug, PartialEq)]
pub enum Setting {
    /// RK4 at this step.
    Rk4 {
        /// Step.
        dt: f64,
    },
    /// CVODE with this linear solver and relative tolerance (`atol = rtol * 1e-3`).
    Cvode {
        /// Linear solver.
        linear: LinearSpec,
        /// Relative tolerance.
        rtol: f64,
    },
}

impl Setting {
    /// A short label, e.g. `cvode/faer rtol=1e-6`.
    pub fn label(&self) -> String {
        match self {
            Setting::Rk4 { dt } => format!("rk4 dt={}", crate::number::fmt_f64(*dt)),
            Setting::Cvode { linear, rtol } => {
                format!("cvode/{} rtol={:e}", linear.name(), rtol)
            }
        }
    }
}

/// What one solve cost and produced.
#[derive(Clone, Debug)]
pub struct Solve {
    /// The setting.
    pub setting: Setting,
    /// Final state at `t_end`.
    pub y: Vec<f64>,
    /// Process CPU seconds of the integration (set-up included).
    pub cpu_s: f64,
    /// Solver report (statistics, timing split).
    pub report: SolverReport,
    /// Counters at the end.
    pub counters: Counters,
    /// Total entropy at each output time (the initial one first).
    pub entropy: Vec<f64>,
    /// Energy at the start and the end.
    pub energy: (f64, f64),
    /// The energy scale `sum |U_i| + E_st` at the start.
    pub energy_scale: f64,
}

impl Solve {
    /// Whether the entropy decreased between any two outputs.
    pub fn entropy_decreased(&self) -> bool {
        self.entropy.windows(2).any(|w| w[1] < w[0])
    }

    /// `(E_end - E_0) / sum |U_i|`.
    pub fn energy_drift(&self) -> f64 {
        (self.energy.1 - self.energy.0) / self.energy_scale
    }
}

/// The scene with `setting` applied (validated again).
pub fn configure(scene: &ValidScene, setting: &Setting) -> Result<ValidScene, SceneError> {
    let change = match setting {
        Setting::Rk4 { dt } => SolverChange {
            method: Method::Rk4,
            linear: None,
            rtol: None,
            atol: None,
            dt: Some(*dt),
        },
        Setting::Cvode { linear, rtol } => SolverChange {
            method: Method::Cvode,
            linear: Some(*linear),
            rtol: Some(*rtol),
            atol: Some(rtol * 1e-3),
            dt: None,
        },
    };
    scene.with_solver(&change)
}

/// Solves `scene` from its initial state through its output times to `t_end` with
/// `setting`, observing the invariants at each output.
pub fn solve(scene: &ValidScene, setting: &Setting) -> Result<Solve, Error> {
    let sc = configure(scene, setting)?;
    let model = sc.model();
    let mut y = sc.initial_state();
    let dt = match setting {
        Setting::Rk4 { dt } => *dt,
        Setting::Cvode { .. } => 0.0,
    };
    let mut s = model.scratch();
    let unphysical = |what, t| Error::Unphysical { what, t };
    let o0 = model.observe(&y, &mut s).map_err(|w| unphysical(w, 0.0))?;
    let mut entropy = vec![o0.entropy];
    let mut e_end = o0.energy;
    let cpu0 = cpu_time::ProcessTime::now();
    let mut st = Stepper::new(&sc, &model, &y, dt)?;
    let mut t = 0.0;
    for &t1 in sc.output_times() {
        st.advance(&model, &mut y, t, t1)?;
        t = t1;
        let o = model.observe(&y, &mut s).map_err(|w| unphysical(w, t))?;
        entropy.push(o.entropy);
        e_end = o.energy;
    }
    let cpu_s = cpu0.elapsed().as_secs_f64();
    Ok(Solve {
        setting: setting.clone(),
        y,
        cpu_s,
        report: st.report(&sc),
        counters: st.counters(),
        entropy,
        energy: (o0.energy, e_end),
        energy_scale: o0.energy_scale,
    })
}

/// Max and RMS differences of `x` and of `T` between two states of `model`.
pub fn state_error(model: &Model, y: &[f64], reference: &[f64]) -> [f64; 4] {
    let f = model.fluid();
    let n = model.particles();
    let (mut mx, mut sx, mut mt, mut stt) = (0.0f64, 0.0, 0.0f64, 0.0);
    for i in 0..n {
        let dx = (y[2 * i] - reference[2 * i]).abs();
        let t = f.temperature(y[2 * i], y[2 * i + 1]);
        let tr = f.temperature(reference[2 * i], reference[2 * i + 1]);
        let dt = (t - tr).abs();
        mx = mx.max(dx);
        sx += dx * dx;
        mt = mt.max(dt);
        stt += dt * dt;
    }
    [mx, (sx / n as f64).sqrt(), mt, (stt / n as f64).sqrt()]
}

/// The largest stable RK4 step of the scene at its initial state (as `demix run` finds
/// it: [`crate::app::run::scene_spectrum`]).
pub fn rk4_dt_max(scene: &ValidScene) -> Result<f64, Error> {
    crate::app::run::scene_spectrum(scene).map(|s| s.spectral.rk4_dt_max)
}

/// Options of `demix study`.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    /// CVODE relative tolerances of the sweep.
    pub rtols: Vec<f64>,
    /// RK4 steps of the sweep; empty: from the stability limit down, halving four times.
    pub dts: Vec<f64>,
    /// Linear solvers of the sweep; empty: those that suit the scene's size.
    pub linears: Vec<LinearSpec>,
    /// Runs per point; the median CPU time is kept.
    pub repeat: usize,
    /// Tolerance of the reference cross-check (CVODE against RK4 at a small step).
    pub reference_agreement: f64,
}

impl Default for StudyOptions {
    fn default() -> Self {
        StudyOptions {
            rtols: (2..=10).map(|k| 10f64.powi(-k)).collect(),
            dts: Vec::new(),
            linears: Vec::new(),
            repeat: 1,
            reference_agreement: 1e-8,
        }
    }
}

/// One row of `study.csv` (a failed point's numbers are NaN, written as empty fields).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Row {
    /// `rk4` or `cvode/<linear>`.
    pub method: String,
    /// The step (RK4) or rtol (CVODE).
    pub setting: f64,
    /// Median process CPU seconds.
    #[serde(deserialize_with = "nan_if_blank")]
    pub cpu_s: f64,
    /// Steps.
    pub steps: u64,
    /// RHS evaluations.
    pub rhs_evals: u64,
    /// Jacobian (or preconditioner Jacobian) evaluations.
    pub jac_evals: u64,
    /// Numeric factorisations.
    pub factorisations: u64,
    /// Max over particles of |x - x_ref| at t_end.
    #[serde(deserialize_with = "nan_if_blank")]
    pub err_x_max: f64,
    /// RMS over particles of x - x_ref.
    #[serde(deserialize_with = "nan_if_blank")]
    pub err_x_rms: f64,
    /// Max over particles of |T - T_ref|.
    #[serde(rename = "err_T_max", deserialize_with = "nan_if_blank")]
    pub err_t_max: f64,
    /// RMS over particles of T - T_ref.
    #[serde(rename = "err_T_rms", deserialize_with = "nan_if_blank")]
    pub err_t_rms: f64,
    /// |S - S_ref| / |S_ref| at t_end.
    #[serde(deserialize_with = "nan_if_blank")]
    pub entropy_rel_err: f64,
    /// (E(t_end) - E(0)) / sum |U_i|.
    #[serde(deserialize_with = "nan_if_blank")]
    pub energy_drift: f64,
    /// Whether the entropy decreased between two outputs.
    pub entropy_decreased: bool,
    /// Empty, or why this point failed.
    pub failure: String,
}

/// `study.csv` writes a number that is not finite as an empty field: it reads back as NaN.
fn nan_if_blank<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl Row {
    /// The row of a point that failed with `failure`.
    fn failed(method: String, setting: f64, failure: String) -> Self {
        Row {
            method,
            setting,
            cpu_s: f64::NAN,
            steps: 0,
            rhs_evals: 0,
            jac_evals: 0,
            factorisations: 0,
            err_x_max: f64::NAN,
            err_x_rms: f64::NAN,
            err_t_max: f64::NAN,
            err_t_rms: f64::NAN,
            entropy_rel_err: f64::NAN,
            energy_drift: f64::NAN,
            entropy_decreased: false,
            failure,
        }
    }
}

/// Reads `study.csv` back.
pub fn read_csv(path: &std::path::Path) -> Result<Vec<Row>, Error> {
    let what = || format!("reading {}", path.display());
    let invalid = |e: csv::Error| Error::io(what(), std::io::Error::other(e));
    csv::Reader::from_path(path)
        .map_err(invalid)?
        .deserialize()
        .collect::<Result<_, _>>()
        .map_err(invalid)
}

/// The outcome of a study.
#[derive(Debug)]
pub struct Study {
    /// The sweep, one row per setting.
    pub rows: Vec<Row>,
    /// CPU seconds of the reference.
    pub reference_cpu_s: f64,
    /// Max |x| and |T| difference between the CVODE reference and the RK4 cross-check.
    pub reference_agreement: [f64; 2],
    /// The RK4 stability limit.
    pub rk4_dt_max: f64,
}

/// Linear solvers that suit a model: dense up to 1024 particles, faer LU and GMRES with
/// its LU preconditioner up to 16384, GMRES with the FFT preconditioner always.
pub fn suitable_linears(model: &Model) -> Vec<LinearSpec> {
    let n = model.particles();
    let mut v = Vec::new();
    if n <= 1024 {
        v.push(LinearSpec::Dense);
    }
    if n <= 16384 {
        v.push(LinearSpec::Faer);
        v.push(LinearSpec::Gmres);
    }
    v.push(LinearSpec::GmresFft);
    v
}

fn final_entropy(model: &Model, y: &[f64]) -> f64 {
    model
        .observe(y, &mut model.scratch())
        .map(|o| o.entropy)
        .unwrap_or(f64::NAN)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The reference solution of a study (CVODE at rtol 1e-12), checked against RK4 at a
/// quarter of its stability limit; returns it and the max differences in `x` and `T`.
fn reference(
    scene: &ValidScene,
    model: &Model,
    dt_max: f64,
    tolerance: f64,
    progress: &mut impl FnMut(&str),
) -> Result<(Solve, [f64; 2]), Error> {
    progress("reference: CVODE (faer or GMRES) at rtol 1e-12");
    let ref_linear = if model.particles() <= 16384 && !model.terms().surface_tension {
        LinearSpec::Faer
    } else {
        LinearSpec::GmresFft
    };
    let reference = solve(
        scene,
        &Setting::Cvode {
            linear: ref_linear,
            rtol: 1e-12,
        },
    )?;
    progress("cross-check: RK4 at a quarter of its stability limit");
    let check = solve(scene, &Setting::Rk4 { dt: 0.25 * dt_max })?;
    let e = state_error(model, &check.y, &reference.y);
    if e[0] > tolerance || e[2] > tolerance {
        return Err(Error::UntrustedReference {
            dt: 0.25 * dt_max,
            x: e[0],
            temperature: e[2],
            tolerance,
        });
    }
    Ok((reference, [e[0], e[2]]))
}

/// The sweep: CVODE at each rtol with each linear solver, then RK4 at each step.
fn sweep(model: &Model, opts: &StudyOptions, dt_max: f64) -> Vec<Setting> {
    let mut settings = Vec::new();
    let linears = if opts.linears.is_empty() {
        suitable_linears(model)
    } else {
        opts.linears.clone()
    };
    for l in &linears {
        for &r in &opts.rtols {
            settings.push(Setting::Cvode {
                linear: *l,
                rtol: r,
            });
        }
    }
    let dts = if opts.dts.is_empty() {
        (0..5).map(|k| 0.95 * dt_max / f64::from(1 << k)).collect()
    } else {
        opts.dts.clone()
    };
    settings.extend(dts.iter().map(|&dt| Setting::Rk4 { dt }));
    settings
}

/// Solves one point `opts.repeat` times and measures it against `reference` (whose
/// final entropy is `s_ref`).
fn point(
    scene: &ValidScene,
    model: &Model,
    s: &Setting,
    repeat: usize,
    reference: &Solve,
    s_ref: f64,
) -> Row {
    let (method, value) = match s {
        Setting::Rk4 { dt } => ("rk4".to_string(), *dt),
        Setting::Cvode { linear, rtol } => (format!("cvode/{}", linear.name()), *rtol),
    };
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeat.max(1) {
        match solve(scene, s) {
            Ok(r) => {
                times.push(r.cpu_s);
                last = Some(r);
            }
            Err(e) => return Row::failed(method, value, e.to_string()),
        }
    }
    let r = last.expect("at least one repeat");
    let e = state_error(model, &r.y, &reference.y);
    Row {
        method,
        setting: value,
        cpu_s: median(times),
        steps: r.counters.steps,
        rhs_evals: r.counters.rhs_evals,
        jac_evals: r.counters.jac_evals,
        // SUNDIALS' dense solver factors once per linear-solver setup.
        factorisations: if matches!(
            s,
            Setting::Cvode {
                linear: LinearSpec::Dense,
                ..
            }
        ) {
            r.counters.lin_setups
        } else {
            r.report.timing().map_or(0, |t| t.factorisations)
        },
        err_x_max: e[0],
        err_x_rms: e[1],
        err_t_max: e[2],
        err_t_rms: e[3],
        entropy_rel_err: ((final_entropy(model, &r.y) - s_ref) / s_ref).abs(),
        energy_drift: r.energy_drift(),
        entropy_decreased: r.entropy_decreased(),
        failure: String::new(),
    }
}

/// Refuses a scene a study cannot be made of: one with a fixed bath. A study compares
/// CVODE and RK4 on the same ODE, and a fixed temperature turns the system into a DAE that
/// only IDA solves (RK4 cannot hold it, so there is no cross-check and no RK4 sweep).
pub fn refuse_unsupported(scene: &ValidScene) -> Result<(), SceneError> {
    use crate::scene::BathMode;
    match scene
        .scene()
        .baths
        .iter()
        .position(|b| b.mode == BathMode::Fixed)
    {
        Some(b) => Err(SceneError::new(
            &format!("baths[{b}].mode"),
            "fixed",
            "penalty: `demix study` does not support fixed baths (it compares CVODE with \
             RK4, and a fixed temperature makes the system a DAE that only IDA solves); \
             make the bath a penalty bath, or run the scene with `demix run`",
        )),
        None => Ok(()),
    }
}

/// Runs a study of `scene`: the reference, its cross-check, then the sweep. `progress` is
/// told each point as it starts. A scene with a fixed bath is refused
/// ([`refuse_unsupported`]).
pub fn study(
    scene: &ValidScene,
    opts: &StudyOptions,
    mut progress: impl FnMut(&str),
) -> Result<Study, Error> {
    refuse_unsupported(scene)?;
    let model = scene.model();
    let dt_max = rk4_dt_max(scene)?;
    let (reference, agreement) = reference(
        scene,
        &model,
        dt_max,
        opts.reference_agreement,
        &mut progress,
    )?;
    let s_ref = final_entropy(&model, &reference.y);
    let mut rows = Vec::new();
    for s in sweep(&model, opts, dt_max) {
        progress(&s.label());
        rows.push(point(scene, &model, &s, opts.repeat, &reference, s_ref));
    }
    Ok(Study {
        rows,
        reference_cpu_s: reference.cpu_s,
        reference_agreement: agreement,
        rk4_dt_max: dt_max,
    })
}

/// `study.csv`: one row per point, numbers in round-trip form, empty fields for a failed
/// point's numbers.
pub fn csv_text(study: &Study) -> String {
    let f = |v: f64| {
        if v.is_finite() {
            crate::number::fmt_f64(v)
        } else {
            String::new()
        }
    };
    let mut out = String::from(
        "method,setting,cpu_s,steps,rhs_evals,jac_evals,factorisations,err_x_max,err_x_rms,\
         err_T_max,err_T_rms,entropy_rel_err,energy_drift,entropy_decreased,failure\n",
    );
    for r in &study.rows {
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"\n",
            r.method,
            f(r.setting),
            f(r.cpu_s),
            r.steps,
            r.rhs_evals,
            r.jac_evals,
            r.factorisations,
            f(r.err_x_max),
            f(r.err_x_rms),
            f(r.err_t_max),
            f(r.err_t_rms),
            f(r.entropy_rel_err),
            f(r.energy_drift),
            r.entropy_decreased,
            r.failure.replace('"', "'")
        ));
    }
    out
}

/// The error targets of a study's summary: the cheapest point of each method reaching each.
const SUMMARY_TARGETS: [f64; 3] = [1e-4, 1e-6, 1e-8];

/// The larger of a point's max errors in x and T (NaN if it failed).
fn point_error(r: &Row) -> f64 {
    r.err_x_max.max(r.err_t_max)
}

/// The summary sentences of a study: for each error target, the cheapest point of each
/// method whose max error in x and in T is within it, and how many times cheaper the
/// cheapest method is than each other one.
pub fn summary_lines(study: &Study) -> Vec<String> {
    let mut methods: Vec<&str> = Vec::new();
    for r in &study.rows {
        if !methods.contains(&r.method.as_str()) {
            methods.push(&r.method);
        }
    }
    let mut lines = Vec::new();
    for target in SUMMARY_TARGETS {
        let mut best: Vec<&Row> = methods
            .iter()
            .filter_map(|m| {
                study
                    .rows
                    .iter()
                    .filter(|r| r.method == *m && r.failure.is_empty() && point_error(r) <= target)
                    .min_by(|a, b| a.cpu_s.total_cmp(&b.cpu_s))
            })
            .collect();
        best.sort_by(|a, b| a.cpu_s.total_cmp(&b.cpu_s));
        let Some(first) = best.first() else {
            lines.push(format!(
                "- Max error {target:.0e} in x and T: no point reaches it."
            ));
            continue;
        };
        let each: Vec<String> = best
            .iter()
            .map(|r| {
                let ratio = if std::ptr::eq(*r, *first) {
                    String::new()
                } else {
                    format!(", {:.1} times the cost", r.cpu_s / first.cpu_s)
                };
                let setting = if r.method == "rk4" {
                    format!("dt {:.3}", r.setting)
                } else {
                    format!("rtol {:.0e}", r.setting)
                };
                format!("{} at {setting}: {:.3} s{ratio}", r.method, r.cpu_s)
            })
            .collect();
        let missing: Vec<&str> = methods
            .iter()
            .filter(|m| !best.iter().any(|r| r.method == **m))
            .copied()
            .collect();
        let none = if missing.is_empty() {
            String::new()
        } else {
            format!("; not reached by {}", missing.join(", "))
        };
        lines.push(format!(
            "- Max error {target:.0e} in x and T, cheapest point of each method (CPU s): {}{none}.",
            each.join("; ")
        ));
    }
    lines
}

/// `study.md`: the command that wrote it, the reference, the summary and the table.
pub fn markdown(study: &Study, command: &str) -> String {
    let mut out = format!(
        "# Accuracy against run time\n\nWritten by `{command}`. Reference: CVODE at rtol 1e-12 ({:.2} CPU s), agreeing with RK4 at a quarter of its stability limit to {:.1e} in x and {:.1e} in T; `rk4_dt_max` = {}. Errors are the max over particles at `t_end`; RK4 settings are steps, CVODE's rtol.\n\n",
        study.reference_cpu_s,
        study.reference_agreement[0],
        study.reference_agreement[1],
        crate::number::fmt_f64(study.rk4_dt_max)
    );
    for line in summary_lines(study) {
        out.push_str(&line);
        out.push('\n');
    }
    out.push('\n');
    out.push_str(&table(study));
    out
}

/// The markdown table of a study.
pub fn table(study: &Study) -> String {
    let mut out = String::from(
        "| method | rtol or dt | CPU s | steps | RHS evals | factorisations | max err x | max err T | entropy rel. err | energy drift | S decreased |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in &study.rows {
        if r.failure.is_empty() {
            out.push_str(&format!(
                "| {} | {:.3e} | {:.3} | {} | {} | {} | {:.1e} | {:.1e} | {:.1e} | {:.1e} | {} |\n",
                r.method,
                r.setting,
                r.cpu_s,
                r.steps,
                r.rhs_evals,
                r.factorisations,
                r.err_x_max,
                r.err_t_max,
                r.entropy_rel_err,
                r.energy_drift,
                if r.entropy_decreased { "yes" } else { "no" }
            ));
        } else {
            out.push_str(&format!(
                "| {} | {:.3e} | failed: {} |||||||||\n",
                r.method, r.setting, r.failure
            ));
        }
    }
    out
}

/// `study.png`: log-log error (max over particles of |x - x_ref| and |T - T_ref|, the
/// larger) against CPU seconds, one labelled line per method.
pub fn plot(study: &Study, path: &std::path::Path, title: &str) -> Result<(), Error> {
    use crate::io::plot::{self, Axis, Frame, Series, Style};
    let pts: Vec<(&str, f64, f64)> = study
        .rows
        .iter()
        .filter(|r| r.failure.is_empty() && r.cpu_s > 0.0)
        .map(|r| {
            (
                r.method.as_str(),
                r.cpu_s,
                r.err_x_max.max(r.err_t_max).max(1e-16),
            )
        })
        .collect();
    if pts.is_empty() {
        return Err(Error::NothingToPlot);
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for &(_, c, e) in &pts {
        x0 = x0.min(c);
        x1 = x1.max(c);
        y0 = y0.min(e);
        y1 = y1.max(e);
    }
    let mut methods: Vec<&str> = pts.iter().map(|p| p.0).collect();
    methods.sort();
    methods.dedup();
    let series: Vec<Series> = methods
        .iter()
        .map(|&m| {
            let mut points: Vec<(f64, f64)> = pts
                .iter()
                .filter(|p| p.0 == m)
                .map(|p| (p.1, p.2))
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            Series {
                label: m.to_string(),
                points,
                style: Style::LineAndMarkers,
            }
        })
        .collect();
    let ticks = |v: &f64| format!("{v:.0e}");
    let frame = Frame {
        title,
        x: Axis {
            range: Some((x0 / 1.5, x1 * 1.5)),
            ..Axis::log("CPU seconds")
        },
        y: Axis {
            range: Some((y0 / 3.0, y1 * 3.0)),
            ..Axis::log("max error at t_end (x or T)")
        },
        size: (900, 600),
        caption_size: 22,
        margin: 15,
        label_areas: (45, 70),
        y_ticks: Some(&ticks),
    };
    plot::plot(path, &frame, &series)
}
