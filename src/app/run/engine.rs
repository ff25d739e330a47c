//! The integrator of a run, serial or on the slabs of MPI ranks, behind one face.

use crate::app::run::stepper::{Interval, Stepper};
use crate::app::summary::{Reach, SolverReport};
use crate::distributed::{
    slab_cvode, SlabEulerMaruyama, SlabModel, SlabPairs, SlabProblem, SlabRk4,
};
use crate::error::{Error, Unphysical};
use crate::io::snapshot::Fields;
use crate::io::trace::Counters;
use crate::physics::model::Model;
use crate::physics::observe::Observables;
use crate::scene::{Method, ValidScene};
use crate::sundials::DistributedCvode;

/// The integrator of a run and where its state lives.
pub(super) enum Engine<'w> {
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
    /// The pair scheme on the ranks: each holds the whole state, rank 0's is the driver's.
    SlabPairs(Box<SlabPairs<'w>>),
}

impl<'w> Engine<'w> {
    /// The scene's integrator from `(t0, y0)`, a stochastic scheme's next step global step
    /// `noise_step`: on the slabs of `slab` when distributed, else on the serial `model`.
    pub(super) fn new(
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
            if method == Method::MetropolisPairs {
                let model = scene.model();
                let rhs_s = crate::app::run::stepper::time_one_rhs(&model, y0);
                let at = (dt, scene.thermal(), noise_step);
                let pairs = SlabPairs::new(m, model, y0, at, rhs_s);
                return Ok(Engine::SlabPairs(Box::new(pairs)));
            }
            let opts = crate::app::run::stepper::solver_options_of(scene, &scene.physics(), y0);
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
    pub(super) fn next_noise_step(&self) -> u64 {
        match self {
            Engine::Serial(s) => s.next_noise_step(),
            Engine::SlabEuler(e) => e.scheme().progress.next_step(),
            Engine::SlabPairs(p) => p.scheme().next_step(),
            Engine::Slabs(_) | Engine::SlabCvode(..) => 0,
        }
    }

    pub(super) fn counters(&self) -> Counters {
        match self {
            Engine::Serial(s) => s.counters(),
            Engine::Slabs(r) => Counters {
                steps: r.stats().steps,
                rhs_evals: r.stats().rhs_evals,
                last_step: r.dt(),
                last_order: 4,
                ..Default::default()
            },
            Engine::SlabCvode(cv, _) => crate::app::run::stepper::cvode_counters(&cv.stats()),
            Engine::SlabEuler(e) => crate::app::run::stepper::stochastic_counters(
                &e.scheme().progress.stats,
                e.scheme().progress.dt(),
            ),
            Engine::SlabPairs(p) => crate::app::run::stepper::pair_counters(p.scheme()),
        }
    }

    /// The model of a distributed engine's rank.
    pub(super) fn slab_model(&self) -> Option<&SlabModel<'w>> {
        match self {
            Engine::Serial(_) => None,
            Engine::Slabs(r) => Some(r.model()),
            Engine::SlabCvode(cv, _) => Some(cv.problem().model()),
            Engine::SlabEuler(e) => Some(e.model()),
            Engine::SlabPairs(p) => Some(p.model()),
        }
    }

    pub(super) fn report(&self, scene: &ValidScene) -> SolverReport {
        match self {
            Engine::Serial(s) => s.report(scene),
            Engine::SlabPairs(p) => SolverReport::MetropolisPairs(
                crate::app::run::stepper::pair_report(scene, p.scheme(), p.rhs_s),
            ),
            Engine::SlabEuler(e) => {
                let em = e.scheme();
                SolverReport::EulerMaruyama(crate::app::run::stepper::stochastic_report(
                    scene,
                    em.progress.dt(),
                    &em.progress.stats,
                    &em.progress.timing,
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
                let timing = cv.problem().timing.with_vector_work(cv.vector_work());
                let reach = Reach::of(scene.physics().surface_tension > 0.0);
                let algebra = crate::integrate::implicit::Algebra::GmresFft;
                let sv = &scene.scene().solver;
                SolverReport::cvode(
                    sv,
                    cv.stats(),
                    algebra,
                    timing,
                    (None, reach),
                    cv.wall_seconds(),
                )
            }
        }
    }

    /// Integrates `y` (the driver's state; on the slabs, gathered on rank 0) over `span`,
    /// asking `pause` between steps: `Some((t, step))` where it paused, `None` at the end.
    pub(super) fn advance(
        &mut self,
        model: Option<&Model>,
        y: &mut Vec<f64>,
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, Error> {
        match self {
            Engine::Serial(stepper) => {
                let model = model.expect("a serial run holds its model");
                stepper.advance_pausable(model, y, span, pause)
            }
            Engine::Slabs(rk) => {
                let r = rk.advance_from(span, pause);
                let (m, at) = rk.at();
                settle(r, m.gather(at), y)
            }
            Engine::SlabEuler(em) => {
                let r = em.advance_from(span, pause);
                let (m, at) = em.at();
                settle(r, m.gather(at), y)
            }
            Engine::SlabPairs(p) => {
                let r = p.advance_from(span, pause);
                let root = p.model().world().is_root();
                settle(r, root.then(|| p.whole().to_vec()), y)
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
                    *y = all;
                }
                if let Some(f) = failed {
                    return Err(crate::app::run::stepper::stopped(f));
                }
                Ok(paused)
            }
        }
    }

    /// A distributed engine's part of an output: the observables reduced over the ranks
    /// and, when `snapshot` is due, the fields gathered on rank 0 (or each rank's own, to
    /// write in `parallel`). A serial engine gives nothing: the driver observes its state.
    pub(super) fn observe(
        &mut self,
        snapshot: bool,
        parallel: bool,
    ) -> Result<(Option<Observables>, Snap), Unphysical> {
        match self {
            Engine::Slabs(rk) => take(rk.at(), snapshot, parallel),
            Engine::SlabEuler(em) => take(em.at(), snapshot, parallel),
            Engine::SlabPairs(p) => take(p.at(), snapshot, parallel),
            Engine::SlabCvode(cv, local) => take(cv.problem_mut().at(local), snapshot, parallel),
            Engine::Serial(_) => Ok((None, Snap::None)),
        }
    }
}

/// The state gathered on rank 0 into `y`, and an explicit slab scheme's outcome `r`.
fn settle(
    r: Result<Option<(f64, u64)>, (Unphysical, f64)>,
    gathered: Option<Vec<f64>>,
    y: &mut Vec<f64>,
) -> Result<Option<(f64, u64)>, Error> {
    if let Some(all) = gathered {
        *y = all;
    }
    r.map_err(|(what, t)| Error::Unphysical { what, t })
}

/// [`Engine::observe`] of one distributed scheme: its slab model `m` at this rank's
/// state `y`.
fn take(
    (m, y): (&mut SlabModel<'_>, &[f64]),
    snapshot: bool,
    parallel: bool,
) -> Result<(Option<Observables>, Snap), Unphysical> {
    let o = m.observe(y)?;
    let fields = match (snapshot, parallel) {
        (false, _) => Snap::None,
        (true, false) => Snap::Whole(m.fields(y)?),
        (true, true) => Snap::Own(m.own_fields(y)?),
    };
    Ok((Some(o), fields))
}

/// A snapshot's part taken on each rank at an output of a distributed run.
pub(super) enum Snap {
    /// No snapshot is due.
    None,
    /// The fields gathered on rank 0 (`None` on the others).
    Whole(Option<Fields>),
    /// This rank's runs of particles (global indices, in its local order) and its
    /// particles' channels, in that order.
    Own((Vec<std::ops::Range<usize>>, Vec<f64>)),
}
