//! The pair fluxes of MODEL.md section 5 and their partial derivatives, side by side.
//!
//! For an ordered pair of neighbours `(i, j)`, with `K_ij` the pair weight of section 2:
//!
//! ```text
//! XQ  = 1/T_i - 1/T_j              sig = eps_i + eps_j        dmh = mu_hat_i - mu_hat_j
//! XJ  = -(mu_i/T_i - mu_j/T_j) + (sig/2) XQ - (dmh/2)(1/T_i + 1/T_j)
//! A   = D_i T_i + D_j T_j          B = S_i T_i^2 + S_j T_j^2   C = kappa (T_i^2 + T_j^2)
//! J   = K_ij (A XJ + B XQ)         Q = K_ij (B XJ + C XQ)
//! m dx_i/dt = sum_j J              dU_i/dt = sum_j [Q + ((sig - dmh)/2) J] + bath_i
//! ```
//!
//! Each pair reads only the per-particle quantities of its two ends ([`Point`]:
//! `1/T`, `mu/T`, `eps`, `D T`, `S T^2`, `kappa T^2`, `mu_hat`), computed once per
//! evaluation. The Jacobian differentiates the pair terms with respect to those quantities
//! ([`pair_partials`]) and chains with their derivatives with respect to `(x, U)`
//! ([`PointDerivs`]).

use crate::physics::thermo::Fluid;
use crate::physics::Transport;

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

impl Point {
    /// The quantities of a particle in state `(x, U)` (`mu_hat` left 0: the surface pass
    /// sets it), or `None` outside `0 < x < 1`, `0 < T < inf` (MODEL.md section 3).
    #[inline(always)]
    pub fn new(fluid: &Fluid, tr: &Transport, x: f64, u: f64) -> Option<Point> {
        let t = fluid.temperature(x, u);
        if !(x > 0.0 && x < 1.0 && t > 0.0 && t.is_finite()) {
            return None;
        }
        Some(Self::with_log(fluid, tr, x, t, ((1.0 - x) / x).ln()))
    }

    /// The quantities of a particle known to be physical, at mass fraction `x` and
    /// temperature `t`, given `ln_ratio = ln((1-x)/x)`: [`Point::new`]'s bits, for the
    /// lattice stencil, which takes a row's logarithms apart and the rest in SIMD lanes.
    #[inline(always)]
    pub fn with_log(fluid: &Fluid, tr: &Transport, x: f64, t: f64, ln_ratio: f64) -> Point {
        let inv_t = 1.0 / t;
        let xx = x * (1.0 - x);
        Point {
            inv_t,
            mu_t: fluid.mu_with_log(x, t, ln_ratio) * inv_t,
            eps: fluid.eps(x),
            a: tr.diffusion * xx * t,
            b: tr.soret * xx * t * t,
            c: tr.conductivity * t * t,
            mu_hat: 0.0,
            t,
        }
    }
}

/// Derivatives of a [`Point`]'s pair-loop quantities with respect to `(x_i, U_i)`:
/// `d[q] = [dq/dx, dq/dU]` for the rows `q` = `inv_t, mu_t, eps, a, b, c` (MODEL.md
/// section 3, by the chain rule through `T(x, U)`).
#[derive(Clone, Copy, Debug, Default)]
pub struct PointDerivs {
    /// `[dq/dx, dq/dU]` per row.
    pub d: [[f64; 2]; 6],
}

impl PointDerivs {
    /// The derivatives at mass fraction `x` of the point `p` (its quantities at `x`).
    #[inline(always)]
    pub fn new(fluid: &Fluid, tr: &Transport, p: &Point, x: f64) -> Self {
        let (d0, s0, kappa) = (tr.diffusion, tr.soret, tr.conductivity);
        let t_u = fluid.dt_du();
        let eps_x = fluid.deps_dx();
        let t = p.t;
        let t_x = fluid.dt_dx(x);
        let it2 = p.inv_t * p.inv_t;
        let xx = x * (1.0 - x);
        let dxx = 1.0 - 2.0 * x;
        // T-derivatives, then the chain rule for x (through T and directly) and U.
        let dq_dt = [
            -it2,
            -2.0 * p.eps * it2,
            0.0,
            d0 * xx,
            2.0 * s0 * xx * t,
            2.0 * kappa * t,
        ];
        let dq_dx_direct = [
            0.0,
            1.0 / xx + 2.0 * eps_x * p.inv_t,
            eps_x,
            d0 * dxx * t,
            s0 * dxx * t * t,
            0.0,
        ];
        let mut out = PointDerivs::default();
        for q in 0..6 {
            out.d[q] = [dq_dx_direct[q] + dq_dt[q] * t_x, dq_dt[q] * t_u];
        }
        out
    }
}

/// What the pair `(i, j)` exchanges.
#[derive(Clone, Copy, Debug)]
pub struct PairFlux {
    /// `J`: mass of A flowing from `j` into `i`.
    pub j: f64,
    /// `Q`: heat flowing from `j` into `i`.
    pub q: f64,
    /// `XJ`.
    pub xj: f64,
    /// `XQ = 1/T_i - 1/T_j`.
    pub xq: f64,
    /// `(sig - dmh) / 2`, the factor of `J` in the energy equation.
    pub carried: f64,
}

/// The pair fluxes `J`, `Q` of the pair `(i, j)` with weight `k = K_ij`, with the terms
/// `ST` (surface tension: `dmh`) and `SR` (Soret: `B`) compiled in or out.
#[inline(always)]
pub fn pair_flux<const ST: bool, const SR: bool>(pi: &Point, pj: &Point, k: f64) -> PairFlux {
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

/// Partial derivatives of one pair's `(J, E)` (mass flux, energy-equation term
/// `E = Q + ((sig - dmh)/2) J`) with respect to the six point quantities of each end and
/// their `mu_hat`.
#[derive(Clone, Copy, Debug)]
pub struct PairPartials {
    /// `d(J, E) / d q_i` for `q = inv_t, mu_t, eps, a, b, c`.
    pub di: [[f64; 6]; 2],
    /// `d(J, E) / d q_j`.
    pub dj: [[f64; 6]; 2],
    /// `d(J, E) / d mu_hat_i` (the negative of `d / d mu_hat_j`).
    pub dmh_i: [f64; 2],
}

/// The partials of [`pair_flux`]'s `J` and of the energy term `Q + ((sig - dmh)/2) J`,
/// differentiated by hand.
#[inline(always)]
pub fn pair_partials<const ST: bool, const SR: bool>(
    pi: &Point,
    pj: &Point,
    k: f64,
) -> PairPartials {
    let xq = pi.inv_t - pj.inv_t;
    let sig = pi.eps + pj.eps;
    let sum_inv = pi.inv_t + pj.inv_t;
    let dmh = if ST { pi.mu_hat - pj.mu_hat } else { 0.0 };
    let xj = -(pi.mu_t - pj.mu_t) + 0.5 * sig * xq - 0.5 * dmh * sum_inv;
    let carried = 0.5 * (sig - dmh);
    let a = pi.a + pj.a;
    let b = if SR { pi.b + pj.b } else { 0.0 };
    let c = pi.c + pj.c;
    let j = k * (a * xj + b * xq);
    // dXJ / d(inv_t_i, inv_t_j), d(mu_t_i, mu_t_j), d eps (both), d mu_hat_i.
    let dxj_ti = 0.5 * (sig - dmh);
    let dxj_tj = -0.5 * (sig + dmh);
    let dxj_eps = 0.5 * xq;
    let dxj_mhi = -0.5 * sum_inv;
    // J = K (A XJ + B XQ).
    let j_ti = k * (a * dxj_ti + b);
    let j_tj = k * (a * dxj_tj - b);
    let j_mu = k * a; // d/d mu_t_j; d/d mu_t_i is its negative
    let j_eps = k * a * dxj_eps;
    let j_a = k * xj;
    let j_b = if SR { k * xq } else { 0.0 };
    // Q = K (B XJ + C XQ).
    let q_ti = k * (b * dxj_ti + c);
    let q_tj = k * (b * dxj_tj - c);
    let q_mu = k * b;
    let q_eps = k * b * dxj_eps;
    let q_b = if SR { k * xj } else { 0.0 };
    let q_c = k * xq;
    // E = Q + carried J, carried = (sig - dmh)/2.
    let e = |qv: f64, jv: f64| qv + carried * jv;
    let di = [
        [j_ti, -j_mu, j_eps, j_a, j_b, 0.0],
        [
            e(q_ti, j_ti),
            e(-q_mu, -j_mu),
            e(q_eps, j_eps) + 0.5 * j,
            carried * j_a,
            e(q_b, j_b),
            q_c,
        ],
    ];
    let dj = [
        [j_tj, j_mu, j_eps, j_a, j_b, 0.0],
        [
            e(q_tj, j_tj),
            e(q_mu, j_mu),
            e(q_eps, j_eps) + 0.5 * j,
            carried * j_a,
            e(q_b, j_b),
            q_c,
        ],
    ];
    let dmh_i = if ST {
        let j_mh = k * a * dxj_mhi;
        let q_mh = k * b * dxj_mhi;
        [j_mh, q_mh + carried * j_mh - 0.5 * j]
    } else {
        [0.0, 0.0]
    };
    PairPartials { di, dj, dmh_i }
}
