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

mod solve;
#[cfg(test)]
mod tests;

use solve::{initial_guess, kept, log_denominators, solve, Problem};
use std::fmt;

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
