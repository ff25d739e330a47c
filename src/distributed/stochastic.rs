//! Euler-Maruyama on the slabs: the serial scheme's steps, each evaluation the distributed
//! one ([`SlabModel::rhs_and_fluctuations`]). Every pair's noise is keyed on its global
//! particles, so a run is the serial run bit for bit on any number of ranks.

use crate::distributed::slab_model::SlabModel;
use crate::error::Unphysical;
use crate::integrate::rk4::Interval;
use crate::integrate::stochastic::{EulerMaruyama, Evaluation, StochasticSystem};
use crate::physics::fluctuations::{NoiseScratch, Thermal};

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
