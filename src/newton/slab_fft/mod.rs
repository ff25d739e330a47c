//! The block-circulant preconditioner of [`super::circulant`] on a lattice distributed in
//! blocks ([`Blocks`]: slabs, or pencils): each rank holds its block and solves `P z = r`
//! for its own particles.
//!
//! The transform sees the lattice as three axes `(a, b, c)`: `(ix, iy, iz)` in 3D, and in
//! 2D `(1, ix, iy)` (a first axis of one entry). A rank holds every `a` of its rows `b`
//! and layers `c`. It runs the FFTs along `a`; transposes within its *row group* (the
//! ranks holding the same layers) so that it holds whole lines along `b` for its share of
//! the `a` columns; runs their FFTs; transposes within its *layer group* (the ranks
//! holding the same share of `a` columns) so that it holds whole lines along `c` for its
//! share of the `b` columns; and runs theirs. With slabs (one part along `b`) the first
//! transpose is a reordering within the rank, and the second the one all-to-all over
//! every rank ([`World::all_to_all`]; a group's transpose is one too, with nothing sent
//! outside the group).
//!
//! Columns are shared out in pairs `{p, n - p}`, so that every wavevector `k` a rank holds
//! has its partner `-k` on the same rank: the two real fields `(x, U)` travel as one
//! complex field and are separated at `k` and `-k` as in the serial solve, with no further
//! exchange. The per-wavevector 2x2 inverse symbols are held in the final layout; the
//! inverse transform runs the same steps backwards.
//!
//! The symbol comes from the same lattice-averaged blocks as the serial one (every rank
//! passes them: [`SlabCirculant::combine_sums`] adds the ranks' partial sums in rank
//! order), placed on the lattice and transformed by the distributed transform. In single
//! precision the lattice means of the result (the conserved mode) are made exact from the
//! means of `r` summed over every rank, as in the serial solve. A single-precision complex
//! value travels as one `f64` word (its two `f32` bit patterns), so the transposes move
//! half the volume of double precision's.

use super::circulant::Real;
use crate::parallel::blocks::{split, Blocks};
use crate::parallel::comm::World;
use nalgebra::Matrix2;
use rayon::prelude::*;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::ops::Range;
use std::sync::Arc;

mod preconditioner;

pub use preconditioner::{transpose_volume, SlabCirculant};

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

/// Indices `0..len` shared out among `parts` in pairs `{p, len - p}`, each pair to the part
/// whose even share of the indices holds the pair's middle: each part's indices,
/// ascending, and each index's position among its part's.
fn paired(len: usize, parts: usize) -> (Vec<Vec<usize>>, Vec<usize>) {
    let mut columns = vec![Vec::new(); parts];
    let mut before = 0;
    for p in 0..=len / 2 {
        let pair: &[usize] = if p == 0 || 2 * p == len {
            &[p]
        } else {
            &[p, len - p]
        };
        let owner = ((2 * before + pair.len()) * parts / (2 * len)).min(parts - 1);
        columns[owner].extend_from_slice(pair);
        before += pair.len();
    }
    let mut position = vec![0; len];
    for cols in columns.iter_mut() {
        cols.sort_unstable();
        for (k, &c) in cols.iter().enumerate() {
            position[c] = k;
        }
    }
    (columns, position)
}

/// Who holds what, on the axes `(a, b, c)` of the transform: every part's rows `b` and
/// layers `c` (the block layout), its `a` columns (after the first transpose, within a
/// row group) and its `b` columns (after the second, within a layer group).
#[derive(Clone, Debug)]
struct Layout {
    /// Extents of `a` and `b`; `c`'s is `n`.
    e0: usize,
    e1: usize,
    n: usize,
    /// This rank's parts along `b` and `c`.
    ib: usize,
    ic: usize,
    /// Every part's rows, and every part's layers.
    rows: Vec<Range<usize>>,
    layers: Vec<Range<usize>>,
    /// The `a` columns of each part along `b` (its share of its row group's), and each
    /// column's position among its part's.
    acols: Vec<Vec<usize>>,
    apos: Vec<usize>,
    /// The `b` columns of each part along `c`, and their positions.
    bcols: Vec<Vec<usize>>,
    bpos: Vec<usize>,
    /// The blocks, for the ranks of a group and the local index of a particle.
    blocks: Blocks,
    rank: usize,
}

impl Layout {
    fn new(blocks: &Blocks, rank: usize) -> Self {
        let n = blocks.n;
        let (e0, e1) = if blocks.dim == 3 { (n, n) } else { (1, n) };
        let (pb, pc) = (blocks.rows, blocks.layers);
        let (acols, apos) = paired(e0, pb);
        let (bcols, bpos) = paired(e1, pc);
        let (ib, ic) = blocks.coords(rank);
        Layout {
            e0,
            e1,
            n,
            ib,
            ic,
            rows: (0..pb).map(|k| split(e1, pb, k)).collect(),
            layers: (0..pc).map(|k| split(n, pc, k)).collect(),
            acols,
            apos,
            bcols,
            bpos,
            blocks: *blocks,
            rank,
        }
    }

    /// Entries of the block layout `z`: `a + e0 (b + |rows| c)`, `b, c` local.
    fn z_len(&self) -> usize {
        self.e0 * self.rows[self.ib].len() * self.layers[self.ic].len()
    }

    /// Entries after the first transpose `t1`: `(apos + |acols| c) e1 + b`, `c` local.
    fn t1_len(&self) -> usize {
        self.acols[self.ib].len() * self.layers[self.ic].len() * self.e1
    }

    /// Entries of the final layout `t`: `(bpos |acols| + apos) n + c`.
    fn t_len(&self) -> usize {
        self.bcols[self.ic].len() * self.acols[self.ib].len() * self.n
    }

    /// The index in the final layout of (`b` column position, `a` column position, `c`).
    fn at(&self, bpos: usize, apos: usize, c: usize) -> usize {
        (bpos * self.acols[self.ib].len() + apos) * self.n + c
    }

    /// Complex values the first transpose moves from part `from` to part `to` of a row
    /// group (forward; backward the other way).
    fn first_block(&self, from: usize, to: usize) -> usize {
        self.layers[self.ic].len() * self.rows[from].len() * self.acols[to].len()
    }

    /// Complex values the second transpose moves from part `from` to part `to` of a layer
    /// group.
    fn second_block(&self, from: usize, to: usize) -> usize {
        self.layers[from].len() * self.acols[self.ib].len() * self.bcols[to].len()
    }
}

/// The distributed FFT of one precision: plans, scratch, and the transposes' buffers.
struct SlabFft<T: Wire> {
    lay: Layout,
    fwd: Arc<dyn Fft<T>>,
    inv: Arc<dyn Fft<T>>,
    scratch: usize,
    /// The layout after the first transpose.
    t1: Vec<Complex<T>>,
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
        let (pb, pc) = (lay.rows.len(), lay.layers.len());
        let first = (0..pb)
            .map(|q| lay.first_block(lay.ib, q).max(lay.first_block(q, lay.ib)))
            .sum::<usize>();
        let second = (0..pc)
            .map(|q| lay.second_block(lay.ic, q).max(lay.second_block(q, lay.ic)))
            .sum::<usize>();
        let most = T::WORDS * if pb > 1 { first.max(second) } else { second };
        SlabFft {
            t1: vec![zero; lay.t1_len()],
            send: vec![0.0; most],
            recv: vec![0.0; most],
            lay,
            fwd,
            inv,
            scratch,
        }
    }

    /// FFTs of the contiguous lines of `len` (the lattice side, or 1: nothing) in `data`,
    /// in parallel.
    fn lines_fft(&self, data: &mut [Complex<T>], len: usize, forward: bool) {
        if len == 1 {
            return;
        }
        let fft = if forward { &self.fwd } else { &self.inv };
        let zero = Complex::new(T::of(0.0), T::of(0.0));
        let per = (ELEMS / len).max(1) * len;
        data.par_chunks_mut(per).for_each_init(
            || vec![zero; self.scratch],
            |s, c| fft.process_with_scratch(c, s),
        );
    }

    /// The first transpose, `z` into `self.t1` (`back`: `self.t1` into `z`).
    fn first(&mut self, world: &World, z: &mut [Complex<T>], back: bool) {
        let SlabFft {
            lay,
            t1,
            send,
            recv,
            ..
        } = self;
        let lay: &Layout = lay;
        let (e0, e1, w) = (lay.e0, lay.e1, T::WORDS);
        let (ib, nc) = (lay.ib, lay.layers[lay.ic].len());
        let pb = lay.rows.len();
        if pb == 1 {
            // One part along `b`: every `a` column is here, so a reordering of each layer.
            if e0 == 1 {
                if back {
                    z.copy_from_slice(t1);
                } else {
                    t1.copy_from_slice(z);
                }
                return;
            }
            let plane = e0 * e1;
            t1.par_chunks_mut(plane)
                .zip(z.par_chunks_mut(plane))
                .for_each(|(t, z)| {
                    for a in 0..e0 {
                        for b in 0..e1 {
                            if back {
                                z[a + e0 * b] = t[a * e1 + b];
                            } else {
                                t[a * e1 + b] = z[a + e0 * b];
                            }
                        }
                    }
                });
            return;
        }
        let members: Vec<usize> = (0..pb).map(|q| lay.blocks.rank_at(q, lay.ic)).collect();
        let (nb, na) = (lay.rows[ib].len(), lay.acols[ib].len());
        let mine: Vec<usize> = (0..pb).map(|q| w * lay.first_block(ib, q)).collect();
        let theirs: Vec<usize> = (0..pb).map(|q| w * lay.first_block(q, ib)).collect();
        // This block's side: for each part q, q's `a` columns of every row and layer here;
        // the columns' side: for each part q, this part's columns of q's rows.
        let z_at = |q: usize| {
            (0..nc).flat_map(move |c| {
                (0..nb).flat_map(move |b| lay.acols[q].iter().map(move |&a| a + e0 * (b + nb * c)))
            })
        };
        let t1_at = |q: usize| {
            (0..nc).flat_map(move |c| {
                lay.rows[q]
                    .clone()
                    .flat_map(move |b| (0..na).map(move |apos| (apos + na * c) * e1 + b))
            })
        };
        let group = (world, &members[..]);
        let buffers = (&mut send[..], &mut recv[..]);
        if back {
            let to = (&mut z[..], z_at, &mine[..]);
            transpose(group, (&t1[..], t1_at, &theirs[..]), to, buffers);
        } else {
            let to = (&mut t1[..], t1_at, &theirs[..]);
            transpose(group, (&z[..], z_at, &mine[..]), to, buffers);
        }
    }

    /// The second transpose, `self.t1` into `t` (`back`: `t` into `self.t1`).
    fn second(&mut self, world: &World, t: &mut [Complex<T>], back: bool) {
        let SlabFft {
            lay,
            t1,
            send,
            recv,
            ..
        } = self;
        let lay: &Layout = lay;
        let (e1, n, w) = (lay.e1, lay.n, T::WORDS);
        let (ic, pc) = (lay.ic, lay.layers.len());
        let (na, nbc, nc) = (
            lay.acols[lay.ib].len(),
            lay.bcols[ic].len(),
            lay.layers[ic].len(),
        );
        let members: Vec<usize> = (0..pc).map(|q| lay.blocks.rank_at(lay.ib, q)).collect();
        let mine: Vec<usize> = (0..pc).map(|q| w * lay.second_block(ic, q)).collect();
        let theirs: Vec<usize> = (0..pc).map(|q| w * lay.second_block(q, ic)).collect();
        // The lines along `b` here: for each part q, q's `b` columns of every layer here;
        // the lines along `c`: for each part q, this part's columns of q's layers.
        let t1_at = |q: usize| {
            (0..nc).flat_map(move |c| {
                (0..na).flat_map(move |apos| {
                    lay.bcols[q].iter().map(move |&b| (apos + na * c) * e1 + b)
                })
            })
        };
        let t_at = |q: usize| {
            lay.layers[q].clone().flat_map(move |c| {
                (0..na).flat_map(move |apos| (0..nbc).map(move |bpos| (bpos * na + apos) * n + c))
            })
        };
        let group = (world, &members[..]);
        let buffers = (&mut send[..], &mut recv[..]);
        if back {
            let to = (&mut t1[..], t1_at, &mine[..]);
            transpose(group, (&t[..], t_at, &theirs[..]), to, buffers);
        } else {
            let to = (&mut t[..], t_at, &theirs[..]);
            transpose(group, (&t1[..], t1_at, &mine[..]), to, buffers);
        }
    }

    /// The transform of block `z` into the final layout `t` (`forward`: `e^{-i}`, else the
    /// unnormalised inverse); `z` is overwritten.
    fn columns_of(
        &mut self,
        world: &World,
        z: &mut [Complex<T>],
        t: &mut [Complex<T>],
        forward: bool,
    ) {
        let (e0, e1, n) = (self.lay.e0, self.lay.e1, self.lay.n);
        self.lines_fft(z, e0, forward);
        self.first(world, z, false);
        let mut t1 = std::mem::take(&mut self.t1);
        self.lines_fft(&mut t1, e1, forward);
        self.t1 = t1;
        self.second(world, t, false);
        self.lines_fft(t, n, forward);
    }

    /// The transform of the final layout `t` back into block `z`, as
    /// [`SlabFft::columns_of`] backwards; `t` is overwritten.
    fn slabs_of(
        &mut self,
        world: &World,
        t: &mut [Complex<T>],
        z: &mut [Complex<T>],
        forward: bool,
    ) {
        let (e0, e1, n) = (self.lay.e0, self.lay.e1, self.lay.n);
        self.lines_fft(t, n, forward);
        self.second(world, t, true);
        let mut t1 = std::mem::take(&mut self.t1);
        self.lines_fft(&mut t1, e1, forward);
        self.t1 = t1;
        self.first(world, z, true);
        self.lines_fft(z, e0, forward);
    }
}

/// The all-to-all of `send` into `recv` within a group: the ranks `members` (ascending, so
/// that a group's parts are packed in rank order), `sc[k]` words to member `k` and `rc[k]`
/// from it; nothing to or from the ranks outside it.
fn exchange(
    world: &World,
    members: &[usize],
    send: &[f64],
    sc: &[usize],
    recv: &mut [f64],
    rc: &[usize],
) {
    let ranks = world.size();
    let (mut s, mut r) = (vec![0; ranks], vec![0; ranks]);
    for (k, &m) in members.iter().enumerate() {
        s[m] = sc[k];
        r[m] = rc[k];
    }
    world.all_to_all(send, &s, recv, &r);
}

/// One transpose within a group of ranks `(world, members)`: for each member `q` in turn,
/// the entries of `from` at `from_at(q)` go to it (`sc[q]` words), and what it sends back
/// (`rc[q]` words) lands in `to` at `to_at(q)`, through the `(send, recv)` buffers.
fn transpose<T, F, I, G, J>(
    (world, members): (&World, &[usize]),
    (from, from_at, sc): (&[Complex<T>], F, &[usize]),
    (to, to_at, rc): (&mut [Complex<T>], G, &[usize]),
    (send, recv): (&mut [f64], &mut [f64]),
) where
    T: Wire,
    F: Fn(usize) -> I,
    I: Iterator<Item = usize>,
    G: Fn(usize) -> J,
    J: Iterator<Item = usize>,
{
    let w = T::WORDS;
    let mut at = 0;
    for q in 0..members.len() {
        for i in from_at(q) {
            T::put(from[i], &mut send[at..at + w]);
            at += w;
        }
    }
    exchange(world, members, send, sc, recv, rc);
    let mut at = 0;
    for q in 0..members.len() {
        for i in to_at(q) {
            to[i] = T::get(&recv[at..at + w]);
            at += w;
        }
    }
}

/// The buffers of one precision's solves: the block's field, its transform in the final
/// layout, the solved transform, and the inverse symbol per wavevector held.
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
        let (s, t) = (lay.z_len(), lay.t_len());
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

#[cfg(test)]
mod tests;
