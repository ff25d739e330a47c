//! The demix model as a SUNDIALS [`Problem`]: right-hand side, analytic Jacobian, and the
//! Newton-system linear algebra (faer sparse LU, or a faer-factored preconditioner for
//! GMRES), with the time each part takes.

use crate::jacobian::{JacScratch, Pattern};
use crate::linsolve::SparseLu;
use crate::model::{Model, Scratch};
use crate::sundials::{Flow, Problem};
use std::time::{Duration, Instant};

/// Where the implicit integrator's time goes.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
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
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// The model with its Jacobian pattern and linear-algebra state.
pub struct ModelProblem {
    model: Model,
    scratch: Scratch,
    pattern: Pattern,
    jac_scratch: JacScratch,
    /// Jacobian values on `pattern` (for `J v` and the preconditioner).
    jac: Vec<f64>,
    /// The LU of the Newton matrix (custom solver) or of the preconditioner (GMRES).
    lu: Option<SparseLu>,
    /// GMRES: the within-`h` pattern, the restriction map to it, and its values.
    prec: Option<Preconditioner>,
    /// Time and counts.
    pub timing: Timing,
    /// GMRES: keep the preconditioner's factorisation while the Jacobian is current and
    /// gamma is within this factor of the one it was built with.
    pub prec_gamma_ratio: f64,
    prec_gamma: f64,
}

struct Preconditioner {
    restrict: Vec<Option<usize>>,
    diag: Vec<usize>,
    values: Vec<f64>,
}

impl ModelProblem {
    /// The problem of `model`; `direct` builds the sparse LU of the full pattern, `gmres`
    /// the within-`h` preconditioner.
    pub fn new(model: Model, direct: bool, gmres: bool) -> Result<Self, String> {
        let pattern = Pattern::new(&model);
        let jac_scratch = JacScratch::new(&model, &pattern);
        let (lu, prec) = if gmres {
            let p = Pattern::within_h(&model);
            let restrict = pattern.restriction_to(&p);
            let diag = (0..p.dim()).map(|c| p.diagonal(c)).collect();
            let lu = SparseLu::new(&p).map_err(|e| e.to_string())?;
            let values = vec![0.0; p.nnz()];
            (
                Some(lu),
                Some(Preconditioner {
                    restrict,
                    diag,
                    values,
                }),
            )
        } else if direct {
            (
                Some(SparseLu::new(&pattern).map_err(|e| e.to_string())?),
                None,
            )
        } else {
            (None, None)
        };
        Ok(ModelProblem {
            scratch: model.scratch(),
            jac: vec![0.0; pattern.nnz()],
            model,
            pattern,
            jac_scratch,
            lu,
            prec,
            timing: Timing::default(),
            prec_gamma_ratio: 1.0,
            prec_gamma: f64::NAN,
        })
    }

    /// The Jacobian pattern.
    pub fn pattern(&self) -> &Pattern {
        &self.pattern
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    fn assemble(&mut self, y: &[f64]) -> Flow {
        let t0 = Instant::now();
        let r = self
            .model
            .jacobian(y, &self.pattern, &mut self.jac, &mut self.jac_scratch);
        self.timing.jacobian_s += secs(t0.elapsed());
        match r {
            Ok(()) => Flow::Ok,
            Err(e) => Flow::Recoverable(e.to_string()),
        }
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
        values.copy_from_slice(&self.jac);
        f
    }

    fn matrix_setup(&mut self, m: &[f64]) -> Flow {
        let Some(lu) = self.lu.as_mut() else {
            return Flow::Fatal("no sparse LU for this linear solver".into());
        };
        let t0 = Instant::now();
        let r = lu.factor(m);
        self.timing.factor_s += secs(t0.elapsed());
        self.timing.factorisations += 1;
        match r {
            Ok(()) => Flow::Ok,
            Err(e) => Flow::Recoverable(e.to_string()),
        }
    }

    fn matrix_solve(&mut self, x: &mut [f64]) -> Flow {
        let Some(lu) = self.lu.as_mut() else {
            return Flow::Fatal("no sparse LU for this linear solver".into());
        };
        let t0 = Instant::now();
        let r = lu.solve_in_place(x);
        self.timing.solve_s += secs(t0.elapsed());
        self.timing.solves += 1;
        match r {
            Ok(()) => Flow::Ok,
            Err(e) => Flow::Recoverable(e.to_string()),
        }
    }

    fn jtimes_setup(&mut self, _t: f64, y: &[f64]) -> Flow {
        self.assemble(y)
    }

    fn jtimes(&mut self, v: &[f64], jv: &mut [f64]) -> Flow {
        let t0 = Instant::now();
        self.pattern.mul_vec(&self.jac, v, jv);
        self.timing.jtimes_s += secs(t0.elapsed());
        Flow::Ok
    }

    fn prec_setup(&mut self, _t: f64, y: &[f64], jok: bool, gamma: f64) -> Result<bool, Flow> {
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
        let (Some(p), Some(lu)) = (self.prec.as_mut(), self.lu.as_mut()) else {
            return Err(Flow::Fatal(
                "no preconditioner for this linear solver".into(),
            ));
        };
        // P = I - gamma J_h, with J_h the within-h part of J.
        p.values.iter_mut().for_each(|v| *v = 0.0);
        for (k, target) in p.restrict.iter().enumerate() {
            if let Some(q) = target {
                p.values[*q] = -gamma * self.jac[k];
            }
        }
        for &d in &p.diag {
            p.values[d] += 1.0;
        }
        let t0 = Instant::now();
        let r = lu.factor(&p.values);
        self.timing.factor_s += secs(t0.elapsed());
        self.timing.factorisations += 1;
        match r {
            Ok(()) => Ok(recomputed),
            Err(e) => Err(Flow::Recoverable(e.to_string())),
        }
    }

    fn prec_solve(&mut self, r: &[f64], z: &mut [f64]) -> Flow {
        z.copy_from_slice(r);
        self.matrix_solve(z)
    }
}
