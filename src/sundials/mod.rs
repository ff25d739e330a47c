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

/// The Newton-system linear algebra on the problem's own pattern ([`Linear::Custom`]).
pub trait NewtonMatrix {
    /// Factors the Newton matrix, given by its values on the pattern (`I - gamma J` for
    /// CVODE, `dF/dy + c_j dF/dy'` for IDA).
    fn matrix_setup(&mut self, m: &[f64]) -> Flow;
    /// Solves with the last factorisation, in place.
    fn matrix_solve(&mut self, x: &mut [f64]) -> Flow;
}

/// The problem CVODE integrates, `dy/dt = f(t, y)`, with its Jacobian on a fixed
/// compressed-column pattern and the linear algebra of the Newton systems.
pub trait Problem: NewtonMatrix {
    /// `ydot = f(t, y)`.
    fn rhs(&mut self, t: f64, y: &[f64], ydot: &mut [f64]) -> Flow;
    /// The Jacobian `df/dy` at `(t, y)`, written into `values` on the pattern.
    fn jacobian(&mut self, t: f64, y: &[f64], values: &mut [f64]) -> Flow;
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
        /// `J v` from the problem's [`Problem::jtimes`]; otherwise SUNDIALS' own
        /// difference quotient of the right-hand side (one RHS per product, matrix-free).
        analytic_jv: bool,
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
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    /// Steps taken.
    pub steps: u64,
    /// RHS evaluations by the integrator.
    pub rhs_evals: u64,
    /// RHS evaluations by the linear solver interface (difference-quotient `J v`).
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
    fn new(problem: P, col_ptr: &[usize], row_idx: &[usize], linear: Linear, n: usize) -> Self {
        Shared {
            problem,
            col_ptr: col_ptr.iter().map(|&v| v as sys::sunindextype).collect(),
            row_idx: row_idx.iter().map(|&v| v as sys::sunindextype).collect(),
            values: vec![0.0; row_idx.len()],
            linear,
            n,
            last_callback: None,
            messages: Vec::new(),
        }
    }

    /// A failure with `flag`, carrying what the callbacks and SUNDIALS said.
    fn failure(&mut self, flag: &'static str, t: f64) -> Failure {
        let mut detail = Vec::new();
        if let Some(m) = self.last_callback.take() {
            detail.push(m);
        }
        detail.append(&mut self.messages);
        Failure {
            flag,
            t,
            detail: if detail.is_empty() {
                "no further detail".into()
            } else {
                detail.join("; ")
            },
        }
    }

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

/// Writes the pattern and `values` into the sparse matrix `m`.
///
/// # Safety
/// `m` must be a live CSC SUNSparseMatrix with room for the pattern of `s`.
unsafe fn fill_sparse<P>(s: &Shared<P>, m: sys::SUNMatrix, values: &[f64]) {
    let nnz = s.row_idx.len();
    std::slice::from_raw_parts_mut(sys::SUNSparseMatrix_IndexPointers(m), s.n + 1)
        .copy_from_slice(&s.col_ptr);
    std::slice::from_raw_parts_mut(sys::SUNSparseMatrix_IndexValues(m), nnz)
        .copy_from_slice(&s.row_idx);
    std::slice::from_raw_parts_mut(sys::SUNSparseMatrix_Data(m), nnz).copy_from_slice(values);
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
                    Linear::Custom => fill_sparse(s, jac, &values),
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

unsafe extern "C" fn ls_setup<P: NewtonMatrix>(
    ls: sys::SUNLinearSolver,
    a: sys::SUNMatrix,
) -> c_int {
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

unsafe extern "C" fn ls_solve<P: NewtonMatrix>(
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

type DkyFn = unsafe extern "C" fn(*mut c_void, f64, c_int, sys::N_Vector) -> c_int;

/// The interpolated state at `t` by `get_dky` (CVODE's or IDA's) into `out`.
///
/// # Safety
/// `ctx` and `mem` must be live objects of the integrator `get_dky` belongs to, and `out`
/// must have the integrator's length.
unsafe fn dky(
    ctx: sys::SUNContext,
    mem: *mut c_void,
    get_dky: DkyFn,
    t: f64,
    out: &mut [f64],
) -> Result<(), Failure> {
    let n = out.len();
    let tmp = sys::N_VNew_Serial(n as sys::sunindextype, ctx);
    if tmp.is_null() {
        return Err(Failure {
            flag: "MEM_FAIL",
            t,
            detail: "no memory for the interpolated state".into(),
        });
    }
    let flag = get_dky(mem, t, 0, tmp);
    if flag >= 0 {
        out.copy_from_slice(slice(tmp, n));
    }
    sys::N_VDestroy(tmp);
    if flag < 0 {
        return Err(Failure {
            flag: "BAD_T",
            t,
            detail: format!("interpolation at t = {t} outside the last step"),
        });
    }
    Ok(())
}

/// A SUNDIALS context whose error messages go to the `Shared` at `data` (not stderr).
///
/// # Safety
/// `data` must point to a live `Shared<P>` that outlives the context.
unsafe fn context<P>(data: *mut c_void) -> Result<sys::SUNContext, String> {
    let mut ctx: sys::SUNContext = ptr::null_mut();
    check(
        sys::SUNContext_Create(sys::SUN_COMM_NULL, &mut ctx),
        "SUNContext_Create",
    )?;
    let r = check(
        sys::SUNContext_ClearErrHandlers(ctx),
        "SUNContext_ClearErrHandlers",
    )
    .and_then(|_| {
        check(
            sys::SUNContext_PushErrHandler(ctx, Some(err_handler::<P>), data),
            "SUNContext_PushErrHandler",
        )
    });
    if let Err(e) = r {
        sys::SUNContext_Free(&mut ctx);
        return Err(e);
    }
    Ok(ctx)
}

/// Makes the empty solver `ls` the matrix-based solver of `P` (`ls_setup`, `ls_solve`),
/// its content the `Shared` at `data`.
///
/// # Safety
/// `ls` must come from `SUNLinSolNewEmpty`; `data` must point to a live `Shared<P>` that
/// outlives `ls`.
unsafe fn install_custom_solver<P: NewtonMatrix>(ls: sys::SUNLinearSolver, data: *mut c_void) {
    (*ls).content = data;
    let ops = &mut *(*ls).ops;
    ops.gettype = Some(ls_type);
    ops.getid = Some(ls_id);
    ops.initialize = Some(ls_init);
    ops.setup = Some(ls_setup::<P>);
    ops.solve = Some(ls_solve::<P>);
    ops.free = Some(ls_free);
}

/// The `n x n` CSC matrix with `nnz` entries and the Rust-implemented solver of `P` on it
/// (see [`install_custom_solver`]); either is null if SUNDIALS could not create it (the
/// caller stores both at once, so that its `Drop` frees what was made, then checks).
///
/// # Safety
/// `ctx` must be a live context; `data` must point to a live `Shared<P>` that outlives the
/// solver.
unsafe fn new_custom_solver<P: NewtonMatrix>(
    n: usize,
    nnz: usize,
    ctx: sys::SUNContext,
    data: *mut c_void,
) -> (sys::SUNMatrix, sys::SUNLinearSolver) {
    let n = n as sys::sunindextype;
    let mat = sys::SUNSparseMatrix(n, n, nnz as sys::sunindextype, sys::CSC_MAT as c_int, ctx);
    let ls = sys::SUNLinSolNewEmpty(ctx);
    if !ls.is_null() {
        install_custom_solver::<P>(ls, data);
    }
    (mat, ls)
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
        let pattern_ok = match linear {
            Linear::Custom => col_ptr.len() == n + 1,
            _ => col_ptr.is_empty() || col_ptr.len() == n + 1,
        };
        if !pattern_ok || opts.atol.len() != n {
            return Err("pattern or tolerance length does not match the state".into());
        }
        let shared = Box::new(Shared::new(problem, col_ptr, row_idx, linear, n));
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
            cv.ctx = context::<P>(data)?;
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
                    (cv.mat, cv.ls) = new_custom_solver::<P>(n, row_idx.len(), cv.ctx, data);
                    if cv.mat.is_null() || cv.ls.is_null() {
                        return Err("creating the sparse matrix or linear solver failed".into());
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
                Linear::Gmres {
                    max_krylov,
                    analytic_jv,
                } => {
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
                    if analytic_jv {
                        check(
                            sys::CVodeSetJacTimes(
                                cv.mem,
                                Some(jtsetup_cb::<P>),
                                Some(jtimes_cb::<P>),
                            ),
                            "CVodeSetJacTimes",
                        )?;
                    }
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
        assert_eq!(
            out.len(),
            self.shared.n,
            "interpolation into a vector of another length"
        );
        // SAFETY: `ctx` and `mem` are live CVODE objects of this solver; `out` has its length.
        unsafe { dky(self.ctx, self.mem, sys::CVodeGetDky, t, out) }
    }

    fn failure(&mut self, flag: c_int, t: f64) -> Failure {
        self.shared.failure(flag_name(flag), t)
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

/// The residual problem IDA solves, `F(t, y, y') = 0`, with its iteration matrix
/// `dF/dy + c_j dF/dy'` on a fixed compressed-column pattern.
pub trait DaeProblem: NewtonMatrix {
    /// `r = F(t, y, y')`.
    fn residual(&mut self, t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Flow;
    /// `dF/dy + c_j dF/dy'` at `(t, y, y')`, written into `values` on the pattern.
    fn iteration_matrix(
        &mut self,
        t: f64,
        cj: f64,
        y: &[f64],
        yp: &[f64],
        values: &mut [f64],
    ) -> Flow;
}

unsafe extern "C" fn res_cb<P: DaeProblem>(
    t: f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    r: sys::N_Vector,
    data: *mut c_void,
) -> c_int {
    guarded::<P>(data, |s| {
        // SAFETY: IDA passes distinct live vectors of the problem's length.
        let (y, yp, r) = unsafe { (slice(y, s.n), slice(yp, s.n), slice_mut(r, s.n)) };
        let flow = s.problem.residual(t, y, yp, r);
        s.note(flow)
    })
}

#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn ida_jac_cb<P: DaeProblem>(
    t: f64,
    cj: f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    _r: sys::N_Vector,
    jac: sys::SUNMatrix,
    data: *mut c_void,
    _t1: sys::N_Vector,
    _t2: sys::N_Vector,
    _t3: sys::N_Vector,
) -> c_int {
    guarded::<P>(data, |s| {
        // SAFETY: live vectors of length n.
        let (y, yp) = unsafe { (slice(y, s.n), slice(yp, s.n)) };
        let mut values = std::mem::take(&mut s.values);
        let flow = s.problem.iteration_matrix(t, cj, y, yp, &mut values);
        let code = s.note(flow);
        if code == 0 {
            // SAFETY: `jac` is the sparse matrix created in `Ida::new` for this pattern.
            unsafe { fill_sparse(s, jac, &values) };
        }
        s.values = values;
        code
    })
}

/// IDA (variable-order BDF for DAEs) with the problem's sparse direct solver, freed on drop.
pub struct Ida<P: DaeProblem> {
    ctx: sys::SUNContext,
    mem: *mut c_void,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    atol: sys::N_Vector,
    id: sys::N_Vector,
    mat: sys::SUNMatrix,
    ls: sys::SUNLinearSolver,
    shared: Box<Shared<P>>,
    t: f64,
}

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
    ) -> Result<Self, String> {
        let n = y0.len();
        if col_ptr.len() != n + 1
            || opts.atol.len() != n
            || yp0.len() != n
            || differential.len() != n
        {
            return Err("pattern, tolerance or id length does not match the state".into());
        }
        let shared = Box::new(Shared::new(problem, col_ptr, row_idx, Linear::Custom, n));
        let mut ida = Ida {
            ctx: ptr::null_mut(),
            mem: ptr::null_mut(),
            y: ptr::null_mut(),
            yp: ptr::null_mut(),
            atol: ptr::null_mut(),
            id: ptr::null_mut(),
            mat: ptr::null_mut(),
            ls: ptr::null_mut(),
            shared,
            t: t0,
        };
        let data = &mut *ida.shared as *mut Shared<P> as *mut c_void;
        // SAFETY: as in `Cvode::new`: each object is stored in `ida` as soon as it exists,
        // so `Drop` frees what was made if a later call fails; `data` points into the heap
        // allocation of `ida.shared`, which outlives `ida.mem`.
        unsafe {
            ida.ctx = context::<P>(data)?;
            let len = n as sys::sunindextype;
            ida.y = sys::N_VNew_Serial(len, ida.ctx);
            ida.yp = sys::N_VNew_Serial(len, ida.ctx);
            ida.atol = sys::N_VNew_Serial(len, ida.ctx);
            ida.id = sys::N_VNew_Serial(len, ida.ctx);
            if ida.y.is_null() || ida.yp.is_null() || ida.atol.is_null() || ida.id.is_null() {
                return Err("N_VNew_Serial failed".into());
            }
            slice_mut(ida.y, n).copy_from_slice(y0);
            slice_mut(ida.yp, n).copy_from_slice(yp0);
            slice_mut(ida.atol, n).copy_from_slice(&opts.atol);
            for (v, d) in slice_mut(ida.id, n).iter_mut().zip(differential) {
                *v = if *d { 1.0 } else { 0.0 };
            }
            ida.mem = sys::IDACreate(ida.ctx);
            if ida.mem.is_null() {
                return Err("IDACreate failed".into());
            }
            check(
                sys::IDAInit(ida.mem, Some(res_cb::<P>), t0, ida.y, ida.yp),
                "IDAInit",
            )?;
            check(sys::IDASetUserData(ida.mem, data), "IDASetUserData")?;
            check(
                sys::IDASVtolerances(ida.mem, opts.rtol, ida.atol),
                "IDASVtolerances",
            )?;
            check(sys::IDASetId(ida.mem, ida.id), "IDASetId")?;
            check(
                sys::IDASetMaxOrd(ida.mem, opts.max_order as c_int),
                "IDASetMaxOrd",
            )?;
            check(
                sys::IDASetMaxNumSteps(ida.mem, opts.max_steps as c_long),
                "IDASetMaxNumSteps",
            )?;
            check(
                sys::IDASetStopTime(ida.mem, opts.stop_time),
                "IDASetStopTime",
            )?;
            if let Some(h0) = opts.initial_step {
                check(sys::IDASetInitStep(ida.mem, h0), "IDASetInitStep")?;
            }
            (ida.mat, ida.ls) = new_custom_solver::<P>(n, row_idx.len(), ida.ctx, data);
            if ida.mat.is_null() || ida.ls.is_null() {
                return Err("creating the sparse matrix or linear solver failed".into());
            }
            check(
                sys::IDASetLinearSolver(ida.mem, ida.ls, ida.mat),
                "IDASetLinearSolver",
            )?;
            check(
                sys::IDASetJacFn(ida.mem, Some(ida_jac_cb::<P>)),
                "IDASetJacFn",
            )?;
            let flag = sys::IDACalcIC(ida.mem, sys::IDA_YA_YDP_INIT, t_first);
            if flag < 0 {
                let f = ida.failure(flag, t0);
                return Err(format!("IDA's consistent initial values failed: {f}"));
            }
            check(
                sys::IDAGetConsistentIC(ida.mem, ida.y, ida.yp),
                "IDAGetConsistentIC",
            )?;
        }
        Ok(ida)
    }

    fn failure(&mut self, flag: c_int, t: f64) -> Failure {
        self.shared.failure(ida_flag_name(flag), t)
    }

    /// One internal step towards `tout` (never past the stop time); returns the time reached.
    pub fn step(&mut self, tout: f64) -> Result<f64, Failure> {
        self.shared.last_callback = None;
        self.shared.messages.clear();
        let mut tret = self.t;
        // SAFETY: `mem`, `y`, `yp` are live; no Rust reference to `shared` is held.
        let flag = unsafe {
            sys::IDASolve(
                self.mem,
                tout,
                &mut tret,
                self.y,
                self.yp,
                sys::IDA_ONE_STEP,
            )
        };
        self.t = tret;
        if flag >= 0 {
            Ok(tret)
        } else {
            Err(self.failure(flag, tret))
        }
    }

    /// IDA's interpolated state at `t` (within the last step) into `out`.
    pub fn interpolate(&mut self, t: f64, out: &mut [f64]) -> Result<(), Failure> {
        assert_eq!(
            out.len(),
            self.shared.n,
            "interpolation into a vector of another length"
        );
        // SAFETY: `ctx` and `mem` are live IDA objects of this solver; `out` has its length.
        unsafe { dky(self.ctx, self.mem, sys::IDAGetDky, t, out) }
    }

    /// The current time.
    pub fn t(&self) -> f64 {
        self.t
    }

    /// The current state.
    pub fn y(&self) -> &[f64] {
        // SAFETY: `y` is live and of length n; IDA touches it only inside `IDASolve`.
        unsafe { slice(self.y, self.shared.n) }
    }

    /// The problem.
    pub fn problem(&self) -> &P {
        &self.shared.problem
    }

    /// IDA's counters (in CVODE's terms: residual evaluations count as RHS evaluations).
    pub fn stats(&self) -> Stats {
        let m = self.mem;
        let get = |f: unsafe extern "C" fn(*mut c_void, *mut c_long) -> c_int| -> u64 {
            let mut v: c_long = 0;
            // SAFETY: `m` is live; the getter writes one long.
            if unsafe { f(m, &mut v) } < 0 {
                0
            } else {
                v as u64
            }
        };
        let mut h = 0.0;
        let mut q: c_int = 0;
        // SAFETY: as above.
        unsafe {
            sys::IDAGetLastStep(m, &mut h);
            sys::IDAGetLastOrder(m, &mut q);
        }
        Stats {
            steps: get(sys::IDAGetNumSteps),
            rhs_evals: get(sys::IDAGetNumResEvals),
            jac_evals: get(sys::IDAGetNumJacEvals),
            lin_setups: get(sys::IDAGetNumLinSolvSetups),
            newton_iters: get(sys::IDAGetNumNonlinSolvIters),
            newton_conv_fails: get(sys::IDAGetNumNonlinSolvConvFails),
            err_test_fails: get(sys::IDAGetNumErrTestFails),
            last_step: h,
            last_order: q.max(0) as u64,
            ..Default::default()
        }
    }
}

impl<P: DaeProblem> Drop for Ida<P> {
    fn drop(&mut self) {
        // SAFETY: each pointer is null or a live object created in `new`, owned by `self`;
        // the IDA memory goes first, as it refers to the others.
        unsafe {
            if !self.mem.is_null() {
                sys::IDAFree(&mut self.mem);
            }
            if !self.ls.is_null() {
                sys::SUNLinSolFree(self.ls);
            }
            if !self.mat.is_null() {
                sys::SUNMatDestroy(self.mat);
            }
            for v in [self.y, self.yp, self.atol, self.id] {
                if !v.is_null() {
                    sys::N_VDestroy(v);
                }
            }
            if !self.ctx.is_null() {
                sys::SUNContext_Free(&mut self.ctx);
            }
        }
    }
}

fn ida_flag_name(flag: c_int) -> &'static str {
    match flag {
        -1 => "IDA_TOO_MUCH_WORK: max_steps reached before the output time",
        -2 => "IDA_TOO_MUCH_ACC: the tolerances are too tight",
        -3 => "IDA_ERR_FAIL: repeated error-test failures",
        -4 => "IDA_CONV_FAIL: repeated Newton convergence failures",
        -6 => "IDA_LSETUP_FAIL",
        -7 => "IDA_LSOLVE_FAIL",
        -8 => "IDA_RES_FAIL: the residual failed unrecoverably",
        -9 => "IDA_REP_RES_ERR: repeated recoverable residual failures",
        -12 => "IDA_CONSTR_FAIL",
        -13 => "IDA_FIRST_RES_FAIL: the residual failed at the first call",
        -14 => "IDA_LINESEARCH_FAIL: the initial-condition line search failed",
        -15 => "IDA_NO_RECOVERY: the initial-condition solver could not recover",
        _ => "IDA failure",
    }
}

/// An integrator that takes one internal step at a time and interpolates within the last.
pub trait OneStep {
    /// The current time.
    fn time(&self) -> f64;
    /// One internal step towards `tout`; the time reached.
    fn one_step(&mut self, tout: f64) -> Result<f64, Failure>;
    /// The current state.
    fn state(&self) -> &[f64];
    /// The state at `t` within the last step.
    fn state_at(&mut self, t: f64, out: &mut [f64]) -> Result<(), Failure>;
}

impl<P: Problem> OneStep for Cvode<P> {
    fn time(&self) -> f64 {
        self.t()
    }
    fn one_step(&mut self, tout: f64) -> Result<f64, Failure> {
        self.step(tout)
    }
    fn state(&self) -> &[f64] {
        self.y()
    }
    fn state_at(&mut self, t: f64, out: &mut [f64]) -> Result<(), Failure> {
        self.interpolate(t, out)
    }
}

impl<P: DaeProblem> OneStep for Ida<P> {
    fn time(&self) -> f64 {
        self.t()
    }
    fn one_step(&mut self, tout: f64) -> Result<f64, Failure> {
        self.step(tout)
    }
    fn state(&self) -> &[f64] {
        self.y()
    }
    fn state_at(&mut self, t: f64, out: &mut [f64]) -> Result<(), Failure> {
        self.interpolate(t, out)
    }
}
