//! The analytic Jacobian of MODEL.md section 5 on the sparse pattern of
//! [`crate::newton::pattern`], fixed by the neighbour graph.
//!
//! The values are assembled per Newton update ([`Model::jacobian`]) into compressed-column
//! storage, allocating nothing: per row particle, the pair partials of
//! [`crate::physics::pair`] chained with the points' derivatives with respect to `(x, U)`,
//! into one 2x2 block per coupling slot, then scattered into the value array.
//!
//! Unknowns are interleaved: `2 i` is `x_i`, `2 i + 1` is `U_i`.

use crate::error::Unphysical;
use crate::newton::pattern::ABSENT;
pub use crate::newton::pattern::{Pattern, Stencil};
use crate::physics::lattice::OffsetWeights;
use crate::physics::model::{by_terms, par_particles, Model, Scratch, Terms};
pub use crate::physics::pair::PointDerivs;
use crate::physics::pair::{pair_partials, Point};
use crate::physics::reduce::CHUNK;
use crate::physics::surface::mu_hat_coefficient;
use crate::physics::Params;
use rayon::prelude::*;

impl Pattern {
    /// `out = J v` from the blocks of the last [`Model::jacobian_blocks`] into `s`, in
    /// parallel over fixed row chunks (each row summed in slot order: thread-count
    /// independent). The bath heat rows are the sums of their members' bath derivatives.
    pub fn mul_blocks(&self, model: &Model, s: &JacScratch, v: &[f64], out: &mut [f64]) {
        let slots = self.slots();
        let n2 = 2 * model.particles();
        par_particles(&mut out[..n2], |i| {
            let (mut rx, mut ru) = (0.0, 0.0);
            let base = i * slots;
            let blocks = s.bsr[base..base + slots].iter();
            for (b, &col) in blocks.zip(&self.cols[base..base + slots]) {
                let (vx, vu) = (v[2 * col as usize], v[2 * col as usize + 1]);
                rx += b[0] * vx + b[2] * vu;
                ru += b[1] * vx + b[3] * vu;
            }
            [rx, ru]
        });
        for (b, bath) in model.baths().iter().enumerate() {
            let mut h = 0.0;
            if !bath.fixed {
                for (&i, d) in bath.members.iter().zip(&s.bath[b]) {
                    h += d[0] * v[2 * i as usize] + d[1] * v[2 * i as usize + 1];
                }
            }
            out[n2 + b] = h;
        }
    }
}

/// Scratch memory of a Jacobian assembly.
#[derive(Clone, Debug)]
pub struct JacScratch {
    /// The model's evaluation scratch.
    pub eval: Scratch,
    derivs: Vec<PointDerivs>,
    /// The Jacobian as 2x2 blocks `[xx, Ux, xU, UU]` per row particle and slot (assembly
    /// scratch only: empty for averaging).
    bsr: Vec<[f64; 4]>,
    /// Per penalty bath, per member: `d bath_i / d(x_i, U_i)`.
    bath: Vec<Vec<[f64; 2]>>,
    /// Averaging: per particle chunk, per slot, the sum of the chunk's blocks.
    partial: Vec<[f64; 4]>,
}

impl JacScratch {
    /// Scratch for assembling the Jacobian of `model` on `pattern`.
    pub fn new(model: &Model, pattern: &Pattern) -> Self {
        let mut s = Self::bare(model);
        s.bsr = vec![[0.0; 4]; model.particles() * pattern.slots()];
        s
    }

    /// Scratch for [`Model::averaged_blocks`] on `stencil` (no per-particle blocks).
    pub fn averaging(model: &Model, stencil: &Stencil) -> Self {
        let mut s = Self::bare(model);
        s.partial = vec![[0.0; 4]; model.particles().div_ceil(CHUNK) * stencil.slots()];
        s
    }

    /// Scratch for [`Model::block_sums_of_points`] on `stencil`, whose caller holds the
    /// points (a slab's model: its ghosts' `mu_hat` come from the neighbouring ranks): no
    /// evaluation scratch of its own.
    pub fn averaging_of_points(model: &Model, stencil: &Stencil) -> Self {
        let mut s = Self::averaging(model, stencil);
        s.eval.points = Vec::new();
        s
    }

    fn bare(model: &Model) -> Self {
        JacScratch {
            eval: model.scratch(),
            derivs: vec![PointDerivs::default(); model.extended_len()],
            bsr: Vec::new(),
            bath: model
                .baths()
                .iter()
                .map(|b| vec![[0.0; 2]; b.members.len()])
                .collect(),
            partial: Vec::new(),
        }
    }
}

impl Model {
    /// Assembles the Jacobian `d(dy/dt)/dy` at `y` into `values` (on `pattern`, which must
    /// be [`Pattern::new`] of this model). Allocates nothing.
    pub fn jacobian(
        &self,
        y: &[f64],
        pattern: &Pattern,
        values: &mut [f64],
        s: &mut JacScratch,
    ) -> Result<(), Unphysical> {
        self.jacobian_blocks(y, pattern.stencil(), s)?;
        let flat = s.bsr.as_flattened();
        values
            .par_iter_mut()
            .zip(pattern.source.par_iter())
            .for_each(|(v, &src)| {
                *v = if src == ABSENT {
                    0.0
                } else {
                    flat[src as usize]
                };
            });
        for (b, bath) in self.baths().iter().enumerate() {
            if bath.fixed {
                continue;
            }
            for (k, d) in s.bath[b].iter().enumerate() {
                let [ax, au] = pattern.aux[b][k];
                values[ax as usize] += d[0];
                values[au as usize] += d[1];
            }
        }
        Ok(())
    }

    /// The Jacobian at `y` as 2x2 blocks per row particle and slot of `stencil`, into
    /// `s` (sized by [`JacScratch::new`]), with the penalty baths' derivatives; in parallel
    /// over fixed particle chunks, bit-identical for any thread count.
    pub fn jacobian_blocks(
        &self,
        y: &[f64],
        stencil: &Stencil,
        s: &mut JacScratch,
    ) -> Result<(), Unphysical> {
        self.thermo_pass(y, &mut s.eval)?;
        self.point_derivs(y, &s.eval.points, &mut s.derivs);
        let slots = stencil.slots();
        assert_eq!(
            s.bsr.len(),
            slots * self.particles(),
            "scratch of this stencil"
        );
        let f = self.blocks_fn();
        let (pts, derivs) = (&s.eval.points, &s.derivs);
        let (g, coef) = (self.graph(), self.mu_hat_coefficient());
        let inv_mass = 1.0 / self.fluid().n_mol();
        s.bsr
            .par_chunks_mut(CHUNK * slots)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, blocks) in chunk.chunks_exact_mut(slots).enumerate() {
                    blocks.iter_mut().for_each(|b| *b = [0.0; 4]);
                    let i = c * CHUNK + k;
                    let row = Row {
                        weights: g.weights(),
                        mu_hat_coef: coef,
                        neighbours: g.neighbours(i),
                    };
                    f(&row, i, stencil, pts, derivs, blocks);
                    for b in blocks.iter_mut() {
                        // Row x_i is m dx_i/dt divided by m.
                        b[0] *= inv_mass;
                        b[2] *= inv_mass;
                    }
                }
            });
        // Baths: d/d(x_i, U_i) of rate (T* - T_i), in U_i's row and in the bath's heat row.
        let fl = self.fluid();
        for (b, bath) in self.baths().iter().enumerate() {
            if bath.fixed {
                continue;
            }
            for (k, &i) in bath.members.iter().enumerate() {
                let i = i as usize;
                let [dx, du] = bath.derivatives(fl, y[2 * i]);
                let own = &mut s.bsr[i * slots + stencil.self_slot()];
                own[1] += dx;
                own[3] += du;
                s.bath[b][k] = [dx, du];
            }
        }
        Ok(())
    }

    /// The lattice average over row particles of the Jacobian's 2x2 blocks at `y`, per slot
    /// of `stencil`, into `out` (the frozen-coefficient operator; baths left out). Needs no
    /// per-particle storage: the scalable preconditioner's set-up. Thread-count independent
    /// (chunk sums added in chunk order). It is [`Model::block_sums`] over every particle,
    /// scaled by [`Model::scale_block_sums`].
    pub fn averaged_blocks(
        &self,
        y: &[f64],
        stencil: &Stencil,
        s: &mut JacScratch,
        out: &mut [[f64; 4]],
    ) -> Result<(), Unphysical> {
        self.block_sums(y, stencil, s, 0..self.particles(), out)?;
        self.scale_block_sums(out);
        Ok(())
    }

    /// The sums over the row particles `rows` of the Jacobian's 2x2 blocks at `y`, per slot
    /// of `stencil`, into `out`, unscaled: summed per fixed chunk of particles in particle
    /// order, the chunks' sums added in chunk order. A rank holding a slab of particles
    /// sums its own; the ranks' sums added in rank order and scaled by
    /// [`Model::scale_block_sums`] are the lattice average to round-off.
    pub fn block_sums(
        &self,
        y: &[f64],
        stencil: &Stencil,
        s: &mut JacScratch,
        rows: std::ops::Range<usize>,
        out: &mut [[f64; 4]],
    ) -> Result<(), Unphysical> {
        self.thermo_pass(y, &mut s.eval)?;
        let pts = std::mem::take(&mut s.eval.points);
        self.block_sums_of_points(y, &pts, stencil, s, rows, out);
        s.eval.points = pts;
        Ok(())
    }

    /// [`Model::block_sums`] from the points `pts` of `y` already evaluated (every point the
    /// model reads, with `mu_hat` under surface tension: [`Model::thermo_pass`], and for a
    /// slab's model its ghosts' `mu_hat` from their owners). `y` and `pts` are the
    /// model's extended arrays; `rows` index its own particles (`0..particles()`: all of
    /// a slab's rows). Row `i`'s blocks read the points and their derivatives at `i` and
    /// at its neighbours within `h` only: the slots within `2h` of surface tension are
    /// reached through the kernel weights of `mu_hat` (per offset), not through any
    /// state beyond `h`. So a slab needs no halo beyond its `dy/dt`'s.
    pub fn block_sums_of_points(
        &self,
        y: &[f64],
        pts: &[Point],
        stencil: &Stencil,
        s: &mut JacScratch,
        rows: std::ops::Range<usize>,
        out: &mut [[f64; 4]],
    ) {
        self.point_derivs(y, pts, &mut s.derivs);
        let slots = stencil.slots();
        let n_t = self.particles();
        assert_eq!(
            s.partial.len(),
            slots * n_t.div_ceil(CHUNK),
            "averaging scratch"
        );
        let rows = rows.start.min(n_t)..rows.end.min(n_t);
        let f = self.blocks_fn();
        let derivs = &s.derivs;
        let (g, coef) = (self.graph(), self.mu_hat_coefficient());
        s.partial
            .par_chunks_mut(slots)
            .enumerate()
            .for_each(|(c, blocks)| {
                blocks.iter_mut().for_each(|b| *b = [0.0; 4]);
                let lo = (c * CHUNK).max(rows.start);
                for i in lo..((c + 1) * CHUNK).min(rows.end) {
                    let row = Row {
                        weights: g.weights(),
                        mu_hat_coef: coef,
                        neighbours: g.neighbours(i),
                    };
                    f(&row, i, stencil, pts, derivs, blocks);
                }
            });
        out.iter_mut().for_each(|b| *b = [0.0; 4]);
        for chunk in s.partial.chunks_exact(slots) {
            for (o, b) in out.iter_mut().zip(chunk) {
                for q in 0..4 {
                    o[q] += b[q];
                }
            }
        }
    }

    /// Block sums over every particle ([`Model::block_sums`]) made the lattice average:
    /// the x rows divided by the mass, everything by the number of particles of the
    /// lattice (all of them, for a slab's model too).
    pub fn scale_block_sums(&self, out: &mut [[f64; 4]]) {
        let inv_mass = 1.0 / self.fluid().n_mol();
        let w = 1.0 / self.lattice().len() as f64;
        for o in out.iter_mut() {
            o[0] *= inv_mass * w;
            o[1] *= w;
            o[2] *= inv_mass * w;
            o[3] *= w;
        }
    }

    fn blocks_fn(&self) -> BlocksFn {
        by_terms!(self.terms(), particle_blocks)
    }

    /// The derivatives with respect to `(x_i, U_i)` of the points `pts` of `y` (every
    /// point the model reads, ghosts included) into `derivs`, in parallel over fixed
    /// chunks.
    fn point_derivs(&self, y: &[f64], pts: &[Point], derivs: &mut [PointDerivs]) {
        let (f, tr) = (self.fluid(), self.transport());
        derivs
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, out) in chunk.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    *out = PointDerivs::new(f, tr, &pts[i], y[2 * i]);
                }
            });
    }
}

/// The Jacobian's 2x2 blocks per slot of `stencil` at the uniform state `(x, U)` of the
/// physics `p` (kernel weights `w`), the x rows divided by the mass: what
/// [`Model::averaged_blocks`] gives at a uniform state, without a model. They are the
/// blocks of one particle whose neighbours are all in the same state, so the same code
/// computes them (`particle_blocks` with every neighbour the particle itself).
pub fn uniform_blocks(
    p: &Params,
    w: &OffsetWeights,
    stencil: &Stencil,
    x: f64,
    u: f64,
) -> Result<Vec<[f64; 4]>, Unphysical> {
    let unphysical = || Unphysical {
        particle: 0,
        x,
        temperature: p.fluid.temperature(x, u),
    };
    let point = Point::new(&p.fluid, &p.transport, x, u).ok_or_else(unphysical)?;
    let derivs = PointDerivs::new(&p.fluid, &p.transport, &point, x);
    let same = vec![0u32; w.per()];
    let row = Row {
        weights: w,
        mu_hat_coef: mu_hat_coefficient(&p.fluid, &p.kernel, p.surface_tension),
        neighbours: &same,
    };
    let mut blocks = vec![[0.0; 4]; stencil.slots()];
    let f: BlocksFn = by_terms!(Terms::of(p), particle_blocks);
    f(&row, 0, stencil, &[point], &[derivs], &mut blocks);
    let inv_mass = 1.0 / p.fluid.n_mol();
    for b in blocks.iter_mut() {
        b[0] *= inv_mass;
        b[2] *= inv_mass;
    }
    Ok(blocks)
}

/// What the blocks of one row particle read of the lattice: the kernel per offset, the
/// factor of `mu_hat`, and the particle's neighbours in offset order.
struct Row<'a> {
    weights: &'a OffsetWeights,
    mu_hat_coef: f64,
    neighbours: &'a [u32],
}

type BlocksFn = fn(&Row, usize, &Stencil, &[Point], &[PointDerivs], &mut [[f64; 4]]);

/// Adds row particle `i`'s Jacobian blocks (unscaled: the x rows are `m dx/dt`) into
/// `blocks`, indexed by slot.
#[inline(always)]
fn particle_blocks<const ST: bool, const SR: bool>(
    around: &Row,
    i: usize,
    st: &Stencil,
    pts: &[Point],
    derivs: &[PointDerivs],
    blocks: &mut [[f64; 4]],
) {
    let g = around.weights;
    let per = g.per();
    let fs = g.f_sum();
    let (gf, gk) = (g.f(), g.k());
    let coef = around.mu_hat_coef;
    let pi = &pts[i];
    let di = &derivs[i];
    let mut g_mh = [0.0; 2];
    let row = around.neighbours;
    for mm in 0..per {
        let j = row[mm] as usize;
        let pp = pair_partials::<ST, SR>(pi, &pts[j], gk[mm]);
        let dj = &derivs[j];
        let (bs, bn) = (st.self_slot(), st.slot_nbr[mm]);
        for r in 0..2 {
            let (mut sx, mut su, mut nx, mut nu) = (0.0, 0.0, 0.0, 0.0);
            for q in 0..6 {
                sx += pp.di[r][q] * di.d[q][0];
                su += pp.di[r][q] * di.d[q][1];
                nx += pp.dj[r][q] * dj.d[q][0];
                nu += pp.dj[r][q] * dj.d[q][1];
            }
            blocks[bs][r] += sx;
            blocks[bs][2 + r] += su;
            blocks[bn][r] += nx;
            blocks[bn][2 + r] += nu;
        }
        if ST {
            // mu_hat_j = coef sum_l F_jl (x_j - x_l); d(J,E)/d mu_hat_j = -dmh_i.
            let h = [-pp.dmh_i[0] * coef, -pp.dmh_i[1] * coef];
            blocks[bn][0] += h[0] * fs;
            blocks[bn][1] += h[1] * fs;
            for l in 0..per {
                let sl = st.slot_pair[mm * per + l];
                let fl = gf[l];
                blocks[sl][0] -= h[0] * fl;
                blocks[sl][1] -= h[1] * fl;
            }
            g_mh[0] += pp.dmh_i[0] * coef;
            g_mh[1] += pp.dmh_i[1] * coef;
        }
    }
    if ST {
        // mu_hat_i = coef sum_k F_ik (x_i - x_k).
        let bs = st.self_slot();
        blocks[bs][0] += g_mh[0] * fs;
        blocks[bs][1] += g_mh[1] * fs;
        for mm in 0..per {
            let bn = st.slot_nbr[mm];
            let fk = gf[mm];
            blocks[bn][0] -= g_mh[0] * fk;
            blocks[bn][1] -= g_mh[1] * fk;
        }
    }
}
