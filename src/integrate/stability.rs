//! The largest stable RK4 step, from the spectral radius of the Jacobian.
//!
//! Near equilibrium the Jacobian is `M H` with `M` the (symmetric, positive semi-definite)
//! transport matrix and `H` the (negative definite) Hessian of the entropy, so its spectrum
//! is real and non-positive: the fast heat and mass modes decay. RK4 is stable for real
//! `lambda dt` in `[-2.785, 0]`, so `dt_max = 2.785 / rho(J)`.
//!
//! Two ways to `rho(J)`:
//!
//! - at a state uniform up to its noise (the scenes' usual start), from the 2x2 Fourier
//!   symbol of the lattice equations at the mean state, exact there, with a margin for the
//!   noise ([`noisy_uniform`]): a sum over the stencil per wavevector, seconds at `256^3`
//!   and no per-particle memory;
//! - at any other state, by power iteration on central finite-difference products `J v`
//!   ([`spectral_radius`]), in variables scaled so x and U are both O(1). Power iteration
//!   approaches `rho` from below and stops at a relative change of 1e-4; it is an
//!   estimate, not a bound (about 1 % low on large lattices, see [`power_iteration`]).

use crate::error::Unphysical;
use crate::newton::jacobian::uniform_blocks;
use crate::newton::pattern::Stencil;
use crate::physics::initial::{Energy, Initial, SplitMix64};
use crate::physics::lattice::{Lattice, Offset, OffsetWeights};
use crate::physics::model::{Model, Terms};
use crate::physics::Params;
use rayon::prelude::*;
use rustfft::num_complex::Complex64 as C;

/// Real-axis extent of the RK4 stability region: the root of `1 + z + z^2/2 + z^3/6 + z^4/24 = 1`
/// in magnitude, `|z| = 2.785293563...`.
pub const RK4_REAL_STABILITY: f64 = 2.785_293_563_405_282;

/// How a spectral radius was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Estimate {
    /// Power iteration at the state ([`spectral_radius`]).
    PowerIteration,
    /// The Fourier symbol at the mean of a state uniform up to its noise, with the noise's
    /// margin ([`noisy_uniform`]).
    Symbol,
}

/// Result of a spectral-radius estimate.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Spectral {
    /// Estimated spectral radius of the Jacobian.
    pub rho: f64,
    /// `2.785 / rho`.
    pub rk4_dt_max: f64,
    /// Power iterations used (0 from the symbol).
    pub iterations: usize,
    /// Relative change of the estimate over the last iteration (0 from the symbol).
    pub converged_to: f64,
    /// How `rho` was found.
    pub method: Estimate,
}

impl Spectral {
    /// The step limit of spectral radius `rho` (infinite for `rho = 0`), found by
    /// `method` in `iterations` to a last relative change `converged_to`.
    pub fn of(rho: f64, iterations: usize, converged_to: f64, method: Estimate) -> Self {
        let rk4_dt_max = if rho > 0.0 {
            RK4_REAL_STABILITY / rho
        } else {
            f64::INFINITY
        };
        Spectral {
            rho,
            rk4_dt_max,
            iterations,
            converged_to,
            method,
        }
    }
}

/// The spectrum of a run's start state: RK4's step limit, and the lattice spectrum that
/// `demix check` prints beside it (none if it could not be formed).
#[derive(Clone, Copy, Debug)]
pub struct StartSpectrum {
    /// The spectral radius and RK4's step limit.
    pub spectral: Spectral,
    /// Decay and growth rates by Fourier mode.
    pub lattice: Option<LatticeSpectrum>,
}

impl StartSpectrum {
    /// At the state `y` of `model`, whatever it is: power iteration (at most `max_iter`
    /// iterations) for the step limit, the lattice-averaged blocks for the rates.
    pub fn measured(model: &Model, y: &[f64], max_iter: usize) -> Result<Self, Unphysical> {
        Ok(StartSpectrum {
            spectral: spectral_radius(model, y, max_iter)?,
            lattice: lattice_spectrum(model, y).ok(),
        })
    }
}

/// The spectrum of the initial state `init` of MODEL.md section 6 (uniform up to its
/// noise: `init.stripes` is not read) on the physics `p`, from the Fourier symbol alone:
/// no model, no neighbour graph, no per-particle array.
///
/// The rates are those of the mean state (`x`, with `T_init` or `U = N0 e`). The step
/// limit must hold at the noisy state itself, whose spectral radius can exceed the mean
/// state's: its coefficients vary from particle to particle (to first order in the noise
/// wherever `rho` depends on `x`), and it is not an equilibrium (forces of the order of the
/// noise). Measured on 16x16 lattices by power iteration converged to 1e-14: at the
/// default noise 0.002 the excess is below 6e-7 with argon-like transport (heat modes are
/// fastest, and their rate does not depend on `x`), but 2.3e-4 when mass diffusion is
/// fastest off `x = 1/2` (`D0 = 1`, `kappa = 0.02`, `x = 0.2`, `T = 0.4`), 0.74 % at noise
/// 0.02 and 41 % at 0.3. So `rho` is bounded by the frozen-coefficient envelope: the
/// largest symbol radius over the uniform states at `x`, `x (1 - 2 noise)` and
/// `x (1 + 2 noise)` (the range validation allows the `x_i`), times `1 + noise` for the
/// non-equilibrium part (measured at most 0.2 noise^2). That bound lay above every
/// measured radius, by 0.2 % or more at noise 0.002; the power iteration it replaces stops
/// 0.8 % below the radius on 64x64 lattices and 1.1 % below on 64^3 and 256^3.
pub fn noisy_uniform(p: &Params, init: &Initial) -> Result<StartSpectrum, Unphysical> {
    let at = |x: f64| {
        let u = match init.energy {
            Energy::Temperature(t) => p.fluid.energy(x, t),
            Energy::PerMolecule(e) => p.fluid.n_mol() * e,
        };
        uniform_spectrum(p, x, u)
    };
    let (x, noise) = (init.mass_fraction, init.noise);
    let mean = at(x)?;
    let mut rho = mean.rho;
    if noise > 0.0 {
        for xe in [x * (1.0 - 2.0 * noise), x * (1.0 + 2.0 * noise)] {
            rho = rho.max(at(xe)?.rho);
        }
        rho *= 1.0 + noise;
    }
    Ok(StartSpectrum {
        spectral: Spectral::of(rho, 0, 0.0, Estimate::Symbol),
        lattice: Some(mean.lattice),
    })
}

/// Relative change per iteration at which [`spectral_radius`] stops.
pub const POWER_TOLERANCE: f64 = 1e-4;

/// Estimates `rho(J)` at state `y` by power iteration on finite-difference `J v`, stopped
/// once the estimate changes by less than [`POWER_TOLERANCE`] in an iteration.
pub fn spectral_radius(model: &Model, y: &[f64], max_iter: usize) -> Result<Spectral, Unphysical> {
    power_iteration(model, y, max_iter, POWER_TOLERANCE)
}

/// As [`spectral_radius`], stopped at a relative change `tol` per iteration (after at
/// least 20 iterations) or after `max_iter`. A small change is not a small error: when the
/// top of the spectrum is clustered (long-wavelength neighbours of the fastest mode on a
/// large lattice) the estimate creeps up slowly, and stops short of `rho`.
pub fn power_iteration(
    model: &Model,
    y: &[f64],
    max_iter: usize,
    tol: f64,
) -> Result<Spectral, Unphysical> {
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
        if change < tol && it > 20 {
            break;
        }
        if !(norm > 0.0) {
            break;
        }
    }
    Ok(Spectral::of(rho, it, change, Estimate::PowerIteration))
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
    let pat = Stencil::new(model);
    let mut s = JacScratch::averaging(model, &pat);
    let mut blocks = vec![[0.0f64; 4]; pat.slots()];
    model.averaged_blocks(y, &pat, &mut s, &mut blocks)?;
    Ok(symbol_spectrum(model.lattice(), pat.offsets(), &blocks).lattice)
}

/// The spectrum of the Jacobian at the uniform state `(x, U)` of the physics `p`, from its
/// Fourier symbol alone: the 2x2 blocks per stencil offset of one particle
/// ([`uniform_blocks`]), summed with their phases for each of the `n^D` lattice
/// wavevectors. No neighbour graph and no per-particle array: `O(stencil)` memory, and
/// `O(n^D)` work (a few seconds at `256^3`).
///
/// At a uniform state the operator is exactly block-circulant, so these are its
/// eigenvalues (not an approximation); `rho` is `max |lambda|` over every mode.
pub fn uniform_spectrum(p: &Params, x: f64, u: f64) -> Result<SymbolSpectrum, Unphysical> {
    let w = OffsetWeights::new(&p.lattice, &p.kernel);
    let st = Stencil::of(&p.lattice, p.kernel.h(), Terms::of(p).surface_tension);
    let blocks = uniform_blocks(p, &w, &st, x, u)?;
    Ok(symbol_spectrum(&p.lattice, st.offsets(), &blocks))
}

/// The 2x2 symbol of the lattice equations at the uniform state `(x, u)` of `p` for the
/// wavevector with integer indices `m`: the matrix `L(k)` on `(x, U)` amplitudes, each
/// mode's linear dynamics `d(x, U)/dt = L (x, U)` (real: the stencil is symmetric).
pub fn mode_symbol(p: &Params, x: f64, u: f64, m: [i64; 3]) -> Result<[[f64; 2]; 2], Unphysical> {
    let w = OffsetWeights::new(&p.lattice, &p.kernel);
    let st = Stencil::of(&p.lattice, p.kernel.h(), Terms::of(p).surface_tension);
    let blocks = uniform_blocks(p, &w, &st, x, u)?;
    let n = p.lattice.n as f64;
    let mut sym = [[0.0; 2]; 2];
    for (o, b) in st.offsets().iter().zip(&blocks) {
        let arg = 2.0 * std::f64::consts::PI * (m[0] * o.x + m[1] * o.y + m[2] * o.z) as f64 / n;
        let c = arg.cos();
        // Column-major [xx, Ux, xU, UU].
        sym[0][0] += c * b[0];
        sym[1][0] += c * b[1];
        sym[0][1] += c * b[2];
        sym[1][1] += c * b[3];
    }
    Ok(sym)
}

/// The eigenvalues of a block-circulant operator, summarised.
#[derive(Clone, Copy, Debug)]
pub struct SymbolSpectrum {
    /// Decay and growth rates, stiffness.
    pub lattice: LatticeSpectrum,
    /// `max |lambda|` over every mode: the spectral radius.
    pub rho: f64,
}

/// Running extremes over modes.
#[derive(Clone, Copy)]
struct Extremes {
    fast: f64,
    slow: f64,
    grow: f64,
    growing: usize,
    rho: f64,
}

impl Extremes {
    const NONE: Extremes = Extremes {
        fast: 0.0,
        slow: f64::INFINITY,
        grow: 0.0,
        growing: 0,
        rho: 0.0,
    };

    /// Adds the two eigenvalues of the 2x2 symbol `m` (column-major `[xx, Ux, xU, UU]`);
    /// rates within `zero` of 0 (the conserved modes at `k = 0`) are neither.
    #[inline]
    fn add(&mut self, m: &[C; 4], zero: f64) {
        // lambda = (tr +- sqrt(tr^2 - 4 det)) / 2, principal complex square root.
        let tr = m[0] + m[3];
        let disc = tr * tr - (m[0] * m[3] - m[1] * m[2]) * 4.0;
        let sq = disc.sqrt();
        for lam in [(tr + sq) * 0.5, (tr - sq) * 0.5] {
            self.rho = self.rho.max(lam.norm());
            if lam.re < -zero {
                self.fast = self.fast.max(-lam.re);
                self.slow = self.slow.min(-lam.re);
            } else if lam.re > zero {
                self.growing += 1;
                self.grow = self.grow.max(lam.re);
            }
        }
    }

    fn merge(self, o: Extremes) -> Extremes {
        Extremes {
            fast: self.fast.max(o.fast),
            slow: self.slow.min(o.slow),
            grow: self.grow.max(o.grow),
            growing: self.growing + o.growing,
            rho: self.rho.max(o.rho),
        }
    }
}

/// The eigenvalues of the block-circulant operator whose 2x2 blocks are `blocks[s]` at
/// lattice offsets `offsets[s]`, over the `n^D` wavevectors `k` of `lat`: those of the
/// symbols `S(k) = sum_s B_s e^{i k . o_s}`.
///
/// The phase factorises by axis, so the sum is taken an axis at a time: first over the
/// x offsets for each `k_x` (per distinct `(o_y, o_z)`), then over the y offsets for each
/// `(k_x, k_y)` (per distinct `o_z`), then over the z offsets for each `k`. The work is
/// `n^D` times the number of distinct `o_z` (at most 11 at the 2h reach of `s = 2.5`), not
/// times the stencil, and the memory a few numbers per `k_x` and stencil row. Parallel over
/// `(k_x, k_y)` lines; the extremes do not depend on the order, so the result does not
/// depend on the number of threads.
pub fn symbol_spectrum(lat: &Lattice, offsets: &[Offset], blocks: &[[f64; 4]]) -> SymbolSpectrum {
    let n = lat.n;
    let nz = if lat.dim == 3 { n } else { 1 };
    let scale = blocks
        .iter()
        .flat_map(|b| b.iter())
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let zero = 1e-12 * scale.max(f64::MIN_POSITIVE);
    // e^{2 pi i m / n}; the phase of offset component v at wavevector index m is
    // roots[m v mod n], exact whatever the size of m v.
    let roots: Vec<C> = (0..n)
        .map(|m| C::from_polar(1.0, 2.0 * std::f64::consts::PI * m as f64 / n as f64))
        .collect();
    let phase = |m: usize, v: i64| roots[(m as i64 * v).rem_euclid(n as i64) as usize];
    // The stencil's rows (o_y, o_z) and planes o_z.
    let mut rows: Vec<(i64, i64)> = offsets.iter().map(|o| (o.y, o.z)).collect();
    rows.sort_unstable();
    rows.dedup();
    let mut planes: Vec<i64> = rows.iter().map(|r| r.1).collect();
    planes.sort_unstable();
    planes.dedup();
    let row_of: Vec<usize> = offsets
        .iter()
        .map(|o| {
            rows.binary_search(&(o.y, o.z))
                .expect("a row of the stencil")
        })
        .collect();
    let plane_of: Vec<usize> = rows
        .iter()
        .map(|r| planes.binary_search(&r.1).expect("a plane of the stencil"))
        .collect();
    let zero4 = [C::default(); 4];
    // Over x: per k_x and row.
    let mut by_row = vec![zero4; n * rows.len()];
    for (kx, out) in by_row.chunks_exact_mut(rows.len()).enumerate() {
        for ((o, b), &r) in offsets.iter().zip(blocks).zip(&row_of) {
            let e = phase(kx, o.x);
            for q in 0..4 {
                out[r][q] += e * b[q];
            }
        }
    }
    let ex = (0..n * n)
        .into_par_iter()
        .fold(
            || (Extremes::NONE, vec![zero4; planes.len()]),
            |(mut ex, mut by_plane), line| {
                let (kx, ky) = (line % n, line / n);
                // Over y: per plane.
                by_plane.iter_mut().for_each(|p| *p = zero4);
                let xs = &by_row[kx * rows.len()..(kx + 1) * rows.len()];
                for (r, (row, a)) in rows.iter().zip(xs).enumerate() {
                    let e = phase(ky, row.0);
                    let p = &mut by_plane[plane_of[r]];
                    for q in 0..4 {
                        p[q] += e * a[q];
                    }
                }
                // Over z: the symbol at each k_z of the line.
                for kz in 0..nz {
                    let mut sym = zero4;
                    for (&oz, a) in planes.iter().zip(&by_plane) {
                        let e = phase(kz, oz);
                        for q in 0..4 {
                            sym[q] += e * a[q];
                        }
                    }
                    ex.add(&sym, zero);
                }
                (ex, by_plane)
            },
        )
        .map(|(ex, _)| ex)
        .reduce(|| Extremes::NONE, Extremes::merge);
    SymbolSpectrum {
        lattice: LatticeSpectrum {
            fastest_decay: ex.fast,
            slowest_decay: ex.slow,
            stiffness_ratio: ex.fast / ex.slow,
            growing_modes: ex.growing,
            fastest_growth: ex.grow,
        },
        rho: ex.rho,
    }
}
