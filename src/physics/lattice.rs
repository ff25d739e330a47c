//! The periodic lattice and its fixed neighbour graph (MODEL.md section 2).
//!
//! Particle `(i_x, i_y[, i_z])` sits at `(i_x dl, i_y dl[, i_z dl])` in `[0, L)^D`, with
//! index `i = i_x + n i_y (+ n^2 i_z)`. Distances are minimum-image. The graph holds the
//! ordered pairs `i != j` with `r_ij < h`, in compressed rows, built once per run.

use crate::parallel::blocks::Blocks;
use crate::physics::kernel::Lucy;
use nalgebra::Vector3;

/// A lattice offset `(dx, dy, dz)` in units of the spacing (`dz = 0` in 2D).
pub type Offset = Vector3<i64>;

/// A regular periodic lattice of `n^D` particles in a box of side `L`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lattice {
    /// Space dimension, 2 or 3.
    pub dim: usize,
    /// Particles per side `n`.
    pub n: usize,
    /// Box side `L`.
    pub side: f64,
}

impl Lattice {
    /// Number of particles `N_T = n^D`.
    pub fn len(&self) -> usize {
        self.n.pow(self.dim as u32)
    }

    /// Always false: a validated lattice has at least one particle.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Lattice spacing `dl = L / n`.
    pub fn spacing(&self) -> f64 {
        self.side / self.n as f64
    }

    /// Particle volume `V = L^D / N_T` (exact on the lattice).
    pub fn volume(&self) -> f64 {
        self.side.powi(self.dim as i32) / self.len() as f64
    }

    /// Integer coordinates of particle `i`.
    pub fn coords(&self, i: usize) -> [usize; 3] {
        let n = self.n;
        match self.dim {
            2 => [i % n, i / n, 0],
            _ => [i % n, (i / n) % n, i / (n * n)],
        }
    }

    /// Index of the particle at integer coordinates `c`, wrapped periodically.
    pub fn index(&self, c: [i64; 3]) -> usize {
        let n = self.n as i64;
        let w = |k: i64| k.rem_euclid(n) as usize;
        match self.dim {
            2 => w(c[0]) + self.n * w(c[1]),
            _ => w(c[0]) + self.n * (w(c[1]) + self.n * w(c[2])),
        }
    }

    /// Index of the particle at offset `o` from particle `i`, wrapped periodically.
    pub fn neighbour(&self, i: usize, o: &Offset) -> usize {
        let c = self.coords(i).map(|v| v as i64);
        let at = Offset::from(c) + o;
        self.index(at.into())
    }

    /// Position of particle `i` in the box.
    pub fn position(&self, i: usize) -> [f64; 3] {
        let c = self.coords(i);
        let dl = self.spacing();
        [c[0] as f64 * dl, c[1] as f64 * dl, c[2] as f64 * dl]
    }

    /// The lattice offsets `(dx, dy, dz)` (in units of `dl`) with `0 < r < h`, and their `r`.
    ///
    /// Requires `h < L/2` (validated), so every offset reaches a distinct particle.
    pub fn offsets(&self, h: f64) -> Vec<(Offset, f64)> {
        let dl = self.spacing();
        let reach = (h / dl).ceil() as i64;
        let zr = if self.dim == 3 { reach } else { 0 };
        let mut out = Vec::new();
        for dz in -zr..=zr {
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    let r2 = (dx * dx + dy * dy + dz * dz) as f64;
                    if r2 == 0.0 {
                        continue;
                    }
                    let r = r2.sqrt() * dl;
                    if r < h {
                        out.push((Offset::new(dx, dy, dz), r));
                    }
                }
            }
        }
        out
    }
}

/// The kernel on the lattice offsets within `h`: `F(r_m)` and `K_m = F(r_m) / d^2` per
/// offset `m`, the density `d = sum_j W(r_ij)` and `sum_m F(r_m)`.
///
/// On the regular lattice every particle has the same neighbourhood, so these are the
/// same for every particle: a few numbers per offset, no per-particle storage. The
/// neighbour graph ([`Graph`]) adds the particle indices; what needs only the weights (the
/// Fourier symbol of a uniform state) is built from this alone.
#[derive(Clone, Debug)]
pub struct OffsetWeights {
    offsets: Vec<Offset>,
    f: Vec<f64>,
    k: Vec<f64>,
    density: f64,
    f_sum: f64,
}

impl OffsetWeights {
    /// The weights of `lattice` for the kernel `kernel`, in [`Lattice::offsets`] order.
    pub fn new(lattice: &Lattice, kernel: &Lucy) -> Self {
        let offs = lattice.offsets(kernel.h());
        let mut density = kernel.w(0.0);
        for (_, r) in &offs {
            density += kernel.w(*r);
        }
        let f: Vec<f64> = offs.iter().map(|(_, r)| kernel.f(*r)).collect();
        let k = f.iter().map(|f| f / (density * density)).collect();
        OffsetWeights {
            offsets: offs.into_iter().map(|(o, _)| o).collect(),
            f_sum: f.iter().sum(),
            f,
            k,
            density,
        }
    }

    /// Neighbours per particle: the offsets within `h`.
    pub fn per(&self) -> usize {
        self.offsets.len()
    }

    /// The lattice offset of each neighbour `m`, in units of the spacing.
    pub fn offsets(&self) -> &[Offset] {
        &self.offsets
    }

    /// `F(r_m)` per neighbour offset `m`.
    pub fn f(&self) -> &[f64] {
        &self.f
    }

    /// The pair weight `K_m = F(r_m) / d^2` per neighbour offset `m` (MODEL.md section 2).
    pub fn k(&self) -> &[f64] {
        &self.k
    }

    /// Density `d = sum_j W(r_ij)`, self term included (the same for every particle).
    pub fn density(&self) -> f64 {
        self.density
    }

    /// `sum_m F(r_m)`, summed in offset order.
    pub fn f_sum(&self) -> f64 {
        self.f_sum
    }

    /// The halo a block needs along each cut axis: the largest `|offset|` along the
    /// lattice's last axis (the same along the middle axis, by the kernel's symmetry), in
    /// layers.
    pub fn halo(&self, dim: usize) -> usize {
        self.offsets
            .iter()
            .map(|o| o[dim - 1].unsigned_abs() as usize)
            .max()
            .unwrap_or(0)
    }
}

/// Where a rank's particles and their ghosts sit in its extended array.
///
/// A block owns the rows `rows` (the middle axis; `0..1` in 2D) of the layers `layers`
/// (the last axis), every row whole along the first axis. Its extended array holds, in
/// this order: the owned particles in local order (`ix` fastest, then rows, then layers);
/// the `row_halo` ghost rows before its rows and the `row_halo` after, for each owned
/// layer (pencils only; 0 when the rows are the whole middle axis, which then wraps
/// within the block); the `halo` ghost layers before its layers and the `halo` after,
/// each spanning the rows and their ghost rows (so the corners of pencils). Each ghost
/// piece lists its points with `ix` fastest, then its rows, then its layers. The serial
/// model is one block of the whole lattice without ghosts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BlockGeometry {
    /// The lattice side (particles per row).
    pub n: usize,
    /// The lattice's extent along the middle axis: `n` in 3D, 1 in 2D.
    pub middle: usize,
    /// Owned rows (middle-axis indices).
    pub rows: std::ops::Range<usize>,
    /// Owned layers (last-axis indices).
    pub layers: std::ops::Range<usize>,
    /// Ghost rows on each side (pencils only).
    pub row_halo: usize,
    /// Ghost layers on each side.
    pub halo: usize,
}

/// A point of a block's extended array by its coordinates relative to the block's first
/// owned particle: `a` along the first axis (`0..n`), `b` rows and `c` layers from the
/// first owned ones (negative before them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Relative {
    /// Along the first axis, `0..n`.
    pub a: usize,
    /// Rows from the first owned row.
    pub b: i64,
    /// Layers from the first owned layer.
    pub c: i64,
}

impl BlockGeometry {
    /// Rank `rank`'s block of `blocks` with `halo` ghosts on each side of every cut axis.
    pub fn of(blocks: &Blocks, rank: usize, halo: usize) -> Self {
        BlockGeometry {
            n: blocks.n,
            middle: blocks.middle(),
            rows: blocks.row_range(rank),
            layers: blocks.layer_range(rank),
            row_halo: if blocks.rows > 1 { halo } else { 0 },
            halo,
        }
    }

    /// The whole lattice as one block without ghosts (the serial model).
    pub fn whole(lattice: &Lattice) -> Self {
        let middle = if lattice.dim == 3 { lattice.n } else { 1 };
        BlockGeometry {
            n: lattice.n,
            middle,
            rows: 0..middle,
            layers: 0..lattice.n,
            row_halo: 0,
            halo: 0,
        }
    }

    /// Owned particles.
    pub fn owned_len(&self) -> usize {
        self.n * self.rows.len() * self.layers.len()
    }

    /// Owned rows (of `n` particles each), in local order.
    pub fn owned_rows(&self) -> usize {
        self.rows.len() * self.layers.len()
    }

    /// Rows of the ghost layers: the owned rows and the ghost rows on both sides.
    fn wide_rows(&self) -> usize {
        self.rows.len() + 2 * self.row_halo
    }

    /// Particles in the extended array.
    pub fn extended_len(&self) -> usize {
        let (n, layers) = (self.n, self.layers.len());
        self.owned_len() + 2 * n * self.row_halo * layers + 2 * n * self.wide_rows() * self.halo
    }

    /// Where the ghost pieces start: rows before, rows after, layers before, layers after.
    fn piece_starts(&self) -> [usize; 4] {
        let row_piece = self.n * self.row_halo * self.layers.len();
        let layer_piece = self.n * self.wide_rows() * self.halo;
        let o = self.owned_len();
        [
            o,
            o + row_piece,
            o + 2 * row_piece,
            o + 2 * row_piece + layer_piece,
        ]
    }

    /// The extended index of the point at `p` (rows within `row_halo` and layers within
    /// `halo` of the owned ones).
    pub fn extended(&self, p: Relative) -> usize {
        let (n, nb, nc) = (self.n, self.rows.len() as i64, self.layers.len() as i64);
        let (rh, h) = (self.row_halo as i64, self.halo as i64);
        debug_assert!(p.a < n && p.b >= -rh && p.b < nb + rh && p.c >= -h && p.c < nc + h);
        let [rows_before, rows_after, layers_before, layers_after] = self.piece_starts();
        let wide = self.wide_rows() as i64;
        let at = |base: usize, row: i64, rows: i64, layer: i64| {
            base + p.a + n * (row + rows * layer) as usize
        };
        if p.c < 0 {
            at(layers_before, p.b + rh, wide, p.c + h)
        } else if p.c >= nc {
            at(layers_after, p.b + rh, wide, p.c - nc)
        } else if p.b < 0 {
            at(rows_before, p.b + rh, rh, p.c)
        } else if p.b >= nb {
            at(rows_after, p.b - nb, rh, p.c)
        } else {
            at(0, p.b, nb, p.c)
        }
    }

    /// The relative coordinates of owned particle `local`.
    pub fn relative(&self, local: usize) -> Relative {
        let (a, rest) = (local % self.n, local / self.n);
        let nb = self.rows.len();
        Relative {
            a,
            b: (rest % nb) as i64,
            c: (rest / nb) as i64,
        }
    }

    /// The global index of owned particle `local`.
    pub fn global(&self, local: usize) -> usize {
        let p = self.relative(local);
        let (b, c) = (
            self.rows.start + p.b as usize,
            self.layers.start + p.c as usize,
        );
        p.a + self.n * (b + self.middle * c)
    }

    /// The local index of global particle `global`, if the block owns it.
    pub fn local(&self, global: usize) -> Option<usize> {
        let (a, rest) = (global % self.n, global / self.n);
        let (b, c) = (rest % self.middle, rest / self.middle);
        (self.rows.contains(&b) && self.layers.contains(&c)).then(|| {
            a + self.n * ((b - self.rows.start) + self.rows.len() * (c - self.layers.start))
        })
    }

    /// The extended indices of the points at rows `b` and layers `c` (relative), every
    /// `ix` of each, layers outermost, then rows: what a neighbour's ghost piece holds, in
    /// its order.
    pub fn points_of(&self, b: std::ops::Range<i64>, c: std::ops::Range<i64>) -> Vec<u32> {
        let mut out = Vec::with_capacity(
            self.n * (b.end - b.start).max(0) as usize * (c.end - c.start).max(0) as usize,
        );
        for c in c {
            for b in b.clone() {
                for a in 0..self.n {
                    out.push(self.extended(Relative { a, b, c }) as u32);
                }
            }
        }
        out
    }

    /// The ghost pieces' extended ranges: rows before, rows after, layers before, layers
    /// after.
    pub fn pieces(&self) -> [std::ops::Range<usize>; 4] {
        let s = self.piece_starts();
        [
            s[0]..s[1],
            s[1]..s[2],
            s[2]..s[3],
            s[3]..self.extended_len(),
        ]
    }
}

/// The fixed neighbour graph: every particle's neighbours in one offset order, and the
/// kernel values per offset.
///
/// Invariants (established by [`Graph::new`], relied on everywhere): row `i` lists each
/// neighbour `j != i` with `r_ij < h` exactly once, in the same offset order for every `i`
/// (neighbour `m` of every particle sits at lattice offset `m`); `j` in row `i` if and only
/// if `i` in row `j`. On the regular lattice every particle has the same density
/// `d = sum_j W(r_ij)`, summed in the same order, so `F(r_ij)` and `K_ij = F / d^2` are
/// per offset, stored once ([`OffsetWeights`]): the pair loops read one `u32` per pair
/// from memory.
#[derive(Clone, Debug)]
pub struct Graph {
    weights: OffsetWeights,
    /// Neighbour indices: those of `i` are `cols[i per..(i + 1) per]`.
    cols: Vec<u32>,
}

impl Graph {
    /// Builds the graph of `lattice` for the kernel `kernel`.
    pub fn new(lattice: &Lattice, kernel: &Lucy) -> Self {
        let weights = OffsetWeights::new(lattice, kernel);
        let n_t = lattice.len();
        let mut cols = Vec::with_capacity(n_t * weights.per());
        for i in 0..n_t {
            for o in weights.offsets() {
                cols.push(lattice.neighbour(i, o) as u32);
            }
        }
        Graph { weights, cols }
    }

    /// The graph of a block's owned particles on its extended array ([`BlockGeometry`]):
    /// row `i` is owned particle `i` (local order); its neighbours, in the offsets' order,
    /// index the extended array. An axis the block holds whole (the first always, the
    /// middle one of slabs, every axis of the serial whole) wraps within the block.
    /// Requires ghosts at least [`OffsetWeights::halo`] deep along each cut axis.
    pub fn block(lattice: &Lattice, kernel: &Lucy, geometry: &BlockGeometry) -> Self {
        let weights = OffsetWeights::new(lattice, kernel);
        let g = geometry;
        let owned = g.owned_len();
        let mut cols = Vec::with_capacity(owned * weights.per());
        let (n, dim) = (lattice.n as i64, lattice.dim);
        // Along an axis held whole, a relative coordinate wraps into the axis.
        let wrap = |k: i64, whole: bool, len: i64| if whole { k.rem_euclid(len) } else { k };
        let rows_whole = g.rows.len() == g.middle;
        let layers_whole = g.halo == 0;
        for i in 0..owned {
            let p = g.relative(i);
            for o in weights.offsets() {
                // The middle axis is 1 in 3D; in 2D the last axis is 1 and there is none.
                let (ob, oc) = if dim == 3 { (o[1], o[2]) } else { (0, o[1]) };
                let at = Relative {
                    a: (p.a as i64 + o[0]).rem_euclid(n) as usize,
                    b: wrap(p.b + ob, rows_whole, g.middle as i64),
                    c: wrap(p.c + oc, layers_whole, n),
                };
                cols.push(g.extended(at) as u32);
            }
        }
        Graph { weights, cols }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.cols.len() / self.per().max(1)
    }

    /// True for a graph of no particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Neighbours of particle `i` (the regular lattice gives every particle the same count).
    pub fn neighbours(&self, i: usize) -> &[u32] {
        let per = self.per();
        &self.cols[i * per..(i + 1) * per]
    }

    /// The kernel values per offset, shared by every particle.
    pub fn weights(&self) -> &OffsetWeights {
        &self.weights
    }

    /// Neighbours per particle (the same for every particle).
    pub fn per(&self) -> usize {
        self.weights.per()
    }

    /// `F(r_m)` per neighbour offset `m` (neighbour `m` of every particle).
    pub fn f(&self) -> &[f64] {
        self.weights.f()
    }

    /// The pair weight `K_m = F(r_m) / d^2` per neighbour offset `m` (MODEL.md section 2).
    pub fn k(&self) -> &[f64] {
        self.weights.k()
    }

    /// Density `d = sum_j W(r_ij)`, self term included (the same for every particle).
    pub fn density(&self) -> f64 {
        self.weights.density()
    }

    /// `sum_m F(r_m)`, summed in offset order.
    pub fn f_sum(&self) -> f64 {
        self.weights.f_sum()
    }

    /// Number of ordered pairs stored.
    pub fn pairs(&self) -> usize {
        self.cols.len()
    }
}

#[cfg(test)]
mod tests {
    //! The lattice and its neighbour graph (MODEL.md section 2).

    use super::{Graph, Lattice};
    use crate::physics::kernel::Lucy;

    fn lattice(dim: usize, n: usize, side: f64) -> Lattice {
        Lattice { dim, n, side }
    }

    #[test]
    fn neighbour_counts_at_overlap_2_5() {
        let l2 = lattice(2, 16, 90.0);
        let g2 = Graph::new(&l2, &Lucy::new(2, 2.5 * l2.spacing()));
        let l3 = lattice(3, 8, 40.0);
        let g3 = Graph::new(&l3, &Lucy::new(3, 2.5 * l3.spacing()));
        for i in 0..l2.len() {
            assert_eq!(g2.neighbours(i).len(), 20);
        }
        for i in 0..l3.len() {
            assert_eq!(g3.neighbours(i).len(), 80);
        }
    }

    #[test]
    fn graph_is_symmetric_and_density_is_one_over_volume() {
        let lat = lattice(2, 12, 60.0);
        let g = Graph::new(&lat, &Lucy::new(2, 2.5 * lat.spacing()));
        for i in 0..g.len() {
            for (m, &j) in g.neighbours(i).iter().enumerate() {
                let j = j as usize;
                assert_ne!(i, j);
                // The pair seen from j sits at the opposite offset, with the same F and K.
                let back = g
                    .neighbours(j)
                    .iter()
                    .position(|&b| b as usize == i)
                    .expect("j lists i");
                assert_eq!(g.k()[m], g.k()[back]);
                assert_eq!(g.f()[m], g.f()[back]);
                // Each offset reaches a distinct particle.
                assert_eq!(
                    g.neighbours(i).iter().filter(|&&b| b as usize == j).count(),
                    1
                );
            }
        }
        // MODEL.md: the lattice sum of W agrees with 1/V to 0.03 % at s = 2.5.
        let dv = g.density() * lat.volume();
        assert!((dv - 1.0).abs() < 4e-4, "d V = {dv}");
    }

    #[test]
    fn minimum_image_distances() {
        let lat = lattice(2, 8, 16.0);
        let i = lat.index([0, 0, 0]);
        let j = lat.index([-1, 0, 0]);
        assert_eq!(lat.coords(j), [7, 0, 0]);
        let g = Graph::new(&lat, &Lucy::new(2, 2.5 * lat.spacing()));
        assert!(g.neighbours(i).contains(&(j as u32)));
    }
}
