//! The Jacobian's sparsity pattern, fixed by the neighbour graph and built once per run.
//!
//! Row particle `i` couples to itself and its neighbours within `h` through both unknowns,
//! and, with surface tension only, to the neighbours of its neighbours (within `2h`)
//! through their mass fraction alone (`mu_hat` reads `x`, not `U`). Nothing else is stored.
//!
//! Unknowns are interleaved: `2 i` is `x_i`, `2 i + 1` is `U_i`; each bath adds its heat.

use crate::physics::lattice::{Lattice, Offset};
use crate::physics::model::Model;

/// Marks an entry the pattern does not hold (the `U` columns of particles beyond `h`).
pub(super) const ABSENT: u32 = u32::MAX;

/// The coupling slots of one row particle: the lattice offsets its two equations read,
/// the same for every particle of the periodic lattice. Small (no per-particle storage):
/// what the matrix-free paths need of the pattern.
#[derive(Clone, Debug)]
pub struct Stencil {
    /// Slot of the particle itself.
    slot_self: usize,
    /// Slot of neighbour `m` (in graph order) of any particle.
    pub(super) slot_nbr: Vec<usize>,
    /// Slot of neighbour `l` of neighbour `m`: `slot_pair[m * per + l]` (surface tension).
    pub(super) slot_pair: Vec<usize>,
    /// Whether a slot is within `h` (both unknowns coupled) or only reached through `mu_hat`.
    full: Vec<bool>,
    reach_2h: bool,
    /// Lattice offset of each slot, reduced modulo n.
    keys: Vec<Offset>,
}

impl Stencil {
    /// The stencil of `model`: within `h`, or within `2h` when it has surface tension.
    pub fn new(model: &Model) -> Self {
        Self::of(
            model.lattice(),
            model.kernel().h(),
            model.terms().surface_tension,
        )
    }

    /// The stencil of a lattice whose kernel reaches `h`, to `2h` if `reach_2h`: what
    /// [`Stencil::new`] gives for a model of this lattice, without the model.
    pub fn of(lat: &Lattice, h: f64, reach_2h: bool) -> Self {
        let offs: Vec<Offset> = lat.offsets(h).into_iter().map(|o| o.0).collect();
        // Slots keyed by the offset reduced modulo n, so that offsets meeting the same
        // particle on a small periodic lattice share one slot.
        let mut keys: Vec<Offset> = Vec::new();
        let mut full: Vec<bool> = Vec::new();
        let mut slot_of = |o: Offset, is_full: bool| -> usize {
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
        let slot_self = slot_of(Offset::zeros(), true);
        let slot_nbr: Vec<usize> = offs.iter().map(|&o| slot_of(o, true)).collect();
        let mut slot_pair = Vec::new();
        if reach_2h {
            for a in &offs {
                for b in &offs {
                    slot_pair.push(slot_of(a + b, false));
                }
            }
        }
        Stencil {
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
        lat.neighbour(i, &self.keys[s])
    }

    /// Coupled particles per row particle (including itself).
    pub fn slots(&self) -> usize {
        self.keys.len()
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
    pub fn offset(&self, s: usize) -> Offset {
        self.keys[s]
    }

    /// The lattice offsets (reduced modulo `n`) of all slots, in slot order.
    pub fn offsets(&self) -> &[Offset] {
        &self.keys
    }

    /// Whether the stencil reaches `2h` (surface tension).
    pub fn reaches_2h(&self) -> bool {
        self.reach_2h
    }
}

fn canonical(lat: &Lattice, o: Offset) -> Offset {
    let n = lat.n as i64;
    let z = if lat.dim == 3 { o.z.rem_euclid(n) } else { 0 };
    Offset::new(o.x.rem_euclid(n), o.y.rem_euclid(n), z)
}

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
    pub(super) cols: Vec<u32>,
    /// For each stored entry, its index in the flat block array `4 (i slots + s) + q`, or
    /// `ABSENT` for the bath heat rows.
    pub(super) source: Vec<u32>,
    /// Per bath, per member: positions of `(q_b, x_i)` and `(q_b, U_i)`.
    pub(super) aux: Vec<Vec<[u32; 2]>>,
    /// Fixed baths: per bath, per member, per slot: positions of `(q_b, x_k)`, `(q_b, U_k)`
    /// (the heat row reads every unknown the member's energy equation reads).
    aux_full: Vec<Vec<Vec<[u32; 2]>>>,
}

/// Rows of each column: the particles' blocks, then, per bath, its heat row (which reads
/// `x_i` and `U_i` of its members, and for a fixed bath everything their energy equation
/// reads) and a zero diagonal, so that `I - gamma J` has all its diagonal. Sorted, unique.
fn column_rows(model: &Model, stencil: &Stencil, cols: &[u32]) -> Vec<Vec<usize>> {
    let slots = stencil.slots();
    let full = &stencil.full;
    let n2 = 2 * model.particles();
    let mut rows: Vec<Vec<usize>> = vec![Vec::new(); n2 + model.baths().len()];
    for (b, bath) in model.baths().iter().enumerate() {
        for &i in &bath.members {
            let i = i as usize;
            rows[2 * i].push(n2 + b);
            rows[2 * i + 1].push(n2 + b);
            if bath.fixed {
                for s in 0..slots {
                    let k = cols[i * slots + s] as usize;
                    rows[2 * k].push(n2 + b);
                    if full[s] {
                        rows[2 * k + 1].push(n2 + b);
                    }
                }
            }
        }
        rows[n2 + b].push(n2 + b);
    }
    for i in 0..model.particles() {
        for s in 0..slots {
            let k = cols[i * slots + s] as usize;
            rows[2 * k].push(2 * i);
            rows[2 * k].push(2 * i + 1);
            if full[s] {
                rows[2 * k + 1].push(2 * i);
                rows[2 * k + 1].push(2 * i + 1);
            }
        }
    }
    for c in rows.iter_mut() {
        c.sort_unstable();
        c.dedup();
    }
    rows
}

impl Pattern {
    /// The pattern of `model`: within `h`, or within `2h` when it has surface tension.
    pub fn new(model: &Model) -> Self {
        Self::from_stencil(model, Stencil::new(model))
    }

    /// The pattern within `h` only, whatever the model (the preconditioner's part).
    pub fn within_h(model: &Model) -> Self {
        Self::from_stencil(
            model,
            Stencil::of(model.lattice(), model.kernel().h(), false),
        )
    }

    fn from_stencil(model: &Model, stencil: Stencil) -> Self {
        let lat = model.lattice();
        let n_t = lat.len();
        debug_assert!(model.graph().len() == n_t);
        let slots = stencil.slots();
        let cols: Vec<u32> = (0..n_t * slots)
            .map(|b| stencil.column(lat, b / slots, b % slots) as u32)
            .collect();
        let rows = column_rows(model, &stencil, &cols);
        let mut col_ptr = Vec::with_capacity(rows.len() + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for c in &rows {
            row_idx.extend_from_slice(c);
            col_ptr.push(row_idx.len());
        }
        assert!(
            row_idx.len() < ABSENT as usize,
            "Jacobian too large for 32-bit positions"
        );
        let mut p = Pattern {
            n: rows.len(),
            col_ptr,
            row_idx,
            position: Vec::new(),
            cols,
            source: Vec::new(),
            aux: Vec::new(),
            aux_full: Vec::new(),
            stencil,
        };
        p.position = p.block_map();
        p.aux = p.heat_own_map(model);
        p.aux_full = p.heat_row_map(model);
        p.source = vec![ABSENT; p.nnz()];
        for (b, pos) in p.position.iter().enumerate() {
            for q in 0..4 {
                if pos[q] != ABSENT {
                    p.source[pos[q] as usize] = (4 * b + q) as u32;
                }
            }
        }
        p
    }

    /// Position of entry `(r, c)`, which the pattern holds.
    fn find(&self, r: usize, c: usize) -> u32 {
        let rows = &self.row_idx[self.col_ptr[c]..self.col_ptr[c + 1]];
        let k = rows.binary_search(&r).expect("entry in pattern");
        (self.col_ptr[c] + k) as u32
    }

    /// Position of `(x or U of row particle, x or U of slot particle)` per particle, slot.
    fn block_map(&self) -> Vec<[u32; 4]> {
        let full = &self.stencil.full;
        (0..self.cols.len())
            .map(|b| {
                let (i, s, k) = (b / full.len(), b % full.len(), self.cols[b] as usize);
                if full[s] {
                    [
                        self.find(2 * i, 2 * k),
                        self.find(2 * i + 1, 2 * k),
                        self.find(2 * i, 2 * k + 1),
                        self.find(2 * i + 1, 2 * k + 1),
                    ]
                } else {
                    [
                        self.find(2 * i, 2 * k),
                        self.find(2 * i + 1, 2 * k),
                        ABSENT,
                        ABSENT,
                    ]
                }
            })
            .collect()
    }

    /// Per bath, per member `i`: positions of `(q_b, x_i)`, `(q_b, U_i)`.
    fn heat_own_map(&self, model: &Model) -> Vec<Vec<[u32; 2]>> {
        let n2 = 2 * model.particles();
        let baths = model.baths().iter().enumerate();
        baths
            .map(|(b, bath)| {
                let members = bath.members.iter().map(|&i| i as usize);
                members
                    .map(|i| [self.find(n2 + b, 2 * i), self.find(n2 + b, 2 * i + 1)])
                    .collect()
            })
            .collect()
    }

    /// Fixed baths, per member, per slot: positions of `(q_b, x_k)`, `(q_b, U_k)`.
    fn heat_row_map(&self, model: &Model) -> Vec<Vec<Vec<[u32; 2]>>> {
        let n2 = 2 * model.particles();
        let slots = self.stencil.slots();
        let full = &self.stencil.full;
        let row = |b: usize, i: usize| -> Vec<[u32; 2]> {
            (0..slots)
                .map(|s| {
                    let k = self.cols[i * slots + s] as usize;
                    let u = if full[s] {
                        self.find(n2 + b, 2 * k + 1)
                    } else {
                        ABSENT
                    };
                    [self.find(n2 + b, 2 * k), u]
                })
                .collect()
        };
        let baths = model.baths().iter().enumerate();
        baths
            .map(|(b, bath)| match bath.fixed {
                false => Vec::new(),
                true => bath.members.iter().map(|&i| row(b, i as usize)).collect(),
            })
            .collect()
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

    /// Positions in the value array of the 2x2 block of row particle `i`, slot `s`:
    /// `(x_i, x_k)`, `(U_i, x_k)`, `(x_i, U_k)`, `(U_i, U_k)`; `None` where not stored.
    pub fn block_positions(&self, i: usize, s: usize) -> [Option<usize>; 4] {
        self.position[i * self.stencil.slots() + s].map(|p| (p != ABSENT).then_some(p as usize))
    }

    /// Order of the matrix, `2 N_T` plus one heat unknown per bath.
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
        self.stencil.slots()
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

    /// The positions of the diagonal entries of all columns.
    pub fn diagonals(&self) -> Vec<usize> {
        (0..self.n).map(|c| self.diagonal(c)).collect()
    }
}
