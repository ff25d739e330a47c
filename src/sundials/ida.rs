//! IDA (variable-order BDF for DAEs) for `F(t, y, y') = 0`: what differs from CVODE.

use super::callbacks::{ida_jac_cb, res_cb};
use super::flags::{check, ida_flag_name, Integrator, SetupError};
use super::handle::{Api, Call, Engine, Handle};
use super::{linear, DaeProblem, Linear, Options, Stats};
use std::ffi::{c_int, c_void};
use sundials_sys as sys;

/// The [`Engine`] of [`Ida`].
pub enum IdaEngine {}

/// IDA's memory.
unsafe fn create(ctx: sys::SUNContext) -> *mut c_void {
    // SAFETY: the caller passes a live context.
    unsafe { sys::IDACreate(ctx) }
}

/// One internal IDA step.
unsafe fn one_step(
    mem: *mut c_void,
    tout: f64,
    tret: &mut f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
) -> c_int {
    // SAFETY: the caller passes IDA's live memory and its live vectors `y`, `y'`.
    unsafe { sys::IDASolve(mem, tout, tret, y, yp, sys::IDA_ONE_STEP) }
}

impl Engine for IdaEngine {
    const API: &'static Api = &Api {
        integrator: Integrator::Ida,
        create: Call {
            name: "IDACreate",
            f: create,
        },
        free: sys::IDAFree,
        one_step,
        user_data: Call {
            name: "IDASetUserData",
            f: sys::IDASetUserData,
        },
        tolerances: Call {
            name: "IDASVtolerances",
            f: sys::IDASVtolerances,
        },
        max_order: Call {
            name: "IDASetMaxOrd",
            f: sys::IDASetMaxOrd,
        },
        max_steps: Call {
            name: "IDASetMaxNumSteps",
            f: sys::IDASetMaxNumSteps,
        },
        stop_time: Call {
            name: "IDASetStopTime",
            f: sys::IDASetStopTime,
        },
        initial_step: Call {
            name: "IDASetInitStep",
            f: sys::IDASetInitStep,
        },
        linear_solver: Call {
            name: "IDASetLinearSolver",
            f: sys::IDASetLinearSolver,
        },
        get_dky: sys::IDAGetDky,
        last_step: sys::IDAGetLastStep,
        last_order: sys::IDAGetLastOrder,
        flag_name: ida_flag_name,
        mem_fail: sys::IDA_MEM_FAIL,
    };
}

/// IDA with the problem's sparse direct solver, its context, vectors, matrix and linear
/// solver, all freed on drop.
pub type Ida<P> = Handle<'static, IdaEngine, P>;

/// The index of the differential id among the kept vectors (after the tolerances).
const ID: usize = 1;

impl<P: DaeProblem> Ida<P> {
    /// IDA for `problem` from `(t0, y0, yp0)`; `differential[k]` says whether unknown `k`
    /// is differential (else algebraic). Computes consistent initial values with IDA's
    /// own solver (algebraic components and `y'` from the differential components) towards
    /// `t_first`, the first output time.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        problem: P,
        t0: f64,
        y0: &[f64],
        yp0: &[f64],
        differential: &[bool],
        col_ptr: &[usize],
        row_idx: &[usize],
        opts: &Options,
        t_first: f64,
    ) -> Result<Self, SetupError> {
        let n = y0.len();
        if col_ptr.len() != n + 1
            || opts.atol.len() != n
            || yp0.len() != n
            || differential.len() != n
        {
            return Err(SetupError::Lengths {
                what: "pattern, tolerance or id",
            });
        }
        let id: Vec<f64> = differential
            .iter()
            .map(|&d| if d { 1.0 } else { 0.0 })
            .collect();
        let pattern = (col_ptr, row_idx);
        let start = (t0, y0, Some(yp0));
        let kept: [&[f64]; 2] = [&opts.atol, &id];
        let mut ida = Handle::create(
            problem,
            pattern,
            Linear::Custom,
            start,
            &kept,
            opts.chunk,
            None,
        )?;
        let (mem, y, yp) = ida.raw();
        // SAFETY: `mem` is IDA's fresh memory, `y` and `yp` live vectors of length n; the
        // callback's user data is set in `configure`, before IDA calls it.
        check(
            unsafe { sys::IDAInit(mem, Some(res_cb::<P>), t0, y, yp) },
            "IDAInit",
        )?;
        ida.configure(opts)?;
        // SAFETY: `mem` is live and initialised; the id is a live vector of length n.
        check(unsafe { sys::IDASetId(mem, ida.kept(ID)) }, "IDASetId")?;
        let data = ida.user_data();
        // SAFETY: `data` is this handle's `Shared`, which outlives the solver.
        let (m, ls) = unsafe { linear::custom::<P>(ida.context(), n, row_idx.len(), data)? };
        ida.attach(Some(m), ls)?;
        // SAFETY: `mem` is live with the sparse matrix the callback fills attached.
        check(
            unsafe { sys::IDASetJacFn(mem, Some(ida_jac_cb::<P>)) },
            "IDASetJacFn",
        )?;
        ida.consistent_start(t0, t_first)?;
        Ok(ida)
    }

    /// IDA's consistent initial values: the algebraic components and `y'` from the
    /// differential components, towards `t_first`; they become the state.
    fn consistent_start(&mut self, t0: f64, t_first: f64) -> Result<(), SetupError> {
        let (mem, y, yp) = self.raw();
        // SAFETY: `mem` is live and fully set up; no Rust reference to the `Shared` is held.
        let flag = unsafe { sys::IDACalcIC(mem, sys::IDA_YA_YDP_INIT, t_first) };
        if flag < 0 {
            return Err(SetupError::InitialValues(self.failure(flag, t0)));
        }
        // SAFETY: `y` and `yp` are live vectors of length n.
        check(
            unsafe { sys::IDAGetConsistentIC(mem, y, yp) },
            "IDAGetConsistentIC",
        )
    }

    /// IDA's counters (in CVODE's terms: residual evaluations count as RHS evaluations).
    pub fn stats(&self) -> Stats {
        let get = |f| self.count(f);
        Stats {
            steps: get(sys::IDAGetNumSteps),
            rhs_evals: get(sys::IDAGetNumResEvals),
            jac_evals: get(sys::IDAGetNumJacEvals),
            lin_setups: get(sys::IDAGetNumLinSolvSetups),
            newton_iters: get(sys::IDAGetNumNonlinSolvIters),
            newton_conv_fails: get(sys::IDAGetNumNonlinSolvConvFails),
            err_test_fails: get(sys::IDAGetNumErrTestFails),
            ..self.last_step()
        }
    }
}
