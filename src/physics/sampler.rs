//! Metropolis pair-exchange Monte Carlo of `exp(S / k_B)` at fixed total A-mass and energy
//! (MODEL.md section 9's stationary law): the independent reference of the fluctuating
//! dynamics, and the fast route to equilibrium.
//!
//! A sweep pairs every particle with another, at random (a random perfect matching of the
//! whole lattice; an odd one out waits), and each pair `(a, b)` makes two moves in turn:
//!
//! - **mass**: `N_a += d`, `N_b -= d`, `d` uniform in `[-w_N, w_N]`, the energies kept
//!   (with surface tension, `U_a` and `U_b` each give up half the change of `E_st`, so
//!   `E = sum U + E_st` stays fixed);
//! - **energy**: `U_a += e`, `U_b -= e`, `e` uniform in `[-w_U, w_U]`.
//!
//! Each is accepted with probability `min(1, exp(dS / k_B))`, and refused outright when it
//! would leave `0 < x < 1`, `T > 0` (where the target density is 0). Both moves are their
//! own inverse (`d -> -d`; the surface-tension shift of the energies is undone exactly),
//! with unit Jacobian on the surface of fixed totals, so each satisfies detailed balance
//! with respect to `exp(S / k_B)` there; so does every sweep, which composes them. The
//! pairs are not neighbours: any two particles may exchange, which decorrelates the long
//! wavelengths in a few sweeps (local exchange is model-B dynamics, slow).
//!
//! Without surface tension `S = sum_i S_i` and a sweep's pairs are independent: they move
//! in parallel over fixed chunks, the same bits for any thread count. With it, a move's
//! `dE_st` reads the pairs' neighbours, and the pairs move one after another in their
//! order. The widths `w_N`, `w_U` are tuned during the burn-in towards an acceptance of
//! 0.4 and then fixed (a chain with moving widths is not stationary).

use crate::physics::lattice::Graph;
use crate::physics::random::{key_of, philox4x32, Site};
use crate::physics::reduce::CHUNK;
use crate::physics::thermo::Fluid;
use rayon::prelude::*;

/// The `hi` word of the sampler's counters (no pair of particles has it: the lattice has
/// fewer than `2^32 - 2` particles), apart from the noise's.
const MOVE_TAG: u32 = u32::MAX;
/// The `hi` word of the sweep's matching.
const MATCH_TAG: u32 = u32::MAX - 1;

/// The acceptance a burn-in tunes the widths towards.
pub const TARGET_ACCEPTANCE: f64 = 0.4;

/// The sampler's state beyond the lattice's: `k_B`, the seed, the widths, the sweeps
/// done and the moves' counts.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chain {
    /// `k_B`.
    #[serde(rename = "k_B")]
    pub k_b: f64,
    /// The seed of its random numbers.
    pub seed: u64,
    /// The mass move's width `w_N` (A-mass).
    pub width_n: f64,
    /// The energy move's width `w_U`.
    pub width_u: f64,
    /// Sweeps done.
    pub sweeps: u64,
    /// Mass moves tried and accepted, and energy moves, since the counts were last reset.
    pub counts: [u64; 4],
}

impl Chain {
    /// A chain at `k_B` with widths from the Gaussian estimate at `(x, T)`: `w_N` one
    /// standard deviation of `N_i` at fixed `T` (`m sqrt(k_B T / (m dmu/dx))`, capped at
    /// a tenth of `m`), `w_U` one of `U_i` at fixed `x` (`T sqrt(k_B C_V)`).
    pub fn new(fluid: &Fluid, k_b: f64, seed: u64, x: f64, t: f64) -> Self {
        let m = fluid.n_mol();
        let dmu = fluid.dmu_dx(x, t).abs().max(1e-3);
        let sd_x = (k_b * t / (m * dmu)).sqrt().min(0.1);
        let cv = 1.0 / fluid.dt_du();
        Chain {
            k_b,
            seed,
            width_n: m * sd_x,
            width_u: t * (k_b * cv).sqrt(),
            sweeps: 0,
            counts: [0; 4],
        }
    }

    /// The acceptance of the mass and the energy moves since the counts were reset.
    pub fn acceptance(&self) -> [f64; 2] {
        let c = &self.counts;
        [
            c[1] as f64 / c[0].max(1) as f64,
            c[3] as f64 / c[2].max(1) as f64,
        ]
    }

    /// Moves the widths towards [`TARGET_ACCEPTANCE`] after a burn-in sweep (by
    /// `exp(acceptance - target)` each), and resets the counts.
    pub fn tune(&mut self) {
        let [a, b] = self.acceptance();
        let m = |w: f64, a: f64| w * (a - TARGET_ACCEPTANCE).clamp(-0.5, 0.5).exp();
        self.width_n = m(self.width_n, a);
        self.width_u = m(self.width_u, b);
        self.counts = [0; 4];
    }
}

/// How long a chain runs and how often it is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleSettings {
    /// Sweeps in all (the burn-in included).
    pub sweeps: u64,
    /// Sweeps of the burn-in: the widths are tuned, nothing is averaged.
    pub burn_in: u64,
    /// A trace row (and structure block) every this many sweeps.
    pub every: u64,
}

impl SampleSettings {
    /// The settings, checked: `sweeps >= 1`, `burn_in < sweeps`, `every` in `1..=sweeps`,
    /// each refused by its flag's name.
    pub fn new(
        sweeps: u64,
        burn_in: Option<u64>,
        every: Option<u64>,
    ) -> Result<Self, crate::error::SceneError> {
        if sweeps == 0 {
            return Err(crate::error::SceneError::new("--sweeps", "0", ">= 1"));
        }
        let burn_in = burn_in.unwrap_or(sweeps / 10);
        if burn_in >= sweeps {
            return Err(crate::error::SceneError::new(
                "--burn-in",
                burn_in.to_string(),
                format!("< --sweeps = {sweeps} (sweeps must remain to average)"),
            ));
        }
        let every = every.unwrap_or((sweeps / 100).max(1));
        if every == 0 || every > sweeps {
            return Err(crate::error::SceneError::new(
                "--every",
                every.to_string(),
                format!("in 1..={sweeps} (at most --sweeps)"),
            ));
        }
        Ok(SampleSettings {
            sweeps,
            burn_in,
            every,
        })
    }

    /// The rows after the initial one.
    pub fn rows(&self) -> u64 {
        self.sweeps.div_ceil(self.every)
    }

    /// The sweep of row `r` (row 0 the start).
    pub fn sweep_of(&self, r: u64) -> u64 {
        (r * self.every).min(self.sweeps)
    }
}

/// What a sampler's checkpoint holds beyond a run's: its settings and chain.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SamplerState {
    /// The settings.
    pub settings: SampleSettings,
    /// The chain.
    pub chain: Chain,
}

/// The Philox block of a site: its counter the site's particles and step.
#[inline(always)]
fn block(key: [u32; 2], site: Site) -> [u32; 4] {
    philox4x32(
        [
            site.lo,
            site.hi,
            site.step as u32,
            ((site.step >> 32) as u32) << 16,
        ],
        key,
    )
}

/// Two uniforms in `[0, 1)` and two in `[-1, 1)` of a site.
#[inline(always)]
fn uniforms(key: [u32; 2], site: Site) -> [f64; 4] {
    let r = block(key, site);
    let u = |w: u32| (w >> 8) as f64 * (1.0 / (1u32 << 24) as f64);
    [u(r[0]), u(r[1]), 2.0 * u(r[2]) - 1.0, 2.0 * u(r[3]) - 1.0]
}

/// The sweep's random perfect matching of `n` particles: a Fisher-Yates shuffle whose
/// draws are keyed on the sweep and the position, so a sweep's matching is a function of
/// the seed and the sweep alone.
pub fn matching(n: usize, key: [u32; 2], sweep: u64) -> Vec<u32> {
    let mut p: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        let site = Site {
            lo: i as u32,
            hi: MATCH_TAG,
            step: sweep,
            node: 0,
        };
        let r = block(key, site);
        let w = u64::from(r[0]) | u64::from(r[1]) << 32;
        // Lemire's multiply-shift: uniform in 0..=i to within 2^-64.
        let j = ((u128::from(w) * (i as u128 + 1)) >> 64) as usize;
        p.swap(i, j);
    }
    p
}

/// The entropy of one particle at `(N, U)`, or `None` outside `0 < x < 1`, `T > 0`.
#[inline(always)]
fn entropy_of(fluid: &Fluid, n: f64, u: f64) -> Option<f64> {
    let x = n / fluid.n_mol();
    let t = fluid.temperature(x, u);
    (x > 0.0 && x < 1.0 && t > 0.0 && t.is_finite()).then(|| fluid.entropy(x, u))
}

/// The outcome of one pair's moves: `[mass tried, accepted, energy tried, accepted]`.
type Tally = [u64; 4];

/// A pair after its moves: each particle's index and new `(x, U)`, and the tally.
type Moved = (usize, [f64; 2], usize, [f64; 2], Tally);

/// Both moves of the pair `(a, b)` (`a`'s and `b`'s `(x, U)` in `pa`, `pb`), the energies
/// shifted by `-de_st / 2` each with a mass move (`de_st(d)` the change of `E_st`, 0
/// without surface tension).
#[inline(always)]
fn pair_moves(
    fluid: &Fluid,
    chain: &Chain,
    u: [f64; 4],
    pa: &mut [f64],
    pb: &mut [f64],
    de_st: &mut dyn FnMut(f64) -> f64,
) -> Tally {
    let m = fluid.n_mol();
    let mut tally = [1, 0, 1, 0];
    let s0 = entropy_of(fluid, m * pa[0], pa[1]).zip(entropy_of(fluid, m * pb[0], pb[1]));
    let Some((sa, sb)) = s0 else {
        return tally;
    };
    // Mass.
    let d = chain.width_n * u[2];
    let half = 0.5 * de_st(d / m);
    let (na, nb) = (m * pa[0] + d, m * pb[0] - d);
    let (ua, ub) = (pa[1] - half, pb[1] - half);
    let (mut sa, mut sb) = (sa, sb);
    if let (Some(a), Some(b)) = (entropy_of(fluid, na, ua), entropy_of(fluid, nb, ub)) {
        if u[0].ln() < (a + b - sa - sb) / chain.k_b {
            (pa[0], pa[1], pb[0], pb[1]) = (na / m, ua, nb / m, ub);
            (sa, sb) = (a, b);
            tally[1] = 1;
        }
    }
    // Energy.
    let e = chain.width_u * u[3];
    let (ua, ub) = (pa[1] + e, pb[1] - e);
    if let (Some(a), Some(b)) = (
        entropy_of(fluid, m * pa[0], ua),
        entropy_of(fluid, m * pb[0], ub),
    ) {
        if u[1].ln() < (a + b - sa - sb) / chain.k_b {
            pa[1] = ua;
            pb[1] = ub;
            tally[3] = 1;
        }
    }
    tally
}

/// One sweep of the chain over the lattice state `y` (interleaved `x, U`) of `fluid` on
/// `graph`, with surface tension's `mu_hat` coefficient `coef` (0: none).
pub fn sweep(fluid: &Fluid, graph: &Graph, coef: f64, chain: &mut Chain, y: &mut [f64]) {
    let n = graph.len();
    let key = key_of(chain.seed);
    let order = matching(n, key, chain.sweeps);
    let pairs = n / 2;
    let site = |k: usize| Site {
        lo: k as u32,
        hi: MOVE_TAG,
        step: chain.sweeps,
        node: 0,
    };
    let c = *chain;
    let tally = if coef == 0.0 {
        // Independent pairs: in parallel, each pair's draws its own.
        let moved: Vec<Moved> = (0..pairs)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|k| {
                let (a, b) = (order[2 * k] as usize, order[2 * k + 1] as usize);
                let mut pa = [y[2 * a], y[2 * a + 1]];
                let mut pb = [y[2 * b], y[2 * b + 1]];
                let t = pair_moves(
                    fluid,
                    &c,
                    uniforms(key, site(k)),
                    &mut pa,
                    &mut pb,
                    &mut |_| 0.0,
                );
                (a, pa, b, pb, t)
            })
            .collect();
        let mut tally = [0u64; 4];
        for (a, pa, b, pb, t) in moved {
            y[2 * a..2 * a + 2].copy_from_slice(&pa);
            y[2 * b..2 * b + 2].copy_from_slice(&pb);
            for q in 0..4 {
                tally[q] += t[q];
            }
        }
        tally
    } else {
        let mut tally = [0u64; 4];
        let n_mol = fluid.n_mol();
        for k in 0..pairs {
            let (a, b) = (order[2 * k] as usize, order[2 * k + 1] as usize);
            let mut pa = [y[2 * a], y[2 * a + 1]];
            let mut pb = [y[2 * b], y[2 * b + 1]];
            let ys: &[f64] = y;
            let mut de = |dx: f64| surface_change(graph, n_mol, coef, ys, a, b, dx);
            let t = pair_moves(fluid, &c, uniforms(key, site(k)), &mut pa, &mut pb, &mut de);
            y[2 * a..2 * a + 2].copy_from_slice(&pa);
            y[2 * b..2 * b + 2].copy_from_slice(&pb);
            for q in 0..4 {
                tally[q] += t[q];
            }
        }
        tally
    };
    for q in 0..4 {
        chain.counts[q] += tally[q];
    }
    chain.sweeps += 1;
}

/// The change of `E_st = (N0 coef / 4) sum_i sum_j F_ij (x_i - x_j)^2` when `x_a` rises by
/// `dx` and `x_b` falls by it: the terms of both particles' neighbourhoods, the pair
/// `(a, b)` itself once if they are neighbours.
fn surface_change(g: &Graph, n_mol: f64, coef: f64, y: &[f64], a: usize, b: usize, dx: f64) -> f64 {
    let x = |i: usize| y[2 * i];
    let moved = |i: usize| {
        if i == a {
            x(a) + dx
        } else if i == b {
            x(b) - dx
        } else {
            x(i)
        }
    };
    let mut change = 0.0;
    for (centre, other) in [(a, b), (b, a)] {
        for (&j, &f) in g.neighbours(centre).iter().zip(g.f()) {
            let j = j as usize;
            if j == other && centre == b {
                continue; // the pair (a, b), counted from a
            }
            let before = (x(centre) - x(j)).powi(2);
            let after = (moved(centre) - moved(j)).powi(2);
            change += f * (after - before);
        }
    }
    // Each unordered pair appears twice in the double sum.
    0.5 * n_mol * coef * change
}
