//! A run: from a validated scene to its output directory.

use crate::app::memory::MemoryEstimate;
use crate::app::stepper::Interval;
use crate::app::summary::{Derived, DistributedReport, RankReport, SolverReport, Summary};
use crate::distributed::{slab_cvode, SlabEulerMaruyama, SlabModel, SlabProblem, SlabRk4};
use crate::error::{DistributedProblem, Error, OutputOf, Refusal, ResumeProblem, SceneError};
use crate::integrate::stability::{noisy_uniform, Spectral, StartSpectrum};
use crate::io::atomic::{refuse_non_directory, refuse_unwritable, writable_dir, write_json};
use crate::io::checkpoint::{self, Checkpoint, History};
use crate::io::equilibrium::EquilibriumLog;
use crate::io::lock::DirLock;
use crate::io::picture::write_field_png;
use crate::io::snapshot::{self, npy, read_snapshot, Fields, Format};
use crate::io::structure::StructureLog;
use crate::io::trace::{Counters, Trace};
use crate::number::fmt_f64;
use crate::parallel::comm::World;
use crate::physics::domains::Coarsening;
use crate::physics::lattice::Lattice;
use crate::physics::model::{physical_state, HeldBath, Model};
use crate::physics::observe::Observables;
use crate::physics::thermo::Fluid;
use crate::physics::{Params, Transport};
use crate::scene::{LinearSpec, Method, SnapshotFormat, ValidScene};
use crate::sundials::DistributedCvode;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

// Where the tests and benches have found them.
pub use crate::app::stepper::{absolute_tolerances, Stepper};

/// Power iterations allowed for the RK4 stability estimate.
pub const POWER_ITERATIONS: usize = 2000;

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
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// Initial state of a run: the scene's, or a snapshot's.
pub fn start_state(
    scene: &ValidScene,
    model: &Model,
    init: Option<&Path>,
) -> Result<Vec<f64>, Error> {
    let (lat, fl, tr) = (model.lattice(), model.fluid(), model.transport());
    start_from(scene, lat, fl, tr, model.baths(), init)
}

/// [`start_state`] from the scene's physics `p` alone (no model: a distributed run's).
pub fn start_state_of(
    scene: &ValidScene,
    p: &Params,
    init: Option<&Path>,
) -> Result<Vec<f64>, Error> {
    start_from(scene, &p.lattice, &p.fluid, &p.transport, &p.baths, init)
}

fn start_from(
    scene: &ValidScene,
    lat: &Lattice,
    fl: &Fluid,
    tr: &Transport,
    baths: &[HeldBath],
    init: Option<&Path>,
) -> Result<Vec<f64>, Error> {
    let y = match init {
        Some(path) => {
            let mut y = read_snapshot(path, lat, fl)?;
            // The baths' heat counts from this start.
            y.resize(2 * lat.len() + baths.len(), 0.0);
            y
        }
        None => scene.initial_state(),
    };
    let mut y = y;
    // A fixed bath holds its particles at T* from the start.
    for bath in baths.iter().filter(|b| b.fixed) {
        for &i in &bath.members {
            let i = i as usize;
            y[2 * i + 1] = fl.energy(y[2 * i], bath.target);
        }
    }
    physical_state(fl, tr, &y, lat.len()).map_err(Refusal::InitialState)?;
    Ok(y)
}

/// The spectrum at the scene's own initial state: from the Fourier symbol when that state
/// is uniform up to its noise (no model is built), else by power iteration on the model.
pub fn scene_spectrum(scene: &ValidScene) -> Result<StartSpectrum, Error> {
    match scene.uniform_start() {
        Some(init) => noisy_uniform(&scene.physics(), &init).map_err(Error::Stability),
        None => {
            let model = scene.model();
            let y = start_state(scene, &model, None)?;
            StartSpectrum::measured(&model, &y, POWER_ITERATIONS).map_err(Error::Stability)
        }
    }
}

/// Demix writes these into a run directory; `--force` removes only these.
const OUTPUTS: &[&str] = &[
    "scene.json",
    "derived.json",
    "trace.csv",
    "summary.json",
    "checkpoint.json",
    "snapshots",
    "structure.csv",
    // `demix analyze`'s: stale once the run is replaced (the last three from before it
    // wrote into `analysis/`).
    "analysis",
    "domains.csv",
    "domains.png",
    // The equilibrium window's (`run.average_from`).
    "structure_mean.csv",
    "histograms.csv",
    "modes.csv",
    "autocorrelation.csv",
];

/// Refuses a non-empty output directory unless `force`.
fn refuse_existing(out: &Path, force: bool) -> Result<(), Error> {
    refuse_non_directory(out)?;
    if out.exists() && !force && crate::io::lock::holds_anything(out)? {
        return Err(Refusal::OutputExists {
            dir: out.to_path_buf(),
            of: OutputOf::Run,
        }
        .into());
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
    // The directory first, so that a refusal names `--out` itself.
    writable_dir(out)?;
    writable_dir(&out.join("snapshots"))
}

/// The fixed step of a run: RK4's and Euler-Maruyama's the scene's `solver.dt`, refused
/// above the method's stability limit unless `--force`, or a fraction of the limit; the
/// trapezoidal scheme's (A-stable) the scene's, or a multiple of Euler-Maruyama's limit.
fn fixed_step(scene: &ValidScene, spectral: &Spectral, opts: &RunOptions) -> Result<f64, Error> {
    use crate::integrate::stochastic::{
        EULER_DEFAULT_FRACTION, EULER_REAL_STABILITY, TRAPEZOIDAL_DEFAULT_MULTIPLE,
    };
    let euler_max = if spectral.rho > 0.0 {
        EULER_REAL_STABILITY / spectral.rho
    } else {
        f64::INFINITY
    };
    let method = scene.scene().solver.method;
    let (limit, name, default) = match method {
        Method::Rk4 => (
            Some(spectral.rk4_dt_max),
            "rk4_dt_max",
            DEFAULT_DT_FRACTION * spectral.rk4_dt_max,
        ),
        Method::EulerMaruyama => (
            Some(euler_max),
            "euler_dt_max",
            EULER_DEFAULT_FRACTION * euler_max,
        ),
        _ => (None, "", TRAPEZOIDAL_DEFAULT_MULTIPLE * euler_max),
    };
    let dt = match (scene.scene().solver.dt, limit) {
        (Some(dt), Some(max)) => {
            if dt > max && !opts.force {
                return Err(SceneError::new(
                    "solver.dt",
                    fmt_f64(dt),
                    format!(
                        "<= {name} = {} (the estimated {} stability limit of this scene; \
                         pass --force to run anyway)",
                        fmt_f64(max),
                        if method == Method::Rk4 {
                            "RK4"
                        } else {
                            "Euler-Maruyama"
                        }
                    ),
                )
                .into());
            }
            if dt > max && !opts.quiet {
                eprintln!(
                    "demix: warning: solver.dt = {} exceeds {name} = {}; running anyway (--force)",
                    fmt_f64(dt),
                    fmt_f64(max)
                );
            }
            dt
        }
        (Some(dt), None) => dt,
        (None, _) => default,
    };
    if !dt.is_finite() {
        return Err(SceneError::new("solver.dt", fmt_f64(dt), "a finite step").into());
    }
    Ok(dt)
}

/// The spectrum of a run's start and its step: the symbol when the run starts from the
/// scene's own state and that is uniform up to its noise; power iteration from a snapshot
/// or a non-uniform start, on the serial `model` or, distributed, on this rank's `slab`
/// (collective then). `None` on the ranks other than 0 (rank 0 decides the step).
fn start_step(
    scene: &ValidScene,
    model: Option<&Model>,
    slab: Option<&mut SlabModel>,
    y: &[f64],
    opts: &RunOptions,
    root: bool,
) -> Result<Option<(StartSpectrum, f64)>, Error> {
    let spectrum = match (scene.uniform_start().filter(|_| opts.init.is_none()), slab) {
        (Some(_), _) if !root => return Ok(None),
        (Some(init), _) => noisy_uniform(&scene.physics(), &init),
        (None, Some(slab)) => {
            let mine = slab.slab_of(y);
            crate::distributed::spectrum::measured(slab, &mine, POWER_ITERATIONS)
        }
        (None, None) => {
            let model = model.expect("a serial run holds its model");
            StartSpectrum::measured(model, y, POWER_ITERATIONS)
        }
    }
    .map_err(Refusal::Stability)?;
    if !root {
        return Ok(None);
    }
    let spectral = spectrum.spectral;
    let dt = if scene.scene().solver.method.is_fixed_step() {
        fixed_step(scene, &spectral, opts)?
    } else {
        scene
            .scene()
            .solver
            .dt
            .unwrap_or(DEFAULT_DT_FRACTION * spectral.rk4_dt_max)
    };
    Ok(Some((spectrum, dt)))
}

/// What a rank holds of the physics: the serial model, or for a distributed run its
/// slab's model only (no rank builds the whole model). Collective when `dist`.
fn held<'w>(
    world: &'w World,
    dist: bool,
    scene: &ValidScene,
    p: &Params,
) -> Result<(Option<Model>, Option<SlabModel<'w>>), Error> {
    if !dist {
        return Ok((Some(scene.model()), None));
    }
    let slab = SlabModel::new(world, p).map_err(|e| Error::from(Refusal::Distributed(e)));
    Ok((None, Some(agree(world, slab)?)))
}

/// Runs a scene, writing every output into `opts.out`. Returns the summary.
pub fn run(scene: ValidScene, opts: &RunOptions) -> Result<Summary, Error> {
    run_on(&World::alone(), scene, opts)
}

/// [`run`] on the ranks of `world`: an RK4 run under an MPI launcher is distributed over
/// them (bit for bit the serial run), other methods are refused on more than one rank.
/// Every rank reads the same scene; rank 0 writes every output from the state gathered at
/// output times. Collective.
pub fn run_on(world: &World, mut scene: ValidScene, opts: &RunOptions) -> Result<Summary, Error> {
    let dist = distributed(world, &scene)?;
    let root = world.is_root();
    // One writer: an existing directory is locked before anything looks at its files (so
    // `--force` cannot remove a live run's); a new one once it is made.
    let mut lock = agree(
        world,
        match root && opts.out.is_dir() {
            true => DirLock::acquire(&opts.out).map(Some),
            false => Ok(None),
        },
    )?;
    agree(
        world,
        if root {
            // Before the work, without creating it: an `--out` that cannot be written.
            refuse_existing(&opts.out, opts.force).and_then(|_| refuse_unwritable(&opts.out))
        } else {
            Ok(())
        },
    )?;
    agree(
        world,
        MemoryEstimate::for_run(&scene, dist, world.size())
            .refuse_if_too_big_for(world.ranks_here()),
    )?;
    let p = scene.physics();
    let (model, mut slab) = held(world, dist, &scene, &p)?;
    let y = agree(world, start_state_of(&scene, &p, opts.init.as_deref()))?;
    // The step from rank 0's estimate (power iteration where needed: on the slabs when
    // distributed).
    let found = start_step(&scene, model.as_ref(), slab.as_mut(), &y, opts, root);
    let found = agree(world, found)?;
    let mut dt = [found.as_ref().map_or(0.0, |f| f.1)];
    world.broadcast(&mut dt, 0);
    let dt = dt[0];
    if scene.scene().solver.method.is_fixed_step() {
        scene = scene.with_dt(dt)?;
    }
    let info = found.map(|(spectrum, _)| {
        let mut d = Derived::new(&scene, &spectrum);
        if dist {
            // One rank's share (rank 0's whole state counted in `root_bytes`).
            d.memory_estimate = Some(MemoryEstimate::distributed(&scene, world.size()));
        }
        d
    });
    // Set up the integrator before touching the directory: a failure leaves it as it was.
    let engine = agree(
        world,
        Engine::new(slab, &scene, model.as_ref(), (0.0, 0), &y, dt),
    )?;
    // Rank 0 alone keeps the whole state (it writes the outputs).
    let y = if dist && !root { Vec::new() } else { y };
    let scene_json = serde_json::to_string_pretty(scene.scene()).expect("scene serialises") + "\n";
    agree(
        world,
        match &info {
            Some(info) => prepare_dir(&opts.out, opts.force)
                .and_then(|_| {
                    if lock.is_none() {
                        lock = Some(DirLock::acquire(&opts.out)?);
                    }
                    Ok(())
                })
                .and_then(|_| {
                    crate::io::atomic::write_atomic(
                        &opts.out.join("scene.json"),
                        scene_json.as_bytes(),
                    )
                })
                .and_then(|_| write_json(&opts.out.join("derived.json"), info)),
            None => Ok(()),
        },
    )?;
    let start = Checkpoint {
        format: 0,
        scene_digest: checkpoint::digest(&scene_json),
        next_output: 0,
        t: 0.0,
        interval_start: 0.0,
        step_in_interval: 0,
        y,
        work: Counters::default(),
        history: History::default(),
        trace_rows: 0,
        noise_step: 0,
        equilibrium: None,
        sampler: None,
        checksum: String::new(),
    };
    let logs = Logs {
        trace: Trace::new(&bath_names(&p)),
        structure: StructureLog::default(),
        equilibrium: None,
    };
    let summary = Driver::new(world, &scene, model.as_ref(), engine, start, logs, opts).run(info);
    drop(lock);
    summary
}

/// Whether a run on `world` is distributed: an RK4 run, or a CVODE run with `gmres_fft`,
/// under an MPI launcher, even on one rank. Other methods run serially on one rank and are
/// refused on more.
fn distributed(world: &World, scene: &ValidScene) -> Result<bool, Error> {
    if !world.is_mpi() {
        return Ok(false);
    }
    let ranks = world.size();
    let sv = &scene.scene().solver;
    let (method, allowed) = match sv.method {
        Method::Rk4 | Method::EulerMaruyama => return Ok(true),
        Method::Cvode if sv.linear == LinearSpec::GmresFft => return Ok(true),
        _ if ranks == 1 => return Ok(false),
        Method::Cvode => {
            let linear = serde_json::to_value(sv.linear).expect("a linear solver name");
            let linear = linear.as_str().unwrap_or("?").to_string();
            (
                format!("cvode with solver.linear = {linear}"),
                "solver.linear = gmres_fft (the matrix-free solver with the distributed FFT \
                 preconditioner) or solver.method = rk4 on many ranks; faer and dense factor \
                 the whole Jacobian on one process, so run them without mpiexec or with -n 1"
                    .to_string(),
            )
        }
        Method::Trapezoidal => (
            "trapezoidal".to_string(),
            "one process: the trapezoidal scheme's Newton iteration runs on one process; run \
             it without mpiexec (or with -n 1), or use solver.method = euler_maruyama on many \
             ranks"
                .to_string(),
        ),
        Method::Ida => (
            "ida (fixed-temperature baths)".to_string(),
            "one process: IDA holds fixed baths as algebraic constraints solved by a sparse \
             LU of the whole Jacobian; run without mpiexec (or with -n 1), or make the baths \
             penalty baths (fixed = false) and use solver.method = rk4 or cvode with \
             solver.linear = gmres_fft"
                .to_string(),
        ),
    };
    Err(Refusal::Distributed(DistributedProblem::Method {
        ranks,
        method,
        allowed,
    })
    .into())
}

/// `r` if every rank of `world` succeeded; else this rank's error, or
/// [`DistributedProblem::OtherRank`] on a rank that succeeded. Collective (nothing on one
/// process outside MPI).
fn agree<T>(world: &World, r: Result<T, Error>) -> Result<T, Error> {
    if !world.is_mpi() || !world.any(r.is_err()) {
        return r;
    }
    r.and(Err(
        Refusal::Distributed(DistributedProblem::OtherRank).into()
    ))
}

/// The integrator of a run and where its state lives.
enum Engine<'w> {
    /// One process: the state is the driver's.
    Serial(Stepper),
    /// RK4 on the slabs of the world's ranks: each holds its slab, the driver's state is
    /// gathered on rank 0 after each pass.
    Slabs(Box<SlabRk4<'w>>),
    /// CVODE with `gmres_fft` on the slabs: each rank's CVODE vector is its slab, the
    /// driver's state is gathered on rank 0 after each pass; with this rank's vector at
    /// the end of the last pass (the output's or the pause's state).
    SlabCvode(Box<DistributedCvode<'w, SlabProblem<'w>>>, Vec<f64>),
    /// Euler-Maruyama on the slabs, as RK4's.
    SlabEuler(Box<SlabEulerMaruyama<'w>>),
}

impl<'w> Engine<'w> {
    /// The scene's integrator from `(t0, y0)`, a stochastic scheme's next step global step
    /// `noise_step`: on the slabs of `slab` when distributed, else on the serial `model`.
    fn new(
        slab: Option<SlabModel<'w>>,
        scene: &ValidScene,
        model: Option<&Model>,
        (t0, noise_step): (f64, u64),
        y0: &[f64],
        dt: f64,
    ) -> Result<Self, Error> {
        let method = scene.scene().solver.method;
        if let Some(m) = slab {
            if method == Method::Rk4 {
                return Ok(Engine::Slabs(Box::new(SlabRk4::new(m, y0, dt))));
            }
            if method == Method::EulerMaruyama {
                let th = scene.thermal();
                let em = SlabEulerMaruyama::new(m, y0, dt, th, noise_step);
                return Ok(Engine::SlabEuler(Box::new(em)));
            }
            let opts = crate::app::stepper::solver_options_of(scene, &scene.physics(), y0);
            let problem = SlabProblem::new(m);
            let cv = slab_cvode(problem, t0, y0, scene.scene().solver.krylov_dim, &opts).map_err(
                |e| crate::error::SolverError::Setup {
                    solver: crate::error::Integrator::Cvode,
                    message: e,
                },
            )?;
            let at = cv.y().to_vec();
            Ok(Engine::SlabCvode(Box::new(cv), at))
        } else {
            let model = model.expect("a serial run holds its model");
            if method.is_stochastic() {
                return Stepper::stochastic_at(scene, model, y0, dt, noise_step)
                    .map(Engine::Serial);
            }
            Stepper::new_at(scene, model, t0, y0, dt).map(Engine::Serial)
        }
    }

    /// The global index of a stochastic scheme's next step (0 for the others).
    fn next_noise_step(&self) -> u64 {
        match self {
            Engine::Serial(s) => s.next_noise_step(),
            Engine::SlabEuler(e) => e.scheme().next_step(),
            Engine::Slabs(_) | Engine::SlabCvode(..) => 0,
        }
    }

    fn counters(&self) -> Counters {
        match self {
            Engine::Serial(s) => s.counters(),
            Engine::Slabs(r) => Counters {
                steps: r.stats().steps,
                rhs_evals: r.stats().rhs_evals,
                last_step: r.dt(),
                last_order: 4,
                ..Default::default()
            },
            Engine::SlabCvode(cv, _) => crate::app::stepper::cvode_counters(&cv.stats()),
            Engine::SlabEuler(e) => {
                crate::app::stepper::stochastic_counters(&e.scheme().stats, e.scheme().dt())
            }
        }
    }

    /// The model of a distributed engine's rank.
    fn slab_model(&self) -> Option<&SlabModel<'w>> {
        match self {
            Engine::Serial(_) => None,
            Engine::Slabs(r) => Some(r.model()),
            Engine::SlabCvode(cv, _) => Some(cv.problem().model()),
            Engine::SlabEuler(e) => Some(e.model()),
        }
    }

    fn report(&self, scene: &ValidScene) -> SolverReport {
        match self {
            Engine::Serial(s) => s.report(scene),
            Engine::SlabEuler(e) => {
                let em = e.scheme();
                SolverReport::EulerMaruyama(crate::app::stepper::stochastic_report(
                    scene,
                    em.dt(),
                    &em.stats,
                    &em.timing,
                    e.wall_s,
                    None,
                ))
            }
            Engine::Slabs(r) => SolverReport::Rk4 {
                dt: r.dt(),
                steps: r.stats().steps,
                rhs_evals: r.stats().rhs_evals,
            },
            Engine::SlabCvode(cv, _) => {
                let sv = &scene.scene().solver;
                let (s, timing) = (cv.stats(), cv.problem().timing);
                let timing = timing.with_vector_work(cv.vector_work());
                let wall = cv.wall_seconds();
                SolverReport::Cvode {
                    linear: sv.linear,
                    rtol: sv.rtol,
                    atol: sv.absolute_tolerance(),
                    max_order: sv.max_order,
                    statistics: s,
                    algebra: crate::integrate::implicit::Algebra::GmresFft,
                    gmres_iterations_per_newton: Some(
                        s.lin_iters as f64 / s.newton_iters.max(1) as f64,
                    ),
                    timing,
                    jacobian_nnz: None,
                    jacobian_reach: crate::app::summary::Reach::of(
                        scene.physics().surface_tension > 0.0,
                    ),
                    integrator_wall_s: Some(wall),
                    rhs_equivalents_per_step: crate::app::summary::rhs_equivalents_per_step(
                        wall,
                        s.steps,
                        timing.rhs_s,
                        s.rhs_evals + s.lin_rhs_evals,
                    ),
                }
            }
        }
    }
}

fn bath_names(p: &Params) -> Vec<String> {
    p.baths.iter().map(|b| b.name.clone()).collect()
}

/// Continues the run in `dir` from its checkpoint.
pub fn resume(
    dir: &Path,
    quiet: bool,
    interrupt: Option<Arc<AtomicBool>>,
) -> Result<Summary, Error> {
    resume_on(&World::alone(), dir, quiet, interrupt)
}

/// [`resume`] on the ranks of `world`, distributed as [`run_on`] (on any number of ranks,
/// whatever the run was started on: the checkpoint holds the global state). Collective.
pub fn resume_on(
    world: &World,
    dir: &Path,
    quiet: bool,
    interrupt: Option<Arc<AtomicBool>>,
) -> Result<Summary, Error> {
    // One writer: rank 0 holds a run directory's lock for the whole resumed run (a
    // directory without a scene is refused below, and not locked).
    let lock = agree(
        world,
        match world.is_root() && dir.join("scene.json").is_file() {
            true => DirLock::acquire(dir).map(Some),
            false => Ok(None),
        },
    )?;
    let read = read_resume(dir);
    let (scene, mut cp, logs, info) = agree(world, read)?;
    let dist = distributed(world, &scene)?;
    let estimate = MemoryEstimate::for_run(&scene, dist, world.size());
    agree(world, estimate.refuse_if_too_big_for(world.ranks_here()))?;
    let p = scene.physics();
    let (model, slab) = held(world, dist, &scene, &p)?;
    // Everything is checked: from here on the directory may change.
    let dt = scene.scene().solver.dt.unwrap_or(0.0);
    let engine = agree(
        world,
        Engine::new(
            slab,
            &scene,
            model.as_ref(),
            (cp.t, cp.noise_step),
            &cp.y,
            dt,
        ),
    )?;
    if dist && !world.is_root() {
        cp.y = Vec::new();
    }
    let opts = RunOptions {
        out: dir.to_path_buf(),
        force: true,
        init: None,
        quiet,
        interrupt,
    };
    let summary = Driver::new(world, &scene, model.as_ref(), engine, cp, logs, &opts).run(info);
    drop(lock);
    summary
}

type Resumed = (ValidScene, Checkpoint, Logs, Option<Derived>);

/// What resuming the run in `dir` starts from: its scene, checkpoint, logs and derived
/// parameters.
fn read_resume(dir: &Path) -> Result<Resumed, Error> {
    let scene_text = std::fs::read_to_string(dir.join("scene.json")).map_err(|error| {
        Refusal::Resume(ResumeProblem::NoScene {
            dir: dir.to_path_buf(),
            error,
        })
    })?;
    let scene = crate::scene::parse(&scene_text, &[])?.validate()?;
    let p = scene.physics();
    let cp = Checkpoint::read(dir, &scene_text, &p)?;
    if cp.next_output > scene.output_times().len() {
        return Err(Refusal::Resume(ResumeProblem::Complete(dir.to_path_buf())).into());
    }
    let equilibrium = match &cp.equilibrium {
        Some(acc) => Some(EquilibriumLog::read(dir, &p.lattice, acc.clone())?),
        None => None,
    };
    let logs = Logs {
        trace: Trace::read(&dir.join("trace.csv"), cp.trace_rows, &bath_names(&p))?,
        structure: StructureLog::read(&dir.join("structure.csv"), cp.trace_rows)?,
        equilibrium,
    };
    // An unreadable derived.json is not worth refusing the resume for: the summary says null.
    let info: Option<Derived> = std::fs::read_to_string(dir.join("derived.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    Ok((scene, cp, logs, info))
}

/// The files a run appends to at every output: `trace.csv` and `structure.csv`, each with
/// one row (block) per output.
struct Logs {
    trace: Trace,
    structure: StructureLog,
    /// The equilibrium window (`run.average_from`), once it has begun.
    equilibrium: Option<EquilibriumLog>,
}

/// Where the output loop of a pass ended.
enum Pass {
    /// At an output; go on to the next.
    Output,
    /// Paused between outputs for a timed checkpoint; go on integrating.
    Paused,
}

/// The output loop shared by [`run`] and [`resume`]: from the state of a checkpoint to
/// `t_end`, writing the trace, snapshots and checkpoints.
struct Driver<'a> {
    world: &'a World,
    scene: &'a ValidScene,
    /// The serial model (`None` for a distributed run: each rank holds its slab's).
    model: Option<&'a Model>,
    /// The scene's physics.
    p: Params,
    opts: &'a RunOptions,
    engine: Engine<'a>,
    /// Where the run is; its `work` is that of the earlier segments of a resumed run.
    at: Checkpoint,
    logs: Logs,
    scratch: Option<crate::physics::model::Scratch>,
    times: Vec<f64>,
    cpu0: cpu_time::ProcessTime,
    wall0: Instant,
    last_checkpoint: Instant,
    bar: indicatif::ProgressBar,
}

impl<'a> Driver<'a> {
    fn new(
        world: &'a World,
        scene: &'a ValidScene,
        model: Option<&'a Model>,
        engine: Engine<'a>,
        at: Checkpoint,
        logs: Logs,
        opts: &'a RunOptions,
    ) -> Self {
        Driver {
            world,
            scene,
            model,
            p: scene.physics(),
            opts,
            engine,
            at,
            logs,
            scratch: model.map(Model::scratch),
            times: scene.output_times().to_vec(),
            cpu0: cpu_time::ProcessTime::now(),
            wall0: Instant::now(),
            last_checkpoint: Instant::now(),
            bar: progress_bar(opts.quiet || !world.is_root()),
        }
    }

    /// Integrates to the last output (or a failure, or an interrupt), then writes
    /// `summary.json` (not when interrupted: the run is to be resumed).
    fn run(mut self, info: Option<Derived>) -> Result<Summary, Error> {
        let failure = self.outputs()?;
        self.bar.finish_and_clear();
        let mut summary = Summary::new(
            info,
            &self.p,
            &self.at.y,
            &self.at.history,
            self.engine.report(self.scene),
            self.at.t,
            failure.as_ref(),
        );
        summary.ranks = self.world.size();
        summary.window = (self.at.equilibrium.as_ref())
            .map(|a| crate::app::summary::WindowReport::of(a, self.p.lattice.len()));
        // Collective: every rank's exchanges, memory and time to rank 0.
        if let Some((halo_layers, blocks)) =
            (self.engine.slab_model()).map(|m| (m.geometry().halo, *m.blocks()))
        {
            let mine = RankReport {
                traffic: self.world.traffic(),
                peak_bytes: crate::app::memory::peak_resident_bytes().unwrap_or(0.0),
                cpu_s: self.cpu0.elapsed().as_secs_f64(),
            };
            if let Some(all) = self.world.gather(&mine.to_values(), 0) {
                summary.distributed = Some(DistributedReport {
                    ranks: self.world.size(),
                    halo_layers,
                    grid: [blocks.rows, blocks.layers],
                    per_rank: all
                        .chunks_exact(RankReport::VALUES)
                        .map(RankReport::from_values)
                        .collect(),
                });
            }
        }
        if self.world.is_root() && !matches!(failure, Some(Error::Interrupted { .. })) {
            write_json(&self.opts.out.join("summary.json"), &summary)?;
        }
        match failure {
            Some(e) => Err(e),
            None => Ok(summary),
        }
    }

    /// The outputs from the checkpoint's next one to the last. `Ok(Some(e))`: the run
    /// stopped with `e` and its summary is still to be written; `Err`: it could not be.
    fn outputs(&mut self) -> Result<Option<Error>, Error> {
        while self.at.next_output <= self.times.len() {
            if self.at.next_output > 0 {
                match self.advance() {
                    Err(e) => return Ok(Some(e)),
                    Ok(Pass::Paused) => {
                        let saved = if self.world.is_root() {
                            self.save(&self.counters())
                        } else {
                            Ok(())
                        };
                        agree(self.world, saved)?;
                        if self.interrupted() {
                            return Ok(Some(self.interruption()));
                        }
                        continue;
                    }
                    Ok(Pass::Output) => {}
                }
            }
            if let Err(what) = self.output()? {
                return Ok(Some(Error::Unphysical { what, t: self.at.t }));
            }
            if self.interrupted() && self.at.next_output <= self.times.len() {
                return Ok(Some(self.interruption()));
            }
        }
        Ok(None)
    }

    /// Integrates to the next output time, pausing for an interrupt or a timed checkpoint.
    fn advance(&mut self) -> Result<Pass, Error> {
        let span = Interval {
            t0: self.at.interval_start,
            t1: self.times[self.at.next_output - 1],
            first: self.at.step_in_interval,
        };
        let every_s = self.scene.scene().run.checkpoint_seconds;
        let (flag, since) = (self.opts.interrupt.clone(), self.last_checkpoint);
        let world = self.world;
        // Every rank pauses when any would: the same steps on each.
        // Rank 0 times the checkpoints (it writes them).
        let timed = || world.is_root() && since.elapsed().as_secs_f64() > every_s;
        let mut pause = || world.any(is_set(&flag) || timed());
        let paused = match &mut self.engine {
            Engine::Serial(stepper) => {
                let model = self.model.expect("a serial run holds its model");
                stepper.advance_pausable(model, &mut self.at.y, span, &mut pause)?
            }
            Engine::Slabs(rk) => {
                let r = rk.advance_from(span.t0, span.t1, span.first, &mut pause);
                if let Some(y) = rk.gather() {
                    self.at.y = y;
                }
                r.map_err(|(what, t)| Error::Unphysical { what, t })?
            }
            Engine::SlabEuler(em) => {
                let r = em.advance_from(span.t0, span.t1, span.first, &mut pause);
                if let Some(y) = em.gather() {
                    self.at.y = y;
                }
                r.map_err(|(what, t)| Error::Unphysical { what, t })?
            }
            Engine::SlabCvode(cv, local) => {
                // Every rank steps alike: CVODE's decisions come from reductions over all
                // ranks, and the pause is agreed.
                let mut paused = None;
                let mut failed = None;
                while cv.t() < span.t1 {
                    match cv.step(span.t1) {
                        Ok(t) if t < span.t1 && pause() => {
                            local.copy_from_slice(cv.y());
                            paused = Some((t, 0));
                            break;
                        }
                        Ok(_) => {}
                        Err(f) => {
                            failed = Some(f);
                            break;
                        }
                    }
                }
                if paused.is_none() && failed.is_none() {
                    if let Err(f) = cv.interpolate(span.t1, local) {
                        failed = Some(f);
                    }
                } else if failed.is_some() {
                    local.copy_from_slice(cv.y());
                }
                if let Some(all) = cv.problem().gather(local) {
                    self.at.y = all;
                }
                if let Some(f) = failed {
                    return Err(crate::app::stepper::stopped(f));
                }
                paused
            }
        };
        self.at.noise_step = self.engine.next_noise_step();
        Ok(match paused {
            Some((t, step)) => {
                self.at.t = t;
                self.at.step_in_interval = step;
                Pass::Paused
            }
            None => {
                self.at.t = span.t1;
                self.at.interval_start = span.t1;
                self.at.step_in_interval = 0;
                Pass::Output
            }
        })
    }

    /// Writes the output at the current time on rank 0 (the state is gathered there): its
    /// trace row, its snapshot if one is due, and a checkpoint if one is due. The inner
    /// error: the state is unphysical. Collective: every rank returns rank 0's outcome.
    fn output(&mut self) -> Result<Result<(), crate::error::Unphysical>, Error> {
        let k = self.at.next_output;
        // On the slabs, the observables are reduced over the ranks, and a snapshot's
        // fields gathered on rank 0 (no rank holds the whole model).
        // An npy snapshot of a distributed run is written by every rank at its offset.
        let snapshot = self.scene.snapshot_indices().contains(&k);
        let parallel = snapshot_format(self.scene) == Format::Npy;
        let observed = match &mut self.engine {
            Engine::Slabs(rk) => rk.observe().and_then(|o| {
                let fields = match (snapshot, parallel) {
                    (false, _) => Snap::None,
                    (true, false) => Snap::Whole(rk.fields()?),
                    (true, true) => Snap::Own(rk.own_fields()?),
                };
                Ok((Some(o), fields))
            }),
            Engine::SlabEuler(em) => em.observe().and_then(|o| {
                let fields = match (snapshot, parallel) {
                    (false, _) => Snap::None,
                    (true, false) => Snap::Whole(em.fields()?),
                    (true, true) => Snap::Own(em.own_fields()?),
                };
                Ok((Some(o), fields))
            }),
            Engine::SlabCvode(cv, local) => {
                let problem = cv.problem_mut();
                problem.observe(local).and_then(|o| {
                    let fields = match (snapshot, parallel) {
                        (false, _) => Snap::None,
                        (true, false) => Snap::Whole(problem.fields(local)?),
                        (true, true) => Snap::Own(problem.own_fields(local)?),
                    };
                    Ok((Some(o), fields))
                })
            }
            Engine::Serial(_) => Ok((None, Snap::None)),
        };
        let (obs, snap) = match observed {
            Ok(of) => of,
            Err(what) => return Ok(Err(what)),
        };
        let fields = match snap {
            Snap::None => None,
            Snap::Whole(f) => f.map(Taken::Fields),
            Snap::Own((runs, mine)) => {
                let snaps = self.opts.out.join("snapshots");
                let path = snapshot::snapshot_path(&snaps, k, Format::Npy);
                let lat = &self.p.lattice;
                let width = if self.p.surface_tension > 0.0 { 5 } else { 4 };
                npy::write_parallel(self.world, &path, lat, width, &runs, &mine)?;
                let blocks = *(self.engine.slab_model())
                    .expect("a distributed engine")
                    .blocks();
                // The pictures' x and T, on rank 0.
                let xt: Vec<f64> = mine
                    .chunks_exact(width)
                    .flat_map(|c| [c[0], c[2]])
                    .collect();
                drop(mine);
                let xt = self.world.gather(&xt, 0).map(|xt| blocks.to_global(&xt, 2));
                xt.map(|xt| Taken::Written {
                    x: xt.iter().step_by(2).copied().collect(),
                    t: xt.iter().skip(1).step_by(2).copied().collect(),
                    width,
                })
            }
        };
        let r = if self.world.is_root() {
            self.write_output(obs, fields)
        } else {
            self.at.next_output = k + 1;
            Ok(Ok(()))
        };
        agree_output(self.world, r)
    }

    /// Rank 0's part of [`Driver::output`]: the observables `obs` and the snapshot's
    /// `fields` of a distributed run, computed here from the serial model otherwise.
    fn write_output(
        &mut self,
        obs: Option<Observables>,
        fields: Option<Taken>,
    ) -> Result<Result<(), crate::error::Unphysical>, Error> {
        let k = self.at.next_output;
        let obs = match obs {
            Some(o) => o,
            None => {
                let model = self.model.expect("a serial run holds its model");
                let scratch = self.scratch.as_mut().expect("with its scratch");
                match model.observe(&self.at.y, scratch) {
                    Ok(o) => o,
                    Err(what) => return Ok(Err(what)),
                }
            }
        };
        let c = self.counters();
        let t = self.at.t;
        let n2 = 2 * self.p.lattice.len();
        let x: Vec<f64> = self.at.y[..n2].iter().step_by(2).copied().collect();
        let co = Coarsening::of(&self.p.lattice, &self.p.fluid, &x, obs.t_mean);
        let out = &self.opts.out;
        self.logs.structure.push(t, &co.structure);
        self.logs.structure.write(&out.join("structure.csv"))?;
        if self
            .scene
            .scene()
            .run
            .average_from
            .is_some_and(|t0| t >= t0)
        {
            let (lat, fl) = (&self.p.lattice, &self.p.fluid);
            let log = self
                .logs
                .equilibrium
                .get_or_insert_with(|| EquilibriumLog::new(lat));
            log.sample(fl, &self.at.y[..n2], &co.structure);
            log.output(t, lat, &self.at.y[..n2]);
            log.write_modes(out)?;
            self.at.equilibrium = Some(log.acc.clone());
        }
        let heats = &self.at.y[n2..];
        self.logs.trace.push(t, &obs, &co, &c, heats);
        self.logs.trace.write(&out.join("trace.csv"))?;
        self.at.history.push(&obs);
        if self.scene.snapshot_indices().contains(&k) {
            let lat = &self.p.lattice;
            match fields {
                Some(Taken::Fields(f)) => write_snapshot(&self.opts.out, k, self.scene, &f, &obs)?,
                Some(Taken::Written { x, t, width }) => {
                    let snaps = self.opts.out.join("snapshots");
                    let layout = snapshot::Layout::of_lattice(lat, width);
                    write_json(&snaps.join(npy::FIELDS_FILE), &layout)?;
                    write_pictures(&self.opts.out, k, lat, &x, &t, &obs)?;
                }
                None => {
                    let f = Fields::of(self.model.expect("a serial model"), &self.at.y)?;
                    write_snapshot(&self.opts.out, k, self.scene, &f, &obs)?;
                }
            }
        }
        self.at.next_output = k + 1;
        let every = self.scene.scene().run.checkpoint_outputs;
        let every_s = self.scene.scene().run.checkpoint_seconds;
        let k = k + 1;
        if k.is_multiple_of(every)
            || k > self.times.len()
            || self.last_checkpoint.elapsed().as_secs_f64() > every_s
        {
            self.at.interval_start = t;
            self.at.step_in_interval = 0;
            if let Some(log) = self.logs.equilibrium.as_mut() {
                log.write(out)?;
            }
            self.save(&c)?;
        }
        let t_end = *self.times.last().expect("a valid scene has outputs");
        self.bar.set_position((t / t_end * 1000.0).round() as u64);
        self.bar
            .set_message(format!("t = {} / {}", fmt_f64(t), fmt_f64(t_end)));
        Ok(Ok(()))
    }

    /// The cumulative counters now (the earlier segments' work added).
    fn counters(&self) -> Counters {
        Counters {
            cpu_s: self.cpu0.elapsed().as_secs_f64(),
            wall_s: self.wall0.elapsed().as_secs_f64(),
            ..self.engine.counters()
        }
        .after(&self.at.work)
    }

    /// Writes the checkpoint of the current state, with counters `c`.
    fn save(&mut self, c: &Counters) -> Result<(), Error> {
        Checkpoint {
            work: *c,
            trace_rows: self.logs.trace.rows(),
            ..self.at.clone()
        }
        .seal_and_write(&self.opts.out)?;
        self.last_checkpoint = Instant::now();
        Ok(())
    }

    /// Whether any rank was interrupted (collective).
    fn interrupted(&self) -> bool {
        self.world.any(is_set(&self.opts.interrupt))
    }

    fn interruption(&self) -> Error {
        Error::Interrupted {
            t: self.at.t,
            dir: self.opts.out.clone(),
        }
    }
}

/// Rank 0's outcome of an output on every rank (on other ranks, `r` is ignored): the same
/// unphysical particle, or [`DistributedProblem::OtherRank`] for rank 0's failure.
/// Collective (nothing on one process outside MPI).
fn agree_output(
    world: &World,
    r: Result<Result<(), crate::error::Unphysical>, Error>,
) -> Result<Result<(), crate::error::Unphysical>, Error> {
    if !world.is_mpi() {
        return r;
    }
    let mut code = match &r {
        Ok(Ok(())) => [0.0; 4],
        Ok(Err(u)) => [1.0, u.particle as f64, u.x, u.temperature],
        Err(_) => [2.0, 0.0, 0.0, 0.0],
    };
    world.broadcast(&mut code, 0);
    if world.is_root() {
        return r;
    }
    match code[0] as u8 {
        0 => Ok(Ok(())),
        1 => Ok(Err(crate::error::Unphysical {
            particle: code[1] as usize,
            x: code[2],
            temperature: code[3],
        })),
        _ => Err(Refusal::Distributed(DistributedProblem::OtherRank).into()),
    }
}

fn is_set(flag: &Option<Arc<AtomicBool>>) -> bool {
    flag.as_ref().is_some_and(|f| f.load(Ordering::Relaxed))
}

/// The progress bar of a run (hidden when `quiet`).
pub(crate) fn progress_bar(quiet: bool) -> indicatif::ProgressBar {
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

/// Writes snapshot `k` of `fields` in the scene's format, and its pictures.
fn write_snapshot(
    dir: &Path,
    k: usize,
    scene: &ValidScene,
    fields: &Fields,
    obs: &Observables,
) -> Result<(), Error> {
    let snaps = dir.join("snapshots");
    let format = snapshot_format(scene);
    snapshot::write_fields(&snaps, k, format, fields, scene.output_times())?;
    let x: Vec<f64> = fields.channel(0).collect();
    let t: Vec<f64> = fields.channel(2).collect();
    write_pictures(dir, k, &fields.lattice, &x, &t, obs)
}

/// The pictures of snapshot `k`: `x`, and `T` when it is not uniform to the eye.
pub(crate) fn write_pictures(
    dir: &Path,
    k: usize,
    lat: &Lattice,
    x: &[f64],
    t: &[f64],
    obs: &Observables,
) -> Result<(), Error> {
    let snaps = dir.join("snapshots");
    let base = snaps.join(format!("{k:04}"));
    write_field_png(&base.with_extension("png"), lat, x, 0.0, 1.0)?;
    if obs.t_max - obs.t_min > 1e-3 * obs.t_mean {
        let path = snaps.join(format!("{k:04}_T.png"));
        write_field_png(&path, lat, t, obs.t_min, obs.t_max)?;
    }
    Ok(())
}

/// The format of a scene's snapshots (`auto` is resolved at validation).
fn snapshot_format(scene: &ValidScene) -> Format {
    match scene.scene().run.snapshot_format {
        SnapshotFormat::Npy => Format::Npy,
        SnapshotFormat::Vti => Format::Vti,
        SnapshotFormat::Csv | SnapshotFormat::Auto => Format::Csv,
    }
}

/// A snapshot's part taken on each rank at an output of a distributed run.
enum Snap {
    /// No snapshot is due.
    None,
    /// The fields gathered on rank 0 (`None` on the others).
    Whole(Option<Fields>),
    /// This rank's runs of particles (global indices, in its local order) and its
    /// particles' channels, in that order.
    Own((Vec<std::ops::Range<usize>>, Vec<f64>)),
}

/// What rank 0's writer gets of a due snapshot of a distributed run.
enum Taken {
    /// The whole fields, for rank 0 to write.
    Fields(Fields),
    /// The npy the ranks wrote at their offsets, with `width` channels: `x` and `T` of
    /// every particle, for the pictures.
    Written {
        x: Vec<f64>,
        t: Vec<f64>,
        width: usize,
    },
}
