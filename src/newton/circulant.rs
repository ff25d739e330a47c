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

use crate::error::Unphysical;
use crate::newton::jacobian::JacScratch;
use crate::newton::pattern::Stencil;
use crate::physics::lattice::Offset;
use crate::physics::model::Model;
use nalgebra::Matrix2;
use rayon::prelude::*;
use rustfft::num_complex::Complex64 as C;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Parallel work items of one transform pass (a fixed split: FFT lines are independent,
/// so the result does not depend on the number of threads either way).
const TASKS: usize = 16;

/// Entries per parallel chunk of the element-wise passes.
const ELEMS: usize = 4096;

/// `P^-1` for `P = I - gamma J_avg` on an `n^D` periodic lattice.
pub struct Circulant {
    n: usize,
    dim: usize,
    len: usize,
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
    /// Per task: rustfft's scratch.
    fft_scratch: Vec<Vec<C>>,
    /// The field with a strided axis gathered into contiguous lines.
    lines: Vec<C>,
    /// The packed field and its transform.
    z: Vec<C>,
    w: Vec<C>,
    /// `S(k)` per wavevector: rows `(x, U)` of the equations, columns `(x, U)` of the
    /// unknowns (stored column-major, `[xx, Ux, xU, UU]` like the blocks).
    symbol: Vec<Matrix2<C>>,
    /// `(I - gamma S(k))^-1` per wavevector.
    inverse: Vec<Matrix2<C>>,
    gamma: f64,
    /// Wavevectors where `I - gamma S(k)` was too close to singular and the identity was
    /// used instead (reported; a growing mode with `gamma lambda` near 1).
    pub singular_modes: usize,
}

impl Circulant {
    /// Plans the FFTs of an `n^dim` lattice (`dim` 2 or 3). Allocates all memory once.
    pub fn new(n: usize, dim: usize) -> Self {
        let mut planner = FftPlanner::new();
        let fwd = planner.plan_fft_forward(n);
        let inv = planner.plan_fft_inverse(n);
        let len = n.pow(dim as u32);
        let scratch = fwd
            .get_inplace_scratch_len()
            .max(inv.get_inplace_scratch_len());
        Circulant {
            n,
            dim,
            len,
            fwd,
            inv,
            fft_scratch: vec![vec![C::default(); scratch]; TASKS],
            lines: vec![C::default(); len],
            z: vec![C::default(); len],
            w: vec![C::default(); len],
            symbol: vec![Matrix2::zeros(); len],
            inverse: vec![Matrix2::zeros(); len],
            gamma: f64::NAN,
            singular_modes: 0,
        }
    }

    /// Sets the symbol from averaged blocks `blocks[s]` at lattice offsets `offsets[s]`
    /// (reduced modulo `n`): `S(k) = sum_s B_s e^{+i k.o_s}`, itself an unnormalised
    /// inverse FFT of the blocks placed on the lattice.
    pub fn set_blocks(&mut self, offsets: &[Offset], blocks: &[[f64; 4]]) {
        let n = self.n as i64;
        for q in 0..4 {
            self.z.iter_mut().for_each(|c| *c = C::default());
            for (o, b) in offsets.iter().zip(blocks) {
                let w = |k: i64| k.rem_euclid(n) as usize;
                let idx = w(o[0]) + self.n * (w(o[1]) + self.n * w(o[2]));
                self.z[idx].re += b[q];
            }
            let mut z = std::mem::take(&mut self.z);
            self.transform(&mut z, false);
            for (s, v) in self.symbol.iter_mut().zip(&z) {
                s[q] = *v;
            }
            self.z = z;
        }
        self.gamma = f64::NAN;
    }

    /// Forms `(I - gamma S(k))^-1` for every wavevector (`O(N)`, no FFT).
    pub fn set_gamma(&mut self, gamma: f64) {
        self.gamma = gamma;
        let mut singular = 0;
        let one = C::new(1.0, 0.0);
        for (s, inv) in self.symbol.iter().zip(self.inverse.iter_mut()) {
            let m = Matrix2::new(
                one - s.m11 * gamma,
                -s.m12 * gamma,
                -s.m21 * gamma,
                one - s.m22 * gamma,
            );
            let det = m.determinant();
            let scale = m.iter().fold(0.0f64, |a, z| a.max(z.norm()));
            if det.norm() > 1e-12 * scale * scale {
                // The adjugate over the determinant.
                let r = det.inv();
                *inv = Matrix2::new(m.m22 * r, -m.m12 * r, -m.m21 * r, m.m11 * r);
            } else {
                singular += 1;
                *inv = Matrix2::identity();
            }
        }
        self.singular_modes = singular;
    }

    /// The `gamma` of the current inverse (NaN before the first [`Circulant::set_gamma`]).
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// `out = P^-1 r` for the first `2 N` unknowns; the rest (bath heats) are copied.
    pub fn solve(&mut self, r: &[f64], out: &mut [f64]) {
        let len = self.len;
        self.z
            .par_chunks_mut(ELEMS)
            .zip(r[..2 * len].par_chunks(2 * ELEMS))
            .for_each(|(z, r)| {
                for (z, r) in z.iter_mut().zip(r.chunks_exact(2)) {
                    *z = C::new(r[0], r[1]);
                }
            });
        let mut z = std::mem::take(&mut self.z);
        self.transform(&mut z, true);
        let n = self.n;
        let three = self.dim == 3;
        let inverse = &self.inverse;
        let zr = &z;
        self.w.par_chunks_mut(ELEMS).enumerate().for_each(|(c, w)| {
            for (q, wk) in w.iter_mut().enumerate() {
                let k = c * ELEMS + q;
                let (kx, ky, kz) = (k % n, (k / n) % n, k / (n * n));
                let mz = if three { (n - kz) % n } else { 0 };
                let mk = (n - kx) % n + n * ((n - ky) % n + n * mz);
                let (zk, zm) = (zr[k], zr[mk].conj());
                // The transforms of the real fields x and U, separated.
                let xh = (zk + zm) * 0.5;
                let uh = (zk - zm) * C::new(0.0, -0.5);
                let m = &inverse[k];
                let wx = m.m11 * xh + m.m12 * uh;
                let wu = m.m21 * xh + m.m22 * uh;
                *wk = wx + C::new(0.0, 1.0) * wu;
            }
        });
        self.z = z;
        let mut w = std::mem::take(&mut self.w);
        self.transform(&mut w, false);
        let scale = 1.0 / len as f64;
        out[..2 * len]
            .par_chunks_mut(2 * ELEMS)
            .zip(w.par_chunks(ELEMS))
            .for_each(|(o, w)| {
                for (o, v) in o.chunks_exact_mut(2).zip(w) {
                    o[0] = v.re * scale;
                    o[1] = v.im * scale;
                }
            });
        self.w = w;
        out[2 * len..].copy_from_slice(&r[2 * len..]);
    }

    /// In-place multidimensional FFT (unnormalised), forward (`e^{-i}`) or inverse: along
    /// each axis, the lines are made contiguous (a parallel gather), transformed in
    /// parallel, and gathered back.
    fn transform(&mut self, data: &mut [C], forward: bool) {
        let fft = if forward { &self.fwd } else { &self.inv };
        let n = self.n;
        let per_task = (self.len / n).div_ceil(TASKS) * n;
        let lines_fft = |buf: &mut [C], scratch: &mut [Vec<C>]| {
            buf.par_chunks_mut(per_task)
                .zip(scratch.par_iter_mut())
                .for_each(|(b, s)| fft.process_with_scratch(b, s));
        };
        // Axis 0 is contiguous: every run of n is one line.
        lines_fft(data, &mut self.fft_scratch);
        for axis in 1..self.dim {
            let st = n.pow(axis as u32);
            // Element idx = outer (n st) + m st + inner lies on line outer st + inner at m.
            let src: &[C] = data;
            self.lines
                .par_chunks_mut(n)
                .enumerate()
                .for_each(|(line, out)| {
                    let base = (line / st) * st * n + line % st;
                    for (m, o) in out.iter_mut().enumerate() {
                        *o = src[base + m * st];
                    }
                });
            lines_fft(&mut self.lines, &mut self.fft_scratch);
            let lines = &self.lines;
            // Row r = outer n + m of `data` holds entry m of the st lines outer st + inner.
            data.par_chunks_mut(st).enumerate().for_each(|(r, row)| {
                let (outer, m) = (r / n, r % n);
                for (inner, o) in row.iter_mut().enumerate() {
                    *o = lines[(outer * st + inner) * n + m];
                }
            });
        }
    }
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
    /// The preconditioner of `model` (its stencil reaches `2h` with surface tension): all
    /// memory allocated once, the FFTs planned.
    pub fn new(model: &Model) -> Self {
        let stencil = Stencil::new(model);
        let lat = model.lattice();
        FftPreconditioner {
            scratch: JacScratch::averaging(model, &stencil),
            blocks: vec![[0.0; 4]; stencil.slots()],
            circulant: Circulant::new(lat.n, lat.dim),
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
