//! Metropolis-adjusted pair steps (MODEL.md section 10): the fluctuating equations of
//! section 9 split into their pairs, each pair's Euler-Maruyama step proposed and then
//! accepted or refused by Metropolis-Hastings with the exact ratio.
//!
//! # One pair move
//!
//! Pair `{i, j}` with every other particle held. Its state is `w = (N_i, U_i)`; the
//! partner follows from the conserved totals, `N_j' = N_i + N_j - N_i'` and
//! `U_j' = U_i + U_j - U_i' - dE_st` (the surface energy's change, exact: `E_st` is
//! quadratic in `x`, so for `x_i += d`, `x_j -= d` it changes by
//! `m d (mu_hat_i - mu_hat_j) + m mu' d^2`, `mu' = coef (sum_k F_ik + F_ij)`). The proposal
//! is `w' = w + h f(w) + sqrt(2 k_B h K) P l xi`, with `f = M_w dS/dw + k_B div_w M_w` the
//! pair's drift (its fluxes `(J, Q + g J)` and Ito term, the same
//! [`crate::physics::fluctuations::pair_increment`] the Euler-Maruyama scheme sums),
//! `P = [[1, 0], [g, 1]]`, `g = (sig - dmh) / 2`, and `l l^T = L_p = [[A, B], [B, C]]`. It is
//! accepted with probability
//! `min(1, exp(dS / k_B) q(w | w') / q(w' | w))`; a proposal with `x` outside `(0, 1)` or
//! `T <= 0` for either particle has density 0 and is refused, the pair keeping its state.
//! Given the rest of the lattice the pair's density in `w` is `exp(S / k_B)` with unit
//! Jacobian, so every move keeps `exp(S / k_B)` on the surface of fixed A-mass and energy
//! exactly, at any step, and keeps both totals to round-off, surface tension included.
//!
//! # Sweeps
//!
//! A step of length `dt` is a sweep over every pair with pair steps of `dt / 2`, then the
//! same sweep in reverse order (a symmetric splitting: second order as `dt -> 0`). The
//! pairs are `(i, i + o_m)` for the forward half of the neighbour offsets. The lattice is
//! cut into `nb^D` blocks, `nb` even, at least `4 r` particles a side (`r` the stencil's
//! reach), coloured by the parity of their coordinates (`2^D` colours): a block's pairs
//! write at most `r` beyond it and read at most `2 r` beyond it (the `mu_hat` of their
//! ends), so two blocks of one colour, a block apart, neither read nor write what the
//! other writes. The blocks of a colour move in parallel, each its pairs in a fixed order
//! on a copy of its neighbourhood, and the colours one after the other: the same bits on
//! any number of threads. A lattice too small for two blocks a side moves its pairs one
//! after another. The random numbers are counter-based (Philox), keyed on the seed, the
//! step, the pair and the stage (forward, reverse), so a run resumed from a checkpoint
//! continues the same chain.

use crate::error::Unphysical;
use crate::integrate::rk4::{equal_steps, Interval};
use crate::parallel::comm::World;
use crate::physics::fluctuations::{ito_rows, Thermal, TransportDerivs};
use crate::physics::model::{by_terms, Model};
use crate::physics::pair::{pair_flux, Point, PointDerivs};
use crate::physics::random::{key_of, normal_pair, uniform, Site};
use crate::physics::thermo::Fluid;
use crate::physics::Transport;
use rayon::prelude::*;
use std::time::Instant;

/// The step the pair scheme takes when a scene gives no `solver.dt`, as a multiple of
/// Euler-Maruyama's stability limit `2 / rho`.
pub const PAIR_DEFAULT_MULTIPLE: f64 = 2.0;

/// The node field of the Gaussians' counters (plus the stage), apart from the Brownian
/// bridge's nodes of the fixed-step schemes.
const NODE_NORMALS: u32 = 0xF00;
/// The node field of the acceptance draws' counters (plus the stage).
const NODE_UNIFORM: u32 = 0xF08;

/// Fewest particles a block has along an axis, in units of the stencil's reach.
const BLOCK_REACHES: usize = 4;
/// Most blocks along an axis (larger lattices get larger blocks).
const MOST_BLOCKS: [usize; 2] = [16, 8];

/// What the pair moves did: proposed, accepted, and refused at the edge of the physical
/// domain, for mass (an `x` outside `(0, 1)`) and for heat (a `T <= 0`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoveStats {
    /// Pair moves proposed.
    pub proposed: u64,
    /// Pair moves accepted.
    pub accepted: u64,
    /// Proposals refused because an `x` left `(0, 1)`.
    pub refused_mass_edge: u64,
    /// Proposals refused because a `T` was not positive (and finite).
    pub refused_heat_edge: u64,
    /// One-direction sweeps over every pair (two a step).
    pub sweeps: u64,
}

impl MoveStats {
    /// The fraction of proposals accepted (0 before any).
    pub fn acceptance(&self) -> f64 {
        self.accepted as f64 / self.proposed.max(1) as f64
    }

    fn add(&mut self, o: &MoveStats) {
        self.proposed += o.proposed;
        self.accepted += o.accepted;
        self.refused_mass_edge += o.refused_mass_edge;
        self.refused_heat_edge += o.refused_heat_edge;
    }
}

/// The fixed partition of the lattice's pairs into blocks and colours.
#[derive(Clone, Debug)]
struct Plan {
    n: usize,
    dim: usize,
    reach: usize,
    /// Block boundaries along each axis (`nb + 1` values from 0 to `n`); one block when
    /// the lattice is too small for two.
    cuts: Vec<usize>,
    /// The blocks of each colour, by block coordinates.
    colours: Vec<Vec<[usize; 3]>>,
    /// The offsets' indices of the forward half, in offset order.
    forward: Vec<usize>,
    /// Every offset, as lattice vectors.
    offsets: Vec<[i64; 3]>,
}

impl Plan {
    fn new(model: &Model) -> Self {
        let lat = model.lattice();
        let (n, dim) = (lat.n, lat.dim);
        let offsets: Vec<[i64; 3]> = model
            .graph()
            .weights()
            .offsets()
            .iter()
            .map(|o| [o[0], o[1], o[2]])
            .collect();
        let reach = offsets
            .iter()
            .flat_map(|o| o.iter().map(|c| c.unsigned_abs() as usize))
            .max()
            .unwrap_or(0)
            .max(1);
        // The offsets run in lexicographic order of (z, y, x) and the set is symmetric,
        // so the mirror of offset m is per - 1 - m: the second half is the forward one.
        let per = offsets.len();
        let forward = (per / 2..per).collect();
        let most = MOST_BLOCKS[usize::from(dim == 3)];
        let mut nb = (n / (BLOCK_REACHES * reach)).min(most);
        nb -= nb % 2;
        if nb < 2 {
            nb = 1;
        }
        let cuts = (0..=nb).map(|k| k * n / nb).collect();
        let mut colours = vec![Vec::new(); if nb == 1 { 1 } else { 1 << dim }];
        let nz = if dim == 3 { nb } else { 1 };
        for bz in 0..nz {
            for by in 0..nb {
                for bx in 0..nb {
                    let c = if nb == 1 {
                        0
                    } else {
                        (bx % 2) | (by % 2) << 1 | (bz % 2) << 2
                    };
                    colours[c].push([bx, by, bz]);
                }
            }
        }
        Plan {
            n,
            dim,
            reach,
            cuts,
            colours,
            forward,
            offsets,
        }
    }

    fn whole(&self) -> bool {
        self.cuts.len() == 2
    }
}

/// The constants of the moves: the fluid, transport, `k_B`, and per offset the pair
/// weight `K`, `F` and `mu'`.
struct Consts<'a> {
    /// The lattice's graph (none for an isolated pair).
    graph: Option<&'a crate::physics::lattice::Graph>,
    fluid: &'a Fluid,
    tr: &'a Transport,
    k_b: f64,
    m: f64,
    half_dim: f64,
    coef: f64,
    k: &'a [f64],
    f: &'a [f64],
    mu_prime: Vec<f64>,
    key: [u32; 2],
    step: u64,
    /// The pair step.
    h: f64,
    /// Per offset the noise's amplitude `sqrt(2 k_B h K)`.
    amp: Vec<f64>,
    /// Whether the proposal carries the pair's drift (a check leaves it out: the moves
    /// stay exact, the rejections grow as `h^(1/2)` instead of `h^(3/2)`).
    drift: bool,
}

/// Local copies of the particles a block's moves read: `x`, `U`, and what each move would
/// otherwise recompute at the current state (`ln x`, `ln (1 - x)`, the point without its
/// `mu_hat` and its transport derivatives), with their global indices.
#[derive(Default)]
struct Local {
    x: Vec<f64>,
    u: Vec<f64>,
    lx: Vec<f64>,
    l1x: Vec<f64>,
    pts: Vec<Point>,
    der: Vec<TransportDerivs>,
    global: Vec<u32>,
}

impl Local {
    fn push(&mut self, c: &Consts, y: &[f64], g: usize) {
        let (x, u) = (y[2 * g], y[2 * g + 1]);
        let t = c.fluid.temperature(x, u);
        let (lx, l1x) = (x.ln(), (1.0 - x).ln());
        let p = point(c, x, t, lx, l1x, 0.0);
        self.der.push(derivs(c, &p, x));
        self.pts.push(p);
        self.x.push(x);
        self.u.push(u);
        self.lx.push(lx);
        self.l1x.push(l1x);
        self.global.push(g as u32);
    }

    fn with_capacity(n: usize) -> Self {
        Local {
            x: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            lx: Vec::with_capacity(n),
            l1x: Vec::with_capacity(n),
            pts: Vec::with_capacity(n),
            der: Vec::with_capacity(n),
            global: Vec::with_capacity(n),
        }
    }
}

/// Where neighbour `m` of local particle `p` is.
trait Neighbours {
    fn of(&self, p: usize, m: usize) -> usize;
}

/// The whole lattice, in place: the graph's neighbours.
struct Whole<'a>(&'a crate::physics::lattice::Graph);

impl Neighbours for Whole<'_> {
    #[inline(always)]
    fn of(&self, p: usize, m: usize) -> usize {
        self.0.neighbours(p)[m] as usize
    }
}

/// A block's box copy: neighbour `m` at a fixed distance in the local array.
struct Boxed<'a>(&'a [isize]);

impl Neighbours for Boxed<'_> {
    #[inline(always)]
    fn of(&self, p: usize, m: usize) -> usize {
        (p as isize + self.0[m]) as usize
    }
}

/// How a proposal ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Accepted: the pair took the proposed state.
    Accepted,
    /// Refused by the Metropolis-Hastings test.
    Rejected,
    /// Refused: an `x` left `(0, 1)`.
    MassEdge,
    /// Refused: a `T` was not positive (and finite).
    HeatEdge,
}

/// A pair's drift, the factor `g` of `J` in the energy equation, and `l` (`l11`, `l21`,
/// `l22`) at a state.
struct Eval {
    drift: [f64; 2],
    g: f64,
    l: [f64; 3],
}

#[inline(always)]
fn point(c: &Consts, x: f64, t: f64, lx: f64, l1x: f64, mu_hat: f64) -> Point {
    let mut p = Point::with_log(c.fluid, c.tr, x, t, l1x - lx);
    p.mu_hat = mu_hat;
    p
}

#[inline(always)]
fn derivs(c: &Consts, p: &Point, x: f64) -> TransportDerivs {
    TransportDerivs::of(&PointDerivs::new(c.fluid, c.tr, p, x))
}

/// The pair's drift `f = M_w dS/dw + k_B div_w M_w` (per unit time, in `(N_i, U_i)`) and
/// the factors of its mobility at the points `pi`, `pj` (their transport derivatives
/// `di`, `dj`), the pair at offset `m`.
#[inline(always)]
fn evaluate<const ST: bool, const SR: bool>(
    c: &Consts,
    (pi, di): (&Point, &TransportDerivs),
    (pj, dj): (&Point, &TransportDerivs),
    m: usize,
) -> Eval {
    let k = c.k[m];
    let fl = pair_flux::<ST, SR>(pi, pj, k);
    let a = pi.a + pj.a;
    let cc = pi.c + pj.c;
    let l = if SR {
        let b = pi.b + pj.b;
        let l11 = a.sqrt();
        [l11, b / l11, (cc - b * b / a).sqrt()]
    } else {
        [a.sqrt(), 0.0, cc.sqrt()]
    };
    if !c.drift {
        return Eval {
            drift: [0.0; 2],
            g: fl.carried,
            l,
        };
    }
    // The Ito drift `k_B K (R_N, R_U)`: the fluctuations module's rows.
    let (gi, gj) = if ST {
        let (sig, dmh) = (pi.eps + pj.eps, pi.mu_hat - pj.mu_hat);
        (0.5 * (sig - dmh), 0.5 * (sig + dmh))
    } else {
        (fl.carried, fl.carried)
    };
    let mu_prime = if ST { c.mu_prime[m] } else { 0.0 };
    let [r_n, r_u] = ito_rows::<ST, SR>(di, dj, (gi, gj), a, mu_prime, 1.0 / c.m);
    let kk = c.k_b * k;
    Eval {
        drift: [fl.j + kk * r_n, fl.q + fl.carried * fl.j + kk * r_u],
        g: fl.carried,
        l,
    }
}

/// `mu_hat` of local particles `i` and `j`: `coef sum_m F_m (x_p - x_nb)`, each in offset
/// order.
#[inline(always)]
fn mu_hats<N: Neighbours>(c: &Consts, loc: &Local, nb: &N, i: usize, j: usize) -> (f64, f64) {
    let (xi, xj) = (loc.x[i], loc.x[j]);
    let (mut ai, mut aj) = (0.0, 0.0);
    // Both ends in one pass: each sum in offset order, as apart.
    for (m, &f) in c.f.iter().enumerate() {
        ai += f * (xi - loc.x[nb.of(i, m)]);
        aj += f * (xj - loc.x[nb.of(j, m)]);
    }
    (c.coef * ai, c.coef * aj)
}

/// `x ln x + (1 - x) ln (1 - x)` from the logarithms.
#[inline(always)]
fn mixing(x: f64, lx: f64, l1x: f64) -> f64 {
    x * lx + (1.0 - x) * l1x
}

/// One move of the pair `(i, j)` (local indices, `j` at offset `m` from `i`) with the
/// pair step `c.h` at stage `stage`; its outcome and the logarithm of its
/// Metropolis-Hastings ratio (`-inf` at the edge; NaN, which refuses, for a degenerate
/// mobility).
#[inline(always)]
fn pair_move<const ST: bool, const SR: bool, N: Neighbours>(
    c: &Consts,
    loc: &mut Local,
    nb: &N,
    (i, j, m): (usize, usize, usize),
    stage: u32,
) -> (Outcome, f64) {
    let (gi, gj) = (loc.global[i], loc.global[j]);
    let site = |node| Site {
        lo: gi.min(gj),
        hi: gi.max(gj),
        step: c.step,
        node,
    };
    let h = c.h;
    let xi = normal_pair(c.key, site(NODE_NORMALS + stage));
    let (x_i, x_j, u_i, u_j) = (loc.x[i], loc.x[j], loc.u[i], loc.u[j]);
    let (mut pi, mut pj) = (loc.pts[i], loc.pts[j]);
    let (mh_i, mh_j) = if ST {
        mu_hats(c, loc, nb, i, j)
    } else {
        (0.0, 0.0)
    };
    pi.mu_hat = mh_i;
    pj.mu_hat = mh_j;
    let e0 = evaluate::<ST, SR>(c, (&pi, &loc.der[i]), (&pj, &loc.der[j]), m);
    let amp = c.amp[m];
    let z0 = amp * e0.l[0] * xi[0];
    let z1 = amp * (e0.l[1] * xi[0] + e0.l[2] * xi[1]);
    let dn = h * e0.drift[0] + z0;
    let du = h * e0.drift[1] + e0.g * z0 + z1;
    // The partner from the conserved totals.
    let xi2 = x_i + dn / c.m;
    let xj2 = (x_i + x_j) - xi2;
    if !(xi2 > 0.0 && xi2 < 1.0 && xj2 > 0.0 && xj2 < 1.0) {
        return (Outcome::MassEdge, f64::NEG_INFINITY);
    }
    let d = xi2 - x_i;
    let (mu_p, de_st) = if ST {
        let mp = c.mu_prime[m];
        (mp, c.m * d * (mh_i - mh_j) + c.m * mp * d * d)
    } else {
        (0.0, 0.0)
    };
    let ui2 = u_i + du;
    let uj2 = (u_i + u_j) - ui2 - de_st;
    let (ti2, tj2) = (c.fluid.temperature(xi2, ui2), c.fluid.temperature(xj2, uj2));
    if !(ti2 > 0.0 && ti2.is_finite() && tj2 > 0.0 && tj2.is_finite()) {
        return (Outcome::HeatEdge, f64::NEG_INFINITY);
    }
    let (lxi2, l1xi2) = (xi2.ln(), (1.0 - xi2).ln());
    let (lxj2, l1xj2) = (xj2.ln(), (1.0 - xj2).ln());
    let pi2 = point(c, xi2, ti2, lxi2, l1xi2, mh_i + mu_p * d);
    let pj2 = point(c, xj2, tj2, lxj2, l1xj2, mh_j - mu_p * d);
    let (di2, dj2) = (derivs(c, &pi2, xi2), derivs(c, &pj2, xj2));
    let e1 = evaluate::<ST, SR>(c, (&pi2, &di2), (&pj2, &dj2), m);
    // The reverse proposal's standard normals.
    let rn = c.m * (x_i - xi2) - h * e1.drift[0];
    let ru = (u_i - ui2) - h * e1.drift[1];
    let y0 = rn / (amp * e1.l[0]);
    let y1 = ((ru - e1.g * rn) - amp * e1.l[1] * y0) / (amp * e1.l[2]);
    let det_ratio = (e0.l[0] * e0.l[2]) / (e1.l[0] * e1.l[2]);
    // The temperatures' part of dS in one logarithm: (D/2) ln(T_i' T_j' / (T_i T_j)).
    let lt = ((ti2 * tj2) / (pi.t * pj.t)).ln();
    let ds = c.m
        * (c.half_dim * lt
            - ((mixing(xi2, lxi2, l1xi2) - mixing(x_i, loc.lx[i], loc.l1x[i]))
                + (mixing(xj2, lxj2, l1xj2) - mixing(x_j, loc.lx[j], loc.l1x[j]))));
    let log_a = ds / c.k_b - 0.5 * (y0 * y0 + y1 * y1)
        + 0.5 * (xi[0] * xi[0] + xi[1] * xi[1])
        + det_ratio.ln();
    // NaN (a degenerate mobility) refuses.
    let accept = log_a >= 0.0 || uniform(c.key, site(NODE_UNIFORM + stage)).ln() < log_a;
    if !accept {
        return (Outcome::Rejected, log_a);
    }
    loc.x[i] = xi2;
    loc.x[j] = xj2;
    loc.u[i] = ui2;
    loc.u[j] = uj2;
    (loc.lx[i], loc.l1x[i]) = (lxi2, l1xi2);
    (loc.lx[j], loc.l1x[j]) = (lxj2, l1xj2);
    (loc.pts[i], loc.pts[j]) = (pi2, pj2);
    (loc.der[i], loc.der[j]) = (di2, dj2);
    (Outcome::Accepted, log_a)
}

/// Two particles alone, joined by one pair of weight `k` (without surface tension): one
/// move of step `h` of the state `s = (x_1, U_1, x_2, U_2)`, its random numbers those of
/// pair `(2 r, 2 r + 1)` at step `step` under `seed` (stage 0), with or without the drift
/// in the proposal. MODEL.md section 10's two-particle check: the stationary law of these
/// moves is `exp((S_1 + S_2) / k_B)` at fixed totals, at any `h`. With the outcome, the
/// logarithm of the Metropolis-Hastings ratio (`-inf` at the edge; NaN for a degenerate
/// mobility, which refuses).
#[allow(clippy::too_many_arguments)]
pub fn isolated_pair_move(
    fluid: &Fluid,
    tr: &Transport,
    k_b: f64,
    k: f64,
    h: f64,
    (seed, r, step): (u64, u32, u64),
    drift: bool,
    s: &mut [f64; 4],
) -> (Outcome, f64) {
    let c = Consts {
        graph: None,
        fluid,
        tr,
        k_b,
        m: fluid.n_mol(),
        half_dim: 0.5 * fluid.dim() as f64,
        coef: 0.0,
        k: &[k],
        f: &[0.0],
        mu_prime: vec![0.0],
        key: key_of(seed),
        step,
        h,
        amp: vec![(2.0 * k_b * h * k).sqrt()],
        drift,
    };
    let mut loc = Local::with_capacity(2);
    let y = [s[0], s[1], s[2], s[3]];
    loc.push(&c, &y, 0);
    loc.push(&c, &y, 1);
    loc.global = vec![2 * r, 2 * r + 1];
    let o = if tr.soret != 0.0 {
        pair_move::<false, true, _>(&c, &mut loc, &Boxed(&[1]), (0, 1, 0), 0)
    } else {
        pair_move::<false, false, _>(&c, &mut loc, &Boxed(&[1]), (0, 1, 0), 0)
    };
    *s = [loc.x[0], loc.u[0], loc.x[1], loc.u[1]];
    o
}

fn tally(s: &mut MoveStats, o: Outcome) {
    s.proposed += 1;
    match o {
        Outcome::Accepted => s.accepted += 1,
        Outcome::Rejected => {}
        Outcome::MassEdge => s.refused_mass_edge += 1,
        Outcome::HeatEdge => s.refused_heat_edge += 1,
    }
}

/// The Metropolis-adjusted pair scheme, with its plan and counters.
#[derive(Clone, Debug)]
pub struct PairSteps {
    dt: f64,
    thermal: Thermal,
    step: u64,
    plan: Plan,
    /// The moves' counters since construction.
    pub moves: MoveStats,
    /// Whole steps (a sweep and its reverse) since construction.
    pub steps: u64,
    /// Wall seconds in the moves since construction.
    pub wall_s: f64,
    /// Whether the proposals carry the pairs' drift (always, but in a check).
    pub drift: bool,
}

type SweepFn = fn(&PairSteps, &Consts, &mut [f64], u32, Option<&World>) -> MoveStats;

impl PairSteps {
    /// The scheme on `model` with steps of at most `dt` and noise `thermal`, whose next
    /// step is global step `step` (0 at a run's start, the checkpoint's on resuming).
    pub fn new(model: &Model, dt: f64, thermal: Thermal, step: u64) -> Self {
        PairSteps {
            dt,
            thermal,
            step,
            plan: Plan::new(model),
            moves: MoveStats::default(),
            steps: 0,
            wall_s: 0.0,
            drift: true,
        }
    }

    /// The largest step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The global index of the next step (what its random numbers are keyed on).
    pub fn next_step(&self) -> u64 {
        self.step
    }

    /// Blocks along each axis and colours of the partition (1 and 1: one after another).
    pub fn partition(&self) -> (usize, usize) {
        (self.plan.cuts.len() - 1, self.plan.colours.len())
    }

    /// Advances `y` over `span` in equal steps as
    /// [`crate::integrate::rk4::Rk4::advance_from`], asking `pause` after each. A move
    /// never leaves the physical domain, so this fails only on a state that was not
    /// physical to begin with.
    pub fn advance_from(
        &mut self,
        model: &Model,
        y: &mut [f64],
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        self.advance_from_on(None, model, y, span, pause)
    }

    /// [`PairSteps::advance_from`] on the ranks of `world`, each holding the whole state
    /// ([`PairSteps::whole_step_on`]; `pause` agreed by the ranks). Collective.
    pub fn advance_from_on(
        &mut self,
        world: Option<&World>,
        model: &Model,
        y: &mut [f64],
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        if let Some(bad) = super::first_unphysical(model.fluid(), y, model.particles()) {
            return Err((bad, span.t0));
        }
        let t_wall = Instant::now();
        let r = equal_steps(self.dt, span, pause, &mut |h, _t| {
            self.whole_step_on(world, model, y, h);
            Ok::<(), (Unphysical, f64)>(())
        });
        self.wall_s += t_wall.elapsed().as_secs_f64();
        r
    }

    /// One step of length `h`: the forward sweep and the reverse, each with pair steps
    /// `h / 2`.
    pub fn whole_step(&mut self, model: &Model, y: &mut [f64], h: f64) {
        self.whole_step_on(None, model, y, h);
    }

    /// [`PairSteps::whole_step`] on the ranks of `world` (each holding the whole state
    /// `y`): each colour's blocks shared out among the ranks, every rank's results then
    /// applied on every rank in the blocks' order, so that each rank's state is the serial
    /// run's, bit for bit. Collective.
    pub fn whole_step_on(&mut self, world: Option<&World>, model: &Model, y: &mut [f64], h: f64) {
        let g = model.graph();
        let coef = model.mu_hat_coefficient();
        let c = Consts {
            graph: Some(g),
            fluid: model.fluid(),
            tr: model.transport(),
            k_b: self.thermal.k_b,
            m: model.fluid().n_mol(),
            half_dim: 0.5 * model.fluid().dim() as f64,
            coef,
            k: g.k(),
            f: g.f(),
            mu_prime: g.f().iter().map(|fm| coef * (g.f_sum() + fm)).collect(),
            key: key_of(self.thermal.seed),
            step: self.step,
            h: 0.5 * h,
            amp: g
                .k()
                .iter()
                .map(|k| (2.0 * self.thermal.k_b * 0.5 * h * k).sqrt())
                .collect(),
            drift: self.drift,
        };
        let run: SweepFn = by_terms!(model.terms(), sweep_impl);
        for stage in 0..2 {
            let s = run(self, &c, y, stage, world);
            self.moves.add(&s);
            self.moves.sweeps += 1;
        }
        self.steps += 1;
        self.step += 1;
    }
}

fn sweep_impl<const ST: bool, const SR: bool>(
    ps: &PairSteps,
    c: &Consts,
    y: &mut [f64],
    stage: u32,
    world: Option<&World>,
) -> MoveStats {
    let plan = &ps.plan;
    if plan.whole() {
        // Every rank alike (the same numbers from the same state).
        return whole_sweep::<ST, SR>(plan, c, y, stage);
    }
    let (rank, ranks) = world.map_or((0, 1), |w| (w.rank(), w.size()));
    let mut stats = MoveStats::default();
    let order: Vec<usize> = if stage == 0 {
        (0..plan.colours.len()).collect()
    } else {
        (0..plan.colours.len()).rev().collect()
    };
    for colour in order {
        let blocks = &plan.colours[colour];
        // This rank's blocks of the colour: every `ranks`-th.
        let moved: Vec<(Vec<f64>, MoveStats)> = blocks
            .par_iter()
            .enumerate()
            .filter(|(k, _)| k % ranks == rank)
            .map(|(_, b)| block_sweep::<ST, SR>(plan, c, y, *b, stage))
            .collect();
        if ranks == 1 {
            for (b, (values, s)) in blocks.iter().zip(moved) {
                write_back(y, &Region::of(plan, *b).written(), &values);
                stats.add(&s);
            }
            continue;
        }
        // Every rank's blocks' values and counts on every rank, then applied in the
        // colour's block order: each rank's state the same.
        let mut mine = Vec::new();
        for (values, s) in &moved {
            mine.extend_from_slice(values);
            mine.extend(counts_of(s));
        }
        let all = world.expect("ranks > 1").all_gather_varcount(&mine);
        let mut at = vec![0; ranks];
        for (k, b) in blocks.iter().enumerate() {
            let owner = k % ranks;
            let written = Region::of(plan, *b).written();
            let from = &all[owner][at[owner]..];
            let (values, counts) = from[..2 * written.len() + 4].split_at(2 * written.len());
            write_back(y, &written, values);
            stats.add(&MoveStats {
                proposed: counts[0] as u64,
                accepted: counts[1] as u64,
                refused_mass_edge: counts[2] as u64,
                refused_heat_edge: counts[3] as u64,
                sweeps: 0,
            });
            at[owner] += 2 * written.len() + 4;
        }
    }
    stats
}

/// A block's counts as reals (exact below 2^53) for the gather.
fn counts_of(s: &MoveStats) -> [f64; 4] {
    [
        s.proposed as f64,
        s.accepted as f64,
        s.refused_mass_edge as f64,
        s.refused_heat_edge as f64,
    ]
}

/// Writes `values` (`x, U` interleaved) to the particles `written` of `y`.
fn write_back(y: &mut [f64], written: &[u32], values: &[f64]) {
    for (g, v) in written.iter().zip(values.chunks_exact(2)) {
        let g = *g as usize;
        y[2 * g] = v[0];
        y[2 * g + 1] = v[1];
    }
}

/// A lattice too small for blocks: every pair in order, in place.
fn whole_sweep<const ST: bool, const SR: bool>(
    plan: &Plan,
    c: &Consts,
    y: &mut [f64],
    stage: u32,
) -> MoveStats {
    let n = plan.n.pow(plan.dim as u32);
    let mut loc = Local::with_capacity(n);
    for g in 0..n {
        loc.push(c, y, g);
    }
    let nb = Whole(c.graph.expect("a lattice's sweep has its graph"));
    let mut stats = MoveStats::default();
    let pairs = n * plan.forward.len();
    for q in 0..pairs {
        let q = if stage == 0 { q } else { pairs - 1 - q };
        let (i, m) = (q / plan.forward.len(), plan.forward[q % plan.forward.len()]);
        let j = nb.of(i, m);
        let (o, _) = pair_move::<ST, SR, _>(c, &mut loc, &nb, (i, j, m), stage);
        tally(&mut stats, o);
    }
    for g in 0..n {
        y[2 * g] = loc.x[g];
        y[2 * g + 1] = loc.u[g];
    }
    stats
}

/// A block's copy of its neighbourhood: the block and `2 r` around it, in a box of its
/// own (no wrap: a block is at least `4 r` a side and at most half the lattice).
struct Region {
    n: i64,
    r: i64,
    axes: usize,
    lo: [i64; 3],
    size: [i64; 3],
    width: [i64; 3],
}

impl Region {
    fn of(plan: &Plan, b: [usize; 3]) -> Self {
        let r = plan.reach as i64;
        let mut lo = [0i64; 3];
        let mut size = [1i64; 3];
        let mut width = [1i64; 3];
        for a in 0..plan.dim {
            lo[a] = plan.cuts[b[a]] as i64;
            size[a] = plan.cuts[b[a] + 1] as i64 - lo[a];
            width[a] = size[a] + 4 * r;
        }
        Region {
            n: plan.n as i64,
            r,
            axes: plan.dim,
            lo,
            size,
            width,
        }
    }

    /// The padding before the block along axis `a`.
    fn pad(&self, a: usize) -> i64 {
        if a < self.axes {
            2 * self.r
        } else {
            0
        }
    }

    /// The global index of the box's point `c`.
    fn global(&self, c: [i64; 3]) -> u32 {
        let n = self.n;
        let g = |a: usize| (self.lo[a] - self.pad(a) + c[a]).rem_euclid(n);
        let z = if self.axes == 3 { g(2) } else { 0 };
        (g(0) + n * (g(1) + n * z)) as u32
    }

    /// The local index of the box's point `c`.
    fn local(&self, c: [i64; 3]) -> usize {
        (c[0] + self.width[0] * (c[1] + self.width[1] * c[2])) as usize
    }

    /// The box's points in local order.
    fn points(&self) -> impl Iterator<Item = [i64; 3]> + '_ {
        let w = self.width;
        (0..w[2]).flat_map(move |z| (0..w[1]).flat_map(move |y| (0..w[0]).map(move |x| [x, y, z])))
    }

    /// What the block's pairs may write: the block and `r` beyond it, as global indices
    /// in the box's order.
    fn written(&self) -> Vec<u32> {
        let span = |a: usize| {
            if a < self.axes {
                (self.pad(a) - self.r)..(self.pad(a) + self.size[a] + self.r)
            } else {
                0..1
            }
        };
        let mut v = Vec::new();
        for z in span(2) {
            for y in span(1) {
                for x in span(0) {
                    v.push(self.global([x, y, z]));
                }
            }
        }
        v
    }
}

/// One block's sweep on a copy of its neighbourhood: the new `x, U` of what it may have
/// written ([`Region::written`]'s order), and the counts.
fn block_sweep<const ST: bool, const SR: bool>(
    plan: &Plan,
    c: &Consts,
    y: &[f64],
    b: [usize; 3],
    stage: u32,
) -> (Vec<f64>, MoveStats) {
    let reg = Region::of(plan, b);
    let w = reg.width;
    let mut loc = Local::with_capacity((w[0] * w[1] * w[2]) as usize);
    for p in reg.points() {
        loc.push(c, y, reg.global(p) as usize);
    }
    let deltas: Vec<isize> = plan
        .offsets
        .iter()
        .map(|o| (o[0] + w[0] * (o[1] + w[1] * o[2])) as isize)
        .collect();
    let nb = Boxed(&deltas);
    let size = reg.size;
    let mut anchors = Vec::with_capacity((size[0] * size[1] * size[2]) as usize);
    for cz in 0..size[2] {
        for cy in 0..size[1] {
            for cx in 0..size[0] {
                anchors.push(reg.local([cx + reg.pad(0), cy + reg.pad(1), cz + reg.pad(2)]));
            }
        }
    }
    let per = plan.forward.len();
    let pairs = anchors.len() * per;
    let mut stats = MoveStats::default();
    for q in 0..pairs {
        let q = if stage == 0 { q } else { pairs - 1 - q };
        let (i, m) = (anchors[q / per], plan.forward[q % per]);
        let j = nb.of(i, m);
        let (o, _) = pair_move::<ST, SR, _>(c, &mut loc, &nb, (i, j, m), stage);
        tally(&mut stats, o);
    }
    let span = |a: usize| {
        if a < reg.axes {
            (reg.pad(a) - reg.r)..(reg.pad(a) + size[a] + reg.r)
        } else {
            0..1
        }
    };
    let mut values = Vec::new();
    for z in span(2) {
        for yy in span(1) {
            for x in span(0) {
                let p = reg.local([x, yy, z]);
                values.extend([loc.x[p], loc.u[p]]);
            }
        }
    }
    (values, stats)
}
