//! The multiple-histogram free energies: Newton on the convex objective with the
//! Ferrenberg-Swendsen fixed point as fall-back and check.

use super::{ReweightError, MAX_ITERATIONS, RELATIVE_TOLERANCE, TOLERANCE};
use std::ops::Range;

/// The samples a slot keeps of a chain with block bounds `bounds`: two ranges.
pub(super) fn kept(bounds: &[usize], slot: usize) -> [Range<usize>; 2] {
    let n = bounds[bounds.len() - 1];
    if slot == 0 {
        [0..n, n..n]
    } else {
        [0..bounds[slot - 1], bounds[slot]..n]
    }
}

/// The data one solution of the free energies sees.
pub(super) struct Problem<'a> {
    energy: &'a [Vec<f64>],
    bounds: &'a [Vec<usize>],
    beta: &'a [f64],
    slot: usize,
    /// The kept samples of each chain, `N_k`.
    counts: Vec<f64>,
}

impl<'a> Problem<'a> {
    pub(super) fn new(
        energy: &'a [Vec<f64>],
        bounds: &'a [Vec<usize>],
        beta: &'a [f64],
        slot: usize,
    ) -> Self {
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
pub(super) fn initial_guess(p: &Problem) -> Vec<f64> {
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
pub(super) fn solve(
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
pub(super) fn log_denominators(p: &Problem, f: &[f64]) -> Vec<Vec<f64>> {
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
