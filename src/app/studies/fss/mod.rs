//! `demix fss`: finite-size scaling to the universality class (MODEL.md section 11). Each
//! size `L` and bath temperature `T` is a child semigrand sampler
//! (`demix sample --ensemble semigrand`) in `L<L>-T-<T>`, at the scene's spacing (so `N0`
//! is the same at every size), run through the batch (resumable, `--jobs`). Each size's
//! chains are reweighted together in `T` ([`crate::reweight`], on the `x` field's energy
//! `H`), and each pair of sizes `(L, 2L)` gives its crossings and quotients
//! ([`analysis`]). Written: `fss.csv` (the curves), `fss.md` (the pairs, `T_c`, the
//! universal values), `fss.json` (the same for programs: `demix relaxation` and
//! `demix critical` read its `T_c` with `--tc DIR`), `fss_binder.png`, `fss_xi.png`,
//! `fss_collapse.png`.

pub mod analysis;

use crate::app::sample::semigrand::{read_series, GROUPS};
use crate::app::studies::batch::{
    children_wall_s, write_texts, Batch, BatchOptions, ChildKind, Job,
};
use crate::error::{Error, SceneError};
use crate::io::plot::{plot, Axis, Frame, Series};
use crate::number::fmt_f64;
use crate::reweight::{Chain, Estimate, Reweighting};
use crate::scene::ValidScene;
use analysis::{extrapolate, pair, Pair, Size, QUANTITIES};
use std::fmt::Write;
use std::path::Path;

/// Options of `demix fss`.
#[derive(Clone, Debug)]
pub struct FssOptions {
    /// The study directory and how its children run.
    pub batch: BatchOptions,
    /// Particles a side, each at least 4.
    pub sizes: Vec<usize>,
    /// Bath temperatures, at least two.
    pub temperatures: Vec<f64>,
    /// The children's sampler flags (`--sweeps`, `--burn-in`, `--every`).
    pub sample_flags: Vec<String>,
}

/// What `demix fss` measured.
pub struct Fss {
    /// Each size's reweighting.
    pub sizes: Vec<Size>,
    /// Each pair `(L, 2L)` (sizes a factor 2 apart; else consecutive sizes).
    pub pairs: Vec<Pair>,
    /// `T_c` extrapolated in `1 / L` from the pairs' `xi` crossings.
    pub tc: Option<Estimate>,
    /// The children's wall seconds, summed.
    pub wall_s: f64,
    /// The files written.
    pub files: Vec<String>,
}

/// Points of each curve in `fss.csv` and the pictures.
const CURVE_POINTS: usize = 41;

fn check(scene: &ValidScene, opts: &FssOptions) -> Result<(), Error> {
    if !(scene.thermal().k_b > 0.0) {
        return Err(SceneError::new(
            "fluctuations.k_B",
            fmt_f64(scene.thermal().k_b),
            "> 0 for demix fss",
        )
        .into());
    }
    if opts.sizes.len() < 2 {
        return Err(
            SceneError::new("--sizes", format!("{:?}", opts.sizes), "at least two sizes").into(),
        );
    }
    if let Some(s) = opts.sizes.iter().find(|&&s| s < 4) {
        return Err(SceneError::new("--sizes", s.to_string(), "each at least 4").into());
    }
    if opts.temperatures.len() < 2 {
        return Err(SceneError::new(
            "--temperatures",
            format!("{:?}", opts.temperatures),
            "at least two bath temperatures (the reweighting joins them)",
        )
        .into());
    }
    if let Some(t) = opts
        .temperatures
        .iter()
        .find(|t| !(**t > 0.0 && t.is_finite()))
    {
        return Err(SceneError::new("--temperatures", fmt_f64(*t), "each > 0 and finite").into());
    }
    if opts.batch.ranks > 1 {
        return Err(SceneError::new(
            "--ranks",
            opts.batch.ranks.to_string(),
            "1: the semigrand sampler runs on one process (its threads: cores / --jobs)",
        )
        .into());
    }
    Ok(())
}

/// The job of size `side` at `t`: the scene at the same spacing, `side` a side.
fn job(scene: &ValidScene, side: usize, t: f64) -> Job {
    let lat = scene.lattice();
    let boxed = lat.side / lat.n as f64 * side as f64;
    Job {
        name: format!("L{side}-T-{}", fmt_f64(t)),
        sets: vec![
            format!("lattice.particles_per_side={side}"),
            format!("lattice.box={}", fmt_f64(boxed)),
            format!("initial.temperature={}", fmt_f64(t)),
        ],
    }
}

/// Runs (or resumes) the children and analyses them.
pub fn study(scene: &ValidScene, opts: &FssOptions) -> Result<Fss, Error> {
    check(scene, opts)?;
    let varied = [
        "initial.temperature",
        "lattice.particles_per_side",
        "lattice.box",
    ];
    let mut batch = Batch::of(&opts.batch, "fss", scene, &varied);
    let mut flags = vec!["--ensemble=semigrand".to_string()];
    flags.extend(opts.sample_flags.iter().cloned());
    batch.child = ChildKind::Sample(flags);
    let mut sizes = opts.sizes.clone();
    sizes.sort_unstable();
    sizes.dedup();
    let mut temps = opts.temperatures.clone();
    temps.sort_by(f64::total_cmp);
    temps.dedup();
    let jobs: Vec<Job> = (sizes.iter())
        .flat_map(|&l| temps.iter().map(move |&t| (l, t)))
        .map(|(l, t)| job(scene, l, t))
        .collect();
    let _lock = batch.prepare(&jobs)?;
    batch.run(&jobs)?;
    let k_b = scene.thermal().k_b;
    let dim = scene.lattice().dim;
    let mut per_size = Vec::new();
    for &l in &sizes {
        let mut chains = Vec::new();
        for &t in &temps {
            let rows = read_series(&batch.run_dir(&job(scene, l, t)).join("series.csv"))?;
            let col = |c: usize| rows.iter().map(|r| r[c]).collect::<Vec<f64>>();
            chains.push(Chain {
                temperature: t,
                energy: col(6),
                observables: vec![col(2), col(3), col(4), col(7)],
            });
        }
        let rw = Reweighting::new(chains, k_b, GROUPS).map_err(|e| {
            let e = std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string());
            Error::io(format!("reweighting the size {l} chains"), e)
        })?;
        per_size.push(Size {
            side: l,
            particles: l.pow(dim as u32),
            k_b,
            rw,
        });
    }
    let range = (temps[0], temps[temps.len() - 1]);
    let pairs: Vec<Pair> = (0..per_size.len())
        .flat_map(|a| {
            // Each size with the next (L, 2L) when the sizes double.
            (a + 1..per_size.len()).take(1).map(move |b| (a, b))
        })
        .map(|(a, b)| pair(&per_size[a], &per_size[b], range))
        .collect();
    let tc = extrapolate(&pairs);
    let mut fss = Fss {
        sizes: per_size,
        pairs,
        tc,
        wall_s: children_wall_s(&opts.batch.out, &jobs),
        files: Vec::new(),
    };
    let texts = [
        ("fss.csv", csv_text(&fss, range)),
        ("fss.md", markdown(scene, &fss, opts, range)),
        ("fss.json", json_text(scene, &fss, &temps)),
    ];
    let wrote = write_texts(&opts.batch.out, &texts, opts.batch.force)?;
    fss.files = texts.iter().map(|t| t.0.to_string()).collect();
    if wrote || !opts.batch.out.join("fss_binder.png").exists() {
        draw(&opts.batch.out, scene, &fss, range)?;
        fss.files
            .extend(["fss_binder.png", "fss_xi.png", "fss_collapse.png"].map(String::from));
    }
    Ok(fss)
}

/// The isolated system's mean particle temperature at the bath's `T_c`, with its error:
/// `T_c (1 + 2 k_B / (N0 D))`, the mean of each `T_i`'s Gamma law (MODEL.md section 11).
fn particle_tc(scene: &ValidScene, tc: Estimate) -> Estimate {
    let f = scene.fluid();
    let factor = 1.0 + 2.0 * scene.thermal().k_b / (f.n_mol() * f.dim() as f64);
    Estimate {
        value: tc.value * factor,
        error: tc.error * factor,
    }
}

/// `fss.json`: the scene's parameters that fix `T_c`, the pairs and `T_c` (bath, and the
/// isolated system's mean particle temperature there).
fn json_text(scene: &ValidScene, fss: &Fss, temps: &[f64]) -> String {
    let f = scene.fluid();
    let v = serde_json::json!({
        "scene": scene.scene().name,
        "dim": scene.lattice().dim,
        "k_b": scene.thermal().k_b,
        "n_mol": f.n_mol(),
        "surface_tension": scene.scene().surface_tension,
        "sizes": fss.sizes.iter().map(|s| s.side).collect::<Vec<_>>(),
        "temperatures": temps,
        "pairs": fss.pairs,
        "tc": fss.tc,
        "tc_particles": fss.tc.map(|t| particle_tc(scene, t)),
        "wall_s": fss.wall_s,
    });
    serde_json::to_string_pretty(&v).expect("plain values") + "\n"
}

/// The critical temperature `--tc` names, in the particles' temperature (that of
/// `initial.temperature` and of an isolated run): a number, or an `fss` directory (or its
/// `fss.json`), whose `T_c` is taken as the isolated system's mean particle temperature
/// there. Refused, naming `--tc`, when the file is missing, has no `T_c`, or was measured
/// for another `k_B`, dimension or `N0` than `scene`'s.
pub fn measured_tc(arg: &str, scene: &ValidScene) -> Result<f64, Error> {
    if let Ok(t) = arg.parse::<f64>() {
        if t > 0.0 && t.is_finite() {
            return Ok(t);
        }
        return Err(SceneError::new("--tc", arg, "> 0 and finite, or an fss directory").into());
    }
    let path = Path::new(arg);
    let file = if path.is_dir() {
        path.join("fss.json")
    } else {
        path.to_path_buf()
    };
    let refuse = |why: String| -> Error { SceneError::new("--tc", arg, why).into() };
    let text = std::fs::read_to_string(&file).map_err(|e| {
        refuse(format!(
            "a number or an fss directory ({}: {e})",
            file.display()
        ))
    })?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        refuse(format!(
            "the fss.json of demix fss ({}: {e})",
            file.display()
        ))
    })?;
    let f = scene.fluid();
    let same = |key: &str, want: f64| {
        let got = v[key].as_f64().unwrap_or(f64::NAN);
        if (got - want).abs() <= 1e-12 * want.abs().max(1.0) {
            Ok(())
        } else {
            Err(refuse(format!(
                "T_c measured with the scene's {key} = {} ({} has {key} = {})",
                fmt_f64(want),
                file.display(),
                fmt_f64(got)
            )))
        }
    };
    same("k_b", scene.thermal().k_b)?;
    same("dim", scene.lattice().dim as f64)?;
    same("n_mol", f.n_mol())?;
    match v["tc_particles"]["value"].as_f64() {
        Some(t) if t > 0.0 => Ok(t),
        _ => Err(refuse(format!(
            "an fss study with a T_c ({} has none)",
            file.display()
        ))),
    }
}

/// The temperatures of the curves.
fn grid((lo, hi): (f64, f64)) -> Vec<f64> {
    (0..CURVE_POINTS)
        .map(|k| lo + (hi - lo) * k as f64 / (CURVE_POINTS - 1) as f64)
        .collect()
}

/// `fss.csv`: per size and temperature every quantity and its error.
pub fn csv_text(fss: &Fss, range: (f64, f64)) -> String {
    let mut s = String::from("L,T");
    for q in QUANTITIES {
        write!(s, ",{q},{q}_err").unwrap();
    }
    s.push('\n');
    for size in &fss.sizes {
        for t in grid(range) {
            write!(s, "{},{}", size.side, fmt_f64(t)).unwrap();
            for e in size.estimates(t) {
                write!(s, ",{},{}", fmt_f64(e.value), fmt_f64(e.error)).unwrap();
            }
            s.push('\n');
        }
    }
    s
}

/// `value ± error` to the error's two significant digits (`-` for no value): the tables of
/// `fss.md` and of the crossover report.
pub fn pm(e: &Estimate) -> String {
    if !e.value.is_finite() {
        return "-".into();
    }
    if !(e.error > 0.0) {
        return format!("{:.5}", e.value);
    }
    let digits = (1 - e.error.log10().floor() as i32).max(0) as usize;
    format!("{:.*} ± {:.*}", digits, e.value, digits, e.error)
}

/// How many errors `e` lies from `v`.
fn sigmas(e: &Estimate, v: f64) -> String {
    if e.value.is_finite() && e.error > 0.0 {
        format!("{:.1}", (e.value - v).abs() / e.error)
    } else {
        "-".into()
    }
}

/// `fss.md`.
fn markdown(scene: &ValidScene, fss: &Fss, opts: &FssOptions, range: (f64, f64)) -> String {
    let sc = scene.scene();
    let dim = scene.lattice().dim;
    let mut md = String::from("# Finite-size scaling in the semigrand ensemble\n\n");
    writeln!(md, "Written by `{}`.\n", opts.batch.command).unwrap();
    writeln!(
        md,
        "Scene `{}`: {dim}D, k_B = {}, surface tension {}, at the scene's spacing; sizes {:?}; \
         bath temperatures {} to {} ({} of them), each a child `demix sample --ensemble semigrand {}`. \
         Each size's chains are joined by multiple-histogram reweighting in T on the x field's \
         energy H; errors are jackknife over {GROUPS} groups of consecutive sweeps of every chain, \
         the two sizes of a pair added in quadrature. Children's wall time: {:.0} s.\n",
        sc.name,
        fmt_f64(sc.fluctuations.k_b),
        fmt_f64(sc.surface_tension),
        fss.sizes.iter().map(|s| s.side).collect::<Vec<_>>(),
        fmt_f64(range.0),
        fmt_f64(range.1),
        opts.temperatures.len(),
        opts.sample_flags.join(" "),
        fss.wall_s
    )
    .unwrap();
    // The universal values: 2D or 3D Ising, and mean field (MODEL.md section 11).
    let (u_i, xi_i, b_i, g_i, nu_i) = if dim == 2 {
        (0.61069, 0.9050, 0.125, 1.75, 1.0)
    } else {
        (0.4655, 0.6431, 0.5181, 1.9637, 1.0 / 0.63)
    };
    let (u_mf, b_mf, g_mf) = (0.2705, dim as f64 / 4.0, dim as f64 / 2.0);
    md.push_str("## Pairs of sizes\n\n");
    md.push_str(
        "| L, L' | T at U crossing | U* | T at xi/L crossing | xi/L* | gamma/nu | beta/nu | 1/nu |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for p in &fss.pairs {
        writeln!(
            md,
            "| {}, {} | {} | {} | {} | {} | {} | {} | {} |",
            p.small,
            p.large,
            pm(&p.t_u),
            pm(&p.u_star),
            pm(&p.t_xi),
            pm(&p.xi_star),
            pm(&p.gamma_nu),
            pm(&p.beta_nu),
            pm(&p.inv_nu)
        )
        .unwrap();
    }
    md.push_str(
        "\nThe quotients are taken at the xi/L crossing. Distances in errors from Ising \
         (I) and mean field (MF):\n\n\
         | L, L' | U*: I, MF | xi/L*: I | gamma/nu: I, MF | beta/nu: I, MF | 1/nu: I |\n\
         |---|---|---|---|---|---|\n",
    );
    for p in &fss.pairs {
        writeln!(
            md,
            "| {}, {} | {}, {} | {} | {}, {} | {}, {} | {} |",
            p.small,
            p.large,
            sigmas(&p.u_star, u_i),
            sigmas(&p.u_star, u_mf),
            sigmas(&p.xi_star, xi_i),
            sigmas(&p.gamma_nu, g_i),
            sigmas(&p.gamma_nu, g_mf),
            sigmas(&p.beta_nu, b_i),
            sigmas(&p.beta_nu, b_mf),
            sigmas(&p.inv_nu, nu_i)
        )
        .unwrap();
    }
    writeln!(
        md,
        "\nIsing ({dim}D, periodic): U* = {u_i}, xi/L* = {xi_i}, beta/nu = {b_i}, gamma/nu = {g_i}, \
         1/nu = {:.4}. Mean field: U* = {u_mf}, beta/nu = {b_mf}, gamma/nu = {g_mf}.\n",
        nu_i
    )
    .unwrap();
    md.push_str("## T_c\n\n");
    match fss.tc {
        Some(t) => writeln!(
            md,
            "T_c = {} (bath temperature): the weighted straight line of the pairs' xi/L \
             crossings against 1/L, extrapolated to 1/L = 0. An isolated run is at T_c when \
             its particles' mean temperature is T_c (1 + 2 k_B / (N0 D)) = {} \
             (`demix relaxation` and `demix critical` take it with `--tc` and this directory).",
            pm(&t),
            pm(&particle_tc(scene, t))
        )
        .unwrap(),
        None => md.push_str("No extrapolation: fewer than two pairs with an xi/L crossing.\n"),
    }
    md.push_str(
        "\nPictures: `fss_binder.png` (U_L against T), `fss_xi.png` (xi/L against T), \
         `fss_collapse.png` (<|m|> L^(beta/nu) against (T - T_c) L^(1/nu), with the largest \
         pair's exponents and T_c).\n",
    );
    md
}

/// The pictures.
fn draw(dir: &Path, scene: &ValidScene, fss: &Fss, range: (f64, f64)) -> Result<(), Error> {
    let ts = grid(range);
    let curves: Vec<Vec<[f64; 5]>> = (fss.sizes.iter())
        .map(|s| ts.iter().map(|&t| s.at(t, None)).collect())
        .collect();
    let title = format!(
        "{}: semigrand, k_B = {}",
        scene.scene().name,
        fmt_f64(scene.thermal().k_b)
    );
    for (file, q, label) in [("fss_binder.png", 0, "U_L"), ("fss_xi.png", 1, "xi / L")] {
        let series: Vec<Series> = (fss.sizes.iter().zip(&curves))
            .map(|(s, c)| {
                Series::line(
                    format!("L = {}", s.side),
                    ts.iter().zip(c).map(|(&t, v)| (t, v[q])).collect(),
                )
            })
            .collect();
        let frame = Frame::new(
            &title,
            Axis::linear("bath temperature T"),
            Axis::linear(label),
        );
        plot(&dir.join(file), &frame, &series)?;
    }
    let last = fss.pairs.last();
    let (tc, b_nu, inv_nu) = match (fss.tc, last) {
        (Some(t), Some(p)) => (t.value, p.beta_nu.value, p.inv_nu.value),
        (None, Some(p)) => (p.t_xi.value, p.beta_nu.value, p.inv_nu.value),
        _ => (f64::NAN, f64::NAN, f64::NAN),
    };
    let series: Vec<Series> = (fss.sizes.iter().zip(&curves))
        .map(|(s, c)| {
            let l = s.side as f64;
            let pts = ts
                .iter()
                .zip(c)
                .map(|(&t, v)| ((t - tc) * l.powf(inv_nu), v[3] * l.powf(b_nu)))
                .collect();
            Series::markers(format!("L = {}", s.side), pts)
        })
        .collect();
    let frame = Frame::new(
        &title,
        Axis::linear("(T - T_c) L^(1/nu)"),
        Axis::linear("<|m|> L^(beta/nu)"),
    );
    plot(&dir.join("fss_collapse.png"), &frame, &series)
}
