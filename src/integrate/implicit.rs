//! The demix model as a SUNDIALS [`Problem`]: right-hand side, analytic Jacobian, and the
//! Newton-system linear algebra (faer sparse LU, or a faer-factored preconditioner for
//! GMRES), with the time each part takes.

use crate::newton::circulant::{FftPreconditioner, Precision};
use crate::newton::jacobian::JacScratch;
use crate::newton::linsolve::{LuFailure, SparseLu};
use crate::newton::pattern::Pattern;
use crate::physics::model::{Model, Scratch};
use crate::sundials::{Flow, NewtonMatrix, Problem, VectorCounts};
use std::time::{Duration, Instant};

/// Where the implicit integrator's time goes.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Timing {
    /// Seconds in right-hand-side evaluations.
    pub rhs_s: f64,
    /// Seconds assembling the Jacobian.
    pub jacobian_s: f64,
    /// Seconds in numeric factorisations.
    pub factor_s: f64,
    /// Seconds in triangular solves.
    pub solve_s: f64,
    /// Seconds in `J v` products.
    pub jtimes_s: f64,
    /// Numeric factorisations.
    pub factorisations: u64,
    /// Linear solves.
    pub solves: u64,
    /// Seconds in the integrator's vector operations (SUNDIALS' own work on its vectors:
    /// predictions, corrections, norms, GMRES's orthogonalisation), filled in by the
    /// report from the vectors' counters.
    #[serde(default)]
    pub vector_s: f64,
    /// The integrator's vector operations.
    #[serde(default)]
    pub vector_ops: u64,
    /// Their passes over memory: per operation, the vectors it reads or writes, each once
    /// (a linear sum 3, a dot product 2).
    #[serde(default)]
    pub vector_passes: u64,
}

impl Timing {
    /// This timing with the vector work of the integrator.
    pub fn with_vector_work(self, w: VectorCounts) -> Self {
        Timing {
            vector_s: w.seconds,
            vector_ops: w.calls,
            vector_passes: w.passes,
            ..self
        }
    }
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// How the Newton systems `(I - gamma J) d = r` are solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algebra {
    /// SUNDIALS' dense LU on the assembled Jacobian (small cross-checks).
    Dense,
    /// faer sparse LU of the whole Newton matrix (the custom SUNLinearSolver).
    Direct,
    /// GMRES with analytic `J v`, preconditioned by the faer LU of the within-`h` part.
    GmresLu,
    /// GMRES with difference-quotient `J v` (matrix-free), preconditioned by the FFT
    /// inverse of the lattice-averaged Newton matrix: `O(N log N)` time, `O(N)` memory.
    GmresFft,
}

/// The model with its Jacobian pattern and linear-algebra state.
pub struct ModelProblem {
    model: Model,
    scratch: Scratch,
    algebra: Algebra,
    /// The assembled Jacobian (not built for [`Algebra::GmresFft`]).
    assembled: Option<Assembled>,
    /// The LU of the Newton matrix (custom solver) or of the preconditioner (GMRES).
    lu: Option<SparseLu>,
    /// GMRES/LU: the within-h pattern, the restriction map to it, and its values.
    prec: Option<Preconditioner>,
    /// GMRES/FFT: the averaged blocks and their FFT inverse.
    fft: Option<FftPreconditioner>,
    /// Time and counts.
    pub timing: Timing,
    /// GMRES/LU: keep the preconditioner's factorisation while the Jacobian is current and
    /// gamma is within this factor of the one it was built with.
    pub prec_gamma_ratio: f64,
    prec_gamma: f64,
}

/// The Jacobian on its pattern: the blocks in `scratch`, the compressed-column `values`.
struct Assembled {
    pattern: Pattern,
    scratch: JacScratch,
    values: Vec<f64>,
}

struct Preconditioner {
    restrict: Vec<Option<usize>>,
    diag: Vec<usize>,
    values: Vec<f64>,
}

impl ModelProblem {
    /// The problem of `model` with the linear algebra of `algebra`: the Jacobian pattern
    /// (and its LU's symbolic analysis) for the matrix-based ones, only the stencil and
    /// the FFT plans for [`Algebra::GmresFft`].
    pub fn new(model: Model, algebra: Algebra) -> Result<Self, String> {
        let (mut assembled, mut lu, mut prec, mut fft) = (None, None, None, None);
        match algebra {
            // Single-precision solves: faster, with the same GMRES iterations, mass and
            // energy on a 512x512 quench (the conserved mode is kept exact).
            Algebra::GmresFft => {
                fft = Some(FftPreconditioner::with_precision(&model, Precision::Single))
            }
            _ => {
                let p = Pattern::new(&model);
                if algebra == Algebra::GmresLu {
                    let ph = Pattern::within_h(&model);
                    lu = Some(SparseLu::new(&ph).map_err(|e| e.to_string())?);
                    prec = Some(Preconditioner {
                        restrict: p.restriction_to(&ph),
                        diag: ph.diagonals(),
                        values: vec![0.0; ph.nnz()],
                    });
                } else if algebra == Algebra::Direct {
                    lu = Some(SparseLu::new(&p).map_err(|e| e.to_string())?);
                }
                assembled = Some(Assembled {
                    scratch: JacScratch::new(&model, &p),
                    values: vec![0.0; p.nnz()],
                    pattern: p,
                });
            }
        }
        Ok(ModelProblem {
            scratch: model.scratch(),
            algebra,
            model,
            assembled,
            lu,
            prec,
            fft,
            timing: Timing::default(),
            prec_gamma_ratio: 1.0,
            prec_gamma: f64::NAN,
        })
    }

    /// The linear algebra.
    pub fn algebra(&self) -> Algebra {
        self.algebra
    }

    /// The Jacobian pattern (`None` for the matrix-free [`Algebra::GmresFft`]).
    pub fn pattern(&self) -> Option<&Pattern> {
        self.assembled.as_ref().map(|a| &a.pattern)
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The Jacobian at `y`: its blocks and, with `values`, its compressed-column values.
    fn assemble_with(&mut self, y: &[f64], values: bool) -> Flow {
        let Some(a) = self.assembled.as_mut() else {
            return Flow::Fatal("no Jacobian pattern for the matrix-free solver".into());
        };
        let t0 = Instant::now();
        let r = if values {
            self.model
                .jacobian(y, &a.pattern, &mut a.values, &mut a.scratch)
        } else {
            self.model
                .jacobian_blocks(y, a.pattern.stencil(), &mut a.scratch)
        };
        self.timing.jacobian_s += secs(t0.elapsed());
        match r {
            Ok(()) => Flow::Ok,
            Err(e) => Flow::Recoverable(e.to_string()),
        }
    }

    /// The assembled Jacobian of a matrix-based solver (the DAE's is direct).
    fn direct(&self) -> &Assembled {
        self.assembled
            .as_ref()
            .expect("direct solver has a pattern")
    }

    fn assemble(&mut self, y: &[f64]) -> Flow {
        self.assemble_with(y, true)
    }

    fn fft_setup(&mut self, y: &[f64], jok: bool, gamma: f64) -> Result<bool, Flow> {
        let Some(f) = self.fft.as_mut() else {
            return Err(Flow::Fatal("no FFT preconditioner".into()));
        };
        let recompute = !jok || f.gamma().is_nan();
        if recompute {
            let t0 = Instant::now();
            let r = f.average(&self.model, y);
            self.timing.jacobian_s += secs(t0.elapsed());
            if let Err(e) = r {
                return Err(Flow::Recoverable(e.to_string()));
            }
            let t0 = Instant::now();
            f.transform();
            self.timing.factor_s += secs(t0.elapsed());
        }
        // Forming the inverse for a new gamma is O(N): always use the current gamma.
        let t0 = Instant::now();
        f.set_gamma(gamma);
        self.timing.factor_s += secs(t0.elapsed());
        self.timing.factorisations += 1;
        Ok(recompute)
    }
}

/// Runs one LU operation, `factor` (a factorisation) or not (a solve), counting it and its
/// time in `timing`; a failure is recoverable (CVODE retries with a smaller step).
fn timed_lu(
    timing: &mut Timing,
    factor: bool,
    op: impl FnOnce() -> Result<(), LuFailure>,
) -> Result<(), Flow> {
    let t0 = Instant::now();
    let r = op();
    if factor {
        timing.factor_s += secs(t0.elapsed());
        timing.factorisations += 1;
    } else {
        timing.solve_s += secs(t0.elapsed());
        timing.solves += 1;
    }
    r.map_err(|e| Flow::Recoverable(e.to_string()))
}

fn flow(r: Result<(), Flow>) -> Flow {
    r.err().unwrap_or(Flow::Ok)
}

impl NewtonMatrix for ModelProblem {
    fn matrix_setup(&mut self, m: &[f64]) -> Flow {
        let Some(lu) = self.lu.as_mut() else {
            return Flow::Fatal("no sparse LU for this linear solver".into());
        };
        flow(timed_lu(&mut self.timing, true, || lu.factor(m)))
    }

    fn matrix_solve(&mut self, x: &mut [f64]) -> Flow {
        let Some(lu) = self.lu.as_mut() else {
            return Flow::Fatal("no sparse LU for this linear solver".into());
        };
        flow(timed_lu(&mut self.timing, false, || lu.solve_in_place(x)))
    }
}

impl Problem for ModelProblem {
    fn rhs(&mut self, t: f64, y: &[f64], ydot: &mut [f64]) -> Flow {
        let t0 = Instant::now();
        let r = self.model.rhs(y, ydot, &mut self.scratch);
        self.timing.rhs_s += secs(t0.elapsed());
        match r {
            Ok(()) => Flow::Ok,
            Err(e) => Flow::Recoverable(format!("{e} at t = {t}")),
        }
    }

    fn jacobian(&mut self, _t: f64, y: &[f64], values: &mut [f64]) -> Flow {
        let f = self.assemble(y);
        if let Some(a) = self.assembled.as_ref() {
            values.copy_from_slice(&a.values);
        }
        f
    }

    fn jtimes_setup(&mut self, _t: f64, y: &[f64]) -> Flow {
        // J v reads the blocks only; the compressed-column values (the preconditioner's)
        // stay those of the last preconditioner set-up, as CVODE's `jok` assumes.
        self.assemble_with(y, false)
    }

    fn jtimes(&mut self, v: &[f64], jv: &mut [f64]) -> Flow {
        let Some(a) = self.assembled.as_ref() else {
            return Flow::Fatal("no assembled Jacobian for J v".into());
        };
        let t0 = Instant::now();
        a.pattern.mul_blocks(&self.model, &a.scratch, v, jv);
        self.timing.jtimes_s += secs(t0.elapsed());
        Flow::Ok
    }

    fn prec_setup(&mut self, _t: f64, y: &[f64], jok: bool, gamma: f64) -> Result<bool, Flow> {
        if self.algebra == Algebra::GmresFft {
            return self.fft_setup(y, jok, gamma);
        }
        let recomputed = if jok {
            false
        } else {
            match self.assemble(y) {
                Flow::Ok => true,
                other => return Err(other),
            }
        };
        // For J with a real non-positive spectrum, (I - g0 J)^-1 (I - g J) has its spectrum
        // between 1 and g/g0: an old factorisation stays a good preconditioner.
        let ratio = gamma / self.prec_gamma;
        if !recomputed && ratio <= self.prec_gamma_ratio && ratio >= 1.0 / self.prec_gamma_ratio {
            return Ok(false);
        }
        self.prec_gamma = gamma;
        let (Some(p), Some(lu), Some(a)) = (
            self.prec.as_mut(),
            self.lu.as_mut(),
            self.assembled.as_ref(),
        ) else {
            return Err(Flow::Fatal(
                "no preconditioner for this linear solver".into(),
            ));
        };
        // P = I - gamma J_h, with J_h the within-h part of J.
        p.values.iter_mut().for_each(|v| *v = 0.0);
        for (k, target) in p.restrict.iter().enumerate() {
            if let Some(q) = target {
                p.values[*q] = -gamma * a.values[k];
            }
        }
        for &d in &p.diag {
            p.values[d] += 1.0;
        }
        timed_lu(&mut self.timing, true, || lu.factor(&p.values))?;
        Ok(recomputed)
    }

    fn prec_solve(&mut self, r: &[f64], z: &mut [f64]) -> Flow {
        if let Some(f) = self.fft.as_mut() {
            let t0 = Instant::now();
            f.solve(r, z);
            self.timing.solve_s += secs(t0.elapsed());
            self.timing.solves += 1;
            return Flow::Ok;
        }
        z.copy_from_slice(r);
        self.matrix_solve(z)
    }
}

/// The model with fixed-temperature baths as a residual problem for IDA (paper's baths held
/// exactly): `F = y' - f(y)`, except that a held particle's energy equation is replaced by
/// `T(x_i, U_i) - T* = 0`, and a fixed bath's heat `q_b` obeys
/// `q_b' = sum over its members of (U_i' - f_U(y)_i)`: the heat the constraint puts in.
pub struct DaeModel {
    inner: ModelProblem,
    f: Vec<f64>,
    /// Unknowns that are algebraic (held `U_i`).
    held: Vec<bool>,
    diag: Vec<usize>,
}

impl DaeModel {
    /// The DAE of `model` (which must have a fixed bath), with a sparse LU of its pattern.
    pub fn new(model: Model) -> Result<Self, String> {
        let inner = ModelProblem::new(model, Algebra::Direct)?;
        let n = inner.model.len();
        let mut held = vec![false; n];
        for bath in inner.model.baths().iter().filter(|b| b.fixed) {
            for &i in &bath.members {
                held[2 * i as usize + 1] = true;
            }
        }
        let diag = inner.direct().pattern.diagonals();
        Ok(DaeModel {
            f: vec![0.0; n],
            inner,
            held,
            diag,
        })
    }

    /// Which unknowns are differential (IDA's id vector).
    pub fn differential(&self) -> Vec<bool> {
        self.held.iter().map(|h| !h).collect()
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.inner.model
    }

    /// The Jacobian pattern (with the heat rows of the fixed baths).
    pub fn pattern(&self) -> &Pattern {
        &self.inner.direct().pattern
    }

    /// Time and counts.
    pub fn timing(&self) -> Timing {
        self.inner.timing
    }

    /// A consistent start from `y`: held `U_i` set so that `T_i = T*`, and `y'` from the
    /// equations (IDA's initial-condition solver then refines it).
    pub fn consistent_start(&mut self, y: &mut [f64]) -> Result<Vec<f64>, String> {
        let m = &self.inner.model;
        let fl = *m.fluid();
        for bath in m.baths().iter().filter(|b| b.fixed) {
            for &i in &bath.members {
                let i = i as usize;
                y[2 * i + 1] = fl.energy(y[2 * i], bath.target);
            }
        }
        let mut yp = vec![0.0; y.len()];
        m.rhs(y, &mut yp, &mut self.inner.scratch)
            .map_err(|e| format!("the initial state is not physical: {e}"))?;
        let n2 = m.state_len();
        let t_u = fl.dt_du();
        for (b, bath) in m.baths().iter().enumerate().filter(|(_, b)| b.fixed) {
            let mut heat = 0.0;
            for &i in &bath.members {
                let i = i as usize;
                let x = y[2 * i];
                let t_x = fl.dt_dx(x);
                // d/dt T(x, U) = 0 fixes U'.
                let up = -t_x * yp[2 * i] / t_u;
                heat += up - yp[2 * i + 1];
                yp[2 * i + 1] = up;
            }
            yp[n2 + b] = heat;
        }
        Ok(yp)
    }
}

impl NewtonMatrix for DaeModel {
    fn matrix_setup(&mut self, m: &[f64]) -> Flow {
        self.inner.matrix_setup(m)
    }

    fn matrix_solve(&mut self, x: &mut [f64]) -> Flow {
        self.inner.matrix_solve(x)
    }
}

impl crate::sundials::DaeProblem for DaeModel {
    fn residual(&mut self, t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Flow {
        let flow = self.inner.rhs(t, y, &mut self.f);
        if flow != Flow::Ok {
            return flow;
        }
        for k in 0..r.len() {
            r[k] = yp[k] - self.f[k];
        }
        let m = &self.inner.model;
        let fl = m.fluid();
        let n2 = m.state_len();
        for (b, bath) in m.baths().iter().enumerate().filter(|(_, b)| b.fixed) {
            let members = bath.members.iter().map(|&i| i as usize);
            let f = &self.f;
            let heat = members
                .clone()
                .fold(0.0, |h, i| h + (yp[2 * i + 1] - f[2 * i + 1]));
            for i in members {
                r[2 * i + 1] = fl.temperature(y[2 * i], y[2 * i + 1]) - bath.target;
            }
            r[n2 + b] = yp[n2 + b] - heat;
        }
        Flow::Ok
    }

    fn iteration_matrix(
        &mut self,
        _t: f64,
        cj: f64,
        y: &[f64],
        _yp: &[f64],
        values: &mut [f64],
    ) -> Flow {
        let flow = self.inner.assemble(y);
        if flow != Flow::Ok {
            return flow;
        }
        let Assembled {
            pattern: pat,
            values: jf,
            ..
        } = self.inner.direct();
        let m = &self.inner.model;
        // dF/dy = -J_f on the differential rows.
        for (v, j) in values.iter_mut().zip(jf) {
            *v = -j;
        }
        let fl = m.fluid();
        let t_u = fl.dt_du();
        let own = pat.stencil().self_slot();
        for (b, bath) in m.baths().iter().enumerate().filter(|(_, b)| b.fixed) {
            for (k, &i) in bath.members.iter().enumerate() {
                let i = i as usize;
                // Heat row: +J_f of the member's energy row, and -c_j at its U'.
                for s in 0..pat.slots() {
                    let blk = pat.block_positions(i, s);
                    let [hx, hu] = pat.heat_row_positions(b, k, s);
                    if let (Some(h), Some(p)) = (hx, blk[1]) {
                        values[h] += jf[p];
                    }
                    if let (Some(h), Some(p)) = (hu, blk[3]) {
                        values[h] += jf[p];
                    }
                }
                let [_, hu_own] = pat.heat_own_positions(b, k);
                values[hu_own] -= cj;
                // The held energy row is the constraint T(x_i, U_i) - T*.
                for s in 0..pat.slots() {
                    let blk = pat.block_positions(i, s);
                    for p in [blk[1], blk[3]].into_iter().flatten() {
                        values[p] = 0.0;
                    }
                }
                let x = y[2 * i];
                let t_x = fl.dt_dx(x);
                let blk = pat.block_positions(i, own);
                values[blk[1].expect("own block")] = t_x;
                values[blk[3].expect("own block")] = t_u;
            }
        }
        // dF/dy' = c_j I on the differential unknowns.
        for (c, &d) in self.diag.iter().enumerate() {
            if !self.held[c] {
                values[d] += cj;
            }
        }
        Flow::Ok
    }
}
