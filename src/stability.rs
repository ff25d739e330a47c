//! The largest stable RK4 step, from the spectral radius of the Jacobian.
//!
//! Near equilibrium the Jacobian is `M H` with `M` the (symmetric, positive semi-definite)
//! transport matrix and `H` the (negative definite) Hessian of the entropy, so its spectrum
//! is real and non-positive: the fast heat and mass modes decay. RK4 is stable for real
//! `lambda dt` in `[-2.785, 0]`, so `dt_max = 2.785 / rho(J)`.
//!
//! `rho(J)` is estimated by power iteration on central finite-difference products `J v` at
//! the given state, in variables scaled so x and U are both O(1). Power iteration
//! approaches `rho` from below; the estimate is converged to 1e-4 relative, and the
//! result is an estimate, not a bound.

use crate::error::Unphysical;
use crate::initial::SplitMix64;
use crate::model::Model;

/// Real-axis extent of the RK4 stability region: the root of `1 + z + z^2/2 + z^3/6 + z^4/24 = 1`
/// in magnitude, `|z| = 2.785293563...`.
pub const RK4_REAL_STABILITY: f64 = 2.785_293_563_405_282;

/// Result of a spectral-radius estimate.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Spectral {
    /// Estimated spectral radius of the Jacobian.
    pub rho: f64,
    /// `2.785 / rho`.
    pub rk4_dt_max: f64,
    /// Power iterations used.
    pub iterations: usize,
    /// Relative change of the estimate over the last iteration.
    pub converged_to: f64,
}

/// Estimates `rho(J)` at state `y` by power iteration on finite-difference `J v`.
pub fn spectral_radius(model: &Model, y: &[f64], max_iter: usize) -> Result<Spectral, Unphysical> {
    let n = model.len();
    let mut s = model.scratch();
    // Scale of each unknown: x is O(1); U is O(N0 T) with T of order 1.
    let scale: Vec<f64> = (0..n)
        .map(|k| if k % 2 == 0 { 1.0 } else { model.fluid().n_mol })
        .collect();
    let mut rng = SplitMix64::new(0x5eed);
    let mut v: Vec<f64> = (0..n).map(|_| rng.symmetric()).collect();
    normalise(&mut v);
    let mut yp = vec![0.0; n];
    let mut ym = vec![0.0; n];
    let mut fp = vec![0.0; n];
    let mut fm = vec![0.0; n];
    // Small enough for a clean derivative, large enough above round-off; keeps x in (0, 1)
    // unless a particle sits within 1e-7 of a bound, where the step is shrunk.
    let x_margin = (0..n / 2)
        .map(|i| y[2 * i].min(1.0 - y[2 * i]))
        .fold(f64::INFINITY, f64::min);
    let eps = 1e-7_f64.min(0.25 * x_margin);
    let mut rho = 0.0;
    let mut change = f64::INFINITY;
    let mut it = 0;
    while it < max_iter {
        it += 1;
        for k in 0..n {
            yp[k] = y[k] + eps * scale[k] * v[k];
            ym[k] = y[k] - eps * scale[k] * v[k];
        }
        model.rhs(&yp, &mut fp, &mut s)?;
        model.rhs(&ym, &mut fm, &mut s)?;
        for k in 0..n {
            v[k] = (fp[k] - fm[k]) / (2.0 * eps * scale[k]);
        }
        let norm = normalise(&mut v);
        change = ((norm - rho) / norm).abs();
        rho = norm;
        if change < 1e-4 && it > 20 {
            break;
        }
        if !(norm > 0.0) {
            break;
        }
    }
    let rk4_dt_max = if rho > 0.0 {
        RK4_REAL_STABILITY / rho
    } else {
        f64::INFINITY
    };
    Ok(Spectral {
        rho,
        rk4_dt_max,
        iterations: it,
        converged_to: change,
    })
}

fn normalise(v: &mut [f64]) -> f64 {
    let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
    if norm > 0.0 {
        v.iter_mut().for_each(|a| *a /= norm);
    }
    norm
}
