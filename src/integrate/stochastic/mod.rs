//! The stochastic integrators of the fluctuating equations (MODEL.md section 9): fixed
//! steps, each step's noise the pairs' Wiener increments over it
//! ([`crate::physics::fluctuations`]).
//!
//! - **Euler-Maruyama** ([`EulerMaruyama`]): `y' = y + h f(y) + dz(y)`, with `dz` the Ito
//!   drift `k_B div M h` and the noise, both at the step's start. Weak order 1; explicit,
//!   so stable for `h rho < 2` (`rho` the spectral radius of the drift's Jacobian, as for
//!   RK4 from [`crate::integrate::stability`]); its stationary variance of a mode of rate
//!   `lambda` is `2 / (2 - lambda h)` times the exact one.
//! - **Trapezoidal** ([`Trapezoidal`]): `y' = y + (h/2)(f(y) + f(y')) + dz(y)`, the drift
//!   Crank-Nicolson and the noise (with the Ito drift) explicit at the step's start: a
//!   Newton iteration per step, on the same linear algebra as CVODE's (faer's sparse LU
//!   of `I - (h/2) J`, or GMRES preconditioned by its FFT inverse). A-stable, and for a
//!   linear system with additive noise its stationary covariance is the exact one at any
//!   step (Delong, Griffith, Vanden-Eijnden & Donev, PRE 87, 033302, 2013): it steps past
//!   the explicit limit, which the fast heat modes (Lewis number near 50) set.
//!
//! # A step that would leave the physical domain
//!
//! A state is physical for `0 < x_i < 1`, `T_i > 0`. No step leaves it silently:
//!
//! - `x = 0` and `x = 1` are regular boundaries of the fluctuating equations: the noise on
//!   `N_i` keeps its neighbours' share of `A = D_i T_i + D_j T_j` as `x_i -> 0`, and the
//!   entropy's push away grows only as `ln(1 / x_i)`, so the continuous paths reach the
//!   boundary (MODEL.md section 9 says they do not; see the fluctuations report). Their
//!   stationary law `exp(S / k_B)` is finite there and holds with the zero-flux
//!   condition, whose reflection is along the conormal `M n`. So an Euler-Maruyama trial
//!   state with some `x_i` outside `(0, 1)` has those particles reflected back along `M
//!   e_{N_i}` (the lowest index first; [`crate::physics::model::Model::reflection`]),
//!   which moves no A-mass, and no energy when `q = 0`; the reflections are counted.
//!   The trapezoidal scheme reflects the explicit part of its step the same way; a
//!   predictor outside is only a starting guess, moved inside, and a Newton step that
//!   would cross the boundary is halved until it does not.
//! - A trial state with some `T_i <= 0`, one whose reflections do not bring it inside, or
//!   a trapezoidal step whose Newton iteration fails, is split in two halves on the same
//!   Brownian path (the halves' increments from the Brownian bridge,
//!   [`wiener_increment`], so the noise the run integrates does not depend on whether a
//!   step was split), and each half is taken or split again, down to [`MAX_DEPTH`]
//!   levels (steps of `h / 2^11`). A run whose step still fails at the deepest level
//!   stops with the particle and time. Splitting conditions the noise on nothing (the
//!   path is fixed, only its discretisation refined where the coarse step fails).
//!
//! The equilibrium tests (`tests/it/fluctuations.rs`) show neither rule biasing the
//! stationary distribution beyond the scheme's own step error.
//!
//! [`wiener_increment`]: crate::physics::fluctuations::wiener_increment

use crate::error::Unphysical;
use crate::integrate::rk4::{equal_steps, Interval};
use crate::physics::fluctuations::{node_length, NoiseScratch, Parts, Thermal};
use crate::physics::model::{Model, Scratch};
use crate::physics::random::MAX_DEPTH;
use std::time::Instant;

mod pairs;
mod trapezoidal;

pub use pairs::{isolated_pair_move, MoveStats, Outcome, PairSteps, PAIR_DEFAULT_MULTIPLE};
pub use trapezoidal::Trapezoidal;

/// Real-axis extent of Euler-Maruyama's stability region: stable for `lambda h` in `[-2, 0]`.
pub const EULER_REAL_STABILITY: f64 = 2.0;

/// The step Euler-Maruyama takes when a scene gives no `solver.dt`, as a fraction of its
/// stability limit `2 / rho`: the fastest mode's stationary variance is then at most
/// `f / (1 - f)` = 5.3 % high (its factor `2 / (2 - lambda h)`), the slower modes' less.
pub const EULER_DEFAULT_FRACTION: f64 = 0.05;

/// The step the trapezoidal scheme takes when a scene gives no `solver.dt`, as a multiple
/// of Euler-Maruyama's stability limit `2 / rho`.
pub const TRAPEZOIDAL_DEFAULT_MULTIPLE: f64 = 1.0;

/// Work counters of a stochastic integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StochasticStats {
    /// Whole steps taken.
    pub steps: u64,
    /// Steps that had to be split (a trial step left the physical domain, or its Newton
    /// iteration failed).
    pub split_steps: u64,
    /// Trial (sub)steps refused and split, over all levels.
    pub splits: u64,
    /// Particles reflected back into `0 < x < 1`.
    pub reflections: u64,
    /// With surface tension: the sum over (sub)steps of `|dE|`, the energy error each
    /// step made and the correction removed (0 without surface tension).
    #[serde(default)]
    pub energy_corrected: f64,
    /// The largest of those `|dE|`.
    #[serde(default)]
    pub largest_energy_correction: f64,
    /// The deepest level a split reached (0: none).
    pub deepest_split: u32,
    /// Right-hand side evaluations (the drift `f`, Newton residuals, `J v` products).
    pub rhs_evals: u64,
    /// Passes of the noise and Ito drift.
    pub noise_evals: u64,
    /// Newton iterations (trapezoidal).
    pub newton_iters: u64,
    /// Krylov iterations (trapezoidal with GMRES).
    pub lin_iters: u64,
    /// Factorisations or preconditioner set-ups of the Newton matrix (trapezoidal).
    pub factorisations: u64,
}

/// Where a stochastic integrator's time goes (seconds).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StochasticTiming {
    /// In the drift's right-hand sides (thermodynamics and pair fluxes).
    pub rhs_s: f64,
    /// In the noise and Ito drift passes (their Gaussians, the transport derivatives and
    /// the pair increments).
    pub noise_s: f64,
    /// In the Newton systems' linear algebra (set-ups and solves).
    pub linear_s: f64,
}

/// One evaluation asked of a [`StochasticSystem`]: at `y`, the drift into `f` and into
/// `dz` the fluctuation increment over node `node` of step `step` of length `dt`, its
/// time added to `timing`.
pub struct Evaluation<'a> {
    /// The noise's strength and seed.
    pub th: &'a Thermal,
    /// The state.
    pub y: &'a [f64],
    /// The drift `dy/dt` at `y`.
    pub f: &'a mut [f64],
    /// The increment.
    pub dz: &'a mut [f64],
    /// The global step.
    pub step: u64,
    /// The Brownian-bridge node within the step.
    pub node: u32,
    /// The node's length.
    pub dt: f64,
    /// Where the drift's and the noise's times go.
    pub timing: &'a mut StochasticTiming,
}

/// What a stochastic step evaluates, serial or on a rank's slab.
pub trait StochasticSystem {
    /// The drift and the increment of `e` ([`Evaluation`]), both from one thermodynamic
    /// pass at its `y`. Fails on an unphysical `y` (collective on slabs).
    fn drift_and_noise(&mut self, e: Evaluation<'_>) -> Result<(), Unphysical>;

    /// The first particle of `y` outside `0 < x < 1`, `T > 0`, if any (collective on
    /// slabs: every rank returns the same).
    fn first_unphysical(&mut self, y: &[f64]) -> Option<Unphysical>;

    /// Reflects every particle of the trial state `trial` whose `x` lies outside `(0, 1)`
    /// back in, along the conormal ([`Model::reflection`], from the points of the last
    /// [`StochasticSystem::drift_and_noise`]): always the lowest-index such particle next,
    /// until none is left or [`MAX_REFLECTIONS`] were made. The number made (collective on
    /// slabs).
    fn reflect(&mut self, trial: &mut [f64]) -> u64;

    /// The total energy `E = sum U + E_st` of `y` when the model has surface tension (the
    /// schemes keep `sum U` exactly without it), else `None`. Collective on slabs.
    fn energy(&mut self, y: &[f64]) -> Option<f64>;

    /// Particles in the whole lattice.
    fn particles(&self) -> usize;

    /// Particles of the state this system steps (a slab's own).
    fn owned(&self) -> usize;
}

/// Removes the energy error of a (sub)step from `y` (`E` now `e_after`, `e_before` at the
/// step's start): an equal shift of every particle's `U` (the first `particles` of `y`,
/// of `total` in the lattice). With surface tension `E = sum U + E_st` is not kept by a
/// finite step: its change has zero mean to first order (the Ito drift cancels the noise's
/// second-order term) but not to second, a drift that would heat the lattice in
/// proportion to the step over a long run. The shift puts `E` back exactly; what it
/// removed is counted in [`StochasticStats::energy_corrected`].
fn correct_energy(
    y: &mut [f64],
    particles: usize,
    total: usize,
    e_before: f64,
    e_after: f64,
    stats: &mut StochasticStats,
) {
    let shift = (e_after - e_before) / total as f64;
    for i in 0..particles {
        y[2 * i + 1] -= shift;
    }
    stats.energy_corrected += (e_after - e_before).abs();
    stats.largest_energy_correction = stats
        .largest_energy_correction
        .max((e_after - e_before).abs());
}

/// Most reflections of one trial state; beyond, the step is split.
pub const MAX_REFLECTIONS: u64 = 64;

/// The serial model as a [`StochasticSystem`], with its scratch.
pub struct SerialSystem<'m> {
    model: &'m Model,
    scratch: &'m mut Scratch,
    noise: &'m mut NoiseScratch,
}

impl<'m> SerialSystem<'m> {
    /// The system of `model` on the scratch `scratch` ([`Model::scratch`]) and `noise`
    /// ([`Model::noise_scratch`]).
    pub fn new(model: &'m Model, scratch: &'m mut Scratch, noise: &'m mut NoiseScratch) -> Self {
        SerialSystem {
            model,
            scratch,
            noise,
        }
    }
}

impl StochasticSystem for SerialSystem<'_> {
    fn drift_and_noise(&mut self, e: Evaluation<'_>) -> Result<(), Unphysical> {
        let t0 = Instant::now();
        self.model.thermo_pass(e.y, self.scratch)?;
        self.model.fluxes(e.f, self.scratch);
        let t1 = Instant::now();
        let (m, s, ns) = (self.model, &*self.scratch, &mut *self.noise);
        let (step, node) = (e.step, e.node);
        m.fluctuation_increment(e.th, Parts::BOTH, e.y, s, ns, step, node, e.dt, e.dz);
        e.timing.rhs_s += (t1 - t0).as_secs_f64();
        e.timing.noise_s += t1.elapsed().as_secs_f64();
        Ok(())
    }

    fn first_unphysical(&mut self, y: &[f64]) -> Option<Unphysical> {
        first_unphysical(self.model.fluid(), y, self.model.particles())
    }

    fn reflect(&mut self, trial: &mut [f64]) -> u64 {
        reflect_serial(self.model, &self.scratch.points, trial)
    }

    fn energy(&mut self, y: &[f64]) -> Option<f64> {
        let m = self.model;
        m.terms()
            .surface_tension
            .then(|| m.energy_of_rows(&m.energy_rows(y)))
    }

    fn particles(&self) -> usize {
        self.model.particles()
    }

    fn owned(&self) -> usize {
        self.model.particles()
    }
}

/// [`StochasticSystem::reflect`] on the serial model, from the points `pts` of the
/// step's start.
fn reflect_serial(m: &Model, pts: &[crate::physics::model::Point], trial: &mut [f64]) -> u64 {
    let outside = |t: &[f64], i: usize| !(t[2 * i] > 0.0 && t[2 * i] < 1.0);
    let mut pending: std::collections::BTreeSet<usize> =
        (0..m.particles()).filter(|&i| outside(trial, i)).collect();
    let mut made = 0;
    while let Some(i) = pending.pop_first() {
        if made == MAX_REFLECTIONS {
            break;
        }
        let Some(r) = m.reflection(pts, trial, i) else {
            continue;
        };
        m.apply_reflection(pts, trial, &r);
        made += 1;
        for &j in m.graph().neighbours(i) {
            if outside(trial, j as usize) {
                pending.insert(j as usize);
            }
        }
    }
    made
}

/// The first of the `n` particles of `y` outside `0 < x < 1`, `T > 0`: the cheap check
/// (no logarithms) of a trial state.
pub fn first_unphysical(
    fluid: &crate::physics::thermo::Fluid,
    y: &[f64],
    n: usize,
) -> Option<Unphysical> {
    (0..n).find_map(|i| {
        let (x, u) = (y[2 * i], y[2 * i + 1]);
        let t = fluid.temperature(x, u);
        (!(x > 0.0 && x < 1.0 && t > 0.0 && t.is_finite())).then_some(Unphysical {
            particle: i,
            x,
            temperature: t,
        })
    })
}

/// The first unphysical particle of `y` for `model`, or, when every particle is physical
/// but an evaluation there failed all the same, particle 0 as it stands.
fn failure_at(model: &Model, y: &[f64]) -> Unphysical {
    first_unphysical(model.fluid(), y, model.particles()).unwrap_or(Unphysical {
        particle: 0,
        x: y[0],
        temperature: model.fluid().temperature(y[0], y[1]),
    })
}

/// The node of a subdivision tree below `node` to take next after `node` was taken: its
/// next sibling to the right, or its parent's, ..., or `None` when the step is complete.
fn next_node(mut node: u32) -> Option<u32> {
    while node > 1 {
        if node & 1 == 0 {
            return Some(node + 1);
        }
        node >>= 1;
    }
    None
}

/// The depth of a node (the root, the whole step, is 0).
fn depth(node: u32) -> u32 {
    31 - node.leading_zeros()
}

/// Euler-Maruyama, with its buffers and counters.
#[derive(Clone, Debug)]
pub struct EulerMaruyama {
    /// The step, the noise, the next step's index, counters and time.
    pub progress: Progress,
    f: Vec<f64>,
    dz: Vec<f64>,
    trial: Vec<f64>,
}

/// What both stochastic schemes keep beside their buffers.
#[derive(Clone, Debug)]
pub struct Progress {
    dt: f64,
    thermal: Thermal,
    /// The global index of the next step (what its noise is keyed on).
    step: u64,
    /// Counters since construction.
    pub stats: StochasticStats,
    /// Time since construction.
    pub timing: StochasticTiming,
}

impl Progress {
    /// Steps of at most `dt` with noise `thermal`, the next one global step `step`.
    fn new(dt: f64, thermal: Thermal, step: u64) -> Self {
        Progress {
            dt,
            thermal,
            step,
            stats: StochasticStats::default(),
            timing: StochasticTiming::default(),
        }
    }

    /// The largest step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The global index of the next step.
    pub fn next_step(&self) -> u64 {
        self.step
    }
}

impl EulerMaruyama {
    /// Euler-Maruyama for a state of `n` values with steps of at most `dt`, whose next
    /// step is global step `step` (0 at a run's start, the checkpoint's on resuming).
    pub fn new(n: usize, dt: f64, thermal: Thermal, step: u64) -> Self {
        EulerMaruyama {
            progress: Progress::new(dt, thermal, step),
            f: vec![0.0; n],
            dz: vec![0.0; n],
            trial: vec![0.0; n],
        }
    }

    /// Advances `y` over `span` (`t0` to `t1`) in `ceil((t1 - t0) / dt)` equal steps
    /// starting at its step `first`, asking `pause` after each, as
    /// [`crate::integrate::rk4::Rk4::advance_from`]. On failure, the time of the step that
    /// failed; `y` then holds the last good state.
    pub fn advance_from(
        &mut self,
        sys: &mut dyn StochasticSystem,
        y: &mut [f64],
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        equal_steps(self.progress.dt, span, pause, &mut |h, t| {
            self.whole_step(sys, y, h).map_err(|e| (e, t))
        })
    }

    /// One step of length `h`, split where a trial step leaves the domain.
    fn whole_step(
        &mut self,
        sys: &mut dyn StochasticSystem,
        y: &mut [f64],
        h: f64,
    ) -> Result<(), Unphysical> {
        let (step, th) = (self.progress.step, self.progress.thermal);
        let total = sys.particles();
        let mut splits = Splits::default();
        let r = walk_nodes(&mut splits, &mut |node| {
            let len = node_length(node, h);
            sys.drift_and_noise(Evaluation {
                th: &th,
                y,
                f: &mut self.f,
                dz: &mut self.dz,
                step,
                node,
                dt: h,
                timing: &mut self.progress.timing,
            })?;
            self.progress.stats.rhs_evals += 1;
            self.progress.stats.noise_evals += 1;
            for ((t, &yv), (&f, &dz)) in self
                .trial
                .iter_mut()
                .zip(y.iter())
                .zip(self.f.iter().zip(&self.dz))
            {
                *t = yv + len * f + dz;
            }
            let mut bad = sys.first_unphysical(&self.trial);
            if bad.as_ref().is_some_and(|b| !(b.x > 0.0 && b.x < 1.0)) {
                self.progress.stats.reflections += sys.reflect(&mut self.trial);
                bad = sys.first_unphysical(&self.trial);
            }
            if let Some(bad) = bad {
                return Err(bad);
            }
            if th.k_b > 0.0 {
                if let Some(before) = sys.energy(y) {
                    let after = sys.energy(&self.trial).expect("the same model");
                    let (n, s) = (sys.owned(), &mut self.progress.stats);
                    correct_energy(&mut self.trial, n, total, before, after, s);
                    // The shift lowers every U alike: a particle at the edge of T > 0
                    // may cross it, and the (sub)step is then split like any other.
                    if let Some(bad) = sys.first_unphysical(&self.trial) {
                        return Err(bad);
                    }
                }
            }
            y.copy_from_slice(&self.trial);
            Ok(())
        });
        self.progress.stats.count(&splits, r.is_ok());
        r?;
        self.progress.step += 1;
        Ok(())
    }
}

/// The splits of one step ([`walk_nodes`]).
#[derive(Clone, Copy, Debug, Default)]
struct Splits {
    count: u64,
    deepest: u32,
}

impl StochasticStats {
    /// Counts a step's `splits`, and the step itself when it was `taken`.
    fn count(&mut self, splits: &Splits, taken: bool) {
        self.splits += splits.count;
        self.deepest_split = self.deepest_split.max(splits.deepest);
        if taken {
            self.split_steps += u64::from(splits.count > 0);
            self.steps += 1;
        }
    }
}

/// One step as the tree of its subdivisions: `sub(node)` takes node `node` (the whole step
/// is node 1, the halves of node `k` are `2k` and `2k + 1`) or fails, leaving the state
/// unchanged; a node that fails is split, down to [`MAX_DEPTH`] levels. The splits are
/// counted in `splits`.
fn walk_nodes(
    splits: &mut Splits,
    sub: &mut dyn FnMut(u32) -> Result<(), Unphysical>,
) -> Result<(), Unphysical> {
    let mut node = 1;
    loop {
        match sub(node) {
            Ok(()) => match next_node(node) {
                Some(n) => node = n,
                None => return Ok(()),
            },
            Err(bad) => {
                if depth(node) >= MAX_DEPTH {
                    return Err(bad);
                }
                splits.count += 1;
                node *= 2;
                splits.deepest = splits.deepest.max(depth(node));
            }
        }
    }
}
