//! A safe wrapper over SUNDIALS CVODE (BDF with Newton), the only module with `unsafe`.
//!
//! The rest of the crate implements [`Problem`] in plain Rust and drives a [`Cvode`]; it
//! cannot tell that C is underneath. Every SUNDIALS object is owned by a Rust value and
//! freed by `Drop`. Every callback runs inside `catch_unwind`, so no panic unwinds into C:
//! a panic is recorded and reported as an unrecoverable failure. A callback reports an
//! unphysical trial state as recoverable, so CVODE retries with a smaller step.
//!
//! Three linear solvers are offered for the Newton systems `(I - gamma J) x = b`:
//! - [`Linear::Custom`]: a matrix-based SUNLinearSolver implemented in Rust: CVODE forms
//!   `I - gamma J` in a SUNDIALS compressed-column matrix on the problem's pattern, and
//!   the problem factors and solves it ([`Problem::matrix_setup`], [`Problem::matrix_solve`]);
//! - [`Linear::Dense`]: SUNDIALS' dense LU, for small cross-checks;
//! - [`Linear::Gmres`]: SUNDIALS SPGMR with the problem's `J v` and left preconditioner.

use std::ffi::{c_char, c_int, c_long, c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr;
use sundials_sys as sys;

/// What a callback tells the integrator.
#[derive(Clone, Debug, PartialEq)]
pub enum Flow {
    /// Success.
    Ok,
    /// The trial state is unusable (e.g. unphysical): retry with a smaller step.
    Recoverable(String),
    /// Stop the integration.
    Fatal(String),
}

/// The problem CVODE integrates, `dy/dt = f(t, y)`, with its Jacobian on a fixed
/// compressed-column pattern and the linear algebra of the Newton systems.
pub trait Problem {
    /// `ydot = f(t, y)`.
    fn rhs(&mut self, t: f64, y: &[f64], ydot: &mut [f64]) -> Flow;
    /// The Jacobian `df/dy` at `(t, y)`, written into `values` on the pattern.
    fn jacobian(&mut self, t: f64, y: &[f64], values: &mut [f64]) -> Flow;
    /// Factors `M = I - gamma J`, given by its values on the pattern ([`Linear::Custom`]).
    fn matrix_setup(&mut self, m: &[f64]) -> Flow;
    /// Solves `M x = b` in place with the last factorisation ([`Linear::Custom`]).
    fn matrix_solve(&mut self, x: &mut [f64]) -> Flow;
    /// Prepares `J v` products at `(t, y)` ([`Linear::Gmres`]).
    fn jtimes_setup(&mut self, t: f64, y: &[f64]) -> Flow;
    /// `jv = J v` ([`Linear::Gmres`]).
    fn jtimes(&mut self, v: &[f64], jv: &mut [f64]) -> Flow;
    /// Prepares the preconditioner `P ~ I - gamma J`; `jok` says the last Jacobian may be
    /// reused. Returns whether the Jacobian was recomputed ([`Linear::Gmres`]).
    fn prec_setup(&mut self, t: f64, y: &[f64], jok: bool, gamma: f64) -> Result<bool, Flow>;
    /// Solves `P z = r` ([`Linear::Gmres`]).
    fn prec_solve(&mut self, r: &[f64], z: &mut [f64]) -> Flow;
}

/// The linear solver of the Newton systems.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Linear {
    /// The problem's own sparse direct solver on its pattern.
    Custom,
    /// SUNDIALS dense LU.
    Dense,
    /// SUNDIALS SPGMR with this Krylov dimension, left-preconditioned.
    Gmres {
        /// Maximum Krylov subspace dimension.
        max_krylov: usize,
    },
}

/// Integrator settings.
#[derive(Clone, Debug)]
pub struct Options {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance per component.
    pub atol: Vec<f64>,
    /// Maximum BDF order (1 to 5).
    pub max_order: usize,
    /// Maximum steps per output interval.
    pub max_steps: u64,
    /// First step size; `None` lets CVODE estimate it.
    pub initial_step: Option<f64>,
    /// Never step past this time.
    pub stop_time: f64,
    /// Relative change of `gamma` that triggers a new Newton-matrix setup (CVODE's
    /// `dgmax_lsetup`, default 0.3).
    pub max_gamma_change: f64,
}

/// Integrator statistics (CVODE's counters).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Stats {
    /// Steps taken.
    pub steps: u64,
    /// RHS evaluations by the integrator.
    pub rhs_evals: u64,
    /// RHS evaluations by the linear solver interface (finite differences; 0 here).
    pub lin_rhs_evals: u64,
    /// Jacobian evaluations.
    pub jac_evals: u64,
    /// Linear-solver setups (Newton-matrix factorisations or preconditioner setups).
    pub lin_setups: u64,
    /// Newton iterations.
    pub newton_iters: u64,
    /// Newton convergence failures.
    pub newton_conv_fails: u64,
    /// Local error-test failures.
    pub err_test_fails: u64,
    /// Krylov iterations (GMRES only).
    pub lin_iters: u64,
    /// Krylov convergence failures (GMRES only).
    pub lin_conv_fails: u64,
    /// Preconditioner setups (GMRES only).
    pub prec_evals: u64,
    /// Preconditioner solves (GMRES only).
    pub prec_solves: u64,
    /// `J v` products (GMRES only).
    pub jtimes_evals: u64,
    /// Last step size.
    pub last_step: f64,
    /// Last method order.
    pub last_order: u64,
}

/// Why an integration stopped.
#[derive(Clone, Debug, PartialEq)]
pub struct Failure {
    /// CVODE's return flag name, e.g. `CV_TOO_MUCH_WORK`.
    pub flag: &'static str,
    /// The time reached.
    pub t: f64,
    /// What the callbacks and SUNDIALS said.
    pub detail: String,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "CVODE stopped at t = {} ({}): {}",
            self.t, self.flag, self.detail
        )
    }
}

/// State shared with the C callbacks through `user_data`.
struct Shared<P> {
    problem: P,
    /// The pattern in SUNDIALS' index type, rewritten into the matrix at each Jacobian
    /// evaluation (SUNDIALS' `SUNMatZero` clears it).
    col_ptr: Vec<sys::sunindextype>,
    row_idx: Vec<sys::sunindextype>,
    values: Vec<f64>,
    linear: Linear,
    n: usize,
    /// The last message of a callback that failed, and SUNDIALS' own error messages.
    last_callback: Option<String>,
    messages: Vec<String>,
}

impl<P> Shared<P> {
    fn note(&mut self, flow: Flow) -> c_int {
        match flow {
            Flow::Ok => 0,
            Flow::Recoverable(m) => {
                self.last_callback = Some(m);
                1
            }
            Flow::Fatal(m) => {
                self.last_callback = Some(m);
                -1
            }
        }
    }
}

/// Runs a callback body with panics caught, so none unwinds into C.
fn guarded<P>(data: *mut c_void, f: impl FnOnce(&mut Shared<P>) -> c_int) -> c_int {
    // SAFETY: `data` is the `Box<Shared<P>>` pointer registered with CVODE (user data,
    // linear-solver content, error-handler data) by `Cvode::new`; it outlives the CVODE
    // memory, and CVODE calls back only from inside `CVode`, during which no Rust
    // reference to the `Shared` is alive.
    let shared = unsafe { &mut *(data as *mut Shared<P>) };
    match catch_unwind(AssertUnwindSafe(|| f(&mut *shared))) {
        Ok(code) => code,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            shared.last_callback = Some(format!("panic in a callback: {msg}"));
            -1
        }
    }
}

/// A serial N_Vector's data as a slice.
///
/// # Safety
/// `v` must be a live serial N_Vector of length `n` that nothing else accesses while the
/// slice lives.
unsafe fn slice<'a>(v: sys::N_Vector, n: usize) -> &'a [f64] {
    std::slice::from_raw_parts(sys::N_VGetArrayPointer(v), n)
}

/// As [`slice`], mutable.
///
/// # Safety
/// As for [`slice`], and the vector must be distinct from every other slice alive.
unsafe fn slice_mut<'a>(v: sys::N_Vector, n: usize) -> &'a mut [f64] {
    std::slice::from_raw_parts_mut(sys::N_VGetArrayPointer(v), n)
}

unsafe extern "C" fn rhs_cb<P: Problem>(
    t: f64,
    y: sys::N_Vector,
    ydot: sys::N_Vector,
    data: *mut c_void,
) -> c_int {
    guarded::<P>(data, |s| {
        // SAFETY: CVODE passes distinct live vectors of the problem's length.
        let (y, ydot) = unsafe { (slice(y, s.n), slice_mut(ydot, s.n)) };
        let flow = s.problem.rhs(t, y, ydot);
        s.note(flow)
    })
}

#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn jac_cb<P: Problem>(
    t: f64,
    y: sys::N_Vector,
    _fy: sys::N_Vector,
    jac: sys::SUNMatrix,
    data: *mut c_void,
    _t1: sys::N_Vector,
    _t2: sys::N_Vector,
    _t3: sys::N_Vector,
) -> c_int {
    guarded::<P>(data, |s| {
        // SAFETY: `y` is a live vector of length n.
        let y = unsafe { slice(y, s.n) };
        let mut values = std::mem::take(&mut s.values);
        let flow = s.problem.jacobian(t, y, &mut values);
        let code = s.note(flow);
        if code == 0 {
            // SAFETY: `jac` is the matrix created in `Cvode::new` for this linear solver
            // kind: sparse CSC with room for the pattern, or dense n x n.
            unsafe {
                match s.linear {
                    Linear::Custom => {
                        let nnz = s.row_idx.len();
                        std::slice::from_raw_parts_mut(
                            sys::SUNSparseMatrix_IndexPointers(jac),
                            s.n + 1,
                        )
                        .copy_from_slice(&s.col_ptr);
                        std::slice::from_raw_parts_mut(sys::SUNSparseMatrix_IndexValues(jac), nnz)
                            .copy_from_slice(&s.row_idx);
                        std::slice::from_raw_parts_mut(sys::SUNSparseMatrix_Data(jac), nnz)
                            .copy_from_slice(&values);
                    }
                    Linear::Dense => {
                        let d = std::slice::from_raw_parts_mut(
                            sys::SUNDenseMatrix_Data(jac),
                            s.n * s.n,
                        );
                        d.iter_mut().for_each(|v| *v = 0.0);
                        for c in 0..s.n {
                            for p in s.col_ptr[c] as usize..s.col_ptr[c + 1] as usize {
                                d[s.row_idx[p] as usize + c * s.n] = values[p];
                            }
                        }
                    }
                    Linear::Gmres { .. } => {}
                }
            }
        }
        s.values = values;
        code
    })
}

unsafe extern "C" fn jtsetup_cb<P: Problem>(
    t: f64,
    y: sys::N_Vector,
    _fy: sys::N_Vector,
    data: *mut c_void,
) -> c_int {
    guarded::<P>(data, |s| {
        // SAFETY: live vector of length n.
        let y = unsafe { slice(y, s.n) };
        let flow = s.problem.jtimes_setup(t, y);
        s.note(flow)
    })
}

unsafe extern "C" fn jtimes_cb<P: Problem>(
    v: sys::N_Vector,
    jv: sys::N_Vector,
    _t: f64,
    _y: sys::N_Vector,
    _fy: sys::N_Vector,
    data: *mut c_void,
    _tmp: sys::N_Vector,
) -> c_int {
    guarded::<P>(data, |s| {
        // SAFETY: distinct live vectors of length n.
        let (v, jv) = unsafe { (slice(v, s.n), slice_mut(jv, s.n)) };
        let flow = s.problem.jtimes(v, jv);
        s.note(flow)
    })
}

unsafe extern "C" fn psetup_cb<P: Problem>(
    t: f64,
    y: sys::N_Vector,
    _fy: sys::N_Vector,
    jok: c_int,
    jcur: *mut c_int,
    gamma: f64,
    data: *mut c_void,
) -> c_int {
    guarded::<P>(data, |s| {
        // SAFETY: live vector of length n.
        let y = unsafe { slice(y, s.n) };
        match s.problem.prec_setup(t, y, jok != 0, gamma) {
            Ok(recomputed) => {
                // SAFETY: CVODE passes a valid pointer for the flag.
                unsafe { *jcur = c_int::from(recomputed) };
                0
            }
            Err(flow) => s.note(flow),
        }
    })
}

#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn psolve_cb<P: Problem>(
    _t: f64,
    _y: sys::N_Vector,
    _fy: sys::N_Vector,
    r: sys::N_Vector,
    z: sys::N_Vector,
    _gamma: f64,
    _delta: f64,
    _lr: c_int,
    data: *mut c_void,
) -> c_int {
    guarded::<P>(data, |s| {
        // SAFETY: distinct live vectors of length n.
        let (r, z) = unsafe { (slice(r, s.n), slice_mut(z, s.n)) };
        let flow = s.problem.prec_solve(r, z);
        s.note(flow)
    })
}

unsafe extern "C" fn err_handler<P>(
    _line: c_int,
    func: *const c_char,
    _file: *const c_char,
    msg: *const c_char,
    _code: sys::SUNErrCode,
    data: *mut c_void,
    _ctx: sys::SUNContext,
) {
    // SAFETY: SUNDIALS passes NUL-terminated strings (or null); `data` is our `Shared`.
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let (func, msg) = (text(func), text(msg));
    guarded::<P>(data, |s| {
        if s.messages.len() < 16 {
            s.messages.push(format!("{func}: {msg}"));
        }
        0
    });
}

// The custom matrix-based linear solver: its content is the `Shared` pointer.

unsafe extern "C" fn ls_type(_ls: sys::SUNLinearSolver) -> sys::SUNLinearSolver_Type {
    sys::SUNLinearSolver_Type_SUNLINEARSOLVER_DIRECT
}

unsafe extern "C" fn ls_id(_ls: sys::SUNLinearSolver) -> sys::SUNLinearSolver_ID {
    sys::SUNLinearSolver_ID_SUNLINEARSOLVER_CUSTOM
}

unsafe extern "C" fn ls_init(_ls: sys::SUNLinearSolver) -> sys::SUNErrCode {
    0
}

unsafe extern "C" fn ls_setup<P: Problem>(ls: sys::SUNLinearSolver, a: sys::SUNMatrix) -> c_int {
    // SAFETY: `ls` is the solver made in `Cvode::new`, whose content is our `Shared`.
    let data = unsafe { (*ls).content };
    guarded::<P>(data, |s| {
        // SAFETY: `a` is CVODE's copy of our sparse matrix (I - gamma J); SUNDIALS keeps the
        // pattern when copying and adding the identity, as the diagonal is in it.
        let (ptrs, vals) = unsafe {
            let nnz = s.row_idx.len();
            (
                std::slice::from_raw_parts(sys::SUNSparseMatrix_IndexPointers(a), s.n + 1),
                std::slice::from_raw_parts(sys::SUNSparseMatrix_Data(a), nnz),
            )
        };
        if ptrs != s.col_ptr.as_slice() {
            s.last_callback = Some("the Newton matrix lost the Jacobian's pattern".into());
            return -1;
        }
        let flow = s.problem.matrix_setup(vals);
        match s.note(flow) {
            0 => 0,
            c if c > 0 => sys::SUNLS_LUFACT_FAIL as c_int,
            _ => sys::SUNLS_PSET_FAIL_UNREC,
        }
    })
}

unsafe extern "C" fn ls_solve<P: Problem>(
    ls: sys::SUNLinearSolver,
    _a: sys::SUNMatrix,
    x: sys::N_Vector,
    b: sys::N_Vector,
    _tol: f64,
) -> c_int {
    // SAFETY: as in `ls_setup`.
    let data = unsafe { (*ls).content };
    guarded::<P>(data, |s| {
        // SAFETY: distinct live vectors of length n.
        let (x, b) = unsafe { (slice_mut(x, s.n), slice(b, s.n)) };
        x.copy_from_slice(b);
        let flow = s.problem.matrix_solve(x);
        match s.note(flow) {
            0 => 0,
            c if c > 0 => sys::SUNLS_PACKAGE_FAIL_REC as c_int,
            _ => sys::SUNLS_PSOLVE_FAIL_UNREC,
        }
    })
}

unsafe extern "C" fn ls_free(ls: sys::SUNLinearSolver) -> sys::SUNErrCode {
    // SAFETY: the content is not owned by the solver (the `Cvode` owns it); free the shell.
    unsafe {
        (*ls).content = ptr::null_mut();
        sys::SUNLinSolFreeEmpty(ls);
    }
    0
}

/// CVODE with its context, vectors, matrix and linear solver, all freed on drop.
pub struct Cvode<P: Problem> {
    ctx: sys::SUNContext,
    mem: *mut c_void,
    y: sys::N_Vector,
    atol: sys::N_Vector,
    mat: sys::SUNMatrix,
    ls: sys::SUNLinearSolver,
    shared: Box<Shared<P>>,
    t: f64,
}

fn check(code: c_int, what: &str) -> Result<(), String> {
    if code < 0 {
        Err(format!("{what} failed with flag {code}"))
    } else {
        Ok(())
    }
}

impl<P: Problem> Cvode<P> {
    /// CVODE (BDF, Newton) for `problem` from `(t0, y0)`, with the Jacobian pattern
    /// `(col_ptr, row_idx)` (compressed columns, sorted rows, diagonal included).
    pub fn new(
        problem: P,
        t0: f64,
        y0: &[f64],
        col_ptr: &[usize],
        row_idx: &[usize],
        linear: Linear,
        opts: &Options,
    ) -> Result<Self, String> {
        let n = y0.len();
        if col_ptr.len() != n + 1 || opts.atol.len() != n {
            return Err("pattern or tolerance length does not match the state".into());
        }
        let shared = Box::new(Shared {
            problem,
            col_ptr: col_ptr.iter().map(|&v| v as sys::sunindextype).collect(),
            row_idx: row_idx.iter().map(|&v| v as sys::sunindextype).collect(),
            values: vec![0.0; row_idx.len()],
            linear,
            n,
            last_callback: None,
            messages: Vec::new(),
        });
        let mut cv = Cvode {
            ctx: ptr::null_mut(),
            mem: ptr::null_mut(),
            y: ptr::null_mut(),
            atol: ptr::null_mut(),
            mat: ptr::null_mut(),
            ls: ptr::null_mut(),
            shared,
            t: t0,
        };
        let data = &mut *cv.shared as *mut Shared<P> as *mut c_void;
        // SAFETY: each call gets live objects created just before it; every pointer is
        // stored in `cv` at once, so `Drop` frees whatever was made if a later step fails.
        // `data` points into the heap allocation of `cv.shared`, which does not move and
        // outlives `cv.mem`.
        unsafe {
            check(
                sys::SUNContext_Create(sys::SUN_COMM_NULL, &mut cv.ctx),
                "SUNContext_Create",
            )?;
            check(
                sys::SUNContext_ClearErrHandlers(cv.ctx),
                "SUNContext_ClearErrHandlers",
            )?;
            check(
                sys::SUNContext_PushErrHandler(cv.ctx, Some(err_handler::<P>), data),
                "SUNContext_PushErrHandler",
            )?;
            cv.y = sys::N_VNew_Serial(n as sys::sunindextype, cv.ctx);
            cv.atol = sys::N_VNew_Serial(n as sys::sunindextype, cv.ctx);
            if cv.y.is_null() || cv.atol.is_null() {
                return Err("N_VNew_Serial failed".into());
            }
            slice_mut(cv.y, n).copy_from_slice(y0);
            slice_mut(cv.atol, n).copy_from_slice(&opts.atol);
            cv.mem = sys::CVodeCreate(sys::CV_BDF, cv.ctx);
            if cv.mem.is_null() {
                return Err("CVodeCreate failed".into());
            }
            check(
                sys::CVodeInit(cv.mem, Some(rhs_cb::<P>), t0, cv.y),
                "CVodeInit",
            )?;
            check(sys::CVodeSetUserData(cv.mem, data), "CVodeSetUserData")?;
            check(
                sys::CVodeSVtolerances(cv.mem, opts.rtol, cv.atol),
                "CVodeSVtolerances",
            )?;
            check(
                sys::CVodeSetMaxOrd(cv.mem, opts.max_order as c_int),
                "CVodeSetMaxOrd",
            )?;
            check(
                sys::CVodeSetMaxNumSteps(cv.mem, opts.max_steps as c_long),
                "CVodeSetMaxNumSteps",
            )?;
            check(
                sys::CVodeSetStopTime(cv.mem, opts.stop_time),
                "CVodeSetStopTime",
            )?;
            check(
                sys::CVodeSetDeltaGammaMaxLSetup(cv.mem, opts.max_gamma_change),
                "CVodeSetDeltaGammaMaxLSetup",
            )?;
            if let Some(h0) = opts.initial_step {
                check(sys::CVodeSetInitStep(cv.mem, h0), "CVodeSetInitStep")?;
            }
            match linear {
                Linear::Custom => {
                    let nnz = row_idx.len() as sys::sunindextype;
                    cv.mat = sys::SUNSparseMatrix(
                        n as sys::sunindextype,
                        n as sys::sunindextype,
                        nnz,
                        sys::CSC_MAT as c_int,
                        cv.ctx,
                    );
                    cv.ls = sys::SUNLinSolNewEmpty(cv.ctx);
                    if cv.mat.is_null() || cv.ls.is_null() {
                        return Err("creating the sparse matrix or linear solver failed".into());
                    }
                    (*cv.ls).content = data;
                    let ops = &mut *(*cv.ls).ops;
                    ops.gettype = Some(ls_type);
                    ops.getid = Some(ls_id);
                    ops.initialize = Some(ls_init);
                    ops.setup = Some(ls_setup::<P>);
                    ops.solve = Some(ls_solve::<P>);
                    ops.free = Some(ls_free);
                    check(
                        sys::CVodeSetLinearSolver(cv.mem, cv.ls, cv.mat),
                        "CVodeSetLinearSolver",
                    )?;
                    check(
                        sys::CVodeSetJacFn(cv.mem, Some(jac_cb::<P>)),
                        "CVodeSetJacFn",
                    )?;
                }
                Linear::Dense => {
                    cv.mat =
                        sys::SUNDenseMatrix(n as sys::sunindextype, n as sys::sunindextype, cv.ctx);
                    if cv.mat.is_null() {
                        return Err("SUNDenseMatrix failed".into());
                    }
                    cv.ls = sys::SUNLinSol_Dense(cv.y, cv.mat, cv.ctx);
                    if cv.ls.is_null() {
                        return Err("SUNLinSol_Dense failed".into());
                    }
                    check(
                        sys::CVodeSetLinearSolver(cv.mem, cv.ls, cv.mat),
                        "CVodeSetLinearSolver",
                    )?;
                    check(
                        sys::CVodeSetJacFn(cv.mem, Some(jac_cb::<P>)),
                        "CVodeSetJacFn",
                    )?;
                }
                Linear::Gmres { max_krylov } => {
                    cv.ls = sys::SUNLinSol_SPGMR(
                        cv.y,
                        sys::SUN_PREC_LEFT as c_int,
                        max_krylov as c_int,
                        cv.ctx,
                    );
                    if cv.ls.is_null() {
                        return Err("SUNLinSol_SPGMR failed".into());
                    }
                    check(
                        sys::CVodeSetLinearSolver(cv.mem, cv.ls, ptr::null_mut()),
                        "CVodeSetLinearSolver",
                    )?;
                    check(
                        sys::CVodeSetJacTimes(cv.mem, Some(jtsetup_cb::<P>), Some(jtimes_cb::<P>)),
                        "CVodeSetJacTimes",
                    )?;
                    check(
                        sys::CVodeSetPreconditioner(
                            cv.mem,
                            Some(psetup_cb::<P>),
                            Some(psolve_cb::<P>),
                        ),
                        "CVodeSetPreconditioner",
                    )?;
                }
            }
        }
        Ok(cv)
    }

    /// Integrates to `tout` (an exact CVODE output, by its interpolation if it stepped past
    /// it, never past the stop time). On failure the state is CVODE's last good one.
    pub fn advance(&mut self, tout: f64) -> Result<(), Failure> {
        self.shared.last_callback = None;
        self.shared.messages.clear();
        let mut tret = self.t;
        // SAFETY: `mem` and `y` are live; no Rust reference to `shared` is held across the
        // call, so the callbacks may take one.
        let flag = unsafe { sys::CVode(self.mem, tout, self.y, &mut tret, sys::CV_NORMAL) };
        self.t = tret;
        if flag >= 0 {
            return Ok(());
        }
        Err(self.failure(flag, tret))
    }

    /// Takes one internal step towards `tout` (never past the stop time) and returns the
    /// time reached; the state is then CVODE's at that time.
    pub fn step(&mut self, tout: f64) -> Result<f64, Failure> {
        self.shared.last_callback = None;
        self.shared.messages.clear();
        let mut tret = self.t;
        // SAFETY: as in `advance`.
        let flag = unsafe { sys::CVode(self.mem, tout, self.y, &mut tret, sys::CV_ONE_STEP) };
        self.t = tret;
        if flag >= 0 {
            return Ok(tret);
        }
        Err(self.failure(flag, tret))
    }

    /// CVODE's interpolated state at `t` (within the last step) into `out`.
    pub fn interpolate(&mut self, t: f64, out: &mut [f64]) -> Result<(), Failure> {
        let n = self.shared.n;
        assert_eq!(out.len(), n);
        // SAFETY: `mem` is live; `tmp` is a serial vector of length n that we own.
        unsafe {
            let tmp = sys::N_VNew_Serial(n as sys::sunindextype, self.ctx);
            if tmp.is_null() {
                return Err(Failure {
                    flag: "CV_MEM_FAIL",
                    t,
                    detail: "no memory for the interpolated state".into(),
                });
            }
            let flag = sys::CVodeGetDky(self.mem, t, 0, tmp);
            if flag >= 0 {
                out.copy_from_slice(slice(tmp, n));
            }
            sys::N_VDestroy(tmp);
            if flag < 0 {
                return Err(Failure {
                    flag: "CV_BAD_T",
                    t,
                    detail: format!("interpolation at t = {t} outside the last step"),
                });
            }
        }
        Ok(())
    }

    fn failure(&mut self, flag: c_int, t: f64) -> Failure {
        let mut detail = Vec::new();
        if let Some(m) = self.shared.last_callback.take() {
            detail.push(m);
        }
        detail.append(&mut self.shared.messages);
        Failure {
            flag: flag_name(flag),
            t,
            detail: if detail.is_empty() {
                "no further detail".into()
            } else {
                detail.join("; ")
            },
        }
    }

    /// The current time.
    pub fn t(&self) -> f64 {
        self.t
    }

    /// The current state.
    pub fn y(&self) -> &[f64] {
        // SAFETY: `y` is live and of length n; CVODE does not touch it outside `CVode`,
        // which needs `&mut self`.
        unsafe { slice(self.y, self.shared.n) }
    }

    /// The problem.
    pub fn problem(&self) -> &P {
        &self.shared.problem
    }

    /// The problem, mutably.
    pub fn problem_mut(&mut self) -> &mut P {
        &mut self.shared.problem
    }

    /// CVODE's counters.
    pub fn stats(&self) -> Stats {
        let m = self.mem;
        let get = |f: unsafe extern "C" fn(*mut c_void, *mut c_long) -> c_int| -> u64 {
            let mut v: c_long = 0;
            // SAFETY: `m` is live; the getter writes one long.
            let ok = unsafe { f(m, &mut v) };
            if ok < 0 {
                0
            } else {
                v as u64
            }
        };
        let mut h = 0.0;
        let mut q: c_int = 0;
        // SAFETY: as above.
        unsafe {
            sys::CVodeGetLastStep(m, &mut h);
            sys::CVodeGetLastOrder(m, &mut q);
        }
        let iterative = matches!(self.shared.linear, Linear::Gmres { .. });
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
            last_step: h,
            last_order: q.max(0) as u64,
        }
    }
}

impl<P: Problem> Drop for Cvode<P> {
    fn drop(&mut self) {
        // SAFETY: each pointer is either null or a live object created in `new` and owned
        // only by `self`; the CVODE memory goes first, as it refers to the others.
        unsafe {
            if !self.mem.is_null() {
                sys::CVodeFree(&mut self.mem);
            }
            if !self.ls.is_null() {
                sys::SUNLinSolFree(self.ls);
            }
            if !self.mat.is_null() {
                sys::SUNMatDestroy(self.mat);
            }
            if !self.y.is_null() {
                sys::N_VDestroy(self.y);
            }
            if !self.atol.is_null() {
                sys::N_VDestroy(self.atol);
            }
            if !self.ctx.is_null() {
                sys::SUNContext_Free(&mut self.ctx);
            }
        }
    }
}

fn flag_name(flag: c_int) -> &'static str {
    match flag {
        sys::CV_TOO_MUCH_WORK => "CV_TOO_MUCH_WORK: max_steps reached before the output time",
        -2 => "CV_TOO_MUCH_ACC: the tolerances are too tight for the arithmetic",
        -3 => "CV_ERR_FAILURE: repeated error-test failures, or the step fell to its minimum",
        -4 => "CV_CONV_FAILURE: repeated Newton convergence failures",
        -5 => "CV_LINIT_FAIL",
        -6 => "CV_LSETUP_FAIL: the Newton-matrix setup failed unrecoverably",
        -7 => "CV_LSOLVE_FAIL: the linear solve failed unrecoverably",
        -8 => "CV_RHSFUNC_FAIL: the right-hand side failed unrecoverably",
        -9 => "CV_FIRST_RHSFUNC_ERR: the right-hand side failed at the first call",
        -10 => "CV_REPTD_RHSFUNC_ERR: repeated recoverable right-hand-side failures",
        -11 => "CV_UNREC_RHSFUNC_ERR: a recoverable right-hand-side failure could not be recovered",
        -20 => "CV_MEM_FAIL",
        -22 => "CV_ILL_INPUT",
        -27 => "CV_TOO_CLOSE: the output time is too close to the start",
        _ => "CVODE failure",
    }
}
