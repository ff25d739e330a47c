//! The analytic Jacobian of MODEL.md section 5 on a sparse pattern fixed by the neighbour
//! graph.
//!
//! The pattern is built once per run ([`Pattern::new`]): row particle `i` couples to itself
//! and its neighbours within `h` through both unknowns, and, with surface tension only, to
//! the neighbours of its neighbours (within `2h`) through their mass fraction alone
//! (`mu_hat` reads `x`, not `U`). Nothing else is stored. The values are assembled per
//! Newton update ([`Model::jacobian`]) into compressed-column storage, allocating nothing.
//!
//! Unknowns are interleaved: `2 i` is `x_i`, `2 i + 1` is `U_i`.

use crate::error::Unphysical;
use crate::physics::lattice::Lattice;
use crate::physics::model::{Model, Point, Scratch, CHUNK};
use rayon::prelude::*;

/// Marks an entry the pattern does not hold (the `U` columns of particles beyond `h`).
const ABSENT: u32 = u32::MAX;

/// The compressed-column sparsity pattern of the Jacobian and the map from each particle's
/// coupling slots to positions in the value array.
///
/// Invariants (established by [`Pattern::new`]): row indices are sorted and unique within
/// each column; the diagonal is present; `position` holds, for every particle `i` and slot
/// `s`, the positions of `(x_i, x_k)`, `(U_i, x_k)`, `(x_i, U_k)`, `(U_i, U_k)` with
/// `k = i + offset(s)`, the last two `ABSENT` for slots beyond `h`.
#[derive(Clone, Debug)]
pub struct Pattern {
    stencil: Stencil,
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    position: Vec<[u32; 4]>,
    /// Column particle of row particle `i`, slot `s`: `cols[i * slots + s]`.
    cols: Vec<u32>,
    /// For each stored entry, its index in the flat block array `4 (i slots + s) + q`, or
    /// `ABSENT` for the bath heat rows.
    source: Vec<u32>,
    /// Per bath, per member: positions of `(q_b, x_i)` and `(q_b, U_i)`.
    aux: Vec<Vec<[u32; 2]>>,
    /// Fixed baths: per bath, per member, per slot: positions of `(q_b, x_k)`, `(q_b, U_k)`
    /// (the heat row reads every unknown the member's energy equation reads).
    aux_full: Vec<Vec<Vec<[u32; 2]>>>,
}

/// The coupling slots of one row particle: the lattice offsets its two equations read,
/// the same for every particle of the periodic lattice. Small (no per-particle storage):
/// what the matrix-free paths need of the pattern.
#[derive(Clone, Debug)]
pub struct Stencil {
    slots: usize,
    /// Slot of the particle itself.
    slot_self: usize,
    /// Slot of neighbour `m` (in graph order) of any particle.
    slot_nbr: Vec<usize>,
    /// Slot of neighbour `l` of neighbour `m`: `slot_pair[m * per + l]` (surface tension).
    slot_pair: Vec<usize>,
    /// Whether a slot is within `h` (both unknowns coupled) or only reached through `mu_hat`.
    full: Vec<bool>,
    reach_2h: bool,
    /// Lattice offset of each slot, reduced modulo n.
    keys: Vec<[i64; 3]>,
}

impl Stencil {
    /// The stencil of `model`: within `h`, or within `2h` when it has surface tension.
    pub fn new(model: &Model) -> Self {
        Self::with_reach(model, model.terms().surface_tension)
    }

    fn with_reach(model: &Model, reach_2h: bool) -> Self {
        let lat = model.lattice();
        let offs: Vec<[i64; 3]> = lat
            .offsets(model.kernel().h())
            .into_iter()
            .map(|o| o.0)
            .collect();
        // Slots keyed by the offset reduced modulo n, so that offsets meeting the same
        // particle on a small periodic lattice share one slot.
        let mut keys: Vec<[i64; 3]> = Vec::new();
        let mut full: Vec<bool> = Vec::new();
        let mut slot_of = |o: [i64; 3], is_full: bool, keys: &mut Vec<[i64; 3]>| -> usize {
            let k = canonical(lat, o);
            match keys.iter().position(|&q| q == k) {
                Some(s) => {
                    full[s] |= is_full;
                    s
                }
                None => {
                    keys.push(k);
                    full.push(is_full);
                    keys.len() - 1
                }
            }
        };
        let slot_self = slot_of([0, 0, 0], true, &mut keys);
        let slot_nbr: Vec<usize> = offs.iter().map(|&o| slot_of(o, true, &mut keys)).collect();
        let mut slot_pair = Vec::new();
        if reach_2h {
            for a in &offs {
                for b in &offs {
                    slot_pair.push(slot_of(
                        [a[0] + b[0], a[1] + b[1], a[2] + b[2]],
                        false,
                        &mut keys,
                    ));
                }
            }
        }
        Stencil {
            slots: keys.len(),
            slot_self,
            slot_nbr,
            slot_pair,
            full,
            reach_2h,
            keys,
        }
    }

    /// Column particle of slot `s` for row particle `i`.
    pub fn column(&self, lat: &Lattice, i: usize, s: usize) -> usize {
        let c = lat.coords(i);
        let k = self.keys[s];
        lat.index([c[0] as i64 + k[0], c[1] as i64 + k[1], c[2] as i64 + k[2]])
    }

    /// Coupled particles per row particle (including itself).
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// Slots within `h` (coupled through both unknowns).
    pub fn full_slots(&self) -> usize {
        self.full.iter().filter(|f| **f).count()
    }

    /// Whether slot `s` is within `h` (coupled through both unknowns).
    pub fn is_full(&self, s: usize) -> bool {
        self.full[s]
    }

    /// The slot of a particle itself.
    pub fn self_slot(&self) -> usize {
        self.slot_self
    }

    /// Lattice offset (reduced modulo `n`) of slot `s`.
    pub fn offset(&self, s: usize) -> [i64; 3] {
        self.keys[s]
    }

    /// Whether the stencil reaches `2h` (surface tension).
    pub fn reaches_2h(&self) -> bool {
        self.reach_2h
    }
}

impl Pattern {
    /// The pattern of `model`: within `h`, or within `2h` when it has surface tension.
    pub fn new(model: &Model) -> Self {
        Self::from_stencil(model, Stencil::new(model))
    }

    /// The pattern within `h` only, whatever the model (the preconditioner's part).
    pub fn within_h(model: &Model) -> Self {
        Self::from_stencil(model, Stencil::with_reach(model, false))
    }

    fn from_stencil(model: &Model, stencil: Stencil) -> Self {
        let lat = model.lattice();
        let g = model.graph();
        let n_t = lat.len();
        let slots = stencil.slots;
        let full = &stencil.full;
        let col_particle = |i: usize, s: usize| -> usize { stencil.column(lat, i, s) };
        debug_assert!(g.len() == n_t);
        // Entries per column, then sorted rows. Each bath adds a row (its heat q_b reads
        // x_i and U_i of its members) and a zero diagonal, so I - gamma J has all its diagonal.
        let n2 = 2 * n_t;
        let n = n2 + model.baths().len();
        let mut cols: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (b, bath) in model.baths().iter().enumerate() {
            for &i in &bath.members {
                cols[2 * i as usize].push(n2 + b);
                cols[2 * i as usize + 1].push(n2 + b);
                if bath.fixed {
                    for s in 0..slots {
                        let k = col_particle(i as usize, s);
                        cols[2 * k].push(n2 + b);
                        if full[s] {
                            cols[2 * k + 1].push(n2 + b);
                        }
                    }
                }
            }
            cols[n2 + b].push(n2 + b);
        }
        for i in 0..n_t {
            for s in 0..slots {
                let k = col_particle(i, s);
                cols[2 * k].push(2 * i);
                cols[2 * k].push(2 * i + 1);
                if full[s] {
                    cols[2 * k + 1].push(2 * i);
                    cols[2 * k + 1].push(2 * i + 1);
                }
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for c in cols.iter_mut() {
            c.sort_unstable();
            c.dedup();
            row_idx.extend_from_slice(c);
            col_ptr.push(row_idx.len());
        }
        let find = |r: usize, c: usize| -> u32 {
            let rows = &row_idx[col_ptr[c]..col_ptr[c + 1]];
            let k = rows.binary_search(&r).expect("entry in pattern");
            (col_ptr[c] + k) as u32
        };
        let mut position = Vec::with_capacity(n_t * slots);
        for i in 0..n_t {
            for s in 0..slots {
                let k = col_particle(i, s);
                position.push(if full[s] {
                    [
                        find(2 * i, 2 * k),
                        find(2 * i + 1, 2 * k),
                        find(2 * i, 2 * k + 1),
                        find(2 * i + 1, 2 * k + 1),
                    ]
                } else {
                    [find(2 * i, 2 * k), find(2 * i + 1, 2 * k), ABSENT, ABSENT]
                });
            }
        }
        assert!(
            row_idx.len() < ABSENT as usize,
            "Jacobian too large for 32-bit positions"
        );
        let aux = model
            .baths()
            .iter()
            .enumerate()
            .map(|(b, bath)| {
                bath.members
                    .iter()
                    .map(|&i| {
                        [
                            find(n2 + b, 2 * i as usize),
                            find(n2 + b, 2 * i as usize + 1),
                        ]
                    })
                    .collect()
            })
            .collect();
        let aux_full = model
            .baths()
            .iter()
            .enumerate()
            .map(|(b, bath)| {
                if !bath.fixed {
                    return Vec::new();
                }
                bath.members
                    .iter()
                    .map(|&i| {
                        (0..slots)
                            .map(|s| {
                                let k = col_particle(i as usize, s);
                                let u = if full[s] {
                                    find(n2 + b, 2 * k + 1)
                                } else {
                                    ABSENT
                                };
                                [find(n2 + b, 2 * k), u]
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let mut source = vec![ABSENT; row_idx.len()];
        for (b, p) in position.iter().enumerate() {
            for q in 0..4 {
                if p[q] != ABSENT {
                    source[p[q] as usize] = (4 * b + q) as u32;
                }
            }
        }
        let cols = (0..n_t * slots)
            .map(|b| col_particle(b / slots, b % slots) as u32)
            .collect();
        Pattern {
            stencil,
            n,
            col_ptr,
            row_idx,
            position,
            cols,
            source,
            aux,
            aux_full,
        }
    }

    /// The coupling slots.
    pub fn stencil(&self) -> &Stencil {
        &self.stencil
    }

    /// Fixed bath `b`, member `k`, slot `s`: positions of `(q_b, x)` and `(q_b, U)` of the
    /// slot's particle (`None` where not stored).
    pub fn heat_row_positions(&self, b: usize, k: usize, s: usize) -> [Option<usize>; 2] {
        self.aux_full[b][k][s].map(|p| (p != ABSENT).then_some(p as usize))
    }

    /// Bath `b`, member `k`: positions of `(q_b, x_i)` and `(q_b, U_i)`.
    pub fn heat_own_positions(&self, b: usize, k: usize) -> [usize; 2] {
        self.aux[b][k].map(|p| p as usize)
    }

    /// The slot of a particle itself.
    pub fn self_slot(&self) -> usize {
        self.stencil.slot_self
    }

    /// Lattice offset (reduced modulo `n`) of slot `s`.
    pub fn slot_offset(&self, s: usize) -> [i64; 3] {
        self.stencil.keys[s]
    }

    /// Positions in the value array of the 2x2 block of row particle `i`, slot `s`:
    /// `(x_i, x_k)`, `(U_i, x_k)`, `(x_i, U_k)`, `(U_i, U_k)`; `None` where not stored.
    pub fn block_positions(&self, i: usize, s: usize) -> [Option<usize>; 4] {
        self.position[i * self.stencil.slots + s].map(|p| (p != ABSENT).then_some(p as usize))
    }

    /// Order of the matrix, `2 N_T`.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Stored entries.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Column starts.
    pub fn col_ptr(&self) -> &[usize] {
        &self.col_ptr
    }

    /// Row indices, sorted within each column.
    pub fn row_idx(&self) -> &[usize] {
        &self.row_idx
    }

    /// Whether the pattern reaches `2h` (surface tension).
    pub fn reaches_2h(&self) -> bool {
        self.stencil.reach_2h
    }

    /// Coupled particles per row particle (including itself).
    pub fn slots(&self) -> usize {
        self.stencil.slots
    }

    /// Slots within `h` (coupled through both unknowns).
    pub fn full_slots(&self) -> usize {
        self.stencil.full_slots()
    }

    /// For each entry of `self`, its position in `sub`, or `None` where `sub` lacks it.
    /// Used to extract the within-`h` part of a `2h` Jacobian.
    pub fn restriction_to(&self, sub: &Pattern) -> Vec<Option<usize>> {
        let mut map = vec![None; self.nnz()];
        for c in 0..self.n {
            let sub_rows = &sub.row_idx[sub.col_ptr[c]..sub.col_ptr[c + 1]];
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                if let Ok(k) = sub_rows.binary_search(&self.row_idx[p]) {
                    map[p] = Some(sub.col_ptr[c] + k);
                }
            }
        }
        map
    }

    /// `out = J v` from the blocks of the last [`Model::jacobian_blocks`] into `s`, in
    /// parallel over fixed row chunks (each row summed in slot order: thread-count
    /// independent). The bath heat rows are the sums of their members' bath derivatives.
    pub fn mul_blocks(&self, model: &Model, s: &JacScratch, v: &[f64], out: &mut [f64]) {
        let slots = self.stencil.slots;
        let n2 = 2 * model.particles();
        out[..n2]
            .par_chunks_mut(2 * CHUNK)
            .enumerate()
            .for_each(|(c, o)| {
                for (k, oi) in o.chunks_exact_mut(2).enumerate() {
                    let i = c * CHUNK + k;
                    let (mut rx, mut ru) = (0.0, 0.0);
                    let base = i * slots;
                    for (b, &col) in s.bsr[base..base + slots]
                        .iter()
                        .zip(&self.cols[base..base + slots])
                    {
                        let (vx, vu) = (v[2 * col as usize], v[2 * col as usize + 1]);
                        rx += b[0] * vx + b[2] * vu;
                        ru += b[1] * vx + b[3] * vu;
                    }
                    oi[0] = rx;
                    oi[1] = ru;
                }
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

    /// `out = A v` for values `a` on this pattern.
    pub fn mul_vec(&self, a: &[f64], v: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (c, &vc) in v.iter().enumerate() {
            if vc == 0.0 {
                continue;
            }
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                out[self.row_idx[p]] += a[p] * vc;
            }
        }
    }

    /// Position of the diagonal entry of column `c`.
    pub fn diagonal(&self, c: usize) -> usize {
        let rows = &self.row_idx[self.col_ptr[c]..self.col_ptr[c + 1]];
        self.col_ptr[c] + rows.binary_search(&c).expect("diagonal in pattern")
    }
}

fn canonical(lat: &Lattice, o: [i64; 3]) -> [i64; 3] {
    let n = lat.n as i64;
    let z = if lat.dim == 3 { o[2].rem_euclid(n) } else { 0 };
    [o[0].rem_euclid(n), o[1].rem_euclid(n), z]
}

/// Derivatives of one particle's pair-loop quantities with respect to `(x_i, U_i)`:
/// rows `inv_t, mu_t, eps, a, b, c`.
#[derive(Clone, Copy, Debug, Default)]
pub struct PointDerivs {
    d: [[f64; 2]; 6],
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

    fn bare(model: &Model) -> Self {
        JacScratch {
            eval: model.scratch(),
            derivs: vec![PointDerivs::default(); model.particles()],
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

/// Partial derivatives of one pair's `(J, E)` (mass flux, energy-equation term) with respect
/// to the six point quantities of each end and their `mu_hat`.
struct PairPartials {
    /// `d(J, E) / d q_i` for `q = inv_t, mu_t, eps, a, b, c`.
    di: [[f64; 6]; 2],
    /// `d(J, E) / d q_j`.
    dj: [[f64; 6]; 2],
    /// `d(J, E) / d mu_hat_i` (the negative of `d / d mu_hat_j`).
    dmh_i: [f64; 2],
}

/// The partials of MODEL.md section 5's pair terms, differentiated by hand.
#[inline(always)]
fn pair_partials<const ST: bool, const SR: bool>(pi: &Point, pj: &Point, k: f64) -> PairPartials {
    let xq = pi.inv_t - pj.inv_t;
    let sig = pi.eps + pj.eps;
    let sum_inv = pi.inv_t + pj.inv_t;
    let dmh = if ST { pi.mu_hat - pj.mu_hat } else { 0.0 };
    let xj = -(pi.mu_t - pj.mu_t) + 0.5 * sig * xq - 0.5 * dmh * sum_inv;
    let carried = 0.5 * (sig - dmh);
    let a = pi.a + pj.a;
    let b = if SR { pi.b + pj.b } else { 0.0 };
    let c = pi.c + pj.c;
    let j = k * (a * xj + b * xq);
    // dXJ / d(inv_t_i, inv_t_j), d(mu_t_i, mu_t_j), d eps (both), d mu_hat_i.
    let dxj_ti = 0.5 * (sig - dmh);
    let dxj_tj = -0.5 * (sig + dmh);
    let dxj_eps = 0.5 * xq;
    let dxj_mhi = -0.5 * sum_inv;
    // J = K (A XJ + B XQ).
    let j_ti = k * (a * dxj_ti + b);
    let j_tj = k * (a * dxj_tj - b);
    let j_mu = k * a; // d/d mu_t_j; d/d mu_t_i is its negative
    let j_eps = k * a * dxj_eps;
    let j_a = k * xj;
    let j_b = if SR { k * xq } else { 0.0 };
    // Q = K (B XJ + C XQ).
    let q_ti = k * (b * dxj_ti + c);
    let q_tj = k * (b * dxj_tj - c);
    let q_mu = k * b;
    let q_eps = k * b * dxj_eps;
    let q_b = if SR { k * xj } else { 0.0 };
    let q_c = k * xq;
    // E = Q + carried J, carried = (sig - dmh)/2.
    let e = |qv: f64, jv: f64| qv + carried * jv;
    let di = [
        [j_ti, -j_mu, j_eps, j_a, j_b, 0.0],
        [
            e(q_ti, j_ti),
            e(-q_mu, -j_mu),
            e(q_eps, j_eps) + 0.5 * j,
            carried * j_a,
            e(q_b, j_b),
            q_c,
        ],
    ];
    let dj = [
        [j_tj, j_mu, j_eps, j_a, j_b, 0.0],
        [
            e(q_tj, j_tj),
            e(q_mu, j_mu),
            e(q_eps, j_eps) + 0.5 * j,
            carried * j_a,
            e(q_b, j_b),
            q_c,
        ],
    ];
    let dmh_i = if ST {
        let j_mh = k * a * dxj_mhi;
        let q_mh = k * b * dxj_mhi;
        [j_mh, q_mh + carried * j_mh - 0.5 * j]
    } else {
        [0.0, 0.0]
    };
    PairPartials { di, dj, dmh_i }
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
        self.point_derivs(y, s);
        let slots = stencil.slots;
        assert_eq!(
            s.bsr.len(),
            slots * self.particles(),
            "scratch of this stencil"
        );
        let f = self.blocks_fn();
        let (pts, derivs) = (&s.eval.points, &s.derivs);
        let inv_mass = 1.0 / self.fluid().n_mol;
        s.bsr
            .par_chunks_mut(CHUNK * slots)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, blocks) in chunk.chunks_exact_mut(slots).enumerate() {
                    blocks.iter_mut().for_each(|b| *b = [0.0; 4]);
                    f(self, c * CHUNK + k, stencil, pts, derivs, blocks);
                    for b in blocks.iter_mut() {
                        // Row x_i is m dx_i/dt divided by m.
                        b[0] *= inv_mass;
                        b[2] *= inv_mass;
                    }
                }
            });
        // Baths: d/d(x_i, U_i) of rate (T* - T_i), in U_i's row and in the bath's heat row.
        let fl = self.fluid();
        let t_u = 2.0 / (fl.dim as f64 * fl.n_mol);
        for (b, bath) in self.baths().iter().enumerate() {
            if bath.fixed {
                continue;
            }
            for (k, &i) in bath.members.iter().enumerate() {
                let i = i as usize;
                let x = y[2 * i];
                let t_x = (2.0 / fl.dim as f64)
                    * fl.n0
                    * fl.a
                    * (4.0 * fl.alpha * x - 2.0 * (fl.alpha + fl.delta));
                let (dx, du) = (-bath.rate * t_x, -bath.rate * t_u);
                let own = &mut s.bsr[i * slots + stencil.slot_self];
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
    /// (chunk sums added in chunk order).
    pub fn averaged_blocks(
        &self,
        y: &[f64],
        stencil: &Stencil,
        s: &mut JacScratch,
        out: &mut [[f64; 4]],
    ) -> Result<(), Unphysical> {
        self.thermo_pass(y, &mut s.eval)?;
        self.point_derivs(y, s);
        let slots = stencil.slots;
        let n_t = self.particles();
        assert_eq!(
            s.partial.len(),
            slots * n_t.div_ceil(CHUNK),
            "averaging scratch"
        );
        let f = self.blocks_fn();
        let (pts, derivs) = (&s.eval.points, &s.derivs);
        s.partial
            .par_chunks_mut(slots)
            .enumerate()
            .for_each(|(c, blocks)| {
                blocks.iter_mut().for_each(|b| *b = [0.0; 4]);
                for i in c * CHUNK..((c + 1) * CHUNK).min(n_t) {
                    f(self, i, stencil, pts, derivs, blocks);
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
        let inv_mass = 1.0 / self.fluid().n_mol;
        let w = 1.0 / n_t as f64;
        for o in out.iter_mut() {
            o[0] *= inv_mass * w;
            o[1] *= w;
            o[2] *= inv_mass * w;
            o[3] *= w;
        }
        Ok(())
    }

    fn blocks_fn(&self) -> BlocksFn {
        match (self.terms().surface_tension, self.terms().soret) {
            (false, false) => particle_blocks::<false, false>,
            (true, false) => particle_blocks::<true, false>,
            (false, true) => particle_blocks::<false, true>,
            (true, true) => particle_blocks::<true, true>,
        }
    }

    fn point_derivs(&self, y: &[f64], s: &mut JacScratch) {
        let f = self.fluid();
        let d = f.dim as f64;
        let (d0, s0, kappa) = self.transport();
        let t_u = 2.0 / (d * f.n_mol);
        let eps_x = -2.0 * f.alpha * f.n0 * f.a;
        let pts = &s.eval.points;
        s.derivs
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, out) in chunk.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    let p = &pts[i];
                    let x = y[2 * i];
                    let t = p.t;
                    let t_x =
                        (2.0 / d) * f.n0 * f.a * (4.0 * f.alpha * x - 2.0 * (f.alpha + f.delta));
                    let it2 = p.inv_t * p.inv_t;
                    let xx = x * (1.0 - x);
                    let dxx = 1.0 - 2.0 * x;
                    // T-derivatives, then the chain rule for x (through T and directly) and U.
                    let dq_dt = [
                        -it2,
                        -2.0 * p.eps * it2,
                        0.0,
                        d0 * xx,
                        2.0 * s0 * xx * t,
                        2.0 * kappa * t,
                    ];
                    let dq_dx_direct = [
                        0.0,
                        1.0 / xx + 2.0 * eps_x * p.inv_t,
                        eps_x,
                        d0 * dxx * t,
                        s0 * dxx * t * t,
                        0.0,
                    ];
                    for q in 0..6 {
                        out.d[q] = [dq_dx_direct[q] + dq_dt[q] * t_x, dq_dt[q] * t_u];
                    }
                }
            });
    }
}

type BlocksFn = fn(&Model, usize, &Stencil, &[Point], &[PointDerivs], &mut [[f64; 4]]);

/// Adds row particle `i`'s Jacobian blocks (unscaled: the x rows are `m dx/dt`) into
/// `blocks`, indexed by slot.
#[inline(always)]
fn particle_blocks<const ST: bool, const SR: bool>(
    m: &Model,
    i: usize,
    st: &Stencil,
    pts: &[Point],
    derivs: &[PointDerivs],
    blocks: &mut [[f64; 4]],
) {
    let g = m.graph();
    let per = g.per;
    let fs = g.f_sum;
    let coef = m.mu_hat_coefficient();
    let pi = &pts[i];
    let di = &derivs[i];
    let mut g_mh = [0.0; 2];
    let row = &g.cols[i * per..(i + 1) * per];
    for mm in 0..per {
        let j = row[mm] as usize;
        let pp = pair_partials::<ST, SR>(pi, &pts[j], g.k[mm]);
        let dj = &derivs[j];
        let (bs, bn) = (st.slot_self, st.slot_nbr[mm]);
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
                let fl = g.f[l];
                blocks[sl][0] -= h[0] * fl;
                blocks[sl][1] -= h[1] * fl;
            }
            g_mh[0] += pp.dmh_i[0] * coef;
            g_mh[1] += pp.dmh_i[1] * coef;
        }
    }
    if ST {
        // mu_hat_i = coef sum_k F_ik (x_i - x_k).
        let bs = st.slot_self;
        blocks[bs][0] += g_mh[0] * fs;
        blocks[bs][1] += g_mh[1] * fs;
        for mm in 0..per {
            let bn = st.slot_nbr[mm];
            let fk = g.f[mm];
            blocks[bn][0] -= g_mh[0] * fk;
            blocks[bn][1] -= g_mh[1] * fk;
        }
    }
}
