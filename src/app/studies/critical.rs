//! `demix critical`: the coexistence curve and `T_c` of the fluctuating model from a block
//! analysis of its equilibrium states ([`crate::physics::blocks`]), one child per
//! temperature (`demix sample`, or `demix run` with an equilibrium window).
//!
//! Per temperature, from the largest block size `l` (blocks small against the box): the
//! peaks `x_d < x_l` of `P_l(x)` and the width `x_l - x_d`; for every `l` the Binder
//! cumulant `U_l`. `T_c` is the mean of the temperatures where the cumulants of
//! consecutive block sizes cross (the highest crossing of each pair, linear between the
//! temperatures run); the effective exponent `beta_eff = d ln(width) / d ln(T_c - T)`
//! by centred differences below it, and `beta` fitted over a window of
//! `T_c - T`. Every number carries a jackknife error
//! over the groups of consecutive time blocks ([`GROUPS`] to twice as many), the same group
//! dropped at every temperature, so the errors of `T_c` reach `beta`.

use crate::app::studies::batch::{
    cell, children_wall_s, ranks_text, write_texts, Batch, BatchOptions, ChildKind, Done, Job,
};
use crate::error::{Error, SceneError};
use crate::io::equilibrium::BLOCKS_FILE;
use crate::io::plot::{plot, Axis, Frame, Series};
use crate::number::fmt_f64;
use crate::physics::blocks::{jackknife, BlockSums, Estimate, Replicates, WithError, GROUPS};
use crate::scene::ValidScene;
use crate::stats::{effective_exponents, fit_power_law};
use std::fmt::Write as _;
use std::path::Path;

/// How each temperature's equilibrium is reached.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CriticalMethod {
    /// `demix sample`: Metropolis pair exchange of `exp(S / k_B)`.
    Sample,
    /// `demix run`: the fluctuating dynamics, averaged from `run.average_from`.
    Dynamics,
}

/// Options of `demix critical`.
#[derive(Clone, Debug)]
pub struct CriticalOptions {
    /// The study directory and how its runs are run.
    pub batch: BatchOptions,
    /// The temperatures, each a child in `T-<T>`.
    pub temperatures: Vec<f64>,
    /// Sampler or dynamics.
    pub method: CriticalMethod,
    /// The sampler's flags (`--sweeps`, `--burn-in`, `--every`), for `Sample`.
    pub sample_flags: Vec<String>,
    /// The window of `T_c - T` where `beta` is fitted (default: every temperature below
    /// `T_c`).
    pub fit: Option<[f64; 2]>,
    /// `T_c` for the fit of `beta` and `beta_eff`, measured elsewhere (`--tc`, e.g. by
    /// `demix fss`), in the particles' temperature; `None`: the crossings' mean.
    pub tc: Option<f64>,
}

/// One temperature's block analysis.
#[derive(Clone, Debug)]
pub struct Row {
    /// The temperature the child starts at (`initial.temperature`).
    pub t: f64,
    /// The equilibrium's mean temperature (at fixed energy, not the starting one): the
    /// temperature of every result.
    pub t_mean: WithError,
    /// Its child's directory name.
    pub run: String,
    /// The peaks and width of `P_l` for the largest `l`.
    pub x_d: WithError,
    /// See `x_d`.
    pub x_l: WithError,
    /// See `x_d`.
    pub width: WithError,
    /// The Binder cumulant of each block size.
    pub binder: Vec<WithError>,
    /// The van der Waals coexistence compositions at `t` (`demix thermo`), if below 1.
    pub mean_field: Option<(f64, f64)>,
}

/// What [`study`] found.
pub struct Study {
    /// The block sizes.
    pub sizes: Vec<usize>,
    /// One row per temperature, in increasing `T`.
    pub rows: Vec<Row>,
    /// The cumulant crossings of consecutive block sizes: `(l_a, l_b, T)`.
    pub crossings: Vec<(usize, usize, f64)>,
    /// `T_c(k_B)`: the crossings' mean, with its error.
    pub tc: Option<WithError>,
    /// The `T_c` of the fits (`--tc`), when it is not the crossings' mean.
    pub given_tc: Option<f64>,
    /// `beta` fitted over `window`, with its error.
    pub beta: Option<WithError>,
    /// The fit window of `T_c - T`.
    pub window: Option<[f64; 2]>,
    /// `beta` over the same window with `T_c` at the lowest and at the highest of the
    /// pairs' crossings (with two pairs or more): what `T_c`'s systematic spread does to it.
    pub beta_at_spread: Option<(f64, f64)>,
    /// How each child was brought to completion.
    pub done: Vec<Done>,
    /// The children's wall seconds, summed ([`children_wall_s`]).
    pub wall_s: f64,
    /// The MPI ranks the children ran on ([`Batch::ranks_used`]).
    pub ranks: usize,
    /// The files written.
    pub files: Vec<String>,
}

impl Study {
    /// The `T_c` of the fits: the one given (`--tc`), else the crossings' mean.
    pub fn fit_tc(&self) -> Option<f64> {
        self.given_tc.or(self.tc.map(|t| t.value))
    }
}

/// Refuses what the study cannot do, by name.
pub fn check_options(scene: &ValidScene, opts: &CriticalOptions) -> Result<(), SceneError> {
    let sc = scene.scene();
    if !(sc.fluctuations.k_b > 0.0) {
        return Err(SceneError::new(
            "fluctuations.k_B",
            fmt_f64(sc.fluctuations.k_b),
            "> 0: the block analysis measures thermal fluctuations (0 is the mean-field \
             model, whose curve `demix thermo` gives)",
        ));
    }
    if !(sc.surface_tension > 0.0) {
        return Err(SceneError::new(
            "surface_tension",
            fmt_f64(sc.surface_tension),
            "> 0: without it exp(S / k_B) couples no two particles (S is a sum over them), so \
             blocks carry no order beyond their particles' own",
        ));
    }
    if opts.method == CriticalMethod::Dynamics && sc.run.average_from.is_none() {
        return Err(SceneError::new(
            "run.average_from",
            "(none)",
            "a time from which the dynamics' equilibrium window averages, for --method dynamics",
        ));
    }
    if opts.temperatures.len() < 2 {
        return Err(SceneError::new(
            "--temperatures",
            opts.temperatures.len().to_string(),
            "two or more temperatures, comma-separated",
        ));
    }
    for (k, &t) in opts.temperatures.iter().enumerate() {
        let key = format!("--temperatures[{k}]");
        if !(t > 0.0 && t.is_finite()) {
            return Err(SceneError::new(&key, fmt_f64(t), "a temperature > 0"));
        }
        if opts.temperatures[..k].contains(&t) {
            return Err(SceneError::new(
                &key,
                fmt_f64(t),
                "a temperature not given before",
            ));
        }
    }
    if let Some([lo, hi]) = opts.fit {
        if !(lo > 0.0 && hi > lo) {
            return Err(SceneError::new(
                "--fit",
                format!("{},{}", fmt_f64(lo), fmt_f64(hi)),
                "LO,HI with 0 < LO < HI (a window of T_c - T)",
            ));
        }
    }
    // The sizes alone: a lattice too big for the machine is refused later, unallocated.
    let sizes = crate::physics::blocks::BlockLayout::sizes_of(scene.lattice().n);
    if sizes.len() < 2 {
        return Err(SceneError::new(
            "lattice.particles_per_side",
            scene.lattice().n.to_string(),
            "a side with at least two block sizes: powers of two from 2 to a quarter of the \
             side that divide it (16, 24, 32, ...)",
        ));
    }
    Ok(())
}

/// Runs (or completes) the study, analyses every child's blocks and writes
/// `critical.csv`, `critical.md` and the pictures.
pub fn study(scene: &ValidScene, opts: &CriticalOptions) -> Result<Study, Error> {
    check_options(scene, opts)?;
    let varied = ["initial.temperature", "initial.energy_per_molecule"];
    let mut batch = Batch::of(&opts.batch, "critical", scene, &varied);
    if opts.method == CriticalMethod::Sample {
        batch.child = ChildKind::Sample(opts.sample_flags.clone());
    }
    let mut temperatures = opts.temperatures.clone();
    temperatures.sort_by(f64::total_cmp);
    let jobs: Vec<Job> = temperatures
        .iter()
        .map(|&t| Job::at_temperature(t))
        .collect();
    let _lock = batch.prepare(&jobs)?;
    let done = batch.run(&jobs)?;
    let mut sums = Vec::new();
    for job in &jobs {
        let path = batch.run_dir(job).join(BLOCKS_FILE);
        let text = std::fs::read_to_string(&path)
            .map_err(|e| Error::io(format!("reading {}", path.display()), e))?;
        let s: BlockSums = serde_json::from_str(&text).map_err(|e| {
            let e = std::io::Error::new(std::io::ErrorKind::InvalidData, e);
            Error::io(format!("reading {}", path.display()), e)
        })?;
        sums.push(s);
    }
    let mut study = analyse(scene, &temperatures, &jobs, &sums, (opts.fit, opts.tc));
    study.done = done;
    study.wall_s = children_wall_s(&opts.batch.out, &jobs);
    study.ranks = batch.ranks_used(&jobs);
    let texts = [
        ("critical.csv", csv_text(&study)),
        ("critical.md", markdown(scene, &study, opts)),
    ];
    let wrote = write_texts(&opts.batch.out, &texts, opts.batch.force)?;
    study.files = texts.iter().map(|t| t.0.to_string()).collect();
    for (name, drawn) in draw(&opts.batch.out, scene, &study, wrote)? {
        if drawn {
            study.files.push(name.into());
        }
    }
    Ok(study)
}

/// Per temperature and block size, its estimates from every group and without each.
type Table = Vec<Vec<Replicates>>;

/// The estimate of block size `s` of every temperature with group `out` left out.
fn per_temperature(table: &Table, s: usize, out: Option<usize>) -> Vec<Option<Estimate>> {
    table.iter().map(|r| r.get(s)?.at(out)).collect()
}

/// The temperatures where the cumulants of sizes `a` and `b` cross, linear in between.
fn crossings(t: &[f64], ua: &[f64], ub: &[f64]) -> Vec<f64> {
    let d: Vec<f64> = ua.iter().zip(ub).map(|(a, b)| a - b).collect();
    (1..t.len())
        .filter(|&k| d[k - 1].is_finite() && d[k].is_finite() && d[k - 1] * d[k] < 0.0)
        .map(|k| t[k - 1] + (t[k] - t[k - 1]) * d[k - 1] / (d[k - 1] - d[k]))
        .collect()
}

/// `T_c` from the highest crossing of each consecutive pair of sizes, with group `out`
/// left out: `(pairs' crossings, their mean)`. The highest: below `T_c` the cumulants of
/// small blocks can cross again (blocks on the domains' interfaces; measured at `k_B = 1`
/// on 32x32, l = 2 and 4 cross at 0.64 and 0.75 while the width vanishes near 0.77).
fn critical_temperature(
    t: &[f64],
    table: &Table,
    sizes: &[usize],
    out: Option<usize>,
) -> (Vec<(usize, usize, f64)>, f64) {
    let binder = |s: usize| -> Vec<f64> {
        per_temperature(table, s, out)
            .iter()
            .map(|e| e.map_or(f64::NAN, |e| e.binder))
            .collect()
    };
    let found: Vec<(usize, usize, f64)> = (1..sizes.len())
        .filter_map(|s| {
            let c = crossings(t, &binder(s - 1), &binder(s));
            c.last().map(|&tc| (sizes[s - 1], sizes[s], tc))
        })
        .collect();
    let tc = if found.is_empty() {
        f64::NAN
    } else {
        found.iter().map(|c| c.2).sum::<f64>() / found.len() as f64
    };
    (found, tc)
}

/// The slope of `ln(width)` against `ln(T_c - T)` ([`fit_power_law`]) over the
/// temperatures whose `T_c - T` lies in `window` (NaN below two).
fn fit_beta(t: &[f64], widths: &[f64], tc: f64, window: [f64; 2]) -> f64 {
    let (d, w): (Vec<f64>, Vec<f64>) = (t.iter().zip(widths))
        .map(|(&t, &w)| (tc - t, w))
        .filter(|&(d, w)| d >= window[0] && d <= window[1] && w > 0.0 && w.is_finite())
        .unzip();
    fit_power_law(&d, &w).map_or(f64::NAN, |f| f.slope)
}

/// The study's numbers from every temperature's block sums.
fn analyse(
    scene: &ValidScene,
    t: &[f64],
    jobs: &[Job],
    sums: &[BlockSums],
    (fit, given_tc): (Option<[f64; 2]>, Option<f64>),
) -> Study {
    let sizes: Vec<usize> = sums
        .first()
        .map(|b| b.sizes.iter().map(|s| s.l).collect())
        .unwrap_or_default();
    let groups: Vec<usize> = (0..2 * GROUPS)
        .filter(|&g| {
            sums.iter().all(|b| {
                (b.sizes.first()).is_some_and(|s| s.groups.get(g).is_some_and(|g| g.samples > 0))
            })
        })
        .collect();
    let big = sizes.len().saturating_sub(1);
    let fl = scene.fluid();
    let table: Table = (sums.iter())
        .map(|b| b.sizes.iter().map(|z| Replicates::of(z, &groups)).collect())
        .collect();
    // Every result at the equilibrium's own mean temperature.
    let tm: Vec<f64> = per_temperature(&table, big, None)
        .iter()
        .zip(t)
        .map(|(e, &t)| e.map_or(t, |e| e.t_mean))
        .collect();
    let rows: Vec<Row> = (0..t.len())
        .map(|k| {
            let of = |s: usize, pick: fn(&Estimate) -> f64| table[k][s].jackknife(pick);
            Row {
                t: t[k],
                t_mean: of(big, |e| e.t_mean),
                run: jobs[k].name.clone(),
                x_d: of(big, |e| e.x_d),
                x_l: of(big, |e| e.x_l),
                width: of(big, Estimate::width),
                binder: (0..sizes.len()).map(|s| of(s, |e| e.binder)).collect(),
                mean_field: fl.coexistence(tm[k]),
            }
        })
        .collect();
    let (crossings, _) = critical_temperature(&tm, &table, &sizes, None);
    let tc = jackknife(&groups, &|out| {
        critical_temperature(&tm, &table, &sizes, out).1
    });
    let tc = tc.value.is_finite().then_some(tc);
    // The fits' T_c: the one given, or the crossings' (with the same group left out).
    let fit_tc = |out: Option<usize>| {
        given_tc.unwrap_or_else(|| critical_temperature(&tm, &table, &sizes, out).1)
    };
    let centre = given_tc.or(tc.map(|t| t.value));
    let window = centre.map(|tc| {
        fit.unwrap_or_else(|| {
            let below: Vec<f64> = tm.iter().map(|&t| tc - t).filter(|&d| d > 0.0).collect();
            [
                below.iter().copied().fold(f64::INFINITY, f64::min),
                below.iter().copied().fold(0.0, f64::max),
            ]
        })
    });
    let beta = window.map(|w| {
        jackknife(&groups, &|out| {
            let tc = fit_tc(out);
            let widths: Vec<f64> = per_temperature(&table, big, out)
                .iter()
                .map(|e| e.map_or(f64::NAN, |e| e.width()))
                .collect();
            fit_beta(&tm, &widths, tc, w)
        })
    });
    let ends: Vec<f64> = crossings.iter().map(|c| c.2).collect();
    let beta_at_spread = window
        .filter(|_| ends.len() >= 2 && given_tc.is_none())
        .map(|w| {
            let widths: Vec<f64> = rows.iter().map(|r| r.width.value).collect();
            let lo = ends.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = ends.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (fit_beta(&tm, &widths, lo, w), fit_beta(&tm, &widths, hi, w))
        });
    Study {
        sizes,
        rows,
        crossings,
        tc,
        given_tc,
        beta: beta.filter(|b| b.value.is_finite()),
        window,
        beta_at_spread,
        done: Vec::new(),
        wall_s: 0.0,
        ranks: 0,
        files: Vec::new(),
    }
}

/// `critical.csv`: one row per temperature.
pub fn csv_text(study: &Study) -> String {
    let mut s = String::from(
        "T_start,T,T_err,x_l,x_l_err,x_d,x_d_err,width,width_err,mean_field_x_d,mean_field_x_l",
    );
    for l in &study.sizes {
        write!(s, ",binder_{l},binder_{l}_err").unwrap();
    }
    s.push('\n');
    for r in &study.rows {
        let (md, ml) = r.mean_field.map_or((f64::NAN, f64::NAN), |m| m);
        let mut cells = vec![fmt_f64(r.t)];
        for v in [r.t_mean, r.x_l, r.x_d, r.width] {
            cells.push(cell(Some(v.value)));
            cells.push(cell(Some(v.error)));
        }
        cells.push(cell(Some(md)));
        cells.push(cell(Some(ml)));
        for b in &r.binder {
            cells.push(cell(Some(b.value)));
            cells.push(cell(Some(b.error)));
        }
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

fn pm(v: WithError) -> String {
    if v.error.is_finite() {
        format!("{:.4} ± {:.4}", v.value, v.error)
    } else {
        format!("{:.4}", v.value)
    }
}

/// `critical.md`: the command, the fitted `T_c` and `beta`, `beta_eff`, the table.
fn markdown(scene: &ValidScene, study: &Study, opts: &CriticalOptions) -> String {
    let sc = scene.scene();
    let mut md = String::from("# Block analysis: coexistence and T_c with fluctuations\n\n");
    writeln!(md, "Written by `{}`.\n", opts.batch.command).unwrap();
    let method = match opts.method {
        CriticalMethod::Sample => format!("`demix sample` ({})", opts.sample_flags.join(" ")),
        CriticalMethod::Dynamics => format!(
            "`demix run` (`{:?}`, averaged from t = {})",
            sc.solver.method,
            sc.run.average_from.map_or(String::new(), fmt_f64)
        ),
    };
    let lat = scene.lattice();
    writeln!(
        md,
        "Scene `{}`: {}D, {}^{} particles, k_B = {}, x = {}; each temperature by {method}. \
         Block sizes l = {:?}; coexistence from the largest. Errors: jackknife over {} to {} \
         groups of consecutive time blocks, the same group left out at every temperature.\n",
        sc.name,
        lat.dim,
        lat.n,
        lat.dim,
        fmt_f64(sc.fluctuations.k_b),
        fmt_f64(sc.initial.mass_fraction),
        study.sizes,
        GROUPS,
        2 * GROUPS
    )
    .unwrap();
    findings(&mut md, scene, study);
    table(&mut md, study);
    if let Some(tc) = study.fit_tc() {
        md.push_str("\n## Effective exponent\n\nbeta_eff = d ln(width) / d ln(T_c - T) by centred differences over the temperatures below T_c:\n\n| T_c - T | beta_eff |\n|---|---|\n");
        for (a, b) in beta_eff(study, tc) {
            writeln!(md, "| {a:.4} | {b:.3} |").unwrap();
        }
    }
    writeln!(
        md,
        "\nCost: the children took {} s of wall time in all, on this study's machine. {}",
        crate::app::report::figures::sig(study.wall_s, 3),
        ranks_text(study.ranks)
    )
    .unwrap();
    md.push_str("\nPictures: `coexistence.png` (the peaks of P_l against the van der Waals curve), `cumulants.png` (U_l against T), `beta_eff.png` (with two effective exponents or more).\n");
    md
}

/// The findings of `study` in `md`: T_c with its crossings (and their spread when it
/// exceeds the error), and beta over its window.
fn findings(md: &mut String, scene: &ValidScene, study: &Study) {
    match study.tc {
        Some(tc) => writeln!(
            md,
            "**T_c(k_B) = {}** from the cumulant crossings ({}); the mean-field (van der Waals) \
             T_c is {}.\n",
            pm(tc),
            study
                .crossings
                .iter()
                .map(|(a, b, t)| format!("l = {a} and {b} at {t:.4}"))
                .collect::<Vec<_>>()
                .join(", "),
            fmt_f64(scene.fluid().critical_temperature())
        )
        .unwrap(),
        None => md.push_str(
            "**No T_c**: the cumulants of consecutive block sizes do not cross between the \
             temperatures run; widen the range around the expected T_c.\n\n",
        ),
    }
    let ts: Vec<f64> = study.crossings.iter().map(|c| c.2).collect();
    if let (Some(tc), true) = (study.tc, ts.len() >= 2) {
        let (lo, hi) = ts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| {
                (a.min(t), b.max(t))
            });
        if hi - lo > 2.0 * tc.error {
            writeln!(
                md,
                "The pairs' crossings spread over {:.4} (from {lo:.4} to {hi:.4}), more than \
                 twice T_c's statistical error: a systematic error (corrections to scaling \
                 for the small blocks, the box's fixed total composition for the large \
                 ones), not in the error above.\n",
                hi - lo
            )
            .unwrap();
        }
    }
    if let (Some(b), Some(w)) = (study.beta, study.window) {
        writeln!(
            md,
            "**beta = {}**, fitted to ln(width) against ln(T_c - T) for T_c - T in [{:.4}, \
             {:.4}]{} (mean field: 1/2; 2D Ising: 1/8; 3D Ising: 0.326).\n",
            pm(b),
            w[0],
            w[1],
            study.given_tc.map_or(String::new(), |t| format!(
                " with T_c = {} given by --tc, not the crossings (its error is not in beta's)",
                fmt_f64(t)
            ))
        )
        .unwrap();
        if let Some((lo, hi)) = study.beta_at_spread {
            writeln!(
                md,
                "With T_c at the lowest and at the highest of the pairs' crossings instead, \
                 over the same window: beta = {lo:.4} and {hi:.4}.\n"
            )
            .unwrap();
        }
    }
}

/// The table of `study`'s rows in `md`: per temperature, the coexistence, the width and
/// every block size's cumulant, each with its error.
fn table(md: &mut String, study: &Study) {
    md.push_str("| T start | T | x_d | x_l | width | mean-field width |");
    for l in &study.sizes {
        write!(md, " U_{l} |").unwrap();
    }
    md.push_str("\n|---|---|---|---|---|---|");
    md.push_str(&"---|".repeat(study.sizes.len()));
    md.push('\n');
    for r in &study.rows {
        let mf = r
            .mean_field
            .map_or("-".into(), |(d, l)| format!("{:.4}", l - d));
        write!(
            md,
            "| {} | {} | {} | {} | {} | {mf} |",
            fmt_f64(r.t),
            pm(r.t_mean),
            pm(r.x_d),
            pm(r.x_l),
            pm(r.width)
        )
        .unwrap();
        for b in &r.binder {
            write!(md, " {} |", pm(*b)).unwrap();
        }
        md.push('\n');
    }
}

/// `(T_c - T, beta_eff)` at the temperatures below `tc` with a neighbour on each side
/// ([`effective_exponents`]: centred differences of `ln(width)` against `ln(T_c - T)`).
fn beta_eff(study: &Study, tc: f64) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = (study.rows.iter())
        .map(|r| (tc - r.t_mean.value, r.width.value))
        .filter(|&(d, w)| d > 0.0 && w > 0.0)
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (d, w): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
    effective_exponents(&d, &w)
}

/// Draws the pictures (when the texts changed or a picture is missing): their names and
/// whether each holds anything.
fn draw(
    dir: &Path,
    scene: &ValidScene,
    study: &Study,
    wrote: bool,
) -> Result<Vec<(&'static str, bool)>, Error> {
    let mut out = Vec::new();
    let title = scene.scene().name.clone();
    // Coexistence: the measured peaks and the mean-field curve.
    let path = dir.join("coexistence.png");
    if wrote || !path.exists() {
        let fl = scene.fluid();
        let tc = fl.critical_temperature();
        let t_lo = (study.rows.iter().map(|r| r.t_mean.value))
            .fold(tc, f64::min)
            .min(0.95 * tc);
        let curve: Vec<(f64, f64, f64)> = (0..=200)
            .filter_map(|k| {
                let t = t_lo + (tc - t_lo) * k as f64 / 200.0;
                fl.coexistence(t).map(|(d, l)| (t, d, l))
            })
            .collect();
        let series = vec![
            Series::line(
                "van der Waals x_d",
                curve.iter().map(|c| (c.1, c.0)).collect(),
            ),
            Series::line(
                "van der Waals x_l",
                curve.iter().map(|c| (c.2, c.0)).collect(),
            ),
            Series::markers(
                "x_d (peak of P_l)",
                study
                    .rows
                    .iter()
                    .map(|r| (r.x_d.value, r.t_mean.value))
                    .collect(),
            ),
            Series::markers(
                "x_l (peak of P_l)",
                study
                    .rows
                    .iter()
                    .map(|r| (r.x_l.value, r.t_mean.value))
                    .collect(),
            ),
        ];
        let t = format!("{title}: coexistence with fluctuations");
        plot(
            &path,
            &Frame::new(&t, Axis::linear("x"), Axis::linear("T")),
            &series,
        )?;
    }
    out.push(("coexistence.png", true));
    let path = dir.join("cumulants.png");
    if wrote || !path.exists() {
        let series: Vec<Series> = (study.sizes.iter().enumerate())
            .map(|(s, l)| {
                let pts = study
                    .rows
                    .iter()
                    .filter(|r| r.binder[s].value.is_finite())
                    .map(|r| (r.t_mean.value, r.binder[s].value))
                    .collect();
                Series::markers(format!("U_{l}"), pts)
            })
            .collect();
        let t = format!("{title}: Binder cumulants");
        plot(
            &path,
            &Frame::new(&t, Axis::linear("T"), Axis::linear("U_l")),
            &series,
        )?;
    }
    out.push(("cumulants.png", true));
    let path = dir.join("beta_eff.png");
    let pts = study.fit_tc().map_or(Vec::new(), |tc| beta_eff(study, tc));
    if pts.len() >= 2 && (wrote || !path.exists()) {
        let t = format!("{title}: effective exponent");
        let series = [
            Series::markers("beta_eff", pts.clone()),
            Series::line("mean field 1/2", pts.iter().map(|p| (p.0, 0.5)).collect()),
        ];
        let frame = Frame::new(&t, Axis::log("T_c - T"), Axis::linear("beta_eff"));
        plot(&path, &frame, &series)?;
    } else if pts.len() < 2 && path.exists() {
        // An earlier picture no longer holds: fewer than two effective exponents now.
        std::fs::remove_file(&path)
            .map_err(|e| Error::io(format!("removing {}", path.display()), e))?;
    }
    out.push(("beta_eff.png", path.exists()));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossings_are_interpolated_between_the_temperatures_run() {
        let t = [0.8, 0.9, 1.0];
        let c = crossings(&t, &[0.6, 0.5, 0.2], &[0.5, 0.4, 0.3]);
        assert_eq!(c.len(), 1);
        assert!((c[0] - (0.9 + 0.1 * 0.1 / 0.2)).abs() < 1e-12);
        assert!(crossings(&t, &[0.6, 0.5, 0.4], &[0.5, 0.4, 0.3]).is_empty());
    }

    #[test]
    fn beta_is_the_slope_of_a_power_law() {
        let tc = 1.0;
        let t: Vec<f64> = (1..=6).map(|k| tc - 0.02 * k as f64).collect();
        let w: Vec<f64> = t.iter().map(|t| 1.7 * (tc - t).powf(0.125)).collect();
        let b = fit_beta(&t, &w, tc, [0.0, 1.0]);
        assert!((b - 0.125).abs() < 1e-12, "{b}");
        assert!(fit_beta(&t, &w, tc, [0.5, 1.0]).is_nan());
    }
}
