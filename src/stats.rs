//! The statistics of the study commands (`demix ensemble`, `demix relaxation`): means and
//! standard errors across runs, straight-line fits (a power law in log-log, an exponential
//! in log-linear), the effective exponent of a series, and the relaxation of a series to
//! its final value. Pure arithmetic on numbers: no files, no scenes.

/// The mean of a sample and its standard error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeanError {
    /// The arithmetic mean.
    pub mean: f64,
    /// `sd / sqrt(n)` with the sample standard deviation `sd` (divisor `n - 1`); `None` for
    /// a single value.
    pub stderr: Option<f64>,
    /// How many values.
    pub n: usize,
}

/// The mean and standard error of `values`; `None` when there is none or one is not
/// finite (a mean of such a sample would be NaN or infinite).
pub fn mean_stderr(values: &[f64]) -> Option<MeanError> {
    let n = values.len();
    if n == 0 || values.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let stderr = (n > 1).then(|| {
        let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
        (ss / (n - 1) as f64).sqrt() / (n as f64).sqrt()
    });
    Some(MeanError { mean, stderr, n })
}

/// A least-squares straight line `y = intercept + slope x`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineFit {
    /// The slope.
    pub slope: f64,
    /// The intercept.
    pub intercept: f64,
    /// The slope's standard error from the residuals, `sqrt(SSR / (n - 2) / Sxx)`; `None`
    /// with two points (no residual degree of freedom).
    pub slope_stderr: Option<f64>,
    /// Points fitted.
    pub points: usize,
}

/// The least-squares line through `(x_i, y_i)`; `None` with fewer than two points, unequal
/// lengths, a value that is not finite, or all `x` equal.
pub fn fit_line(x: &[f64], y: &[f64]) -> Option<LineFit> {
    let n = x.len();
    if n < 2 || y.len() != n || x.iter().chain(y).any(|v| !v.is_finite()) {
        return None;
    }
    let (mx, my) = (
        x.iter().sum::<f64>() / n as f64,
        y.iter().sum::<f64>() / n as f64,
    );
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    if !(sxx > 0.0) {
        return None;
    }
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let slope_stderr = (n > 2).then(|| {
        let ssr: f64 = x
            .iter()
            .zip(y)
            .map(|(a, b)| {
                let r = b - intercept - slope * a;
                r * r
            })
            .sum();
        (ssr / (n - 2) as f64 / sxx).sqrt()
    });
    Some(LineFit {
        slope,
        intercept,
        slope_stderr,
        points: n,
    })
}

/// The power law `y = A x^slope` fitted as a line through `(ln x, ln y)`; `None` when a
/// value is not positive, or as [`fit_line`].
pub fn fit_power_law(x: &[f64], y: &[f64]) -> Option<LineFit> {
    if x.iter().chain(y).any(|v| !(*v > 0.0)) {
        return None;
    }
    let lx: Vec<f64> = x.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = y.iter().map(|v| v.ln()).collect();
    fit_line(&lx, &ly)
}

/// The effective exponent `d ln y / d ln x` at each inner point, by centred differences
/// `(ln y_{i+1} - ln y_{i-1}) / (ln x_{i+1} - ln x_{i-1})` (on log-spaced `x` this is the
/// second-order centred derivative). Points whose three values are not all positive, or
/// whose neighbours have equal `x`, give none. Returns `(x_i, exponent)`.
pub fn effective_exponents(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let ok = |i: usize| x[i] > 0.0 && y[i] > 0.0 && x[i].is_finite() && y[i].is_finite();
    (1..x.len().min(y.len()).saturating_sub(1))
        .filter(|&i| ok(i - 1) && ok(i) && ok(i + 1) && x[i + 1] != x[i - 1])
        .map(|i| {
            let a = (y[i + 1].ln() - y[i - 1].ln()) / (x[i + 1].ln() - x[i - 1].ln());
            (x[i], a)
        })
        .collect()
}

/// A straight line fitted to points with known errors, and how well it fits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeightedFit {
    /// The line; its `slope_stderr` propagates the points' errors, `sqrt(1 / S_xx)` with
    /// weights `1 / sigma^2` (present from two points).
    pub line: LineFit,
    /// `chi^2` per degree of freedom of the residuals against the errors (`None` with two
    /// points): near 1 when the errors and the line both hold.
    pub chi2_per_dof: Option<f64>,
}

/// The weighted least-squares line through `(x_i, y_i)` with standard errors `sigma_i`;
/// `None` as [`fit_line`], or when an error is not positive and finite.
pub fn fit_line_weighted(x: &[f64], y: &[f64], sigma: &[f64]) -> Option<WeightedFit> {
    let n = x.len();
    let bad = |v: &f64| !(v.is_finite() && *v > 0.0);
    if n < 2 || y.len() != n || sigma.len() != n || sigma.iter().any(bad) {
        return None;
    }
    if x.iter().chain(y).any(|v| !v.is_finite()) {
        return None;
    }
    let w: Vec<f64> = sigma.iter().map(|s| 1.0 / (s * s)).collect();
    let sw: f64 = w.iter().sum();
    let mx = x.iter().zip(&w).map(|(a, w)| a * w).sum::<f64>() / sw;
    let my = y.iter().zip(&w).map(|(b, w)| b * w).sum::<f64>() / sw;
    let sxx: f64 = x.iter().zip(&w).map(|(a, w)| w * (a - mx) * (a - mx)).sum();
    if !(sxx > 0.0) {
        return None;
    }
    let sxy: f64 = (x.iter().zip(y).zip(&w))
        .map(|((a, b), w)| w * (a - mx) * (b - my))
        .sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let chi2: f64 = (x.iter().zip(y).zip(&w))
        .map(|((a, b), w)| w * (b - intercept - slope * a).powi(2))
        .sum();
    Some(WeightedFit {
        line: LineFit {
            slope,
            intercept,
            slope_stderr: Some((1.0 / sxx).sqrt()),
            points: n,
        },
        chi2_per_dof: (n > 2).then(|| chi2 / (n - 2) as f64),
    })
}

/// The integrated autocorrelation time of stationary zero-mean complex series, with its
/// error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntegratedTime {
    /// `tau_int = dt (1/2 + sum_{l=1}^{W} C(l))`, in the series' time unit.
    pub tau: f64,
    /// Its jackknife standard error over groups of consecutive time origins.
    pub error: f64,
    /// The summation window `W`, in samples: the first with `W >= c tau_int(W) / dt`.
    pub window: usize,
    /// The samples of each series.
    pub samples: usize,
}

/// Sokal's window factor `c` of [`integrated_time`].
pub const SOKAL_WINDOW: f64 = 6.0;

/// The integrated autocorrelation time ([`IntegratedTime`]) of the series `series[t][k]`
/// (`k` the series, each value `[re, im]`, sampled every `dt`), pooled over `k`:
/// `C(l) = <Re(z(t) z*(t + l))> / <|z|^2>` over every origin `t` and series, summed up to
/// Sokal's self-consistent window (`c` = [`SOKAL_WINDOW`]; Madras & Sokal, J. Stat. Phys.
/// 50, 109 (1988)), searched up to a quarter of the samples. The error is the jackknife
/// over `groups` groups of consecutive origins, each left out of both `C`'s numerator and
/// `<|z|^2>`, the window kept. `None` when the series are too short for the window (or
/// for `2 groups`), or have no variance.
pub fn integrated_time(series: &[Vec<[f64; 2]>], dt: f64, groups: usize) -> Option<IntegratedTime> {
    let len = series.len();
    let max_lag = len / 4;
    if groups < 2 || len < 4 * groups || !(dt > 0.0) {
        return None;
    }
    let group_of = |t: usize| (t * groups / len).min(groups - 1);
    // Per group: sum |z|^2 and its count; per lag and group: sum of products and count.
    let mut var = vec![(0.0, 0.0); groups];
    for (t, s) in series.iter().enumerate() {
        let v = &mut var[group_of(t)];
        v.0 += s.iter().map(|z| z[0] * z[0] + z[1] * z[1]).sum::<f64>();
        v.1 += s.len() as f64;
    }
    let mut prod = vec![vec![(0.0, 0.0); groups]; max_lag + 1];
    for (lag, row) in prod.iter_mut().enumerate() {
        for t in 0..len - lag {
            let p: f64 = (series[t].iter().zip(&series[t + lag]))
                .map(|(a, b)| a[0] * b[0] + a[1] * b[1])
                .sum();
            let g = &mut row[group_of(t)];
            g.0 += p;
            g.1 += series[t].len() as f64;
        }
    }
    // C(l) with group `out` left out.
    let sum_but = |v: &[(f64, f64)], out: Option<usize>| {
        let (mut a, mut b) = (0.0, 0.0);
        for (g, x) in v.iter().enumerate() {
            if Some(g) != out {
                a += x.0;
                b += x.1;
            }
        }
        a / b
    };
    let tau_of = |out: Option<usize>, w: usize| {
        let v = sum_but(&var, out);
        dt * (0.5 + (1..=w).map(|l| sum_but(&prod[l], out) / v).sum::<f64>())
    };
    if !(sum_but(&var, None) > 0.0) {
        return None;
    }
    let window = (1..=max_lag).find(|&w| w as f64 >= SOKAL_WINDOW * tau_of(None, w) / dt)?;
    let tau = tau_of(None, window);
    let reps: Vec<f64> = (0..groups).map(|g| tau_of(Some(g), window)).collect();
    let m = reps.iter().sum::<f64>() / groups as f64;
    let n = groups as f64;
    let error = ((n - 1.0) / n * reps.iter().map(|r| (r - m).powi(2)).sum::<f64>()).sqrt();
    Some(IntegratedTime {
        tau,
        error,
        window,
        samples: len,
    })
}

/// How a relaxation is measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelaxationRule {
    /// `t_F` is the first time the deficit falls below this fraction of the total change.
    pub fraction: f64,
    /// The run is equilibrated when the deficit over the second half of the run stays
    /// below this fraction of the total change.
    pub tolerance: f64,
    /// The exponential is fitted on the outputs whose deficit lies between these fractions
    /// of the total change (the late part, where the slowest mode is left); the lower
    /// bound is raised to 10 times the residual when that is larger (for an exponential
    /// the error of `S_eq` is below the residual times `exp(-t_end / (2 tau))`).
    pub tail: (f64, f64),
}

/// The default fraction of `t_F`.
pub const DEFAULT_FRACTION: f64 = 1e-2;

/// The default equilibrium tolerance: the deficit over the run's second half below 1e-6
/// of the total change.
pub const EQUILIBRIUM_TOLERANCE: f64 = 1e-6;

/// The default late part of the exponential fit: deficits from 1e-9 to 1e-5 of the total
/// change. Above it a faster mode may still contribute; below it the deficit is a
/// difference of two entropies that agree to more than nine digits of their change.
pub const TAIL: (f64, f64) = (1e-9, 1e-5);

impl Default for RelaxationRule {
    fn default() -> Self {
        RelaxationRule {
            fraction: DEFAULT_FRACTION,
            tolerance: EQUILIBRIUM_TOLERANCE,
            tail: TAIL,
        }
    }
}

/// The exponential fit of the late part of a deficit, `deficit ~ exp(-t / tau)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TauFit {
    /// The relaxation time `tau = -1 / slope` of `ln deficit` against `t`.
    pub tau: f64,
    /// Its standard error `slope_stderr / slope^2`; `None` with two points.
    pub tau_stderr: Option<f64>,
    /// The fitted line of `ln deficit` against `t`.
    pub line: LineFit,
    /// The first and last time fitted.
    pub span: (f64, f64),
}

/// What a relaxation measurement found. `tau` and `t_fraction` are given only for an
/// equilibrated series.
#[derive(Clone, Debug, PartialEq)]
pub struct Relaxation {
    /// The final value, taken as the equilibrium value `S_eq`.
    pub s_eq: f64,
    /// The total change `S_eq - S(t_0)`.
    pub change: f64,
    /// The largest `|S_eq - S(t)| / change` over the outputs before the last with
    /// `t >= t_end / 2`: how far from `S_eq` the second half of the run still was.
    pub residual: f64,
    /// Whether `residual <= tolerance` (with a positive change).
    pub equilibrated: bool,
    /// Why not, when not equilibrated or when `tau` could not be fitted.
    pub note: Option<String>,
    /// The exponential fit of the late part.
    pub tau: Option<TauFit>,
    /// The first time the deficit falls below `fraction` of the change, interpolated in
    /// `ln deficit` between the two outputs around it (exact for an exponential).
    pub t_fraction: Option<f64>,
    /// `(t, S_eq - S(t))` at every output before the last.
    pub deficit: Vec<(f64, f64)>,
}

/// The relaxation of the increasing series `s` (an entropy) at times `t` (increasing,
/// the first the start) to its last value, by `rule`.
pub fn relaxation(t: &[f64], s: &[f64], rule: &RelaxationRule) -> Relaxation {
    let n = t.len().min(s.len());
    let mut r = Relaxation {
        s_eq: f64::NAN,
        change: f64::NAN,
        residual: f64::NAN,
        equilibrated: false,
        note: None,
        tau: None,
        t_fraction: None,
        deficit: Vec::new(),
    };
    if n < 3 || t[..n].iter().chain(&s[..n]).any(|v| !v.is_finite()) {
        r.note = Some(format!("{n} finite outputs; at least 3 are needed"));
        return r;
    }
    let (t_end, s_eq) = (t[n - 1], s[n - 1]);
    let change = s_eq - s[0];
    r.s_eq = s_eq;
    r.change = change;
    r.deficit = (0..n - 1).map(|i| (t[i], s_eq - s[i])).collect();
    if !(change > 0.0) {
        r.note = Some("no growth: the last value is not above the first".into());
        return r;
    }
    let late: Vec<f64> = r
        .deficit
        .iter()
        .filter(|p| p.0 >= 0.5 * t_end)
        .map(|p| (p.1 / change).abs())
        .collect();
    if late.is_empty() {
        r.note = Some(
            "no output in the second half of the run before the last, so equilibrium cannot \
             be checked"
                .into(),
        );
        return r;
    }
    let residual = late.iter().copied().fold(0.0, f64::max);
    r.residual = residual;
    r.equilibrated = residual <= rule.tolerance;
    if !r.equilibrated {
        r.note = Some("not equilibrated".into());
        return r;
    }
    r.t_fraction = first_below(&r.deficit, rule.fraction * change);
    let low = rule.tail.0.max(10.0 * residual) * change;
    let high = rule.tail.1 * change;
    let tail: Vec<(f64, f64)> = r
        .deficit
        .iter()
        .copied()
        .filter(|p| p.0 > 0.0 && p.1 >= low && p.1 <= high)
        .collect();
    let ts: Vec<f64> = tail.iter().map(|p| p.0).collect();
    let ls: Vec<f64> = tail.iter().map(|p| p.1.ln()).collect();
    match fit_line(&ts, &ls).filter(|f| tail.len() >= 3 && f.slope < 0.0) {
        Some(line) => {
            r.tau = Some(TauFit {
                tau: -1.0 / line.slope,
                tau_stderr: line.slope_stderr.map(|e| e / (line.slope * line.slope)),
                line,
                span: (ts[0], ts[ts.len() - 1]),
            })
        }
        None => {
            r.note = Some(format!(
                "{} outputs with a deficit in [{:.2e}, {:.2e}] of the change (the late part); \
                 an exponential fit needs at least 3, decaying",
                tail.len(),
                low / change,
                rule.tail.1
            ))
        }
    }
    r
}

/// The first time the deficit falls to `level` or below, interpolated in `ln deficit`
/// (linearly in the deficit when a side is not positive).
fn first_below(deficit: &[(f64, f64)], level: f64) -> Option<f64> {
    let k = deficit.iter().position(|p| p.1 <= level)?;
    if k == 0 {
        return Some(deficit[0].0);
    }
    let ((t0, d0), (t1, d1)) = (deficit[k - 1], deficit[k]);
    let w = if d1 > 0.0 && d0 > 0.0 && level > 0.0 {
        (d0.ln() - level.ln()) / (d0.ln() - d1.ln())
    } else {
        (d0 - level) / (d0 - d1)
    };
    Some(t0 + w * (t1 - t0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on an exact line with equal errors: the line back, `chi^2` zero, and the
    /// slope's error `sigma / sqrt(S_xx)`.
    #[test]
    fn a_weighted_fit_of_an_exact_line_is_the_line() {
        let x = [1.0, 2.0, 3.0, 4.0];
        let y: Vec<f64> = x.iter().map(|v| 0.5 + 2.0 * v).collect();
        let f = fit_line_weighted(&x, &y, &[0.1; 4]).unwrap();
        assert!((f.line.slope - 2.0).abs() < 1e-12 && (f.line.intercept - 0.5).abs() < 1e-12);
        assert!(f.chi2_per_dof.unwrap() < 1e-20);
        let want = 0.1 / 5.0f64.sqrt();
        assert!((f.line.slope_stderr.unwrap() - want).abs() < 1e-12);
        assert!(fit_line_weighted(&x, &y, &[0.1, 0.0, 0.1, 0.1]).is_none());
    }

    /// Complex AR(1) series `z_{t+1} = phi z_t + noise` have `C(l) = phi^l`, so
    /// `tau_int = dt (1/2 + phi / (1 - phi))`: measured within three of its errors, and
    /// the error within a factor 2 of the Madras-Sokal estimate
    /// `tau sqrt(2 (2 W + 1) / N)` (`N` samples of each of `k` series: divided by
    /// `sqrt(k)`).
    #[test]
    fn the_integrated_time_of_ar1_series_is_theirs() {
        let phi: f64 = 0.9;
        let (len, k) = (40_000, 2);
        use crate::physics::random::{key_of, normal_pair, Site};
        let key = key_of(7);
        let mut z = vec![[0.0; 2]; k];
        let mut series = Vec::with_capacity(len);
        let s = (1.0 - phi * phi).sqrt();
        for t in 0..len + 100 {
            for (j, zk) in z.iter_mut().enumerate() {
                let (lo, hi) = (t as u32, j as u32);
                let g = normal_pair(
                    key,
                    Site {
                        lo,
                        hi,
                        step: 0,
                        node: 0,
                    },
                );
                zk[0] = phi * zk[0] + s * g[0];
                zk[1] = phi * zk[1] + s * g[1];
            }
            series.push(z.clone());
        }
        let series = series.split_off(100);
        let dt = 2.0;
        let it = integrated_time(&series, dt, 16).unwrap();
        let want = dt * (0.5 + phi / (1.0 - phi));
        assert!(
            (it.tau - want).abs() < 3.0 * it.error,
            "{it:?} against {want}"
        );
        let sokal = want * (2.0 * (2 * it.window + 1) as f64 / len as f64 / k as f64).sqrt();
        assert!(
            it.error > sokal / 2.0 && it.error < 2.0 * sokal,
            "{it:?}, {sokal}"
        );
        assert!(integrated_time(&series[..40], dt, 16).is_none());
    }

    /// A small deterministic generator of numbers in [-1, 1) (a 64-bit LCG).
    struct Noise(u64);

    impl Noise {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    fn log_times(first: f64, last: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| first * (last / first).powf(i as f64 / (n - 1) as f64))
            .collect()
    }

    #[test]
    fn mean_and_standard_error_by_hand() {
        // Mean 2, deviations -1, 0, 1: sd = 1, stderr = 1 / sqrt 3.
        let m = mean_stderr(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(m.mean, 2.0);
        assert!((m.stderr.unwrap() - 1.0 / 3f64.sqrt()).abs() < 1e-15);
        assert_eq!(mean_stderr(&[5.0]).unwrap().stderr, None);
        assert_eq!(mean_stderr(&[]), None);
        assert_eq!(mean_stderr(&[1.0, f64::NAN]), None);
    }

    #[test]
    fn a_line_through_exact_points_has_no_residual() {
        let x = [1.0, 2.0, 4.0, 7.0];
        let y: Vec<f64> = x.iter().map(|v| 3.0 - 0.5 * v).collect();
        let f = fit_line(&x, &y).unwrap();
        assert!((f.slope + 0.5).abs() < 1e-14 && (f.intercept - 3.0).abs() < 1e-14);
        assert!(f.slope_stderr.unwrap() < 1e-14);
        assert_eq!(fit_line(&[1.0, 1.0], &[1.0, 2.0]), None, "all x equal");
        assert_eq!(fit_line(&[1.0], &[1.0]), None);
    }

    #[test]
    fn the_exponent_of_noisy_power_laws_and_its_spread() {
        // 40 "seeds" of L = A t^a (1 + 3 % noise) on 12 log-spaced outputs: each seed's
        // fitted exponent scatters about a; the mean of the fits lies within 4 standard
        // errors of a, and that standard error agrees with the spread expected from the
        // per-seed regression errors (their typical size / sqrt(N)).
        let (a, amp) = (0.31, 2.5);
        let t = log_times(1e3, 1e6, 12);
        let mut noise = Noise(7);
        let mut fits = Vec::new();
        let mut reg_errors = Vec::new();
        for _ in 0..40 {
            let l: Vec<f64> = t
                .iter()
                .map(|ti| amp * ti.powf(a) * (1.0 + 0.03 * noise.next()))
                .collect();
            let f = fit_power_law(&t, &l).unwrap();
            fits.push(f.slope);
            reg_errors.push(f.slope_stderr.unwrap());
        }
        let m = mean_stderr(&fits).unwrap();
        let se = m.stderr.unwrap();
        assert!((m.mean - a).abs() < 4.0 * se, "{} vs {a} +- {se}", m.mean);
        assert!(se > 0.0 && se < 0.01, "{se}");
        let typical = (reg_errors.iter().map(|e| e * e).sum::<f64>() / 40.0).sqrt();
        let ratio = se / (typical / 40f64.sqrt());
        assert!(
            ratio > 0.6 && ratio < 1.6,
            "spread against regression error: {ratio}"
        );
        // Without noise the exponent is exact.
        let l: Vec<f64> = t.iter().map(|ti| amp * ti.powf(a)).collect();
        assert!((fit_power_law(&t, &l).unwrap().slope - a).abs() < 1e-12);
    }

    #[test]
    fn effective_exponents_of_a_broken_power_law() {
        // y = t^(1/2) up to t = 100, then continued as t^(1/3): the centred exponent is
        // 1/2 and 1/3 away from the break, in between at it.
        let t = log_times(1.0, 1e4, 17);
        let y: Vec<f64> = t
            .iter()
            .map(|&v| {
                if v <= 100.0 {
                    v.sqrt()
                } else {
                    10.0 * (v / 100.0).cbrt()
                }
            })
            .collect();
        let e = effective_exponents(&t, &y);
        assert_eq!(e.len(), 15);
        assert!((e[0].1 - 0.5).abs() < 1e-12 && (e[14].1 - 1.0 / 3.0).abs() < 1e-12);
        let at_break = e.iter().find(|p| (p.0 - 100.0).abs() < 1e-9).unwrap();
        assert!((at_break.1 - (0.5 + 1.0 / 3.0) / 2.0).abs() < 1e-12);
        assert!(effective_exponents(&[1.0, 2.0], &[1.0, 2.0]).is_empty());
    }

    /// `S(t) = S_eq - change (0.7 e^(-t/t_fast) + 0.3 e^(-t/tau))` on log-spaced outputs
    /// from 10 to `t_end`, with `t = 0` first.
    fn two_modes(tau: f64, t_end: f64) -> (Vec<f64>, Vec<f64>) {
        let mut t = vec![0.0];
        t.extend(log_times(10.0, t_end, 70));
        let s = t
            .iter()
            .map(|&v| 500.0 - 2.0 * (0.7 * (-v / (0.05 * tau)).exp() + 0.3 * (-v / tau).exp()))
            .collect();
        (t, s)
    }

    #[test]
    fn the_relaxation_time_of_a_synthetic_exponential() {
        let tau = 2.0e5;
        let (t, s) = two_modes(tau, 1e7);
        let r = relaxation(&t, &s, &RelaxationRule::default());
        assert!(r.equilibrated, "{:?}", r.note);
        let fit = r.tau.expect("a tail to fit");
        assert!(
            (fit.tau - tau).abs() < 1e-4 * tau,
            "tau {} vs {tau}",
            fit.tau
        );
        assert!((r.change - 2.0).abs() < 1e-12);
        // t_F: 0.3 e^(-t/tau) = 1e-2 (the fast mode long gone) at t = tau ln 30.
        let t_f = r.t_fraction.unwrap();
        assert!((t_f - tau * 30f64.ln()).abs() < 1e-3 * t_f, "{t_f}");
        // The tail starts where the deficit is 1e-5 of the change, t = tau ln(3e4), where
        // the fast mode is long gone.
        assert!(fit.span.0 > 2.0 * tau);
    }

    #[test]
    fn a_run_stopped_early_is_not_equilibrated() {
        // Stopped at t_end = 3 tau: the deficit at t_end / 2 is e^(-1.5) of 0.3, far
        // above the tolerance.
        let (t, s) = two_modes(2.0e5, 6.0e5);
        let r = relaxation(&t, &s, &RelaxationRule::default());
        assert!(!r.equilibrated);
        assert_eq!(r.note.as_deref(), Some("not equilibrated"));
        assert!(r.tau.is_none() && r.t_fraction.is_none());
        assert!(r.residual > 0.01, "{}", r.residual);
        // Nothing between t_end / 2 and t_end: not checked, so not equilibrated.
        let sparse = relaxation(
            &[0.0, 1.0, 10.0],
            &[0.0, 1.0, 1.0],
            &RelaxationRule::default(),
        );
        assert!(!sparse.equilibrated && sparse.note.unwrap().contains("second half"));
        // A series that does not grow is not a relaxation either.
        let flat = relaxation(
            &[0.0, 1.0, 2.0],
            &[1.0, 1.0, 1.0],
            &RelaxationRule::default(),
        );
        assert!(!flat.equilibrated && flat.note.unwrap().contains("no growth"));
    }
}
