//! The finite-size-scaling estimators of MODEL.md section 11 from the semigrand chains of
//! each size, through multiple-histogram reweighting in `T` ([`crate::reweight`]): per
//! size the curves `U_L(T)`, `xi / L (T)`, `chi(T)`, `<|m|>(T)`, `dU/dT`, and per pair of
//! sizes `(L, 2L)` the crossings and the quotients, each with its jackknife error (the
//! two sizes' chains are independent: their jackknife variances add).

use crate::reweight::{jackknife, Estimate, Reweighting};

/// Observables of a chain, in the order [`crate::reweight::Chain::observables`] holds
/// them: `|m|`, `m^2`, `m^4`, `S(k_min)`.
pub const OBSERVABLES: usize = 4;

/// The curves' quantities, in [`Size::at`]'s order.
pub const QUANTITIES: [&str; 5] = ["U", "xi_over_L", "chi", "abs_m", "dU_dT"];

/// One size: its side, particles and reweighting.
pub struct Size {
    /// Particles a side.
    pub side: usize,
    /// Particles.
    pub particles: usize,
    /// `k_B`.
    pub k_b: f64,
    /// Its chains, reweighted.
    pub rw: Reweighting,
}

impl Size {
    /// `[U_L, xi / L, chi, <|m|>]` at `t`, from replicate `rep` (`None`: all data): one
    /// reweighting.
    pub fn values(&self, t: f64, rep: Option<usize>) -> [f64; 4] {
        let mm = self.rw.means(t, rep);
        let n = self.particles as f64;
        [
            1.0 - mm[2] / (3.0 * mm[1] * mm[1]),
            crate::app::sample::semigrand::xi_over_l(n * mm[1], mm[3], self.side),
            n * mm[1] / (self.k_b * t),
            mm[0],
        ]
    }

    /// [`Size::values`] and `dU/dT` (by central differences of the reweighted curve, smooth
    /// in `T`: two more reweightings).
    pub fn at(&self, t: f64, rep: Option<usize>) -> [f64; 5] {
        let v = self.values(t, rep);
        let h = 1e-4 * t;
        let du = (self.values(t + h, rep)[0] - self.values(t - h, rep)[0]) / (2.0 * h);
        [v[0], v[1], v[2], v[3], du]
    }

    /// Every quantity at `t` with its jackknife error.
    pub fn estimates(&self, t: f64) -> [Estimate; 5] {
        let all = self.at(t, None);
        let reps: Vec<[f64; 5]> = (0..self.rw.groups()).map(|g| self.at(t, Some(g))).collect();
        std::array::from_fn(|q| jackknife(all[q], &reps.iter().map(|r| r[q]).collect::<Vec<_>>()))
    }
}

/// A pair of sizes `(L, 2L)` at their crossings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Pair {
    /// The smaller side `L`.
    pub small: usize,
    /// The larger side.
    pub large: usize,
    /// Where `U_L = U_2L`, and `U*` there.
    pub t_u: Estimate,
    /// See `t_u`.
    pub u_star: Estimate,
    /// Where `xi_L / L = xi_2L / 2L`, and `xi / L` there.
    pub t_xi: Estimate,
    /// See `t_xi`.
    pub xi_star: Estimate,
    /// At `t_xi`: `log_r(chi_2L / chi_L)`, `-log_r(<|m|>_2L / <|m|>_L)`,
    /// `log_r((dU/dT)_2L / (dU/dT)_L)`, `r = large / small`.
    pub gamma_nu: Estimate,
    /// See `gamma_nu`.
    pub beta_nu: Estimate,
    /// See `gamma_nu`.
    pub inv_nu: Estimate,
}

/// Points of the scan for a crossing (then bisection).
const SCAN: usize = 48;

/// The temperature in `(lo, hi)` where quantity `q` ([`Size::values`]) of `a` and `b` cross (the first sign
/// change of `b - a` on a scan, then bisection), from replicates `ra`, `rb`.
fn crossing(
    (a, ra): (&Size, Option<usize>),
    (b, rb): (&Size, Option<usize>),
    q: usize,
    (lo, hi): (f64, f64),
) -> Option<f64> {
    // U_L and xi / L need no derivative: one reweighting a size.
    let d = |t: f64| b.values(t, rb)[q] - a.values(t, ra)[q];
    let ts: Vec<f64> = (0..=SCAN)
        .map(|k| lo + (hi - lo) * k as f64 / SCAN as f64)
        .collect();
    let ds: Vec<f64> = ts.iter().map(|&t| d(t)).collect();
    let k = (1..ts.len())
        .find(|&k| ds[k - 1].is_finite() && ds[k].is_finite() && ds[k - 1] * ds[k] <= 0.0)?;
    let (mut x0, mut x1, mut d0) = (ts[k - 1], ts[k], ds[k - 1]);
    for _ in 0..40 {
        let xm = 0.5 * (x0 + x1);
        let dm = d(xm);
        if !dm.is_finite() {
            return None;
        }
        if d0 * dm <= 0.0 {
            x1 = xm;
        } else {
            (x0, d0) = (xm, dm);
        }
    }
    Some(0.5 * (x0 + x1))
}

/// The pair's values from replicates `ra`, `rb`: `[t_u, u*, t_xi, xi*, gamma/nu, beta/nu,
/// 1/nu]` (NaN where a crossing is missing).
fn pair_values(
    a: &Size,
    ra: Option<usize>,
    b: &Size,
    rb: Option<usize>,
    range: (f64, f64),
) -> [f64; 7] {
    let mut v = [f64::NAN; 7];
    if let Some(t) = crossing((a, ra), (b, rb), 0, range) {
        v[0] = t;
        v[1] = 0.5 * (a.values(t, ra)[0] + b.values(t, rb)[0]);
    }
    if let Some(t) = crossing((a, ra), (b, rb), 1, range) {
        let (qa, qb) = (a.at(t, ra), b.at(t, rb));
        let r = (b.side as f64 / a.side as f64).ln();
        v[2] = t;
        v[3] = 0.5 * (qa[1] + qb[1]);
        v[4] = (qb[2] / qa[2]).ln() / r;
        v[5] = -(qb[3] / qa[3]).ln() / r;
        v[6] = (qb[4] / qa[4]).ln() / r;
    }
    v
}

/// The pair `(a, b)` within the temperatures `range` both cover, with errors: the
/// jackknife over `a`'s groups (with `b` whole) and over `b`'s, added in quadrature.
pub fn pair(a: &Size, b: &Size, range: (f64, f64)) -> Pair {
    let all = pair_values(a, None, b, None, range);
    let reps_a: Vec<[f64; 7]> = (0..a.rw.groups())
        .map(|g| pair_values(a, Some(g), b, None, range))
        .collect();
    let reps_b: Vec<[f64; 7]> = (0..b.rw.groups())
        .map(|g| pair_values(a, None, b, Some(g), range))
        .collect();
    let e: Vec<Estimate> = (0..7)
        .map(|q| {
            let ea = jackknife(all[q], &reps_a.iter().map(|r| r[q]).collect::<Vec<_>>());
            let eb = jackknife(all[q], &reps_b.iter().map(|r| r[q]).collect::<Vec<_>>());
            Estimate {
                value: all[q],
                error: ea.error.hypot(eb.error),
            }
        })
        .collect();
    Pair {
        small: a.side,
        large: b.side,
        t_u: e[0],
        u_star: e[1],
        t_xi: e[2],
        xi_star: e[3],
        gamma_nu: e[4],
        beta_nu: e[5],
        inv_nu: e[6],
    }
}

/// `T_c` extrapolated in `L`: the weighted straight line of the pairs' `xi` crossings
/// against `1 / L` (the smaller side), its intercept and error; `None` below two pairs
/// with finite crossings.
pub fn extrapolate(pairs: &[Pair]) -> Option<Estimate> {
    let pts: Vec<(f64, f64, f64)> = pairs
        .iter()
        .filter(|p| p.t_xi.value.is_finite() && p.t_xi.error > 0.0)
        .map(|p| (1.0 / p.small as f64, p.t_xi.value, p.t_xi.error))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let (mut s, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y, e) in &pts {
        let w = 1.0 / (e * e);
        s += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
    }
    let det = s * sxx - sx * sx;
    if !(det > 0.0) {
        return None;
    }
    Some(Estimate {
        value: (sxx * sy - sx * sxy) / det,
        error: (sxx / det).sqrt(),
    })
}
