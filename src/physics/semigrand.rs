//! The semigrand-canonical sampler (MODEL.md section 11): every particle's `N_i` and `U_i`
//! free, at a bath temperature `T` and a field `dmu`, with density
//! `exp([S - (E - dmu N_A) / T] / k_B)` in `prod_i dN_i dU_i`, `E = sum U + E_st`.
//!
//! # The density factorises
//!
//! In `(x_i, T_i)` the Jacobian of `(N_i, U_i)` is the constant `m N0 D / 2`, and
//! `S_i = N0 [const + (D/2) ln T_i - mix(x_i)]`, `U_i = N0 ((D/2) T_i - n0 a g(x_i))`
//! (section 3). So the density is a product of two independent laws:
//!
//! - each `T_i` is Gamma-distributed, shape `N0 D / (2 k_B) + 1` and scale
//!   `2 k_B T / (N0 D)` (mean `T (1 + 2 k_B / (N0 D))`), whatever the `x`;
//! - the field `x` has density `exp(sum_i phi(x_i) - E_st / (k_B T))` with the local
//!   log-weight `phi(x) = -(m / k_B) mix(x) + (m n0 a g(x) + dmu m x) / (k_B T)`: a lattice
//!   field theory whose configurational energy is
//!   `H = E_st - m n0 a sum g(x_i) - dmu N_A` (what reweighting in `T` uses: the `T_i`
//!   integrate out into a factor of `T` alone).
//!
//! # The moves
//!
//! - **Local**: particle `i`'s `x_i += d`, `d` uniform in `[-w, w]`, at fixed `T_i` (so
//!   `N_i` and `U_i` both move), accepted with probability
//!   `min(1, exp(phi(x') - phi(x) - dE_st / (k_B T)))`; `dE_st = d m mu_hat_i + (d^2 / 2)
//!   W_0` with `m mu_hat_i = sum_m W_m (x_i - x_nb)` and `W_0 = sum_m W_m` over the offsets
//!   that do not wrap onto `i` itself, `W_m = m coef F_m` (section 4). An `x'` outside
//!   `(0, 1)` is refused.
//! - **Heat bath** of every `T_i` each sweep: an exact Gamma draw (Marsaglia & Tsang, ACM
//!   TOMS 26, 363 (2000)).
//! - **Clusters** (with `delta = 0` and `dmu = 0`, where `x -> 1 - x` keeps `g`, `mix`
//!   and so `phi`, `T_i` and `U_i`, and changes only `E_st`): `E_st`'s cross terms are the
//!   ferromagnetic coupling `-sum_pairs W_m phi_i phi_j` of `phi = x - 1/2`, so Wolff's
//!   embedding (Brower & Tamayo, PRL 62, 1087 (1989)) is exact: from a random particle, add
//!   each like-signed neighbour across each offset with probability
//!   `1 - exp(-2 W_m |phi_i| |phi_j| / (k_B T))`, then flip the cluster. A fixed number
//!   of clusters per sweep: in the burn-in, clusters until they have flipped one lattice
//!   (a stopping rule, fine while nothing is sampled), then the number their mean size
//!   gives, fixed (a number that followed the clusters' sizes would be a stopping rule,
//!   not a stationary kernel).
//!
//! # Parallel sweeps
//!
//! The lattice is cut along its last axis into `nb` slabs (`nb` even, each at least the
//! stencil's reach `r` thick, at most [`MOST_SLABS`]), contiguous in the particle index.
//! The even slabs move, each its particles in index order, then the odd ones: two slabs
//! of one colour are a slab apart, more than `r`, so neither reads what the other writes,
//! and the bits are the same on any number of threads. The random numbers are Philox,
//! keyed on the seed, the sweep and the particle (a cluster: its start and the seed of a
//! SplitMix64 stream its bonds draw from in the growth's fixed order, keyed on the seed,
//! the sweep and the cluster), so a resumed chain continues the same one.

use crate::physics::initial::SplitMix64;
use crate::physics::lattice::Graph;
use crate::physics::random::{key_of, normal_pair, philox4x32, uniform, Site};
use crate::physics::reduce::{Sum, CHUNK};
use crate::physics::thermo::{mixing, Fluid};
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// The `hi` words of the sampler's counters, apart from every pair's (a lattice has fewer
/// than `2^32 - 8` particles).
const MOVE_TAG: u32 = u32::MAX - 2;
const GAMMA_NORMAL_TAG: u32 = u32::MAX - 3;
const GAMMA_UNIFORM_TAG: u32 = u32::MAX - 4;
const SEED_TAG: u32 = u32::MAX - 5;

/// Most clusters a sweep builds.
pub const MOST_CLUSTERS: u32 = 1 << 16;
/// Most slabs along the last axis.
pub const MOST_SLABS: usize = 16;
/// The local moves' acceptance the burn-in tunes their width towards.
pub const TARGET_ACCEPTANCE: f64 = 0.5;
/// Attempts of a Gamma draw before the old `T_i` is kept (Marsaglia-Tsang accepts at
/// least 95 % of its attempts at shape >= 1: never reached in practice, 0.05^64 < 1e-83).
const GAMMA_ATTEMPTS: u32 = 64;

/// The ensemble: bath temperature, field, `k_B`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ensemble {
    /// The bath temperature `T`.
    pub temperature: f64,
    /// The field `dmu` (per unit A-mass).
    pub field: f64,
    /// `k_B`.
    #[serde(rename = "k_B")]
    pub k_b: f64,
}

/// The chain's state beyond the lattice's: its ensemble, seed, move width, clusters per
/// sweep, sweeps done and the counts since they were last reset.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemigrandChain {
    /// The ensemble.
    pub ensemble: Ensemble,
    /// The seed of its random numbers.
    pub seed: u64,
    /// The local move's half-width `w` in `x`.
    pub width: f64,
    /// Clusters a sweep builds (0: no cluster moves).
    pub clusters: u32,
    /// Sweeps done.
    pub sweeps: u64,
    /// Local moves tried and accepted since the counts were reset.
    pub moves: [u64; 2],
    /// Clusters built and particles they flipped since the counts were reset.
    pub flips: [u64; 2],
}

impl SemigrandChain {
    /// A chain in `ensemble` with seed `seed`; `clusters` whether it builds clusters (one
    /// a sweep to start with).
    pub fn new(ensemble: Ensemble, seed: u64, clusters: bool) -> Self {
        SemigrandChain {
            ensemble,
            seed,
            width: 0.1,
            clusters: u32::from(clusters),
            sweeps: 0,
            moves: [0; 2],
            flips: [0; 2],
        }
    }

    /// The local moves' acceptance since the counts were reset.
    pub fn acceptance(&self) -> f64 {
        self.moves[1] as f64 / self.moves[0].max(1) as f64
    }

    /// The mean cluster's size, as a fraction of the `n` particles, since the reset.
    pub fn cluster_fraction(&self, n: usize) -> f64 {
        self.flips[1] as f64 / (self.flips[0].max(1) as f64 * n as f64)
    }

    /// After a burn-in sweep: the width towards [`TARGET_ACCEPTANCE`] (by
    /// `exp(acceptance - target)`, at most 0.5), the clusters towards flipping the `n`
    /// particles once a sweep; the counts reset.
    pub fn tune(&mut self, n: usize) {
        let a = self.acceptance();
        self.width = (self.width * (a - TARGET_ACCEPTANCE).clamp(-0.5, 0.5).exp()).min(0.5);
        if self.clusters > 0 && self.flips[0] > 0 {
            let mean = self.flips[1] as f64 / self.flips[0] as f64;
            let want = (n as f64 / mean.max(1.0)).ceil();
            self.clusters = (want as u32).clamp(1, MOST_CLUSTERS);
        }
        self.moves = [0; 2];
        self.flips = [0; 2];
    }
}

/// What a semigrand sampler's checkpoint holds beyond the state: its settings and chain.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemigrandState {
    /// The chain's length and rows.
    pub settings: crate::physics::sampler::SampleSettings,
    /// The chain.
    pub chain: SemigrandChain,
}

/// One sample's observables: `m = <x> - 1/2` and its powers, the energy
/// `E = sum U + E_st`, the configurational energy `H`, and `S(k_min)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// `m = (1/n) sum x_i - 1/2`.
    pub m: f64,
    /// `E = sum_i U_i + E_st`.
    pub energy: f64,
    /// `H = E_st - m n0 a sum g(x_i) - dmu N_A`: the `x` field's energy (see the module).
    pub h: f64,
    /// `S(k_min) = |sum_j x_j exp(-i k_min . r_j)|^2 / n`, averaged over the `D` axes.
    pub s_kmin: f64,
}

/// The sampler's fixed data on a lattice: the fluid, the couplings per offset, the slabs.
#[derive(Clone, Debug)]
pub struct Semigrand<'a> {
    fluid: Fluid,
    graph: &'a Graph,
    n_side: usize,
    dim: usize,
    /// `W_m = m coef F_m` per offset.
    w: Vec<f64>,
    /// `W_0`: `W_m` summed over the offsets that do not wrap onto the particle.
    w0: f64,
    /// Whether offset `m` wraps onto the particle itself (tiny lattices).
    onto_self: Vec<bool>,
    /// The slabs' particle ranges, along the last axis.
    slabs: Vec<Range<usize>>,
    /// `cos` and `sin` of `2 pi c / n` for `c` in `0..n`.
    phase: Vec<(f64, f64)>,
}

/// The field during sweeps: `x` and its log-weight `phi(x)` as bits (each particle written
/// by one task at a time, read by others only between colours), and the `T_i`.
#[derive(Debug)]
pub struct Field {
    x: Vec<AtomicU64>,
    phi: Vec<AtomicU64>,
    t: Vec<f64>,
}

impl Field {
    /// The state `y = [x_0, U_0, ...]` of the field.
    pub fn state(&self, fluid: &Fluid) -> Vec<f64> {
        let mut y = Vec::with_capacity(2 * self.x.len());
        for (x, &t) in self.x.iter().zip(&self.t) {
            let x = f64::from_bits(x.load(Relaxed));
            y.push(x);
            y.push(fluid.energy(x, t));
        }
        y
    }

    /// The mass fractions.
    pub fn x(&self) -> Vec<f64> {
        self.x
            .iter()
            .map(|v| f64::from_bits(v.load(Relaxed)))
            .collect()
    }
}

impl<'a> Semigrand<'a> {
    /// The sampler of `model`'s fluid, lattice and surface tension.
    pub fn of(model: &'a crate::physics::model::Model) -> Self {
        let lat = model.lattice();
        let offsets: Vec<[i64; 3]> = (model.graph().weights().offsets().iter())
            .map(|o| [o[0], o[1], o[2]])
            .collect();
        Semigrand::new(
            model.fluid(),
            model.graph(),
            model.mu_hat_coefficient(),
            (lat.n, lat.dim),
            &offsets,
        )
    }

    /// The sampler of `fluid` on `graph` (a lattice of `n_side^dim`), surface tension's
    /// `mu_hat` coefficient `coef` (0: none), `offsets` the graph's lattice offsets.
    pub fn new(
        fluid: &Fluid,
        graph: &'a Graph,
        coef: f64,
        (n_side, dim): (usize, usize),
        offsets: &[[i64; 3]],
    ) -> Self {
        let m = fluid.n_mol();
        let w: Vec<f64> = graph.f().iter().map(|f| m * coef * f).collect();
        let n = n_side as i64;
        let onto_self: Vec<bool> = offsets
            .iter()
            .map(|o| o.iter().take(dim).all(|c| c.rem_euclid(n) == 0))
            .collect();
        let w0 = (w.iter().zip(&onto_self))
            .filter(|(_, &s)| !s)
            .map(|(w, _)| w)
            .sum();
        let reach = offsets
            .iter()
            .map(|o| o[dim - 1].unsigned_abs() as usize)
            .max()
            .unwrap_or(0)
            .max(1);
        let mut nb = (n_side / reach).min(MOST_SLABS);
        nb -= nb % 2;
        let layer = n_side.pow(dim as u32 - 1);
        // One slab (moved in index order) when the lattice is too thin for two.
        let nb = nb.max(1);
        let slabs = (0..nb)
            .map(|k| (k * n_side / nb) * layer..((k + 1) * n_side / nb) * layer)
            .collect();
        let phase = (0..n_side)
            .map(|c| {
                let a = std::f64::consts::TAU * c as f64 / n_side as f64;
                (a.cos(), a.sin())
            })
            .collect();
        Semigrand {
            fluid: *fluid,
            graph,
            n_side,
            dim,
            w,
            w0,
            onto_self,
            slabs,
            phase,
        }
    }

    /// Particles.
    pub fn len(&self) -> usize {
        self.graph.len()
    }

    /// True for no particles.
    pub fn is_empty(&self) -> bool {
        self.graph.is_empty()
    }

    /// Slabs along the last axis (1: moved in index order).
    pub fn slabs(&self) -> usize {
        self.slabs.len()
    }

    /// Whether the cluster move is exact for this fluid and ensemble: `delta = 0` and
    /// `dmu = 0` (the symmetry `x -> 1 - x`), and a coupling to build clusters with.
    pub fn clusters_exact(&self, ensemble: &Ensemble) -> bool {
        self.fluid.delta() == 0.0 && ensemble.field == 0.0 && self.w0 > 0.0
    }

    /// `phi(x)`: the local log-weight of the module's doc.
    #[inline(always)]
    fn phi(&self, e: &Ensemble, x: f64) -> f64 {
        let f = &self.fluid;
        let m = f.n_mol();
        -(m / e.k_b) * mixing(x)
            + (m * f.n0() * f.a() * f.g(x) + e.field * m * x) / (e.k_b * e.temperature)
    }

    /// The field of the state `y` (interleaved `x, U`).
    pub fn field(&self, e: &Ensemble, y: &[f64]) -> Field {
        let n = self.len();
        let x: Vec<f64> = (0..n).map(|i| y[2 * i]).collect();
        Field {
            phi: x
                .iter()
                .map(|&v| AtomicU64::new(self.phi(e, v).to_bits()))
                .collect(),
            t: (0..n)
                .map(|i| self.fluid.temperature(x[i], y[2 * i + 1]))
                .collect(),
            x: x.into_iter().map(|v| AtomicU64::new(v.to_bits())).collect(),
        }
    }

    /// One sweep: every particle's local move (the slabs' colours in turn), the clusters,
    /// the heat bath of every `T_i`. A `burn_in` sweep builds clusters until they have
    /// flipped as many particles as the lattice holds (a stopping rule: fine while nothing
    /// is sampled, and what [`SemigrandChain::tune`] measures); a sampling sweep builds the
    /// chain's fixed number.
    pub fn sweep(&self, chain: &mut SemigrandChain, field: &mut Field, burn_in: bool) {
        let key = key_of(chain.seed);
        let c = *chain;
        let mut moves = [0u64; 2];
        let slab = |s: usize| {
            let mut t = [0u64; 2];
            for i in self.slabs[s].clone() {
                t[0] += 1;
                t[1] += u64::from(self.local_move(&c, key, field, i));
            }
            t
        };
        for colour in 0..2.min(self.slabs.len()) {
            let of_colour = (colour..self.slabs.len()).step_by(2);
            let tallies: Vec<[u64; 2]> = if self.len() <= CHUNK {
                of_colour.map(slab).collect()
            } else {
                of_colour
                    .collect::<Vec<_>>()
                    .into_par_iter()
                    .map(slab)
                    .collect()
            };
            for t in tallies {
                moves[0] += t[0];
                moves[1] += t[1];
            }
        }
        chain.moves[0] += moves[0];
        chain.moves[1] += moves[1];
        if chain.clusters > 0 {
            let mut stamp = vec![u32::MAX; self.len()];
            let mut members = Vec::new();
            let (mut k, mut flipped) = (0, 0);
            while (burn_in && flipped < self.len() && k < MOST_CLUSTERS)
                || (!burn_in && k < chain.clusters)
            {
                let size = self.cluster(&c, key, field, k, (&mut stamp, &mut members));
                chain.flips[0] += 1;
                chain.flips[1] += size as u64;
                flipped += size;
                k += 1;
            }
        }
        self.heat_bath(&c, key, field);
        chain.sweeps += 1;
    }

    /// Particle `i`'s local move; whether it was accepted.
    #[inline(always)]
    fn local_move(&self, c: &SemigrandChain, key: [u32; 2], field: &Field, i: usize) -> bool {
        let e = &c.ensemble;
        let ld = |j: usize| f64::from_bits(field.x[j].load(Relaxed));
        let r = philox4x32(
            [
                i as u32,
                MOVE_TAG,
                c.sweeps as u32,
                ((c.sweeps >> 32) as u32) << 16,
            ],
            key,
        );
        let unit = |a: u32, b: u32| {
            ((u64::from(a) << 21 ^ u64::from(b) >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
        };
        let d = c.width * (2.0 * unit(r[0], r[1]) - 1.0);
        let xi = ld(i);
        let x2 = xi + d;
        if !(x2 > 0.0 && x2 < 1.0) {
            return false;
        }
        let mut s = 0.0;
        for (&j, &w) in self.graph.neighbours(i).iter().zip(&self.w) {
            s += w * (xi - ld(j as usize));
        }
        let de_st = d * s + 0.5 * d * d * self.w0;
        let phi2 = self.phi(e, x2);
        let phi1 = f64::from_bits(field.phi[i].load(Relaxed));
        let log_a = phi2 - phi1 - de_st / (e.k_b * e.temperature);
        if log_a >= 0.0 || unit(r[2], r[3]).ln() < log_a {
            field.x[i].store(x2.to_bits(), Relaxed);
            field.phi[i].store(phi2.to_bits(), Relaxed);
            return true;
        }
        false
    }

    /// Cluster `k` of the sweep: grown from a random particle, then flipped; its size.
    /// `stamp` marks the members (by cluster number; any values on entry but `k`),
    /// `members` is scratch.
    fn cluster(
        &self,
        c: &SemigrandChain,
        key: [u32; 2],
        field: &Field,
        k: u32,
        (stamp, members): (&mut [u32], &mut Vec<usize>),
    ) -> usize {
        let e = &c.ensemble;
        let n = self.len();
        let ld = |j: usize| f64::from_bits(field.x[j].load(Relaxed)) - 0.5;
        // The cluster's draws: its start from the counter of (cluster, sweep), then a
        // SplitMix64 stream seeded there, drawn in the growth's fixed order.
        let r = philox4x32(
            [
                k,
                SEED_TAG,
                c.sweeps as u32,
                ((c.sweeps >> 32) as u32) << 16,
            ],
            key,
        );
        let pick = ((u64::from(r[0]) << 32 | u64::from(r[1])) >> 11) as f64 / (1u64 << 53) as f64;
        let mut stream = SplitMix64::new(u64::from(r[2]) << 32 | u64::from(r[3]));
        let start = ((pick * n as f64) as usize).min(n - 1);
        let beta2 = 2.0 / (e.k_b * e.temperature);
        members.clear();
        members.push(start);
        stamp[start] = k;
        let mut next = 0;
        while next < members.len() {
            let i = members[next];
            next += 1;
            let pi = ld(i);
            for (m, &j) in self.graph.neighbours(i).iter().enumerate() {
                let j = j as usize;
                if self.onto_self[m] || stamp[j] == k {
                    continue;
                }
                let pj = ld(j);
                let pp = pi * pj;
                if !(pp > 0.0) {
                    continue;
                }
                let u = ((stream.next_u64() >> 11) + 1) as f64 / (1u64 << 53) as f64;
                if bond(u, beta2 * self.w[m] * pp) {
                    stamp[j] = k;
                    members.push(j);
                }
            }
        }
        for &i in members.iter() {
            let x = f64::from_bits(field.x[i].load(Relaxed));
            field.x[i].store((1.0 - x).to_bits(), Relaxed);
        }
        members.len()
    }

    /// Every `T_i` drawn afresh from its Gamma law (the module's doc), in fixed chunks.
    fn heat_bath(&self, c: &SemigrandChain, key: [u32; 2], field: &mut Field) {
        let e = &c.ensemble;
        let f = &self.fluid;
        let rate = f.n_mol() * f.dim() as f64 / (2.0 * e.k_b);
        let shape = rate + 1.0;
        let scale = e.temperature / rate;
        let d = shape - 1.0 / 3.0;
        let cc = 1.0 / (9.0 * d).sqrt();
        let sweep = c.sweeps;
        let draw = |(chunk, ts): (usize, &mut [f64])| {
            for (o, t) in ts.iter_mut().enumerate() {
                let i = (chunk * CHUNK + o) as u32;
                if let Some(g) = gamma(key, i, sweep, d, cc) {
                    *t = g * scale;
                }
            }
        };
        if self.len() <= CHUNK {
            draw((0, &mut field.t));
        } else {
            field.t.par_chunks_mut(CHUNK).enumerate().for_each(draw);
        }
    }

    /// The observables of the field now (fixed-order sums: the same bits on any number of
    /// threads).
    pub fn observe(&self, e: &Ensemble, field: &Field) -> Observation {
        let n = self.len();
        let f = &self.fluid;
        let layer = |d: usize| self.n_side.pow(d as u32);
        // Per chunk: sum x, sum g, sum U, the E_st double sum, and per axis the Fourier sum.
        let part = |ch: usize| {
            let mut p = [0.0; 10];
            for i in ch * CHUNK..((ch + 1) * CHUNK).min(n) {
                let x = f64::from_bits(field.x[i].load(Relaxed));
                p[0] += x;
                p[1] += f.g(x);
                p[2] += f.energy(x, field.t[i]);
                let mut row = 0.0;
                for (&j, &w) in self.graph.neighbours(i).iter().zip(&self.w) {
                    let dx = x - f64::from_bits(field.x[j as usize].load(Relaxed));
                    row += w * dx * dx;
                }
                p[3] += row;
                for d in 0..self.dim {
                    let (cs, sn) = self.phase[(i / layer(d)) % self.n_side];
                    p[4 + 2 * d] += x * cs;
                    p[5 + 2 * d] -= x * sn;
                }
            }
            p
        };
        let parts: Vec<[f64; 10]> = if n <= CHUNK {
            vec![part(0)]
        } else {
            (0..n.div_ceil(CHUNK)).into_par_iter().map(part).collect()
        };
        let mut s = [Sum::default(); 10];
        for p in &parts {
            for (a, v) in s.iter_mut().zip(p) {
                a.add(*v);
            }
        }
        let v: Vec<f64> = s.iter().map(|a| a.value()).collect();
        let e_st = 0.25 * v[3];
        let m_tot = f.n_mol() * v[0];
        let s_kmin = (0..self.dim)
            .map(|d| (v[4 + 2 * d].powi(2) + v[5 + 2 * d].powi(2)) / n as f64)
            .sum::<f64>()
            / self.dim as f64;
        Observation {
            m: v[0] / n as f64 - 0.5,
            energy: v[2] + e_st,
            h: e_st - f.n_mol() * f.n0() * f.a() * v[1] - e.field * m_tot,
            s_kmin,
        }
    }
}

/// Whether a bond of strength `x >= 0` is set by the uniform `u`: `u > exp(-x)`, decided
/// by the bounds `1 - x + x^2/2 - x^3/6 <= exp(-x) <= 1 - x + x^2/2` where they suffice
/// (all but about `x^3 / 6` of the draws), the exponential itself otherwise: the same
/// decision but where `u` lies within rounding of a bound.
#[inline(always)]
fn bond(u: f64, x: f64) -> bool {
    let upper = 1.0 - x + 0.5 * x * x;
    let lower = upper - x * x * x / 6.0;
    if u > upper {
        return true;
    }
    if u <= lower {
        return false;
    }
    u > (-x).exp()
}

/// A standard Gamma draw of shape `d + 1/3` (`cc = 1 / sqrt(9 d)`) by Marsaglia and Tsang,
/// its attempts keyed on the particle, the sweep and the attempt; `None` (keep the old
/// value) after [`GAMMA_ATTEMPTS`] refusals.
#[inline(always)]
fn gamma(key: [u32; 2], i: u32, sweep: u64, d: f64, cc: f64) -> Option<f64> {
    for attempt in 0..GAMMA_ATTEMPTS {
        let site = |hi| Site {
            lo: i,
            hi,
            step: sweep,
            node: attempt,
        };
        let z = normal_pair(key, site(GAMMA_NORMAL_TAG))[0];
        let v = 1.0 + cc * z;
        if v <= 0.0 {
            continue;
        }
        let v = v * v * v;
        let u = uniform(key, site(GAMMA_UNIFORM_TAG));
        let z2 = z * z;
        if u < 1.0 - 0.0331 * z2 * z2 || u.ln() < 0.5 * z2 + d * (1.0 - v + v.ln()) {
            return Some(d * v);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bond_decided_by_the_bounds_is_the_exponentials_decision() {
        // Over a scan of strengths and uniforms, dense near each bound.
        let mut differ = 0;
        let mut by_exp = 0;
        for i in 0..=400 {
            let x = 4.0 * (i as f64 / 400.0).powi(2);
            for j in 1..=2000 {
                let u = j as f64 / 2000.0;
                let near = [(1.0 - x + 0.5 * x * x), (-x).exp()];
                for u in [u, near[0] * (1.0 + 1e-9), near[1] * (1.0 - 1e-9)] {
                    if u > 0.0 && u <= 1.0 {
                        differ += usize::from(bond(u, x) != (u > (-x).exp()));
                    }
                }
                let upper = 1.0 - x + 0.5 * x * x;
                if x <= 0.5 {
                    by_exp += usize::from(u <= upper && u > upper - x * x * x / 6.0);
                }
            }
        }
        assert_eq!(differ, 0);
        // Up to x = 0.5 (the far neighbours' bonds) the bounds decide all but a percent.
        let scanned = 3
            * 2000
            * (0..=400)
                .filter(|i| 4.0 * (*i as f64 / 400.0).powi(2) <= 0.5)
                .count();
        assert!(
            (by_exp as f64) < 0.01 * scanned as f64,
            "{by_exp} of {scanned}"
        );
    }
}
