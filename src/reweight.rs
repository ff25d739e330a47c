//! Reweighting in temperature of Monte Carlo series from canonical (or semigrand) chains:
//! the single histogram and the multiple histogram of Ferrenberg and Swendsen, Phys. Rev.
//! Lett. 63, 1195 (1989), with jackknife errors carried through the reweighting. Pure
//! arithmetic on numbers: no files, no scenes.
//!
//! # Conventions
//!
//! Chain `k` was sampled at the bath temperature `T_k` with the Boltzmann factor
//! `exp(-b_k E)`, `b_k = 1 / (k_B T_k)`; it holds `N_k` samples of the "energy" `E` and of
//! the observables `O_1..O_p`. At a target temperature `T` (`b = 1 / (k_B T)`),
//! `<O>_T = sum_n O_n w_n / sum_n w_n` over the samples of every chain, with
//!
//! - one chain (single histogram): `ln w_n = -(b - b_0) E_n`;
//! - several chains (multiple histogram): `ln w_jn = -b E_jn - ln sum_l N_l exp(f_l - b_l E_jn)`,
//!   where the dimensionless free energies `f_k` (`f_0 = 0`) solve
//!   `exp(-f_k) = sum_j sum_n exp(-b_k E_jn) / sum_l N_l exp(f_l - b_l E_jn)`.
//!
//! With one chain the second form is the first (up to a constant that cancels), so
//! [`Reweighting`] covers both. The counts `N_k` are the chains' numbers of samples: the
//! optimal weights use the effective counts `N_k / g_k` with the statistical inefficiency
//! `g_k = 1 + 2 tau_k`, and with equal autocorrelation times across chains `g_k` cancels
//! from the equations; with unequal ones, thin the series before (the counts are an input
//! choice, not an estimate made here).
//!
//! # Numerics
//!
//! Energies are extensive (`|E| ~ 1e5` with `b ~ 1`), so nothing is exponentiated raw:
//! every sum of exponentials is a log-sum-exp shifted by its largest term, and the energies
//! are stored shifted by their overall mean `E_0` (a constant shift changes every `f_k` by
//! `(b_k - b_0) E_0`, undone by [`Reweighting::free_energies`], and cancels from every
//! mean). The `f_k` minimise the convex function
//! `F(f) = sum_x ln sum_l N_l exp(f_l - b_l E_x) - sum_k N_k f_k`, whose stationarity is the
//! equations above; they are found by Newton steps on `F` (accepted when `F` does not
//! grow) with the Ferrenberg–Swendsen fixed-point step as the fall-back, from pairwise
//! exponential averages between neighbouring temperatures. The iteration stops when one
//! fixed-point step changes no `f_k` by more than [`TOLERANCE`] (or [`RELATIVE_TOLERANCE`]
//! of the largest `|f_k|`), and returns that step's image; after [`MAX_ITERATIONS`] it is
//! an error.
//!
//! # Jackknife
//!
//! Each chain's series is cut into `groups` consecutive blocks of nearly equal length
//! (`[g N / G, (g + 1) N / G)`). Replicate `g` leaves out block `g` of every chain at once
//! and is recomputed from scratch, free energies included. A function `F` of the means has
//! the value `F` of all the data and the error `sqrt((G' - 1) / G' sum_g (F_g - mean F_g)^2)`
//! over the `G'` replicates where `F_g` is finite ([`jackknife`]).
//!
//! [`Reweighting::new`] stores the log-denominator of every sample for the full data and
//! every replicate, `(groups + 1)` numbers per sample, so that a mean is one pass over the
//! samples with one exponential each.

use std::fmt;
use std::ops::Range;

use rayon::prelude::*;

use crate::number::fmt_f64;

/// The most iterations (Newton or fixed-point steps) of the free energies' solution before
/// [`ReweightError::NotConverged`].
pub const MAX_ITERATIONS: usize = 100_000;

/// Converged when a fixed-point step changes no free energy by more than this...
pub const TOLERANCE: f64 = 1e-10;

/// ...or by more than this fraction of the largest free energy's magnitude.
pub const RELATIVE_TOLERANCE: f64 = 1e-12;

/// One chain's series: the samples of a Monte Carlo chain at one bath temperature.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    /// The bath temperature `T_k` the chain sampled.
    pub temperature: f64,
    /// The energy `E` of each sample (the exponent of the Boltzmann factor times `k_B T`).
    pub energy: Vec<f64>,
    /// The observables, `[observable][sample]`: each as long as `energy`.
    pub observables: Vec<Vec<f64>>,
}

/// A value and its jackknife standard error.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// The value from all the data.
    pub value: f64,
    /// The jackknife standard error; NaN with fewer than two finite replicates.
    pub error: f64,
}

/// Why a set of chains cannot be reweighted.
#[derive(Clone, Debug, PartialEq)]
pub enum ReweightError {
    /// No chain was given.
    NoChains,
    /// The Boltzmann constant is not positive and finite.
    BoltzmannNotPositive {
        /// The constant given.
        value: f64,
    },
    /// A chain's temperature is not positive and finite (or `1 / (k_B T)` is not finite).
    TemperatureNotPositive {
        /// The chain's index.
        chain: usize,
        /// Its temperature.
        value: f64,
    },
    /// The jackknife needs at least two groups.
    TooFewGroups {
        /// The groups asked for.
        groups: usize,
    },
    /// A chain has another number of observables than chain 0.
    ObservableCount {
        /// The chain's index.
        chain: usize,
        /// Chain 0's number of observables.
        expected: usize,
        /// This chain's.
        found: usize,
    },
    /// An observable's series is not as long as its chain's energies.
    UnequalLengths {
        /// The chain's index.
        chain: usize,
        /// The observable's index.
        observable: usize,
        /// The chain's number of energies.
        energy: usize,
        /// The observable's number of samples.
        found: usize,
    },
    /// A chain has fewer samples than jackknife groups.
    TooFewSamples {
        /// The chain's index.
        chain: usize,
        /// Its number of samples.
        samples: usize,
        /// The groups asked for.
        groups: usize,
    },
    /// An energy is NaN or infinite.
    NonFiniteEnergy {
        /// The chain's index.
        chain: usize,
        /// The sample's index.
        sample: usize,
        /// The value.
        value: f64,
    },
    /// An observable's sample is NaN or infinite.
    NonFiniteObservable {
        /// The chain's index.
        chain: usize,
        /// The observable's index.
        observable: usize,
        /// The sample's index.
        sample: usize,
        /// The value.
        value: f64,
    },
    /// The multiple-histogram free energies did not converge.
    NotConverged {
        /// `None` for all the data, `Some(g)` for the replicate without block `g`.
        replicate: Option<usize>,
        /// Iterations made.
        iterations: usize,
        /// The last fixed-point step's largest change of a free energy (NaN or infinite
        /// when the iteration broke down).
        change: f64,
    },
}

impl fmt::Display for ReweightError {
    fn fmt(&self, out: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NoChains => write!(out, "no chains to reweight"),
            Self::BoltzmannNotPositive { value } => write!(
                out,
                "the Boltzmann constant must be positive and finite, not {}",
                fmt_f64(value)
            ),
            Self::TemperatureNotPositive { chain, value } => write!(
                out,
                "chain {chain}: the temperature must be positive and finite, not {}",
                fmt_f64(value)
            ),
            Self::TooFewGroups { groups } => {
                write!(out, "the jackknife needs at least 2 groups, not {groups}")
            }
            Self::ObservableCount {
                chain,
                expected,
                found,
            } => write!(
                out,
                "chain {chain} has {found} observables where chain 0 has {expected}"
            ),
            Self::UnequalLengths {
                chain,
                observable,
                energy,
                found,
            } => write!(
                out,
                "chain {chain}: observable {observable} has {found} samples but the energy {energy}"
            ),
            Self::TooFewSamples {
                chain,
                samples,
                groups,
            } => write!(
                out,
                "chain {chain} has {samples} samples, fewer than the {groups} jackknife groups"
            ),
            Self::NonFiniteEnergy {
                chain,
                sample,
                value,
            } => write!(
                out,
                "chain {chain}: the energy of sample {sample} is not finite ({})",
                fmt_f64(value)
            ),
            Self::NonFiniteObservable {
                chain,
                observable,
                sample,
                value,
            } => write!(
                out,
                "chain {chain}: observable {observable} of sample {sample} is not finite ({})",
                fmt_f64(value)
            ),
            Self::NotConverged {
                replicate,
                iterations,
                change,
            } => {
                let of = match replicate {
                    None => "all the data".to_string(),
                    Some(g) => format!("the jackknife replicate without block {g}"),
                };
                write!(
                    out,
                    "the multiple-histogram free energies of {of} did not converge in \
                     {iterations} iterations (last change {})",
                    fmt_f64(change)
                )
            }
        }
    }
}

impl std::error::Error for ReweightError {}

/// A function of the means `<O_1>..<O_p>` (in the chains' order of observables), such as
/// the Binder cumulant `|m| 1.0 - m[1] / (3.0 * m[0] * m[0])` of the observables `m^2, m^4`.
pub type OfMeans<'a> = &'a dyn Fn(&[f64]) -> f64;

/// The jackknife estimate of `value` (from all the data) with the replicates' values:
/// error `sqrt((G - 1) / G sum_g (v_g - mean v_g)^2)` over the `G` finite replicates, NaN
/// when fewer than two are finite.
pub fn jackknife(value: f64, replicates: &[f64]) -> Estimate {
    let finite: Vec<f64> = replicates
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let g = finite.len();
    if g < 2 {
        return Estimate {
            value,
            error: f64::NAN,
        };
    }
    let mean = finite.iter().sum::<f64>() / g as f64;
    let ss: f64 = finite.iter().map(|v| (v - mean) * (v - mean)).sum();
    Estimate {
        value,
        error: ((g - 1) as f64 / g as f64 * ss).sqrt(),
    }
}

/// Chains reweighted in temperature: the series, `k_B`, the jackknife groups, and the
/// solved free energies and log-denominators of all the data and of every replicate.
///
/// Slot 0 of the stored arrays is all the data, slot `g + 1` the replicate without block
/// `g`.
#[derive(Clone, Debug)]
pub struct Reweighting {
    k_b: f64,
    groups: usize,
    temperatures: Vec<f64>,
    beta: Vec<f64>,
    /// `E_0`, subtracted from every energy.
    shift: f64,
    /// `[chain][sample]`, shifted by `E_0`.
    energy: Vec<Vec<f64>>,
    /// `[chain][observable][sample]`.
    observables: Vec<Vec<Vec<f64>>>,
    /// `[chain][g]`, `g = 0..=groups`: block `g` is `bounds[g]..bounds[g + 1]`.
    bounds: Vec<Vec<usize>>,
    /// `[slot][chain]`, of the shifted energies, `f_0 = 0`.
    free: Vec<Vec<f64>>,
    /// `[slot][chain][sample]`: `ln sum_l N_l exp(f_l - b_l E')` (every sample, also those
    /// the slot leaves out).
    log_den: Vec<Vec<Vec<f64>>>,
}

/// The samples a slot keeps of a chain with block bounds `bounds`: two ranges.
fn kept(bounds: &[usize], slot: usize) -> [Range<usize>; 2] {
    let n = bounds[bounds.len() - 1];
    if slot == 0 {
        [0..n, n..n]
    } else {
        [0..bounds[slot - 1], bounds[slot]..n]
    }
}

/// The data one solution of the free energies sees.
struct Problem<'a> {
    energy: &'a [Vec<f64>],
    bounds: &'a [Vec<usize>],
    beta: &'a [f64],
    slot: usize,
    /// The kept samples of each chain, `N_k`.
    counts: Vec<f64>,
}

impl<'a> Problem<'a> {
    fn new(energy: &'a [Vec<f64>], bounds: &'a [Vec<usize>], beta: &'a [f64], slot: usize) -> Self {
        let counts = bounds
            .iter()
            .map(|b| kept(b, slot).iter().map(|r| r.len()).sum::<usize>() as f64)
            .collect();
        Problem {
            energy,
            bounds,
            beta,
            slot,
            counts,
        }
    }

    /// Every kept energy, chain by chain.
    fn samples(&self) -> impl Iterator<Item = f64> + '_ {
        self.energy.iter().zip(self.bounds).flat_map(move |(e, b)| {
            kept(b, self.slot)
                .into_iter()
                .flat_map(move |r| e[r].iter().copied())
        })
    }

    /// The kept energies of chain `j`.
    fn chain_samples(&self, j: usize) -> impl Iterator<Item = f64> + '_ {
        let e = &self.energy[j];
        kept(&self.bounds[j], self.slot)
            .into_iter()
            .flat_map(move |r| e[r].iter().copied())
    }

    /// `ln N_l + f_l`, the constant part of each chain's exponent.
    fn offsets(&self, f: &[f64]) -> Vec<f64> {
        f.iter()
            .zip(&self.counts)
            .map(|(f, n)| f + n.ln())
            .collect()
    }
}

/// Fills `a` with the exponents `offset_l - b_l e` and returns the largest.
fn exponents(offset: &[f64], beta: &[f64], e: f64, a: &mut [f64]) -> f64 {
    let mut top = f64::NEG_INFINITY;
    for ((a, o), b) in a.iter_mut().zip(offset).zip(beta) {
        *a = o - b * e;
        top = top.max(*a);
    }
    top
}

/// The log-sum-exp of the exponents `offset_l - b_l e` (`a` is scratch).
fn log_sum(offset: &[f64], beta: &[f64], e: f64, a: &mut [f64]) -> f64 {
    let top = exponents(offset, beta, e, a);
    top + a.iter().map(|a| (a - top).exp()).sum::<f64>().ln()
}

/// `F(f)`, the sums `s_k = sum_x q_k(x)` of the chains' shares
/// `q_k(x) = N_k exp(f_k - b_k E_x) / sum_l N_l exp(f_l - b_l E_x)` of the samples (also as
/// logarithms), and the sums of their products (`cross[k * K + l]`, `l >= k`).
struct Evaluation {
    objective: f64,
    /// A magnitude of the terms of `objective`, for its round-off.
    scale: f64,
    sums: Vec<f64>,
    log_sums: Vec<f64>,
    cross: Vec<f64>,
}

fn evaluate(p: &Problem, f: &[f64]) -> Evaluation {
    let k = f.len();
    let offset = p.offsets(f);
    let (mut a, mut sums, mut cross) = (vec![0.0; k], vec![0.0; k], vec![0.0; k * k]);
    let (mut objective, mut scale) = (0.0, 0.0);
    for e in p.samples() {
        let top = exponents(&offset, p.beta, e, &mut a);
        let mut total = 0.0;
        for a in a.iter_mut() {
            *a = (*a - top).exp();
            total += *a;
        }
        let ln_den = top + total.ln();
        objective += ln_den;
        scale += ln_den.abs();
        let inv = 1.0 / total;
        a.iter_mut().for_each(|a| *a *= inv);
        for (l, (s, row)) in sums.iter_mut().zip(cross.chunks_exact_mut(k)).enumerate() {
            let q = a[l];
            *s += q;
            for (c, qm) in row[l..].iter_mut().zip(&a[l..]) {
                *c += q * qm;
            }
        }
    }
    for (n, f) in p.counts.iter().zip(f) {
        objective -= n * f;
        scale += (n * f).abs();
    }
    let log_sums = if sums.iter().all(|s| *s > 1e-250) {
        sums.iter().map(|s| s.ln()).collect()
    } else {
        robust_log_sums(p, &offset)
    };
    Evaluation {
        objective,
        scale,
        sums,
        log_sums,
        cross,
    }
}

/// `ln s_k` as log-sum-exps, for when a share underflows (free energies far off).
fn robust_log_sums(p: &Problem, offset: &[f64]) -> Vec<f64> {
    let k = offset.len();
    let (mut a, mut top, mut acc) = (vec![0.0; k], vec![f64::NEG_INFINITY; k], vec![0.0; k]);
    for e in p.samples() {
        let ln_den = log_sum(offset, p.beta, e, &mut a);
        for l in 0..k {
            let t = a[l] - ln_den;
            if t > top[l] {
                acc[l] *= (top[l] - t).exp();
                top[l] = t;
            }
            acc[l] += (t - top[l]).exp();
        }
    }
    top.iter().zip(&acc).map(|(t, s)| t + s.ln()).collect()
}

/// One Ferrenberg–Swendsen step: `f_k + ln N_k - ln s_k`, shifted to `f_0 = 0`.
fn fixed_point_image(p: &Problem, f: &[f64], eval: &Evaluation) -> Vec<f64> {
    let image: Vec<f64> = (0..f.len())
        .map(|l| f[l] + p.counts[l].ln() - eval.log_sums[l])
        .collect();
    image.iter().map(|v| v - image[0]).collect()
}

/// The Newton step on `F` in `f_1..f_{K-1}` (`f_0 = 0` fixed): gradient `s_k - N_k`,
/// Hessian `delta_kl s_k - sum_x q_k q_l`. `None` when the Hessian is not numerically
/// positive definite or the step is not finite.
fn newton(p: &Problem, f: &[f64], eval: &Evaluation) -> Option<Vec<f64>> {
    let k = f.len();
    let n = k - 1;
    let mut h = vec![0.0; n * n];
    let mut rhs = vec![0.0; n];
    for a in 1..k {
        rhs[a - 1] = p.counts[a] - eval.sums[a];
        for b in 1..k {
            let diagonal = if a == b { eval.sums[a] } else { 0.0 };
            h[(a - 1) * n + b - 1] = diagonal - eval.cross[a.min(b) * k + a.max(b)];
        }
    }
    let step = cholesky_solve(h, rhs, n)?;
    let trial: Vec<f64> = std::iter::once(0.0)
        .chain(f[1..].iter().zip(&step).map(|(f, d)| f + d))
        .collect();
    trial.iter().all(|v| v.is_finite()).then_some(trial)
}

/// Solves `A x = b` for a symmetric positive definite `A` (row-major `n x n`, the lower
/// triangle read) by Cholesky; `None` when a pivot is not positive.
fn cholesky_solve(mut a: Vec<f64>, mut b: Vec<f64>, n: usize) -> Option<Vec<f64>> {
    for j in 0..n {
        let d = a[j * n + j] - (0..j).map(|q| a[j * n + q] * a[j * n + q]).sum::<f64>();
        if !(d > 0.0) {
            return None;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let s = a[i * n + j] - (0..j).map(|q| a[i * n + q] * a[j * n + q]).sum::<f64>();
            a[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let s = b[i] - (0..i).map(|q| a[i * n + q] * b[q]).sum::<f64>();
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let s = b[i] - (i + 1..n).map(|q| a[q * n + i] * b[q]).sum::<f64>();
        b[i] = s / a[i * n + i];
    }
    Some(b)
}

/// `ln mean exp(c E')` over chain `j`'s kept samples.
fn log_mean_exp(p: &Problem, j: usize, c: f64) -> f64 {
    let top = p
        .chain_samples(j)
        .map(|e| c * e)
        .fold(f64::NEG_INFINITY, f64::max);
    let sum: f64 = p.chain_samples(j).map(|e| (c * e - top).exp()).sum();
    top + sum.ln() - p.counts[j].ln()
}

/// A starting point: neighbouring temperatures linked by the mean of the forward and
/// backward exponential averages, `f_j - f_i = -ln <exp(-(b_j - b_i) E)>_i` and
/// `ln <exp((b_j - b_i) E)>_j`.
fn initial_guess(p: &Problem) -> Vec<f64> {
    let k = p.beta.len();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| p.beta[a].total_cmp(&p.beta[b]));
    let mut f = vec![0.0; k];
    for pair in order.windows(2) {
        let (i, j) = (pair[0], pair[1]);
        let db = p.beta[j] - p.beta[i];
        let forward = -log_mean_exp(p, i, -db);
        let backward = log_mean_exp(p, j, db);
        f[j] = f[i] + 0.5 * (forward + backward);
    }
    let f0 = f[0];
    f.iter().map(|v| v - f0).collect()
}

/// The free energies of `p` from `f` (Newton steps while they lower `F`, fixed-point steps
/// otherwise): the image of the first fixed-point step that changes them by less than the
/// tolerance.
fn solve(
    p: &Problem,
    mut f: Vec<f64>,
    replicate: Option<usize>,
) -> Result<Vec<f64>, ReweightError> {
    if f.len() == 1 {
        return Ok(vec![0.0]);
    }
    let mut eval = evaluate(p, &f);
    let mut change = f64::NAN;
    for iteration in 1..=MAX_ITERATIONS {
        let image = fixed_point_image(p, &f, &eval);
        change = f
            .iter()
            .zip(&image)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, |m, d| if d > m || d.is_nan() { d } else { m });
        if !change.is_finite() {
            return Err(ReweightError::NotConverged {
                replicate,
                iterations: iteration,
                change,
            });
        }
        let size = image.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if change <= TOLERANCE.max(RELATIVE_TOLERANCE * size) {
            return Ok(image);
        }
        if let Some(trial) = newton(p, &f, &eval) {
            let next = evaluate(p, &trial);
            if next.objective <= eval.objective + 1e-12 * eval.scale {
                f = trial;
                eval = next;
                continue;
            }
        }
        eval = evaluate(p, &image);
        f = image;
    }
    Err(ReweightError::NotConverged {
        replicate,
        iterations: MAX_ITERATIONS,
        change,
    })
}

/// `ln sum_l N_l exp(f_l - b_l E')` for every sample of every chain.
fn log_denominators(p: &Problem, f: &[f64]) -> Vec<Vec<f64>> {
    let offset = p.offsets(f);
    let mut a = vec![0.0; f.len()];
    p.energy
        .iter()
        .map(|chain| {
            chain
                .iter()
                .map(|&e| log_sum(&offset, p.beta, e, &mut a))
                .collect()
        })
        .collect()
}

/// The first problem with the chains, `k_B` and `groups`, if any.
fn validate(chains: &[Chain], k_b: f64, groups: usize) -> Result<(), ReweightError> {
    if chains.is_empty() {
        return Err(ReweightError::NoChains);
    }
    if !(k_b > 0.0 && k_b.is_finite()) {
        return Err(ReweightError::BoltzmannNotPositive { value: k_b });
    }
    if groups < 2 {
        return Err(ReweightError::TooFewGroups { groups });
    }
    let expected = chains[0].observables.len();
    for (chain, c) in chains.iter().enumerate() {
        let value = c.temperature;
        if !(value > 0.0 && value.is_finite() && (1.0 / (k_b * value)).is_finite()) {
            return Err(ReweightError::TemperatureNotPositive { chain, value });
        }
        let found = c.observables.len();
        if found != expected {
            return Err(ReweightError::ObservableCount {
                chain,
                expected,
                found,
            });
        }
        let energy = c.energy.len();
        for (observable, series) in c.observables.iter().enumerate() {
            if series.len() != energy {
                let found = series.len();
                return Err(ReweightError::UnequalLengths {
                    chain,
                    observable,
                    energy,
                    found,
                });
            }
        }
        if energy < groups {
            return Err(ReweightError::TooFewSamples {
                chain,
                samples: energy,
                groups,
            });
        }
        if let Some((sample, &value)) = c.energy.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ReweightError::NonFiniteEnergy {
                chain,
                sample,
                value,
            });
        }
        for (observable, series) in c.observables.iter().enumerate() {
            if let Some((sample, &value)) = series.iter().enumerate().find(|(_, v)| !v.is_finite())
            {
                return Err(ReweightError::NonFiniteObservable {
                    chain,
                    observable,
                    sample,
                    value,
                });
            }
        }
    }
    Ok(())
}

impl Reweighting {
    /// Checks the chains, solves the multiple-histogram free energies of all the data and
    /// of every jackknife replicate (`groups` blocks per chain, at least 2), and stores
    /// every sample's log-denominator for each. One chain is the single histogram.
    pub fn new(chains: Vec<Chain>, k_b: f64, groups: usize) -> Result<Self, ReweightError> {
        validate(&chains, k_b, groups)?;
        let total: usize = chains.iter().map(|c| c.energy.len()).sum();
        let shift = chains.iter().flat_map(|c| &c.energy).sum::<f64>() / total as f64;
        let temperatures: Vec<f64> = chains.iter().map(|c| c.temperature).collect();
        let beta: Vec<f64> = temperatures.iter().map(|t| 1.0 / (k_b * t)).collect();
        let bounds: Vec<Vec<usize>> = chains
            .iter()
            .map(|c| (0..=groups).map(|g| g * c.energy.len() / groups).collect())
            .collect();
        let (energy, observables): (Vec<Vec<f64>>, Vec<Vec<Vec<f64>>>) = chains
            .into_iter()
            .map(|c| (c.energy.iter().map(|e| e - shift).collect(), c.observables))
            .unzip();

        let all = Problem::new(&energy, &bounds, &beta, 0);
        let f_all = solve(&all, initial_guess(&all), None)?;
        let den_all = log_denominators(&all, &f_all);
        let replicates: Vec<(Vec<f64>, Vec<Vec<f64>>)> = (0..groups)
            .into_par_iter()
            .map(|g| {
                let p = Problem::new(&energy, &bounds, &beta, g + 1);
                let f = solve(&p, f_all.clone(), Some(g))?;
                let den = log_denominators(&p, &f);
                Ok((f, den))
            })
            .collect::<Result<_, ReweightError>>()?;
        let (mut free, mut log_den): (Vec<_>, Vec<_>) = replicates.into_iter().unzip();
        free.insert(0, f_all);
        log_den.insert(0, den_all);
        Ok(Reweighting {
            k_b,
            groups,
            temperatures,
            beta,
            shift,
            energy,
            observables,
            bounds,
            free,
            log_den,
        })
    }

    /// The slot of `replicate`; panics when `g >= groups`.
    fn slot(&self, replicate: Option<usize>) -> usize {
        match replicate {
            None => 0,
            Some(g) => {
                assert!(g < self.groups, "replicate {g} of {} groups", self.groups);
                g + 1
            }
        }
    }

    /// `(<E>, <O_i>)` at `t` of slot `slot`, in one pass with a running log-sum-exp; NaN
    /// when `t` is not positive and finite.
    fn weighted(&self, t: f64, slot: usize) -> (f64, Vec<f64>) {
        let p = self.observables[0].len();
        let b = 1.0 / (self.k_b * t);
        if !(t > 0.0 && b.is_finite()) {
            return (f64::NAN, vec![f64::NAN; p]);
        }
        let (mut top, mut sum_w, mut sum_e) = (f64::NEG_INFINITY, 0.0, 0.0);
        let mut sums = vec![0.0; p];
        for (j, energy) in self.energy.iter().enumerate() {
            let (den, obs) = (&self.log_den[slot][j], &self.observables[j]);
            for range in kept(&self.bounds[j], slot) {
                for n in range {
                    let lw = -b * energy[n] - den[n];
                    if lw > top {
                        let rescale = (top - lw).exp();
                        sum_w *= rescale;
                        sum_e *= rescale;
                        sums.iter_mut().for_each(|s| *s *= rescale);
                        top = lw;
                    }
                    let w = (lw - top).exp();
                    sum_w += w;
                    sum_e += w * energy[n];
                    for (s, o) in sums.iter_mut().zip(obs) {
                        *s += w * o[n];
                    }
                }
            }
        }
        (
            self.shift + sum_e / sum_w,
            sums.iter().map(|s| s / sum_w).collect(),
        )
    }

    /// `<O_i>` at temperature `t` for every observable; `replicate` `None` for all the
    /// data, `Some(g)` for the data without block `g` of every chain (panics unless
    /// `g < groups`). NaN when `t` is not positive and finite.
    pub fn means(&self, t: f64, replicate: Option<usize>) -> Vec<f64> {
        self.weighted(t, self.slot(replicate)).1
    }

    /// `<E>` at temperature `t` (for the specific heat, or `d<O>/dT` by
    /// `(<O E> - <O><E>) / (k_B T^2)`), as [`Reweighting::means`] the observables.
    pub fn mean_energy(&self, t: f64, replicate: Option<usize>) -> f64 {
        self.weighted(t, self.slot(replicate)).0
    }

    /// `f(means at t)` with its jackknife error over the replicates ([`jackknife`]). To use
    /// the energy in `f`, include `E` (and `E^2`) among the observables.
    pub fn estimate(&self, t: f64, f: &dyn Fn(&[f64]) -> f64) -> Estimate {
        self.estimates(t, &[f])[0]
    }

    /// [`Reweighting::estimate`] of several functions of the same means, reweighting once.
    pub fn estimates(&self, t: f64, fs: &[OfMeans]) -> Vec<Estimate> {
        let means: Vec<Vec<f64>> = (0..=self.groups)
            .into_par_iter()
            .map(|slot| self.weighted(t, slot).1)
            .collect();
        fs.iter()
            .map(|f| {
                let replicates: Vec<f64> = means[1..].iter().map(|m| f(m)).collect();
                jackknife(f(&means[0]), &replicates)
            })
            .collect()
    }

    /// The dimensionless free energies `f_k = -ln Z_k + ln Z_0` of the chains (`f_0 = 0`;
    /// `Z_k` the partition function at `T_k`, so `f_k = b_k F_k - b_0 F_0`), with jackknife
    /// errors.
    pub fn free_energies(&self) -> Vec<Estimate> {
        let public =
            |slot: usize, k: usize| self.free[slot][k] + (self.beta[k] - self.beta[0]) * self.shift;
        (0..self.beta.len())
            .map(|k| {
                let replicates: Vec<f64> = (1..=self.groups).map(|s| public(s, k)).collect();
                jackknife(public(0, k), &replicates)
            })
            .collect()
    }

    /// The temperature range the chains cover, `(min T_k, max T_k)`: reweighting far
    /// outside it (beyond the energy histograms' overlap) is unreliable.
    pub fn range(&self) -> (f64, f64) {
        let min = self
            .temperatures
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let max = self
            .temperatures
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        (min, max)
    }

    /// The chains' temperatures, in the order given.
    pub fn temperatures(&self) -> &[f64] {
        &self.temperatures
    }

    /// The jackknife groups.
    pub fn groups(&self) -> usize {
        self.groups
    }

    /// The Boltzmann constant.
    pub fn k_b(&self) -> f64 {
        self.k_b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// splitmix64: a deterministic stream of uniforms in (0, 1).
    struct SplitMix(u64);

    impl SplitMix {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }

        fn uniform(&mut self) -> f64 {
            ((self.next() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }

        /// Exactly Gamma(shape, scale) for an integer shape: a sum of exponentials.
        fn gamma(&mut self, shape: usize, scale: f64) -> f64 {
            -scale * (0..shape).map(|_| self.uniform().ln()).sum::<f64>()
        }
    }

    /// `n` energies of `d` quadratic degrees of freedom at `t` (`k_B = k_b`): Gamma(d / 2,
    /// k_b t), `d` even.
    fn gamma_energies(seed: u64, d: usize, k_b: f64, t: f64, n: usize) -> Vec<f64> {
        let mut rng = SplitMix(seed);
        (0..n).map(|_| rng.gamma(d / 2, k_b * t)).collect()
    }

    /// A chain at `t` with the observables `E` and `E^2`.
    fn chain_e_e2(t: f64, energy: Vec<f64>) -> Chain {
        let e2 = energy.iter().map(|e| e * e).collect();
        Chain {
            temperature: t,
            observables: vec![energy.clone(), e2],
            energy,
        }
    }

    /// The single histogram written out directly on raw energies: `ln w = -(1/t - 1/t1) E / k_B`
    /// with a two-pass log-sum-exp.
    fn single_histogram(energy: &[f64], obs: &[Vec<f64>], t1: f64, k_b: f64, t: f64) -> Vec<f64> {
        let lw: Vec<f64> = energy
            .iter()
            .map(|e| -(1.0 / t - 1.0 / t1) * e / k_b)
            .collect();
        let top = lw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = lw.iter().map(|l| (l - top).exp()).collect();
        let sw: f64 = w.iter().sum();
        obs.iter()
            .map(|o| o.iter().zip(&w).map(|(o, w)| o * w).sum::<f64>() / sw)
            .collect()
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    /// The asymptotic standard deviation of the single-histogram ratio estimator of `<E>` at
    /// `b2` from `n` independent Gamma(k, 1 / b1) samples:
    /// `Var = E_1[w^2 (E - mu)^2] / (n E_1[w]^2)`, `w = exp(-(b2 - b1) E)`, `mu = k / b2`.
    fn reweighted_sd(k: f64, b1: f64, b2: f64, n: f64) -> f64 {
        let c = 2.0 * b2 - b1;
        let mu = k / b2;
        let second = (b1 / c).powf(k) * (k / (c * c) + (k / c - mu).powi(2));
        let first = (b1 / b2).powf(k);
        (second / (first * first) / n).sqrt()
    }

    #[test]
    fn single_histogram_gamma_within_errors_and_errors_are_the_spread() {
        let (d, t1, n, groups) = (40, 1.0, 200_000, 20);
        let k = d as f64 / 2.0;
        let targets = [1.05, 0.95];
        let sd: Vec<f64> = targets
            .iter()
            .map(|t| reweighted_sd(k, 1.0 / t1, 1.0 / t, n as f64))
            .collect();
        let (mut z2, mut err_ratio) = (vec![0.0; 2], vec![0.0; 2]);
        let seeds = 20;
        for seed in 0..seeds {
            let energy = gamma_energies(1000 + seed, d, 1.0, t1, n);
            let chain = Chain {
                temperature: t1,
                observables: vec![energy.clone()],
                energy,
            };
            let rw = Reweighting::new(vec![chain], 1.0, groups).unwrap();
            for (i, &t) in targets.iter().enumerate() {
                let est = rw.estimate(t, &|m| m[0]);
                let exact = k * t;
                let z = (est.value - exact) / est.error;
                eprintln!(
                    "seed {seed} T {t}: {} +- {} (exact {exact}, analytic sd {}, z {z:.2})",
                    est.value, est.error, sd[i]
                );
                assert!(
                    z.abs() < 3.0,
                    "T {t}: {} +- {} vs {exact}",
                    est.value,
                    est.error
                );
                let ratio = est.error / sd[i];
                assert!(
                    (0.5..2.0).contains(&ratio),
                    "T {t}: error {} vs sd {}",
                    est.error,
                    sd[i]
                );
                z2[i] += ((est.value - exact) / sd[i]).powi(2) / seeds as f64;
                err_ratio[i] += ratio / seeds as f64;
            }
        }
        for i in 0..2 {
            let spread = z2[i].sqrt();
            eprintln!(
                "T {}: spread/sd {spread:.3}, mean error/sd {:.3}",
                targets[i], err_ratio[i]
            );
            // The spread of the estimates over seeds is the analytic sd within a factor 2...
            assert!((0.5..2.0).contains(&spread), "spread / sd {spread}");
            // ...and so, more tightly, the errors (each 20-group error scatters by ~16 %, their
            // mean over 20 seeds by ~4 %).
            assert!(
                (0.85..1.15).contains(&err_ratio[i]),
                "error / sd {}",
                err_ratio[i]
            );
        }
    }

    /// `-ln sum_x exp(-b E_x) / sum_l N_l exp(f_l - b_l E_x)` on the raw energies, written
    /// out independently of the module: the right side of the FS equation for `f` at `b`.
    fn fs_right_side(energies: &[&[f64]], beta: &[f64], f: &[f64], b: f64) -> f64 {
        let counts: Vec<f64> = energies.iter().map(|e| e.len() as f64).collect();
        let terms: Vec<f64> = energies
            .iter()
            .flat_map(|e| e.iter())
            .map(|&e| {
                let a: Vec<f64> = (0..beta.len())
                    .map(|l| counts[l].ln() + f[l] - beta[l] * e)
                    .collect();
                let top = a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                -b * e - (top + a.iter().map(|a| (a - top).exp()).sum::<f64>().ln())
            })
            .collect();
        let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        -(top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln())
    }

    #[test]
    fn multiple_histogram_gamma_means_and_free_energies() {
        let (d, k_b) = (40, 1.0);
        let k = d as f64 / 2.0;
        let temps = [0.9, 1.0, 1.1];
        let lengths = [100_000, 80_000, 120_000];
        let energies: Vec<Vec<f64>> = (0..3)
            .map(|i| gamma_energies(77 + i as u64, d, k_b, temps[i], lengths[i]))
            .collect();
        let chains = (0..3)
            .map(|i| chain_e_e2(temps[i], energies[i].clone()))
            .collect();
        let rw = Reweighting::new(chains, k_b, 20).unwrap();
        assert_eq!(rw.range(), (0.9, 1.1));
        for t in [0.9, 0.93, 0.95, 1.0, 1.04, 1.07, 1.1] {
            let est = rw.estimates(t, &[&|m: &[f64]| m[0], &|m: &[f64]| m[1]]);
            let exact = [k * t, k * (k + 1.0) * t * t];
            for i in 0..2 {
                let z = (est[i].value - exact[i]) / est[i].error;
                eprintln!(
                    "T {t} obs {i}: {} +- {} exact {} z {z:.2}",
                    est[i].value, est[i].error, exact[i]
                );
                assert!(
                    z.abs() < 3.0,
                    "T {t} observable {i}: {:?} vs {}",
                    est[i],
                    exact[i]
                );
                assert!(est[i].error < 2e-3 * exact[i], "error {:?}", est[i]);
            }
            let e = rw.mean_energy(t, None);
            assert!(close(e, est[0].value, 1e-12), "<E> {e} vs {}", est[0].value);
        }
        let free = rw.free_energies();
        assert_eq!(
            free[0],
            Estimate {
                value: 0.0,
                error: 0.0
            }
        );
        for i in 1..3 {
            let exact = -k * (temps[i] / temps[0]).ln();
            let dev = free[i].value - exact;
            eprintln!(
                "f_{i} = {} +- {} exact {exact} ({:.2} errors)",
                free[i].value,
                free[i].error,
                dev / free[i].error
            );
            assert!(
                dev.abs() < 3.0 * free[i].error,
                "f_{i} {:?} vs {exact}",
                free[i]
            );
            assert!(
                dev.abs() < 1e-2 && free[i].error < 1e-2,
                "f_{i} {:?} vs {exact}",
                free[i]
            );
        }
        // The solution is the FS fixed point, to far below the statistics.
        let raw: Vec<&[f64]> = energies.iter().map(|e| e.as_slice()).collect();
        let beta: Vec<f64> = temps.iter().map(|t| 1.0 / (k_b * t)).collect();
        let f: Vec<f64> = free.iter().map(|e| e.value).collect();
        let rhs: Vec<f64> = beta
            .iter()
            .map(|&b| fs_right_side(&raw, &beta, &f, b))
            .collect();
        for i in 0..3 {
            let residual = (rhs[i] - rhs[0]) - f[i];
            eprintln!("FS residual f_{i}: {residual:e}");
            assert!(
                residual.abs() < 1e-9,
                "f_{i} {} vs its FS image {}",
                f[i],
                rhs[i] - rhs[0]
            );
        }
    }

    #[test]
    fn one_chain_is_the_single_histogram() {
        let (k_b, t1, n, groups) = (1.3, 1.0, 50_000, 10);
        let energy = gamma_energies(5, 40, k_b, t1, n);
        let cube = energy.iter().map(|e| e * e * e / 100.0).collect();
        let mut chain = chain_e_e2(t1, energy.clone());
        chain.observables.push(cube);
        let obs = chain.observables.clone();
        let rw = Reweighting::new(vec![chain], k_b, groups).unwrap();
        for t in [0.9, 0.97, 1.0, 1.03, 1.1] {
            for replicate in [None, Some(0), Some(3), Some(groups - 1)] {
                let (lo, hi) = replicate.map_or((n, n), |g| (g * n / groups, (g + 1) * n / groups));
                let keep = |s: &[f64]| [&s[..lo], &s[hi..]].concat();
                let e = keep(&energy);
                let o: Vec<Vec<f64>> = obs.iter().map(|s| keep(s)).collect();
                let reference = single_histogram(&e, &o, t1, k_b, t);
                let means = rw.means(t, replicate);
                for (m, r) in means.iter().zip(&reference) {
                    assert!(close(*m, *r, 1e-12), "T {t} {replicate:?}: {m} vs {r}");
                }
                let r = single_histogram(&e, std::slice::from_ref(&e), t1, k_b, t)[0];
                assert!(close(rw.mean_energy(t, replicate), r, 1e-12));
            }
        }
    }

    #[test]
    fn two_chains_at_one_temperature_are_their_concatenation() {
        let (k_b, t1, groups) = (1.0, 1.0, 5);
        let (a, b) = (
            gamma_energies(11, 40, k_b, t1, 30_000),
            gamma_energies(12, 40, k_b, t1, 45_000),
        );
        let rw = Reweighting::new(
            vec![chain_e_e2(t1, a.clone()), chain_e_e2(t1, b.clone())],
            k_b,
            groups,
        )
        .unwrap();
        let free = rw.free_energies();
        assert!(
            free[1].value.abs() < 1e-10 && free[1].error < 1e-10,
            "{free:?}"
        );
        for t in [0.95, 1.0, 1.05] {
            for replicate in [None, Some(2)] {
                let keep = |s: &[f64]| match replicate {
                    None => s.to_vec(),
                    Some(g) => {
                        let n = s.len();
                        [&s[..g * n / groups], &s[(g + 1) * n / groups..]].concat()
                    }
                };
                let e = [keep(&a), keep(&b)].concat();
                let e2: Vec<f64> = e.iter().map(|e| e * e).collect();
                let reference = single_histogram(&e, &[e.clone(), e2], t1, k_b, t);
                for (m, r) in rw.means(t, replicate).iter().zip(&reference) {
                    assert!(close(*m, *r, 1e-11), "T {t} {replicate:?}: {m} vs {r}");
                }
            }
        }
    }

    #[test]
    fn extensive_energies_shift_only_the_free_energies() {
        // |E| ~ 1e5 with b ~ 1: exp(-b E) underflows, so only log-sum-exps can work.
        let (k_b, offset) = (1.0, 1e5);
        let temps = [1.0, 1.03, 1.06];
        let base: Vec<Vec<f64>> = (0..3)
            .map(|i| gamma_energies(31 + i as u64, 40, k_b, temps[i], 20_000))
            .collect();
        let chains = |shift: f64| -> Vec<Chain> {
            (0..3)
                .map(|i| Chain {
                    temperature: temps[i],
                    energy: base[i].iter().map(|e| e + shift).collect(),
                    observables: vec![base[i].clone()],
                })
                .collect()
        };
        let (plain, shifted) = (
            Reweighting::new(chains(0.0), k_b, 10).unwrap(),
            Reweighting::new(chains(offset), k_b, 10).unwrap(),
        );
        for t in [1.0, 1.02, 1.05] {
            for replicate in [None, Some(4)] {
                let (a, b) = (plain.means(t, replicate)[0], shifted.means(t, replicate)[0]);
                assert!(close(b, a, 1e-9), "T {t}: {b} vs {a}");
                let (ea, eb) = (
                    plain.mean_energy(t, replicate),
                    shifted.mean_energy(t, replicate),
                );
                assert!(
                    (eb - ea - offset).abs() < 1e-6,
                    "T {t}: <E> {eb} vs {ea} + {offset}"
                );
            }
        }
        let (fa, fb) = (plain.free_energies(), shifted.free_energies());
        for i in 0..3 {
            let expected = fa[i].value + (1.0 / temps[i] - 1.0 / temps[0]) / k_b * offset;
            assert!(
                (fb[i].value - expected).abs() < 1e-6,
                "f_{i}: {} vs {expected}",
                fb[i].value
            );
            assert!(
                (fb[i].error - fa[i].error).abs() < 1e-6,
                "f_{i}: {:?} vs {:?}",
                fb[i],
                fa[i]
            );
        }
    }

    #[test]
    fn jackknife_at_the_sampled_temperature_is_the_block_means_error() {
        // Without reweighting the jackknife error of a mean over equal blocks is the
        // standard error of the block means, sd(block means) / sqrt(G).
        let (n, groups) = (12_000, 12);
        let energy = gamma_energies(3, 10, 1.0, 1.0, n);
        let x: Vec<f64> = {
            let mut rng = SplitMix(99);
            (0..n).map(|i| (i / 500) as f64 + rng.uniform()).collect()
        };
        let chain = Chain {
            temperature: 1.0,
            observables: vec![x.clone()],
            energy,
        };
        let rw = Reweighting::new(vec![chain], 1.0, groups).unwrap();
        let est = rw.estimate(1.0, &|m| m[0]);
        let block: Vec<f64> = x
            .chunks(n / groups)
            .map(|c| c.iter().sum::<f64>() / c.len() as f64)
            .collect();
        let mean = block.iter().sum::<f64>() / groups as f64;
        let ss: f64 = block.iter().map(|b| (b - mean) * (b - mean)).sum();
        let stderr = (ss / (groups - 1) as f64 / groups as f64).sqrt();
        assert!(close(est.value, mean, 1e-12), "{} vs {mean}", est.value);
        assert!(close(est.error, stderr, 1e-9), "{} vs {stderr}", est.error);
    }

    #[test]
    fn jackknife_drops_non_finite_replicates() {
        let est = jackknife(2.0, &[1.0, f64::NAN, 3.0, f64::INFINITY]);
        assert_eq!(est.value, 2.0);
        // G' = 2 finite: sqrt(1/2 ((1 - 2)^2 + (3 - 2)^2)) = 1.
        assert!((est.error - 1.0).abs() < 1e-15, "{est:?}");
        assert!(jackknife(2.0, &[f64::NAN, 3.0]).error.is_nan());
        let energy = gamma_energies(8, 10, 1.0, 1.0, 100);
        let rw = Reweighting::new(vec![chain_e_e2(1.0, energy)], 1.0, 4).unwrap();
        let cut = rw.means(1.0, Some(0))[0];
        let est = rw.estimate(1.0, &|m| if m[0] == cut { f64::NAN } else { m[0] });
        let others: Vec<f64> = (1..4).map(|g| rw.means(1.0, Some(g))[0]).collect();
        assert_eq!(est, jackknife(rw.means(1.0, None)[0], &others));
        assert!(rw.means(-1.0, None)[0].is_nan() && rw.mean_energy(f64::NAN, None).is_nan());
    }

    #[test]
    fn bad_input_names_the_problem() {
        let good = || chain_e_e2(1.0, vec![1.0, 2.0, 3.0, 4.0]);
        let err = |chains: Vec<Chain>, k_b: f64, groups: usize| {
            Reweighting::new(chains, k_b, groups).unwrap_err()
        };
        assert_eq!(err(vec![], 1.0, 2), ReweightError::NoChains);
        let mut short = good();
        short.observables[1].pop();
        assert_eq!(
            err(vec![good(), short], 1.0, 2),
            ReweightError::UnequalLengths {
                chain: 1,
                observable: 1,
                energy: 4,
                found: 3
            }
        );
        let mut fewer = good();
        fewer.observables.pop();
        assert_eq!(
            err(vec![good(), fewer], 1.0, 2),
            ReweightError::ObservableCount {
                chain: 1,
                expected: 2,
                found: 1
            }
        );
        assert_eq!(
            err(vec![good()], 1.0, 5),
            ReweightError::TooFewSamples {
                chain: 0,
                samples: 4,
                groups: 5
            }
        );
        assert_eq!(
            err(vec![good()], 1.0, 1),
            ReweightError::TooFewGroups { groups: 1 }
        );
        let mut nan = good();
        nan.energy[2] = f64::NAN;
        assert!(matches!(
            err(vec![good(), nan], 1.0, 2),
            ReweightError::NonFiniteEnergy { chain: 1, sample: 2, value } if value.is_nan()
        ));
        let mut inf = good();
        inf.observables[0][3] = f64::INFINITY;
        assert_eq!(
            err(vec![inf], 1.0, 2),
            ReweightError::NonFiniteObservable {
                chain: 0,
                observable: 0,
                sample: 3,
                value: f64::INFINITY
            }
        );
        for t in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let mut cold = good();
            cold.temperature = t;
            let e = err(vec![good(), cold], 1.0, 2);
            assert!(
                matches!(e, ReweightError::TemperatureNotPositive { chain: 1, .. }),
                "{e:?}"
            );
        }
        for k_b in [0.0, -1.0, f64::NAN] {
            let e = err(vec![good()], k_b, 2);
            assert!(
                matches!(e, ReweightError::BoltzmannNotPositive { .. }),
                "{e:?}"
            );
        }
        let message = err(vec![good()], 1.0, 5).to_string();
        assert_eq!(
            message,
            "chain 0 has 4 samples, fewer than the 5 jackknife groups"
        );
        let message = ReweightError::TemperatureNotPositive {
            chain: 2,
            value: -0.5,
        }
        .to_string();
        assert!(
            message.contains("chain 2") && message.contains("-0.5"),
            "{message}"
        );
    }
}
