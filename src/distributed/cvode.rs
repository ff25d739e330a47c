//! CVODE with `gmres_fft` on the slabs: the distributed model's `dy/dt`, SPGMR on the
//! distributed vectors (reductions across the ranks), CVODE's difference-quotient `J v`,
//! and the slab-distributed FFT block-circulant preconditioner.
//!
//! CVODE's vector on rank `r` is its particles' `x, U`; the baths' heat unknowns, which
//! every rank of the slab model holds, are counted once: they are part of rank 0's vector
//! only, and broadcast from it before each evaluation (every rank computes the same heat
//! rows). The preconditioner's averaged blocks are each rank's block sums over its own
//! particles ([`SlabModel::block_sums`]: the halo of `dy/dt`, as a row's blocks read the
//! points within `h` only; the slots at `2h` of surface tension are kernel weights) added
//! in rank order. No rank holds more than its slab and ghost layers.

use crate::distributed::slab_model::SlabModel;
use crate::integrate::implicit::Timing;
use crate::newton::circulant::Precision;
use crate::newton::jacobian::JacScratch;
use crate::newton::pattern::Stencil;
use crate::newton::slab_fft::SlabCirculant;
use crate::sundials::{DistributedCvode, Flow, Linear, NewtonMatrix, Options, Problem, SetupError};

/// One rank's CVODE problem: the slab model, the preconditioner and their buffers.
pub struct SlabProblem<'w> {
    model: SlabModel<'w>,
    stencil: Stencil,
    scratch: JacScratch,
    sums: Vec<[f64; 4]>,
    fft: SlabCirculant<'w>,
    /// The slab model's state (`x, U` of the owned particles, then every bath's heat).
    y: Vec<f64>,
    dy: Vec<f64>,
    /// Heat unknowns (baths).
    heats: usize,
    /// Seconds in this rank's evaluations and preconditioner work.
    pub timing: Timing,
}

impl<'w> SlabProblem<'w> {
    /// The problem of this rank's slab `model`, its preconditioner's solves in single
    /// precision as the serial `gmres_fft`'s.
    pub fn new(model: SlabModel<'w>) -> Self {
        let local = model.local();
        let stencil = Stencil::new(local);
        let fft = SlabCirculant::new(model.world(), model.blocks(), Precision::Single);
        let heats = local.baths().len();
        SlabProblem {
            scratch: JacScratch::averaging_of_points(local, &stencil),
            sums: vec![[0.0; 4]; stencil.slots()],
            y: vec![0.0; model.len()],
            dy: vec![0.0; model.len()],
            stencil,
            fft,
            model,
            heats,
            timing: Timing::default(),
        }
    }

    /// The slab model.
    pub fn model(&self) -> &SlabModel<'w> {
        &self.model
    }

    /// Length of the global state (the serial layout): every particle's `x, U`, then the
    /// baths' heats.
    pub fn global_len(&self) -> usize {
        2 * self.model.local().lattice().len() + self.heats
    }

    /// Particles' unknowns on this rank.
    fn owned(&self) -> usize {
        self.model.len() - self.heats
    }

    /// True on the rank whose CVODE vector holds the heats.
    fn holds_heats(&self) -> bool {
        self.model.world().is_root()
    }

    /// This rank's CVODE vector of the global state `y` (the serial layout).
    pub fn vector_of(&self, y: &[f64]) -> Vec<f64> {
        let mut v = self.model.slab_of(y);
        if !self.holds_heats() {
            v.truncate(self.owned());
        }
        v
    }

    /// The slab model and the state whose part is this rank's CVODE vector `v`, for an
    /// output's collective calls ([`SlabModel::observe`], [`SlabModel::fields`]).
    pub fn at(&mut self, v: &[f64]) -> (&mut SlabModel<'w>, &[f64]) {
        self.load(v);
        (&mut self.model, &self.y)
    }

    /// The global state on rank 0 (`None` on the others) from every rank's CVODE vector
    /// `v`. Collective.
    pub fn gather(&self, v: &[f64]) -> Option<Vec<f64>> {
        let n = self.owned();
        // The heats are rank 0's unknowns: it appends its own.
        let mut all = self.model.gather_particles(&v[..n], 2);
        if let Some(all) = all.as_mut() {
            all.extend_from_slice(&v[n..]);
        }
        all
    }

    /// `dy/dt` of CVODE's vector `y` into `ydot`.
    fn rhs_untimed(&mut self, t: f64, y: &[f64], ydot: &mut [f64]) -> Flow {
        self.load(y);
        let mut dy = std::mem::take(&mut self.dy);
        let r = self.model.rhs(&self.y, &mut dy);
        ydot.copy_from_slice(&dy[..ydot.len()]);
        self.dy = dy;
        match r {
            Ok(()) => Flow::Ok,
            Err(e) => Flow::Recoverable(format!("{e} at t = {t}")),
        }
    }

    /// The slab model's state from CVODE's vector `v`: the heats broadcast from rank 0.
    fn load(&mut self, v: &[f64]) {
        let n = self.owned();
        self.y[..n].copy_from_slice(&v[..n]);
        if self.heats > 0 {
            if self.holds_heats() {
                self.y[n..].copy_from_slice(&v[n..]);
            }
            self.model.world().broadcast(&mut self.y[n..], 0);
        }
    }
}

impl NewtonMatrix for SlabProblem<'_> {
    fn matrix_setup(&mut self, _m: &[f64]) -> Flow {
        Flow::Fatal("the distributed problem is matrix-free".into())
    }
    fn matrix_solve(&mut self, _x: &mut [f64]) -> Flow {
        Flow::Fatal("the distributed problem is matrix-free".into())
    }
}

impl Problem for SlabProblem<'_> {
    fn rhs(&mut self, t: f64, y: &[f64], ydot: &mut [f64]) -> Flow {
        let t0 = std::time::Instant::now();
        let flow = self.rhs_untimed(t, y, ydot);
        self.timing.rhs_s += t0.elapsed().as_secs_f64();
        flow
    }

    fn jacobian(&mut self, _t: f64, _y: &[f64], _values: &mut [f64]) -> Flow {
        Flow::Fatal("the distributed problem is matrix-free".into())
    }

    fn jtimes_setup(&mut self, _t: f64, _y: &[f64]) -> Flow {
        Flow::Fatal("the distributed problem takes CVODE's difference-quotient J v".into())
    }

    fn jtimes(&mut self, _v: &[f64], _jv: &mut [f64]) -> Flow {
        Flow::Fatal("the distributed problem takes CVODE's difference-quotient J v".into())
    }

    fn prec_setup(&mut self, _t: f64, y: &[f64], jok: bool, gamma: f64) -> Result<bool, Flow> {
        let recompute = !jok || self.fft.gamma().is_nan();
        if recompute {
            self.load(y);
            let (st, sc) = (&self.stencil, &mut self.scratch);
            // Every rank agrees on an unphysical state (the slab model's agreement).
            if let Err(e) = self.model.block_sums(&self.y, st, sc, &mut self.sums) {
                return Err(Flow::Recoverable(e.to_string()));
            }
            let mut avg = self.fft.combine_sums(&self.sums);
            self.model.local().scale_block_sums(&mut avg);
            self.fft.set_blocks(self.stencil.offsets(), &avg);
        }
        // Forming the inverse for a new gamma is O(N): always use the current gamma.
        self.fft.set_gamma(gamma);
        Ok(recompute)
    }

    fn prec_solve(&mut self, r: &[f64], z: &mut [f64]) -> Flow {
        let t0 = std::time::Instant::now();
        self.fft.solve(r, z);
        self.timing.solve_s += t0.elapsed().as_secs_f64();
        self.timing.solves += 1;
        Flow::Ok
    }
}

/// CVODE with `gmres_fft` (SPGMR of Krylov dimension `max_krylov`, difference-quotient
/// `J v`, the slab FFT preconditioner) on `problem`'s rank from the global state `y0` at
/// `t0`, with the global options `opts` (their tolerances cut to this rank's vector).
/// Every rank calls it at once.
pub fn slab_cvode<'w>(
    problem: SlabProblem<'w>,
    t0: f64,
    y0: &[f64],
    max_krylov: usize,
    opts: &Options,
) -> Result<DistributedCvode<'w, SlabProblem<'w>>, SetupError> {
    if y0.len() != problem.global_len() || opts.atol.len() != y0.len() {
        return Err(SetupError::Lengths {
            what: "global state or tolerance",
        });
    }
    let world = problem.model.world();
    let v0 = problem.vector_of(y0);
    let local = Options {
        atol: problem.vector_of(&opts.atol),
        ..opts.clone()
    };
    let linear = Linear::Gmres {
        max_krylov,
        analytic_jv: false,
    };
    DistributedCvode::distributed(problem, world, t0, &v0, linear, &local)
}
