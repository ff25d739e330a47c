//! `summary.json`'s `solver`: the integrator's settings and statistics, one variant per
//! method.

use super::Reach;
use crate::integrate::implicit::{Algebra, Timing};
use crate::scene::{LinearSpec, SolverSpec};
use crate::sundials::Stats;
use serde::{Deserialize, Serialize};

/// The integrator's settings and statistics (`summary.json`'s `solver`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "lowercase", deny_unknown_fields)]
pub enum SolverReport {
    /// Fixed-step RK4.
    Rk4 {
        /// The step.
        dt: f64,
        /// Steps taken.
        steps: u64,
        /// RHS evaluations.
        rhs_evals: u64,
    },
    /// CVODE.
    Cvode {
        /// The linear solver.
        linear: LinearSpec,
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance (of `x`; `U`'s is scaled).
        atol: f64,
        /// Highest BDF order.
        max_order: usize,
        /// CVODE's counters.
        statistics: Stats,
        /// How the Newton systems are solved.
        algebra: Algebra,
        /// Krylov iterations per Newton iteration (GMRES only).
        gmres_iterations_per_newton: Option<f64>,
        /// Where the time went.
        timing: Timing,
        /// Non-zeros of the Jacobian's pattern (none when matrix-free).
        jacobian_nnz: Option<usize>,
        /// The Jacobian's reach.
        jacobian_reach: Reach,
        /// Wall seconds inside CVODE's calls (stepping and its callbacks; not the outputs).
        #[serde(default)]
        integrator_wall_s: Option<f64>,
        /// The cost of a step in RHS evaluations ([`rhs_equivalents_per_step`]).
        #[serde(default)]
        rhs_equivalents_per_step: Option<f64>,
        /// The integrator's passes over memory per step ([`vector_passes_per_step`]).
        #[serde(default)]
        vector_passes_per_step: Option<f64>,
    },
    /// Euler-Maruyama (fluctuations).
    #[serde(rename = "euler_maruyama")]
    EulerMaruyama(StochasticReport),
    /// The drift-implicit trapezoidal scheme (fluctuations).
    Trapezoidal(StochasticReport),
    /// Metropolis-adjusted pair steps (fluctuations, MODEL.md section 10).
    #[serde(rename = "metropolis_pairs")]
    MetropolisPairs(PairReport),
    /// IDA (fixed-temperature baths).
    Ida {
        /// The linear solver (always faer).
        linear: LinearSpec,
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// Highest BDF order.
        max_order: usize,
        /// IDA's counters.
        statistics: Stats,
        /// Where the time went.
        timing: Timing,
        /// Non-zeros of the Jacobian's pattern.
        jacobian_nnz: usize,
        /// Wall seconds inside IDA's calls (stepping and its callbacks; not the outputs).
        #[serde(default)]
        integrator_wall_s: Option<f64>,
        /// The cost of a step in residual (RHS) evaluations ([`rhs_equivalents_per_step`]).
        #[serde(default)]
        rhs_equivalents_per_step: Option<f64>,
        /// The integrator's passes over memory per step ([`vector_passes_per_step`]).
        #[serde(default)]
        vector_passes_per_step: Option<f64>,
    },
}

/// A stochastic integrator's settings and statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StochasticReport {
    /// The step.
    pub dt: f64,
    /// `fluctuations.k_B`.
    #[serde(rename = "k_B")]
    pub k_b: f64,
    /// The noise's seed.
    pub seed: u64,
    /// Steps, splits, evaluations, Newton and Krylov iterations.
    pub statistics: crate::integrate::stochastic::StochasticStats,
    /// Where the time went.
    pub timing: crate::integrate::stochastic::StochasticTiming,
    /// The trapezoidal scheme's Newton systems: their linear algebra, and the Newton
    /// test's tolerances (none for Euler-Maruyama).
    pub newton: Option<NewtonReport>,
    /// Wall seconds inside the integrator's steps (not the outputs).
    pub integrator_wall_s: f64,
    /// The cost of a step in RHS evaluations ([`rhs_equivalents_per_step`], the noise
    /// passes' time included).
    pub rhs_equivalents_per_step: Option<f64>,
    /// The cost of one pass of the noise and Ito drift in RHS evaluations: its mean time
    /// over the mean time of one right-hand side of the same run.
    pub noise_rhs_equivalents: Option<f64>,
}

/// The Metropolis-adjusted pair scheme's settings, moves and cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairReport {
    /// The step: a sweep over every pair with pair steps `dt / 2`, then its reverse.
    pub dt: f64,
    /// `fluctuations.k_B`.
    #[serde(rename = "k_B")]
    pub k_b: f64,
    /// The random numbers' seed.
    pub seed: u64,
    /// Whole steps taken.
    pub steps: u64,
    /// One-direction sweeps over every pair (two a step).
    pub sweeps: u64,
    /// The pair moves: proposed, accepted, refused at the edge for mass and for heat.
    pub moves: crate::integrate::stochastic::MoveStats,
    /// The fraction of proposals accepted.
    pub acceptance: f64,
    /// Blocks of the partition along each axis (1: every pair one after another).
    pub blocks_per_axis: usize,
    /// Colours of the partition (blocks of one colour move in parallel).
    pub colours: usize,
    /// Wall seconds inside the sweeps (not the outputs).
    pub integrator_wall_s: f64,
    /// Wall seconds of one deterministic right-hand side of this run's lattice, timed
    /// once at the start (the least of three): the unit of the costs below.
    pub rhs_s: f64,
    /// The wall time of a step in right-hand sides.
    pub rhs_equivalents_per_step: Option<f64>,
    /// The wall time of one sweep over every pair, one direction, in right-hand sides.
    pub rhs_equivalents_per_sweep: Option<f64>,
}

/// The trapezoidal scheme's Newton systems.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewtonReport {
    /// The linear solver (`solver.linear`, `auto` resolved).
    pub linear: LinearSpec,
    /// How the systems are solved.
    pub algebra: Algebra,
    /// The Newton test's relative tolerance (`solver.rtol`).
    pub rtol: f64,
    /// Its absolute tolerance (`solver.atol`, of `x`; `U`'s is scaled).
    pub atol: f64,
}

/// The wall time of an implicit integration per step, in units of one RHS evaluation of
/// the same run: `(wall_s / steps) / (rhs_s / rhs_calls)`, with `wall_s` the wall time
/// inside the integrator's calls, `rhs_s` the wall time of all its RHS evaluations and
/// `rhs_calls` their number (CVODE's RHS evaluations plus those of its difference-quotient
/// `J v`; IDA's residual evaluations), so the RHS time is the mean over the whole run at
/// this size. At least the RHS evaluations per step; what lies above is the linear algebra
/// and the integrator's own vector work. `None` without steps or RHS time.
pub fn rhs_equivalents_per_step(
    wall_s: f64,
    steps: u64,
    rhs_s: f64,
    rhs_calls: u64,
) -> Option<f64> {
    if steps == 0 || rhs_calls == 0 || rhs_s <= 0.0 {
        return None;
    }
    let v = (wall_s / steps as f64) / (rhs_s / rhs_calls as f64);
    v.is_finite().then_some(v)
}

/// The integrator's own vector work per step, in passes over a state-sized vector
/// ([`crate::integrate::implicit::Timing::vector_passes`] over the steps): what a
/// memory-bound step's vector work costs, whatever the machine. `None` without steps or
/// counted passes.
pub fn vector_passes_per_step(timing: &Timing, steps: u64) -> Option<f64> {
    (steps > 0 && timing.vector_passes > 0).then(|| timing.vector_passes as f64 / steps as f64)
}

impl SolverReport {
    /// CVODE's report: the scene's solver settings `sv`, CVODE's counters `s`, how the
    /// Newton systems were solved (`algebra`), where the time went, the Jacobian's pattern
    /// and reach, and the wall seconds inside CVODE.
    pub fn cvode(
        sv: &SolverSpec,
        s: Stats,
        algebra: Algebra,
        timing: Timing,
        (jacobian_nnz, jacobian_reach): (Option<usize>, Reach),
        wall: f64,
    ) -> Self {
        let gmres = matches!(sv.linear, LinearSpec::Gmres | LinearSpec::GmresFft);
        SolverReport::Cvode {
            linear: sv.linear,
            rtol: sv.rtol,
            atol: sv.absolute_tolerance(),
            max_order: sv.max_order,
            statistics: s,
            algebra,
            gmres_iterations_per_newton: gmres
                .then(|| s.lin_iters as f64 / s.newton_iters.max(1) as f64),
            timing,
            jacobian_nnz,
            jacobian_reach,
            integrator_wall_s: Some(wall),
            rhs_equivalents_per_step: rhs_equivalents_per_step(
                wall,
                s.steps,
                timing.rhs_s,
                s.rhs_evals + s.lin_rhs_evals,
            ),
            vector_passes_per_step: vector_passes_per_step(&timing, s.steps),
        }
    }

    /// The cost of a step in RHS evaluations (none for RK4, whose step is four by
    /// construction, nor for a summary written before it was reported).
    pub fn rhs_equivalents_per_step(&self) -> Option<f64> {
        match self {
            SolverReport::Rk4 { .. } => None,
            SolverReport::MetropolisPairs(r) => r.rhs_equivalents_per_step,
            SolverReport::EulerMaruyama(r) | SolverReport::Trapezoidal(r) => {
                r.rhs_equivalents_per_step
            }
            SolverReport::Cvode {
                rhs_equivalents_per_step,
                ..
            }
            | SolverReport::Ida {
                rhs_equivalents_per_step,
                ..
            } => *rhs_equivalents_per_step,
        }
    }

    /// The integrator's passes over memory per step (implicit solvers only, and none for
    /// a summary written before they were counted).
    pub fn vector_passes_per_step(&self) -> Option<f64> {
        match self {
            SolverReport::Cvode {
                vector_passes_per_step,
                ..
            }
            | SolverReport::Ida {
                vector_passes_per_step,
                ..
            } => *vector_passes_per_step,
            _ => None,
        }
    }

    /// The time split of an implicit solver (none for RK4 and the stochastic schemes).
    pub fn timing(&self) -> Option<&Timing> {
        match self {
            SolverReport::Rk4 { .. }
            | SolverReport::EulerMaruyama(_)
            | SolverReport::Trapezoidal(_)
            | SolverReport::MetropolisPairs(_) => None,
            SolverReport::Cvode { timing, .. } | SolverReport::Ida { timing, .. } => Some(timing),
        }
    }
}
