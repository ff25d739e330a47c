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

use super::circulant::{inverse_of, invert, Precision, Real};
use crate::parallel::blocks::{split, Blocks};
use crate::parallel::comm::World;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_pair_every_wavevector_with_its_partner_and_share_out_evenly() {
        for (n, parts) in [(10, 3), (7, 2), (8, 3), (5, 1), (4, 3)] {
            let (columns, position) = paired(n, parts);
            let mut all: Vec<usize> = columns.concat();
            all.sort_unstable();
            assert_eq!(all, (0..n).collect::<Vec<_>>(), "n {n}, {parts} parts");
            for cols in &columns {
                for (k, &c) in cols.iter().enumerate() {
                    assert!(cols.contains(&((n - c) % n)), "n {n}: {c} without -{c}");
                    assert_eq!(position[c], k);
                }
                assert!(cols.len() <= n.div_ceil(parts) + 1, "n {n}: {cols:?}");
            }
        }
    }

    #[test]
    fn one_rank_volume_is_nothing_and_single_precision_halves_it() {
        let one = Blocks::slabs(16, 2, 1);
        assert_eq!(transpose_volume(&one, Precision::Double), vec![0]);
        let two = Blocks::slabs(16, 3, 2);
        let d = transpose_volume(&two, Precision::Double);
        let s = transpose_volume(&two, Precision::Single);
        // Rank 0 (8 planes, 9 columns) sends the 8 x 16 entries of each of rank 1's 7
        // columns of its planes, then the 16 x 8 entries of each of its own 9 columns
        // that lie in rank 1's planes: 2048 complex values, 2 words each.
        assert_eq!(d[0], 2 * 8 * 8 * 16 * 2);
        assert_eq!(s[0] * 2, d[0]);
    }

    #[test]
    fn pencils_send_within_their_groups_only() {
        // 8^3 on 2 x 2 pencils: rank 0 holds rows 0..4 of layers 0..4; the 8 columns of
        // each axis are shared as {0, 1, 7} and {2, 3, 4, 5, 6}. Its first transpose is
        // with rank 1 (the same layers): out, its 4 rows x 4 layers of rank 1's 5 `a`
        // columns (80 values); back, rank 1's 4 x 4 of its own 3 (48). Its second is with
        // rank 2 (the same `a` columns): out, 4 layers x its 3 `a` columns x rank 2's 5 `b`
        // columns (60); back, 4 x 3 x its own 3 (36). Rank 3 is in neither group.
        let b = Blocks {
            n: 8,
            dim: 3,
            rows: 2,
            layers: 2,
        };
        let lay = Layout::new(&b, 0);
        assert_eq!(
            (lay.acols[0].clone(), lay.bcols[0].clone()),
            (vec![0, 1, 7], vec![0, 1, 7])
        );
        assert_eq!(lay.first_block(0, 1), 80);
        assert_eq!(lay.second_block(0, 1), 60);
        assert_eq!(
            transpose_volume(&b, Precision::Double)[0],
            2 * (80 + 48 + 60 + 36)
        );
    }
}
