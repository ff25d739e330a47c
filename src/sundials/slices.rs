//! An N_Vector's data seen as a Rust slice, for the callbacks and the vectors.

use sundials_sys as sys;

/// An N_Vector's data (contiguous, as ours and SUNDIALS' serial one are) as a slice.
///
/// # Safety
/// `v` must be a live N_Vector with `n` contiguous values that nothing writes while the slice
/// lives.
pub(super) unsafe fn slice<'a>(v: sys::N_Vector, n: usize) -> &'a [f64] {
    // SAFETY: the caller's promise.
    unsafe { std::slice::from_raw_parts(sys::N_VGetArrayPointer(v), n) }
}

/// As [`slice`], mutable.
///
/// # Safety
/// As for [`slice`], and nothing else may access the vector while the slice lives.
pub(super) unsafe fn slice_mut<'a>(v: sys::N_Vector, n: usize) -> &'a mut [f64] {
    // SAFETY: as in `slice`, exclusively.
    unsafe { std::slice::from_raw_parts_mut(sys::N_VGetArrayPointer(v), n) }
}
