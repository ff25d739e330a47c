//! The periodic lattice cut into one block per rank: slabs of layers along the last axis
//! (bands of rows `iy` in 2D, slabs of planes `iz` in 3D) while every rank can hold a
//! halo's worth of layers, and past that, in 3D, pencils: the last two axes (`iy`, `iz`)
//! cut in a grid of `rows x layers` parts, the first axis (`ix`) always whole.
//!
//! Particles are numbered with the first axis fastest (`i = ix + n iy (+ n^2 iz)`). A
//! rank's own particles are numbered the same way within its block (its *local* order:
//! `ix` fastest, then its rows, then its layers), so a slab is one contiguous run of the
//! global numbering and a pencil is a run of `n` particles per row it holds.
//!
//! Along each cut axis the `n` indices go to the parts as evenly as any split can: the
//! first `n % parts` parts take `n / parts + 1`, the others `n / parts`. Rank `r` is part
//! `r % rows` along `iy` and part `r / rows` along the last axis.

use std::ops::Range;

/// The cut of a lattice of side `n` in `dim` dimensions into `rows x layers` blocks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Blocks {
    /// The lattice side.
    pub n: usize,
    /// Space dimension, 2 or 3.
    pub dim: usize,
    /// Parts along the middle axis `iy` (3D only: 1 for slabs and in 2D).
    pub rows: usize,
    /// Parts along the last axis.
    pub layers: usize,
}

/// Indices `0..n` cut into `parts` nearly equal runs: run `k`.
pub fn split(n: usize, parts: usize, k: usize) -> Range<usize> {
    let (base, extra) = (n / parts, n % parts);
    let start = k * base + k.min(extra);
    start..start + base + usize::from(k < extra)
}

impl Blocks {
    /// Slabs: `ranks` parts along the last axis.
    pub fn slabs(n: usize, dim: usize, ranks: usize) -> Self {
        Blocks {
            n,
            dim,
            rows: 1,
            layers: ranks,
        }
    }

    /// The cut of a lattice of side `n` in `dim` dimensions over `ranks` ranks whose every
    /// block is at least `halo` thick along each cut axis (the halo comes from the nearest
    /// neighbour only): slabs when they are, else in 3D the pencil grid `rows x layers =
    /// ranks` nearest to square (fewest halo values), `rows <= layers`. `None` when no cut
    /// of `ranks` allows it.
    pub fn choose(n: usize, dim: usize, ranks: usize, halo: usize) -> Option<Self> {
        let fits = |parts: usize| parts >= 1 && parts <= n && n / parts >= halo.max(1);
        if fits(ranks) {
            return Some(Self::slabs(n, dim, ranks));
        }
        if dim < 3 {
            return None;
        }
        (2..=ranks)
            .filter(|&rows| ranks.is_multiple_of(rows) && rows <= ranks / rows)
            .filter(|&rows| fits(rows) && fits(ranks / rows))
            .map(|rows| Blocks {
                n,
                dim,
                rows,
                layers: ranks / rows,
            })
            .next_back()
    }

    /// The most ranks any cut allows at this `halo` ([`Blocks::choose`]): `(n / halo)` in
    /// 2D, `(n / halo)^2` in 3D.
    pub fn max_ranks(n: usize, dim: usize, halo: usize) -> usize {
        let per_axis = n / halo.max(1);
        if dim < 3 {
            per_axis
        } else {
            per_axis * per_axis
        }
    }

    /// Number of ranks.
    pub fn ranks(&self) -> usize {
        self.rows * self.layers
    }

    /// True for a grid of pencils (the middle axis cut too).
    pub fn is_pencils(&self) -> bool {
        self.rows > 1
    }

    /// The lattice's extent along the middle axis: `n` in 3D, 1 in 2D (no middle axis).
    pub fn middle(&self) -> usize {
        if self.dim == 3 {
            self.n
        } else {
            1
        }
    }

    /// Particles per row (the first axis, never cut).
    pub fn row_len(&self) -> usize {
        self.n
    }

    /// Rank `r`'s part along the middle axis and along the last.
    pub fn coords(&self, r: usize) -> (usize, usize) {
        (r % self.rows, r / self.rows)
    }

    /// The rank of parts `(row_part, layer_part)`.
    pub fn rank_at(&self, row_part: usize, layer_part: usize) -> usize {
        row_part + self.rows * layer_part
    }

    /// The middle-axis indices rank `r` owns (`0..1` in 2D).
    pub fn row_range(&self, r: usize) -> Range<usize> {
        split(self.middle(), self.rows, self.coords(r).0)
    }

    /// The last-axis indices (layers) rank `r` owns.
    pub fn layer_range(&self, r: usize) -> Range<usize> {
        split(self.n, self.layers, self.coords(r).1)
    }

    /// Particles rank `r` owns.
    pub fn len(&self, r: usize) -> usize {
        self.n * self.row_range(r).len() * self.layer_range(r).len()
    }

    /// True for a lattice of no particle (never for a validated scene).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Particles per rank, in rank order.
    pub fn counts(&self) -> Vec<usize> {
        (0..self.ranks()).map(|r| self.len(r)).collect()
    }

    /// The fewest indices any rank owns along a cut axis (the middle axis counts only when
    /// it is cut).
    pub fn thinnest(&self) -> usize {
        let last = self.n / self.layers;
        if self.rows > 1 {
            last.min(self.middle() / self.rows)
        } else {
            last
        }
    }

    /// The global particle index of rank `r`'s particle `local`.
    pub fn global(&self, r: usize, local: usize) -> usize {
        let (rows, layers) = (self.row_range(r), self.layer_range(r));
        let (a, rest) = (local % self.n, local / self.n);
        let (b, c) = (rest % rows.len(), rest / rows.len());
        a + self.n * ((rows.start + b) + self.middle() * (layers.start + c))
    }

    /// Rank `r`'s local index of global particle `global`, if it owns it.
    pub fn local(&self, r: usize, global: usize) -> Option<usize> {
        let (rows, layers) = (self.row_range(r), self.layer_range(r));
        let (a, rest) = (global % self.n, global / self.n);
        let (b, c) = (rest % self.middle(), rest / self.middle());
        (rows.contains(&b) && layers.contains(&c))
            .then(|| a + self.n * ((b - rows.start) + rows.len() * (c - layers.start)))
    }

    /// The owner of global particle `global`.
    pub fn owner(&self, global: usize) -> usize {
        let rest = global / self.n;
        let (b, c) = (rest % self.middle(), rest / self.middle());
        let part = |len: usize, parts: usize, k: usize| {
            (0..parts)
                .find(|&p| split(len, parts, p).contains(&k))
                .expect("an index of the lattice")
        };
        self.rank_at(
            part(self.middle(), self.rows, b),
            part(self.n, self.layers, c),
        )
    }

    /// Rank `r`'s particles as runs of global indices, in its local order (adjacent runs
    /// joined: one run for a slab).
    pub fn runs(&self, r: usize) -> Vec<Range<usize>> {
        let (rows, layers) = (self.row_range(r), self.layer_range(r));
        let mut out: Vec<Range<usize>> = Vec::new();
        for c in layers {
            for b in rows.clone() {
                let start = self.n * (b + self.middle() * c);
                match out.last_mut() {
                    Some(last) if last.end == start => last.end = start + self.n,
                    _ => out.push(start..start + self.n),
                }
            }
        }
        out
    }

    /// The global row (`iy + n iz` in 3D, `iy` in 2D) of each row rank `r` owns, in its
    /// local order.
    pub fn row_ids(&self, r: usize) -> Vec<usize> {
        let (rows, layers) = (self.row_range(r), self.layer_range(r));
        layers
            .flat_map(|c| rows.clone().map(move |b| (b, c)))
            .map(|(b, c)| b + self.middle() * c)
            .collect()
    }

    /// The neighbours of rank `r` along the middle axis (before, after), periodically.
    pub fn row_neighbours(&self, r: usize) -> (usize, usize) {
        let (b, c) = self.coords(r);
        let p = self.rows;
        (
            self.rank_at((b + p - 1) % p, c),
            self.rank_at((b + 1) % p, c),
        )
    }

    /// The neighbours of rank `r` along the last axis (before, after), periodically.
    pub fn layer_neighbours(&self, r: usize) -> (usize, usize) {
        let (b, c) = self.coords(r);
        let p = self.layers;
        (
            self.rank_at(b, (c + p - 1) % p),
            self.rank_at(b, (c + 1) % p),
        )
    }

    /// Every rank's per-particle values (`width` each, in its local order), concatenated
    /// in rank order, put in global order.
    pub fn to_global(&self, all: &[f64], width: usize) -> Vec<f64> {
        let mut out = vec![0.0; all.len()];
        let mut at = 0;
        for r in 0..self.ranks() {
            for run in self.runs(r) {
                let len = width * run.len();
                out[width * run.start..width * run.end].copy_from_slice(&all[at..at + len]);
                at += len;
            }
        }
        out
    }

    /// Rank `r`'s part of the per-particle values `global` (`width` each, global order),
    /// in its local order.
    pub fn part_of(&self, r: usize, global: &[f64], width: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(width * self.len(r));
        for run in self.runs(r) {
            out.extend_from_slice(&global[width * run.start..width * run.end]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slabs_cover_the_side_once_nearly_evenly() {
        for n in 1..40 {
            for ranks in 1..=n.min(9) {
                let s = Blocks::slabs(n, 2, ranks);
                let mut next = 0;
                for r in 0..ranks {
                    let l = s.layer_range(r);
                    assert_eq!(l.start, next, "n {n} ranks {ranks} rank {r}");
                    assert!(l.len() == n / ranks || l.len() == n / ranks + 1);
                    assert_eq!(s.runs(r), vec![n * l.start..n * l.end]);
                    next = l.end;
                }
                assert_eq!(next, n);
                assert_eq!(s.counts().iter().sum::<usize>(), n * n);
            }
        }
        let s = Blocks::slabs(10, 3, 3);
        assert_eq!(
            (s.layer_range(0), s.layer_range(1), s.layer_range(2)),
            (0..4, 4..7, 7..10)
        );
        assert_eq!(s.runs(1), vec![400..700]);
        assert_eq!(s.layer_neighbours(0), (2, 1));
        assert_eq!(s.thinnest(), 3);
    }

    #[test]
    fn every_particle_has_one_owner_and_local_and_global_invert() {
        for (n, rows, layers) in [(7, 2, 2), (6, 3, 2), (5, 1, 3), (9, 2, 3), (4, 4, 1)] {
            let b = Blocks {
                n,
                dim: 3,
                rows,
                layers,
            };
            let mut seen = vec![0; n * n * n];
            for r in 0..b.ranks() {
                for l in 0..b.len(r) {
                    let g = b.global(r, l);
                    seen[g] += 1;
                    assert_eq!(b.local(r, g), Some(l));
                    assert_eq!(b.owner(g), r);
                }
                let runs: usize = b.runs(r).iter().map(|x| x.len()).sum();
                assert_eq!(runs, b.len(r));
                assert_eq!(b.row_ids(r).len() * n, b.len(r));
            }
            assert!(seen.iter().all(|&s| s == 1), "{n} {rows}x{layers}");
            let y: Vec<f64> = (0..2 * n * n * n).map(|k| k as f64).collect();
            let all: Vec<f64> = (0..b.ranks()).flat_map(|r| b.part_of(r, &y, 2)).collect();
            assert_eq!(b.to_global(&all, 2), y);
        }
    }

    #[test]
    fn pencils_only_past_what_slabs_allow() {
        // Side 8, halo 2: slabs up to 4 ranks; then 2 x 3, 2 x 4, 4 x 4 grids.
        assert_eq!(Blocks::choose(8, 3, 4, 2), Some(Blocks::slabs(8, 3, 4)));
        let b = Blocks::choose(8, 3, 6, 2).unwrap();
        assert_eq!((b.rows, b.layers), (2, 3));
        let b = Blocks::choose(8, 3, 16, 2).unwrap();
        assert_eq!((b.rows, b.layers), (4, 4));
        assert_eq!(Blocks::choose(8, 3, 5, 2), None);
        assert_eq!(Blocks::choose(8, 3, 32, 2), None);
        assert_eq!(Blocks::choose(8, 2, 6, 2), None);
        assert_eq!(Blocks::max_ranks(8, 3, 2), 16);
        let b = Blocks::choose(7, 3, 4, 2).unwrap();
        assert_eq!((b.rows, b.layers, b.thinnest()), (2, 2, 3));
        assert_eq!(b.row_neighbours(0), (1, 1));
        assert_eq!(b.layer_neighbours(1), (3, 3));
        // Rank 1: rows 4..7 of layers 0..4, the rows of a layer one run.
        assert_eq!(b.runs(1), vec![28..49, 77..98, 126..147, 175..196]);
    }
}
