//! CVODE (variable-order BDF with Newton) for `dy/dt = f(t, y)`: what differs from IDA.

use super::callbacks::{jac_cb, jtimes_cb, jtsetup_cb, psetup_cb, psolve_cb, rhs_cb};
use super::flags::{check, cvode_flag_name, Failure, Integrator, SetupError};
use super::handle::{Api, Call, Engine, Handle};
use super::{linear, Linear, Options, Problem, Stats};
use crate::parallel::comm::World;
use std::ffi::{c_int, c_void};
use sundials_sys as sys;

/// The [`Engine`] of [`Cvode`].
pub enum CvodeEngine {}

/// CVODE with BDF.
unsafe fn create(ctx: sys::SUNContext) -> *mut c_void {
    // SAFETY: the caller passes a live context.
    unsafe { sys::CVodeCreate(sys::CV_BDF, ctx) }
}

/// One internal CVODE step (CVODE has no `y'`).
unsafe fn one_step(
    mem: *mut c_void,
    tout: f64,
    tret: &mut f64,
    y: sys::N_Vector,
    _yp: sys::N_Vector,
) -> c_int {
    // SAFETY: the caller passes CVODE's live memory and its live state vector.
    unsafe { sys::CVode(mem, tout, y, tret, sys::CV_ONE_STEP) }
}

impl Engine for CvodeEngine {
    const API: &'static Api = &Api {
        integrator: Integrator::Cvode,
        create: Call {
            name: "CVodeCreate",
            f: create,
        },
        free: sys::CVodeFree,
        one_step,
        user_data: Call {
            name: "CVodeSetUserData",
            f: sys::CVodeSetUserData,
        },
        tolerances: Call {
            name: "CVodeSVtolerances",
            f: sys::CVodeSVtolerances,
        },
        max_order: Call {
            name: "CVodeSetMaxOrd",
            f: sys::CVodeSetMaxOrd,
        },
        max_steps: Call {
            name: "CVodeSetMaxNumSteps",
            f: sys::CVodeSetMaxNumSteps,
        },
        stop_time: Call {
            name: "CVodeSetStopTime",
            f: sys::CVodeSetStopTime,
        },
        initial_step: Call {
            name: "CVodeSetInitStep",
            f: sys::CVodeSetInitStep,
        },
        linear_solver: Call {
            name: "CVodeSetLinearSolver",
            f: sys::CVodeSetLinearSolver,
        },
        get_dky: sys::CVodeGetDky,
        last_step: sys::CVodeGetLastStep,
        last_order: sys::CVodeGetLastOrder,
        flag_name: cvode_flag_name,
        mem_fail: sys::CV_MEM_FAIL,
    };
}

/// CVODE with its context, vectors, matrix and linear solver, all freed on drop.
pub type Cvode<P> = Handle<'static, CvodeEngine, P>;

/// CVODE on one rank's slab of a state distributed over the ranks of a [`World`] borrowed
/// for `'w` ([`DistributedCvode::distributed`]).
pub type DistributedCvode<'w, P> = Handle<'w, CvodeEngine, P>;

impl<P: Problem> Cvode<P> {
    /// CVODE (BDF, Newton) for `problem` from `(t0, y0)`, with the Jacobian pattern
    /// `(col_ptr, row_idx)` (compressed columns, sorted rows, diagonal included; may be
    /// empty for [`Linear::Gmres`] and [`Linear::Dense`]).
    pub fn new(
        problem: P,
        t0: f64,
        y0: &[f64],
        col_ptr: &[usize],
        row_idx: &[usize],
        linear: Linear,
        opts: &Options,
    ) -> Result<Self, SetupError> {
        Handle::make(problem, t0, y0, (col_ptr, row_idx), linear, opts, None)
    }
}

impl<'w, P: Problem> DistributedCvode<'w, P> {
    /// CVODE for `problem` from `(t0, y0)` where `y0` (and `opts.atol`) are this rank's
    /// slab of a global state distributed over `world`, whose ranks all call this at once,
    /// in rank order of their slabs. The problem's callbacks see this rank's slab only
    /// (its right-hand side fetches whatever halo it needs itself); the vectors' reductions
    /// (norms, dot products) combine across the ranks, so CVODE's decisions are the same
    /// on every rank. Only [`Linear::Gmres`] works on a distributed state (the matrix-based
    /// solvers need the whole Newton matrix on one process).
    pub fn distributed(
        problem: P,
        world: &'w World,
        t0: f64,
        y0: &[f64],
        linear: Linear,
        opts: &Options,
    ) -> Result<Self, SetupError> {
        if !matches!(linear, Linear::Gmres { .. }) {
            return Err(SetupError::Distributed {
                what: "a matrix-based linear solver (Custom or Dense; GMRES does)",
            });
        }
        Handle::make(problem, t0, y0, (&[], &[]), linear, opts, Some(world))
    }
}

impl<'w, P: Problem> Handle<'w, CvodeEngine, P> {
    /// CVODE as in [`Cvode::new`], on a slab of `world`'s distributed state if given.
    fn make(
        problem: P,
        t0: f64,
        y0: &[f64],
        (col_ptr, row_idx): (&[usize], &[usize]),
        linear: Linear,
        opts: &Options,
        world: Option<&'w World>,
    ) -> Result<Self, SetupError> {
        let n = y0.len();
        let pattern_ok = match linear {
            Linear::Custom => col_ptr.len() == n + 1,
            _ => col_ptr.is_empty() || col_ptr.len() == n + 1,
        };
        if !pattern_ok || opts.atol.len() != n {
            return Err(SetupError::Lengths {
                what: "pattern or tolerance",
            });
        }
        let pattern = (col_ptr, row_idx);
        let start = (t0, y0, None);
        let atol: [&[f64]; 1] = [&opts.atol];
        let mut cv = Handle::create(problem, pattern, linear, start, &atol, opts.chunk, world)?;
        let (mem, y, _) = cv.raw();
        // SAFETY: `mem` is CVODE's fresh memory and `y` a live vector of length n; the
        // callback's user data is set in `configure`, before CVODE calls it.
        check(
            unsafe { sys::CVodeInit(mem, Some(rhs_cb::<P>), t0, y) },
            "CVodeInit",
        )?;
        cv.configure(opts)?;
        // SAFETY: `mem` is live and initialised.
        check(
            unsafe { sys::CVodeSetDeltaGammaMaxLSetup(mem, opts.max_gamma_change) },
            "CVodeSetDeltaGammaMaxLSetup",
        )?;
        cv.attach_linear(linear, row_idx.len(), opts.classical_gram_schmidt)?;
        if matches!(linear, Linear::Gmres { .. }) {
            // SAFETY: `mem` is live with its linear solver attached.
            check(
                unsafe { sys::CVodeSetEpsLin(mem, opts.eps_lin) },
                "CVodeSetEpsLin",
            )?;
        }
        Ok(cv)
    }

    /// Makes and attaches the linear solver `linear` (`nnz` entries in the pattern) with
    /// its callbacks.
    fn attach_linear(
        &mut self,
        linear: Linear,
        nnz: usize,
        classical_gs: bool,
    ) -> Result<(), SetupError> {
        let mem = self.raw().0;
        match linear {
            Linear::Custom => {
                let data = self.user_data();
                let n = self.y().len();
                // SAFETY: `data` is this handle's `Shared`, which outlives the solver.
                let (m, ls) = unsafe { linear::custom::<P>(self.context(), n, nnz, data)? };
                self.attach(Some(m), ls)?;
            }
            Linear::Dense => {
                let (m, ls) = linear::dense(self.context(), self.state_vector())?;
                self.attach(Some(m), ls)?;
            }
            Linear::Gmres {
                max_krylov,
                analytic_jv,
            } => {
                let ls = linear::spgmr(
                    self.context(),
                    self.state_vector(),
                    max_krylov,
                    classical_gs,
                )?;
                self.attach(None, ls)?;
                // SAFETY: `mem` is live with a linear solver attached; the callbacks take
                // this handle's `Shared` as user data.
                unsafe {
                    if analytic_jv {
                        check(
                            sys::CVodeSetJacTimes(mem, Some(jtsetup_cb::<P>), Some(jtimes_cb::<P>)),
                            "CVodeSetJacTimes",
                        )?;
                    }
                    check(
                        sys::CVodeSetPreconditioner(
                            mem,
                            Some(psetup_cb::<P>),
                            Some(psolve_cb::<P>),
                        ),
                        "CVodeSetPreconditioner",
                    )?;
                }
                return Ok(());
            }
        }
        // SAFETY: as above; the matrix the Jacobian callback fills is of `linear`'s kind.
        check(
            unsafe { sys::CVodeSetJacFn(mem, Some(jac_cb::<P>)) },
            "CVodeSetJacFn",
        )
    }

    /// Integrates to `tout` (an exact CVODE output, by its interpolation if it stepped past
    /// it, never past the stop time). On failure the state is CVODE's last good one.
    pub fn advance(&mut self, tout: f64) -> Result<(), Failure> {
        let (_, y, _) = self.raw();
        // SAFETY: a CVODE call on this handle's live memory and state vector.
        unsafe { self.solve(|mem, tret| sys::CVode(mem, tout, y, tret, sys::CV_NORMAL)) }
            .map(|_| ())
    }

    /// CVODE's counters.
    pub fn stats(&self) -> Stats {
        let get = |f| self.count(f);
        let iterative = matches!(self.linear(), Linear::Gmres { .. });
        let it = |f| if iterative { get(f) } else { 0 };
        Stats {
            steps: get(sys::CVodeGetNumSteps),
            rhs_evals: get(sys::CVodeGetNumRhsEvals),
            lin_rhs_evals: get(sys::CVodeGetNumLinRhsEvals),
            jac_evals: if iterative {
                0
            } else {
                get(sys::CVodeGetNumJacEvals)
            },
            lin_setups: get(sys::CVodeGetNumLinSolvSetups),
            newton_iters: get(sys::CVodeGetNumNonlinSolvIters),
            newton_conv_fails: get(sys::CVodeGetNumNonlinSolvConvFails),
            err_test_fails: get(sys::CVodeGetNumErrTestFails),
            lin_iters: it(sys::CVodeGetNumLinIters),
            lin_conv_fails: it(sys::CVodeGetNumLinConvFails),
            prec_evals: it(sys::CVodeGetNumPrecEvals),
            prec_solves: it(sys::CVodeGetNumPrecSolves),
            jtimes_evals: it(sys::CVodeGetNumJtimesEvals),
            ..self.last_step()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Flow, NewtonMatrix};
    use super::*;

    /// `dy/dt = -y`, with a panic at `t > 1` if asked, to see it reported.
    struct Decay {
        panic_after_one: bool,
    }

    impl NewtonMatrix for Decay {
        fn matrix_setup(&mut self, _m: &[f64]) -> Flow {
            Flow::Ok
        }
        fn matrix_solve(&mut self, _x: &mut [f64]) -> Flow {
            Flow::Ok
        }
    }

    impl Problem for Decay {
        fn rhs(&mut self, t: f64, y: &[f64], ydot: &mut [f64]) -> Flow {
            assert!(!(self.panic_after_one && t > 1.0), "past one");
            ydot[0] = -y[0];
            Flow::Ok
        }
        fn jacobian(&mut self, _t: f64, _y: &[f64], values: &mut [f64]) -> Flow {
            values[0] = -1.0;
            Flow::Ok
        }
        fn jtimes_setup(&mut self, _t: f64, _y: &[f64]) -> Flow {
            Flow::Ok
        }
        fn jtimes(&mut self, v: &[f64], jv: &mut [f64]) -> Flow {
            jv[0] = -v[0];
            Flow::Ok
        }
        fn prec_setup(&mut self, _t: f64, _y: &[f64], _jok: bool, _g: f64) -> Result<bool, Flow> {
            Ok(true)
        }
        fn prec_solve(&mut self, r: &[f64], z: &mut [f64]) -> Flow {
            z.copy_from_slice(r);
            Flow::Ok
        }
    }

    fn options() -> Options {
        Options {
            rtol: 1e-8,
            atol: vec![1e-10],
            max_order: 5,
            max_steps: 10_000,
            initial_step: None,
            stop_time: 2.0,
            max_gamma_change: 0.3,
            eps_lin: 0.05,
            classical_gram_schmidt: false,
            chunk: 1024,
        }
    }

    fn decay(panic_after_one: bool) -> Cvode<Decay> {
        let p = Decay { panic_after_one };
        Cvode::new(p, 0.0, &[1.0], &[0, 1], &[0], Linear::Dense, &options()).expect("set up")
    }

    #[test]
    fn integrates_and_reports_failures_as_cvode() {
        let mut cv = decay(false);
        cv.advance(1.0).expect("advance");
        assert!((cv.y()[0] - (-1.0f64).exp()).abs() < 1e-6);
        let mut out = [0.0];
        let e = cv.interpolate(0.25, &mut out).unwrap_err();
        assert_eq!((e.integrator, e.flag), (Integrator::Cvode, "BAD_T"));
        assert!(e
            .to_string()
            .starts_with("CVODE stopped at t = 0.25 (BAD_T): "));
    }

    #[test]
    fn a_panic_in_a_callback_stops_cvode() {
        let mut cv = decay(true);
        let e = cv.advance(2.0).unwrap_err();
        assert!(e.detail.contains("panic in a callback: past one"), "{e}");
    }

    #[test]
    fn lengths_are_checked() {
        let p = Decay {
            panic_after_one: false,
        };
        let e = Cvode::new(p, 0.0, &[1.0, 2.0], &[], &[], Linear::Dense, &options());
        assert_eq!(
            e.err().map(|e| e.to_string()).as_deref(),
            Some("pattern or tolerance length does not match the state")
        );
    }
}
