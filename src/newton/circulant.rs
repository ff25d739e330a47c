//! The block-circulant preconditioner: the lattice-averaged Newton matrix inverted exactly
//! by FFTs.
//!
//! On the periodic lattice, averaging the Jacobian's 2x2 blocks over row particles for
//! each lattice offset `o` (the frozen-coefficient approximation,
//! [`crate::physics::model::Model::averaged_blocks`]) gives an operator that commutes with lattice
//! translations. Its Fourier symbol is the 2x2 matrix `S(k) = sum_o B_o e^{i k.o}` per
//! wavevector, so `P = I - gamma J_avg` is inverted by one forward FFT, one 2x2 solve per
//! wavevector and one inverse FFT: `O(N log N)` work and `O(N)` memory, independent of the
//! stencil's width (the `2h` reach of surface tension costs nothing extra here).
//!
//! The two real fields `(x, U)` travel as one complex field `x + i U`: the transform of a
//! real field is Hermitian, so the two are separated at `k` and `-k` and recombined after
//! the solve (the result is again Hermitian, so its inverse transform is `w_x + i w_U`).
//! Bath heat unknowns are passed through unchanged (the identity block).
//!
//! The symbol and its inverse are always formed in double precision; the solves may run
//! in single precision ([`Precision::Single`]: half the memory traffic and twice the SIMD
//! width of the transforms). A single-precision solve then has its lattice means (the
//! `k = 0` mode, which carries the conserved mass and energy) replaced by the exact ones,
//! computed in double precision from the means of `r`: the preconditioner stays exact on
//! the conserved mode, as in double precision, and only the other modes carry the
//! single-precision rounding.

use crate::error::Unphysical;
use crate::newton::jacobian::JacScratch;
use crate::newton::pattern::Stencil;
use crate::physics::lattice::Offset;
use crate::physics::model::Model;
use nalgebra::Matrix2;
use rayon::prelude::*;
use rustfft::num_complex::{Complex, Complex32, Complex64 as C};
use rustfft::{Fft, FftNum, FftPlanner};
use std::sync::Arc;

/// Parallel work items of one transform pass (a fixed split: FFT lines are independent,
/// so the result does not depend on the number of threads either way).
const TASKS: usize = 16;

/// Entries per parallel chunk of the element-wise passes.
const ELEMS: usize = 4096;

/// The precision of the preconditioner's solves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// Transforms and the per-wavevector solve in `f64`.
    Double,
    /// Transforms and the per-wavevector solve in `f32`, the conserved mode exact.
    Single,
}

/// A real type the transforms run in.
pub trait Real: FftNum {
    /// `v` rounded to this type.
    fn of(v: f64) -> Self;
    /// This value in `f64`.
    fn wide(self) -> f64;
}

impl Real for f64 {
    fn of(v: f64) -> Self {
        v
    }
    fn wide(self) -> f64 {
        self
    }
}

impl Real for f32 {
    fn of(v: f64) -> Self {
        v as f32
    }
    fn wide(self) -> f64 {
        f64::from(self)
    }
}

/// Lines of a strided axis transformed together: gathered from the field into one tile
/// (a few hundred kB, so the gather, the FFTs and the scatter stay in cache) and written
/// back. Each entry of the field is read and written once per axis.
const TILE: usize = 32;

/// The FFTs of an `n^dim` lattice in one precision: plans, and rustfft's scratch and one
/// tile per task.
struct Transforms<T: Real> {
    n: usize,
    dim: usize,
    len: usize,
    fwd: Arc<dyn Fft<T>>,
    inv: Arc<dyn Fft<T>>,
    scratch: Vec<Vec<Complex<T>>>,
    tiles: Vec<Vec<Complex<T>>>,
}

impl<T: Real> Transforms<T> {
    fn new(n: usize, dim: usize) -> Self {
        let mut planner = FftPlanner::new();
        let fwd = planner.plan_fft_forward(n);
        let inv = planner.plan_fft_inverse(n);
        let len = n.pow(dim as u32);
        let scratch = fwd
            .get_inplace_scratch_len()
            .max(inv.get_inplace_scratch_len());
        let zero = Complex::new(T::of(0.0), T::of(0.0));
        Transforms {
            n,
            dim,
            len,
            fwd,
            inv,
            scratch: vec![vec![zero; scratch]; TASKS],
            tiles: vec![vec![zero; TILE * line_stride(n)]; TASKS],
        }
    }

    /// In-place multidimensional FFT (unnormalised), forward (`e^{-i}`) or inverse: the
    /// contiguous axis ([`Transforms::rows`]), then the strided ones
    /// ([`Transforms::strided`]).
    fn transform(&mut self, data: &mut [Complex<T>], forward: bool) {
        self.rows(data, forward, self.n, |_, _| {});
        self.strided(data, forward);
    }

    /// The transforms along axis 0, whose lines are contiguous, `unit` entries (whole
    /// rows) at a time: each task takes whole units, and before transforming a unit's rows
    /// calls `fill(index of its first entry, unit)`, which may write it (a pass fused with
    /// the transform, while the unit is in cache). The values `fill` returned, in order.
    fn rows<R: Send>(
        &mut self,
        data: &mut [Complex<T>],
        forward: bool,
        unit: usize,
        fill: impl Fn(usize, &mut [Complex<T>]) -> R + Sync,
    ) -> Vec<R> {
        let fft = if forward { &self.fwd } else { &self.inv };
        let n = self.n;
        let per_task = self.len.div_ceil(unit).div_ceil(TASKS) * unit;
        let per_task_results = data
            .par_chunks_mut(per_task)
            .zip(self.scratch.par_iter_mut())
            .enumerate()
            .map(|(t, (b, s))| {
                let mut got = Vec::with_capacity(per_task / unit);
                for (q, block) in b.chunks_mut(unit).enumerate() {
                    got.push(fill(t * per_task + q * unit, block));
                    for row in block.chunks_exact_mut(n) {
                        fft.process_with_scratch(row, s);
                    }
                }
                got
            })
            .collect::<Vec<_>>();
        per_task_results.into_iter().flatten().collect()
    }

    /// The transforms along the strided axes (1, and 2 in 3D). A strided axis (stride
    /// `st`) is cut into tiles of up to [`TILE`] neighbouring lines (consecutive entries of
    /// each of its `n` rows), each gathered, transformed and scattered back by one task.
    fn strided(&mut self, data: &mut [Complex<T>], forward: bool) {
        let fft = if forward { &self.fwd } else { &self.inv };
        let n = self.n;
        for axis in 1..self.dim {
            let st = n.pow(axis as u32);
            // Entry (outer, m, inner) lies at outer (n st) + m st + inner; the line of
            // (outer, inner) runs over m. A tile: one outer, TILE consecutive inners.
            let mut tiles: Vec<Vec<&mut [Complex<T>]>> = Vec::new();
            for slab in data.chunks_mut(n * st) {
                let first = tiles.len();
                for row in slab.chunks_mut(st) {
                    for (b, piece) in row.chunks_mut(TILE).enumerate() {
                        if first + b == tiles.len() {
                            tiles.push(Vec::with_capacity(n));
                        }
                        tiles[first + b].push(piece);
                    }
                }
            }
            let per = tiles.len().div_ceil(TASKS);
            tiles
                .par_chunks_mut(per)
                .zip(self.tiles.par_iter_mut().zip(self.scratch.par_iter_mut()))
                .for_each(|(group, (buf, scratch))| {
                    for rows in group.iter_mut() {
                        gather(rows, buf, n);
                        let ld = line_stride(n);
                        for line in buf.chunks_exact_mut(ld).take(rows[0].len()) {
                            fft.process_with_scratch(&mut line[..n], scratch);
                        }
                        scatter(rows, buf, n);
                    }
                });
        }
    }
}

/// The distance between a tile's lines: `n` entries and a cache line or two more, so that
/// the [`TILE`] lines of a tile do not fall in one cache set (an `n` of a power of two
/// would put them all there).
fn line_stride(n: usize) -> usize {
    n + 16
}

/// Rows gathered at once by [`gather`] and [`scatter`]: each line of the tile is written
/// (read) this many entries at a time.
const GATHER: usize = 8;

/// A tile's `n` rows (`rows[m]`, up to [`TILE`] entries each) into its lines: entry `c` of
/// row `m` to line `c`, position `m`.
fn gather<T: Copy>(rows: &[&mut [T]], buf: &mut [T], n: usize) {
    let ld = line_stride(n);
    for (g, group) in rows.chunks(GATHER).enumerate() {
        for c in 0..group[0].len() {
            let line = &mut buf[c * ld + g * GATHER..c * ld + g * GATHER + group.len()];
            for (v, row) in line.iter_mut().zip(group) {
                *v = row[c];
            }
        }
    }
}

/// The lines of a tile back into its rows: [`gather`] undone.
fn scatter<T: Copy>(rows: &mut [&mut [T]], buf: &[T], n: usize) {
    let ld = line_stride(n);
    for (g, group) in rows.chunks_mut(GATHER).enumerate() {
        for c in 0..group[0].len() {
            let line = &buf[c * ld + g * GATHER..c * ld + g * GATHER + group.len()];
            for (v, row) in line.iter().zip(group.iter_mut()) {
                row[c] = *v;
            }
        }
    }
}

/// The buffers of one precision's solves: the packed field, its transform, and the
/// inverse symbol per wavevector (the last two empty for the double-precision transforms
/// of single-precision solves, which only transform the blocks).
struct Solver<T: Real> {
    fft: Transforms<T>,
    /// Whether `r` is packed and summed unit by unit with the rows' transforms (`n`
    /// divides [`ELEMS`], so that the sums' chunks are whole rows), or in a pass of its own.
    fused: bool,
    z: Vec<Complex<T>>,
    w: Vec<Complex<T>>,
    inverse: Vec<Matrix2<Complex<T>>>,
}

impl<T: Real> Solver<T> {
    fn new(n: usize, dim: usize, solves: bool) -> Self {
        let fft = Transforms::new(n, dim);
        let zero = Complex::new(T::of(0.0), T::of(0.0));
        let len = fft.len;
        let m = if solves { len } else { 0 };
        Solver {
            fused: ELEMS.is_multiple_of(n),
            fft,
            z: vec![zero; len],
            w: vec![zero; m],
            inverse: vec![Matrix2::from_element(zero); m],
        }
    }

    /// `out = P^-1 r` for the first `2 N` unknowns. `exact0`, for single-precision solves:
    /// `(I - gamma S(0))^-1`, which gives the exact lattice means of the result from those
    /// of `r` (they are then put in place of the computed ones).
    ///
    /// Passes over memory are fused where the bits allow: `r` is packed, summed and its
    /// rows transformed unit by unit when [`Solver::fused`], and each row of the solve is transformed back as soon
    /// as it is formed.
    fn solve(&mut self, r: &[f64], out: &mut [f64], exact0: Option<&Matrix2<C>>) {
        let len = self.fft.len;
        let n = self.fft.n;
        // Packs r's entries from `start` into `z` and sums r's two fields over them.
        let pack = |start: usize, z: &mut [Complex<T>]| {
            let r = &r[2 * start..2 * (start + z.len())];
            let mut sum = [0.0f64; 2];
            for (z, r) in z.iter_mut().zip(r.chunks_exact(2)) {
                *z = Complex::new(T::of(r[0]), T::of(r[1]));
                sum = [sum[0] + r[0], sum[1] + r[1]];
            }
            sum
        };
        let mut z = std::mem::take(&mut self.z);
        let sums: Vec<[f64; 2]> = if self.fused {
            self.fft.rows(&mut z, true, ELEMS, pack)
        } else {
            let sums = (z.par_chunks_mut(ELEMS).enumerate())
                .map(|(c, z)| pack(c * ELEMS, z))
                .collect();
            self.fft.rows(&mut z, true, n, |_, _| {});
            sums
        };
        self.fft.strided(&mut z, true);
        // The exact means of the result: the k = 0 inverse applied to the means of r.
        let mean = exact0.map(|m0| {
            let sums = sums.iter().fold([0.0; 2], |[a, b], [c, d]| [a + c, b + d]);
            let (rx, ru) = (sums[0] / len as f64, sums[1] / len as f64);
            [
                m0.m11.re * rx + m0.m12.re * ru,
                m0.m21.re * rx + m0.m22.re * ru,
            ]
        });
        let three = self.fft.dim == 3;
        let inverse = &self.inverse;
        let zr = &z;
        let (half, i, mhalf) = (
            T::of(0.5),
            Complex::new(T::of(0.0), T::of(1.0)),
            Complex::new(T::of(0.0), T::of(-0.5)),
        );
        let mut w = std::mem::take(&mut self.w);
        // Row by row: the solve at each wavevector of the row, then the row's inverse
        // transform along axis 0.
        self.fft.rows(&mut w, false, n, |k0, row| {
            let (ky, kz) = ((k0 / n) % n, k0 / (n * n));
            let mz = if three { (n - kz) % n } else { 0 };
            let mirror = n * ((n - ky) % n + n * mz);
            for (kx, wk) in row.iter_mut().enumerate() {
                let k = k0 + kx;
                let mk = (n - kx) % n + mirror;
                let (zk, zm) = (zr[k], zr[mk].conj());
                // The transforms of the real fields x and U, separated.
                let xh = (zk + zm) * half;
                let uh = (zk - zm) * mhalf;
                let m = &inverse[k];
                let wx = m.m11 * xh + m.m12 * uh;
                let wu = m.m21 * xh + m.m22 * uh;
                *wk = wx + i * wu;
            }
        });
        self.z = z;
        self.fft.strided(&mut w, false);
        let scale = 1.0 / len as f64;
        // The computed means, per chunk in order, then in chunk order.
        let shift = mean.map_or([0.0; 2], |m| {
            let sums = w
                .par_chunks(ELEMS)
                .map(|w| {
                    w.iter()
                        .fold([0.0; 2], |[a, b], v| [a + v.re.wide(), b + v.im.wide()])
                })
                .collect::<Vec<[f64; 2]>>()
                .into_iter()
                .fold([0.0; 2], |[a, b], [c, d]| [a + c, b + d]);
            [
                m[0] - sums[0] * scale * scale,
                m[1] - sums[1] * scale * scale,
            ]
        });
        out[..2 * len]
            .par_chunks_mut(2 * ELEMS)
            .zip(w.par_chunks(ELEMS))
            .for_each(|(o, w)| {
                for (o, v) in o.chunks_exact_mut(2).zip(w) {
                    o[0] = v.re.wide() * scale + shift[0];
                    o[1] = v.im.wide() * scale + shift[1];
                }
            });
        self.w = w;
        out[2 * len..].copy_from_slice(&r[2 * len..]);
    }
}

/// `P^-1` for `P = I - gamma J_avg` on an `n^D` periodic lattice.
pub struct Circulant {
    /// `(I - gamma S(0))^-1`, for the exact means of single-precision solves.
    inverse0: Matrix2<C>,
    /// The double-precision transforms (the symbol's, and the solves' in double).
    double: Solver<f64>,
    /// The single-precision solves ([`Precision::Single`]).
    single: Option<Solver<f32>>,
    /// `S(k)` per wavevector: rows `(x, U)` of the equations, columns `(x, U)` of the
    /// unknowns (stored column-major, `[xx, Ux, xU, UU]` like the blocks).
    symbol: Vec<Matrix2<C>>,
    gamma: f64,
    /// Wavevectors where `I - gamma S(k)` was too close to singular and the identity was
    /// used instead (reported; a growing mode with `gamma lambda` near 1).
    pub singular_modes: usize,
}

impl Circulant {
    /// Plans the FFTs of an `n^dim` lattice (`dim` 2 or 3), the solves in `precision`.
    /// Allocates all memory once.
    pub fn new(n: usize, dim: usize, precision: Precision) -> Self {
        let single = precision == Precision::Single;
        let double = Solver::new(n, dim, !single);
        Circulant {
            inverse0: Matrix2::identity(),
            double,
            single: single.then(|| Solver::new(n, dim, true)),
            symbol: vec![Matrix2::zeros(); n.pow(dim as u32)],
            gamma: f64::NAN,
            singular_modes: 0,
        }
    }

    /// Sets the symbol from averaged blocks `blocks[s]` at lattice offsets `offsets[s]`
    /// (reduced modulo `n`): `S(k) = sum_s B_s e^{+i k.o_s}`, itself an unnormalised
    /// inverse FFT of the blocks placed on the lattice.
    pub fn set_blocks(&mut self, offsets: &[Offset], blocks: &[[f64; 4]]) {
        let n = self.double.fft.n as i64;
        let d = &mut self.double;
        for q in 0..4 {
            d.z.par_iter_mut().for_each(|c| *c = C::default());
            for (o, b) in offsets.iter().zip(blocks) {
                let w = |k: i64| k.rem_euclid(n) as usize;
                let idx = w(o[0]) + d.fft.n * (w(o[1]) + d.fft.n * w(o[2]));
                d.z[idx].re += b[q];
            }
            let mut z = std::mem::take(&mut d.z);
            d.fft.transform(&mut z, false);
            self.symbol
                .par_iter_mut()
                .zip(z.par_iter())
                .for_each(|(s, v)| s[q] = *v);
            d.z = z;
        }
        self.gamma = f64::NAN;
    }

    /// Forms `(I - gamma S(k))^-1` for every wavevector (`O(N)`, no FFT), in double
    /// precision, in parallel (each wavevector on its own: the same bits for any number of
    /// threads); stored rounded to single precision for single-precision solves.
    pub fn set_gamma(&mut self, gamma: f64) {
        self.gamma = gamma;
        self.inverse0 = inverse_of(&self.symbol[0], gamma).unwrap_or_else(Matrix2::identity);
        let single = self.single.as_mut().map(|s| &mut s.inverse[..]);
        self.singular_modes = invert_all(&self.symbol, &mut self.double.inverse, single, gamma);
    }

    /// The `gamma` of the current inverse (NaN before the first [`Circulant::set_gamma`]).
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// `out = P^-1 r` for the first `2 N` unknowns; the rest (bath heats) are copied.
    pub fn solve(&mut self, r: &[f64], out: &mut [f64]) {
        let Some(single) = self.single.as_mut() else {
            self.double.solve(r, out, None);
            return;
        };
        single.solve(r, out, Some(&self.inverse0));
    }
}

/// `(I - gamma S)^-1` by the adjugate, or `None` where `I - gamma S` is too close to
/// singular.
pub(super) fn inverse_of(s: &Matrix2<C>, gamma: f64) -> Option<Matrix2<C>> {
    let one = C::new(1.0, 0.0);
    let m = Matrix2::new(
        one - s.m11 * gamma,
        -s.m12 * gamma,
        -s.m21 * gamma,
        one - s.m22 * gamma,
    );
    let det = m.determinant();
    let scale = m.iter().fold(0.0f64, |a, z| a.max(z.norm()));
    (det.norm() > 1e-12 * scale * scale).then(|| {
        let r = det.inv();
        Matrix2::new(m.m22 * r, -m.m12 * r, -m.m21 * r, m.m11 * r)
    })
}

/// [`invert`] of every symbol, in parallel chunks (each wavevector on its own: the same
/// bits for any number of threads), into `double`, or rounded into `single` when a
/// single-precision solver is given; returns the number of singular symbols.
pub(super) fn invert_all(
    symbol: &[Matrix2<C>],
    double: &mut [Matrix2<C>],
    single: Option<&mut [Matrix2<Complex32>]>,
    gamma: f64,
) -> usize {
    let symbol = symbol.par_chunks(ELEMS);
    match single {
        None => symbol
            .zip(double.par_chunks_mut(ELEMS))
            .map(|(s, inv)| invert(s, inv, gamma, |m| m))
            .sum(),
        Some(single) => symbol
            .zip(single.par_chunks_mut(ELEMS))
            .map(|(s, inv)| {
                let narrow = |z: C| Complex32::new(z.re as f32, z.im as f32);
                invert(s, inv, gamma, |m| m.map(narrow))
            })
            .sum(),
    }
}

/// `inverse[k] = store((I - gamma symbol[k])^-1)`, the identity where that is singular;
/// the number of singular wavevectors.
pub(super) fn invert<T: Real>(
    symbol: &[Matrix2<C>],
    inverse: &mut [Matrix2<Complex<T>>],
    gamma: f64,
    store: impl Fn(Matrix2<C>) -> Matrix2<Complex<T>>,
) -> usize {
    let mut singular = 0;
    for (s, inv) in symbol.iter().zip(inverse.iter_mut()) {
        *inv = store(inverse_of(s, gamma).unwrap_or_else(|| {
            singular += 1;
            Matrix2::identity()
        }));
    }
    singular
}

/// The FFT preconditioner of a model, set up in one place: its stencil, the
/// lattice-averaged Jacobian blocks at the set-up state
/// ([`Model::averaged_blocks`]), and the [`Circulant`] inverse of `I - gamma J_avg`.
///
/// A set-up is [`FftPreconditioner::average`] (the blocks at `y`), then
/// [`FftPreconditioner::transform`] (their symbol), then
/// [`FftPreconditioner::set_gamma`]; [`FftPreconditioner::set_up`] does all three. The
/// steps are separate so that a caller can time them, or keep the symbol for a new `gamma`.
pub struct FftPreconditioner {
    stencil: Stencil,
    scratch: JacScratch,
    blocks: Vec<[f64; 4]>,
    circulant: Circulant,
}

impl FftPreconditioner {
    /// The preconditioner of `model` (its stencil reaches `2h` with surface tension), its
    /// solves in double precision: all memory allocated once, the FFTs planned.
    pub fn new(model: &Model) -> Self {
        Self::with_precision(model, Precision::Double)
    }

    /// As [`FftPreconditioner::new`], the solves in `precision`.
    pub fn with_precision(model: &Model, precision: Precision) -> Self {
        let stencil = Stencil::new(model);
        let lat = model.lattice();
        FftPreconditioner {
            scratch: JacScratch::averaging(model, &stencil),
            blocks: vec![[0.0; 4]; stencil.slots()],
            circulant: Circulant::new(lat.n, lat.dim, precision),
            stencil,
        }
    }

    /// The set-up at `y` for `gamma`: average, transform, invert.
    pub fn set_up(&mut self, model: &Model, y: &[f64], gamma: f64) -> Result<(), Unphysical> {
        self.average(model, y)?;
        self.transform();
        self.set_gamma(gamma);
        Ok(())
    }

    /// The lattice-averaged blocks of `model`'s Jacobian at `y` (set-up, part 1).
    pub fn average(&mut self, model: &Model, y: &[f64]) -> Result<(), Unphysical> {
        model.averaged_blocks(y, &self.stencil, &mut self.scratch, &mut self.blocks)
    }

    /// The symbol `S(k)` of the averaged blocks (set-up, part 2); needs a new `gamma`.
    pub fn transform(&mut self) {
        self.circulant
            .set_blocks(self.stencil.offsets(), &self.blocks);
    }

    /// Forms `(I - gamma S(k))^-1` (`O(N)`, no FFT).
    pub fn set_gamma(&mut self, gamma: f64) {
        self.circulant.set_gamma(gamma);
    }

    /// The `gamma` of the current inverse (NaN before the first set-up).
    pub fn gamma(&self) -> f64 {
        self.circulant.gamma()
    }

    /// `out = P^-1 r` (bath heats copied).
    pub fn solve(&mut self, r: &[f64], out: &mut [f64]) {
        self.circulant.solve(r, out);
    }

    /// Wavevectors where the identity replaced a near-singular `I - gamma S(k)`.
    pub fn singular_modes(&self) -> usize {
        self.circulant.singular_modes
    }

    /// The stencil.
    pub fn stencil(&self) -> &Stencil {
        &self.stencil
    }

    /// The averaged blocks of the last [`FftPreconditioner::average`], per slot.
    pub fn blocks(&self) -> &[[f64; 4]] {
        &self.blocks
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The DFT of `data` (an `n^dim` field, axis 0 contiguous) along every axis, summed
    /// directly: `sum_m f(m) e^{-+ 2 pi i k m / n}`, one axis at a time.
    fn direct(data: &[C], n: usize, dim: usize, forward: bool) -> Vec<C> {
        let sign = if forward { -1.0 } else { 1.0 };
        let mut out = data.to_vec();
        for axis in 0..dim {
            let st = n.pow(axis as u32);
            let prev = out.clone();
            for (idx, o) in out.iter_mut().enumerate() {
                let k = (idx / st) % n;
                let base = idx - k * st;
                *o = (0..n)
                    .map(|m| {
                        let phase = sign * std::f64::consts::TAU * ((k * m) % n) as f64 / n as f64;
                        prev[base + m * st] * C::new(phase.cos(), phase.sin())
                    })
                    .sum();
            }
        }
        out
    }

    /// A solve with `r` packed and summed in the rows' pass has the bits of one with a
    /// pass of its own, in both precisions, 2D and 3D.
    #[test]
    fn fused_passes_give_the_bits_of_separate_ones() {
        for (n, dim) in [(64usize, 2usize), (16, 3)] {
            let len = n.pow(dim as u32);
            let offsets: Vec<Offset> = [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]]
                .into_iter()
                .map(Offset::from)
                .collect();
            let blocks = [
                [-4.0, 0.3, 0.1, -2.0],
                [1.0, -0.1, 0.05, 0.5],
                [1.1, -0.2, 0.0, 0.5],
                [0.9, 0.1, 0.02, 0.4],
                [1.0, 0.0, -0.03, 0.6],
            ];
            let r: Vec<f64> = (0..2 * len)
                .map(|i| (i as f64 * 0.37).sin() + 0.2)
                .collect();
            for precision in [Precision::Double, Precision::Single] {
                let mut c = Circulant::new(n, dim, precision);
                c.set_blocks(&offsets, &blocks);
                c.set_gamma(0.7);
                let solver = |c: &mut Circulant| match c.single.as_mut() {
                    Some(s) => s.fused,
                    None => c.double.fused,
                };
                assert!(solver(&mut c), "n {n} divides ELEMS");
                let mut fused = vec![0.0; 2 * len];
                c.solve(&r, &mut fused);
                c.double.fused = false;
                if let Some(s) = c.single.as_mut() {
                    s.fused = false;
                }
                let mut apart = vec![0.0; 2 * len];
                c.solve(&r, &mut apart);
                let same = fused
                    .iter()
                    .zip(&apart)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "n {n}, dim {dim}, {precision:?}");
                assert!(fused.iter().any(|v| *v != 0.0));
            }
        }
    }

    /// The tiled transform is the DFT on sides below, at and across the tile width (a
    /// last, narrower tile), in 2D and 3D, forward and inverse.
    #[test]
    fn transforms_are_the_dft_across_tiles() {
        for (n, dim) in [(3usize, 2usize), (32, 2), (40, 2), (5, 3), (35, 3)] {
            let len = n.pow(dim as u32);
            let field: Vec<C> = (0..len)
                .map(|i| C::new((i as f64 * 0.37).sin(), (i as f64 * 0.11).cos()))
                .collect();
            let mut t = Transforms::<f64>::new(n, dim);
            for forward in [true, false] {
                let mut got = field.clone();
                t.transform(&mut got, forward);
                let want = direct(&field, n, dim, forward);
                let err = got
                    .iter()
                    .zip(&want)
                    .map(|(a, b)| (a - b).norm())
                    .fold(0.0, f64::max);
                let scale = want.iter().map(|v| v.norm()).fold(0.0, f64::max);
                assert!(
                    err <= 1e-12 * scale,
                    "n {n}, dim {dim}, forward {forward}: {err:e}"
                );
            }
        }
    }
}
