//! The fit and the report of `demix ensemble`: the coarsening exponent `a` of
//! `L1 ~ t^a` over a fit window, per seed and of the mean curve, and `ensemble.md`, whose
//! every sentence with a number is generated from the runs.
//!
//! The fit window is a set of outputs at `t > 0` where the mean `L1` is defined:
//!
//! - by default, those where the mean `L1` lies between [`WINDOW_INTERFACE_WIDTHS`]
//!   interface widths and [`WINDOW_BOX_FRACTION`] of the box side, the interface width
//!   taken as the kernel radius `h = overlap * spacing` (an interface is a few kernel
//!   radii wide at most; past a tenth of the box, the few domains left feel the periodic
//!   images);
//! - `--window-l LO,HI`: where the mean `L1` lies in `[LO, HI]`;
//! - `--window-t T0,T1`: the outputs with `t` in `[T0, T1]`.
//!
//! It must hold at least [`MIN_WINDOW_OUTPUTS`] outputs.

use crate::app::report::curves::{Curves, Source};
use crate::app::report::figures::{sig, PowerLaw};
use crate::error::SceneError;
use crate::number::fmt_f64;
use crate::scene::{Outputs, ValidScene};
use crate::stats::{fit_power_law, mean_stderr, LineFit, MeanError, Relaxation};
use std::fmt::Write as _;

/// The default window's lower bound, in interface widths (kernel radii `h`).
pub const WINDOW_INTERFACE_WIDTHS: f64 = 3.0;

/// The default window's upper bound, as a fraction of the box side.
pub const WINDOW_BOX_FRACTION: f64 = 0.1;

/// The fewest outputs a fit window may hold.
pub const MIN_WINDOW_OUTPUTS: usize = 3;

/// The Lifshitz-Slyozov exponent the fit is compared with.
pub const LIFSHITZ_SLYOZOV: f64 = 1.0 / 3.0;

/// How the fit window is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Window {
    /// Where the mean `L1` lies between a few interface widths and a tenth of the box.
    Default,
    /// Where the mean `L1` lies in `[lo, hi]` (`--window-l`).
    Length(f64, f64),
    /// The outputs with `t` in `[t0, t1]` (`--window-t`).
    Time(f64, f64),
}

impl Window {
    /// The window of the flags `--window-l` and `--window-t` (at most one given), each
    /// two numbers.
    pub fn from_flags(l: Option<&[f64]>, t: Option<&[f64]>) -> Result<Window, SceneError> {
        let pair = |flag: &str, v: &[f64]| match *v {
            [a, b] => Ok((a, b)),
            _ => Err(SceneError::new(
                flag,
                v.iter().map(|x| fmt_f64(*x)).collect::<Vec<_>>().join(","),
                "two numbers LO,HI",
            )),
        };
        Ok(match (l, t) {
            (Some(l), _) => {
                let (lo, hi) = pair("--window-l", l)?;
                Window::Length(lo, hi)
            }
            (None, Some(t)) => {
                let (t0, t1) = pair("--window-t", t)?;
                Window::Time(t0, t1)
            }
            (None, None) => Window::Default,
        })
    }
}

/// The flag and value of a window, for errors and the report.
fn flag(w: &Window) -> (&'static str, String) {
    match *w {
        Window::Default => ("--window-l", "(the default)".into()),
        Window::Length(a, b) => ("--window-l", format!("{a},{b}")),
        Window::Time(a, b) => ("--window-t", format!("{a},{b}")),
    }
}

/// Checks a window's bounds, and that a time window holds at least
/// [`MIN_WINDOW_OUTPUTS`] of the output times `times` (the times after `t = 0`).
pub fn check_window(w: &Window, times: &[f64]) -> Result<(), SceneError> {
    let (Window::Length(a, b) | Window::Time(a, b)) = *w else {
        return Ok(());
    };
    let (key, value) = flag(w);
    if !(a > 0.0 && b > a && b.is_finite()) {
        return Err(SceneError::new(key, value, "LO,HI with 0 < LO < HI"));
    }
    if let Window::Time(t0, t1) = *w {
        let k = times.iter().filter(|&&t| t >= t0 && t <= t1).count();
        if k < MIN_WINDOW_OUTPUTS {
            return Err(SceneError::new(
                key,
                value,
                format!(
                    "a window holding at least {MIN_WINDOW_OUTPUTS} output times (it holds {k}; \
                     the outputs run from t = {} to {})",
                    sig(times[0], 4),
                    sig(times[times.len() - 1], 4)
                ),
            ));
        }
    }
    Ok(())
}

/// The exponent fit of an ensemble.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// The window asked for.
    pub window: Window,
    /// Its bounds: lengths for the default and `--window-l`, times for `--window-t`.
    pub bounds: (f64, f64),
    /// The outputs in it (indices of the curves).
    pub indices: Vec<usize>,
    /// The first and last time in it.
    pub span: (f64, f64),
    /// Each seed's fit of `ln L1` against `ln t` over the window.
    pub per_seed: Vec<LineFit>,
    /// The mean of the per-seed exponents, with `sd / sqrt(N)`.
    pub exponent: MeanError,
    /// The fit of the mean curve.
    pub of_mean: LineFit,
}

impl Fit {
    /// One line: the window and both exponents.
    pub fn summary(&self) -> String {
        format!(
            "exponent of L1 ~ t^a over t in [{}, {}] ({} outputs): a = {}{} from the seeds' \
             fits, {} from the mean curve",
            sig(self.span.0, 4),
            sig(self.span.1, 4),
            self.indices.len(),
            sig(self.exponent.mean, 4),
            self.exponent
                .stderr
                .map_or(String::new(), |e| format!(" +- {}", sig(e, 2))),
            sig(self.of_mean.slope, 4)
        )
    }

    /// The fit of the mean curve over its window, as drawn.
    pub fn power_law(&self) -> PowerLaw {
        PowerLaw {
            line: self.of_mean,
            span: self.span,
        }
    }
}

/// The default window's bounds for `scene`: `(3 h, L / 10)`.
pub fn default_bounds(scene: &ValidScene) -> (f64, f64) {
    let lat = scene.lattice();
    let h = scene.scene().lattice.overlap * lat.spacing();
    (WINDOW_INTERFACE_WIDTHS * h, WINDOW_BOX_FRACTION * lat.side)
}

/// Why a fit window gave no exponent: the window, its bounds, and the reason.
#[derive(Clone, Debug)]
pub struct NoFit {
    /// The window asked for.
    pub window: Window,
    /// Its bounds (as in [`Fit::bounds`]).
    pub bounds: (f64, f64),
    /// Why, as a clause: what the window holds and what a fit needs.
    pub why: String,
}

impl NoFit {
    /// Whether the user chose the window (`--window-l`, `--window-t`): then a window
    /// without a fit is an error in their input, and for the default it is a finding.
    pub fn given(&self) -> bool {
        !matches!(self.window, Window::Default)
    }

    /// The refusal naming the window's flag and value.
    pub fn error(&self) -> SceneError {
        let (key, value) = flag(&self.window);
        let value = match self.window {
            Window::Default => format!(
                "{},{} {value}",
                sig(self.bounds.0, 4),
                sig(self.bounds.1, 4)
            ),
            _ => value,
        };
        SceneError::new(
            key,
            value,
            format!(
                "a window {}; give one with --window-l LO,HI or --window-t T0,T1",
                self.why
            ),
        )
    }

    /// The sentence for the report and the terminal: that no exponent was fitted, and why.
    pub fn note(&self) -> String {
        let (lo, hi) = self.bounds;
        let which = match self.window {
            Window::Default if hi < lo => format!(
                "the default window (the mean L1 between {WINDOW_INTERFACE_WIDTHS} interface \
                 widths, {}, and {WINDOW_BOX_FRACTION} of the box side, {}) is empty: the box \
                 side is under {} interface widths",
                sig(lo, 4),
                sig(hi, 4),
                sig(WINDOW_INTERFACE_WIDTHS / WINDOW_BOX_FRACTION, 3)
            ),
            Window::Default => format!(
                "the default window (the mean L1 between {WINDOW_INTERFACE_WIDTHS} interface \
                 widths, {}, and {WINDOW_BOX_FRACTION} of the box side, {}) is {}",
                sig(lo, 4),
                sig(hi, 4),
                self.why
            ),
            _ => {
                let (key, value) = flag(&self.window);
                format!("the window `{key}` = {value} is {}", self.why)
            }
        };
        format!(
            "no exponent fitted: {which}. The averages, pictures and relaxation stand; for an \
             exponent give a window with --window-l LO,HI or --window-t T0,T1 and --force \
             (the finished runs are reused)."
        )
    }
}

/// The exponent fit over `window` of the mean curve `mean` and of each of `runs`, or why
/// there is none (fewer than [`MIN_WINDOW_OUTPUTS`] outputs in the window, or a run
/// without positive domain sizes there).
pub fn fit(
    scene: &ValidScene,
    window: &Window,
    mean: &Curves,
    runs: &[Curves],
) -> Result<Fit, NoFit> {
    let bounds = match *window {
        Window::Default => default_bounds(scene),
        Window::Length(a, b) | Window::Time(a, b) => (a, b),
    };
    let no_fit = |why: String| NoFit {
        window: *window,
        bounds,
        why,
    };
    let defined: Vec<(usize, f64)> = (0..mean.t.len())
        .filter(|&i| mean.t[i] > 0.0)
        .filter_map(|i| mean.l1[i].map(|e| (i, e.value)))
        .collect();
    let indices: Vec<usize> = defined
        .iter()
        .filter(|&&(i, l)| {
            let v = if matches!(window, Window::Time(..)) {
                mean.t[i]
            } else {
                l
            };
            v >= bounds.0 && v <= bounds.1
        })
        .map(|p| p.0)
        .collect();
    if indices.len() < MIN_WINDOW_OUTPUTS {
        let (lo, hi) = defined.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
        let range = if defined.is_empty() {
            "no output has one".to_string()
        } else {
            format!("the mean L1 runs from {} to {}", sig(lo, 4), sig(hi, 4))
        };
        return Err(no_fit(format!(
            "holding at least {MIN_WINDOW_OUTPUTS} outputs with a domain size (it holds {}; \
             {range})",
            indices.len()
        )));
    }
    let t: Vec<f64> = indices.iter().map(|&i| mean.t[i]).collect();
    let fit_of = |l: &[Option<crate::app::report::curves::Estimate>]| -> Option<LineFit> {
        let v: Option<Vec<f64>> = indices.iter().map(|&i| l[i].map(|e| e.value)).collect();
        fit_power_law(&t, &v?)
    };
    let positive = |what: &str| no_fit(format!("where {what} has positive domain sizes to fit"));
    let per_seed: Vec<LineFit> = runs
        .iter()
        .map(|r| fit_of(&r.l1).ok_or_else(|| positive("every seed")))
        .collect::<Result<_, _>>()?;
    let slopes: Vec<f64> = per_seed.iter().map(|f| f.slope).collect();
    let exponent = mean_stderr(&slopes).ok_or_else(|| positive("every seed"))?;
    let of_mean = fit_of(&mean.l1).ok_or_else(|| positive("the mean"))?;
    Ok(Fit {
        window: *window,
        bounds,
        span: (t[0], t[t.len() - 1]),
        indices,
        per_seed,
        exponent,
        of_mean,
    })
}

/// What `ensemble.md` reports.
pub struct Report<'a> {
    /// The command that wrote it.
    pub command: &'a str,
    /// The scene (with the first seed).
    pub scene: &'a ValidScene,
    /// The seeds.
    pub seeds: &'a [u64],
    /// Each seed's curves.
    pub runs: &'a [Curves],
    /// Their means.
    pub mean: &'a Curves,
    /// The exponent fit, or why there is none.
    pub fit: Result<&'a Fit, &'a NoFit>,
    /// The relaxation of the mean entropy.
    pub relaxation: &'a Relaxation,
}

/// The setup lines: seeds, lattice, fluid, outputs.
fn setup(r: &Report, out: &mut String) {
    let sc = r.scene.scene();
    let lat = r.scene.lattice();
    let h = sc.lattice.overlap * lat.spacing();
    let side = vec![lat.n.to_string(); lat.dim].join("x");
    let (first, last) = (r.seeds[0], r.seeds[r.seeds.len() - 1]);
    let defined = r.mean.l1.iter().filter(|v| v.is_some()).count();
    let times = r.scene.output_times();
    let spacing = match &sc.run.outputs {
        Outputs::Count(_) => format!("{:?} spacing", sc.run.spacing).to_lowercase(),
        Outputs::Times(_) => "times given in the scene".into(),
    };
    let source = match r.mean.source {
        Source::Trace => "from the runs' own trace columns and structure.csv",
        Source::Snapshots => "measured on the runs' snapshots",
    };
    let init = &sc.initial;
    let temperature = init.temperature.map_or("given by its energy".into(), |t| {
        format!("T_init = {}", sig(t, 4))
    });
    let _ = writeln!(
        out,
        "- Seeds: {} (`initial.seed` {first} to {last}), each a complete run in `seed-NNNN/`.",
        r.seeds.len()
    );
    let _ = writeln!(
        out,
        "- Lattice: {side} (D = {}), box side {}, spacing {}; interface width taken as the \
         kernel radius h = overlap * spacing = {} * {} = {}.",
        lat.dim,
        sig(lat.side, 6),
        sig(lat.spacing(), 6),
        sig(sc.lattice.overlap, 4),
        sig(lat.spacing(), 6),
        sig(h, 6)
    );
    let _ = writeln!(
        out,
        "- Fluid: surface tension q = {}, {temperature}, mean mass fraction {}, noise {}.",
        sig(sc.surface_tension, 4),
        sig(init.mass_fraction, 4),
        sig(init.noise, 4)
    );
    let _ = writeln!(
        out,
        "- Outputs: {} after t = 0, from t = {} to {} ({spacing}); a domain size at {defined} \
         of the {} outputs, {source}.",
        times.len(),
        sig(times[0], 4),
        sig(times[times.len() - 1], 4),
        r.mean.t.len()
    );
}

/// The sentences on the exponent.
fn exponent(r: &Report, out: &mut String) {
    let f = match r.fit {
        Ok(f) => f,
        Err(_) => {
            let _ = writeln!(out, "None fitted: see the fit window above.");
            return;
        }
    };
    let n = r.seeds.len();
    let a = f.exponent.mean;
    let reg = |l: &LineFit| l.slope_stderr.map_or("-".into(), |e| sig(e, 2));
    match f.exponent.stderr {
        Some(se) => {
            let sd = se * (n as f64).sqrt();
            let _ = writeln!(
                out,
                "- Per-seed fits of ln L1 against ln t over the window: a = {} +- {} (the mean \
                 of the {n} fits +- sd / sqrt(N), sd = {}).",
                sig(a, 4),
                sig(se, 2),
                sig(sd, 2)
            );
        }
        None => {
            let _ = writeln!(
                out,
                "- The one seed's fit of ln L1 against ln t over the window: a = {} (one seed: \
                 no spread across seeds, so no standard error from it).",
                sig(a, 4)
            );
        }
    }
    let _ = writeln!(
        out,
        "- The fit of the mean curve: a = {} +- {} (its regression standard error).",
        sig(f.of_mean.slope, 4),
        reg(&f.of_mean)
    );
    let diff = a - LIFSHITZ_SLYOZOV;
    let side = if diff < 0.0 { "below" } else { "above" };
    let sentence = match f.exponent.stderr.filter(|se| *se > 0.0) {
        Some(se) => {
            let z = diff.abs() / se;
            let verdict = if z <= 2.0 {
                "consistent with 1/3 within two standard errors"
            } else {
                "not consistent with 1/3 within two standard errors"
            };
            format!(
                "- Against Lifshitz-Slyozov 1/3: a - 1/3 = {}, {} standard errors {side} it: \
                 {verdict}.",
                sig(diff, 2),
                sig(z, 2)
            )
        }
        None => format!(
            "- Against Lifshitz-Slyozov 1/3: a - 1/3 = {} ({side}); with no standard error \
             across seeds this says nothing about agreement.",
            sig(diff, 2)
        ),
    };
    let _ = writeln!(out, "{sentence}");
    let _ = writeln!(
        out,
        "\n| seed | a | regression stderr | L1 at t = {} | L1 at t = {} |\n|---|---|---|---|---|",
        sig(f.span.0, 4),
        sig(f.span.1, 4)
    );
    let (i0, i1) = (f.indices[0], f.indices[f.indices.len() - 1]);
    for ((s, run), l) in r.seeds.iter().zip(r.runs).zip(&f.per_seed) {
        let at = |i: usize| run.l1[i].map_or("-".into(), |e| sig(e.value, 4));
        let _ = writeln!(
            out,
            "| {s} | {} | {} | {} | {} |",
            sig(l.slope, 4),
            reg(l),
            at(i0),
            at(i1)
        );
    }
}

/// The window's paragraph.
fn window(r: &Report, out: &mut String) {
    let f = match r.fit {
        Ok(f) => f,
        Err(no) => {
            let note = no.note();
            let _ = writeln!(out, "{}{}", note[..1].to_uppercase(), &note[1..]);
            return;
        }
    };
    let (lo, hi) = f.bounds;
    let how = match f.window {
        Window::Default => format!(
            "The default: the outputs where the mean L1 lies between {WINDOW_INTERFACE_WIDTHS} \
             interface widths ({WINDOW_INTERFACE_WIDTHS} h = {}) and {WINDOW_BOX_FRACTION} of \
             the box side ({})",
            sig(lo, 4),
            sig(hi, 4)
        ),
        Window::Length(..) => format!(
            "Given by `--window-l`: the outputs where the mean L1 lies in [{}, {}]",
            sig(lo, 4),
            sig(hi, 4)
        ),
        Window::Time(..) => format!(
            "Given by `--window-t`: the outputs with t in [{}, {}]",
            sig(lo, 4),
            sig(hi, 4)
        ),
    };
    let l = |i: usize| r.mean.l1[i].map_or(f64::NAN, |e| e.value);
    let (i0, i1) = (f.indices[0], f.indices[f.indices.len() - 1]);
    let _ = writeln!(
        out,
        "{how}: {} outputs, t from {} to {}, mean L1 from {} to {}.",
        f.indices.len(),
        sig(f.span.0, 4),
        sig(f.span.1, 4),
        sig(l(i0), 4),
        sig(l(i1), 4)
    );
}

/// The relaxation paragraph.
fn relaxation(r: &Report, out: &mut String) {
    let x = r.relaxation;
    let text = match (&x.tau, x.equilibrated) {
        (Some(fit), _) => format!(
            "The mean entropy relaxes to its final value: the deficit S_eq - S decays as \
             exp(-t / tau) with tau = {}{} (fitted on t from {} to {}, {} outputs); see \
             relaxation.png.",
            sig(fit.tau, 4),
            fit.tau_stderr
                .map_or(String::new(), |e| format!(" +- {}", sig(e, 2))),
            sig(fit.span.0, 4),
            sig(fit.span.1, 4),
            fit.line.points
        ),
        (None, true) => format!(
            "The mean entropy is equilibrated but has no relaxation time: {}.",
            x.note.as_deref().unwrap_or("no fit")
        ),
        (None, false) if x.residual.is_finite() => format!(
            "Not equilibrated: over the second half of the run the mean entropy is still up to \
             {} of its total change below its final value, so there is no relaxation time \
             (and no relaxation.png).",
            sig(x.residual, 2)
        ),
        (None, false) => format!(
            "No relaxation: {}.",
            x.note.as_deref().unwrap_or("no entropy")
        ),
    };
    let _ = writeln!(out, "{text}");
}

/// `ensemble.md`.
pub fn markdown(r: &Report) -> String {
    let mut out = format!(
        "# Coarsening ensemble: {}\n\nWritten by `{}`.\n\n## Setup\n\n",
        r.scene.scene().name,
        r.command
    );
    setup(r, &mut out);
    out.push_str("\n## Fit window\n\n");
    window(r, &mut out);
    out.push_str("\n## Coarsening exponent of L1 ~ t^a\n\n");
    exponent(r, &mut out);
    out.push_str("\n## Relaxation\n\n");
    relaxation(r, &mut out);
    out.push_str(
        "\n## Files\n\n- `ensemble.csv`: per output, the means and standard errors across \
         seeds of L1, L2, the interface density, the domain count and the entropy.\n- \
         `ensemble_structure.csv`: the mean S(k) per shell.\n- `coarsening.png`: the mean L1 \
         and L2 with their standard-error bands, a t^(1/3) guide and the fit of the mean \
         curve; below, the effective exponent d ln L1 / d ln t.\n",
    );
    let _ = writeln!(
        out,
        "- `collapse.png`: k1^D S(k, t) against k / k1 at up to {} outputs of the fit window.",
        crate::app::report::figures::COLLAPSE_TIMES
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::report::curves::{Estimate, Source};

    /// The quickstart scene on a 256 x 256 lattice in a box of 1440: h = 14.0625, so the
    /// default window is L1 in [42.1875, 144].
    fn scene() -> ValidScene {
        let sets = [
            "lattice.particles_per_side=256".to_string(),
            "lattice.box=1440".to_string(),
        ];
        let text = crate::scene::load_text("quickstart").unwrap();
        crate::scene::parse(&text, &sets)
            .unwrap()
            .validate()
            .unwrap()
    }

    /// Curves with `L1 = l(t)` at the times `t` (0 first, where there is none).
    fn curves(t: &[f64], l: impl Fn(f64) -> f64) -> Curves {
        let l1: Vec<Option<Estimate>> = t
            .iter()
            .map(|&v| (v > 0.0).then(|| Estimate::exact(l(v))))
            .collect();
        Curves {
            dim: 2,
            t: t.to_vec(),
            entropy: vec![None; t.len()],
            l2: l1.clone(),
            l1,
            interface_density: vec![None; t.len()],
            domains: vec![None; t.len()],
            structure: Vec::new(),
            source: Source::Trace,
        }
    }

    fn times() -> Vec<f64> {
        std::iter::once(0.0)
            .chain((0..31).map(|i| 10f64.powf(2.0 + i as f64 / 10.0)))
            .collect()
    }

    #[test]
    fn the_exponent_of_noisy_seeds_and_its_standard_error_from_their_spread() {
        // Eight seeds of L1 = 3 t^0.3 (1 + 4 % noise); t from 1e2 to 1e5.
        let t = times();
        let (a, amp) = (0.3, 3.0);
        let mut state = 11u64;
        let mut noise = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        let runs: Vec<Curves> = (0..8)
            .map(|_| {
                let eps: Vec<f64> = t.iter().map(|_| 0.04 * noise()).collect();
                let mut c = curves(&t, |_| 0.0);
                for (i, &v) in t.iter().enumerate().skip(1) {
                    c.l1[i] = Some(Estimate::exact(amp * v.powf(a) * (1.0 + eps[i])));
                }
                c
            })
            .collect();
        let mean = curves(&t, |v| amp * v.powf(a));
        let fit = fit(&scene(), &Window::Default, &mean, &runs).unwrap();
        // The default window: where the mean L1 = 3 t^0.3 lies in [42.1875, 144] (from
        // t = 6.7e3 to the last output).
        let (lo, hi) = (3.0 * 2.5 * 5.625, 144.0);
        let inside: Vec<usize> = (1..t.len())
            .filter(|&i| {
                let l = amp * t[i].powf(a);
                l >= lo && l <= hi
            })
            .collect();
        assert_eq!(fit.indices, inside);
        assert!(inside.len() >= 3, "{inside:?}");
        // The per-seed exponents, fitted here, and their spread.
        let slopes: Vec<f64> = runs
            .iter()
            .map(|r| {
                let x: Vec<f64> = inside.iter().map(|&i| t[i].ln()).collect();
                let y: Vec<f64> = inside
                    .iter()
                    .map(|&i| r.l1[i].unwrap().value.ln())
                    .collect();
                let n = x.len() as f64;
                let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
                let sxy: f64 = x.iter().zip(&y).map(|(p, q)| (p - mx) * (q - my)).sum();
                let sxx: f64 = x.iter().map(|p| (p - mx).powi(2)).sum();
                sxy / sxx
            })
            .collect();
        let m = slopes.iter().sum::<f64>() / 8.0;
        let sd = (slopes.iter().map(|s| (s - m).powi(2)).sum::<f64>() / 7.0).sqrt();
        assert!((fit.exponent.mean - m).abs() < 1e-12);
        assert!((fit.exponent.stderr.unwrap() - sd / 8f64.sqrt()).abs() < 1e-12);
        let se = fit.exponent.stderr.unwrap();
        assert!(
            (fit.exponent.mean - a).abs() < 4.0 * se,
            "{} +- {se}",
            fit.exponent.mean
        );
        // The noiseless mean curve gives a exactly.
        assert!((fit.of_mean.slope - a).abs() < 1e-12);
    }

    #[test]
    fn a_window_with_two_outputs_is_refused_by_its_flag() {
        let t = times();
        let mean = curves(&t, |v| v.sqrt());
        // sqrt(t) in [100, 120]: t in [1e4, 1.44e4], outputs 1e4 and 1.26e4.
        let e = fit(
            &scene(),
            &Window::Length(100.0, 120.0),
            &mean,
            std::slice::from_ref(&mean),
        )
        .unwrap_err()
        .error();
        assert_eq!(e.key, "--window-l");
        assert_eq!(e.value, "100,120");
        assert!(e.allowed.contains("it holds 2"), "{}", e.allowed);
        // By default: sqrt(t) reaches 42.19 at t = 1780 and 144 at 20736.
        let ok = fit(
            &scene(),
            &Window::Default,
            &mean,
            std::slice::from_ref(&mean),
        )
        .unwrap();
        assert!(ok
            .indices
            .iter()
            .all(|&i| t[i] >= 1779.0 && t[i] <= 20737.0));
        assert!((ok.exponent.mean - 0.5).abs() < 1e-12 && ok.exponent.stderr.is_none());
        // Only the default window is known before the runs for lengths; a time window is
        // checked against the output times.
        let early = check_window(&Window::Time(1.0, 150.0), &t[1..]).unwrap_err();
        assert!(early.allowed.contains("it holds 2"), "{}", early.allowed);
    }
}
