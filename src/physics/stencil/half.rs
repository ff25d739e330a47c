//! The 2D stencil's sums with each pair of particles in different rows computed once.
//!
//! Swapping a pair negates its flux and its heat flux exactly (each is a sum of products
//! of one difference of the pair's values, which changes sign, and of symmetric sums,
//! which do not, and IEEE rounding is symmetric about zero), and its energy term is then
//! the negated kept value of [`pair_kept`]. So the particle of the lower row computes the
//! pairs ahead of it (`dy > 0`) and keeps them, and the particle of the upper row subtracts
//! them in its own place in its summation order: the bits of computing them. Pairs along
//! a row are computed by both particles.

use super::{pair_parts, pair_term, Cells, Context, Stencil, BLOCK};
use crate::physics::lattice::Offset;
use std::cmp::Ordering;

/// How the 2D sums find a neighbour offset's pair term: each pair of rows apart is
/// computed once, by the particle of the lower row, which keeps it for the other.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Half {
    /// Along the row (`dy = 0`): computed by both particles.
    Along,
    /// Ahead (`dy > 0`): computed, and kept as the row's pair `f`.
    Ahead { f: usize },
    /// Behind (`dy = -back < 0`): row `p - back`'s kept pair `f` of the particle `dx` along,
    /// negated.
    Behind { f: usize, back: usize, dx: isize },
}

/// The per-offset [`Half`] of the 2D sums and the number of offsets ahead, or nothing (in
/// 3D, or if an offset behind had no mirror of the same weight ahead: the stencil then
/// sums by layers, as in 3D, its one layer the whole 2D grid).
pub(super) fn halves(offsets: &[Offset], k: &[f64], three: bool) -> (Vec<Half>, usize) {
    if three {
        return (Vec::new(), 0);
    }
    let mut kept = vec![0; offsets.len()];
    let mut ahead = 0;
    for (m, o) in offsets.iter().enumerate() {
        if o[1] > 0 {
            kept[m] = ahead;
            ahead += 1;
        }
    }
    let mut half = Vec::with_capacity(offsets.len());
    for (m, o) in offsets.iter().enumerate() {
        half.push(match o[1].cmp(&0) {
            Ordering::Equal => Half::Along,
            Ordering::Greater => Half::Ahead { f: kept[m] },
            Ordering::Less => match offsets.iter().position(|q| *q == -*o) {
                Some(q) if k[q].to_bits() == k[m].to_bits() => Half::Behind {
                    f: kept[q],
                    back: o[1].unsigned_abs() as usize,
                    dx: o[0] as isize,
                },
                _ => return (Vec::new(), 0),
            },
        });
    }
    (half, ahead)
}

/// A row of a band's ring of points: the ring, where the row's first particle's fields
/// start, and its neighbours' distances.
pub(super) struct Ring<'a> {
    pub(super) grid: &'a [f64],
    pub(super) own: usize,
    pub(super) deltas: &'a [isize],
}

/// Padded row `p`'s sums into `out` (2D), each pair of rows apart computed once: its pair
/// terms ahead are kept in its slot of `kept` (the band's `r + 1` rows of them, see
/// [`Stencil::kept`]), those behind read from rows `p - r .. p - 1`'s, negated, and those
/// along the row computed ([`Half`]); every particle adds its terms in the graph's order,
/// so the sums are [`sum_row`](super::sum_row)'s to the bit. With no `out` only the
/// terms ahead are made and kept (a band's first rows, whose sums the band above makes).
pub(super) fn half_row<const ST: bool, const SR: bool>(
    arch: pulp::Arch,
    cx: &Context,
    st: &Stencil,
    row: Ring,
    kept: &mut [f64],
    p: usize,
    out: Option<&mut [f64]>,
) {
    let (n, r, w) = (st.n, st.reach, st.width);
    let slots = r + 1;
    let size = 2 * st.ahead * w;
    let own = p % slots;
    let (before, rest) = kept.split_at_mut(own * size);
    let (mine, after) = rest.split_at_mut(size);
    arch.dispatch(HalfRow::<ST, SR> {
        row,
        half: &st.half,
        k: cx.graph.k(),
        inv_mass: 1.0 / cx.fluid.n_mol(),
        n,
        r,
        w,
        p,
        before,
        after,
        mine: &mut *mine,
        out,
    });
    // Ghost columns: the kept terms of the row's far ends, periodically.
    for s in (0..2 * st.ahead).map(|v| v * w) {
        mine.copy_within(s + n..s + n + r, s);
        mine.copy_within(s + r..s + 2 * r, s + r + n);
    }
}

/// [`half_row`]'s sums, [`BLOCK`] particles at a time. A [`pulp::WithSimd`], like
/// `MuHatRow` of [`super::points`].
struct HalfRow<'a, const ST: bool, const SR: bool> {
    row: Ring<'a>,
    half: &'a [Half],
    k: &'a [f64],
    inv_mass: f64,
    n: usize,
    r: usize,
    w: usize,
    p: usize,
    /// The kept rows' slots before and after row `p`'s, and its own.
    before: &'a [f64],
    after: &'a [f64],
    mine: &'a mut [f64],
    out: Option<&'a mut [f64]>,
}

impl<const ST: bool, const SR: bool> pulp::WithSimd for HalfRow<'_, ST, SR> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.sums();
    }
}

impl<const ST: bool, const SR: bool> HalfRow<'_, ST, SR> {
    /// The slot of kept terms of the row `back` rows behind.
    #[inline(always)]
    fn behind(&self, back: usize) -> &[f64] {
        let slots = self.r + 1;
        let size = self.mine.len();
        let (own, theirs) = (self.p % slots, (self.p + slots - back) % slots);
        if theirs < own {
            &self.before[theirs * size..(theirs + 1) * size]
        } else {
            &self.after[(theirs - own - 1) * size..(theirs - own) * size]
        }
    }

    #[inline(always)]
    fn sums(mut self) {
        let (n, r, w) = (self.n, self.r, self.w);
        let (grid, k) = (self.row.grid, self.k);
        let sums = self.out.is_some();
        let mut x0 = 0;
        while x0 < n {
            let len = BLOCK.min(n - x0);
            let mut sj = [0.0f64; BLOCK];
            let mut se = [0.0f64; BLOCK];
            let own = self.row.own + x0;
            let i = Cells::at(grid, own, w, len);
            let far = |d: isize| (own as isize + d) as usize;
            let (sj, se) = (&mut sj[..len], &mut se[..len]);
            for ((&d, &kk), &half) in self.row.deltas.iter().zip(k).zip(self.half) {
                match half {
                    Half::Along if sums => {
                        let j = Cells::at(grid, far(d), w, len);
                        for l in 0..len {
                            let (flux, heat) = pair_term::<ST, SR>(&i, &j, l, kk);
                            sj[l] += flux;
                            se[l] += heat;
                        }
                    }
                    Half::Ahead { f } => {
                        let j = Cells::at(grid, far(d), w, len);
                        let (fl, kp) = self.mine[2 * f * w..2 * (f + 1) * w].split_at_mut(w);
                        let (fl, kp) = (&mut fl[r + x0..][..len], &mut kp[r + x0..][..len]);
                        for l in 0..len {
                            let (flux, heat, swapped) = pair_kept::<ST, SR>(&i, &j, l, kk);
                            sj[l] += flux;
                            se[l] += heat;
                            fl[l] = flux;
                            kp[l] = swapped;
                        }
                    }
                    Half::Behind { f, back, dx } if sums => {
                        let src = self.behind(back);
                        let at = (r + x0).wrapping_add_signed(dx);
                        let fl = &src[2 * f * w + at..][..len];
                        let kp = &src[(2 * f + 1) * w + at..][..len];
                        for l in 0..len {
                            sj[l] -= fl[l];
                            se[l] -= kp[l];
                        }
                    }
                    _ => {}
                }
            }
            if let Some(out) = self.out.as_deref_mut() {
                let pairs = out[2 * x0..2 * (x0 + len)].chunks_exact_mut(2);
                for ((o, j), e) in pairs.zip(&*sj).zip(&*se) {
                    o[0] = j * self.inv_mass;
                    o[1] = *e;
                }
            }
            x0 += len;
        }
    }
}

/// `(J, dU, K)` of lane `l`'s pair `(i, j)`: its [`pair_term`], and `K` such that the
/// swapped pair `(j, i)`'s term is `(-J, -K)` to the bit ([`pair_parts`]).
#[inline(always)]
fn pair_kept<const ST: bool, const SR: bool>(
    i: &Cells,
    j: &Cells,
    l: usize,
    kk: f64,
) -> (f64, f64, f64) {
    let (flux, heat, half_sig, half_dmh) = pair_parts::<ST, SR>(i, j, l, kk);
    let (carried, swapped) = if ST {
        (half_sig - half_dmh, half_sig + half_dmh)
    } else {
        (half_sig, half_sig)
    };
    (flux, heat + carried * flux, heat + swapped * flux)
}

#[cfg(test)]
mod tests {
    use super::{halves, Half};
    use crate::physics::kernel::Lucy;
    use crate::physics::lattice::{Graph, Lattice};

    /// The halves of a 2D lattice's offsets at overlap `s`, with the offsets.
    fn of(s: f64) -> (Vec<Half>, usize, Vec<crate::physics::lattice::Offset>) {
        let l = Lattice {
            dim: 2,
            n: 32,
            side: 180.0,
        };
        let g = Graph::new(&l, &Lucy::new(2, s * l.spacing()));
        let offsets = g.weights().offsets().to_vec();
        let (half, ahead) = halves(&offsets, g.k(), false);
        (half, ahead, offsets)
    }

    #[test]
    fn every_offset_behind_reads_its_mirror_ahead() {
        for (s, per, along) in [(2.5, 20, 4), (3.4, 36, 6)] {
            let (half, ahead, offsets) = of(s);
            assert_eq!(half.len(), per);
            assert_eq!(ahead, (per - along) / 2);
            let count = |f: fn(&Half) -> bool| half.iter().filter(|h| f(h)).count();
            assert_eq!(count(|h| matches!(h, Half::Along)), along);
            assert_eq!(count(|h| matches!(h, Half::Ahead { .. })), ahead);
            for (m, h) in half.iter().enumerate() {
                let o = offsets[m];
                if let Half::Behind { f, back, dx } = *h {
                    let q = half.iter().position(|h| *h == Half::Ahead { f }).unwrap();
                    assert_eq!(offsets[q], -o, "offset {m}'s kept pair");
                    assert_eq!((back as i64, dx as i64), (-o[1], o[0]));
                } else {
                    assert!(o[1] >= 0);
                }
            }
        }
    }

    #[test]
    fn three_d_and_unmatched_weights_keep_no_terms() {
        let (_, _, offsets) = of(2.5);
        let k = vec![1.0; offsets.len()];
        assert!(halves(&offsets, &k, true).0.is_empty());
        let mut uneven = k.clone();
        uneven[0] = 2.0;
        assert_eq!(halves(&offsets, &uneven, false), (Vec::new(), 0));
        assert!(!halves(&offsets, &k, false).0.is_empty());
    }
}
