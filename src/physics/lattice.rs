//! The periodic lattice and its fixed neighbour graph (MODEL.md section 2).
//!
//! Particle `(i_x, i_y[, i_z])` sits at `(i_x dl, i_y dl[, i_z dl])` in `[0, L)^D`, with
//! index `i = i_x + n i_y (+ n^2 i_z)`. Distances are minimum-image. The graph holds the
//! ordered pairs `i != j` with `r_ij < h`, in compressed rows, built once per run.

use crate::parallel::slabs::Slabs;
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

    /// The halo a slab needs: the largest `|offset|` along the lattice's last axis (the
    /// split axis of [`Slabs`]), in layers.
    pub fn halo(&self, dim: usize) -> usize {
        self.offsets
            .iter()
            .map(|o| o[dim - 1].unsigned_abs() as usize)
            .max()
            .unwrap_or(0)
    }
}

/// Where rank `rank`'s particles sit in its extended array: `halo` ghost layers (the
/// layers before its slab, periodically), its `layers` owned layers, `halo` ghost layers
/// after. Extended index `e` holds layer `e / layer_len` of that sequence.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SlabGeometry {
    /// The owned particles' global indices.
    pub owned: std::ops::Range<usize>,
    /// Owned layers.
    pub layers: usize,
    /// Ghost layers on each side.
    pub halo: usize,
    /// Particles per layer.
    pub layer_len: usize,
}

impl SlabGeometry {
    /// Rank `rank`'s part of `slabs` with `halo` ghost layers on each side.
    pub fn of(slabs: &Slabs, rank: usize, halo: usize) -> Self {
        SlabGeometry {
            owned: slabs.particles(rank),
            layers: slabs.layers(rank).len(),
            halo,
            layer_len: slabs.layer_len,
        }
    }

    /// The whole lattice as one slab without ghosts (the serial model).
    pub fn whole(lattice: &Lattice) -> Self {
        SlabGeometry {
            owned: 0..lattice.len(),
            layers: lattice.n,
            halo: 0,
            layer_len: lattice.len() / lattice.n.max(1),
        }
    }

    /// Extended index of the first owned particle: `halo layer_len`.
    pub fn offset(&self) -> usize {
        self.halo * self.layer_len
    }

    /// Particles in the extended array.
    pub fn extended_len(&self) -> usize {
        (self.layers + 2 * self.halo) * self.layer_len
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

    /// The graph of the particles rank `rank` of `slabs` owns, on its extended array: the
    /// `halo` layers before its slab, its own layers, the `halo` layers after it (wrapped
    /// periodically; see [`SlabGeometry`]). Row `i` is owned particle `i` (global index
    /// `slabs.particles(rank).start + i`); its neighbours, in the offsets' order, index the
    /// extended array. Requires `halo` at least [`OffsetWeights::halo`] and at most the
    /// rank's layer count.
    pub fn slab(lattice: &Lattice, kernel: &Lucy, geometry: &SlabGeometry) -> Self {
        let weights = OffsetWeights::new(lattice, kernel);
        let g = geometry;
        let (n, ll) = (lattice.n as i64, g.layer_len);
        let owned = g.owned.len();
        let mut cols = Vec::with_capacity(owned * weights.per());
        let last = lattice.dim - 1;
        for i in 0..owned {
            let mut c = lattice.coords(g.owned.start + i).map(|v| v as i64);
            // The split axis in extended-array layers, the others as they are.
            c[last] = (i / ll) as i64 + g.halo as i64;
            for o in weights.offsets() {
                let at = Offset::from(c) + o;
                let layer = at[last];
                debug_assert!(layer >= 0 && (layer as usize) < g.layers + 2 * g.halo);
                let w = |k: i64| k.rem_euclid(n) as usize;
                let in_layer = match lattice.dim {
                    2 => w(at[0]),
                    _ => w(at[0]) + lattice.n * w(at[1]),
                };
                cols.push((layer as usize * ll + in_layer) as u32);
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
