//! [`SlabCirculant`]: the distributed transform of the parent module with the symbol's
//! inverse, solving `P z = r` for a rank's own particles.

use super::{in_rank_order, Layout, SlabSolver, Wire};
use crate::newton::circulant::{inverse_of, invert_all, Precision};
use crate::parallel::blocks::Blocks;
use crate::parallel::comm::World;
use crate::physics::lattice::Offset;
use nalgebra::Matrix2;
use rayon::prelude::*;
use rustfft::num_complex::Complex64 as C;

/// `P^-1` for `P = I - gamma J_avg` on an `n^D` periodic lattice distributed in slabs over
/// the ranks of a [`World`]: each rank solves for its own particles
/// ([`SlabCirculant::blocks`]).
pub struct SlabCirculant<'w> {
    world: &'w World,
    lay: Layout,
    /// Lattice particles `n^D`.
    global: usize,
    /// `(I - gamma S(0))^-1`, for the exact means of single-precision solves.
    inverse0: Matrix2<C>,
    /// `S(0) = sum of the blocks`.
    symbol0: Matrix2<C>,
    /// The double-precision transforms (the symbol's, and the solves' in double).
    double: SlabSolver<f64>,
    single: Option<SlabSolver<f32>>,
    /// `S(k)` per wavevector held, in the transposed layout.
    symbol: Vec<Matrix2<C>>,
    /// The index of `-k` for each wavevector held.
    partner: Vec<usize>,
    gamma: f64,
    /// Wavevectors (over every rank) where `I - gamma S(k)` was too close to singular and
    /// the identity was used instead.
    pub singular_modes: usize,
}

impl<'w> SlabCirculant<'w> {
    /// Plans the distributed FFTs of a lattice cut into `blocks` over `world`'s ranks
    /// (every rank calls this at once), the solves in `precision`.
    pub fn new(world: &'w World, blocks: &Blocks, precision: Precision) -> Self {
        assert_eq!(blocks.ranks(), world.size(), "one block per rank");
        let lay = Layout::new(blocks, world.rank());
        let single = precision == Precision::Single;
        let (n, e0, e1) = (lay.n, lay.e0, lay.e1);
        let mut partner = vec![0; lay.t_len()];
        let (acols, bcols) = (&lay.acols[lay.ib], &lay.bcols[lay.ic]);
        for (bpos, &b) in bcols.iter().enumerate() {
            let bm = lay.bpos[(e1 - b) % e1];
            for (apos, &a) in acols.iter().enumerate() {
                let am = lay.apos[(e0 - a) % e0];
                for c in 0..n {
                    partner[lay.at(bpos, apos, c)] = lay.at(bm, am, (n - c) % n);
                }
            }
        }
        SlabCirculant {
            world,
            global: n.pow(blocks.dim as u32),
            inverse0: Matrix2::identity(),
            symbol0: Matrix2::zeros(),
            double: SlabSolver::new(lay.clone(), !single),
            single: single.then(|| SlabSolver::new(lay.clone(), true)),
            symbol: vec![Matrix2::zeros(); lay.t_len()],
            partner,
            lay,
            gamma: f64::NAN,
            singular_modes: 0,
        }
    }

    /// The cut of the lattice: rank `r`'s particles, in its local order, are the `2
    /// N_local` unknowns that come first in the vectors it solves for.
    pub fn blocks(&self) -> &Blocks {
        &self.lay.blocks
    }

    /// Every rank's partial block sums (per slot, e.g. [`Model::block_sums`] over its own
    /// particles), added in rank order: the same on every rank.
    ///
    /// [`Model::block_sums`]: crate::physics::model::Model::block_sums
    pub fn combine_sums(&self, local: &[[f64; 4]]) -> Vec<[f64; 4]> {
        let flat: Vec<f64> = local.iter().flatten().copied().collect();
        let all = self.world.all_gather(&flat);
        let mut out = local.to_vec();
        if let Some(first) = all.chunks_exact(flat.len().max(1)).next() {
            for (o, b) in out.iter_mut().zip(first.chunks_exact(4)) {
                o.copy_from_slice(b);
            }
        }
        for rank in all.chunks_exact(flat.len().max(1)).skip(1) {
            for (o, b) in out.iter_mut().zip(rank.chunks_exact(4)) {
                for q in 0..4 {
                    o[q] += b[q];
                }
            }
        }
        out
    }

    /// Sets the symbol from averaged blocks `blocks[s]` at lattice offsets `offsets[s]`
    /// (the same on every rank): `S(k) = sum_s B_s e^{+i k.o_s}`, the unnormalised inverse
    /// distributed FFT of the blocks placed on the lattice.
    pub fn set_blocks(&mut self, offsets: &[Offset], blocks: &[[f64; 4]]) {
        let n = self.lay.n as i64;
        let (cut, rank) = (self.lay.blocks, self.lay.rank);
        let d = &mut self.double;
        let mut s0 = [0.0; 4];
        for q in 0..4 {
            d.z.par_iter_mut().for_each(|c| *c = C::default());
            for (o, b) in offsets.iter().zip(blocks) {
                let w = |k: i64| k.rem_euclid(n) as usize;
                let nn = self.lay.n;
                let idx = w(o[0]) + nn * (w(o[1]) + nn * w(o[2]));
                if let Some(local) = cut.local(rank, idx) {
                    d.z[local].re += b[q];
                }
                s0[q] += b[q];
            }
            let (mut z, mut t) = (std::mem::take(&mut d.z), std::mem::take(&mut d.t));
            d.fft.columns_of(self.world, &mut z, &mut t, false);
            self.symbol
                .par_iter_mut()
                .zip(t.par_iter())
                .for_each(|(s, v)| s[q] = *v);
            d.z = z;
            d.t = t;
        }
        self.symbol0 = Matrix2::new(
            C::new(s0[0], 0.0),
            C::new(s0[2], 0.0),
            C::new(s0[1], 0.0),
            C::new(s0[3], 0.0),
        );
        self.gamma = f64::NAN;
    }

    /// Forms `(I - gamma S(k))^-1` for every wavevector this rank holds, in double
    /// precision (stored rounded to single precision for single-precision solves); counts
    /// the singular ones over every rank.
    pub fn set_gamma(&mut self, gamma: f64) {
        self.gamma = gamma;
        self.inverse0 = inverse_of(&self.symbol0, gamma).unwrap_or_else(Matrix2::identity);
        let single = self.single.as_mut().map(|s| &mut s.inverse[..]);
        let local = invert_all(&self.symbol, &mut self.double.inverse, single, gamma);
        self.singular_modes = self.world.all_sum(local as f64) as usize;
    }

    /// The `gamma` of the current inverse (NaN before the first
    /// [`SlabCirculant::set_gamma`]).
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// `out = P^-1 r` for this rank's first `2 N_local` unknowns (its particles'
    /// `(x, U)`); the rest are copied. Every rank calls it at once.
    pub fn solve(&mut self, r: &[f64], out: &mut [f64]) {
        let (world, partner, global) = (self.world, &self.partner, self.global);
        let Some(single) = self.single.as_mut() else {
            self.double.solve(world, partner, global, r, out, None);
            return;
        };
        let len = self.lay.z_len();
        let local = r[..2 * len]
            .chunks_exact(2)
            .fold([0.0; 2], |[a, b], v| [a + v[0], b + v[1]]);
        let sums = in_rank_order(world, local);
        let (rx, ru) = (sums[0] / global as f64, sums[1] / global as f64);
        let m0 = &self.inverse0;
        let mean = [
            m0.m11.re * rx + m0.m12.re * ru,
            m0.m21.re * rx + m0.m22.re * ru,
        ];
        single.solve(world, partner, global, r, out, Some(mean));
    }

    /// `f64` values this rank sends per solve (both transposes, its own part excluded).
    pub fn transpose_volume(&self) -> usize {
        let words = if self.single.is_some() {
            f32::WORDS
        } else {
            f64::WORDS
        };
        sent_per_solve(&self.lay, words)
    }
}

/// `f64` values each rank sends per solve of the distributed preconditioner on a lattice
/// cut into `blocks`, in `precision` (both transposes of both transforms, a rank's part for
/// itself excluded), in rank order: for a bench to print.
pub fn transpose_volume(blocks: &Blocks, precision: Precision) -> Vec<usize> {
    let words = match precision {
        Precision::Double => f64::WORDS,
        Precision::Single => f32::WORDS,
    };
    (0..blocks.ranks())
        .map(|r| sent_per_solve(&Layout::new(blocks, r), words))
        .collect()
}

/// Values rank `lay.rank` sends per solve, `words` per complex value: each transpose out
/// and back, within its groups.
fn sent_per_solve(lay: &Layout, words: usize) -> usize {
    let (ib, ic) = (lay.ib, lay.ic);
    let (pb, pc) = (lay.rows.len(), lay.layers.len());
    let first: usize = (0..pb)
        .filter(|&q| q != ib)
        .map(|q| lay.first_block(ib, q) + lay.first_block(q, ib))
        .sum();
    let second: usize = (0..pc)
        .filter(|&q| q != ic)
        .map(|q| lay.second_block(ic, q) + lay.second_block(q, ic))
        .sum();
    (first + second) * words
}
