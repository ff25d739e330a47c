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
use crate::physics::initial::SplitMix64;
use crate::physics::model::Model;
use nalgebra::Matrix2;
use rustfft::num_complex::Complex64 as C;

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
    let n2 = model.state_len();
    let scale: Vec<f64> = (0..n)
        .map(|k| {
            if k % 2 == 0 && k < n2 {
                1.0
            } else {
                model.fluid().n_mol()
            }
        })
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
    let x_margin = (0..n2 / 2)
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

/// The decay rates of the lattice-averaged Jacobian at a state, by Fourier modes.
///
/// The 2x2 coupling blocks of the Jacobian are averaged over particles for each lattice
/// offset (exact for a uniform state, the frozen-coefficient approximation otherwise); on
/// the periodic lattice that averaged operator is block-circulant, so its eigenvalues are
/// those of the 2x2 symbols `sum_o B_o exp(i k . o)` over the `n^D` wavevectors `k`. The
/// two zero modes at `k = 0` are the conserved mass and energy.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
pub struct LatticeSpectrum {
    /// Largest decay rate `max(-Re lambda)`.
    pub fastest_decay: f64,
    /// Smallest non-zero decay rate over decaying modes.
    pub slowest_decay: f64,
    /// `fastest_decay / slowest_decay`.
    pub stiffness_ratio: f64,
    /// Modes with `Re lambda > 0`: the spinodal instability of a quench.
    pub growing_modes: usize,
    /// Largest growth rate (0 when none grows).
    pub fastest_growth: f64,
}

/// The lattice-averaged spectrum of the Jacobian at `y`.
pub fn lattice_spectrum(model: &Model, y: &[f64]) -> Result<LatticeSpectrum, Unphysical> {
    use crate::newton::jacobian::JacScratch;
    use crate::newton::pattern::Stencil;
    let pat = Stencil::new(model);
    let mut s = JacScratch::averaging(model, &pat);
    let mut blocks = vec![[0.0f64; 4]; pat.slots()];
    model.averaged_blocks(y, &pat, &mut s, &mut blocks)?;
    let lat = model.lattice();
    let n = lat.n;
    let nz = if lat.dim == 3 { n } else { 1 };
    let scale = blocks
        .iter()
        .flat_map(|b| b.iter())
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let zero = 1e-12 * scale.max(f64::MIN_POSITIVE);
    let (mut fast, mut slow, mut grow, mut growing) = (0.0f64, f64::INFINITY, 0.0f64, 0usize);
    let two_pi = 2.0 * std::f64::consts::PI / n as f64;
    for mz in 0..nz {
        for my in 0..n {
            for mx in 0..n {
                // Symbol S = sum_o B_o e^{i k.o}; the blocks are column-major like Matrix2.
                let mut sym = Matrix2::<C>::zeros();
                for (sl, b) in blocks.iter().enumerate() {
                    let o = pat.offset(sl);
                    let ph = two_pi
                        * (mx as f64 * o[0] as f64
                            + my as f64 * o[1] as f64
                            + mz as f64 * o[2] as f64);
                    let e = C::new(ph.cos(), ph.sin());
                    for q in 0..4 {
                        sym[q] += e * b[q];
                    }
                }
                // lambda = (tr +- sqrt(tr^2 - 4 det)) / 2.
                let tr = sym.trace();
                let disc = tr * tr - sym.determinant() * 4.0;
                // Principal complex square root.
                let r = (disc.re * disc.re + disc.im * disc.im).sqrt().sqrt();
                let th = 0.5 * disc.im.atan2(disc.re);
                let sq = (r * th.cos(), r * th.sin());
                for lam_re in [0.5 * (tr.re + sq.0), 0.5 * (tr.re - sq.0)] {
                    if lam_re < -zero {
                        fast = fast.max(-lam_re);
                        slow = slow.min(-lam_re);
                    } else if lam_re > zero {
                        growing += 1;
                        grow = grow.max(lam_re);
                    }
                }
            }
        }
    }
    Ok(LatticeSpectrum {
        fastest_decay: fast,
        slowest_decay: slow,
        stiffness_ratio: fast / slow,
        growing_modes: growing,
        fastest_growth: grow,
    })
}
