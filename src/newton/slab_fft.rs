//! The block-circulant preconditioner of [`super::circulant`] on a lattice distributed in
//! slabs: each rank holds its layers along the last axis (rows `iy` in 2D, planes `iz`
//! in 3D, as [`Slabs`] cuts them) and solves `P z = r` for its own particles.
//!
//! A transform runs the 1D FFTs along the axes a rank holds whole (those within its
//! layers), then an all-to-all transpose ([`World::all_to_all`]) after which each rank
//! holds whole lines along the last axis for its share of *columns* (the index along the
//! axis before the last: `ix` in 2D, `iy` in 3D), and runs their FFTs. The columns are
//! shared out in pairs `{c, n - c}`, so that every wavevector `k` a rank holds has its
//! partner `-k` on the same rank: the two real fields `(x, U)` travel as one complex field
//! and are separated at `k` and `-k` as in the serial solve, with no further exchange.
//! The per-wavevector 2x2 inverse symbols are held in that transposed layout; the
//! inverse transform runs the same steps backwards.
//!
//! The symbol comes from the same lattice-averaged blocks as the serial one (every rank
//! passes them: [`SlabCirculant::combine_sums`] adds the ranks' partial sums in rank
//! order), placed on the lattice and transformed by the distributed transform. In single
//! precision the lattice means of the result (the conserved mode) are made exact from the
//! means of `r` summed over every rank, as in the serial solve. A single-precision complex
//! value travels as one `f64` word (its two `f32` bit patterns), so the transposes move
//! half the volume of double precision's.

use super::circulant::{inverse_of, invert, Precision, Real};
use crate::parallel::comm::World;
use crate::parallel::slabs::Slabs;
use crate::physics::lattice::Offset;
use nalgebra::Matrix2;
use rayon::prelude::*;
use rustfft::num_complex::{Complex, Complex32, Complex64 as C};
use rustfft::{Fft, FftPlanner};
use std::ops::Range;
use std::sync::Arc;

/// Entries per parallel chunk of the element-wise passes.
const ELEMS: usize = 4096;

/// A real type the transforms run in, and how its complex values travel in `f64` words.
pub trait Wire: Real {
    /// `f64` words per complex value.
    const WORDS: usize;
    /// `c` into `out` (`WORDS` words).
    fn put(c: Complex<Self>, out: &mut [f64]);
    /// The complex value in `w` (`WORDS` words).
    fn get(w: &[f64]) -> Complex<Self>;
}

impl Wire for f64 {
    const WORDS: usize = 2;
    fn put(c: Complex<Self>, out: &mut [f64]) {
        out[0] = c.re;
        out[1] = c.im;
    }
    fn get(w: &[f64]) -> Complex<Self> {
        Complex::new(w[0], w[1])
    }
}

impl Wire for f32 {
    const WORDS: usize = 1;
    fn put(c: Complex<Self>, out: &mut [f64]) {
        let bits = u64::from(c.re.to_bits()) | (u64::from(c.im.to_bits()) << 32);
        out[0] = f64::from_bits(bits);
    }
    fn get(w: &[f64]) -> Complex<Self> {
        let bits = w[0].to_bits();
        Complex::new(
            f32::from_bits(bits as u32),
            f32::from_bits((bits >> 32) as u32),
        )
    }
}

/// Who holds what: every rank's layers (the slab layout) and columns (the transposed
/// layout), for a lattice of side `n` in `dim` dimensions.
#[derive(Clone, Debug)]
struct Layout {
    n: usize,
    /// Entries per layer: `n^(dim-1)`.
    plane: usize,
    /// Entries per column within a layer: 1 in 2D, `n` in 3D (the `ix` of a column `iy`).
    inner: usize,
    rank: usize,
    layers: Vec<Range<usize>>,
    /// Each rank's columns, ascending.
    columns: Vec<Vec<usize>>,
    /// The position of each column among its owner's.
    position: Vec<usize>,
}

impl Layout {
    fn new(n: usize, dim: usize, ranks: usize, rank: usize) -> Self {
        let slabs = Slabs::of_lattice(n, dim, ranks);
        let layers = (0..ranks).map(|r| slabs.layers(r)).collect();
        // Pairs {p, n - p} for p = 0..=n/2, each to the rank whose share of the n columns
        // holds the pair's middle.
        let mut columns = vec![Vec::new(); ranks];
        let mut before = 0;
        for p in 0..=n / 2 {
            let pair: &[usize] = if p == 0 || 2 * p == n {
                &[p]
            } else {
                &[p, n - p]
            };
            let owner = ((2 * before + pair.len()) * ranks / (2 * n)).min(ranks - 1);
            columns[owner].extend_from_slice(pair);
            before += pair.len();
        }
        let mut position = vec![0; n];
        for cols in columns.iter_mut() {
            cols.sort_unstable();
            for (k, &c) in cols.iter().enumerate() {
                position[c] = k;
            }
        }
        Layout {
            n,
            plane: n.pow(dim as u32 - 1),
            inner: n.pow(dim as u32 - 2),
            rank,
            layers,
            columns,
            position,
        }
    }

    /// Entries of rank `r`'s slab.
    fn slab_len(&self, r: usize) -> usize {
        self.layers[r].len() * self.plane
    }

    /// Entries of rank `r`'s transposed layout.
    fn transposed_len(&self, r: usize) -> usize {
        self.columns[r].len() * self.inner * self.n
    }

    /// Complex values rank `from`'s slab sends to rank `to`'s transposed layout.
    fn block(&self, from: usize, to: usize) -> usize {
        self.layers[from].len() * self.columns[to].len() * self.inner
    }

    /// The index in the transposed layout of (local column position, entry within the
    /// column, layer).
    fn at(&self, cpos: usize, a: usize, layer: usize) -> usize {
        (cpos * self.inner + a) * self.n + layer
    }
}

/// The distributed FFT of one precision: plans, scratch, and the transposes' buffers.
struct SlabFft<T: Wire> {
    lay: Layout,
    fwd: Arc<dyn Fft<T>>,
    inv: Arc<dyn Fft<T>>,
    scratch: usize,
    /// The strided in-plane axis of 3D, gathered into lines.
    lines: Vec<Complex<T>>,
    send: Vec<f64>,
    recv: Vec<f64>,
}

impl<T: Wire> SlabFft<T> {
    fn new(lay: Layout) -> Self {
        let mut planner = FftPlanner::new();
        let fwd = planner.plan_fft_forward(lay.n);
        let inv = planner.plan_fft_inverse(lay.n);
        let scratch = fwd
            .get_inplace_scratch_len()
            .max(inv.get_inplace_scratch_len());
        let zero = Complex::new(T::of(0.0), T::of(0.0));
        let r = lay.rank;
        let words = |k: usize| k * T::WORDS;
        let ranks = lay.layers.len();
        let most = (0..ranks)
            .map(|q| lay.block(r, q).max(lay.block(q, r)))
            .sum::<usize>();
        SlabFft {
            lines: vec![zero; if lay.inner > 1 { lay.slab_len(r) } else { 0 }],
            send: vec![0.0; words(most)],
            recv: vec![0.0; words(most)],
            lay,
            fwd,
            inv,
            scratch,
        }
    }

    /// FFTs of the contiguous lines of `n` in `data`, in parallel.
    fn lines_fft(&self, data: &mut [Complex<T>], forward: bool) {
        let fft = if forward { &self.fwd } else { &self.inv };
        let n = self.lay.n;
        let zero = Complex::new(T::of(0.0), T::of(0.0));
        let per = (ELEMS / n).max(1) * n;
        data.par_chunks_mut(per).for_each_init(
            || vec![zero; self.scratch],
            |s, c| fft.process_with_scratch(c, s),
        );
    }

    /// The in-plane FFTs of this rank's slab `z`: along axis 0, and in 3D along axis 1.
    fn in_plane(&mut self, z: &mut [Complex<T>], forward: bool) {
        self.lines_fft(z, forward);
        if self.lay.inner == 1 {
            return;
        }
        let (n, plane) = (self.lay.n, self.lay.plane);
        let mut lines = std::mem::take(&mut self.lines);
        // Line (layer, ix) holds entries ix + n m of the layer, m = 0..n.
        lines
            .par_chunks_mut(plane)
            .zip(z.par_chunks(plane))
            .for_each(|(out, layer)| {
                for (ix, line) in out.chunks_exact_mut(n).enumerate() {
                    for (m, o) in line.iter_mut().enumerate() {
                        *o = layer[ix + n * m];
                    }
                }
            });
        self.lines_fft(&mut lines, forward);
        z.par_chunks_mut(plane)
            .zip(lines.par_chunks(plane))
            .for_each(|(layer, lines)| {
                for (ix, line) in lines.chunks_exact(n).enumerate() {
                    for (m, v) in line.iter().enumerate() {
                        layer[ix + n * m] = *v;
                    }
                }
            });
        self.lines = lines;
    }

    /// The transform of slab `z` into the transposed layout `t` (`forward`: `e^{-i}`,
    /// else the unnormalised inverse); `z` is overwritten.
    fn columns_of(
        &mut self,
        world: &World,
        z: &mut [Complex<T>],
        t: &mut [Complex<T>],
        forward: bool,
    ) {
        self.in_plane(z, forward);
        let lay = &self.lay;
        let (r, ranks, w) = (lay.rank, lay.layers.len(), T::WORDS);
        let mut at = 0;
        for q in 0..ranks {
            for l in 0..lay.layers[r].len() {
                for &c in &lay.columns[q] {
                    let base = l * lay.plane + lay.inner * c;
                    for a in 0..lay.inner {
                        T::put(z[base + a], &mut self.send[at..at + w]);
                        at += w;
                    }
                }
            }
        }
        let sc: Vec<usize> = (0..ranks).map(|q| lay.block(r, q) * w).collect();
        let rc: Vec<usize> = (0..ranks).map(|q| lay.block(q, r) * w).collect();
        world.all_to_all(&self.send, &sc, &mut self.recv, &rc);
        let mut at = 0;
        for q in 0..ranks {
            let first = lay.layers[q].start;
            for l in 0..lay.layers[q].len() {
                for cpos in 0..lay.columns[r].len() {
                    for a in 0..lay.inner {
                        t[lay.at(cpos, a, first + l)] = T::get(&self.recv[at..at + w]);
                        at += w;
                    }
                }
            }
        }
        self.lines_fft(t, forward);
    }

    /// The transform of the transposed layout `t` back into slab `z`, as
    /// [`SlabFft::columns_of`] backwards; `t` is overwritten.
    fn slabs_of(
        &mut self,
        world: &World,
        t: &mut [Complex<T>],
        z: &mut [Complex<T>],
        forward: bool,
    ) {
        self.lines_fft(t, forward);
        let lay = &self.lay;
        let (r, ranks, w) = (lay.rank, lay.layers.len(), T::WORDS);
        let mut at = 0;
        for q in 0..ranks {
            for layer in lay.layers[q].clone() {
                for cpos in 0..lay.columns[r].len() {
                    for a in 0..lay.inner {
                        T::put(t[lay.at(cpos, a, layer)], &mut self.send[at..at + w]);
                        at += w;
                    }
                }
            }
        }
        let sc: Vec<usize> = (0..ranks).map(|q| lay.block(q, r) * w).collect();
        let rc: Vec<usize> = (0..ranks).map(|q| lay.block(r, q) * w).collect();
        world.all_to_all(&self.send, &sc, &mut self.recv, &rc);
        let mut at = 0;
        for q in 0..ranks {
            for l in 0..lay.layers[r].len() {
                for &c in &lay.columns[q] {
                    let base = l * lay.plane + lay.inner * c;
                    for a in 0..lay.inner {
                        z[base + a] = T::get(&self.recv[at..at + w]);
                        at += w;
                    }
                }
            }
        }
        self.in_plane(z, forward);
    }
}

/// The buffers of one precision's solves: the slab field, its transform in the
/// transposed layout, the solved transform, and the inverse symbol per wavevector held.
struct SlabSolver<T: Wire> {
    fft: SlabFft<T>,
    z: Vec<Complex<T>>,
    t: Vec<Complex<T>>,
    w: Vec<Complex<T>>,
    inverse: Vec<Matrix2<Complex<T>>>,
}

impl<T: Wire> SlabSolver<T> {
    /// The buffers of `lay`, those of the solves (`w`, `inverse`) only if `solves` (the
    /// double-precision transforms of single-precision solves only transform the blocks).
    fn new(lay: Layout, solves: bool) -> Self {
        let zero = Complex::new(T::of(0.0), T::of(0.0));
        let (s, t) = (lay.slab_len(lay.rank), lay.transposed_len(lay.rank));
        let m = if solves { t } else { 0 };
        SlabSolver {
            fft: SlabFft::new(lay),
            z: vec![zero; s],
            t: vec![zero; t],
            w: vec![zero; m],
            inverse: vec![Matrix2::from_element(zero); m],
        }
    }

    /// `out = P^-1 r` for this rank's `2 N_local` unknowns; `mean`: the exact lattice
    /// means of the result (then put in place of the computed ones); `partner[j]` the
    /// index of `-k` for the wavevector `k` at `j`.
    fn solve(
        &mut self,
        world: &World,
        partner: &[usize],
        global: usize,
        r: &[f64],
        out: &mut [f64],
        mean: Option<[f64; 2]>,
    ) {
        let len = self.z.len();
        self.z
            .par_chunks_mut(ELEMS)
            .zip(r[..2 * len].par_chunks(2 * ELEMS))
            .for_each(|(z, r)| {
                for (z, r) in z.iter_mut().zip(r.chunks_exact(2)) {
                    *z = Complex::new(T::of(r[0]), T::of(r[1]));
                }
            });
        let (mut z, mut t) = (std::mem::take(&mut self.z), std::mem::take(&mut self.t));
        self.fft.columns_of(world, &mut z, &mut t, true);
        let (half, i, mhalf) = (
            T::of(0.5),
            Complex::new(T::of(0.0), T::of(1.0)),
            Complex::new(T::of(0.0), T::of(-0.5)),
        );
        let (inverse, tr) = (&self.inverse, &t);
        self.w.par_chunks_mut(ELEMS).enumerate().for_each(|(c, w)| {
            for (q, wk) in w.iter_mut().enumerate() {
                let j = c * ELEMS + q;
                let (zk, zm) = (tr[j], tr[partner[j]].conj());
                // The transforms of the real fields x and U, separated.
                let xh = (zk + zm) * half;
                let uh = (zk - zm) * mhalf;
                let m = &inverse[j];
                *wk = (m.m11 * xh + m.m12 * uh) + i * (m.m21 * xh + m.m22 * uh);
            }
        });
        let mut w = std::mem::take(&mut self.w);
        self.fft.slabs_of(world, &mut w, &mut z, false);
        self.w = w;
        self.t = t;
        let scale = 1.0 / global as f64;
        let shift = mean.map_or([0.0; 2], |m| {
            let local = z
                .iter()
                .fold([0.0; 2], |[a, b], v| [a + v.re.wide(), b + v.im.wide()]);
            let sums = in_rank_order(world, local);
            [
                m[0] - sums[0] * scale * scale,
                m[1] - sums[1] * scale * scale,
            ]
        });
        out[..2 * len]
            .par_chunks_mut(2 * ELEMS)
            .zip(z.par_chunks(ELEMS))
            .for_each(|(o, z)| {
                for (o, v) in o.chunks_exact_mut(2).zip(z) {
                    o[0] = v.re.wide() * scale + shift[0];
                    o[1] = v.im.wide() * scale + shift[1];
                }
            });
        self.z = z;
        out[2 * len..].copy_from_slice(&r[2 * len..]);
    }
}

/// Every rank's `local` pair, added in rank order, on every rank.
fn in_rank_order(world: &World, local: [f64; 2]) -> [f64; 2] {
    let all = world.all_gather(&local);
    let mut it = all.chunks_exact(2);
    let first = it.next().map_or([0.0; 2], |p| [p[0], p[1]]);
    it.fold(first, |[a, b], p| [a + p[0], b + p[1]])
}

/// `P^-1` for `P = I - gamma J_avg` on an `n^D` periodic lattice distributed in slabs over
/// the ranks of a [`World`]: each rank solves for its own particles
/// ([`SlabCirculant::particles`]).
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
    /// Plans the distributed FFTs of an `n^dim` lattice (`dim` 2 or 3) cut into slabs over
    /// `world`'s ranks (every rank calls this at once), the solves in `precision`.
    pub fn new(world: &'w World, n: usize, dim: usize, precision: Precision) -> Self {
        let lay = Layout::new(n, dim, world.size(), world.rank());
        let single = precision == Precision::Single;
        let r = lay.rank;
        let mut partner = vec![0; lay.transposed_len(r)];
        for (cpos, &c) in lay.columns[r].iter().enumerate() {
            let cm = lay.position[(n - c) % n];
            for a in 0..lay.inner {
                let am = (lay.inner - a) % lay.inner;
                for l in 0..n {
                    partner[lay.at(cpos, a, l)] = lay.at(cm, am, (n - l) % n);
                }
            }
        }
        SlabCirculant {
            world,
            global: n.pow(dim as u32),
            inverse0: Matrix2::identity(),
            symbol0: Matrix2::zeros(),
            double: SlabSolver::new(lay.clone(), !single),
            single: single.then(|| SlabSolver::new(lay.clone(), true)),
            symbol: vec![Matrix2::zeros(); lay.transposed_len(r)],
            partner,
            lay,
            gamma: f64::NAN,
            singular_modes: 0,
        }
    }

    /// This rank's particles (global indices): its slab's `2 N_local` unknowns come first
    /// in the vectors it solves for.
    pub fn particles(&self) -> Range<usize> {
        let l = &self.lay.layers[self.lay.rank];
        l.start * self.lay.plane..l.end * self.lay.plane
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
        let mine = self.particles();
        let d = &mut self.double;
        let mut s0 = [0.0; 4];
        for q in 0..4 {
            d.z.par_iter_mut().for_each(|c| *c = C::default());
            for (o, b) in offsets.iter().zip(blocks) {
                let w = |k: i64| k.rem_euclid(n) as usize;
                let nn = self.lay.n;
                let idx = w(o[0]) + nn * (w(o[1]) + nn * w(o[2]));
                if mine.contains(&idx) {
                    d.z[idx - mine.start].re += b[q];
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
        let symbol = self.symbol.par_chunks(ELEMS);
        let local: usize = match self.single.as_mut() {
            None => symbol
                .zip(self.double.inverse.par_chunks_mut(ELEMS))
                .map(|(s, inv)| invert(s, inv, gamma, |m| m))
                .sum(),
            Some(single) => symbol
                .zip(single.inverse.par_chunks_mut(ELEMS))
                .map(|(s, inv)| {
                    let narrow = |z: C| Complex32::new(z.re as f32, z.im as f32);
                    invert(s, inv, gamma, |m| m.map(narrow))
                })
                .sum(),
        };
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
        let len = self.lay.slab_len(self.lay.rank);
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

/// `f64` values each rank sends per solve of the distributed preconditioner on an `n^dim`
/// lattice over `ranks` ranks in `precision` (both transposes, a rank's part for itself
/// excluded), in rank order: for a bench to print.
pub fn transpose_volume(n: usize, dim: usize, ranks: usize, precision: Precision) -> Vec<usize> {
    let words = match precision {
        Precision::Double => f64::WORDS,
        Precision::Single => f32::WORDS,
    };
    (0..ranks)
        .map(|r| sent_per_solve(&Layout::new(n, dim, ranks, r), words))
        .collect()
}

/// Values rank `lay.rank` sends per solve, `words` per complex value.
fn sent_per_solve(lay: &Layout, words: usize) -> usize {
    let r = lay.rank;
    let ranks = lay.layers.len();
    let out: usize = (0..ranks)
        .filter(|&q| q != r)
        .map(|q| lay.block(r, q))
        .sum();
    let back: usize = (0..ranks)
        .filter(|&q| q != r)
        .map(|q| lay.block(q, r))
        .sum();
    (out + back) * words
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_pair_every_wavevector_with_its_partner_and_share_out_evenly() {
        for (n, ranks) in [(10, 3), (7, 2), (8, 3), (5, 1), (4, 3)] {
            let lays: Vec<Layout> = (0..ranks).map(|r| Layout::new(n, 2, ranks, r)).collect();
            let mut all: Vec<usize> = lays[0].columns.concat();
            all.sort_unstable();
            assert_eq!(all, (0..n).collect::<Vec<_>>(), "n {n}, {ranks} ranks");
            for cols in &lays[0].columns {
                for &c in cols {
                    assert!(cols.contains(&((n - c) % n)), "n {n}: {c} without -{c}");
                }
                assert!(cols.len() <= n.div_ceil(ranks) + 1, "n {n}: {cols:?}");
            }
        }
    }

    #[test]
    fn one_rank_volume_is_nothing_and_single_precision_halves_it() {
        assert_eq!(transpose_volume(16, 2, 1, Precision::Double), vec![0]);
        let d = transpose_volume(16, 3, 2, Precision::Double);
        let s = transpose_volume(16, 3, 2, Precision::Single);
        // Rank 0 (8 planes, 9 columns) sends the 8 x 16 entries of each of rank 1's 7
        // columns of its planes, then the 16 x 8 entries of each of its own 9 columns
        // that lie in rank 1's planes: 2048 complex values, 2 words each.
        assert_eq!(d[0], 2 * 8 * 8 * 16 * 2);
        assert_eq!(s[0] * 2, d[0]);
    }
}
