//! The linear solvers of the Newton systems: SUNDIALS' dense LU and SPGMR, and a
//! matrix-based SUNLinearSolver implemented in Rust ([`Linear::Custom`](super::Linear)),
//! whose content is the integrator's `Shared` state and which hands the Newton matrix to
//! the problem's [`NewtonMatrix`].

use super::callbacks::guarded;
use super::context::{Context, LinSolver, Matrix, Vector};
use super::flags::{check, SetupError};
use super::slices::{slice, slice_mut};
use super::NewtonMatrix;
use std::ffi::{c_int, c_void};
use std::ptr;
use sundials_sys as sys;

/// The `n x n` CSC matrix with `nnz` entries and the Rust solver of `P` on it.
///
/// # Safety
/// `data` must point to a live `Shared<P>` that outlives the solver.
pub(super) unsafe fn custom<P: NewtonMatrix>(
    ctx: &Context,
    n: usize,
    nnz: usize,
    data: *mut c_void,
) -> Result<(Matrix, LinSolver), SetupError> {
    const WHAT: &str = "creating the sparse matrix or linear solver";
    let n = n as sys::sunindextype;
    // SAFETY: `ctx` is live; each result is null or a fresh object, owned at once; an empty
    // solver's ops table is allocated, and `data` outlives the solver (the caller's promise).
    unsafe {
        let mat = sys::SUNSparseMatrix(
            n,
            n,
            nnz as sys::sunindextype,
            sys::CSC_MAT as c_int,
            ctx.raw(),
        );
        let mat = Matrix::own(mat, WHAT);
        let ls = LinSolver::own(sys::SUNLinSolNewEmpty(ctx.raw()), WHAT)?;
        install::<P>(ls.raw(), data);
        Ok((mat?, ls))
    }
}

/// SUNDIALS' dense LU on a new `n x n` dense matrix, for vectors like `y`.
pub(super) fn dense(ctx: &Context, y: &Vector) -> Result<(Matrix, LinSolver), SetupError> {
    let n = y.as_slice().len() as sys::sunindextype;
    // SAFETY: `ctx` and `y` are live; each result is null or a fresh object, owned at once.
    unsafe {
        let mat = Matrix::own(sys::SUNDenseMatrix(n, n, ctx.raw()), "SUNDenseMatrix")?;
        let ls = LinSolver::own(
            sys::SUNLinSol_Dense(y.raw(), mat.raw(), ctx.raw()),
            "SUNLinSol_Dense",
        )?;
        Ok((mat, ls))
    }
}

/// SUNDIALS SPGMR, left-preconditioned, with Krylov dimension `max_krylov`, by classical
/// Gram-Schmidt when `classical_gs` (else SUNDIALS' default, modified).
pub(super) fn spgmr(
    ctx: &Context,
    y: &Vector,
    max_krylov: usize,
    classical_gs: bool,
) -> Result<LinSolver, SetupError> {
    // SAFETY: `ctx` and `y` are live; the result is null or a fresh solver, owned at once.
    let ls = unsafe {
        LinSolver::own(
            sys::SUNLinSol_SPGMR(
                y.raw(),
                sys::SUN_PREC_LEFT as c_int,
                max_krylov as c_int,
                ctx.raw(),
            ),
            "SUNLinSol_SPGMR",
        )?
    };
    if classical_gs {
        // SAFETY: `ls` is the live SPGMR solver just made; the call only sets its field.
        let flag =
            unsafe { sys::SUNLinSol_SPGMRSetGSType(ls.raw(), sys::SUN_CLASSICAL_GS as c_int) };
        check(flag, "SUNLinSol_SPGMRSetGSType")?;
    }
    Ok(ls)
}

/// Makes the empty solver `ls` the matrix-based solver of `P`, its content `data`.
///
/// # Safety
/// `ls` must come from `SUNLinSolNewEmpty`; `data` must point to a live `Shared<P>` that
/// outlives `ls`.
unsafe fn install<P: NewtonMatrix>(ls: sys::SUNLinearSolver, data: *mut c_void) {
    // SAFETY: the caller's promise: `ls` and its ops table are live and ours to fill.
    unsafe {
        (*ls).content = data;
        let ops = &mut *(*ls).ops;
        ops.gettype = Some(ls_type);
        ops.getid = Some(ls_id);
        ops.initialize = Some(ls_init);
        ops.setup = Some(ls_setup::<P>);
        ops.solve = Some(ls_solve::<P>);
        ops.free = Some(ls_free);
    }
}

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
    // SAFETY: `ls` is the solver made by `custom`, whose content is our `Shared` (see
    // `guarded`); `a` is the integrator's copy of our sparse matrix with the Newton matrix
    // in it: SUNDIALS keeps the pattern when copying and adding the identity, as the
    // diagonal is in it, so it has `n + 1` column pointers and `nnz` values.
    unsafe {
        guarded::<P>((*ls).content, |s| {
            let nnz = s.row_idx.len();
            let ptrs = std::slice::from_raw_parts(sys::SUNSparseMatrix_IndexPointers(a), s.n + 1);
            let vals = std::slice::from_raw_parts(sys::SUNSparseMatrix_Data(a), nnz);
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
}

unsafe extern "C" fn ls_solve<P: NewtonMatrix>(
    ls: sys::SUNLinearSolver,
    _a: sys::SUNMatrix,
    x: sys::N_Vector,
    b: sys::N_Vector,
    _tol: f64,
) -> c_int {
    // SAFETY: as in `ls_setup`; `x` and `b` are distinct live vectors of length n.
    unsafe {
        guarded::<P>((*ls).content, |s| {
            let (x, b) = (slice_mut(x, s.n), slice(b, s.n));
            x.copy_from_slice(b);
            let flow = s.problem.matrix_solve(x);
            match s.note(flow) {
                0 => 0,
                c if c > 0 => sys::SUNLS_PACKAGE_FAIL_REC as c_int,
                _ => sys::SUNLS_PSOLVE_FAIL_UNREC,
            }
        })
    }
}

unsafe extern "C" fn ls_free(ls: sys::SUNLinearSolver) -> sys::SUNErrCode {
    // SAFETY: `ls` is live; its content is not its own (the integrator owns the `Shared`),
    // so only the shell and its ops table are freed.
    unsafe {
        (*ls).content = ptr::null_mut();
        sys::SUNLinSolFreeEmpty(ls);
    }
    0
}
