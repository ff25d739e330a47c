//! The pictures of a coarsening or relaxation study, drawn from [`Curves`] (one run's, or
//! an ensemble's means with their standard errors as bands):
//!
//! - `coarsening.png`: `L1(t)` and `L2(t)` log-log with a `t^(1/3)` guide (and the fitted
//!   power law over its window, when there is one) above the effective exponent
//!   `d ln L1 / d ln t` by centred differences, against `t`;
//! - `collapse.png`: `k1^D S(k, t)` against `k / k1` at up to [`COLLAPSE_TIMES`] outputs
//!   spread evenly in `ln t`, with `k1 = 2 pi / L1` at each;
//! - `relaxation.png`: the entropy deficit `S_eq - S(t)` against `t` (log y) with the
//!   fitted exponential and `tau` in its legend.

use crate::app::report::curves::{Curves, Estimate};
use crate::error::Error;
use crate::io::plot::{plot, plot_panels, Axis, Frame, Series, Style};
use crate::stats::{effective_exponents, LineFit, Relaxation, RelaxationRule};
use std::f64::consts::PI;
use std::path::Path;

/// The pictures [`draw_all`] draws, in order.
pub const PICTURES: [&str; 3] = ["coarsening.png", "collapse.png", "relaxation.png"];

/// Draws [`PICTURES`] of `curves` into `dir`: `coarsening.png` with the power law `fit`,
/// `collapse.png` from the outputs in `span`, and `relaxation.png` of the entropy by the
/// default [`RelaxationRule`]. A picture with nothing to draw is not drawn, and one left
/// by an earlier call is removed. Returns those drawn and the relaxation measured.
pub fn draw_all(
    dir: &Path,
    title: &str,
    curves: &Curves,
    fit: Option<&PowerLaw>,
    span: Option<(f64, f64)>,
) -> Result<(Vec<&'static str>, Relaxation), Error> {
    let entropy: Vec<f64> = curves
        .entropy
        .iter()
        .map(|e| e.map_or(f64::NAN, |e| e.value))
        .collect();
    let relax = crate::stats::relaxation(&curves.t, &entropy, &RelaxationRule::default());
    let [a, b, c] = PICTURES.map(|p| dir.join(p));
    let drawn = [
        coarsening(&a, title, curves, fit)?,
        collapse(&b, title, curves, span)?,
        relaxation(&c, title, &relax)?,
    ];
    let mut out = Vec::new();
    for ((name, path), drawn) in PICTURES.iter().zip([a, b, c]).zip(drawn) {
        if drawn {
            out.push(*name);
        } else if path.exists() {
            std::fs::remove_file(&path)
                .map_err(|e| Error::io(format!("removing {}", path.display()), e))?;
        }
    }
    Ok((out, relax))
}

/// How many output times `collapse.png` shows at most.
pub const COLLAPSE_TIMES: usize = 5;

/// A power law `L = exp(intercept) t^slope` fitted over the times `span`, drawn there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerLaw {
    /// The fit of `ln L` against `ln t`.
    pub line: LineFit,
    /// The first and last time of its window.
    pub span: (f64, f64),
}

/// A number with `digits` significant digits (trailing zeros dropped), plain between
/// 1e-3 and 1e5, else in scientific notation.
pub fn sig(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return "-".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let e = v.abs().log10().floor() as i32;
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if !(-3..5).contains(&e) {
        let s = format!("{:.*e}", digits.saturating_sub(1), v);
        let (m, x) = s
            .split_once('e')
            .expect("scientific notation has an exponent");
        return format!("{}e{x}", trim(m.to_string()));
    }
    let decimals = (digits as i32 - 1 - e).max(0) as usize;
    trim(format!("{v:.decimals$}"))
}

/// Tick labels of a log axis: one significant digit.
pub fn log_ticks(v: &f64) -> String {
    sig(*v, 2)
}

/// A `t^(1/3)` guide through the last point of `l1` (from its first time to its last),
/// and the range of the values of `l1`, `l2` and the guide. `l1` must not be empty.
pub fn cube_root_guide(l1: &[(f64, f64)], l2: &[(f64, f64)]) -> (Vec<(f64, f64)>, (f64, f64)) {
    let (first, last) = (l1[0], l1[l1.len() - 1]);
    let c = last.1 / last.0.cbrt();
    let guide = vec![(first.0, c * first.0.cbrt()), (last.0, last.1)];
    let range = l1
        .iter()
        .chain(l2)
        .chain(&guide)
        .fold((f64::INFINITY, 0.0_f64), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    (guide, range)
}

/// The value `v` and the band `v -+ stderr` of a column, at `t > 0` where defined.
fn with_band(curves: &Curves, column: &[Option<Estimate>]) -> (Vec<(f64, f64)>, Option<Series>) {
    let points = curves.points(column);
    let errs: Vec<(f64, f64, f64)> = curves
        .t
        .iter()
        .zip(column)
        .filter(|(t, _)| **t > 0.0)
        .filter_map(|(t, v)| v.and_then(|v| v.stderr.map(|e| (*t, v.value, e))))
        .collect();
    if errs.len() != points.len() || errs.is_empty() {
        return (points, None);
    }
    let lower: Vec<(f64, f64)> = errs.iter().map(|&(t, v, e)| (t, v - e)).collect();
    let upper: Vec<(f64, f64)> = errs.iter().map(|&(t, v, e)| (t, v + e)).collect();
    (points, Some(Series::band("", &lower, &upper)))
}

/// Draws `coarsening.png` at `path`; false (nothing drawn) when no output at `t > 0` has
/// an `L1`.
pub fn coarsening(
    path: &Path,
    title: &str,
    curves: &Curves,
    fit: Option<&PowerLaw>,
) -> Result<bool, Error> {
    let (l1, band1) = with_band(curves, &curves.l1);
    let (l2, band2) = with_band(curves, &curves.l2);
    let (Some(&first), Some(&last)) = (l1.first(), l1.last()) else {
        return Ok(false);
    };
    let (guide, (lo, hi)) = cube_root_guide(&l1, &l2);
    let x_range = (first.0 / 1.5, last.0 * 1.5);
    let mut top = Frame::new(title, Axis::log("t"), Axis::log("domain size (length)"));
    top.x.range = Some(x_range);
    top.y.range = Some((lo / 2.0, hi * 2.0));
    top.y_ticks = Some(&log_ticks);
    let mut series = Vec::new();
    let mut labelled = |band: Option<Series>, label: &str, points: Vec<(f64, f64)>| {
        if let Some(mut b) = band {
            b.label = format!("{label} +- one standard error");
            series.push(b);
        }
        series.push(Series {
            label: label.to_string(),
            points,
            style: Style::LineAndMarkers,
        });
    };
    labelled(band1, "L1 = 2 pi / k1", l1.clone());
    labelled(band2, "L2 = 2 pi / sqrt(k2)", l2);
    series.push(Series::line("t^(1/3)", guide));
    if let Some(f) = fit {
        let at = |t: f64| (t, (f.line.intercept + f.line.slope * t.ln()).exp());
        series.push(Series::line(
            format!(
                "fit: L1 ~ t^{:.3} over t in [{}, {}]",
                f.line.slope,
                sig(f.span.0, 3),
                sig(f.span.1, 3)
            ),
            vec![at(f.span.0), at(f.span.1)],
        ));
    }
    let t: Vec<f64> = l1.iter().map(|p| p.0).collect();
    let v: Vec<f64> = l1.iter().map(|p| p.1).collect();
    let exponent = effective_exponents(&t, &v);
    let mut bottom = Frame::new(
        "effective exponent of L1 (centred differences)",
        Axis::log("t"),
        Axis::linear("d ln L1 / d ln t"),
    );
    bottom.x.range = Some(x_range);
    let (e_lo, e_hi) = exponent
        .iter()
        .fold((0.0_f64, 0.5_f64), |(a, b), p| (a.min(p.1), b.max(p.1)));
    bottom.y.range = Some((e_lo - 0.05, e_hi + 0.05));
    let lower = [
        Series::line(
            "1/3 (Lifshitz-Slyozov)",
            vec![(x_range.0, 1.0 / 3.0), (x_range.1, 1.0 / 3.0)],
        ),
        Series {
            label: "d ln L1 / d ln t".into(),
            points: exponent,
            style: Style::LineAndMarkers,
        },
    ];
    plot_panels(path, (800, 960), &[(&top, &series), (&bottom, &lower)])?;
    Ok(true)
}

/// The indices of up to `n` of `times` (increasing, positive) spread evenly in `ln t`,
/// the first and the last included.
fn spread_in_log(times: &[f64], n: usize) -> Vec<usize> {
    if times.len() <= n {
        return (0..times.len()).collect();
    }
    let (a, b) = (times[0].ln(), times[times.len() - 1].ln());
    let mut picked: Vec<usize> = (0..n)
        .map(|j| {
            let target = a + (b - a) * j as f64 / (n - 1) as f64;
            (0..times.len())
                .min_by(|&p, &q| {
                    let dp = (times[p].ln() - target).abs();
                    let dq = (times[q].ln() - target).abs();
                    dp.total_cmp(&dq)
                })
                .expect("times are not empty")
        })
        .collect();
    picked.dedup();
    picked
}

/// Draws `collapse.png` at `path` from the outputs with `t` in `span` (all at `t > 0`
/// when `None`); false (nothing drawn) when none of them has both `S(k)` and an `L1`.
pub fn collapse(
    path: &Path,
    title: &str,
    curves: &Curves,
    span: Option<(f64, f64)>,
) -> Result<bool, Error> {
    let (t0, t1) = span.unwrap_or((0.0, f64::INFINITY));
    let usable: Vec<(f64, f64, &crate::app::report::curves::Spectrum)> = curves
        .structure
        .iter()
        .filter(|s| s.t > 0.0 && s.t >= t0 && s.t <= t1)
        .filter_map(|s| curves.l1_at(s.t).filter(|l| *l > 0.0).map(|l| (s.t, l, s)))
        .collect();
    if usable.is_empty() {
        return Ok(false);
    }
    let times: Vec<f64> = usable.iter().map(|u| u.0).collect();
    let d = curves.dim as i32;
    let series: Vec<Series> = spread_in_log(&times, COLLAPSE_TIMES)
        .into_iter()
        .map(|i| {
            let (t, l1, at) = usable[i];
            let k1 = 2.0 * PI / l1;
            let points = at
                .shells
                .iter()
                .map(|sh| (sh.k / k1, k1.powi(d) * sh.s.value))
                .collect();
            Series {
                label: format!("t = {}", sig(t, 3)),
                points,
                style: Style::LineAndMarkers,
            }
        })
        .collect();
    let y_label = format!("k1^{d} S(k, t)");
    let mut frame = Frame::new(
        title,
        Axis::log("k / k1 (k1 = 2 pi / L1)"),
        Axis::log(&y_label),
    );
    let (lo, hi) = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.1 > 0.0 && p.1.is_finite())
        .fold((f64::INFINITY, 0.0_f64), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    if hi > 0.0 {
        // Six decades below the peak at most: the shells far past it are noise.
        frame.y.range = Some((lo.max(hi * 1e-6) / 2.0, hi * 2.0));
    }
    frame.y_ticks = Some(&log_ticks);
    plot(path, &frame, &series)?;
    Ok(true)
}

/// Draws `relaxation.png` at `path`; false (nothing drawn) when the relaxation has no
/// fitted `tau`.
pub fn relaxation(path: &Path, title: &str, r: &Relaxation) -> Result<bool, Error> {
    let Some(fit) = r.tau else {
        return Ok(false);
    };
    // Twelve decades below the total change: further down is round-off of S.
    let floor = (r.change * 1e-12).max(f64::MIN_POSITIVE);
    let deficit: Vec<(f64, f64)> = r
        .deficit
        .iter()
        .copied()
        .filter(|p| p.1 >= floor && p.1.is_finite())
        .collect();
    let at = |t: f64| (t, (fit.line.intercept + fit.line.slope * t).exp());
    let t_last = deficit.last().map_or(fit.span.1, |p| p.0);
    let err = fit
        .tau_stderr
        .map_or(String::new(), |e| format!(" +- {}", sig(e, 3)));
    let series = [
        Series {
            label: "S_eq - S(t)".into(),
            points: deficit,
            style: Style::LineAndMarkers,
        },
        Series::line(
            format!(
                "exp(-t / tau), tau = {}{err} (fitted on t in [{}, {}])",
                sig(fit.tau, 3),
                sig(fit.span.0, 3),
                sig(fit.span.1, 3)
            ),
            vec![at(fit.span.0 / 2.0), at(t_last.max(fit.span.1))],
        ),
    ];
    let mut frame = Frame::new(
        title,
        Axis::linear("t"),
        Axis::log("entropy deficit S_eq - S"),
    );
    frame.y.range = Some((floor, r.change * 2.0));
    frame.y_ticks = Some(&log_ticks);
    plot(path, &frame, &series)?;
    Ok(true)
}
