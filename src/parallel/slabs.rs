//! The periodic lattice cut into slabs along its last axis: bands of rows in 2D (`iy`),
//! slabs of planes in 3D (`iz`).
//!
//! Particles are numbered with the first axis fastest (`i = ix + n iy (+ n^2 iz)`), so a
//! slab is one contiguous run of particle indices, and so of the interleaved state and of
//! a C-order snapshot: a rank's part of a global array is one range.
//!
//! The `n` layers go to `ranks` ranks as evenly as any split can: the first `n % ranks`
//! ranks take `n / ranks + 1` layers, the others `n / ranks`, for any `ranks <= n`.

use std::ops::Range;

/// The split of `n` layers of `layer_len` particles each among `ranks` ranks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Slabs {
    /// Layers along the split axis (the lattice side).
    pub n: usize,
    /// Particles per layer: `n` in 2D, `n^2` in 3D.
    pub layer_len: usize,
    /// Number of ranks.
    pub ranks: usize,
}

impl Slabs {
    /// The split of a lattice of side `n` in `dim` dimensions among `ranks` ranks.
    pub fn of_lattice(n: usize, dim: usize, ranks: usize) -> Self {
        Slabs {
            n,
            layer_len: n.pow(dim as u32 - 1),
            ranks,
        }
    }

    /// The layers rank `r` owns.
    pub fn layers(&self, r: usize) -> Range<usize> {
        let (base, extra) = (self.n / self.ranks, self.n % self.ranks);
        let start = r * base + r.min(extra);
        start..start + base + usize::from(r < extra)
    }

    /// The particles rank `r` owns (global indices).
    pub fn particles(&self, r: usize) -> Range<usize> {
        let l = self.layers(r);
        l.start * self.layer_len..l.end * self.layer_len
    }

    /// Particles per rank, in rank order.
    pub fn counts(&self) -> Vec<usize> {
        (0..self.ranks).map(|r| self.particles(r).len()).collect()
    }

    /// The rank owning layer `layer`.
    pub fn owner(&self, layer: usize) -> usize {
        (0..self.ranks)
            .find(|&r| self.layers(r).contains(&layer))
            .expect("a layer of the lattice")
    }

    /// The fewest layers any rank owns.
    pub fn thinnest(&self) -> usize {
        self.n / self.ranks
    }

    /// The rank before `r` and the rank after it, periodically.
    pub fn neighbours(&self, r: usize) -> (usize, usize) {
        ((r + self.ranks - 1) % self.ranks, (r + 1) % self.ranks)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layers_cover_the_side_once_nearly_evenly() {
        for n in 1..40 {
            for ranks in 1..=n.min(9) {
                let s = Slabs::of_lattice(n, 2, ranks);
                let mut next = 0;
                for r in 0..ranks {
                    let l = s.layers(r);
                    assert_eq!(l.start, next, "n {n} ranks {ranks} rank {r}");
                    assert!(l.len() == n / ranks || l.len() == n / ranks + 1);
                    for layer in l.clone() {
                        assert_eq!(s.owner(layer), r);
                    }
                    next = l.end;
                }
                assert_eq!(next, n);
                assert_eq!(s.counts().iter().sum::<usize>(), n * n);
            }
        }
        let s = Slabs::of_lattice(10, 3, 3);
        assert_eq!((s.layers(0), s.layers(1), s.layers(2)), (0..4, 4..7, 7..10));
        assert_eq!(s.particles(1), 400..700);
        assert_eq!(s.neighbours(0), (2, 1));
        assert_eq!(s.thinnest(), 3);
    }
}
