//! A run: from a validated scene to its output directory.

use crate::error::{Error, SceneError};
use crate::integrate::implicit::{Algebra, DaeModel, ModelProblem};
use crate::integrate::rk4::Rk4;
use crate::integrate::stability::{spectral_radius, Spectral};
use crate::io::checkpoint::{self, Checkpoint, History};
use crate::io::output::{self, Counters, Trace};
use crate::number::fmt_f64;
use crate::physics::model::{Model, Observables};
use crate::scene::{LinearSpec, Method, ValidScene};
use crate::sundials::{Cvode, Ida, Linear, OneStep, Options};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Power iterations allowed for the RK4 stability estimate.
pub const POWER_ITERATIONS: usize = 2000;

/// How `rk4_dt_max` is obtained (reported beside it).
pub const DT_MAX_METHOD: &str = "estimate: 2.785 / spectral radius of the Jacobian at the \
     initial state, by power iteration on central finite-difference J v (converged to 1e-4)";

/// Fraction of `rk4_dt_max` used when a scene gives no `solver.dt`.
pub const DEFAULT_DT_FRACTION: f64 = 0.8;

/// Options of `demix run` that are not part of the scene.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Replace the outputs of an earlier run in `out`, and allow `dt > rk4_dt_max`.
    pub force: bool,
    /// Start from this snapshot instead of the scene's initial state.
    pub init: Option<PathBuf>,
    /// No progress bar.
    pub quiet: bool,
    /// Set by SIGINT or SIGTERM: checkpoint and stop.
    pub interrupt: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// The derived parameters of a scene (what `demix check` prints), at state `y0`.
pub fn derived(scene: &ValidScene, model: &Model, spectral: &Spectral) -> Value {
    let lattice_spec = initial_state_spectrum(scene, model);
    let lat = model.lattice();
    let k = model.kernel();
    let fl = model.fluid();
    let s = scene.scene();
    let g = model.graph();
    let terms = model.terms();
    let t0 = s.initial.temperature;
    let vol = lat.volume();
    let sum_vf: f64 = g.f_sum * vol;
    json!({
        "name": s.name,
        "dim": lat.dim,
        "particles": lat.len(),
        "molecules_per_particle": fl.n_mol,
        "molecules": fl.n_mol * lat.len() as f64,
        "spacing": lat.spacing(),
        "h": k.h(),
        "particle_volume": vol,
        "neighbours": g.neighbours(0).len(),
        "pairs": g.pairs(),
        "unknowns": model.len(),
        "terms": {
            "surface_tension": terms.surface_tension,
            "soret": terms.soret,
            "bath": !model.baths().is_empty(),
        },
        "baths": model.baths().iter().map(|b| json!({
            "name": b.name, "particles": b.members.len(), "temperature": b.target, "rate": b.rate,
        })).collect::<Vec<_>>(),
        "jacobian_reach": if terms.surface_tension { "2h" } else { "h" },
        "a": fl.a,
        "critical_temperature": fl.critical_temperature(),
        "density_sum_times_volume": g.density * vol,
        "sum_v_f_over_integral_f": sum_vf / k.integral_f(),
        "fickian_diffusivity_at_t_init": t0.map(|t| s.transport.diffusion * t / fl.n0),
        "thermal_diffusivity": 2.0 * s.transport.conductivity / (lat.dim as f64 * fl.n0),
        "coexistence_at_t_init": t0.and_then(|t| fl.coexistence(t)).map(|(a, b)| [a, b]),
        "spinodal_at_t_init": t0.and_then(|t| fl.spinodal(t)).map(|(a, b)| [a, b]),
        "spectral_radius": spectral.rho,
        "rk4_dt_max": spectral.rk4_dt_max,
        "rk4_dt_max_method": DT_MAX_METHOD,
        "power_iterations": spectral.iterations,
        "stiffness_ratio": lattice_spec.map(|l| l.stiffness_ratio),
        "lattice_spectrum": lattice_spec,
        "lattice_spectrum_method": "eigenvalues of the 2x2 Fourier symbols of the Jacobian at the \
             initial state, its blocks averaged over particles per lattice offset",
        "output_times": scene.output_times().len(),
        "snapshots": scene.snapshot_indices(),
    })
}

fn initial_state_spectrum(
    scene: &ValidScene,
    model: &Model,
) -> Option<crate::integrate::stability::LatticeSpectrum> {
    crate::integrate::stability::lattice_spectrum(model, &scene.initial_state()).ok()
}

/// Initial state of a run: the scene's, or a snapshot's.
pub fn start_state(
    scene: &ValidScene,
    model: &Model,
    init: Option<&Path>,
) -> Result<Vec<f64>, Error> {
    let y = match init {
        Some(p) => {
            let mut y = output::read_snapshot(p, model.lattice(), model.fluid())?;
            y.resize(model.len(), 0.0); // the baths' heat counts from this start
            y
        }
        None => scene.initial_state(),
    };
    let mut y = y;
    // A fixed bath holds its particles at T* from the start.
    let fl = *model.fluid();
    for bath in model.baths().iter().filter(|b| b.fixed) {
        for &i in &bath.members {
            let i = i as usize;
            y[2 * i + 1] = fl.energy(y[2 * i], bath.target);
        }
    }
    let mut s = model.scratch();
    model
        .thermo_pass(&y, &mut s)
        .map_err(|e| Error::Refused(format!("the initial state is not physical: {e}")))?;
    Ok(y)
}

/// Demix writes these into a run directory; `--force` removes only these.
const OUTPUTS: &[&str] = &[
    "scene.json",
    "derived.json",
    "trace.csv",
    "summary.json",
    "checkpoint.json",
    "snapshots",
];

/// Refuses a non-empty output directory unless `force`.
fn refuse_existing(out: &Path, force: bool) -> Result<(), Error> {
    if out.exists() && !force {
        let non_empty = std::fs::read_dir(out)
            .map_err(|e| Error::io(format!("reading {}", out.display()), e))?
            .next()
            .is_some();
        if non_empty {
            return Err(Error::Refused(format!(
                "output directory {} exists and is not empty; choose another with --out, or \
                 pass --force to replace the outputs of the earlier run",
                out.display()
            )));
        }
    }
    Ok(())
}

fn prepare_dir(out: &Path, force: bool) -> Result<(), Error> {
    refuse_existing(out, force)?;
    if out.exists() {
        for name in OUTPUTS {
            let p = out.join(name);
            let r = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else if p.exists() {
                std::fs::remove_file(&p)
            } else {
                Ok(())
            };
            r.map_err(|e| Error::io(format!("removing {}", p.display()), e))?;
        }
    }
    std::fs::create_dir_all(out.join("snapshots"))
        .map_err(|e| Error::io(format!("creating {}", out.display()), e))
}

/// The integrator of a run: RK4 or CVODE, behind one interface.
pub enum Stepper {
    /// Fixed-step RK4.
    Rk4(Rk4),
    /// CVODE on the model problem.
    Cvode(Box<Cvode<ModelProblem>>),
    /// IDA on the model with fixed-temperature baths.
    Ida(Box<Ida<DaeModel>>),
}

impl Stepper {
    /// The integrator the scene asks for, starting from `(0, y0)`.
    pub fn new(scene: &ValidScene, model: &Model, y0: &[f64], dt: f64) -> Result<Self, Error> {
        Self::new_at(scene, model, 0.0, y0, dt)
    }

    /// As [`Stepper::new`], starting from `(t0, y0)`.
    pub fn new_at(
        scene: &ValidScene,
        model: &Model,
        t0: f64,
        y0: &[f64],
        dt: f64,
    ) -> Result<Self, Error> {
        let sv = &scene.scene().solver;
        match sv.method {
            Method::Rk4 => Ok(Stepper::Rk4(Rk4::new(model, dt))),
            Method::Ida => {
                let mut problem = DaeModel::new(model.clone()).map_err(Error::Run)?;
                let mut y = y0.to_vec();
                let yp = problem.consistent_start(&mut y).map_err(Error::Refused)?;
                let opts = solver_options(scene, model, y0);
                let id = problem.differential();
                let pat = problem.pattern();
                let (cp, ri) = (pat.col_ptr().to_vec(), pat.row_idx().to_vec());
                let t_first = scene
                    .output_times()
                    .iter()
                    .copied()
                    .find(|&t| t > t0)
                    .unwrap_or(t0 + 1.0);
                let ida = Ida::new(problem, t0, &y, &yp, &id, &cp, &ri, &opts, t_first)
                    .map_err(|e| Error::Run(format!("setting up IDA: {e}")))?;
                Ok(Stepper::Ida(Box::new(ida)))
            }
            Method::Cvode => {
                let (linear, algebra) = match sv.linear {
                    LinearSpec::Faer => (Linear::Custom, Algebra::Direct),
                    LinearSpec::Dense => (Linear::Dense, Algebra::Dense),
                    LinearSpec::Gmres => (
                        Linear::Gmres {
                            max_krylov: sv.krylov_dim,
                            analytic_jv: true,
                        },
                        Algebra::GmresLu,
                    ),
                    LinearSpec::GmresFft => (
                        Linear::Gmres {
                            max_krylov: sv.krylov_dim,
                            analytic_jv: false,
                        },
                        Algebra::GmresFft,
                    ),
                    LinearSpec::Auto => unreachable!("validation resolves solver.linear = auto"),
                };
                let mut problem = ModelProblem::new(model.clone(), algebra).map_err(Error::Run)?;
                problem.prec_gamma_ratio = sv.prec_gamma_ratio;
                let opts = solver_options(scene, model, y0);
                let (cp, ri) = match problem.pattern() {
                    Some(pat) => (pat.col_ptr().to_vec(), pat.row_idx().to_vec()),
                    None => (Vec::new(), Vec::new()),
                };
                let cv = Cvode::new(problem, t0, y0, &cp, &ri, linear, &opts)
                    .map_err(|e| Error::Run(format!("setting up CVODE: {e}")))?;
                Ok(Stepper::Cvode(Box::new(cv)))
            }
        }
    }

    /// Advances `y` from `t0` to `t1`; on failure `y` holds the last good state.
    pub fn advance(&mut self, model: &Model, y: &mut [f64], t0: f64, t1: f64) -> Result<(), Error> {
        match self {
            Stepper::Rk4(rk) => rk
                .advance(model, y, t0, t1)
                .map_err(|(what, t)| Error::Unphysical { what, t }),
            Stepper::Ida(_) => self
                .advance_pausable(model, y, t0, t1, 0, &mut || false)
                .map(|_| ()),
            Stepper::Cvode(cv) => {
                cv.advance(t1).map_err(|f| Error::Run(f.to_string()))?;
                if cv.t() < t1 {
                    return Err(Error::Run(format!(
                        "CVODE stopped at its stop time t = {} before t = {t1}",
                        cv.t()
                    )));
                }
                y.copy_from_slice(cv.y());
                Ok(())
            }
        }
    }

    /// Advances `y` from `(t0, step first)` towards `t1`, asking `pause` after each step.
    /// Returns `Some((t, next_step))` if paused before `t1` (`y` is then the state at `t`).
    pub fn advance_pausable(
        &mut self,
        model: &Model,
        y: &mut [f64],
        t0: f64,
        t1: f64,
        first: u64,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, Error> {
        match self {
            Stepper::Rk4(rk) => rk
                .advance_from(model, y, t0, t1, first, pause)
                .map_err(|(what, t)| Error::Unphysical { what, t }),
            Stepper::Cvode(cv) => step_until(cv.as_mut(), y, t1, pause, "CVODE"),
            Stepper::Ida(ida) => step_until(ida.as_mut(), y, t1, pause, "IDA"),
        }
    }

    /// Counters for the trace.
    pub fn counters(&self) -> Counters {
        match self {
            Stepper::Rk4(rk) => Counters {
                steps: rk.stats.steps,
                rhs_evals: rk.stats.rhs_evals,
                last_step: rk.dt(),
                last_order: 4,
                ..Default::default()
            },
            Stepper::Ida(ida) => {
                let s = ida.stats();
                Counters {
                    steps: s.steps,
                    rhs_evals: s.rhs_evals,
                    jac_evals: s.jac_evals,
                    lin_setups: s.lin_setups,
                    newton_iters: s.newton_iters,
                    newton_conv_fails: s.newton_conv_fails,
                    err_test_fails: s.err_test_fails,
                    last_step: s.last_step,
                    last_order: s.last_order,
                    ..Default::default()
                }
            }
            Stepper::Cvode(cv) => {
                let s = cv.stats();
                Counters {
                    steps: s.steps,
                    rhs_evals: s.rhs_evals + s.lin_rhs_evals,
                    jac_evals: s.jac_evals + s.prec_evals,
                    lin_setups: s.lin_setups,
                    newton_iters: s.newton_iters,
                    newton_conv_fails: s.newton_conv_fails,
                    err_test_fails: s.err_test_fails,
                    lin_iters: s.lin_iters,
                    last_step: s.last_step,
                    last_order: s.last_order,
                    ..Default::default()
                }
            }
        }
    }

    /// Solver settings and statistics for `summary.json`.
    pub fn report(&self, scene: &ValidScene) -> Value {
        let sv = &scene.scene().solver;
        match self {
            Stepper::Rk4(rk) => json!({
                "method": "rk4",
                "dt": rk.dt(),
                "steps": rk.stats.steps,
                "rhs_evals": rk.stats.rhs_evals,
            }),
            Stepper::Ida(ida) => json!({
                "method": "ida",
                "linear": "faer",
                "rtol": sv.rtol,
                "atol": sv.atol,
                "max_order": sv.max_order,
                "statistics": ida.stats(),
                "timing": ida.problem().timing(),
                "jacobian_nnz": ida.problem().pattern().nnz(),
            }),
            Stepper::Cvode(cv) => {
                let p = cv.problem();
                json!({
                    "method": "cvode",
                    "linear": sv.linear,
                    "rtol": sv.rtol,
                    "atol": sv.atol,
                    "max_order": sv.max_order,
                    "statistics": cv.stats(),
                    "algebra": p.algebra(),
                    "gmres_iterations_per_newton": if matches!(sv.linear, LinearSpec::Gmres | LinearSpec::GmresFft) {
                        let s = cv.stats();
                        Some(s.lin_iters as f64 / s.newton_iters.max(1) as f64)
                    } else { None },
                    "timing": p.timing,
                    "jacobian_nnz": p.pattern().map(|q| q.nnz()),
                    "jacobian_reach": if p.model().terms().surface_tension { "2h" } else { "h" },
                })
            }
        }
    }
}

/// Steps `it` one internal step at a time to `t1`, asking `pause` after each; the state at
/// `t1` by interpolation, or `Some((t, 0))` with the state at a pause.
fn step_until(
    it: &mut dyn OneStep,
    y: &mut [f64],
    t1: f64,
    pause: &mut dyn FnMut() -> bool,
    name: &str,
) -> Result<Option<(f64, u64)>, Error> {
    let fail = |f: crate::sundials::Failure| Error::Run(f.to_string().replacen("CVODE", name, 1));
    while it.time() < t1 {
        let t = it.one_step(t1).map_err(fail)?;
        if t < t1 && pause() {
            y.copy_from_slice(it.state());
            return Ok(Some((t, 0)));
        }
    }
    it.state_at(t1, y).map_err(fail)?;
    Ok(None)
}

/// The settings CVODE and IDA share, from the scene.
fn solver_options(scene: &ValidScene, model: &Model, y0: &[f64]) -> Options {
    let sv = &scene.scene().solver;
    Options {
        rtol: sv.rtol,
        atol: absolute_tolerances(model, y0, sv.absolute_tolerance()),
        max_order: sv.max_order,
        max_steps: sv.max_steps,
        initial_step: sv.initial_step,
        stop_time: *scene.output_times().last().expect("outputs"),
        max_gamma_change: sv.max_gamma_change,
    }
}

/// CVODE's absolute tolerances: `atol` for each x, `atol N0 T` for each U, with `T` the
/// mean initial temperature, so a user gives one number for a state of mixed scales.
pub fn absolute_tolerances(model: &Model, y0: &[f64], atol: f64) -> Vec<f64> {
    let f = model.fluid();
    let n = model.particles();
    let t_mean = (0..n)
        .map(|i| f.temperature(y0[2 * i], y0[2 * i + 1]))
        .sum::<f64>()
        / n as f64;
    let mut v: Vec<f64> = (0..2 * n)
        .map(|k| {
            if k % 2 == 0 {
                atol
            } else {
                atol * f.n_mol * t_mean
            }
        })
        .collect();
    // A bath's heat is O(N0 T) per held particle.
    v.extend(
        model
            .baths()
            .iter()
            .map(|b| atol * f.n_mol * t_mean * b.members.len() as f64),
    );
    v
}

/// Runs a scene, writing every output into `opts.out`. Returns the summary.
pub fn run(mut scene: ValidScene, opts: &RunOptions) -> Result<Value, Error> {
    refuse_existing(&opts.out, opts.force)?;
    let model = scene.model();
    let mut y = start_state(&scene, &model, opts.init.as_deref())?;
    let spectral = spectral_radius(&model, &y, POWER_ITERATIONS)
        .map_err(|e| Error::Refused(format!("stability estimate failed: {e}")))?;
    let is_rk4 = scene.scene().solver.method == Method::Rk4;
    let dt = match scene.scene().solver.dt {
        Some(dt) if is_rk4 => {
            if dt > spectral.rk4_dt_max && !opts.force {
                return Err(SceneError::new(
                    "solver.dt",
                    fmt_f64(dt),
                    format!(
                        "<= rk4_dt_max = {} (the estimated RK4 stability limit of this scene; \
                         pass --force to run anyway)",
                        fmt_f64(spectral.rk4_dt_max)
                    ),
                )
                .into());
            }
            if dt > spectral.rk4_dt_max && !opts.quiet {
                eprintln!(
                    "demix: warning: solver.dt = {} exceeds rk4_dt_max = {}; running anyway (--force)",
                    fmt_f64(dt),
                    fmt_f64(spectral.rk4_dt_max)
                );
            }
            dt
        }
        Some(dt) => dt,
        None => DEFAULT_DT_FRACTION * spectral.rk4_dt_max,
    };
    if is_rk4 {
        if !dt.is_finite() {
            return Err(SceneError::new("solver.dt", fmt_f64(dt), "a finite step").into());
        }
        scene = scene.with_dt(dt)?;
    }
    let info = derived(&scene, &model, &spectral);
    // Set up the integrator before touching the directory: a failure leaves it as it was.
    let stepper = Stepper::new(&scene, &model, &y, dt)?;
    prepare_dir(&opts.out, opts.force)?;
    let scene_json = serde_json::to_string_pretty(scene.scene()).expect("scene serialises") + "\n";
    output::write_atomic(&opts.out.join("scene.json"), scene_json.as_bytes())?;
    output::write_atomic(
        &opts.out.join("derived.json"),
        (serde_json::to_string_pretty(&info).expect("json") + "\n").as_bytes(),
    )?;
    let state = Checkpoint {
        format: 0,
        scene_digest: checkpoint::digest(&scene_json),
        next_output: 0,
        t: 0.0,
        interval_start: 0.0,
        step_in_interval: 0,
        y: std::mem::take(&mut y),
        work: Counters::default(),
        history: History::default(),
        trace_rows: 0,
        checksum: String::new(),
    };
    drive(
        &scene,
        &model,
        stepper,
        state,
        Trace::new(&bath_names(&model)),
        &info,
        opts,
    )
}

fn bath_names(model: &Model) -> Vec<String> {
    model.baths().iter().map(|b| b.name.clone()).collect()
}

/// Continues the run in `dir` from its checkpoint.
pub fn resume(
    dir: &Path,
    quiet: bool,
    interrupt: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
) -> Result<Value, Error> {
    let scene_path = dir.join("scene.json");
    let scene_text = std::fs::read_to_string(&scene_path).map_err(|e| {
        Error::Refused(format!(
            "cannot resume {}: no readable scene.json ({e})",
            dir.display()
        ))
    })?;
    let scene = crate::scene::parse(&scene_text, &[])?.validate()?;
    let model = scene.model();
    let cp = Checkpoint::read(dir, &scene_text, model.len())?;
    if cp.next_output > scene.output_times().len() {
        return Err(Error::Refused(format!(
            "the run in {} is complete; there is nothing to resume",
            dir.display()
        )));
    }
    let trace = Trace::read(&dir.join("trace.csv"), cp.trace_rows, &bath_names(&model))?;
    let info: Value = std::fs::read_to_string(dir.join("derived.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    // Everything is checked: from here on the directory may change.
    let dt = scene.scene().solver.dt.unwrap_or(0.0);
    let stepper = Stepper::new_at(&scene, &model, cp.t, &cp.y, dt)?;
    let opts = RunOptions {
        out: dir.to_path_buf(),
        force: true,
        init: None,
        quiet,
        interrupt,
    };
    drive(&scene, &model, stepper, cp, trace, &info, &opts)
}

/// The output loop shared by [`run`] and [`resume`]: from the state of `cp` to `t_end`,
/// writing the trace, snapshots and checkpoints.
fn drive(
    scene: &ValidScene,
    model: &Model,
    mut stepper: Stepper,
    cp: Checkpoint,
    mut trace: Trace,
    info: &Value,
    opts: &RunOptions,
) -> Result<Value, Error> {
    let snaps = scene.snapshot_indices();
    let times = scene.output_times().to_vec();
    let t_end = *times.last().expect("a valid scene has outputs");
    let every = scene.scene().run.checkpoint_outputs;
    let every_s = scene.scene().run.checkpoint_seconds;
    let mut scratch = model.scratch();
    let cpu0 = cpu_time::ProcessTime::now();
    let wall0 = Instant::now();
    let bar = progress_bar(opts.quiet);
    let trace_path = opts.out.join("trace.csv");
    let base = cp.work;
    let digest = cp.scene_digest.clone();
    let mut history = cp.history;
    let mut y = cp.y;
    let mut t = cp.t;
    let mut interval_start = cp.interval_start;
    let mut step = cp.step_in_interval;
    let mut last_checkpoint = Instant::now();
    let interrupted = || {
        opts.interrupt
            .as_ref()
            .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
    };
    let counters = |st: &Stepper| {
        Counters {
            cpu_s: cpu0.elapsed().as_secs_f64(),
            wall_s: wall0.elapsed().as_secs_f64(),
            ..st.counters()
        }
        .after(&base)
    };
    let save = |next: usize,
                t: f64,
                t0: f64,
                k: u64,
                y: &[f64],
                c: &Counters,
                h: &History,
                rows: usize| {
        Checkpoint {
            format: 0,
            scene_digest: digest.clone(),
            next_output: next,
            t,
            interval_start: t0,
            step_in_interval: k,
            y: y.to_vec(),
            work: *c,
            history: h.clone(),
            trace_rows: rows,
            checksum: String::new(),
        }
        .sealed()
        .write(&opts.out)
    };
    let mut failure: Option<Error> = None;
    let mut k = cp.next_output;
    while k <= times.len() {
        if k > 0 {
            let t1 = times[k - 1];
            let mut pause = || interrupted() || last_checkpoint.elapsed().as_secs_f64() > every_s;
            match stepper.advance_pausable(model, &mut y, interval_start, t1, step, &mut pause) {
                Err(e) => {
                    failure = Some(e);
                    break;
                }
                Ok(Some((tp, kp))) => {
                    // Paused between outputs: checkpoint, then stop or go on.
                    t = tp;
                    step = kp;
                    save(
                        k,
                        t,
                        interval_start,
                        step,
                        &y,
                        &counters(&stepper),
                        &history,
                        trace.rows(),
                    )?;
                    last_checkpoint = Instant::now();
                    if interrupted() {
                        failure = Some(Error::Interrupted {
                            t,
                            dir: opts.out.clone(),
                        });
                        break;
                    }
                    // A timed checkpoint: the integrator goes on from where it paused.
                    continue;
                }
                Ok(None) => {}
            }
            t = t1;
            interval_start = t1;
            step = 0;
        }
        let obs = match model.observe(&y, &mut scratch) {
            Ok(o) => o,
            Err(what) => {
                failure = Some(Error::Unphysical { what, t });
                break;
            }
        };
        let c = counters(&stepper);
        trace.push(t, &obs, &c, &y[model.state_len()..]);
        trace.write(&trace_path)?;
        history.push(&obs);
        if snaps.contains(&k) {
            write_snapshot(&opts.out, k, model, &y, &obs)?;
        }
        k += 1;
        if k % every == 0 || k > times.len() || last_checkpoint.elapsed().as_secs_f64() > every_s {
            save(k, t, t, 0, &y, &c, &history, trace.rows())?;
            last_checkpoint = Instant::now();
        }
        bar.set_position((t / t_end * 1000.0).round() as u64);
        bar.set_message(format!("t = {} / {}", fmt_f64(t), fmt_f64(t_end)));
        if interrupted() && k <= times.len() {
            failure = Some(Error::Interrupted {
                t,
                dir: opts.out.clone(),
            });
            break;
        }
    }
    bar.finish_and_clear();
    let solver = stepper.report(scene);
    let interrupted_run = matches!(failure, Some(Error::Interrupted { .. }));
    let summary = summarise(info, model, &y, &history, solver, t, failure.as_ref());
    if !interrupted_run {
        let text = serde_json::to_string_pretty(&summary).expect("summary serialises") + "\n";
        output::write_atomic(&opts.out.join("summary.json"), text.as_bytes())?;
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

fn progress_bar(quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {msg}  [{elapsed_precise}, ETA {eta}]")
            .expect("valid progress template"),
    );
    bar
}

fn write_snapshot(
    dir: &Path,
    k: usize,
    model: &Model,
    y: &[f64],
    obs: &Observables,
) -> Result<(), Error> {
    let base = dir.join("snapshots").join(format!("{k:04}"));
    output::write_snapshot_csv(&base.with_extension("csv"), model, y)?;
    let x: Vec<f64> = y[..model.state_len()].iter().step_by(2).copied().collect();
    output::write_field_png(&base.with_extension("png"), model, &x, 0.0, 1.0)?;
    // The temperature field is worth a picture when it is not uniform to the eye.
    if obs.t_max - obs.t_min > 1e-3 * obs.t_mean {
        let mut s = model.scratch();
        model
            .thermo_pass(y, &mut s)
            .map_err(|e| Error::Run(e.to_string()))?;
        let t: Vec<f64> = s.points.iter().map(|p| p.t).collect();
        let path = dir.join("snapshots").join(format!("{k:04}_T.png"));
        output::write_field_png(&path, model, &t, obs.t_min, obs.t_max)?;
    }
    Ok(())
}

fn summarise(
    info: &Value,
    model: &Model,
    y: &[f64],
    h: &History,
    solver: Value,
    t: f64,
    failure: Option<&Error>,
) -> Value {
    let (Some(first), Some(last)) = (&h.first, &h.last) else {
        return json!({
            "status": "failed",
            "error": failure.map(|e| e.to_string()),
            "derived": info,
        });
    };
    // With baths the energy changes by the heat they put in: the drift is the balance error.
    let heats = &y[model.state_len()..];
    let heat: f64 = heats.iter().sum();
    let energy_drift = (last.energy - first.energy - heat) / first.energy_scale;
    let mass_drift = (last.mass_a - first.mass_a) / first.mass_a;
    json!({
        "status": if failure.is_some() { "failed" } else { "complete" },
        "error": failure.map(|e| e.to_string()),
        "t": t,
        "derived": info,
        "solver": solver,
        "invariants": {
            "energy_initial": first.energy,
            "energy_final": last.energy,
            "energy_drift_relative": energy_drift,
            "bath_heat": model
                .baths()
                .iter()
                .zip(heats)
                .map(|(b, q)| (b.name.clone(), json!(q)))
                .collect::<serde_json::Map<String, Value>>(),
            "mass_a_initial": first.mass_a,
            "mass_a_final": last.mass_a,
            "mass_a_drift_relative": mass_drift,
            "entropy_initial": first.entropy,
            "entropy_final": last.entropy,
            "entropy_decreases_between_outputs": h.entropy_decreases,
            "largest_entropy_decrease": h.largest_entropy_decrease,
        },
        "equilibrium": equilibrium_check(model, y, last),
    })
}

/// Uniformity of `T` and `mu + mu_hat`, and, below `T_c`, the two phases against the
/// coexistence curve at the final mean temperature (MODEL.md section 7).
pub fn equilibrium_check(model: &Model, y: &[f64], o: &Observables) -> Value {
    let fl = model.fluid();
    let mut v = json!({
        "T_mean": o.t_mean,
        "T_spread": o.t_max - o.t_min,
        "mu_total_spread": o.mu_total_max - o.mu_total_min,
        "mu_spread": o.mu_max - o.mu_min,
    });
    let Some((xd, xl)) = fl.coexistence(o.t_mean) else {
        v["phase_separated"] = json!(false);
        return v;
    };
    // The coexistence curve is symmetric about 1/2 (see Fluid::coexistence): split there.
    let split = 0.5 * (xd + xl);
    let (mut nl, mut sl, mut nd, mut sd) = (0usize, 0.0, 0usize, 0.0);
    for xi in y[..model.state_len()].iter().step_by(2) {
        if *xi > split {
            nl += 1;
            sl += xi;
        } else {
            nd += 1;
            sd += xi;
        }
    }
    let separated = nl > 0 && nd > 0 && (o.x_max - o.x_min) > 0.5 * (xl - xd);
    v["phase_separated"] = json!(separated);
    v["coexistence_predicted"] = json!({"x_d": xd, "x_l": xl, "width": xl - xd});
    if separated {
        let (ml, md) = (sl / nl as f64, sd / nd as f64);
        v["a_rich"] = json!({"count": nl, "x_mean": ml});
        v["b_rich"] = json!({"count": nd, "x_mean": md});
        v["width"] = json!(ml - md);
        v["width_relative_error"] = json!((ml - md) / (xl - xd) - 1.0);
        v["mu_l_minus_mu_d"] = json!(fl.mu(ml, o.t_mean) - fl.mu(md, o.t_mean));
    }
    v
}
