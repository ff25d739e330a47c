//! The trapezoidal scheme: the drift Crank-Nicolson, the noise (with the Ito drift)
//! explicit at the step's start, one Newton iteration per step (see the parent module).

use super::{
    correct_energy, failure_at, first_unphysical, reflect_serial, walk_nodes, Progress, Splits,
};
use crate::error::Unphysical;
use crate::integrate::implicit::{Algebra, ModelProblem};
use crate::integrate::rk4::{equal_steps, Interval};
use crate::newton::gmres::{dot, gmres};
use crate::physics::fluctuations::{node_length, NoiseScratch, Parts, Thermal};
use crate::physics::model::Model;
use crate::sundials::{Flow, NewtonMatrix, Problem};
use std::time::Instant;

/// Most Newton iterations of a trapezoidal (sub)step before it is retried with a fresh
/// Jacobian, then split.
const NEWTON_ITERATIONS: usize = 8;

/// The trapezoidal scheme (serial), with its Newton machinery.
pub struct Trapezoidal {
    /// The step, the noise, the next step's index, counters and time.
    pub progress: Progress,
    problem: ModelProblem,
    noise: NoiseScratch,
    /// The Newton test's weights: `1 / (rtol |y| + atol)`.
    rtol: f64,
    atol: Vec<f64>,
    f0: Vec<f64>,
    dz: Vec<f64>,
    r: Vec<f64>,
    z: Vec<f64>,
    fz: Vec<f64>,
    res: Vec<f64>,
    delta: Vec<f64>,
    trial: Vec<f64>,
    /// The Newton matrix's values on the pattern (direct solver), and the diagonal's
    /// positions.
    values: Vec<f64>,
    diag: Vec<usize>,
    krylov_dim: usize,
}

impl Trapezoidal {
    /// The trapezoidal scheme on `model` with the Newton algebra `algebra` (direct LU or
    /// GMRES with the FFT preconditioner), steps of at most `dt`, the Newton iteration
    /// converged to `rtol` and the absolute tolerances `atol` (CVODE's, per unknown), the
    /// next step global step `step`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: Model,
        algebra: Algebra,
        dt: f64,
        thermal: Thermal,
        rtol: f64,
        atol: Vec<f64>,
        krylov_dim: usize,
        step: u64,
    ) -> Result<Self, String> {
        let n = model.len();
        let noise = model.noise_scratch();
        let problem = ModelProblem::new(model, algebra)?;
        let (values, diag) = match problem.pattern() {
            Some(p) => (vec![0.0; p.nnz()], p.diagonals()),
            None => (Vec::new(), Vec::new()),
        };
        Ok(Trapezoidal {
            progress: Progress::new(dt, thermal, step),
            problem,
            noise,
            rtol,
            atol,
            f0: vec![0.0; n],
            dz: vec![0.0; n],
            r: vec![0.0; n],
            z: vec![0.0; n],
            fz: vec![0.0; n],
            res: vec![0.0; n],
            delta: vec![0.0; n],
            trial: vec![0.0; n],
            values,
            diag,
            krylov_dim,
        })
    }

    /// The model.
    pub fn model(&self) -> &Model {
        self.problem.model()
    }

    /// The Newton systems' linear algebra.
    pub fn algebra(&self) -> Algebra {
        self.problem.algebra()
    }

    /// As [`EulerMaruyama::advance_from`](super::EulerMaruyama::advance_from).
    pub fn advance_from(
        &mut self,
        y: &mut [f64],
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        equal_steps(self.progress.dt, span, pause, &mut |h, t| {
            self.whole_step(y, h).map_err(|e| (e, t))
        })
    }

    fn whole_step(&mut self, y: &mut [f64], h: f64) -> Result<(), Unphysical> {
        let mut splits = Splits::default();
        let r = walk_nodes(&mut splits, &mut |node| self.sub_step(y, node, h));
        self.progress.stats.count(&splits, r.is_ok());
        r?;
        self.progress.step += 1;
        Ok(())
    }

    /// Node `node` of the current step (of length `h`): `y` advanced on success; on
    /// failure (an unphysical trial or iterate, a Newton iteration that does not converge
    /// with a fresh Jacobian) `y` unchanged and the particle that failed.
    fn sub_step(&mut self, y: &mut [f64], node: u32, h: f64) -> Result<(), Unphysical> {
        let len = node_length(node, h);
        let gamma = 0.5 * len;
        // f(y) and the noise at the node's start.
        let t0 = Instant::now();
        let model = self.problem.model();
        let mut s = model.scratch();
        model.thermo_pass(y, &mut s)?;
        model.fluxes(&mut self.f0, &s);
        let t1 = Instant::now();
        let (th, step) = (self.progress.thermal, self.progress.step);
        let noise = &mut self.noise;
        model.fluctuation_increment(&th, Parts::BOTH, y, &s, noise, step, node, h, &mut self.dz);
        self.progress.timing.rhs_s += (t1 - t0).as_secs_f64();
        self.progress.timing.noise_s += t1.elapsed().as_secs_f64();
        self.progress.stats.rhs_evals += 1;
        self.progress.stats.noise_evals += 1;
        // r = y + gamma f(y) + dz; the predictor z = y + dz: the solution's stiff modes,
        // which the trapezoidal rule turns over (f(z) ~ -f(y)), stay near y, and the slow
        // ones move by h f(y), small. A predictor's `x` outside (0, 1) is moved halfway
        // from the node's start to the boundary it crossed: only the starting guess
        // changes (the first Newton step restores the totals), and the implicit drift's
        // ln(1/x) keeps the solution inside.
        for k in 0..y.len() {
            self.r[k] = y[k] + gamma * self.f0[k] + self.dz[k];
        }
        // Where the explicit part crosses x = 0 or 1, it is reflected back along the
        // conormal, as Euler-Maruyama's trial states are (the implicit drift's ln(1/x)
        // alone would pin the solution within exp(-overshoot / (gamma K A)) of the
        // boundary, below what double precision holds once a step is split).
        if first_unphysical(model.fluid(), &self.r, model.particles())
            .is_some_and(|b| !(b.x > 0.0 && b.x < 1.0))
        {
            self.progress.stats.reflections += reflect_serial(model, &s.points, &mut self.r);
            for k in 0..y.len() {
                self.dz[k] = self.r[k] - y[k] - gamma * self.f0[k];
            }
        }
        self.predict(y);
        let model = self.problem.model();
        if let Some(bad) = first_unphysical(model.fluid(), &self.z, model.particles()) {
            // A temperature the predictor took below 0: split rather than iterate.
            return Err(bad);
        }
        // The Newton matrix at the node's start, every node: the step is then a function of
        // its start alone, so a run resumed from any checkpoint takes the uninterrupted
        // run's steps bit for bit (a matrix kept from earlier steps would not be in the
        // checkpoint).
        self.setup(y, gamma)?;
        if !self.newton(gamma)? {
            return Err(failure_at(self.problem.model(), &self.z));
        }
        let model = self.problem.model();
        if let Some(bad) = first_unphysical(model.fluid(), &self.z, model.particles()) {
            return Err(bad);
        }
        if model.terms().surface_tension && self.progress.thermal.k_b > 0.0 {
            let before = model.energy_of_rows(&model.energy_rows(y));
            let after = model.energy_of_rows(&model.energy_rows(&self.z));
            let n = model.particles();
            correct_energy(&mut self.z, n, n, before, after, &mut self.progress.stats);
            // As in Euler-Maruyama: a shift that takes a T across 0 splits the node.
            if let Some(bad) = first_unphysical(model.fluid(), &self.z, n) {
                return Err(bad);
            }
        }
        y.copy_from_slice(&self.z);
        Ok(())
    }

    /// The predictor `z = y + dz`, each `x` outside (0, 1) moved halfway from `y`'s to the
    /// boundary it crossed.
    fn predict(&mut self, y: &[f64]) {
        for k in 0..y.len() {
            self.z[k] = y[k] + self.dz[k];
        }
        for i in 0..self.problem.model().particles() {
            let x = self.z[2 * i];
            if x <= 0.0 {
                self.z[2 * i] = 0.5 * y[2 * i];
            } else if x >= 1.0 {
                self.z[2 * i] = 0.5 * (1.0 + y[2 * i]);
            }
        }
    }

    /// The Newton matrix `I - gamma J(y)`: its LU, or the FFT preconditioner.
    fn setup(&mut self, y: &[f64], gamma: f64) -> Result<(), Unphysical> {
        let t0 = Instant::now();
        let ok = match self.problem.algebra() {
            Algebra::GmresFft => self.problem.prec_setup(0.0, y, false, gamma).is_ok(),
            _ => {
                let mut values = std::mem::take(&mut self.values);
                let mut ok = self.problem.jacobian(0.0, y, &mut values) == Flow::Ok;
                if ok {
                    values.iter_mut().for_each(|v| *v *= -gamma);
                    for &d in &self.diag {
                        values[d] += 1.0;
                    }
                    ok = self.problem.matrix_setup(&values) == Flow::Ok;
                }
                self.values = values;
                ok
            }
        };
        self.progress.timing.linear_s += t0.elapsed().as_secs_f64();
        self.progress.stats.factorisations += 1;
        if !ok {
            return Err(failure_at(self.problem.model(), y));
        }
        Ok(())
    }

    /// The Newton iteration for `z = r + gamma f(z)` from `self.z`, with CVODE's
    /// convergence test: converged when the step `delta`, times `R / (1 - R)` for its
    /// observed contraction rate `R`, is at most 0.1 in the weighted RMS norm of `rtol`,
    /// `atol` (after the first iteration, `delta` itself at most 0.1); `Ok(false)` when
    /// it does not within [`NEWTON_ITERATIONS`], contracts by less than 2 per iteration,
    /// or a linear solve fails; `Err` on an unphysical iterate.
    fn newton(&mut self, gamma: f64) -> Result<bool, Unphysical> {
        let n = self.z.len();
        let mut previous = f64::NAN;
        for it in 0..NEWTON_ITERATIONS {
            self.residual(gamma)?;
            self.progress.stats.newton_iters += 1;
            let t0 = Instant::now();
            let solved = self.solve(gamma);
            self.progress.timing.linear_s += t0.elapsed().as_secs_f64();
            if !solved {
                return Ok(false);
            }
            // The full step, or halved until the iterate is physical (near x = 0 or 1 a
            // full Newton step can cross the boundary the solution lies inside of).
            let mut lambda = 1.0;
            loop {
                for k in 0..n {
                    self.trial[k] = self.z[k] + lambda * self.delta[k];
                }
                let m = self.problem.model();
                if first_unphysical(m.fluid(), &self.trial, m.particles()).is_none() {
                    break;
                }
                lambda *= 0.5;
                if lambda < 1e-3 {
                    return Ok(false);
                }
            }
            let mut norm = 0.0;
            for k in 0..n {
                let step = self.trial[k] - self.z[k];
                self.z[k] = self.trial[k];
                let w = self.rtol * self.z[k].abs() + self.atol[k];
                norm += (step / w).powi(2);
            }
            let norm = (norm / n as f64).sqrt();
            let bound = if it == 0 {
                norm
            } else {
                let rate = norm / previous;
                if rate > 0.5 {
                    return Ok(false);
                }
                norm * rate / (1.0 - rate)
            };
            if bound <= 0.1 {
                return Ok(true);
            }
            previous = norm;
        }
        Ok(false)
    }

    /// `res = z - gamma f(z) - r`, with `f(z)` in `fz`.
    fn residual(&mut self, gamma: f64) -> Result<(), Unphysical> {
        let t0 = Instant::now();
        let flow = self.problem.rhs(0.0, &self.z, &mut self.fz);
        self.progress.timing.rhs_s += t0.elapsed().as_secs_f64();
        self.progress.stats.rhs_evals += 1;
        if flow != Flow::Ok {
            return Err(failure_at(self.problem.model(), &self.z));
        }
        for k in 0..self.z.len() {
            self.res[k] = self.z[k] - gamma * self.fz[k] - self.r[k];
        }
        Ok(())
    }

    /// `delta` from `(I - gamma J) delta = -res`: the LU's solve, or GMRES on difference
    /// quotients `J v = (f(z + s v) - f(z)) / s`, right-preconditioned by the FFT inverse,
    /// to 0.05 of the Newton test's tolerance (CVODE's `eplifac`). False when the solve
    /// fails.
    fn solve(&mut self, gamma: f64) -> bool {
        let n = self.z.len();
        for k in 0..n {
            self.delta[k] = -self.res[k];
        }
        if self.problem.algebra() != Algebra::GmresFft {
            return self.problem.matrix_solve(&mut self.delta) == Flow::Ok;
        }
        let b = std::mem::take(&mut self.delta);
        let mut delta = vec![0.0; n];
        // |b| in the Newton test's norm: GMRES stops at 0.05 of 1 in that norm, relative.
        let b_w = (0..n)
            .map(|k| (b[k] / (self.rtol * self.z[k].abs() + self.atol[k])).powi(2))
            .sum::<f64>();
        let b_w = (b_w / n as f64).sqrt();
        let tol = if b_w > 0.0 {
            (0.05 / b_w).min(0.5)
        } else {
            0.5
        };
        let (z, fz) = (&self.z, &self.fz);
        let z_norm = dot(z, z).sqrt();
        let mut shifted = vec![0.0; n];
        let mut f_shift = vec![0.0; n];
        let mut rhs_evals = 0u64;
        let mut rhs_s = 0.0;
        let problem = std::cell::RefCell::new(&mut self.problem);
        let mut apply = |v: &[f64], out: &mut [f64]| -> Result<(), ()> {
            let v_norm = dot(v, v).sqrt();
            if v_norm == 0.0 {
                out.iter_mut().for_each(|o| *o = 0.0);
                return Ok(());
            }
            let sigma = 1e-8 * (1.0 + z_norm) / v_norm;
            for k in 0..n {
                shifted[k] = z[k] + sigma * v[k];
            }
            rhs_evals += 1;
            let t0 = Instant::now();
            let flow = problem.borrow_mut().rhs(0.0, &shifted, &mut f_shift);
            rhs_s += t0.elapsed().as_secs_f64();
            if flow != Flow::Ok {
                return Err(());
            }
            for k in 0..n {
                out[k] = v[k] - gamma * (f_shift[k] - fz[k]) / sigma;
            }
            Ok(())
        };
        let mut precondition = |r: &[f64], out: &mut [f64]| -> Result<(), ()> {
            match problem.borrow_mut().prec_solve(r, out) {
                Flow::Ok => Ok(()),
                _ => Err(()),
            }
        };
        let k = self.krylov_dim;
        let result = gmres(
            &b,
            &mut delta,
            tol,
            k,
            10 * k,
            &mut apply,
            &mut precondition,
        );
        self.progress.stats.rhs_evals += rhs_evals;
        // The difference quotients' right-hand sides count as such, not as linear algebra
        // (the caller adds the whole solve's time to the latter).
        self.progress.timing.rhs_s += rhs_s;
        self.progress.timing.linear_s -= rhs_s;
        self.delta = delta;
        match result {
            Ok(s) => {
                self.progress.stats.lin_iters += s.iterations as u64;
                s.converged
            }
            Err(()) => false,
        }
    }
}
