//! An N_Vector implemented in Rust: its values in a Rust buffer, cut into fixed chunks, and
//! its operations run over the chunks on rayon, so CVODE's and IDA's vector work uses every
//! core.
//!
//! The content is a [`Content`]: the buffer, the length and the chunk size (a clone keeps
//! the chunk size). Element-wise operations compute every entry with the same arithmetic,
//! in the same order, as SUNDIALS' serial vector (including its special cases, such as
//! `c (x + y)` for `a = b` in `N_VLinearSum`), so they give its bits. Reductions sum per
//! chunk in entry order and combine the chunks' partials in chunk order (see
//! [`chunks::Partials`]): bit-identical for any number of threads, and equal to the serial
//! vector's bits when the vector is one chunk. The fused operations give the bits of the
//! unfused sequences SUNDIALS would otherwise run (the serial vector leaves them off).
//!
//! A vector may be one rank's slab of a global vector ([`Slab`]): its entries are the
//! slab's, element-wise operations are unchanged, and every reduction is first folded over
//! the local chunks as above, then combined across the ranks through the
//! [`World`]: every rank's folded value is gathered in rank order and folded the same way
//! (so the result is the same on every rank, and deterministic for a fixed rank count).
//! `N_VGetLength` is then the global length, `N_VGetLocalLength` the local one. SUNDIALS
//! sees no communicator (its context keeps the null one): all communication is here.
//!
//! Element-wise operations are deferred ([`queue`]): each family of vectors queues them
//! and runs them chunk by chunk in one sweep with the next operation that needs their
//! values (a reduction, a raw access to a vector's values through `N_VGetArrayPointer`, a
//! change of its array, its destruction). Every way SUNDIALS or demix reaches the values
//! goes through one of those, so nothing sees a value before its queued work has run.
//! SUNDIALS' band and dense difference-quotient Jacobians, which write through an array
//! pointer taken before a vector operation, would not keep that promise: demix never uses
//! them (it gives CVODE and IDA their Jacobians).
//!
//! No operation can unwind into C: each runs inside [`no_unwind`], which aborts the
//! process on a panic (a bug; the operations index nothing and allocate only partials).

mod chunks;
mod ops;
mod queue;
#[cfg(test)]
mod tests;

use crate::parallel::comm::World;
use chunks::Chunks;
use queue::{defer, settle, sweep, Queue};
use std::ffi::c_int;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;
use sundials_sys as sys;

/// The work of a family of vectors (one integrator's, which CVODE and IDA make by cloning
/// its state vector): how many operations they ran, their passes over memory and the wall
/// time inside them; and their queued element-wise work.
#[derive(Debug, Default)]
pub struct VectorWork {
    calls: AtomicU64,
    passes: AtomicU64,
    nanos: AtomicU64,
    queue: Mutex<Queue>,
}

impl VectorWork {
    /// Operations run so far.
    pub fn calls(&self) -> u64 {
        self.calls.load(Ordering::Relaxed)
    }

    /// Passes over memory so far: per sweep over the entries (one operation, or queued
    /// element-wise ones with the operation that ran them), the vectors it reads, each
    /// once, and those it writes, each once more (`z = a x + b y` alone is 3, also in
    /// place; a dot product 2), the measure of a memory-bound step's vector work.
    pub fn passes(&self) -> u64 {
        self.passes.load(Ordering::Relaxed)
    }

    /// Wall seconds inside them so far.
    pub fn seconds(&self) -> f64 {
        self.nanos.load(Ordering::Relaxed) as f64 * 1e-9
    }

    fn add_time(&self, since: Instant) {
        let ns = u64::try_from(since.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.nanos.fetch_add(ns, Ordering::Relaxed);
    }

    fn add_passes(&self, passes: u64) {
        self.passes.fetch_add(passes, Ordering::Relaxed);
    }

    /// The queue, locked (only the thread driving the integrator uses it; a poisoned lock
    /// cannot be: every operation aborts on a panic).
    fn queue(&self) -> MutexGuard<'_, Queue> {
        self.queue.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Runs every queued operation now.
    fn flush(&self) {
        let t0 = Instant::now();
        let taken = self.queue().take(&[], &[]);
        if let Some(ch) = taken.chunks {
            self.add_passes(taken.passes);
            queue::run(ch, &taken.ops, |_, _| ());
            self.add_time(t0);
        }
    }
}

/// A snapshot of a `VectorWork`'s counters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VectorCounts {
    /// Operations.
    pub calls: u64,
    /// Passes over memory (`VectorWork::passes`: per sweep, the vectors read and written).
    pub passes: u64,
    /// Wall seconds inside them.
    pub seconds: f64,
}

/// A vector's content.
pub(super) struct Content {
    /// The values the vector owns (empty for a vector made by `N_VCloneEmpty`), freed
    /// with the content.
    _owned: Vec<f64>,
    /// The values: `buf`'s, or those set by `N_VSetArrayPointer` (null if none).
    data: *mut f64,
    /// The chunks of its (local) entries.
    chunks: Chunks,
    /// The global vector this one is a slab of, if any.
    slab: Option<Slab>,
    /// The work counters it shares with its family.
    work: Arc<VectorWork>,
}

/// How a vector is one rank's slab of a global vector: the world its reductions are
/// combined over, its global length and the global index of its first entry.
#[derive(Clone, Copy, Debug)]
pub(in crate::sundials) struct Slab {
    /// The world, which outlives every vector of the slab (the promise of [`new`]).
    world: *const World,
    /// The global length: the sum of every rank's local length.
    global: usize,
    /// The global index of this rank's first entry.
    offset: usize,
}

impl Slab {
    /// The slab of `local` entries of this rank of `world`: a collective call (every rank
    /// calls it, in the same order as the world's other collectives).
    pub(in crate::sundials) fn new(world: &World, local: usize) -> Self {
        let lens = world.all_gather(&[local as f64]);
        let r = world.rank();
        let count = |l: &[f64]| l.iter().map(|&v| v as usize).sum::<usize>();
        Slab {
            world,
            global: count(&lens),
            offset: count(&lens[..r]),
        }
    }

    /// The global length.
    pub(in crate::sundials) fn global_len(&self) -> usize {
        self.global
    }
}

impl Content {
    /// True when this rank holds the global vector's first entry (always, if not a slab).
    fn holds_first(&self) -> bool {
        self.slab.is_none_or(|s| s.offset == 0) && self.chunks.len() > 0
    }

    /// The global length (the local one if not a slab).
    fn global_len(&self) -> usize {
        self.slab.map_or(self.chunks.len(), |s| s.global)
    }

    /// Every rank's `local` (the same count on each), concatenated in rank order; `None`
    /// when the vector is not a slab (its values are then the only ones).
    ///
    /// # Safety
    /// The slab's world must be live (the promise of [`new`]).
    unsafe fn gathered(&self, local: &[f64]) -> Option<Vec<f64>> {
        // SAFETY: the caller's promise.
        self.slab.map(|s| unsafe { (*s.world).all_gather(local) })
    }

    /// `local`, each position combined with every rank's in rank order by `f` (rank 0's
    /// value, then `f(combined, next rank's)`): the same on every rank. Unchanged when the
    /// vector is not a slab.
    ///
    /// # Safety
    /// As for [`Content::gathered`].
    unsafe fn across(&self, local: &mut [f64], f: impl Fn(f64, f64) -> f64) {
        // SAFETY: the caller's promise.
        let Some(all) = (unsafe { self.gathered(local) }) else {
            return;
        };
        let k = local.len();
        if k == 0 {
            return;
        }
        local.copy_from_slice(&all[..k]);
        for rank in all.chunks_exact(k).skip(1) {
            for (a, &b) in local.iter_mut().zip(rank) {
                *a = f(*a, b);
            }
        }
    }

    /// One value combined across the ranks as by [`Content::across`].
    ///
    /// # Safety
    /// As for [`Content::gathered`].
    unsafe fn across1(&self, local: f64, f: impl Fn(f64, f64) -> f64) -> f64 {
        let mut v = [local];
        // SAFETY: the caller's promise.
        unsafe { self.across(&mut v, f) };
        v[0]
    }
}

/// A new vector of `len` zeros in `ctx`, `chunk` entries per chunk, one rank's part of
/// `slab` if given, its operations (and its clones') counted in `work`; null if SUNDIALS
/// could not make its shell or `len` is past any allocation (a failed allocation of the
/// values aborts, as Rust's allocations do: it never unwinds).
///
/// # Safety
/// `ctx` must be a live SUNDIALS context; the world of `slab` must outlive the vector and
/// every clone of it, and `slab` be made for `len` local entries.
pub(super) unsafe fn new(
    ctx: sys::SUNContext,
    len: usize,
    chunk: usize,
    slab: Option<Slab>,
    work: &Arc<VectorWork>,
) -> sys::N_Vector {
    // SAFETY: the caller's promise.
    unsafe { make(ctx, Chunks::new(len, chunk), slab, work.clone(), true) }
}

/// A vector with `chunks` in `ctx`, a part of `slab` if given, owning zeroed values if
/// `with_data`; null as for [`new`].
///
/// # Safety
/// As for [`new`].
unsafe fn make(
    ctx: sys::SUNContext,
    chunks: Chunks,
    slab: Option<Slab>,
    work: Arc<VectorWork>,
    with_data: bool,
) -> sys::N_Vector {
    if chunks.len() > isize::MAX as usize / std::mem::size_of::<f64>() {
        return ptr::null_mut();
    }
    // Zeroed memory straight from the allocator: pages a vector never uses (the Krylov
    // vectors past GMRES's last iteration, say) are never touched, as with `malloc`.
    let mut buf = if with_data {
        vec![0.0; chunks.len()]
    } else {
        Vec::new()
    };
    let data = if with_data {
        buf.as_mut_ptr()
    } else {
        ptr::null_mut()
    };
    // SAFETY: `ctx` is live; a non-null result is an empty vector with a zeroed ops table,
    // ours to fill; the content is a leaked box that `destroy` takes back.
    unsafe {
        let v = sys::N_VNewEmpty(ctx);
        if v.is_null() {
            return v;
        }
        install(&mut *(*v).ops);
        let content = Box::new(Content {
            _owned: buf,
            data,
            chunks,
            slab,
            work,
        });
        (*v).content = Box::into_raw(content).cast();
        v
    }
}

/// Runs an operation's body, aborting the process if it panics: no panic unwinds into C.
fn no_unwind<T>(f: impl FnOnce() -> T) -> T {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(v) => v,
        Err(_) => {
            eprintln!("demix: a panic in an N_Vector operation (a bug); aborting");
            std::process::abort()
        }
    }
}

/// Counts one operation of `v`'s family and its wall time, from its start to the guard's
/// drop (its passes over memory are counted by the sweep that runs it).
pub(super) struct Counted<'a> {
    work: &'a VectorWork,
    t0: Instant,
}

impl Counted<'_> {
    /// Starts counting an operation on `v`.
    ///
    /// # Safety
    /// `v` must be a live vector made here, live until the guard drops.
    pub(super) unsafe fn start<'a>(v: sys::N_Vector) -> Counted<'a> {
        // SAFETY: the caller's promise.
        let work = &unsafe { content(v) }.work;
        work.calls.fetch_add(1, Ordering::Relaxed);
        Counted {
            work,
            t0: Instant::now(),
        }
    }
}

impl Drop for Counted<'_> {
    fn drop(&mut self) {
        self.work.add_time(self.t0);
    }
}

/// The content of `v`.
///
/// # Safety
/// `v` must be a live vector made here (by [`new`] or a clone of one), whose content
/// nothing changes while the borrow lives.
unsafe fn content<'a>(v: sys::N_Vector) -> &'a Content {
    // SAFETY: the caller's promise: the content is a `Content` owned by `v`.
    unsafe { &*(*v).content.cast::<Content>() }
}

/// Fills the ops table: every operation CVODE, IDA, SPGMR and the dense solver call.
fn install(ops: &mut sys::_generic_N_Vector_Ops) {
    ops.nvgetvectorid = Some(vector_id);
    ops.nvclone = Some(clone);
    ops.nvcloneempty = Some(clone_empty);
    ops.nvdestroy = Some(destroy);
    ops.nvspace = Some(space);
    ops.nvgetarraypointer = Some(array_pointer);
    ops.nvsetarraypointer = Some(set_array_pointer);
    ops.nvgetlength = Some(length);
    ops.nvgetlocallength = Some(local_length);
    ops::install(ops);
}

unsafe extern "C" fn vector_id(_v: sys::N_Vector) -> sys::N_Vector_ID {
    sys::N_Vector_ID_SUNDIALS_NVEC_CUSTOM
}

/// A new vector like `w` (length, chunks, slab, context), with its own values, or none.
///
/// # Safety
/// `w` must be a live vector made here.
unsafe fn clone_of(w: sys::N_Vector, with_data: bool) -> sys::N_Vector {
    no_unwind(|| {
        // SAFETY: `w` is live and made here; its context outlives it, and its slab's world
        // outlives `w`'s clones (the promise of `new`).
        unsafe {
            let c = content(w);
            make((*w).sunctx, c.chunks, c.slab, c.work.clone(), with_data)
        }
    })
}

unsafe extern "C" fn clone(w: sys::N_Vector) -> sys::N_Vector {
    // SAFETY: SUNDIALS passes a live vector of this kind.
    unsafe { clone_of(w, true) }
}

unsafe extern "C" fn clone_empty(w: sys::N_Vector) -> sys::N_Vector {
    // SAFETY: as in `clone`.
    unsafe { clone_of(w, false) }
}

unsafe extern "C" fn destroy(v: sys::N_Vector) {
    if v.is_null() {
        return;
    }
    // SAFETY: `v` is live; its family's queue may hold work on it.
    no_unwind(|| unsafe {
        if !(*v).content.is_null() {
            settle(v);
        }
    });
    // SAFETY: `v` is a live vector made here, destroyed once; its content is the box leaked
    // by `make` (or null), and its shell and ops table are SUNDIALS' to free.
    unsafe {
        let c = (*v).content.cast::<Content>();
        if !c.is_null() {
            drop(Box::from_raw(c));
            (*v).content = ptr::null_mut();
        }
        sys::N_VFreeEmpty(v);
    }
}

unsafe extern "C" fn space(
    v: sys::N_Vector,
    lrw: *mut sys::sunindextype,
    liw: *mut sys::sunindextype,
) {
    // SAFETY: SUNDIALS passes a live vector of this kind and valid places for the sizes.
    unsafe {
        *lrw = content(v).chunks.len() as sys::sunindextype;
        *liw = 2;
    }
}

unsafe extern "C" fn array_pointer(v: sys::N_Vector) -> *mut f64 {
    // SAFETY: as in `space`; the values are reached only once their queued work has run.
    no_unwind(|| unsafe {
        settle(v);
        content(v).data
    })
}

unsafe extern "C" fn set_array_pointer(data: *mut f64, v: sys::N_Vector) {
    // SAFETY: as in `space`; SUNDIALS promises `data` holds the vector's length (the owned
    // buffer, if any, stays allocated until `destroy`).
    unsafe {
        // Queued work holds the old array: it runs on it first.
        no_unwind(|| settle(v));
        let c = &mut *(*v).content.cast::<Content>();
        if c.chunks.len() > 0 {
            c.data = data;
        }
    }
}

/// The global length (the local one for a vector that is not a slab).
unsafe extern "C" fn length(v: sys::N_Vector) -> sys::sunindextype {
    // SAFETY: as in `space`.
    unsafe { content(v).global_len() as sys::sunindextype }
}

/// This rank's number of entries.
unsafe extern "C" fn local_length(v: sys::N_Vector) -> sys::sunindextype {
    // SAFETY: as in `space`.
    unsafe { content(v).chunks.len() as sys::sunindextype }
}

/// SUNDIALS' boolean.
fn boolean(b: bool) -> c_int {
    c_int::from(b)
}
