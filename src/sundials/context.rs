//! The SUNDIALS objects an integrator owns, each freeing itself on drop: the context, the
//! vectors (the Rust N_Vector of [`super::nvector`]), the matrix and the linear solver. Whoever holds them must drop them
//! before the context they were made in (the integrator's field order does so).

use super::callbacks::err_handler;
use super::flags::{check, created, SetupError};
use super::nvector::{Slab, VectorWork};
use super::slices::{slice, slice_mut};
use std::ffi::c_void;
use std::ptr;
use std::sync::Arc;
use sundials_sys as sys;

/// A SUNDIALS context whose error messages go to the callbacks' shared state, not stderr.
pub(super) struct Context(sys::SUNContext);

impl Context {
    /// A context reporting to the `Shared<P>` at `data`.
    ///
    /// # Safety
    /// `data` must point to a live `Shared<P>` that outlives the context.
    pub(super) unsafe fn new<P>(data: *mut c_void) -> Result<Self, SetupError> {
        let mut raw: sys::SUNContext = ptr::null_mut();
        // SAFETY: `raw` is a valid place for the new context.
        check(
            unsafe { sys::SUNContext_Create(sys::SUN_COMM_NULL, &mut raw) },
            "SUNContext_Create",
        )?;
        // Owned from here on, so that an error below frees it.
        let ctx = Context(raw);
        // SAFETY: `ctx` is live; the handler's data outlives it (the caller's promise).
        unsafe {
            check(
                sys::SUNContext_ClearErrHandlers(ctx.0),
                "SUNContext_ClearErrHandlers",
            )?;
            check(
                sys::SUNContext_PushErrHandler(ctx.0, Some(err_handler::<P>), data),
                "SUNContext_PushErrHandler",
            )?;
        }
        Ok(ctx)
    }

    /// The raw context, for SUNDIALS constructors.
    pub(super) fn raw(&self) -> sys::SUNContext {
        self.0
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: the context is live and, by the owners' drop order, every object made in
        // it is already freed.
        unsafe { sys::SUNContext_Free(&mut self.0) };
    }
}

/// An N_Vector of known length (the Rust one of [`super::nvector`]).
pub(super) struct Vector {
    raw: sys::N_Vector,
    len: usize,
}

impl Vector {
    /// A new vector holding a copy of `values`, its operations over chunks of `chunk`
    /// entries (counted, with its clones', in `work`), this rank's part of `slab` if given.
    ///
    /// # Safety
    /// The world of `slab` must outlive the vector and its clones, and `slab` be made for
    /// `values.len()` local entries.
    pub(super) unsafe fn from_slice(
        ctx: &Context,
        values: &[f64],
        chunk: usize,
        slab: Option<Slab>,
        work: &Arc<VectorWork>,
    ) -> Result<Self, SetupError> {
        let len = values.len();
        // SAFETY: `ctx` is live; the slab's world outlives the vector (the caller's
        // promise); a non-null result is a fresh vector of `len` local entries.
        let raw = created(
            unsafe { super::nvector::new(ctx.raw(), len, chunk, slab, work) },
            "creating an N_Vector",
        )?;
        let mut v = Vector { raw, len };
        v.as_mut_slice().copy_from_slice(values);
        Ok(v)
    }

    /// The raw vector, for SUNDIALS calls.
    pub(super) fn raw(&self) -> sys::N_Vector {
        self.raw
    }

    /// The values.
    pub(super) fn as_slice(&self) -> &[f64] {
        // SAFETY: the vector is live and of length `len`; SUNDIALS writes it only inside
        // calls that take the owner mutably, so no write happens while this borrow lives.
        unsafe { slice(self.raw, self.len) }
    }

    /// The values, mutably.
    pub(super) fn as_mut_slice(&mut self) -> &mut [f64] {
        // SAFETY: as in `as_slice`, and `&mut self` makes this the only borrow.
        unsafe { slice_mut(self.raw, self.len) }
    }
}

impl Drop for Vector {
    fn drop(&mut self) {
        // SAFETY: the vector is live and owned only by `self`.
        unsafe { sys::N_VDestroy(self.raw) };
    }
}

/// A SUNDIALS object type that an [`Owned`] frees by its destructor.
pub(super) trait Object {
    /// Frees the object.
    ///
    /// # Safety
    /// `raw` must be live and freed by no one else.
    unsafe fn free(raw: *mut Self);
}

impl Object for sys::_generic_SUNMatrix {
    unsafe fn free(raw: *mut Self) {
        // SAFETY: the caller's promise.
        unsafe { sys::SUNMatDestroy(raw) };
    }
}

impl Object for sys::_generic_SUNLinearSolver {
    unsafe fn free(raw: *mut Self) {
        // SAFETY: the caller's promise; the solver's `free` op (SUNDIALS' own, or
        // `linear::ls_free`) releases what the solver itself owns.
        unsafe { sys::SUNLinSolFree(raw) };
    }
}

/// A SUNDIALS object freed on drop.
pub(super) struct Owned<T: Object>(*mut T);

/// A SUNMatrix (dense or compressed-column sparse).
pub(super) type Matrix = Owned<sys::_generic_SUNMatrix>;

/// A SUNLinearSolver (SUNDIALS' own, or the Rust one of [`super::linear`]).
pub(super) type LinSolver = Owned<sys::_generic_SUNLinearSolver>;

impl<T: Object> Owned<T> {
    /// Takes ownership of an object SUNDIALS created; `Err` naming `what` if it is null.
    ///
    /// # Safety
    /// `raw` must be null or a live object that nothing else frees.
    pub(super) unsafe fn own(raw: *mut T, what: &'static str) -> Result<Self, SetupError> {
        created(raw, what).map(Owned)
    }

    /// The raw object, for SUNDIALS calls.
    pub(super) fn raw(&self) -> *mut T {
        self.0
    }
}

impl<T: Object> Drop for Owned<T> {
    fn drop(&mut self) {
        // SAFETY: the object is live (`own` refused null) and owned only by `self`.
        unsafe { T::free(self.0) };
    }
}
