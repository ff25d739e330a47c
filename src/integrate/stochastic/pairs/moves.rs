//! One pair move (MODEL.md section 10, the module above says how): the proposal from the
//! pair's drift and mobility, the partner from the conserved totals, and the exact
//! Metropolis-Hastings test; the local copies of the particles a block's moves read.

use super::MoveStats;
use crate::physics::fluctuations::{ito_rows, TransportDerivs};
use crate::physics::pair::{pair_flux, Point, PointDerivs};
use crate::physics::random::{key_of, normal_pair, uniform, Site};
use crate::physics::thermo::Fluid;
use crate::physics::Transport;

/// The node field of the Gaussians' counters (plus the stage), apart from the Brownian
/// bridge's nodes of the fixed-step schemes.
const NODE_NORMALS: u32 = 0xF00;
/// The node field of the acceptance draws' counters (plus the stage).
const NODE_UNIFORM: u32 = 0xF08;

/// The constants of the moves: the fluid, transport, `k_B`, and per offset the pair
/// weight `K`, `F` and `mu'`.
pub(super) struct Consts<'a> {
    /// The lattice's graph (none for an isolated pair).
    pub(super) graph: Option<&'a crate::physics::lattice::Graph>,
    pub(super) fluid: &'a Fluid,
    pub(super) tr: &'a Transport,
    pub(super) k_b: f64,
    pub(super) m: f64,
    pub(super) half_dim: f64,
    pub(super) coef: f64,
    pub(super) k: &'a [f64],
    pub(super) f: &'a [f64],
    pub(super) mu_prime: &'a [f64],
    pub(super) key: [u32; 2],
    pub(super) step: u64,
    /// The pair step.
    pub(super) h: f64,
    /// Per offset the noise's amplitude `sqrt(2 k_B h K)`.
    pub(super) amp: &'a [f64],
    /// Whether the proposal carries the pair's drift (a check leaves it out: the moves
    /// stay exact, the rejections about 47 times as frequent).
    pub(super) drift: bool,
}

/// Local copies of the particles a block's moves read: `x`, `U`, and what each move would
/// otherwise recompute at the current state (`ln x`, `ln (1 - x)`, the point without its
/// `mu_hat` and its transport derivatives), with their global indices.
#[derive(Default)]
pub(super) struct Local {
    pub(super) x: Vec<f64>,
    pub(super) u: Vec<f64>,
    pub(super) lx: Vec<f64>,
    pub(super) l1x: Vec<f64>,
    pub(super) pts: Vec<Point>,
    pub(super) der: Vec<TransportDerivs>,
    pub(super) global: Vec<u32>,
}

impl Local {
    pub(super) fn push(&mut self, c: &Consts, y: &[f64], g: usize) {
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

    /// Empties the copies, keeping their room.
    pub(super) fn clear(&mut self) {
        self.x.clear();
        self.u.clear();
        self.lx.clear();
        self.l1x.clear();
        self.pts.clear();
        self.der.clear();
        self.global.clear();
    }

    pub(super) fn with_capacity(n: usize) -> Self {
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
pub(super) trait Neighbours {
    fn of(&self, p: usize, m: usize) -> usize;
}

/// The whole lattice, in place: the graph's neighbours.
pub(super) struct Whole<'a>(pub(super) &'a crate::physics::lattice::Graph);

impl Neighbours for Whole<'_> {
    #[inline(always)]
    fn of(&self, p: usize, m: usize) -> usize {
        self.0.neighbours(p)[m] as usize
    }
}

/// A block's box copy: neighbour `m` at a fixed distance in the local array.
pub(super) struct Boxed<'a>(pub(super) &'a [isize]);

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
pub(super) struct Eval {
    drift: [f64; 2],
    g: f64,
    l: [f64; 3],
}

#[inline(always)]
pub(super) fn point(c: &Consts, x: f64, t: f64, lx: f64, l1x: f64, mu_hat: f64) -> Point {
    let mut p = Point::with_log(c.fluid, c.tr, x, t, l1x - lx);
    p.mu_hat = mu_hat;
    p
}

#[inline(always)]
pub(super) fn derivs(c: &Consts, p: &Point, x: f64) -> TransportDerivs {
    TransportDerivs::of(&PointDerivs::new(c.fluid, c.tr, p, x))
}

/// The pair's drift `f = M_w dS/dw + k_B div_w M_w` (per unit time, in `(N_i, U_i)`) and
/// the factors of its mobility at the points `pi`, `pj` (their transport derivatives
/// `di`, `dj`), the pair at offset `m`.
#[inline(always)]
pub(super) fn evaluate<const ST: bool, const SR: bool>(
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
pub(super) fn mu_hats<N: Neighbours>(
    c: &Consts,
    loc: &Local,
    nb: &N,
    i: usize,
    j: usize,
) -> (f64, f64) {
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
pub(super) fn mixing(x: f64, lx: f64, l1x: f64) -> f64 {
    x * lx + (1.0 - x) * l1x
}

/// One move of the pair `(i, j)` (local indices, `j` at offset `m` from `i`) with the
/// pair step `c.h` at stage `stage`; its outcome and the logarithm of its
/// Metropolis-Hastings ratio (`-inf` at the edge; NaN, which refuses, for a degenerate
/// mobility).
#[inline(always)]
pub(super) fn pair_move<const ST: bool, const SR: bool, N: Neighbours>(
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
        mu_prime: &[0.0],
        key: key_of(seed),
        step,
        h,
        amp: &[(2.0 * k_b * h * k).sqrt()],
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

pub(super) fn tally(s: &mut MoveStats, o: Outcome) {
    s.proposed += 1;
    match o {
        Outcome::Accepted => s.accepted += 1,
        Outcome::Rejected => {}
        Outcome::MassEdge => s.refused_mass_edge += 1,
        Outcome::HeatEdge => s.refused_heat_edge += 1,
    }
}
