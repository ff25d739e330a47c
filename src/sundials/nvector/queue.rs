//! Deferred element-wise work: a family's element-wise operations wait in its queue and run
//! together, chunk by chunk, when something needs their results (a reduction, a raw
//! access to the values, a vector's destruction). A chunk of every vector a sweep touches
//! stays in cache while all of the queued operations and the reduction that ends the sweep
//! run on it, so a run of `k` element-wise operations over the same few vectors costs one
//! pass over each vector instead of `k` passes over two or three: CVODE's predictor (at
//! order 5, 15 linear sums over 6 vectors) becomes one sweep reading 6 vectors and writing
//! 5, and its error weights (an absolute value, a scaling, a shift and the minimum) one
//! more.
//!
//! Each entry still sees the same operations, with the same arithmetic, in the order
//! SUNDIALS called them (an operation reads and writes entry `i` only while computing entry
//! `i`), and reductions keep their chunks and their order of combination: the bits are
//! those of running each operation at once.

use super::chunks::{Chunks, Partials};
use super::{content, VectorWork};
use std::ops::Range;
use std::sync::Arc;
use sundials_sys as sys;

/// A queued element-wise operation: computes its entries in a range.
pub(super) type Op = Box<dyn Fn(Range<usize>) + Send + Sync>;

/// Operations a queue holds before it runs them without waiting for a reduction: bounds
/// the vectors one sweep keeps in cache (a chunk of each).
const MAX_OPS: usize = 40;

/// A family's queued operations, with the chunks they run over and the vectors they read
/// and write (by the address of their values), each listed once.
#[derive(Default)]
pub(super) struct Queue {
    chunks: Option<Chunks>,
    ops: Vec<Op>,
    reads: Vec<usize>,
    writes: Vec<usize>,
}

impl std::fmt::Debug for Queue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Queue")
            .field("ops", &self.ops.len())
            .field("reads", &self.reads.len())
            .field("writes", &self.writes.len())
            .finish()
    }
}

/// Adds the addresses of `new` not yet in `set`.
fn note(set: &mut Vec<usize>, new: &[usize]) {
    for &a in new {
        if !set.contains(&a) {
            set.push(a);
        }
    }
}

/// Queued work taken out of a queue to run: its operations, their chunks, and the passes
/// over memory of one sweep that runs them with the operation that takes them.
pub(super) struct Taken {
    pub(super) ops: Vec<Op>,
    pub(super) chunks: Option<Chunks>,
    pub(super) passes: u64,
}

impl Queue {
    /// True when the queue runs over other chunks than `ch` and holds work: it must run
    /// before an operation over `ch` joins it.
    pub(super) fn other_chunks(&self, ch: Chunks) -> bool {
        !self.ops.is_empty() && self.chunks != Some(ch)
    }

    /// Queues `op` over `ch`, reading the vectors at `reads` and writing those at
    /// `writes`; true when the queue is full and should run.
    pub(super) fn push(&mut self, ch: Chunks, reads: &[usize], writes: &[usize], op: Op) -> bool {
        self.chunks = Some(ch);
        self.ops.push(op);
        note(&mut self.reads, reads);
        note(&mut self.writes, writes);
        self.ops.len() >= MAX_OPS
    }

    /// Takes every queued operation, leaving the queue empty, with the passes of a sweep
    /// that also reads `reads` and writes `writes`: each vector read counts once, each
    /// written once more.
    pub(super) fn take(&mut self, reads: &[usize], writes: &[usize]) -> Taken {
        note(&mut self.reads, reads);
        note(&mut self.writes, writes);
        let passes = (self.reads.len() + self.writes.len()) as u64;
        self.reads.clear();
        self.writes.clear();
        Taken {
            ops: std::mem::take(&mut self.ops),
            chunks: self.chunks.take(),
            passes,
        }
    }
}

/// Runs `ops` and then `f` on every chunk of `ch`, the chunk's entries still in cache:
/// `f`'s per-chunk results, in chunk order.
pub(super) fn run<T: Send>(
    ch: Chunks,
    ops: &[Op],
    f: impl Fn(usize, Range<usize>) -> T + Sync + Send,
) -> Partials<T> {
    ch.partials(|c, r| {
        for op in ops {
            op(r.clone());
        }
        f(c, r)
    })
}

/// The addresses of the values of `vs`, which identify them in a queue.
///
/// # Safety
/// Every vector must be live and made here.
unsafe fn addresses(vs: &[sys::N_Vector]) -> Vec<usize> {
    // SAFETY: the caller's promise.
    vs.iter()
        .map(|&v| unsafe { content(v) }.data as usize)
        .collect()
}

/// The family every one of `reads` and `writes` belongs to, its queue ready for work over
/// `ch` (queued work over other chunks has run); or `None` when they belong to more than
/// one family (or there are none). Then their families' queues have all run, and the
/// operation, to run at once, has its passes counted in the family of the vector it writes:
/// an interpolation into a vector of demix's own is not the integrator's work.
///
/// # Safety
/// Every vector must be live and made here, and stay so while the result is borrowed.
unsafe fn family<'a>(
    reads: &[sys::N_Vector],
    writes: &[sys::N_Vector],
    ch: Chunks,
) -> Option<&'a Arc<VectorWork>> {
    // SAFETY: the caller's promise.
    let work = |v: sys::N_Vector| &unsafe { content(v) }.work;
    let mut all = reads.iter().chain(writes).map(|&v| work(v));
    let first = all.next()?;
    if all.all(|w| Arc::ptr_eq(w, first)) {
        let other = first.queue().other_chunks(ch);
        if other {
            first.flush();
        }
        return Some(first);
    }
    for &v in reads.iter().chain(writes) {
        work(v).flush();
    }
    if let Some(&v) = writes.first().or(reads.first()) {
        work(v).add_passes((reads.len() + writes.len()) as u64);
    }
    None
}

/// Queues the element-wise `op` over `ch`, which reads `reads` and writes `writes`, in
/// their family's queue; runs it at once (after their queues) when they are of more than
/// one family.
///
/// # Safety
/// Every vector must be live and made here with values, of chunks `ch`; `op` must access
/// only their entries in the range it is given.
pub(super) unsafe fn defer(
    reads: &[sys::N_Vector],
    writes: &[sys::N_Vector],
    ch: Chunks,
    op: impl Fn(Range<usize>) + Send + Sync + 'static,
) {
    // SAFETY: the caller's promise.
    let Some(work) = (unsafe { family(reads, writes, ch) }) else {
        ch.for_each(op);
        return;
    };
    // SAFETY: as above.
    let (r, w) = unsafe { (addresses(reads), addresses(writes)) };
    let full = work.queue().push(ch, &r, &w, Box::new(op));
    if full {
        work.flush();
    }
}

/// Runs the queued work of the family of `reads` and `writes` and `f` on every chunk of
/// `ch` in one sweep (`f` reading `reads` and writing `writes`): `f`'s per-chunk results,
/// in chunk order, as for [`Chunks::partials`].
///
/// # Safety
/// As for [`defer`], for `f`.
pub(super) unsafe fn sweep<T: Send>(
    reads: &[sys::N_Vector],
    writes: &[sys::N_Vector],
    ch: Chunks,
    f: impl Fn(usize, Range<usize>) -> T + Sync + Send,
) -> Partials<T> {
    // SAFETY: the caller's promise.
    let Some(work) = (unsafe { family(reads, writes, ch) }) else {
        return ch.partials(f);
    };
    // SAFETY: as above.
    let (r, w) = unsafe { (addresses(reads), addresses(writes)) };
    let taken = work.queue().take(&r, &w);
    work.add_passes(taken.passes);
    run(ch, &taken.ops, f)
}

/// Runs the queued work of `v`'s family: before its values are reached or it goes away.
///
/// # Safety
/// `v` must be a live vector made here.
pub(super) unsafe fn settle(v: sys::N_Vector) {
    // SAFETY: the caller's promise.
    unsafe { content(v) }.work.flush();
}
