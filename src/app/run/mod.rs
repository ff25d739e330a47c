//! A run: from a validated scene to its output directory.

use crate::app::memory::MemoryEstimate;
use crate::app::summary::{Derived, Summary};
use crate::distributed::SlabModel;
use crate::error::{DistributedProblem, Error, OutputOf, Refusal, ResumeProblem, SceneError};
use crate::integrate::stability::{noisy_uniform, Spectral, StartSpectrum};
use crate::io::atomic::{refuse_non_directory, refuse_unwritable, writable_dir, write_json};
use crate::io::checkpoint::Checkpoint;
use crate::io::equilibrium::{EquilibriumLog, WINDOW_FILES};
use crate::io::lock::DirLock;
use crate::io::snapshot::read_snapshot;
use crate::io::structure::StructureLog;
use crate::io::trace::Trace;
use crate::number::fmt_f64;
use crate::parallel::comm::World;
use crate::physics::lattice::Lattice;
use crate::physics::model::{physical_state, HeldBath, Model};
use crate::physics::thermo::Fluid;
use crate::physics::{Params, Transport};
use crate::scene::{LinearSpec, Method, ValidScene};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

mod driver;
mod engine;
mod session;
pub mod stepper;

use driver::Logs;
pub(crate) use driver::{progress_bar, write_pictures};
pub use session::{Passed, Session};

pub use stepper::{absolute_tolerances, Stepper};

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

/// Demix writes these into a run directory, with the equilibrium window's
/// ([`WINDOW_FILES`], from `run.average_from`); `--force` removes only these.
const OUTPUTS: &[&str] = &[
    "scene.json",
    "derived.json",
    "trace.csv",
    "summary.json",
    "checkpoint.bin",
    "checkpoint.json",
    "snapshots",
    "structure.csv",
    // `demix analyze`'s: stale once the run is replaced (the last three from before it
    // wrote into `analysis/`).
    "analysis",
    "domains.csv",
    "domains.png",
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

/// Removes the files and directories `names` from `out` (a run's [`OUTPUTS`], or a
/// sampler's), leaving anything else there.
pub(crate) fn remove_outputs(out: &Path, names: &[&str]) -> Result<(), Error> {
    for name in names {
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
    Ok(())
}

fn prepare_dir(out: &Path, force: bool) -> Result<(), Error> {
    refuse_existing(out, force)?;
    if out.exists() {
        remove_outputs(out, OUTPUTS)?;
        remove_outputs(out, WINDOW_FILES)?;
    }
    // The directory first, so that a refusal names `--out` itself.
    writable_dir(out)?;
    writable_dir(&out.join("snapshots"))
}

/// Whether a run of `scene` traces pair moves ([`crate::io::trace::MOVE_COLUMNS`]).
fn moves_traced(scene: &ValidScene) -> bool {
    scene.scene().solver.method == Method::MetropolisPairs
}

/// The fixed step of a run: RK4's and Euler-Maruyama's the scene's `solver.dt`, refused
/// above the method's stability limit unless `--force`, or a fraction of the limit; the
/// trapezoidal scheme's (A-stable) the scene's, or a multiple of Euler-Maruyama's limit.
fn fixed_step(scene: &ValidScene, spectral: &Spectral, opts: &RunOptions) -> Result<f64, Error> {
    use crate::integrate::stochastic::{
        EULER_DEFAULT_FRACTION, EULER_REAL_STABILITY, PAIR_DEFAULT_MULTIPLE,
        TRAPEZOIDAL_DEFAULT_MULTIPLE,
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
        Method::MetropolisPairs => (None, "", PAIR_DEFAULT_MULTIPLE * euler_max),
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
pub fn run_on(world: &World, scene: ValidScene, opts: &RunOptions) -> Result<Summary, Error> {
    Session::start(world, scene, opts)?.run()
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
        Method::Rk4 | Method::EulerMaruyama | Method::MetropolisPairs => return Ok(true),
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
    Session::resume(world, dir, quiet, interrupt)?.run()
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
        trace: Trace::read(
            &dir.join("trace.csv"),
            cp.trace_rows,
            &bath_names(&p),
            moves_traced(&scene),
        )?,
        structure: StructureLog::read(&dir.join("structure.csv"), cp.trace_rows)?,
        equilibrium,
    };
    // An unreadable derived.json is not worth refusing the resume for: the summary says null.
    let info: Option<Derived> = std::fs::read_to_string(dir.join("derived.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    Ok((scene, cp, logs, info))
}
