//! The pair loop of [`crate::physics::model`] as a lattice stencil (issue 27).
//!
//! On the regular lattice neighbour `m` of every particle sits at the same offset, so once
//! the per-particle quantities of a [`Point`](crate::physics::pair::Point) are laid out as a padded grid, structure of
//! arrays, with periodic ghost layers `r` deep around it (`r` the largest offset
//! component), neighbour `m` of particle `(ix, iy, iz)` is the grid cell at a fixed
//! distance `delta_m` in memory: no neighbour list is read, and a row's pairs at offset
//! `m` are contiguous loads that the compiler turns into SIMD lanes (AVX2 or AVX-512,
//! chosen at run time by [`pulp`], so one binary serves every node of a cluster:
//! [`crate::physics::simd`]).
//!
//! The bits are those of the neighbour-list loop: each particle's quantities come from
//! the same [`Point::new`](crate::physics::pair::Point::new), its `mu_hat` from [`crate::physics::surface::mu_hat`]'s sum
//! (the same operations over the same offsets, read from a padded grid of mass
//! fractions), its pair terms from the same operations in the same order (no fused
//! multiply-add: Rust does not contract), and its sums run over `m` in the graph's order.
//! Lanes are particles, never pairs.
//!
//! In 2D a pair of particles in different rows is computed once (`half.rs`): the lower
//! row's particle keeps its terms for the upper row's, which subtracts them in its own
//! place in its order, the same bits as computing them. In 3D each band of layers makes
//! its points into a ring of the `2 r + 1` layers that a layer's sums read (`layers`),
//! so the points are made and read while in cache and never go out to memory whole.
//!
//! Where it applies: the serial model of a whole lattice ([`crate::physics::model::Model`]
//! built by `with_terms`). A slab's model and the stochastic integrators' drift, which
//! read each particle's `Point` again after the sums, keep the neighbour list, as does
//! the Jacobian.
//!
//! Layout: padded row `p` (`iy + r` along `y`, plus `(iz + r) * (n + 2r)` in 3D) is one
//! block of [`FIELDS`] arrays of `n + 2r` values each, the fields in the order of the
//! `*_F` constants, so a thread fills a row's every field in one contiguous piece.

mod half;
mod points;

use crate::physics::bath::{add_bath_terms, HeldBath};
use crate::physics::lattice::{Graph, Lattice, Offset};
use crate::physics::simd::InstructionSet;
use crate::physics::thermo::Fluid;
use crate::physics::Transport;
use half::{half_row, halves, Half, Ring};
use points::{fill_row, padded_x};
use rayon::prelude::*;

/// Fields of a padded row.
pub const FIELDS: usize = 7;
const INV_T_F: usize = 0;
const MU_T_F: usize = 1;
const EPS_F: usize = 2;
const A_F: usize = 3;
const B_F: usize = 4;
const C_F: usize = 5;
const MU_HAT_F: usize = 6;

/// Particles of a row summed together: their sums live in registers and L1 across the
/// offsets.
const BLOCK: usize = 128;

/// The padded grid of one lattice and its neighbour offsets as distances in it.
#[derive(Clone, Debug)]
pub struct Stencil {
    /// Particles per side.
    n: usize,
    /// Ghost depth along every axis the lattice has.
    reach: usize,
    /// Padded row length `n + 2 r`.
    width: usize,
    /// Padded rows per layer `n + 2 r`.
    rows: usize,
    /// Ghost depth along `z` (`r` in 3D, 0 in 2D).
    reach_z: usize,
    /// Interior rows `n^(D-1)`.
    interior_rows: usize,
    /// Padded rows in all.
    padded_rows: usize,
    /// Per neighbour offset, in the graph's order: its distance in values.
    deltas: Vec<isize>,
    /// The same in the padded grid of mass fractions (one field) that `mu_hat` reads.
    x_deltas: Vec<isize>,
    /// Per ghost row: its padded row and the interior padded row it copies.
    ghost_rows: Vec<(usize, usize)>,
    /// In 2D, per slot `s` of a band's ring and per neighbour offset along or ahead: the
    /// distance in values from a cell of the row in slot `s` to its neighbour's cell (the
    /// ring wraps; an offset behind is read from the kept terms, not the ring).
    ring_deltas: Vec<isize>,
    /// Per padded row: the interior row (`iy + n iz`) whose values it holds.
    source: Vec<usize>,
    /// In 2D, the bands of rows that [`rhs`] sums with a ring of `r + 1` rows each
    /// (`None` in 3D, summed by bands of layers: [`layers`]).
    bands: Option<usize>,
    /// In 2D, per neighbour offset: how [`rhs`] finds its pair term ([`Half`]).
    half: Vec<Half>,
    /// In 2D, the offsets ahead (`dy > 0`), whose pair terms a row keeps.
    ahead: usize,
    /// Without kept pair terms (3D), per slot `s` of a band's ring of layers and per
    /// neighbour offset: the distance in values from a cell of a row of the layer in slot
    /// `s` to its neighbour's cell (the ring wraps).
    layer_deltas: Vec<isize>,
    /// Without kept pair terms, the bands of layers that [`rhs`] sums with a ring of
    /// [`Stencil::ring_layers`] layers each.
    layer_bands: usize,
    /// The instruction set the loops run in ([`InstructionSet`]; every one gives the same
    /// bits).
    arch: pulp::Arch,
}

impl Stencil {
    /// The stencil of `lattice` with the graph `graph`'s offsets (the serial graph: every
    /// particle's row, in lattice order).
    pub fn new(lattice: &Lattice, graph: &Graph) -> Self {
        let n = lattice.n;
        let offsets = graph.weights().offsets();
        let reach = (offsets.iter())
            .flat_map(|o| o.iter().map(|c| c.unsigned_abs() as usize))
            .max()
            .unwrap_or(0);
        let width = n + 2 * reach;
        let rows = width;
        let three = lattice.dim == 3;
        let reach_z = if three { reach } else { 0 };
        let layers = if three { n + 2 * reach } else { 1 };
        let block = (FIELDS * width) as isize;
        let delta = |o: &Offset, block: isize| {
            (o[1] as isize + rows as isize * o[2] as isize) * block + o[0] as isize
        };
        let deltas = offsets.iter().map(|o| delta(o, block)).collect();
        let x_deltas = offsets.iter().map(|o| delta(o, width as isize)).collect();
        let nz = if three { n } else { 1 };
        let ring = reach + 1;
        let ring_deltas = if three {
            Vec::new()
        } else {
            let slot = |s: isize| s.rem_euclid(ring as isize) * block;
            (0..ring as isize)
                .flat_map(|s| offsets.iter().map(move |o| (s, o)))
                .map(|(s, o)| slot(s + o[1] as isize) - slot(s) + o[0] as isize)
                .collect()
        };
        let (half, ahead) = halves(offsets, graph.k(), three);
        let ring_layers = 2 * reach_z + 1;
        let layer = rows as isize * block;
        let layer_slot = |s: isize| s.rem_euclid(ring_layers as isize) * layer;
        let layer_deltas = (0..ring_layers as isize)
            .flat_map(|s| offsets.iter().map(move |o| (s, o)))
            .map(|(s, o)| {
                layer_slot(s + o[2] as isize) - layer_slot(s)
                    + o[1] as isize * block
                    + o[0] as isize
            })
            .collect();
        let mut source = vec![0; rows * layers];
        let mut ghost_rows = Vec::new();
        for pz in 0..layers {
            for py in 0..rows {
                let (iy, iz) = (py as i64 - reach as i64, pz as i64 - reach_z as i64);
                let inside = (0..n as i64).contains(&iy) && (0..nz as i64).contains(&iz);
                let (sy, sz) = (iy.rem_euclid(n as i64), iz.rem_euclid(nz as i64));
                source[py + rows * pz] = sy as usize + n * sz as usize;
                if !inside {
                    let (sy, sz) = (iy.rem_euclid(n as i64), iz.rem_euclid(nz as i64));
                    let src = (sy as usize + reach) + rows * (sz as usize + reach_z);
                    ghost_rows.push((py + rows * pz, src));
                }
            }
        }
        Stencil {
            n,
            reach,
            width,
            rows,
            reach_z,
            interior_rows: n * nz,
            padded_rows: rows * layers,
            deltas,
            x_deltas,
            ghost_rows,
            ring_deltas,
            source,
            // Enough bands for every thread (their number does not change the bits), each
            // at least 16 r rows, so that refilling its ring's first 2 r rows costs little.
            bands: (!half.is_empty()).then(|| {
                let most = n / (16 * reach.max(1));
                (4 * rayon::current_num_threads()).min(most).max(1)
            }),
            // In 3D, bands of at least 8 r layers, so that making each band's first 2 r
            // layers twice (its own and its neighbour's) costs at most a quarter more points;
            // in 2D the one layer is the whole grid.
            layer_bands: if three {
                let most = n / (8 * reach.max(1));
                (2 * rayon::current_num_threads()).min(most).max(1)
            } else {
                1
            },
            layer_deltas,
            half,
            ahead,
            arch: pulp::Arch::new(),
        }
    }

    /// The instruction set the loops run in: the widest the processor has, unless set.
    pub fn instruction_set(&self) -> InstructionSet {
        InstructionSet::of(self.arch)
    }

    /// Runs the loops in `set` (the same bits in every set); false, and nothing changed,
    /// if the processor does not have it.
    pub fn set_instruction_set(&mut self, set: InstructionSet) -> bool {
        match set.arch() {
            Some(a) => {
                self.arch = a;
                true
            }
            None => false,
        }
    }

    /// Values of the scratch grid: the padded mass fractions that `mu_hat` reads, then
    /// [`FIELDS`] per cell of each band's ring of rows and its kept pair terms (2D), or of
    /// each band's ring of layers (3D).
    pub fn len(&self) -> usize {
        let cells = match self.bands {
            Some(b) => b * (FIELDS * self.ring_rows() + self.kept()),
            None => self.layer_bands * FIELDS * self.ring_layers() * self.rows,
        };
        (self.padded_rows + cells) * self.width
    }

    /// Layers of a band's ring without kept pair terms: the `2 r + 1` (3D) whose points a
    /// layer's sums read, or the one layer of a 2D lattice.
    fn ring_layers(&self) -> usize {
        2 * self.reach_z + 1
    }

    /// Rows of a band's ring (2D): the `r + 1` whose points a row's sums read (the row and
    /// those ahead of it; the terms behind are kept, [`Stencil::kept`]).
    fn ring_rows(&self) -> usize {
        self.reach + 1
    }

    /// Padded rows of a band's kept pair terms (2D): two per offset ahead (the flux and
    /// the energy term), for each of the `r + 1` rows that a row's sums read them from.
    fn kept(&self) -> usize {
        (self.reach + 1) * 2 * self.ahead
    }

    /// Never true: a lattice has a particle.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The interior row (`iy + n iz`) of padded row `p`, if it is one.
    fn interior(&self, p: usize) -> Option<usize> {
        let (py, pz) = (p % self.rows, p / self.rows);
        let iy = py.checked_sub(self.reach).filter(|&v| v < self.n)?;
        let nz = self.interior_rows / self.n;
        let iz = pz.checked_sub(self.reach_z).filter(|&v| v < nz)?;
        Some(iy + self.n * iz)
    }

    /// The padded row of interior row `r`.
    fn padded(&self, r: usize) -> usize {
        let (iy, iz) = (r % self.n, r / self.n);
        (iy + self.reach) + self.rows * (iz + self.reach_z)
    }
}

/// What the stencil's passes read beside the grid.
pub struct Context<'a> {
    /// The fluid.
    pub fluid: &'a Fluid,
    /// Its transport coefficients.
    pub transport: &'a Transport,
    /// The serial neighbour graph (its offsets' `F` and `K`).
    pub graph: &'a Graph,
    /// `mu_hat`'s coefficient.
    pub mu_hat_coef: f64,
    /// The baths.
    pub baths: &'a [HeldBath],
}

/// `dy/dt` of the state `y` into `dy`, by the stencil, `grid` ([`Stencil::len`] values) its
/// scratch: exactly the neighbour-list path's bits. False if a particle is unphysical
/// (`dy` is then partly written).
///
/// In 2D each band of rows is summed as its points are made: row `p + r`'s points go into
/// a ring of the `r + 1` rows that row `p`'s sums read, so that they are read from cache,
/// not memory (a band's first `2 r` rows are made by its neighbour band too). In 3D the
/// same holds for layers (`layers`): layer `p + r`'s points go into a ring of the
/// `2 r + 1` layers that layer `p`'s rows read, and a lattice's points never go out to
/// memory whole.
pub fn rhs<const ST: bool, const SR: bool>(
    st: &Stencil,
    cx: &Context,
    y: &[f64],
    grid: &mut [f64],
    dy: &mut [f64],
) -> bool {
    let (n, r, w) = (st.n, st.reach, st.width);
    let (xs, fields) = grid.split_at_mut(st.padded_rows * w);
    if ST {
        padded_x(st, y, xs);
    }
    let xs = &*xs;
    let Some(bands) = st.bands else {
        return layers::<ST, SR>(st, cx, y, xs, fields, dy);
    };
    let block = FIELDS * w;
    let ring_rows = st.ring_rows();
    let per_band = n.div_ceil(bands);
    let arch = st.arch;
    let physical = dy[..2 * n * n]
        .par_chunks_mut(2 * n * per_band)
        .zip(fields.par_chunks_mut((FIELDS * ring_rows + st.kept()) * w))
        .enumerate()
        .all(|(b, (dy, scratch))| {
            let (ring, kept) = scratch.split_at_mut(ring_rows * block);
            let slot = |p: usize| (p % ring_rows) * block;
            let first = st.padded(b * per_band);
            let rows = dy.len() / (2 * n);
            let mut next = first - r;
            // The band's first r rows keep pair terms that the band above also sums.
            for p in first - r..first + rows {
                while next <= p + r {
                    let row = &mut ring[slot(next)..slot(next) + block];
                    if !fill_row::<ST, SR>(st, cx, y, xs, arch, next, row) {
                        return false;
                    }
                    next += 1;
                }
                let offsets = st.deltas.len();
                let deltas = &st.ring_deltas[(p % ring_rows) * offsets..][..offsets];
                let out = p
                    .checked_sub(first)
                    .map(|q| &mut dy[2 * n * q..2 * n * (q + 1)]);
                let row = Ring {
                    grid: ring,
                    own: slot(p) + r,
                    deltas,
                };
                half_row::<ST, SR>(arch, cx, st, row, kept, p, out);
            }
            true
        });
    if physical {
        let t_of = |i: usize| cx.fluid.temperature(y[2 * i], y[2 * i + 1]);
        add_bath_terms(cx.baths, n * n, t_of, dy);
    }
    physical
}

/// The sums without kept pair terms (3D, or a 2D kernel whose offsets have no mirrors of
/// the same weight), band by band of layers: each band makes layer `p + r`'s points (every
/// padded row: [`fill_row`], the ghost rows copied) into its ring of
/// [`Stencil::ring_layers`] layers, then sums layer `p`'s rows from the ring, then the
/// baths' terms. A band's first `2 r` layers are made by the band below it too; the rows
/// of a layer are made and summed in parallel. False if a particle is unphysical (`dy` is
/// then partly written).
fn layers<const ST: bool, const SR: bool>(
    st: &Stencil,
    cx: &Context,
    y: &[f64],
    xs: &[f64],
    fields: &mut [f64],
    dy: &mut [f64],
) -> bool {
    let (n, r, w, rz) = (st.n, st.reach, st.width, st.reach_z);
    let block = FIELDS * w;
    let layer = st.rows * block;
    let ring_layers = st.ring_layers();
    let nz = st.interior_rows / n;
    let per_band = nz.div_ceil(st.layer_bands);
    let offsets = st.deltas.len();
    let arch = st.arch;
    let physical = dy[..2 * n * st.interior_rows]
        .par_chunks_mut(2 * n * n * per_band)
        .zip(fields.par_chunks_mut(ring_layers * layer))
        .enumerate()
        .all(|(b, (dy, ring))| {
            let slot = |pz: usize| (pz % ring_layers) * layer;
            let first = b * per_band + rz;
            let mut next = first - rz;
            for pz in first..first + dy.len() / (2 * n * n) {
                while next <= pz + rz {
                    let at = slot(next);
                    let made = &mut ring[at..at + layer];
                    let inside = made[r * block..(r + n) * block]
                        .par_chunks_mut(block)
                        .enumerate()
                        .all(|(iy, row)| {
                            let p = iy + r + st.rows * next;
                            fill_row::<ST, SR>(st, cx, y, xs, arch, p, row)
                        });
                    if !inside {
                        return false;
                    }
                    // The ghost rows along y: copies of the interior rows they hold (by the
                    // same periodic map as every padded row's, for any side).
                    for py in (0..r).chain(n + r..st.rows) {
                        let src = st.source[py + st.rows * next] % n + r;
                        made.copy_within(src * block..(src + 1) * block, py * block);
                    }
                    next += 1;
                }
                let deltas = &st.layer_deltas[(pz % ring_layers) * offsets..][..offsets];
                let ring = &*ring;
                let q = pz - first;
                dy[2 * n * n * q..2 * n * n * (q + 1)]
                    .par_chunks_mut(2 * n)
                    .enumerate()
                    .for_each(|(iy, out)| {
                        let own = slot(pz) + (iy + r) * block + r;
                        sum_row::<ST, SR>(arch, cx, ring, own, deltas, w, out);
                    });
            }
            true
        });
    if physical {
        let t_of = |i: usize| cx.fluid.temperature(y[2 * i], y[2 * i + 1]);
        add_bath_terms(cx.baths, n * st.interior_rows, t_of, dy);
    }
    physical
}

/// The sums of the row whose first particle's fields start at `own` in `grid` (padded rows
/// `w` long), its neighbours at distances `deltas`, into `out` ([`RowSums`]).
#[allow(clippy::too_many_arguments)]
fn sum_row<const ST: bool, const SR: bool>(
    arch: pulp::Arch,
    cx: &Context,
    grid: &[f64],
    own: usize,
    deltas: &[isize],
    w: usize,
    out: &mut [f64],
) {
    arch.dispatch(RowSums::<ST, SR> {
        grid,
        base: own,
        w,
        deltas,
        k: cx.graph.k(),
        inv_mass: 1.0 / cx.fluid.n_mol(),
        out,
    });
}

/// One row's sums, [`BLOCK`] particles at a time: for each offset in turn, each
/// particle's pair, exactly [`crate::physics::pair::pair_flux`]'s operations. A
/// [`pulp::WithSimd`], like [`MuHatRow`].
struct RowSums<'a, const ST: bool, const SR: bool> {
    grid: &'a [f64],
    base: usize,
    w: usize,
    deltas: &'a [isize],
    k: &'a [f64],
    inv_mass: f64,
    out: &'a mut [f64],
}

impl<const ST: bool, const SR: bool> pulp::WithSimd for RowSums<'_, ST, SR> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let RowSums {
            grid,
            base,
            w,
            deltas,
            k,
            inv_mass,
            out,
        } = self;
        row_sums::<ST, SR>(grid, base, w, deltas, k, inv_mass, out);
    }
}

/// The seven fields of [`BLOCK`] (or fewer) consecutive cells that a pair term reads.
struct Cells<'a> {
    inv_t: &'a [f64],
    mu_t: &'a [f64],
    eps: &'a [f64],
    a: &'a [f64],
    b: &'a [f64],
    c: &'a [f64],
    mu_hat: &'a [f64],
}

impl<'a> Cells<'a> {
    /// The `len` cells from `at` of the grid `grid` with padded rows `w` long.
    #[inline(always)]
    fn at(grid: &'a [f64], at: usize, w: usize, len: usize) -> Self {
        let field = |f: usize| &grid[at + f * w..at + f * w + len];
        Cells {
            inv_t: field(INV_T_F),
            mu_t: field(MU_T_F),
            eps: field(EPS_F),
            a: field(A_F),
            b: field(B_F),
            c: field(C_F),
            mu_hat: field(MU_HAT_F),
        }
    }
}

/// `(J, dU)` of lane `l`'s pair `(i, j)` with weight `kk`: exactly
/// [`crate::physics::pair::pair_flux`]'s operations in its order.
#[inline(always)]
fn pair_term<const ST: bool, const SR: bool>(
    i: &Cells,
    j: &Cells,
    l: usize,
    kk: f64,
) -> (f64, f64) {
    let (flux, heat, half_sig, half_dmh) = pair_parts::<ST, SR>(i, j, l, kk);
    let carried = if ST { half_sig - half_dmh } else { half_sig };
    (flux, heat + carried * flux)
}

/// The pair term's parts: `J`, the heat flux, `sigma / 2` and (under `ST`) `(mu_hat_i -
/// mu_hat_j) / 2`, by [`crate::physics::pair::pair_flux`]'s operations in its order.
///
/// Swapping `i` and `j` negates `J` and the heat flux exactly (each is a sum of products of
/// one difference of the pair's values, which changes sign, and of symmetric sums, which do
/// not, and IEEE rounding is symmetric about zero) and negates the half difference; the
/// energy term `heat + carried J` of the swapped pair is then `-(heat + (sigma / 2 + dmh /
/// 2) J)` of this one, to the bit ([`half`]'s kept terms).
#[inline(always)]
fn pair_parts<const ST: bool, const SR: bool>(
    i: &Cells,
    j: &Cells,
    l: usize,
    kk: f64,
) -> (f64, f64, f64, f64) {
    let xq = i.inv_t[l] - j.inv_t[l];
    let sig = i.eps[l] + j.eps[l];
    let half_sig = 0.5 * sig;
    let mut xj = -(i.mu_t[l] - j.mu_t[l]) + half_sig * xq;
    let mut half_dmh = 0.0;
    if ST {
        half_dmh = 0.5 * (i.mu_hat[l] - j.mu_hat[l]);
        xj -= half_dmh * (i.inv_t[l] + j.inv_t[l]);
    }
    let a = i.a[l] + j.a[l];
    let c = i.c[l] + j.c[l];
    let (flux, heat) = if SR {
        let b = i.b[l] + j.b[l];
        (kk * (a * xj + b * xq), kk * (b * xj + c * xq))
    } else {
        (kk * a * xj, kk * c * xq)
    };
    (flux, heat, half_sig, half_dmh)
}

#[inline(always)]
fn row_sums<const ST: bool, const SR: bool>(
    grid: &[f64],
    base: usize,
    w: usize,
    deltas: &[isize],
    k: &[f64],
    inv_mass: f64,
    out: &mut [f64],
) {
    let n = out.len() / 2;
    let mut x0 = 0;
    while x0 < n {
        let len = BLOCK.min(n - x0);
        let mut sj = [0.0f64; BLOCK];
        let mut se = [0.0f64; BLOCK];
        let own = base + x0;
        let i = Cells::at(grid, own, w, len);
        let far = |d: isize| (own as isize + d) as usize;
        let (sj, se) = (&mut sj[..len], &mut se[..len]);
        for (&d, &kk) in deltas.iter().zip(k) {
            let j = Cells::at(grid, far(d), w, len);
            for l in 0..len {
                let (flux, heat) = pair_term::<ST, SR>(&i, &j, l, kk);
                sj[l] += flux;
                se[l] += heat;
            }
        }
        for l in 0..len {
            out[2 * (x0 + l)] = sj[l] * inv_mass;
            out[2 * (x0 + l) + 1] = se[l];
        }
        x0 += len;
    }
}
