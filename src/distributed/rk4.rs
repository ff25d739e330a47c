//! RK4 on the slabs: the serial method's steps, each stage's `dy/dt` the distributed one.

use crate::distributed::slab_model::SlabModel;
use crate::error::Unphysical;
use crate::integrate::rk4::{Interval, Rk4, Stats};

/// RK4 on one rank's slab: its state, its model and the stage buffers.
#[derive(Debug)]
pub struct SlabRk4<'w> {
    model: SlabModel<'w>,
    rk4: Rk4,
    /// This rank's state: its particles' `x, U`, then every bath's heat.
    y: Vec<f64>,
}

impl<'w> SlabRk4<'w> {
    /// RK4 with steps of at most `dt` from this rank's part of the global state `y`.
    pub fn new(model: SlabModel<'w>, y: &[f64], dt: f64) -> Self {
        let y = model.slab_of(y);
        SlabRk4 {
            rk4: Rk4::of_len(model.len(), dt),
            model,
            y,
        }
    }

    /// The largest step.
    pub fn dt(&self) -> f64 {
        self.rk4.dt()
    }

    /// Counters since construction (the same on every rank).
    pub fn stats(&self) -> Stats {
        self.rk4.stats
    }

    /// The slab model.
    pub fn model(&self) -> &SlabModel<'w> {
        &self.model
    }

    /// This rank's state.
    pub fn state(&self) -> &[f64] {
        &self.y
    }

    /// As [`Rk4::advance_from`] on the slabs. Collective: `pause` is asked after the same
    /// steps on every rank and must return the same answer on each (agree it through the
    /// world); every rank returns the same result.
    pub fn advance_from(
        &mut self,
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        let model = &mut self.model;
        self.rk4
            .advance_from_with(&mut self.y, span, pause, &mut |y, dy| model.rhs(y, dy))
    }

    /// The slab model and this rank's state, for an output's collective calls
    /// ([`SlabModel::observe`], [`SlabModel::fields`], [`SlabModel::gather`]).
    pub fn at(&mut self) -> (&mut SlabModel<'w>, &[f64]) {
        (&mut self.model, &self.y)
    }
}
