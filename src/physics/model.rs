//! The discrete system of MODEL.md sections 4 and 5: right-hand side and invariants.
//!
//! The state is interleaved, `y = [x_0, U_0, x_1, U_1, ...]`, so that each particle's two
//! unknowns sit together (the Jacobian has 2x2 blocks on the neighbour pattern).
//!
//! The model is assembled from the scene: the pair loop is monomorphised over which terms
//! are present (surface tension, Soret), chosen once in [`Model::new`]. A scene with
//! `q = 0` has no `mu_hat` pass and reads no `F` beyond the pair weight; one with `S0 = 0`
//! computes no `B` terms.

use crate::error::Unphysical;
use crate::physics::kernel::Lucy;
use crate::physics::lattice::{Graph, Lattice};
use crate::physics::thermo::Fluid;
use crate::physics::Params;
use rayon::prelude::*;

/// Which optional terms a model carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Terms {
    /// Surface tension (`q > 0`): `mu_hat`, `E_st`, and the `2h` reach.
    pub surface_tension: bool,
    /// Soret cross terms (`S0 != 0`): the `B` of MODEL.md section 5.
    pub soret: bool,
}

/// Per-particle thermodynamics, computed once per evaluation and read by every pair.
///
/// One cache line per particle: what a pair needs of its far end is one load.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
pub struct Point {
    /// `1 / T_i`.
    pub inv_t: f64,
    /// `mu_i / T_i`.
    pub mu_t: f64,
    /// `eps_i`.
    pub eps: f64,
    /// `D_i T_i = D0 x_i (1 - x_i) T_i`.
    pub a: f64,
    /// `S_i T_i^2 = S0 x_i (1 - x_i) T_i^2`.
    pub b: f64,
    /// `kappa T_i^2`.
    pub c: f64,
    /// `mu_hat_i` (0 without surface tension).
    pub mu_hat: f64,
    /// `T_i`.
    pub t: f64,
}

/// Scratch memory of one evaluation; allocated once, reused by every call.
#[derive(Clone, Debug)]
pub struct Scratch {
    /// Per-particle thermodynamics of the last evaluated state.
    pub points: Vec<Point>,
}

/// What the pair `(i, j)` exchanges: MODEL.md section 5.
#[derive(Clone, Copy, Debug)]
pub struct PairFlux {
    /// Mass of A flowing from `j` into `i`.
    pub j: f64,
    /// Heat flowing from `j` into `i`.
    pub q: f64,
    /// `XJ`.
    pub xj: f64,
    /// `XQ = 1/T_i - 1/T_j`.
    pub xq: f64,
    /// `(sig - dmh) / 2`, the factor of `J` in the energy equation.
    pub carried: f64,
}

/// The pair fluxes of MODEL.md section 5, with the terms `ST` (surface tension) and `SR`
/// (Soret) compiled in or out.
#[inline(always)]
fn pair_flux<const ST: bool, const SR: bool>(pi: &Point, pj: &Point, k: f64) -> PairFlux {
    let xq = pi.inv_t - pj.inv_t;
    let sig = pi.eps + pj.eps;
    let mut xj = -(pi.mu_t - pj.mu_t) + 0.5 * sig * xq;
    let mut carried = 0.5 * sig;
    if ST {
        let dmh = pi.mu_hat - pj.mu_hat;
        xj -= 0.5 * dmh * (pi.inv_t + pj.inv_t);
        carried -= 0.5 * dmh;
    }
    let a = pi.a + pj.a;
    let c = pi.c + pj.c;
    let (j, q) = if SR {
        let b = pi.b + pj.b;
        (k * (a * xj + b * xq), k * (b * xj + c * xq))
    } else {
        (k * a * xj, k * c * xq)
    };
    PairFlux {
        j,
        q,
        xj,
        xq,
        carried,
    }
}

/// Particles per parallel work item. Chunks are fixed by particle index, never by the
/// number of threads, and every output entry is computed by the same sequential code
/// whichever thread runs its chunk: results are bit-identical for any thread count.
pub const CHUNK: usize = 512;

type RhsFn = fn(&Model, &[f64], &mut [f64], &mut Scratch) -> Result<(), Unphysical>;

/// A penalty bath: `bath_i = rate (target - T_i)` in `dU_i/dt` for its members (paper eq.
/// 34), and an auxiliary unknown, the heat it has put in, with `dq/dt = sum_i bath_i`.
#[derive(Clone, Debug, PartialEq)]
pub struct HeldBath {
    /// Label of its trace column.
    pub name: String,
    /// Held particles.
    pub members: Vec<u32>,
    /// `T*`.
    pub target: f64,
    /// `lambda_g` (penalty baths).
    pub rate: f64,
    /// Held exactly (`T_i = T*`, an algebraic constraint for IDA) instead of by a penalty.
    pub fixed: bool,
}

/// The discrete system of one scene.
#[derive(Clone, Debug)]
pub struct Model {
    fluid: Fluid,
    lattice: Lattice,
    kernel: Lucy,
    graph: Graph,
    diffusion: f64,
    soret: f64,
    conductivity: f64,
    /// `-(N0 / m0) c`, the factor of `sum_k F_ik (x_i - x_k)` in `mu_hat_i`.
    mu_hat_coef: f64,
    terms: Terms,
    rhs_fn: RhsFn,
    baths: Vec<HeldBath>,
}

fn select(terms: Terms) -> RhsFn {
    match (terms.surface_tension, terms.soret) {
        (false, false) => rhs_impl::<false, false>,
        (true, false) => rhs_impl::<true, false>,
        (false, true) => rhs_impl::<false, true>,
        (true, true) => rhs_impl::<true, true>,
    }
}

impl Model {
    /// The model of `p`, with exactly the terms it needs.
    pub fn new(p: &Params) -> Self {
        let terms = Terms {
            surface_tension: p.surface_tension > 0.0,
            soret: p.transport.soret != 0.0,
        };
        Self::with_terms(p, terms)
    }

    /// The model with the given terms compiled in, whatever the coefficients (a term whose
    /// coefficient is zero then contributes zeros: the general form, for cross-checks).
    pub fn with_terms(p: &Params, terms: Terms) -> Self {
        let (lattice, kernel, fluid) = (p.lattice, p.kernel, p.fluid);
        let graph = Graph::new(&lattice, &kernel);
        // MODEL.md section 4: c_ab = -q a_ab / integral(F), c = c_AA - 2 c_AB + c_BB.
        let a = fluid.a;
        let (a_aa, a_bb, a_ab) = (
            a * (1.0 - fluid.delta),
            a * (1.0 + fluid.delta),
            a * (1.0 - fluid.alpha),
        );
        let c = -p.surface_tension * (a_aa - 2.0 * a_ab + a_bb) / kernel.integral_f();
        Model {
            fluid,
            lattice,
            kernel,
            graph,
            diffusion: p.transport.diffusion,
            soret: p.transport.soret,
            conductivity: p.transport.conductivity,
            mu_hat_coef: -fluid.n_mol * c,
            terms,
            rhs_fn: select(terms),
            baths: p.baths.clone(),
        }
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

    /// Number of particles.
    pub fn particles(&self) -> usize {
        self.graph.len()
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

    /// Transport constants `(D0, S0, kappa)`.
    pub fn transport(&self) -> (f64, f64, f64) {
        (self.diffusion, self.soret, self.conductivity)
    }

    /// `-(N0 / m0) c`: `mu_hat_i` is this times `sum_k F_ik (x_i - x_k)` (MODEL.md section 4).
    pub fn mu_hat_coefficient(&self) -> f64 {
        self.mu_hat_coef
    }

    /// Fresh scratch memory for this model.
    pub fn scratch(&self) -> Scratch {
        Scratch {
            points: vec![Point::default(); self.particles()],
        }
    }

    /// `dy/dt` at state `y`; allocates nothing. Fails on an unphysical state.
    pub fn rhs(&self, y: &[f64], dy: &mut [f64], s: &mut Scratch) -> Result<(), Unphysical> {
        (self.rhs_fn)(self, y, dy, s)
    }

    /// Fills `s.points` from `y`: the per-particle pass, then `mu_hat` if surface tension.
    /// Both run in parallel over fixed particle chunks.
    pub fn thermo_pass(&self, y: &[f64], s: &mut Scratch) -> Result<(), Unphysical> {
        let physical = s.points.par_chunks_mut(CHUNK).enumerate().all(|(c, pts)| {
            pts.iter_mut().enumerate().all(|(k, p)| {
                let i = c * CHUNK + k;
                match self.point(y[2 * i], y[2 * i + 1]) {
                    Some(q) => {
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
        if self.terms.surface_tension {
            let g = &self.graph;
            let coef = self.mu_hat_coef;
            s.points
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(|(c, pts)| {
                    for (k, p) in pts.iter_mut().enumerate() {
                        let i = c * CHUNK + k;
                        let xi = y[2 * i];
                        let mut acc = 0.0;
                        for (&j, &f) in g.neighbours(i).iter().zip(&g.f) {
                            acc += f * (xi - y[2 * j as usize]);
                        }
                        p.mu_hat = coef * acc;
                    }
                });
        }
        Ok(())
    }

    /// One particle's thermodynamics, or `None` outside `0 < x < 1`, `0 < T < inf`.
    #[inline(always)]
    fn point(&self, x: f64, u: f64) -> Option<Point> {
        let f = &self.fluid;
        let t = f.temperature(x, u);
        if !(x > 0.0 && x < 1.0 && t > 0.0 && t.is_finite()) {
            return None;
        }
        let inv_t = 1.0 / t;
        let xx = x * (1.0 - x);
        Some(Point {
            inv_t,
            mu_t: f.mu(x, t) * inv_t,
            eps: f.eps(x),
            a: self.diffusion * xx * t,
            b: self.soret * xx * t * t,
            c: self.conductivity * t * t,
            mu_hat: 0.0,
            t,
        })
    }

    /// The lowest-index unphysical particle of `y` (the error the parallel pass reports,
    /// whichever chunk found one first).
    fn first_unphysical(&self, y: &[f64]) -> Unphysical {
        (0..self.particles())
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

    /// Total entropy production `dS/dt = (1/2) sum over ordered pairs (J XJ + Q XQ)`
    /// at the state last passed to [`Model::thermo_pass`] (MODEL.md section 5).
    pub fn entropy_production(&self, s: &Scratch) -> f64 {
        match (self.terms.surface_tension, self.terms.soret) {
            (false, false) => self.production_impl::<false, false>(s),
            (true, false) => self.production_impl::<true, false>(s),
            (false, true) => self.production_impl::<false, true>(s),
            (true, true) => self.production_impl::<true, true>(s),
        }
    }

    fn production_impl<const ST: bool, const SR: bool>(&self, s: &Scratch) -> f64 {
        let g = &self.graph;
        let mut sum = Sum::default();
        for i in 0..g.len() {
            let pi = &s.points[i];
            let mut row = 0.0;
            for (&j, &k) in g.neighbours(i).iter().zip(&g.k) {
                let pj = &s.points[j as usize];
                let pf = pair_flux::<ST, SR>(pi, pj, k);
                row += pf.j * pf.xj + pf.q * pf.xq;
            }
            sum.add(row);
        }
        0.5 * sum.value()
    }

    /// Surface energy `E_st = -(N0^2 c / 4) sum_i sum_j F_ij (x_i - x_j)^2` (0 if `q = 0`).
    pub fn surface_energy(&self, y: &[f64]) -> f64 {
        if !self.terms.surface_tension {
            return 0.0;
        }
        let g = &self.graph;
        let mut sum = Sum::default();
        for i in 0..g.len() {
            let xi = y[2 * i];
            let mut row = 0.0;
            for (&j, &f) in g.neighbours(i).iter().zip(&g.f) {
                let d = xi - y[2 * j as usize];
                row += f * d * d;
            }
            sum.add(row);
        }
        // -(N0^2 c / 4) = N0 * mu_hat_coef / 4.
        0.25 * self.fluid.n_mol * self.mu_hat_coef * sum.value()
    }

    /// Everything the trace reports about state `y`.
    pub fn observe(&self, y: &[f64], s: &mut Scratch) -> Result<Observables, Unphysical> {
        self.thermo_pass(y, s)?;
        let f = &self.fluid;
        let mut u = Sum::default();
        let mut u_abs = Sum::default();
        let mut ent = Sum::default();
        let mut mass = Sum::default();
        let mut tsum = Sum::default();
        let mut o = Observables {
            t_min: f64::INFINITY,
            t_max: f64::NEG_INFINITY,
            x_min: f64::INFINITY,
            x_max: f64::NEG_INFINITY,
            mu_min: f64::INFINITY,
            mu_max: f64::NEG_INFINITY,
            mu_total_min: f64::INFINITY,
            mu_total_max: f64::NEG_INFINITY,
            ..Default::default()
        };
        for (i, p) in s.points.iter().enumerate() {
            let x = y[2 * i];
            let ui = y[2 * i + 1];
            u.add(ui);
            u_abs.add(ui.abs());
            ent.add(f.entropy_xt(x, p.t));
            mass.add(x);
            tsum.add(p.t);
            let mu = p.mu_t * p.t;
            o.t_min = o.t_min.min(p.t);
            o.t_max = o.t_max.max(p.t);
            o.x_min = o.x_min.min(x);
            o.x_max = o.x_max.max(x);
            o.mu_min = o.mu_min.min(mu);
            o.mu_max = o.mu_max.max(mu);
            o.mu_total_min = o.mu_total_min.min(mu + p.mu_hat);
            o.mu_total_max = o.mu_total_max.max(mu + p.mu_hat);
        }
        o.surface_energy = self.surface_energy(y);
        o.internal_energy = u.value();
        o.energy_scale = u_abs.value() + o.surface_energy;
        o.energy = o.internal_energy + o.surface_energy;
        o.entropy = ent.value();
        o.mass_a = mass.value();
        o.t_mean = tsum.value() / self.particles() as f64;
        o.entropy_production = self.entropy_production(s);
        Ok(o)
    }
}

fn rhs_impl<const ST: bool, const SR: bool>(
    m: &Model,
    y: &[f64],
    dy: &mut [f64],
    s: &mut Scratch,
) -> Result<(), Unphysical> {
    m.thermo_pass(y, s)?;
    let g = &m.graph;
    let inv_mass = 1.0 / m.fluid.n_mol;
    let pts = &s.points;
    let n2 = 2 * g.len();
    dy[..n2]
        .par_chunks_mut(2 * CHUNK)
        .enumerate()
        .for_each(|(c, out)| {
            for (k, o) in out.chunks_exact_mut(2).enumerate() {
                let i = c * CHUNK + k;
                let pi = &pts[i];
                let (mut jsum, mut usum) = (0.0, 0.0);
                for (&j, &kk) in g.neighbours(i).iter().zip(&g.k) {
                    let pj = &pts[j as usize];
                    let pf = pair_flux::<ST, SR>(pi, pj, kk);
                    jsum += pf.j;
                    usum += pf.q + pf.carried * pf.j;
                }
                o[0] = jsum * inv_mass;
                o[1] = usum;
            }
        });
    for (b, bath) in m.baths.iter().enumerate() {
        if bath.fixed {
            // Held exactly: no term here; the DAE residual holds T and books the heat.
            dy[n2 + b] = 0.0;
            continue;
        }
        let mut heat = 0.0;
        for &i in &bath.members {
            let p = bath.rate * (bath.target - pts[i as usize].t);
            dy[2 * i as usize + 1] += p;
            heat += p;
        }
        dy[n2 + b] = heat;
    }
    Ok(())
}

/// The invariants and extremes of one state (MODEL.md sections 3-5).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Observables {
    /// Total entropy `sum_i S(x_i, U_i)`.
    pub entropy: f64,
    /// Total energy `sum_i U_i + E_st`.
    pub energy: f64,
    /// `sum_i U_i`.
    pub internal_energy: f64,
    /// `E_st`.
    pub surface_energy: f64,
    /// `sum_i |U_i| + E_st`: the scale relative to which energy drift is measured.
    pub energy_scale: f64,
    /// `sum_i x_i`.
    pub mass_a: f64,
    /// Mean temperature.
    pub t_mean: f64,
    /// Lowest temperature.
    pub t_min: f64,
    /// Highest temperature.
    pub t_max: f64,
    /// Lowest mass fraction.
    pub x_min: f64,
    /// Highest mass fraction.
    pub x_max: f64,
    /// Lowest `mu`.
    pub mu_min: f64,
    /// Highest `mu`.
    pub mu_max: f64,
    /// Lowest `mu + mu_hat`.
    pub mu_total_min: f64,
    /// Highest `mu + mu_hat`.
    pub mu_total_max: f64,
    /// `dS/dt`.
    pub entropy_production: f64,
}

/// Neumaier's compensated sum: invariants are reported to better than their drift.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sum {
    s: f64,
    c: f64,
}

impl Sum {
    /// Adds `v`.
    #[inline]
    pub fn add(&mut self, v: f64) {
        let t = self.s + v;
        if self.s.abs() >= v.abs() {
            self.c += (self.s - t) + v;
        } else {
            self.c += (v - t) + self.s;
        }
        self.s = t;
    }

    /// The sum.
    pub fn value(&self) -> f64 {
        self.s + self.c
    }
}
