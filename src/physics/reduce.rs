//! Fixed-order reductions: what makes every result independent of the number of threads
//! and every invariant reported to better than its drift.

/// Particles per parallel work item. Chunks are fixed by particle index, never by the
/// number of threads, and every output entry is computed by the same sequential code
/// whichever thread runs its chunk: results are bit-identical for any thread count.
pub const CHUNK: usize = 512;

/// Neumaier's compensated sum: invariants are reported to better than their drift.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sum {
    s: f64,
    c: f64,
}

impl Sum {
    /// Adds `v`.
    #[inline]
    pub fn add(&mut self, v: f64) {
        let t = self.s + v;
        if self.s.abs() >= v.abs() {
            self.c += (self.s - t) + v;
        } else {
            self.c += (v - t) + self.s;
        }
        self.s = t;
    }

    /// The sum.
    pub fn value(&self) -> f64 {
        self.s + self.c
    }
}
