//! The classical fixed-step fourth-order Runge-Kutta method: the paper's integrator and the
//! cross-check of the implicit ones.

use crate::error::Unphysical;
use crate::physics::model::{Model, Scratch};

/// Work counters of an integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Stats {
    /// Steps taken.
    pub steps: u64,
    /// Right-hand side evaluations.
    pub rhs_evals: u64,
}

/// RK4 with its stage buffers, allocated once.
#[derive(Clone, Debug)]
pub struct Rk4 {
    dt: f64,
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    tmp: Vec<f64>,
    scratch: Scratch,
    /// Counters since construction.
    pub stats: Stats,
}

impl Rk4 {
    /// RK4 for `model` with a step of at most `dt`.
    pub fn new(model: &Model, dt: f64) -> Self {
        Self::with_scratch(model.len(), model.scratch(), dt)
    }

    /// RK4 for a state of `n` values whose `dy/dt` the caller evaluates (the `_with`
    /// methods), with a step of at most `dt`.
    pub fn of_len(n: usize, dt: f64) -> Self {
        Self::with_scratch(n, Scratch::default(), dt)
    }

    fn with_scratch(n: usize, scratch: Scratch, dt: f64) -> Self {
        Rk4 {
            dt,
            k1: vec![0.0; n],
            k2: vec![0.0; n],
            k3: vec![0.0; n],
            k4: vec![0.0; n],
            tmp: vec![0.0; n],
            scratch,
            stats: Stats::default(),
        }
    }

    /// The largest step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Advances `y` from `t0` to `t1` in `ceil((t1 - t0)/dt)` equal steps, so every output
    /// time is hit exactly and no step exceeds `dt`. On an unphysical stage, returns the
    /// time of the step that failed; `y` then holds the last good state.
    pub fn advance(
        &mut self,
        model: &Model,
        y: &mut [f64],
        t0: f64,
        t1: f64,
    ) -> Result<(), (Unphysical, f64)> {
        self.advance_from(model, y, Interval { t0, t1, first: 0 }, &mut || false)
            .map(|_| ())
    }

    /// As [`Rk4::advance`] over `span`, starting at its step `first` of the interval's
    /// equal steps, and asking `pause` after each step whether to stop early. Returns
    /// `Some((t, k))` when paused after step `k - 1` (resume with `first = k`), `None` at
    /// `span.t1`. The steps and
    /// their times are those of an uninterrupted `advance`, so a resumed run is bit-identical.
    pub fn advance_from(
        &mut self,
        model: &Model,
        y: &mut [f64],
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        let mut s = std::mem::take(&mut self.scratch);
        let r = self.advance_from_with(y, span, pause, &mut |y, dy| model.rhs(y, dy, &mut s));
        self.scratch = s;
        r
    }

    /// As [`Rk4::advance_from`], with `dy/dt` evaluated by `rhs` (a distributed model's).
    pub fn advance_from_with(
        &mut self,
        y: &mut [f64],
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
        rhs: &mut impl FnMut(&[f64], &mut [f64]) -> Result<(), Unphysical>,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        equal_steps(self.dt, span, pause, &mut |h, t| {
            self.step_with(y, h, rhs).map_err(|e| (e, t))
        })
    }

    /// One step of size `h`; `y` is unchanged when a stage is unphysical.
    pub fn step(&mut self, model: &Model, y: &mut [f64], h: f64) -> Result<(), Unphysical> {
        let mut s = std::mem::take(&mut self.scratch);
        let r = self.step_with(y, h, &mut |y, dy| model.rhs(y, dy, &mut s));
        self.scratch = s;
        r
    }

    /// As [`Rk4::step`], with `dy/dt` evaluated by `rhs`.
    pub fn step_with(
        &mut self,
        y: &mut [f64],
        h: f64,
        rhs: &mut impl FnMut(&[f64], &mut [f64]) -> Result<(), Unphysical>,
    ) -> Result<(), Unphysical> {
        rhs(y, &mut self.k1)?;
        for ((t, &y), &k) in self.tmp.iter_mut().zip(y.iter()).zip(&self.k1) {
            *t = y + 0.5 * h * k;
        }
        rhs(&self.tmp, &mut self.k2)?;
        for ((t, &y), &k) in self.tmp.iter_mut().zip(y.iter()).zip(&self.k2) {
            *t = y + 0.5 * h * k;
        }
        rhs(&self.tmp, &mut self.k3)?;
        for ((t, &y), &k) in self.tmp.iter_mut().zip(y.iter()).zip(&self.k3) {
            *t = y + h * k;
        }
        rhs(&self.tmp, &mut self.k4)?;
        self.stats.rhs_evals += 4;
        let h6 = h / 6.0;
        for (i, yi) in y.iter_mut().enumerate() {
            *yi += h6 * (self.k1[i] + 2.0 * (self.k2[i] + self.k3[i]) + self.k4[i]);
        }
        self.stats.steps += 1;
        Ok(())
    }
}

/// An output interval `[t0, t1]` entered at step `first` (RK4's equal steps; 0 for CVODE
/// and IDA, which go on from their own last step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Start of the interval.
    pub t0: f64,
    /// End of the interval (the output time).
    pub t1: f64,
    /// The step to start from.
    pub first: u64,
}

/// Runs `step(h, t)` for the equal steps of `span` from its step `first`, so every output time is hit
/// exactly and no step exceeds `dt`, asking `pause` after each but the last.
pub(crate) fn equal_steps<E>(
    dt: f64,
    Interval { t0, t1, first }: Interval,
    pause: &mut dyn FnMut() -> bool,
    step: &mut dyn FnMut(f64, f64) -> Result<(), E>,
) -> Result<Option<(f64, u64)>, E> {
    let span = t1 - t0;
    if span <= 0.0 {
        return Ok(None);
    }
    let steps = ((span / dt) * (1.0 - 1e-12)).ceil().max(1.0) as u64;
    let h = span / steps as f64;
    for k in first..steps {
        step(h, t0 + h * k as f64)?;
        if k + 1 < steps && pause() {
            return Ok(Some((t0 + h * (k + 1) as f64, k + 1)));
        }
    }
    Ok(None)
}
