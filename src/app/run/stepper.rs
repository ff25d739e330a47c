//! The integrator of a run: RK4, CVODE or IDA behind one interface.

use crate::app::summary::{
    rhs_equivalents_per_step, vector_passes_per_step, NewtonReport, PairReport, Reach,
    SolverReport, StochasticReport,
};
use crate::error::{Error, Integrator, Refusal, SolverError};
use crate::integrate::implicit::{Algebra, DaeModel, ModelProblem};
pub(crate) use crate::integrate::rk4::Interval;
use crate::integrate::rk4::Rk4;
use crate::integrate::stochastic::{
    EulerMaruyama, PairSteps, SerialSystem, StochasticStats, StochasticTiming, Trapezoidal,
};
use crate::io::trace::Counters;
use crate::physics::fluctuations::NoiseScratch;
use crate::physics::model::Model;
use crate::physics::model::Scratch;
use crate::physics::thermo::Fluid;
use crate::physics::Params;
use crate::scene::{LinearSpec, Method, ValidScene};
use crate::sundials::{Cvode, Failure, Ida, Linear, OneStep, Options};
use std::time::Instant;

/// The integrator of a run: RK4, CVODE, IDA or a stochastic scheme, behind one interface.
pub enum Stepper {
    /// Fixed-step RK4.
    Rk4(Rk4),
    /// Euler-Maruyama, with the scratch of its system.
    EulerMaruyama(Box<EmStepper>),
    /// The trapezoidal scheme.
    Trapezoidal(Box<TrapezoidalStepper>),
    /// Metropolis-adjusted pair steps.
    Pairs(Box<PairStepper>),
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
        match scene.scene().solver.method {
            Method::Rk4 => Ok(Stepper::Rk4(Rk4::new(model, dt))),
            Method::Ida => Self::ida(scene, model, t0, y0),
            Method::Cvode => Self::cvode(scene, model, t0, y0),
            Method::EulerMaruyama | Method::Trapezoidal | Method::MetropolisPairs => {
                Self::stochastic_at(scene, model, y0, dt, 0)
            }
        }
    }

    /// The stochastic scheme of the scene from global step `step` (0 at a run's start).
    pub fn stochastic_at(
        scene: &ValidScene,
        model: &Model,
        y0: &[f64],
        dt: f64,
        step: u64,
    ) -> Result<Self, Error> {
        let thermal = scene.thermal();
        let sv = &scene.scene().solver;
        match sv.method {
            Method::EulerMaruyama => Ok(Stepper::EulerMaruyama(Box::new(EmStepper {
                em: EulerMaruyama::new(model.len(), dt, thermal, step),
                scratch: model.scratch(),
                noise: model.noise_scratch(),
                wall_s: 0.0,
            }))),
            Method::Trapezoidal => {
                let algebra = match sv.linear {
                    LinearSpec::GmresFft => Algebra::GmresFft,
                    _ => Algebra::Direct,
                };
                let atol = absolute_tolerances(model, y0, sv.absolute_tolerance());
                let tr = Trapezoidal::new(
                    model.clone(),
                    algebra,
                    dt,
                    thermal,
                    sv.rtol,
                    atol,
                    sv.krylov_dim,
                    step,
                )
                .map_err(SolverError::Problem)?;
                Ok(Stepper::Trapezoidal(Box::new(TrapezoidalStepper {
                    tr,
                    wall_s: 0.0,
                })))
            }
            Method::MetropolisPairs => Ok(Stepper::Pairs(Box::new(PairStepper {
                pairs: PairSteps::new(model, dt, thermal, step),
                rhs_s: time_one_rhs(model, y0),
            }))),
            _ => unreachable!("stochastic_at is called for the stochastic methods only"),
        }
    }

    /// The global index of the next step of a stochastic scheme (0 for the others).
    pub fn next_noise_step(&self) -> u64 {
        match self {
            Stepper::EulerMaruyama(e) => e.em.progress.next_step(),
            Stepper::Trapezoidal(t) => t.tr.progress.next_step(),
            Stepper::Pairs(p) => p.pairs.next_step(),
            _ => 0,
        }
    }

    fn ida(scene: &ValidScene, model: &Model, t0: f64, y0: &[f64]) -> Result<Self, Error> {
        let mut problem = DaeModel::new(model.clone()).map_err(SolverError::Problem)?;
        let mut y = y0.to_vec();
        let yp = problem
            .consistent_start(&mut y)
            .map_err(Refusal::ConsistentStart)?;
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
        let ida =
            Ida::new(problem, t0, &y, &yp, &id, &cp, &ri, &opts, t_first).map_err(|message| {
                SolverError::Setup {
                    solver: Integrator::Ida,
                    message,
                }
            })?;
        Ok(Stepper::Ida(Box::new(ida)))
    }

    fn cvode(scene: &ValidScene, model: &Model, t0: f64, y0: &[f64]) -> Result<Self, Error> {
        let sv = &scene.scene().solver;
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
        let mut problem =
            ModelProblem::new(model.clone(), algebra).map_err(SolverError::Problem)?;
        problem.prec_gamma_ratio = sv.prec_gamma_ratio;
        let opts = solver_options(scene, model, y0);
        let (cp, ri) = match problem.pattern() {
            Some(pat) => (pat.col_ptr().to_vec(), pat.row_idx().to_vec()),
            None => (Vec::new(), Vec::new()),
        };
        let cv = Cvode::new(problem, t0, y0, &cp, &ri, linear, &opts).map_err(|message| {
            SolverError::Setup {
                solver: Integrator::Cvode,
                message,
            }
        })?;
        Ok(Stepper::Cvode(Box::new(cv)))
    }

    /// Advances `y` from `t0` to `t1`; on failure `y` holds the last good state.
    pub fn advance(&mut self, model: &Model, y: &mut [f64], t0: f64, t1: f64) -> Result<(), Error> {
        match self {
            Stepper::Rk4(rk) => rk
                .advance(model, y, t0, t1)
                .map_err(|(what, t)| Error::Unphysical { what, t }),
            Stepper::Ida(_)
            | Stepper::EulerMaruyama(_)
            | Stepper::Trapezoidal(_)
            | Stepper::Pairs(_) => {
                let span = Interval { t0, t1, first: 0 };
                self.advance_pausable(model, y, span, &mut || false)
                    .map(|_| ())
            }
            Stepper::Cvode(cv) => {
                cv.advance(t1).map_err(stopped)?;
                if cv.t() < t1 {
                    return Err(SolverError::StopTime {
                        t: cv.t(),
                        target: t1,
                    }
                    .into());
                }
                y.copy_from_slice(cv.y());
                Ok(())
            }
        }
    }

    /// Advances `y` over `span`, asking `pause` after each step. Returns
    /// `Some((t, next_step))` if paused before `span.t1` (`y` is then the state at `t`).
    pub(crate) fn advance_pausable(
        &mut self,
        model: &Model,
        y: &mut [f64],
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, Error> {
        let t1 = span.t1;
        match self {
            Stepper::Rk4(rk) => rk
                .advance_from(model, y, span, pause)
                .map_err(|(what, t)| Error::Unphysical { what, t }),
            Stepper::Cvode(cv) => step_until(cv.as_mut(), y, t1, pause),
            Stepper::Ida(ida) => step_until(ida.as_mut(), y, t1, pause),
            Stepper::EulerMaruyama(e) => {
                let t_wall = Instant::now();
                let mut sys = SerialSystem::new(model, &mut e.scratch, &mut e.noise);
                let r = e.em.advance_from(&mut sys, y, span, pause);
                e.wall_s += t_wall.elapsed().as_secs_f64();
                r.map_err(|(what, t)| Error::Unphysical { what, t })
            }
            Stepper::Trapezoidal(t) => {
                let t_wall = Instant::now();
                let r = t.tr.advance_from(y, span, pause);
                t.wall_s += t_wall.elapsed().as_secs_f64();
                r.map_err(|(what, t)| Error::Unphysical { what, t })
            }
            Stepper::Pairs(p) => p
                .pairs
                .advance_from(model, y, span, pause)
                .map_err(|(what, t)| Error::Unphysical { what, t }),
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
            Stepper::Cvode(cv) => cvode_counters(&cv.stats()),
            Stepper::EulerMaruyama(e) => {
                stochastic_counters(&e.em.progress.stats, e.em.progress.dt())
            }
            Stepper::Trapezoidal(t) => {
                stochastic_counters(&t.tr.progress.stats, t.tr.progress.dt())
            }
            Stepper::Pairs(p) => pair_counters(&p.pairs),
        }
    }

    /// Integrator settings and statistics for `summary.json`.
    pub fn report(&self, scene: &ValidScene) -> SolverReport {
        let sv = &scene.scene().solver;
        match self {
            Stepper::Rk4(rk) => SolverReport::Rk4 {
                dt: rk.dt(),
                steps: rk.stats.steps,
                rhs_evals: rk.stats.rhs_evals,
            },
            Stepper::EulerMaruyama(e) => SolverReport::EulerMaruyama(stochastic_report(
                scene,
                e.em.progress.dt(),
                &e.em.progress.stats,
                &e.em.progress.timing,
                e.wall_s,
                None,
            )),
            Stepper::Trapezoidal(t) => {
                let newton = NewtonReport {
                    linear: sv.linear,
                    algebra: t.tr.algebra(),
                    rtol: sv.rtol,
                    atol: sv.absolute_tolerance(),
                };
                SolverReport::Trapezoidal(stochastic_report(
                    scene,
                    t.tr.progress.dt(),
                    &t.tr.progress.stats,
                    &t.tr.progress.timing,
                    t.wall_s,
                    Some(newton),
                ))
            }
            Stepper::Pairs(p) => {
                SolverReport::MetropolisPairs(pair_report(scene, &p.pairs, p.rhs_s))
            }
            Stepper::Ida(ida) => {
                let (s, timing) = (ida.stats(), ida.problem().timing());
                let timing = timing.with_vector_work(ida.vector_work());
                let wall = ida.wall_seconds();
                SolverReport::Ida {
                    linear: LinearSpec::Faer,
                    rtol: sv.rtol,
                    atol: sv.absolute_tolerance(),
                    max_order: sv.max_order,
                    statistics: s,
                    timing,
                    jacobian_nnz: ida.problem().pattern().nnz(),
                    integrator_wall_s: Some(wall),
                    rhs_equivalents_per_step: rhs_equivalents_per_step(
                        wall,
                        s.steps,
                        timing.rhs_s,
                        s.rhs_evals,
                    ),
                    vector_passes_per_step: vector_passes_per_step(&timing, s.steps),
                }
            }
            Stepper::Cvode(cv) => {
                let p = cv.problem();
                let timing = p.timing.with_vector_work(cv.vector_work());
                let jacobian = (
                    p.pattern().map(|q| q.nnz()),
                    Reach::of(p.model().terms().surface_tension),
                );
                SolverReport::cvode(
                    sv,
                    cv.stats(),
                    p.algebra(),
                    timing,
                    jacobian,
                    cv.wall_seconds(),
                )
            }
        }
    }
}

/// Euler-Maruyama with the scratch of its serial system, and its wall time.
pub struct EmStepper {
    em: EulerMaruyama,
    scratch: Scratch,
    noise: NoiseScratch,
    wall_s: f64,
}

/// The pair scheme and the time of one right-hand side of its lattice.
pub struct PairStepper {
    pairs: PairSteps,
    rhs_s: f64,
}

/// The pair scheme's counters as the trace's: its steps and moves, the step.
pub(crate) fn pair_counters(ps: &PairSteps) -> Counters {
    let m = &ps.moves;
    Counters {
        steps: ps.steps,
        last_step: ps.dt(),
        last_order: 2,
        moves: [
            m.proposed,
            m.accepted,
            m.refused_mass_edge,
            m.refused_heat_edge,
        ],
        ..Default::default()
    }
}

/// The least wall time of three deterministic right-hand sides at `y0` (0 when `y0` is
/// not physical): the unit of the pair scheme's cost.
pub(crate) fn time_one_rhs(model: &Model, y0: &[f64]) -> f64 {
    let mut scratch = model.scratch();
    let mut dy = vec![0.0; y0.len()];
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t0 = Instant::now();
        if model.rhs(y0, &mut dy, &mut scratch).is_err() {
            return 0.0;
        }
        best = best.min(t0.elapsed().as_secs_f64());
    }
    best
}

/// The summary of the pair scheme `ps` of `scene`, one right-hand side taking `rhs_s`.
pub(crate) fn pair_report(scene: &ValidScene, ps: &PairSteps, rhs_s: f64) -> PairReport {
    let th = scene.thermal();
    let (blocks_per_axis, colours) = ps.partition();
    let per = |count: u64| {
        (count > 0 && rhs_s > 0.0)
            .then(|| ps.wall_s / count as f64 / rhs_s)
            .filter(|v| v.is_finite())
    };
    PairReport {
        dt: ps.dt(),
        k_b: th.k_b,
        seed: th.seed,
        steps: ps.steps,
        sweeps: ps.moves.sweeps,
        moves: ps.moves,
        acceptance: ps.moves.acceptance(),
        blocks_per_axis,
        colours,
        integrator_wall_s: ps.wall_s,
        rhs_s,
        rhs_equivalents_per_step: per(ps.steps),
        rhs_equivalents_per_sweep: per(ps.moves.sweeps),
    }
}

/// The trapezoidal scheme and its wall time.
pub struct TrapezoidalStepper {
    tr: Trapezoidal,
    wall_s: f64,
}

/// A stochastic scheme's counters as the trace's: its whole steps, right-hand sides,
/// Newton and Krylov iterations, factorisations as Jacobian evaluations, the step.
pub(crate) fn stochastic_counters(s: &StochasticStats, dt: f64) -> Counters {
    Counters {
        steps: s.steps,
        rhs_evals: s.rhs_evals,
        jac_evals: s.factorisations,
        lin_setups: s.factorisations,
        newton_iters: s.newton_iters,
        lin_iters: s.lin_iters,
        last_step: dt,
        last_order: 1,
        ..Default::default()
    }
}

/// The summary of a stochastic scheme of `scene` with step `dt`.
pub(crate) fn stochastic_report(
    scene: &ValidScene,
    dt: f64,
    s: &StochasticStats,
    timing: &StochasticTiming,
    wall_s: f64,
    newton: Option<NewtonReport>,
) -> StochasticReport {
    let th = scene.thermal();
    let per_rhs = timing.rhs_s / s.rhs_evals.max(1) as f64;
    let noise = (s.noise_evals > 0 && per_rhs > 0.0)
        .then(|| timing.noise_s / s.noise_evals as f64 / per_rhs)
        .filter(|v| v.is_finite());
    StochasticReport {
        dt,
        k_b: th.k_b,
        seed: th.seed,
        statistics: *s,
        timing: *timing,
        newton,
        integrator_wall_s: wall_s,
        rhs_equivalents_per_step: rhs_equivalents_per_step(
            wall_s,
            s.steps,
            timing.rhs_s,
            s.rhs_evals,
        ),
        noise_rhs_equivalents: noise,
    }
}

/// CVODE's statistics as the trace's counters (difference-quotient `J v` calls counted
/// as right-hand sides, preconditioner set-ups as Jacobians).
pub(crate) fn cvode_counters(s: &crate::sundials::Stats) -> Counters {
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

/// A SUNDIALS failure as the run's error, naming the solver.
pub(crate) fn stopped(f: Failure) -> Error {
    SolverError::Stopped {
        solver: f.integrator,
        t: f.t,
        flag: f.flag,
        detail: f.detail,
    }
    .into()
}

/// Steps `it` one internal step at a time to `t1`, asking `pause` after each; the state at
/// `t1` by interpolation, or `Some((t, 0))` with the state at a pause.
fn step_until(
    it: &mut dyn OneStep,
    y: &mut [f64],
    t1: f64,
    pause: &mut dyn FnMut() -> bool,
) -> Result<Option<(f64, u64)>, Error> {
    let fail = stopped;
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
pub(crate) fn solver_options(scene: &ValidScene, model: &Model, y0: &[f64]) -> Options {
    let sizes: Vec<usize> = model.baths().iter().map(|b| b.members.len()).collect();
    options_with(scene, model.fluid(), &sizes, y0)
}

/// [`solver_options`] from the scene's physics `p` (no model: a distributed run's).
pub(crate) fn solver_options_of(scene: &ValidScene, p: &Params, y0: &[f64]) -> Options {
    let sizes: Vec<usize> = p.baths.iter().map(|b| b.members.len()).collect();
    options_with(scene, &p.fluid, &sizes, y0)
}

/// The options of the fluid `f` whose baths hold `bath_sizes` particles, from `y0`.
fn options_with(scene: &ValidScene, f: &Fluid, bath_sizes: &[usize], y0: &[f64]) -> Options {
    let sv = &scene.scene().solver;
    Options {
        rtol: sv.rtol,
        atol: tolerances(f, bath_sizes, y0, sv.absolute_tolerance()),
        max_order: sv.max_order,
        max_steps: sv.max_steps,
        initial_step: sv.initial_step,
        stop_time: *scene.output_times().last().expect("outputs"),
        max_gamma_change: sv.max_gamma_change,
        eps_lin: sv.eps_lin,
        classical_gram_schmidt: sv.gram_schmidt == crate::scene::GramSchmidt::Classical,
        // The model's particle chunk: two unknowns per particle.
        chunk: 2 * crate::physics::reduce::CHUNK,
    }
}

/// CVODE's absolute tolerances: `atol` for each x, `atol N0 T` for each U, with `T` the
/// mean initial temperature, so a user gives one number for a state of mixed scales.
pub fn absolute_tolerances(model: &Model, y0: &[f64], atol: f64) -> Vec<f64> {
    let sizes: Vec<usize> = model.baths().iter().map(|b| b.members.len()).collect();
    tolerances(model.fluid(), &sizes, y0, atol)
}

/// [`absolute_tolerances`] of the fluid `f` whose baths hold `bath_sizes` particles (the
/// state `y0` their particles' values, then the baths' heats).
fn tolerances(f: &Fluid, bath_sizes: &[usize], y0: &[f64], atol: f64) -> Vec<f64> {
    let n = (y0.len() - bath_sizes.len()) / 2;
    let t_mean = (0..n)
        .map(|i| f.temperature(y0[2 * i], y0[2 * i + 1]))
        .sum::<f64>()
        / n as f64;
    let mut v: Vec<f64> = (0..2 * n)
        .map(|k| {
            if k % 2 == 0 {
                atol
            } else {
                atol * f.n_mol() * t_mean
            }
        })
        .collect();
    // A bath's heat is O(N0 T) per held particle.
    v.extend(
        bath_sizes
            .iter()
            .map(|&m| atol * f.n_mol() * t_mean * m as f64),
    );
    v
}
