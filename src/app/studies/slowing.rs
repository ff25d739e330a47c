//! `demix relaxation --sizes`: critical slowing down with fluctuations. The fluctuating
//! scene is run at one temperature (near `T_c(k_B)`, from `demix critical`) on boxes of
//! several sides `n` at the scene's spacing, each a child run `DIR/n-<n>/`
//! ([`batch`](crate::app::studies::batch)); each run's times (`run.t_end`, `run.average_from`) are
//! the scene's scaled by `(n / n_scene)^4`, the mean-field `z`, so every size spans about
//! as many relaxation times in as many outputs. From each run's equilibrium window
//! (`modes.csv`: the slowest lattice modes' composition amplitudes) the integrated
//! autocorrelation time `tau(n)` with its jackknife error ([`integrated_time`]); then
//! `tau ~ L^z` fitted with the errors ([`fit_line_weighted`]). Beside it, the mean-field
//! (deterministic, linearised) relaxation time of the same mode at the mean-field `T_c`:
//! `1 / |lambda|` of the slower eigenvalue of its 2x2 symbol ([`mode_symbol`]), and its `z`.
//! Written into `DIR`:
//!
//! - `slowing.csv`: one row per size (see [`csv_text`]);
//! - `slowing.md`: the command, what each child ran, the table, both fits, the
//!   references (model B in 2D: `z = 4 - eta = 3.75`; mean field: 4);
//! - `slowing.png`: `tau` against `L`, log-log, measured and mean-field.

use crate::app::report::figures::{log_ticks, sig};
use crate::app::studies::batch::{
    children_wall_s, ranks_text, write_texts, Batch, BatchOptions, Done, Job,
};
use crate::error::{Error, SceneError};
use crate::integrate::stability::mode_symbol;
use crate::io::equilibrium::{BLOCKS_FILE, MODES_HEADER};
use crate::io::plot::{plot, Axis, Frame, Series};
use crate::number::{cell, fmt_f64};
use crate::physics::blocks::{BlockSums, Replicates, WithError, GROUPS};
use crate::scene::{Outputs, Spacing, ValidScene};
use crate::stats::{
    fit_line_weighted, fit_power_law, integrated_time, IntegratedTime, LineFit, WeightedFit,
    SOKAL_WINDOW,
};
use std::fmt::Write as _;
use std::path::Path;

/// The mean-field dynamic exponent the children's times are scaled by.
pub const TIME_SCALING: f64 = 4.0;

/// Groups of time origins of `tau`'s jackknife.
pub const TAU_GROUPS: usize = 16;

/// What `demix relaxation --sizes` is asked.
pub struct SlowingOptions {
    /// The box sides, in particles, each a child `n-<n>`.
    pub sizes: Vec<usize>,
    /// The initial temperature of every child.
    pub temperature: f64,
    /// The study directory and how its runs are run.
    pub batch: BatchOptions,
}

/// One box side's run and its slowest mode's relaxation time.
#[derive(Clone, Debug)]
pub struct SizePoint {
    /// Particles per side.
    pub n: usize,
    /// The box side `L`.
    pub side: f64,
    /// The run directory's name.
    pub run: String,
    /// The run's end time and the start of its window (the scene's, scaled).
    pub t_end: f64,
    /// See `t_end`.
    pub average_from: f64,
    /// The window's mean temperature, with its jackknife error.
    pub t_mean: Option<WithError>,
    /// The integrated autocorrelation time of the slowest modes' `x` (`None`: the window
    /// is too short for Sokal's window).
    pub tau: Option<IntegratedTime>,
    /// The time between the window's outputs.
    pub dt: f64,
    /// The deterministic linearised relaxation time of the slowest mode at the mean-field
    /// `T_c` (`None` if that mode does not decay there).
    pub tau_mean_field: Option<f64>,
}

/// What [`study`] found.
pub struct Study {
    /// The initial temperature of every child.
    pub temperature: f64,
    /// One point per size, in increasing size.
    pub points: Vec<SizePoint>,
    /// How each run was brought to completion.
    pub done: Vec<Done>,
    /// `ln tau` against `ln L` weighted by the errors, over the sizes with a `tau`.
    pub z: Option<WeightedFit>,
    /// The same for the mean-field times.
    pub z_mean_field: Option<LineFit>,
    /// The children's wall seconds, summed ([`children_wall_s`]).
    pub wall_s: f64,
    /// The MPI ranks the children ran on ([`Batch::ranks_used`]).
    pub ranks: usize,
    /// The files written (or found up to date).
    pub files: Vec<String>,
}

/// The scene's side `n` and spacing.
fn spacing(scene: &ValidScene) -> (usize, f64) {
    let lat = scene.lattice();
    (lat.n, lat.side / lat.n as f64)
}

/// The times of the child of side `n`: `(t_end, average_from)`.
fn times(scene: &ValidScene, n: usize) -> (f64, f64) {
    let sc = scene.scene();
    let f = (n as f64 / spacing(scene).0 as f64).powf(TIME_SCALING);
    (sc.run.t_end * f, sc.run.average_from.unwrap_or(0.0) * f)
}

/// The child run of side `n`.
fn job(scene: &ValidScene, n: usize, t: f64) -> Job {
    let (t_end, from) = times(scene, n);
    Job {
        name: format!("n-{n}"),
        sets: vec![
            format!("lattice.particles_per_side={n}"),
            format!("lattice.box={}", fmt_f64(spacing(scene).1 * n as f64)),
            format!("run.t_end={}", fmt_f64(t_end)),
            format!("run.average_from={}", fmt_f64(from)),
            format!("initial.temperature={}", fmt_f64(t)),
        ],
    }
}

/// Checks the scene (fluctuations on, an equilibrium window, linear outputs) and the
/// options (three sizes or more, each even, at least 8 and none repeated; a temperature above
/// 0; jobs).
pub fn check_options(scene: &ValidScene, opts: &SlowingOptions) -> Result<(), SceneError> {
    let sc = scene.scene();
    if !(sc.fluctuations.k_b > 0.0) {
        return Err(SceneError::new(
            "fluctuations.k_B",
            fmt_f64(sc.fluctuations.k_b),
            "> 0: critical slowing down with --sizes measures the fluctuating dynamics at \
             equilibrium (without noise, `demix relaxation --temperatures` measures the \
             deterministic relaxation)",
        ));
    }
    if sc.run.average_from.is_none() {
        return Err(SceneError::new(
            "run.average_from",
            "(unset)",
            "the start of each run's equilibrium window, where the modes' series begin \
             (scaled with the run's times)",
        ));
    }
    if !matches!(sc.run.outputs, Outputs::Count(_)) || sc.run.spacing != Spacing::Linear {
        return Err(SceneError::new(
            "run.spacing",
            format!("{:?}", sc.run.spacing).to_lowercase(),
            "linear, with `run.outputs` a count: the autocorrelation needs equally spaced \
             outputs, scaled with the run's times",
        ));
    }
    if opts.sizes.len() < 3 {
        return Err(SceneError::new(
            "--sizes",
            opts.sizes
                .iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(","),
            "three box sides or more (particles per side), comma-separated, for z with an \
             error",
        ));
    }
    for (k, &n) in opts.sizes.iter().enumerate() {
        let key = format!("--sizes[{k}]");
        if n < 8 || n % 2 != 0 {
            return Err(SceneError::new(
                &key,
                n.to_string(),
                "an even number >= 8 of particles per side (the mean temperature comes from \
                 blocks of 2)",
            ));
        }
        if opts.sizes[..k].contains(&n) {
            return Err(SceneError::new(
                &key,
                n.to_string(),
                "a size not given before",
            ));
        }
    }
    let t = opts.temperature;
    if !(t > 0.0 && t.is_finite()) {
        return Err(SceneError::new(
            "--temperatures",
            fmt_f64(t),
            "one temperature > 0 (near T_c(k_B), which `demix critical` measures)",
        ));
    }
    if opts.batch.jobs == 0 {
        return Err(SceneError::new("--jobs", "0", "a whole number >= 1"));
    }
    Ok(())
}

/// `slowing.csv`: `n,L,T,T_err,tau,tau_err,window,samples,dt,tau_mean_field,t_end,
/// average_from,run`; `tau`, `tau_err`, `window` empty where the series is too short.
pub fn csv_text(points: &[SizePoint]) -> String {
    let mut text = String::from(
        "n,L,T,T_err,tau,tau_err,window,samples,dt,tau_mean_field,t_end,average_from,run\n",
    );
    for p in points {
        let tau = p.tau.as_ref();
        let _ = writeln!(
            text,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            p.n,
            fmt_f64(p.side),
            cell(p.t_mean.map(|t| t.value)),
            cell(p.t_mean.map(|t| t.error)),
            cell(tau.map(|t| t.tau)),
            cell(tau.map(|t| t.error)),
            tau.map_or(String::new(), |t| t.window.to_string()),
            tau.map_or(String::new(), |t| t.samples.to_string()),
            cell(Some(p.dt)),
            cell(p.tau_mean_field),
            fmt_f64(p.t_end),
            fmt_f64(p.average_from),
            p.run
        );
    }
    text
}

/// The weighted power law `tau ~ L^z` over the points with a `tau`.
fn fit_z(points: &[SizePoint]) -> Option<WeightedFit> {
    let mut x = Vec::new();
    let mut y = Vec::new();
    let mut s = Vec::new();
    for p in points {
        if let Some(t) = p.tau.filter(|t| t.tau > 0.0) {
            x.push(p.side.ln());
            y.push(t.tau.ln());
            s.push(t.error / t.tau);
        }
    }
    fit_line_weighted(&x, &y, &s)
}

/// `slowing.md`.
pub fn markdown(scene: &ValidScene, study: &Study, command: &str) -> String {
    let sc = scene.scene();
    let lat = scene.lattice();
    let (n0, a) = spacing(scene);
    let mut md = String::from("# Critical slowing down with fluctuations\n\n");
    writeln!(md, "Written by `{command}`.\n").unwrap();
    writeln!(
        md,
        "Scene `{}`: {}D, spacing {}, k_B = {}, x = {}, q = {}, D = {}; each size a `demix run` \
         (`{:?}`, dt {}) from T = {} with the scene's times scaled by (n / {n0})^{}: the window \
         from `average_from` to `t_end`, {} outputs. `tau` is the integrated autocorrelation \
         time of the slowest modes' composition amplitudes (the {} modes of wavevector 2 pi / \
         L), summed to Sokal's window (c = {}); its error the jackknife over {} groups of \
         consecutive time origins. {} `tau_mean_field` is 1 / |lambda| of the slower eigenvalue of the \
         deterministic linearised dynamics of that mode at the mean-field T_c = {} (no noise, \
         no run).\n",
        sc.name,
        lat.dim,
        fmt_f64(a),
        fmt_f64(sc.fluctuations.k_b),
        fmt_f64(sc.initial.mass_fraction),
        fmt_f64(sc.surface_tension),
        fmt_f64(sc.transport.diffusion),
        sc.solver.method,
        sc.solver
            .dt
            .map_or("by the stability bound".into(), fmt_f64),
        fmt_f64(study.temperature),
        TIME_SCALING,
        match sc.run.outputs {
            Outputs::Count(c) => c,
            Outputs::Times(ref t) => t.len(),
        },
        2 * lat.dim,
        SOKAL_WINDOW,
        TAU_GROUPS,
        ranks_text(study.ranks),
        fmt_f64(scene.fluid().critical_temperature()),
    )
    .unwrap();
    match &study.z {
        Some(f) => writeln!(
            md,
            "**z = {} ± {}** from tau ~ L^z over L = {} ({} sizes; chi^2 per degree of freedom \
             {}). Model B in 2D: z = 4 - eta = 3.75; mean field: 4.\n",
            sig(f.line.slope, 4),
            sig(f.line.slope_stderr.unwrap_or(f64::NAN), 2),
            study
                .points
                .iter()
                .filter(|p| p.tau.is_some())
                .map(|p| fmt_f64(p.side))
                .collect::<Vec<_>>()
                .join(", "),
            f.line.points,
            f.chi2_per_dof.map_or("-".into(), |c| sig(c, 3)),
        )
        .unwrap(),
        None => md.push_str(
            "No z: fewer than two sizes have a relaxation time (a window shorter than Sokal's \
             needs; lengthen `run.t_end`).\n\n",
        ),
    }
    if let Some(f) = &study.z_mean_field {
        writeln!(
            md,
            "Mean field (the deterministic linearised dynamics at T = {}): z = {} over the \
             same sizes.\n",
            fmt_f64(scene.fluid().critical_temperature()),
            sig(f.slope, 4)
        )
        .unwrap();
    }
    md.push_str(
        "| n | L | T | tau | tau / mean field | window (outputs) | samples | output dt |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for p in &study.points {
        let pm = |v: f64, e: f64| format!("{} ± {}", sig(v, 5), sig(e, 2));
        let tau = p.tau.map_or("- (too short)".into(), |t| pm(t.tau, t.error));
        let ratio = p
            .tau
            .zip(p.tau_mean_field)
            .map_or("-".into(), |(t, m)| sig(t.tau / m, 3));
        writeln!(
            md,
            "| {} | {} | {} | {tau} | {ratio} | {} | {} | {} |",
            p.n,
            fmt_f64(p.side),
            p.t_mean.map_or("-".into(), |t| pm(t.value, t.error)),
            p.tau.map_or("-".into(), |t| t.window.to_string()),
            p.tau.map_or("-".into(), |t| t.samples.to_string()),
            sig(p.dt, 4),
        )
        .unwrap();
    }
    writeln!(
        md,
        "\nCost: the children's integrators took {} s of wall time in all, on this study's \
         machine.",
        sig(study.wall_s, 3)
    )
    .unwrap();
    md.push_str("\nPicture: `slowing.png` (tau against L, measured and mean-field).\n");
    md
}

/// Per output, the slowest modes' `x` amplitudes `[re, im]`.
type ModeSeries = Vec<Vec<[f64; 2]>>;

/// The slowest modes' `x` amplitudes of `modes.csv` in `dir`, per output, and the time
/// between outputs (an error unless they are equally spaced).
fn read_modes(dir: &Path) -> Result<(ModeSeries, f64), Error> {
    let path = dir.join("modes.csv");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| Error::io(format!("reading {}", path.display()), e))?;
    let bad = |what: String| {
        let e = std::io::Error::new(std::io::ErrorKind::InvalidData, what);
        Error::io(format!("reading {}", path.display()), e)
    };
    let mut lines = text.lines();
    if lines.next() != Some(MODES_HEADER) {
        return Err(bad(format!("not the header {MODES_HEADER}")));
    }
    let mut times: Vec<f64> = Vec::new();
    let mut series: ModeSeries = Vec::new();
    for (k, line) in lines.enumerate() {
        let f: Vec<f64> = line
            .split(',')
            .map(|v| v.parse().unwrap_or(f64::NAN))
            .collect();
        if f.len() < 7 || f.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!("row {} is not 9 numbers: {line}", k + 2)));
        }
        if times.last() != Some(&f[0]) {
            times.push(f[0]);
            series.push(Vec::new());
        }
        series.last_mut().expect("pushed").push([f[5], f[6]]);
    }
    let dt = if times.len() > 1 {
        (times[times.len() - 1] - times[0]) / (times.len() - 1) as f64
    } else {
        f64::NAN
    };
    let uneven = times
        .windows(2)
        .any(|w| ((w[1] - w[0]) - dt).abs() > 1e-9 * dt.abs().max(1.0));
    if uneven {
        return Err(bad("outputs not equally spaced".into()));
    }
    Ok((series, dt))
}

/// The window's mean temperature from the block sums in `dir`.
fn mean_temperature(dir: &Path) -> Result<Option<WithError>, Error> {
    let path = dir.join(BLOCKS_FILE);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| Error::io(format!("reading {}", path.display()), e))?;
    let sums: BlockSums = serde_json::from_str(&text).map_err(|e| {
        let e = std::io::Error::new(std::io::ErrorKind::InvalidData, e);
        Error::io(format!("reading {}", path.display()), e)
    })?;
    Ok(sums.sizes.first().map(|s| {
        let groups: Vec<usize> = (0..2 * GROUPS)
            .filter(|&g| s.groups.get(g).is_some_and(|g| g.samples > 0))
            .collect();
        Replicates::of(s, &groups).jackknife(|e| e.t_mean)
    }))
}

/// The deterministic relaxation time of the slowest mode of the child scene `child` at
/// the mean-field `T_c`.
fn tau_mean_field(child: &ValidScene) -> Option<f64> {
    let p = child.physics();
    let x = child.scene().initial.mass_fraction;
    let u = p.fluid.energy(x, p.fluid.critical_temperature());
    let l = mode_symbol(&p, x, u, [1, 0, 0]).ok()?;
    let tr = l[0][0] + l[1][1];
    let det = l[0][0] * l[1][1] - l[0][1] * l[1][0];
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    let slow = tr / 2.0 + disc;
    (slow < 0.0).then(|| -1.0 / slow)
}

fn draw(path: &Path, title: &str, study: &Study) -> Result<bool, Error> {
    let measured: Vec<(f64, f64)> = (study.points.iter())
        .filter_map(|p| p.tau.map(|t| (p.side, t.tau)))
        .collect();
    if measured.is_empty() {
        return Ok(false);
    }
    let mean_field: Vec<(f64, f64)> = (study.points.iter())
        .filter_map(|p| p.tau_mean_field.map(|t| (p.side, t)))
        .collect();
    let mut series = vec![Series::markers("tau (fluctuating, at T)", measured)];
    if let Some(f) = &study.z {
        let (x0, x1) = (
            study.points[0].side,
            study.points[study.points.len() - 1].side,
        );
        let at = |x: f64| (x, (f.line.intercept + f.line.slope * x.ln()).exp());
        series.push(Series::line(
            format!("tau ~ L^{}", sig(f.line.slope, 3)),
            vec![at(x0), at(x1)],
        ));
    }
    series.push(Series::line(
        "mean field at T_c (linear theory)",
        mean_field,
    ));
    let (mut lo, mut hi) = (f64::INFINITY, 0.0_f64);
    let (mut xl, mut xh) = (f64::INFINITY, 0.0_f64);
    for p in series.iter().flat_map(|s| s.points.iter()) {
        (lo, hi, xl, xh) = (lo.min(p.1), hi.max(p.1), xl.min(p.0), xh.max(p.0));
    }
    let mut frame = Frame::new(title, Axis::log("L"), Axis::log("tau"));
    frame.x.range = Some((xl / 1.5, xh * 1.5));
    frame.y.range = Some((lo / 3.0, hi * 3.0));
    frame.y_ticks = Some(&log_ticks);
    plot(path, &frame, &series)?;
    Ok(true)
}

/// Runs (or completes) the study, measures each size's relaxation time and writes the
/// outputs.
pub fn study(scene: &ValidScene, opts: &SlowingOptions) -> Result<Study, Error> {
    check_options(scene, opts)?;
    let varied = [
        "lattice.particles_per_side",
        "lattice.box",
        "run.t_end",
        "run.average_from",
        "initial.temperature",
        "initial.energy_per_molecule",
    ];
    let batch = Batch::of(&opts.batch, "slowing", scene, &varied);
    let mut sizes = opts.sizes.clone();
    sizes.sort_unstable();
    let jobs: Vec<Job> = sizes
        .iter()
        .map(|&n| job(scene, n, opts.temperature))
        .collect();
    // Every child's scene is valid before any runs.
    let children = jobs
        .iter()
        .map(|j| j.scene(scene))
        .collect::<Result<Vec<_>, _>>()?;
    let _lock = batch.prepare(&jobs)?;
    let done = batch.run(&jobs)?;
    let mut points = Vec::new();
    for ((job, &n), child) in jobs.iter().zip(&sizes).zip(&children) {
        let dir = batch.run_dir(job);
        let (series, dt) = read_modes(&dir)?;
        let (t_end, average_from) = times(scene, n);
        points.push(SizePoint {
            n,
            side: child.lattice().side,
            run: job.name.clone(),
            t_end,
            average_from,
            t_mean: mean_temperature(&dir)?,
            tau: integrated_time(&series, dt, TAU_GROUPS),
            dt,
            tau_mean_field: tau_mean_field(child),
        });
    }
    let (ls, mf): (Vec<f64>, Vec<f64>) = points
        .iter()
        .filter(|p| p.tau.is_some())
        .filter_map(|p| Some((p.side, p.tau_mean_field?)))
        .unzip();
    let mut study = Study {
        temperature: opts.temperature,
        z: fit_z(&points),
        z_mean_field: fit_power_law(&ls, &mf),
        points,
        done,
        wall_s: children_wall_s(&opts.batch.out, &jobs),
        ranks: batch.ranks_used(&jobs),
        files: Vec::new(),
    };
    let texts = [
        ("slowing.csv", csv_text(&study.points)),
        ("slowing.md", markdown(scene, &study, &opts.batch.command)),
    ];
    let wrote = write_texts(&opts.batch.out, &texts, opts.batch.force)?;
    study.files = texts.iter().map(|t| t.0.to_string()).collect();
    let png = opts.batch.out.join("slowing.png");
    if wrote || !png.exists() {
        let title = format!(
            "{}: relaxation time against the box side",
            scene.scene().name
        );
        if !draw(&png, &title, &study)? && png.exists() {
            std::fs::remove_file(&png)
                .map_err(|e| Error::io(format!("removing {}", png.display()), e))?;
        }
    }
    if png.exists() {
        study.files.push("slowing.png".into());
    }
    Ok(study)
}
