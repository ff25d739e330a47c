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
