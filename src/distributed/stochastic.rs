//! Euler-Maruyama on the slabs: the serial scheme's steps, each evaluation the distributed
//! one ([`SlabModel::rhs_and_fluctuations`]). Every pair's noise is keyed on its global
//! particles, so a run is the serial run bit for bit on any number of ranks. The pair
//! scheme on the ranks ([`SlabPairs`]): each colour's blocks shared out, the whole state
//! on every rank.

use crate::distributed::slab_model::SlabModel;
use crate::error::Unphysical;
use crate::integrate::rk4::Interval;
use crate::integrate::stochastic::{EulerMaruyama, Evaluation, PairSteps, StochasticSystem};
use crate::physics::fluctuations::{NoiseScratch, Thermal};
use crate::physics::model::Model;

/// Euler-Maruyama on one rank's slab: its state, its model, the scheme.
#[derive(Debug)]
pub struct SlabEulerMaruyama<'w> {
    system: SlabSystem<'w>,
    em: EulerMaruyama,
    /// This rank's state: its particles' `x, U`, then every bath's heat.
    y: Vec<f64>,
    /// Wall seconds inside the steps.
    pub wall_s: f64,
}

/// A rank's slab model as a [`StochasticSystem`].
#[derive(Debug)]
struct SlabSystem<'w> {
    model: SlabModel<'w>,
    noise: NoiseScratch,
}

impl StochasticSystem for SlabSystem<'_> {
    fn drift_and_noise(&mut self, e: Evaluation<'_>) -> Result<(), Unphysical> {
        let t0 = std::time::Instant::now();
        let (ns, step, node) = (&mut self.noise, e.step, e.node);
        let noise =
            (self.model).rhs_and_fluctuations(e.th, ns, e.y, e.f, e.dz, step, node, e.dt)?;
        e.timing.rhs_s += (t0.elapsed() - noise).as_secs_f64();
        e.timing.noise_s += noise.as_secs_f64();
        Ok(())
    }

    fn first_unphysical(&mut self, y: &[f64]) -> Option<Unphysical> {
        self.model.first_unphysical_of(y)
    }

    fn reflect(&mut self, trial: &mut [f64]) -> u64 {
        self.model
            .reflect(trial, crate::integrate::stochastic::MAX_REFLECTIONS)
    }

    fn energy(&mut self, y: &[f64]) -> Option<f64> {
        let st = self.model.local().terms().surface_tension;
        st.then(|| self.model.total_energy(y))
    }

    fn particles(&self) -> usize {
        self.model.local().lattice().len()
    }

    fn owned(&self) -> usize {
        self.model.geometry().owned_len()
    }
}

impl<'w> SlabEulerMaruyama<'w> {
    /// Euler-Maruyama with steps of at most `dt` from this rank's part of the global state
    /// `y`, the next step global step `step`.
    pub fn new(model: SlabModel<'w>, y: &[f64], dt: f64, thermal: Thermal, step: u64) -> Self {
        let y = model.slab_of(y);
        let noise = model.local().noise_scratch();
        SlabEulerMaruyama {
            em: EulerMaruyama::new(model.len(), dt, thermal, step),
            system: SlabSystem { model, noise },
            y,
            wall_s: 0.0,
        }
    }

    /// The scheme (its step and counters, the same on every rank).
    pub fn scheme(&self) -> &EulerMaruyama {
        &self.em
    }

    /// The slab model.
    pub fn model(&self) -> &SlabModel<'w> {
        &self.system.model
    }

    /// As [`EulerMaruyama::advance_from`] on the slabs. Collective, as
    /// [`crate::distributed::SlabRk4::advance_from`].
    pub fn advance_from(
        &mut self,
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        let t_wall = std::time::Instant::now();
        let r = self
            .em
            .advance_from(&mut self.system, &mut self.y, span, pause);
        self.wall_s += t_wall.elapsed().as_secs_f64();
        r
    }

    /// The slab model and this rank's state, as [`crate::distributed::SlabRk4::at`].
    pub fn at(&mut self) -> (&mut SlabModel<'w>, &[f64]) {
        (&mut self.system.model, &self.y)
    }
}

/// The Metropolis-adjusted pair scheme on the ranks of a world. Every rank holds the whole
/// state and a serial model (the moves of a block read up to `2 r` beyond it, blocks are
/// at least `4 r` a side, and a colour's blocks are shared out among the ranks:
/// [`PairSteps::whole_step_on`]), and its slab model for the outputs, which it observes on
/// its slab of the state as the other distributed schemes do. Each rank's state is the
/// serial run's, bit for bit, on any number of ranks.
pub struct SlabPairs<'w> {
    slab: SlabModel<'w>,
    model: Model,
    pairs: PairSteps,
    /// The whole state, the same on every rank.
    y: Vec<f64>,
    /// This rank's slab of it, for the outputs.
    mine: Vec<f64>,
    /// Wall seconds of one right-hand side of the lattice (the cost's unit).
    pub rhs_s: f64,
}

impl std::fmt::Debug for SlabPairs<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SlabPairs")
            .field("pairs", &self.pairs)
            .finish_non_exhaustive()
    }
}

impl<'w> SlabPairs<'w> {
    /// The scheme with steps of at most `dt` from the whole state `y` (every rank's the
    /// same), the next step global step `step`; `model` the serial model, `rhs_s` the time
    /// of one of its right-hand sides.
    pub fn new(
        slab: SlabModel<'w>,
        model: Model,
        y: &[f64],
        (dt, thermal, step): (f64, Thermal, u64),
        rhs_s: f64,
    ) -> Self {
        let pairs = PairSteps::new(&model, dt, thermal, step);
        let mine = slab.slab_of(y);
        SlabPairs {
            slab,
            model,
            pairs,
            y: y.to_vec(),
            mine,
            rhs_s,
        }
    }

    /// The scheme (its step and counters, the same on every rank).
    pub fn scheme(&self) -> &PairSteps {
        &self.pairs
    }

    /// The slab model.
    pub fn model(&self) -> &SlabModel<'w> {
        &self.slab
    }

    /// The whole state (every rank's the same).
    pub fn whole(&self) -> &[f64] {
        &self.y
    }

    /// As [`PairSteps::advance_from`], on every rank alike. Collective.
    pub fn advance_from(
        &mut self,
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        let world = self.slab.world();
        let r = (self.pairs).advance_from_on(Some(world), &self.model, &mut self.y, span, pause);
        self.mine = self.slab.slab_of(&self.y);
        r
    }

    /// The slab model and this rank's slab of the state, as
    /// [`crate::distributed::SlabRk4::at`].
    pub fn at(&mut self) -> (&mut SlabModel<'w>, &[f64]) {
        (&mut self.slab, &self.mine)
    }
}
