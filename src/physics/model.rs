//! The discrete system of MODEL.md section 5 assembled: `dy/dt` of the whole lattice.
//!
//! The equations themselves live one idea per module: the pair fluxes `J`, `Q` in
//! [`crate::physics::pair`], `mu_hat` and `E_st` in [`crate::physics::surface`], `bath_i` in
//! [`crate::physics::bath`], the invariants in [`crate::physics::observe`]. This module sums
//! them over the neighbour graph:
//!
//! ```text
//! m dx_i/dt = sum_j J_ij,     dU_i/dt = sum_j [Q_ij + ((sig - dmh)/2) J_ij] + bath_i
//! ```
//!
//! The state is interleaved, `y = [x_0, U_0, x_1, U_1, ...]`, so that each particle's two
//! unknowns sit together (the Jacobian has 2x2 blocks on the neighbour pattern).
//!
//! The model is assembled from the scene: the pair loop is monomorphised over which terms
//! are present (surface tension, Soret), chosen once in [`Model::new`] (`by_terms!`). A
//! scene with `q = 0` sums no `mu_hat` and reads no `F` beyond the pair weight; one
//! with `S0 = 0` computes no `B` terms.

use crate::error::Unphysical;
use crate::physics::bath::add_bath_terms;
use crate::physics::kernel::Lucy;
use crate::physics::lattice::{BlockGeometry, Graph, Lattice};
use crate::physics::pair::pair_flux;
use crate::physics::reduce::CHUNK;
use crate::physics::simd::InstructionSet;
use crate::physics::stencil::{self, Stencil};
use crate::physics::surface;
use crate::physics::thermo::Fluid;
use crate::physics::{Params, Transport};
use rayon::prelude::*;

// What a caller of the model reads beside it, defined in the modules of their equations.
pub use crate::physics::bath::HeldBath;
pub use crate::physics::pair::Point;

/// Which optional terms a model carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Terms {
    /// Surface tension (`q > 0`): `mu_hat`, `E_st`, and the `2h` reach.
    pub surface_tension: bool,
    /// Soret cross terms (`S0 != 0`): the `B` of MODEL.md section 5.
    pub soret: bool,
}

impl Terms {
    /// The terms the physics `p` needs: surface tension when `q > 0`, Soret when `S0 != 0`.
    pub fn of(p: &Params) -> Self {
        Terms {
            surface_tension: p.surface_tension > 0.0,
            soret: p.transport.soret != 0.0,
        }
    }
}

/// The instance `f::<ST, SR>` of a function generic over the terms a model carries
/// (`ST`: surface tension, `SR`: Soret), chosen from `terms` (a [`Terms`]): the one place
/// where the four monomorphised pair loops are told apart. Give the result a `fn` type.
macro_rules! by_terms {
    ($terms:expr, $f:ident) => {
        match ($terms.surface_tension, $terms.soret) {
            (false, false) => $f::<false, false>,
            (true, false) => $f::<true, false>,
            (false, true) => $f::<false, true>,
            (true, true) => $f::<true, true>,
        }
    };
}
pub(crate) use by_terms;

/// Scratch memory of one evaluation; allocated once (at the first evaluation that needs
/// it), reused by every call.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    /// Per-particle thermodynamics of the last state passed to [`Model::thermo_pass`].
    pub points: Vec<Point>,
    /// The padded grid of the stencil path of [`Model::rhs`] ([`crate::physics::stencil`]).
    pub grid: Vec<f64>,
}

/// Sets the interleaved `out[2 i..2 i + 2] = row(i)` for every particle `i`, in parallel
/// over fixed chunks of [`CHUNK`] particles (each row computed by the same sequential code
/// whichever thread runs it).
#[inline(always)]
pub fn par_particles(out: &mut [f64], row: impl Fn(usize) -> [f64; 2] + Sync) {
    out.par_chunks_mut(2 * CHUNK)
        .enumerate()
        .for_each(|(c, out)| {
            for (k, o) in out.chunks_exact_mut(2).enumerate() {
                let [a, b] = row(c * CHUNK + k);
                o[0] = a;
                o[1] = b;
            }
        });
}

type RhsFn = fn(&Model, &[f64], &mut [f64], &mut Scratch) -> Result<(), Unphysical>;
type FluxFn = fn(&Model, &mut [f64], &Scratch);

/// The discrete system of one scene.
#[derive(Clone, Debug)]
pub struct Model {
    fluid: Fluid,
    lattice: Lattice,
    kernel: Lucy,
    graph: Graph,
    transport: Transport,
    /// `-(N0 / m0) c`, the factor of `sum_k F_ik (x_i - x_k)` in `mu_hat_i`.
    mu_hat_coef: f64,
    terms: Terms,
    rhs_fn: RhsFn,
    flux_fn: FluxFn,
    baths: Vec<HeldBath>,
    /// Where the particles the model's rows are for sit among the points it reads: the
    /// whole lattice without ghosts for the serial model, a rank's block (its particles
    /// first, then its ghosts) for a rank's.
    geometry: BlockGeometry,
    /// The global index of every point a row reads (a slab's model; `None`: the serial
    /// model's points are the lattice in order). What the pairs' random numbers are keyed
    /// on.
    globals: Option<Vec<u32>>,
    /// The serial model's lattice stencil, which [`Model::rhs`] sums by (`None`: by the
    /// neighbour list, as a slab's model does).
    stencil: Option<Stencil>,
}

impl Model {
    /// The model of `p`, with exactly the terms it needs.
    pub fn new(p: &Params) -> Self {
        Self::with_terms(p, Terms::of(p))
    }

    /// The model with the given terms compiled in, whatever the coefficients (a term whose
    /// coefficient is zero then contributes zeros: the general form, for cross-checks).
    pub fn with_terms(p: &Params, terms: Terms) -> Self {
        let graph = Graph::new(&p.lattice, &p.kernel);
        let mut m = Self::assemble(
            p,
            terms,
            graph,
            BlockGeometry::whole(&p.lattice),
            p.baths.clone(),
        );
        m.stencil = Some(Stencil::new(&p.lattice, &m.graph));
        m.rhs_fn = by_terms!(terms, stencil_rhs);
        m
    }

    /// This model with [`Model::rhs`] summed by the neighbour list instead of the lattice
    /// stencil (the same bits, slower): the general path, kept for the slab models and as
    /// the stencil's cross-check.
    pub fn by_neighbour_list(mut self) -> Self {
        self.stencil = None;
        self.rhs_fn = by_terms!(self.terms, rhs_impl);
        self
    }

    /// Whether [`Model::rhs`] sums by the lattice stencil.
    pub fn uses_stencil(&self) -> bool {
        self.stencil.is_some()
    }

    /// The instruction set the stencil's loops run in (`None` without a stencil).
    pub fn instruction_set(&self) -> Option<InstructionSet> {
        self.stencil.as_ref().map(Stencil::instruction_set)
    }

    /// This model with the stencil's loops in `set` instead of the widest the processor
    /// has (the same bits: the tests' cross-check of every set); `None` if the processor
    /// lacks `set` or the model has no stencil.
    pub fn with_instruction_set(mut self, set: InstructionSet) -> Option<Self> {
        let st = self.stencil.as_mut()?;
        st.set_instruction_set(set).then_some(self)
    }

    /// The model of the particles one rank owns (`geometry`, from
    /// [`BlockGeometry::of`] with at least [`crate::physics::lattice::OffsetWeights::halo`]
    /// ghosts along each cut axis). Its state is the rank's extended array, `[owned |
    /// ghosts]` interleaved (`2 geometry.extended_len()` values), and its rows are the owned
    /// particles': each bit-identical to the serial model's row of the same particle once
    /// the ghosts hold their owners' values (and, with surface tension, their `mu_hat`:
    /// see [`Model::fluxes`]). A bath keeps its owned members, as owned indices, in order;
    /// its heat row is then this rank's share.
    pub fn slab(p: &Params, geometry: BlockGeometry) -> Self {
        let graph = Graph::block(&p.lattice, &p.kernel, &geometry);
        let baths = p
            .baths
            .iter()
            .map(|b| HeldBath {
                members: (b.members.iter())
                    .filter_map(|&i| geometry.local(i as usize).map(|l| l as u32))
                    .collect(),
                ..b.clone()
            })
            .collect();
        let mut m = Self::assemble(p, Terms::of(p), graph, geometry, baths);
        m.globals = Some(m.neighbour_globals());
        m
    }

    /// The global index of every point a slab model's rows read, from its owned
    /// particles' and the lattice's offsets (ghosts no row reads stay 0).
    fn neighbour_globals(&self) -> Vec<u32> {
        let mut g = vec![0u32; self.extended_len()];
        let offsets = self.graph.weights().offsets();
        for i in 0..self.particles() {
            let gi = self.geometry.global(i);
            g[i] = gi as u32;
            for (&j, o) in self.graph.neighbours(i).iter().zip(offsets) {
                g[j as usize] = self.lattice.neighbour(gi, o) as u32;
            }
        }
        g
    }

    fn assemble(
        p: &Params,
        terms: Terms,
        graph: Graph,
        geometry: BlockGeometry,
        baths: Vec<HeldBath>,
    ) -> Self {
        let (lattice, kernel, fluid) = (p.lattice, p.kernel, p.fluid);
        Model {
            fluid,
            lattice,
            kernel,
            graph,
            transport: p.transport,
            mu_hat_coef: surface::mu_hat_coefficient(&fluid, &kernel, p.surface_tension),
            terms,
            rhs_fn: by_terms!(terms, rhs_impl),
            flux_fn: by_terms!(terms, flux_impl),
            baths,
            geometry,
            globals: None,
            stencil: None,
        }
    }

    /// Where the model's own particles sit among the points it reads (the whole lattice,
    /// no ghosts, for the serial model).
    pub fn geometry(&self) -> &BlockGeometry {
        &self.geometry
    }

    /// The baths (empty for a scene without them: then no bath code runs).
    pub fn baths(&self) -> &[HeldBath] {
        &self.baths
    }

    /// Unknowns before the baths' heat variables: `2 N_T`.
    pub fn state_len(&self) -> usize {
        2 * self.graph.len()
    }

    /// Number of unknowns: `2 N_T`, plus one heat variable per bath.
    pub fn len(&self) -> usize {
        2 * self.graph.len() + self.baths.len()
    }

    /// Always false for a validated scene.
    pub fn is_empty(&self) -> bool {
        self.graph.is_empty()
    }

    /// Number of particles (the owned ones of a slab's model).
    pub fn particles(&self) -> usize {
        self.graph.len()
    }

    /// Number of points the model reads: its particles and, for a slab, the ghosts.
    pub fn extended_len(&self) -> usize {
        self.geometry.extended_len()
    }

    /// The global index of point `i` of the points the model reads: what its pairs'
    /// random numbers are keyed on (the serial model's points are the lattice in order).
    #[inline(always)]
    pub fn global_of(&self, i: usize) -> u32 {
        match &self.globals {
            Some(g) => g[i],
            None => i as u32,
        }
    }

    /// The terms this model carries.
    pub fn terms(&self) -> Terms {
        self.terms
    }

    /// The particle fluid.
    pub fn fluid(&self) -> &Fluid {
        &self.fluid
    }

    /// The lattice.
    pub fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    /// The kernel.
    pub fn kernel(&self) -> &Lucy {
        &self.kernel
    }

    /// The neighbour graph.
    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    /// The transport constants `D0`, `S0`, `kappa`.
    pub fn transport(&self) -> &Transport {
        &self.transport
    }

    /// `-(N0 / m0) c`: `mu_hat_i` is this times `sum_k F_ik (x_i - x_k)` (MODEL.md section 4).
    pub fn mu_hat_coefficient(&self) -> f64 {
        self.mu_hat_coef
    }

    /// Fresh scratch memory for this model: the points of [`Model::thermo_pass`], or the
    /// stencil's grid when [`Model::rhs`] sums by it (the other is allocated by the first
    /// call that needs it).
    pub fn scratch(&self) -> Scratch {
        match &self.stencil {
            Some(st) => Scratch {
                points: Vec::new(),
                grid: vec![0.0; st.len()],
            },
            None => Scratch {
                points: vec![Point::default(); self.extended_len()],
                grid: Vec::new(),
            },
        }
    }

    /// `dy/dt` at state `y`; allocates nothing. Fails on an unphysical state.
    pub fn rhs(&self, y: &[f64], dy: &mut [f64], s: &mut Scratch) -> Result<(), Unphysical> {
        (self.rhs_fn)(self, y, dy, s)
    }

    /// The pair sums of the state last passed to [`Model::thermo_pass`] into `dy` (the
    /// model's rows, then its baths' heat rows): the second half of [`Model::rhs`]. A slab's
    /// model reads the ghosts' `mu_hat` from `s`, so its caller sets them between the two.
    pub fn fluxes(&self, dy: &mut [f64], s: &Scratch) {
        (self.flux_fn)(self, dy, s)
    }

    /// Fills `s.points` from `y` (every point the model reads, ghosts included): the
    /// per-particle quantities, and under surface tension `mu_hat` of the model's own
    /// particles in the same pass (each chunk's points are written once). In parallel over
    /// fixed particle chunks; a point's values do not depend on the chunk it falls in.
    pub fn thermo_pass(&self, y: &[f64], s: &mut Scratch) -> Result<(), Unphysical> {
        let (n, coef) = (self.particles(), self.mu_hat_coef);
        let surface = self.terms.surface_tension;
        if s.points.len() != self.extended_len() {
            s.points = vec![Point::default(); self.extended_len()];
        }
        let physical = s.points.par_chunks_mut(CHUNK).enumerate().all(|(c, pts)| {
            pts.iter_mut().enumerate().all(|(k, p)| {
                let i = c * CHUNK + k;
                match self.point(y[2 * i], y[2 * i + 1]) {
                    Some(mut q) => {
                        if surface && i < n {
                            q.mu_hat = surface::mu_hat(&self.graph, coef, y, i);
                        }
                        *p = q;
                        true
                    }
                    None => false,
                }
            })
        });
        if !physical {
            return Err(self.first_unphysical(y));
        }
        Ok(())
    }

    /// One particle's thermodynamics, or `None` outside `0 < x < 1`, `0 < T < inf`.
    #[inline(always)]
    fn point(&self, x: f64, u: f64) -> Option<Point> {
        Point::new(&self.fluid, &self.transport, x, u)
    }

    /// The lowest-index unphysical point of `y` (the error the parallel pass reports,
    /// whichever chunk found one first): an extended-array index for a slab's model.
    fn first_unphysical(&self, y: &[f64]) -> Unphysical {
        (0..self.extended_len())
            .find_map(|i| {
                let (x, u) = (y[2 * i], y[2 * i + 1]);
                match self.point(x, u) {
                    Some(_) => None,
                    None => Some(Unphysical {
                        particle: i,
                        x,
                        temperature: self.fluid.temperature(x, u),
                    }),
                }
            })
            .expect("an unphysical particle exists when the pass failed")
    }

    /// Surface energy `E_st = -(N0^2 c / 4) sum_i sum_j F_ij (x_i - x_j)^2` (0 if `q = 0`),
    /// the sum over `i` taken over the model's own particles (a slab's share of it).
    pub fn surface_energy(&self, y: &[f64]) -> f64 {
        if !self.terms.surface_tension {
            return 0.0;
        }
        surface::surface_energy(&self.graph, self.fluid.n_mol(), self.mu_hat_coef, y)
    }
}

/// Whether every particle of the state `y` (interleaved `x, U`; any heats after its
/// `2 n` particle values are not read) is physical for `fluid`, `tr`: else the lowest
/// unphysical particle, as [`Model::thermo_pass`] reports it. Needs no model: what a run
/// checks of a whole state it only writes (a distributed run's rank 0).
pub fn physical_state(
    fluid: &Fluid,
    tr: &Transport,
    y: &[f64],
    n: usize,
) -> Result<(), Unphysical> {
    match (0..n).find(|&i| Point::new(fluid, tr, y[2 * i], y[2 * i + 1]).is_none()) {
        None => Ok(()),
        Some(i) => Err(Unphysical {
            particle: i,
            x: y[2 * i],
            temperature: fluid.temperature(y[2 * i], y[2 * i + 1]),
        }),
    }
}

fn rhs_impl<const ST: bool, const SR: bool>(
    m: &Model,
    y: &[f64],
    dy: &mut [f64],
    s: &mut Scratch,
) -> Result<(), Unphysical> {
    m.thermo_pass(y, s)?;
    flux_impl::<ST, SR>(m, dy, s);
    Ok(())
}

/// Particles whose pair sums are interleaved in the pair loop: their accumulations are
/// independent chains, so the core overlaps them. Each particle's sums still run over its
/// neighbours in order, with the same operations: the same bits as one at a time.
const LANES: usize = 2;

/// `[sum_j J, sum_j (Q + carried J)]` of the `L` particles from `i0`, interleaved: for
/// each neighbour offset in turn, each particle's pair.
#[inline(always)]
fn pair_sums<const ST: bool, const SR: bool, const L: usize>(
    g: &Graph,
    pts: &[Point],
    i0: usize,
) -> [[f64; 2]; L] {
    let pi: [&Point; L] = std::array::from_fn(|l| &pts[i0 + l]);
    let nb: [&[u32]; L] = std::array::from_fn(|l| g.neighbours(i0 + l));
    let mut sums = [[0.0; 2]; L];
    for (m, &kk) in g.k().iter().enumerate() {
        for l in 0..L {
            let pf = pair_flux::<ST, SR>(pi[l], &pts[nb[l][m] as usize], kk);
            sums[l][0] += pf.j;
            sums[l][1] += pf.q + pf.carried * pf.j;
        }
    }
    sums
}

#[inline(always)]
fn flux_impl<const ST: bool, const SR: bool>(m: &Model, dy: &mut [f64], s: &Scratch) {
    let g = &m.graph;
    let inv_mass = 1.0 / m.fluid.n_mol();
    let pts = &s.points;
    let n2 = 2 * g.len();
    let put = |o: &mut [f64], [j, u]: [f64; 2]| {
        o[0] = j * inv_mass;
        o[1] = u;
    };
    dy[..n2]
        .par_chunks_mut(2 * CHUNK)
        .enumerate()
        .for_each(|(c, out)| {
            let first = c * CHUNK;
            let len = out.len();
            let mut groups = out.chunks_exact_mut(2 * LANES);
            for (q, o) in groups.by_ref().enumerate() {
                let sums = pair_sums::<ST, SR, LANES>(g, pts, first + q * LANES);
                for (o, sum) in o.chunks_exact_mut(2).zip(sums) {
                    put(o, sum);
                }
            }
            let tail = groups.into_remainder();
            let i0 = first + (len - tail.len()) / 2;
            for (l, o) in tail.chunks_exact_mut(2).enumerate() {
                put(o, pair_sums::<ST, SR, 1>(g, pts, i0 + l)[0]);
            }
        });
    add_bath_terms(&m.baths, g.len(), |i| pts[i].t, dy);
}

/// [`rhs_impl`] by the lattice stencil ([`crate::physics::stencil`]): the same bits.
fn stencil_rhs<const ST: bool, const SR: bool>(
    m: &Model,
    y: &[f64],
    dy: &mut [f64],
    s: &mut Scratch,
) -> Result<(), Unphysical> {
    let st = m.stencil.as_ref().expect("a stencil model");
    if s.grid.len() != st.len() {
        s.grid = vec![0.0; st.len()];
    }
    let cx = stencil::Context {
        fluid: &m.fluid,
        transport: &m.transport,
        graph: &m.graph,
        mu_hat_coef: m.mu_hat_coef,
        baths: &m.baths,
    };
    if !stencil::rhs::<ST, SR>(st, &cx, y, &mut s.grid, dy) {
        return Err(m.first_unphysical(y));
    }
    Ok(())
}
