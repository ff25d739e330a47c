//! The C callbacks of CVODE and IDA: each finds the problem in the [`Shared`] state behind
//! its `user_data`, runs it inside [`guarded`] (so no panic unwinds into C) and turns the
//! problem's [`Flow`] into SUNDIALS' return code.

use super::flags::{Failure, Integrator};
use super::slices::{slice, slice_mut};
use super::{DaeProblem, Flow, Linear, Problem};
use std::ffi::{c_char, c_int, c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use sundials_sys as sys;

/// At most this many SUNDIALS error messages are kept per call.
const MAX_MESSAGES: usize = 16;

/// State shared with the C callbacks through `user_data`.
pub(super) struct Shared<P> {
    pub(super) problem: P,
    /// The pattern in SUNDIALS' index type, rewritten into the matrix at each Jacobian
    /// evaluation (SUNDIALS' `SUNMatZero` clears it).
    pub(super) col_ptr: Vec<sys::sunindextype>,
    pub(super) row_idx: Vec<sys::sunindextype>,
    values: Vec<f64>,
    pub(super) linear: Linear,
    pub(super) n: usize,
    /// The last message of a callback that failed, and SUNDIALS' own error messages.
    pub(super) last_callback: Option<String>,
    messages: Vec<String>,
}

impl<P> Shared<P> {
    pub(super) fn new(
        problem: P,
        col_ptr: &[usize],
        row_idx: &[usize],
        linear: Linear,
        n: usize,
    ) -> Self {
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

    /// This state as the `user_data` the callbacks receive.
    pub(super) fn as_user_data(&mut self) -> *mut c_void {
        self as *mut Shared<P> as *mut c_void
    }

    /// Forgets what the callbacks and SUNDIALS said, before a new call.
    pub(super) fn clear(&mut self) {
        self.last_callback = None;
        self.messages.clear();
    }

    /// A failure of `integrator` with `code` (named `flag`), carrying what the callbacks
    /// and SUNDIALS said.
    pub(super) fn failure(
        &mut self,
        integrator: Integrator,
        code: c_int,
        flag: &'static str,
        t: f64,
    ) -> Failure {
        let mut detail = Vec::new();
        if let Some(m) = self.last_callback.take() {
            detail.push(m);
        }
        detail.append(&mut self.messages);
        Failure {
            integrator,
            code,
            flag,
            t,
            detail: if detail.is_empty() {
                "no further detail".into()
            } else {
                detail.join("; ")
            },
        }
    }

    /// SUNDIALS' code for `flow`, keeping its message.
    pub(super) fn note(&mut self, flow: Flow) -> c_int {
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

    /// Evaluates the Newton matrix's values by `eval` and, if that succeeds, writes them
    /// into `jac`.
    ///
    /// # Safety
    /// `jac` must be the matrix made for this state's [`Linear`]: sparse CSC with room for
    /// the pattern ([`Linear::Custom`]) or dense `n x n` ([`Linear::Dense`]).
    unsafe fn store_matrix(
        &mut self,
        jac: sys::SUNMatrix,
        eval: impl FnOnce(&mut P, &mut [f64]) -> Flow,
    ) -> c_int {
        let mut values = std::mem::take(&mut self.values);
        let flow = eval(&mut self.problem, &mut values);
        let code = self.note(flow);
        if code == 0 {
            // SAFETY: `jac` is of this state's kind (the caller's promise).
            unsafe {
                match self.linear {
                    Linear::Custom => self.fill_sparse(jac, &values),
                    Linear::Dense => self.fill_dense(jac, &values),
                    Linear::Gmres { .. } => {}
                }
            }
        }
        self.values = values;
        code
    }

    /// Writes the pattern and `values` into the sparse matrix `m`.
    ///
    /// # Safety
    /// `m` must be a live CSC SUNSparseMatrix with room for the pattern.
    unsafe fn fill_sparse(&self, m: sys::SUNMatrix, values: &[f64]) {
        let nnz = self.row_idx.len();
        // SAFETY: `m` has `n + 1` column pointers and room for `nnz` entries.
        unsafe {
            std::slice::from_raw_parts_mut(sys::SUNSparseMatrix_IndexPointers(m), self.n + 1)
                .copy_from_slice(&self.col_ptr);
            std::slice::from_raw_parts_mut(sys::SUNSparseMatrix_IndexValues(m), nnz)
                .copy_from_slice(&self.row_idx);
            std::slice::from_raw_parts_mut(sys::SUNSparseMatrix_Data(m), nnz)
                .copy_from_slice(values);
        }
    }

    /// Writes `values`, given on the pattern, into the dense column-major matrix `m`.
    ///
    /// # Safety
    /// `m` must be a live `n x n` SUNDenseMatrix.
    unsafe fn fill_dense(&self, m: sys::SUNMatrix, values: &[f64]) {
        let n = self.n;
        // SAFETY: a dense `n x n` matrix holds `n * n` contiguous reals.
        let d = unsafe { std::slice::from_raw_parts_mut(sys::SUNDenseMatrix_Data(m), n * n) };
        d.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..n {
            for p in self.col_ptr[c] as usize..self.col_ptr[c + 1] as usize {
                d[self.row_idx[p] as usize + c * n] = values[p];
            }
        }
    }
}

/// Runs a callback body with panics caught, so none unwinds into C.
///
/// # Safety
/// `data` must be the `Shared<P>` registered with the integrator (user data, linear-solver
/// content or error-handler data), and no Rust reference to it may be alive.
pub(super) unsafe fn guarded<P>(
    data: *mut c_void,
    f: impl FnOnce(&mut Shared<P>) -> c_int,
) -> c_int {
    // SAFETY: the caller's promise: the integrator's `Shared` outlives its memory, and
    // SUNDIALS calls back only from inside a call that holds no reference to it.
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

/// Runs `f` on the problem and the state's length inside [`guarded`]; SUNDIALS' code for
/// the [`Flow`] it returns.
///
/// # Safety
/// As for [`guarded`].
unsafe fn call<P>(data: *mut c_void, f: impl FnOnce(&mut P, usize) -> Flow) -> c_int {
    // SAFETY: the caller's promise.
    unsafe {
        guarded::<P>(data, |s| {
            let flow = f(&mut s.problem, s.n);
            s.note(flow)
        })
    }
}

/// Runs `f` on the problem, the state's length and the Newton matrix's values inside
/// [`guarded`]; on success the values go into `jac` (see [`Shared::store_matrix`]).
///
/// # Safety
/// As for [`guarded`] and [`Shared::store_matrix`].
unsafe fn matrix<P>(
    data: *mut c_void,
    jac: sys::SUNMatrix,
    f: impl FnOnce(&mut P, usize, &mut [f64]) -> Flow,
) -> c_int {
    // SAFETY: the caller's promise.
    unsafe {
        guarded::<P>(data, |s| {
            let n = s.n;
            s.store_matrix(jac, |p, values| f(p, n, values))
        })
    }
}

/// SUNDIALS' error handler: keeps the message in the `Shared` at `data`.
pub(super) unsafe extern "C" fn err_handler<P>(
    _line: c_int,
    func: *const c_char,
    _file: *const c_char,
    msg: *const c_char,
    _code: sys::SUNErrCode,
    data: *mut c_void,
    _ctx: sys::SUNContext,
) {
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: SUNDIALS passes NUL-terminated strings (or null).
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let (func, msg) = (text(func), text(msg));
    // SAFETY: `data` is the `Shared` registered with the context by `Context::new`.
    unsafe {
        guarded::<P>(data, |s| {
            if s.messages.len() < MAX_MESSAGES {
                s.messages.push(format!("{func}: {msg}"));
            }
            0
        })
    };
}

// CVODE's callbacks. CVODE passes its user data (our `Shared`, registered as `guarded`
// requires) and live vectors of the problem's length.

pub(super) unsafe extern "C" fn rhs_cb<P: Problem>(
    t: f64,
    y: sys::N_Vector,
    ydot: sys::N_Vector,
    data: *mut c_void,
) -> c_int {
    // SAFETY: `data` is our `Shared`; `y` and `ydot` are distinct live vectors of length n.
    unsafe { call::<P>(data, |p, n| p.rhs(t, slice(y, n), slice_mut(ydot, n))) }
}

#[allow(clippy::too_many_arguments)]
pub(super) unsafe extern "C" fn jac_cb<P: Problem>(
    t: f64,
    y: sys::N_Vector,
    _fy: sys::N_Vector,
    jac: sys::SUNMatrix,
    data: *mut c_void,
    _t1: sys::N_Vector,
    _t2: sys::N_Vector,
    _t3: sys::N_Vector,
) -> c_int {
    // SAFETY: `data` is our `Shared`; `y` is a live vector of length n; `jac` is the matrix
    // made in `Cvode::new` for this linear solver.
    unsafe { matrix::<P>(data, jac, |p, n, values| p.jacobian(t, slice(y, n), values)) }
}

pub(super) unsafe extern "C" fn jtsetup_cb<P: Problem>(
    t: f64,
    y: sys::N_Vector,
    _fy: sys::N_Vector,
    data: *mut c_void,
) -> c_int {
    // SAFETY: `data` is our `Shared`; `y` is a live vector of length n.
    unsafe { call::<P>(data, |p, n| p.jtimes_setup(t, slice(y, n))) }
}

pub(super) unsafe extern "C" fn jtimes_cb<P: Problem>(
    v: sys::N_Vector,
    jv: sys::N_Vector,
    _t: f64,
    _y: sys::N_Vector,
    _fy: sys::N_Vector,
    data: *mut c_void,
    _tmp: sys::N_Vector,
) -> c_int {
    // SAFETY: `data` is our `Shared`; `v` and `jv` are distinct live vectors of length n.
    unsafe { call::<P>(data, |p, n| p.jtimes(slice(v, n), slice_mut(jv, n))) }
}

pub(super) unsafe extern "C" fn psetup_cb<P: Problem>(
    t: f64,
    y: sys::N_Vector,
    _fy: sys::N_Vector,
    jok: c_int,
    jcur: *mut c_int,
    gamma: f64,
    data: *mut c_void,
) -> c_int {
    // SAFETY: `data` is our `Shared`; `y` is a live vector of length n; `jcur` is a valid
    // pointer for the flag.
    unsafe {
        guarded::<P>(data, |s| {
            match s.problem.prec_setup(t, slice(y, s.n), jok != 0, gamma) {
                Ok(recomputed) => {
                    *jcur = c_int::from(recomputed);
                    0
                }
                Err(flow) => s.note(flow),
            }
        })
    }
}

#[allow(clippy::too_many_arguments)]
pub(super) unsafe extern "C" fn psolve_cb<P: Problem>(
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
    // SAFETY: `data` is our `Shared`; `r` and `z` are distinct live vectors of length n.
    unsafe { call::<P>(data, |p, n| p.prec_solve(slice(r, n), slice_mut(z, n))) }
}

// IDA's callbacks. IDA passes its user data (our `Shared`, registered as `guarded`
// requires) and live vectors of the problem's length.

pub(super) unsafe extern "C" fn res_cb<P: DaeProblem>(
    t: f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    r: sys::N_Vector,
    data: *mut c_void,
) -> c_int {
    // SAFETY: `data` is our `Shared`; `y`, `yp` and `r` are distinct live vectors of
    // length n.
    unsafe {
        call::<P>(data, |p, n| {
            p.residual(t, slice(y, n), slice(yp, n), slice_mut(r, n))
        })
    }
}

#[allow(clippy::too_many_arguments)]
pub(super) unsafe extern "C" fn ida_jac_cb<P: DaeProblem>(
    t: f64,
    cj: f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    _r: sys::N_Vector,
    jac: sys::SUNMatrix,
    data: *mut c_void,
    _: sys::N_Vector,
    _: sys::N_Vector,
    _: sys::N_Vector,
) -> c_int {
    // SAFETY: `data` is our `Shared`; `y` and `yp` are live vectors of length n; `jac` is
    // the sparse matrix made in `Ida::new` for the pattern.
    unsafe {
        matrix::<P>(data, jac, |p, n, values| {
            p.iteration_matrix(t, cj, slice(y, n), slice(yp, n), values)
        })
    }
}
