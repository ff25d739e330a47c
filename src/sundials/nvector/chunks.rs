//! Fixed chunks of a vector's entries, run in parallel on rayon or in order, and the one
//! place where per-chunk partial results become one value.
//!
//! The chunks depend only on the vector's length and chunk size, never on the number of
//! threads; every entry of an element-wise result is computed by the same code whichever
//! thread runs its chunk, and a reduction's partials are combined in chunk order. So every
//! result is bit-identical for any thread count.

use rayon::prelude::*;
use std::ops::Range;

/// Vectors of fewer chunks than this run in order on the calling thread (the same chunks,
/// so the same bits): below it, handing work to other threads costs more than it saves.
pub(super) const PARALLEL_MIN_CHUNKS: usize = 4;

/// The fixed chunks of `len` entries, `size` per chunk (the last may be shorter).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Chunks {
    len: usize,
    size: usize,
}

impl Chunks {
    /// Chunks of `size` entries (at least 1) over `len` entries.
    pub(super) fn new(len: usize, size: usize) -> Self {
        Chunks {
            len,
            size: size.max(1),
        }
    }

    /// The number of entries.
    pub(super) fn len(&self) -> usize {
        self.len
    }

    /// The number of chunks.
    pub(super) fn count(&self) -> usize {
        self.len.div_ceil(self.size)
    }

    /// The entries of chunk `c`.
    fn range(&self, c: usize) -> Range<usize> {
        c * self.size..((c + 1) * self.size).min(self.len)
    }

    fn parallel(&self) -> bool {
        self.count() >= PARALLEL_MIN_CHUNKS
    }

    /// Runs `f` on the entries of every chunk.
    pub(super) fn for_each(&self, f: impl Fn(Range<usize>) + Sync + Send) {
        if self.parallel() {
            (0..self.count())
                .into_par_iter()
                .for_each(|c| f(self.range(c)));
        } else {
            (0..self.count()).for_each(|c| f(self.range(c)));
        }
    }

    /// `f(c, entries of c)` for every chunk `c`, in chunk order.
    pub(super) fn partials<T: Send>(
        &self,
        f: impl Fn(usize, Range<usize>) -> T + Sync + Send,
    ) -> Partials<T> {
        let v = if self.parallel() {
            (0..self.count())
                .into_par_iter()
                .map(|c| f(c, self.range(c)))
                .collect()
        } else {
            (0..self.count()).map(|c| f(c, self.range(c))).collect()
        };
        Partials(v)
    }
}

/// Per-chunk partial results of a reduction, in chunk order.
///
/// [`Partials::fold`] is the only place where a rank's partials become its result; a slab
/// of a global vector then combines the ranks' results in rank order by the same operation
/// (the parent module), so its reductions are bit-identical for any number of threads at
/// a fixed number of ranks.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Partials<T>(Vec<T>);

impl<T> Partials<T> {
    /// The partials combined in chunk order: the first, then `f(combined, next)` for each
    /// next one; `None` when there are none (an empty vector).
    pub(super) fn fold(self, f: impl Fn(T, T) -> T) -> Option<T> {
        let mut it = self.0.into_iter();
        let first = it.next()?;
        Some(it.fold(first, f))
    }

    /// The partials, each a list of `k` values, combined per position by [`Partials::fold`]
    /// with `f`; `k` zeros when there are none.
    pub(super) fn fold_each(self, k: usize, f: impl Fn(f64, f64) -> f64) -> Vec<f64>
    where
        T: AsRef<[f64]>,
    {
        let mut it = self.0.into_iter();
        let Some(first) = it.next() else {
            return vec![0.0; k];
        };
        let mut acc = first.as_ref().to_vec();
        for p in it {
            for (a, &b) in acc.iter_mut().zip(p.as_ref()) {
                *a = f(*a, b);
            }
        }
        acc
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_the_entries_once_in_order() {
        let ch = Chunks::new(10, 4);
        assert_eq!(ch.count(), 3);
        let p = ch.partials(|c, r| (c, r.start, r.end));
        assert_eq!(p.0, vec![(0, 0, 4), (1, 4, 8), (2, 8, 10)]);
        assert_eq!(Chunks::new(0, 4).count(), 0);
        assert_eq!(Chunks::new(5, 0).count(), 5);
    }

    #[test]
    fn partials_fold_in_chunk_order() {
        // Subtraction is not associative: the order shows.
        let p = Partials(vec![1.0, 2.0, 4.0]);
        assert_eq!(p.fold(|a, b| a - b), Some(-5.0));
        assert_eq!(Partials::<f64>(vec![]).fold(|a, b| a + b), None);
        let q = Partials(vec![vec![1.0, 10.0], vec![2.0, 20.0]]);
        assert_eq!(q.fold_each(2, |a, b| a - b), vec![-1.0, -10.0]);
        assert_eq!(
            Partials::<Vec<f64>>(vec![]).fold_each(2, |a, b| a + b),
            [0.0; 2]
        );
    }
}
