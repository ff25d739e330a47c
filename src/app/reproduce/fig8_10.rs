//! Figs. 8-10: E3 with and without surface tension, at the end (Fig. 8), and the 256x256
//! runs at `t = 300` (Figs. 9-10) from the shipped `fig10a` to `fig10d` scenes.

use super::common::{figure_dir, histogram_frame, shipped, write_figure, Case, Ctx, Histograms};
use super::pattern::Pattern;
use crate::error::Error;
use crate::scene::Scene;
use std::fmt::Write as _;
use std::path::Path;

/// The shipped scenes of Figs. 9-10, the paper's panels (a) to (d): q = 0, 0.35, 0.5, 1.
pub const FIG10: [&str; 4] = ["fig10a", "fig10b", "fig10c", "fig10d"];

/// The side of the quick mode's window on the 256x256 lattice (at the same spacing, so
/// the same particles, box per particle and rates; only fewer domains).
pub const WINDOW: usize = 64;

/// Writes `fig8-10/` (CSV, PNG, the t = 300 snapshots) and the report's sections (the
/// scan behind Figs. 9-10, which uses this file's helpers, is called after it by the driver).
pub fn write(cx: &Ctx, md: &mut String) -> Result<(), Error> {
    let dir = figure_dir(&cx.opts.out, "fig8-10")?;
    fig8(cx, &dir, md)?;
    fig9_10(cx, &dir, md)
}

/// Fig. 8: E3 with q = 0 and 1 to the end, final histograms.
fn fig8(cx: &Ctx, dir: &Path, md: &mut String) -> Result<(), Error> {
    let mut hist = Histograms::default();
    writeln!(md, "## Fig. 8: E3 with and without surface tension\n\nPaper: with surface tension the final distribution of x changes: particles on the smooth interfaces take intermediate values.\n\n| q | final T | x_d | x_l | particles with 0.3 < x < 0.7 | neighbour pairs in opposite phases |\n|---|---|---|---|---|---|").unwrap();
    for q in [0.0, 1.0] {
        let mut sets = cx.reduced_lattice();
        sets.push(format!("surface_tension={q}"));
        sets.push(format!("run.t_end={}", cx.t_end()));
        sets.push("run.snapshots=2".into());
        sets.push("solver.linear=gmres".into());
        let c = cx.case(&format!("e3_q{q}"), "e3", &sets)?;
        let x = c.snapshot_x(c.outputs() - 1)?;
        hist.add(q, format!("E3, q = {q}"), &x);
        let eq = &c.summary.equilibrium;
        let mid = x.iter().filter(|v| **v > 0.3 && **v < 0.7).count();
        let side = (x.len() as f64).sqrt().round() as usize;
        writeln!(
            md,
            "| {q} | {:.4} | {:.4} | {:.4} | {mid} of {} | {:.3} |",
            eq.t_mean,
            eq.x_d,
            eq.x_l,
            x.len(),
            Pattern::of(&x, side).unlike
        )
        .unwrap();
    }
    let frame = histogram_frame("Fig. 8: final histograms of E3, q = 0 and 1");
    write_figure(
        dir,
        "fig8",
        "q,x,fraction",
        &hist.rows,
        &frame,
        &hist.series,
    )?;
    writeln!(md, "\n![fig8](fig8-10/fig8.png)\n").unwrap();
    Ok(())
}

/// The overrides that run `sc` (a 256x256 scene of Figs. 9-10) in box `side` instead of its
/// own: on the whole lattice in full mode, on a `WINDOW`x`WINDOW` window at the same
/// spacing in quick mode.
pub fn in_box(cx: &Ctx, sc: &Scene, side: f64) -> Vec<String> {
    let n = sc.lattice.particles_per_side;
    let mut sets = cx.quick_lattice(WINDOW, side * WINDOW as f64 / n as f64);
    if !cx.opts.quick {
        sets.push(format!("lattice.box={side}"));
    }
    sets
}

/// A finished run to `t = 300` and the [`Pattern`] of its last snapshot.
pub struct AtT300 {
    /// The run.
    pub case: Case,
    /// Its `x` at `t = 300`.
    pub x: Vec<f64>,
    /// What the `x` shows.
    pub pattern: Pattern,
}

impl AtT300 {
    /// Runs (or reuses) case `name` from the shipped scene `base` with `sets`.
    pub fn run(cx: &Ctx, name: &str, base: &str, sets: &[String]) -> Result<AtT300, Error> {
        let case = cx.case(name, base, sets)?;
        let x = case.snapshot_x(case.outputs() - 1)?;
        let n = (x.len() as f64).sqrt().round() as usize;
        let pattern = Pattern::of(&x, n);
        Ok(AtT300 { case, x, pattern })
    }

    /// The run's last value of the trace column `name` (`steps`, `cpu_s`).
    pub fn last(&self, name: &str) -> f64 {
        self.case.col(name).last().copied().unwrap_or(f64::NAN)
    }
}

/// Whether `v` increases strictly along the list.
pub fn increasing(v: &[f64]) -> bool {
    v.windows(2).all(|w| w[1] > w[0])
}

/// Figs. 9-10: the shipped `fig10a` to `fig10d` (on a `WINDOW`x`WINDOW` window at their
/// spacing in quick mode), histograms and snapshots at `t = 300`.
fn fig9_10(cx: &Ctx, dir: &Path, md: &mut String) -> Result<(), Error> {
    let mut hist = Histograms::default();
    let sc = shipped(FIG10[0])?;
    let (n, side) = (sc.lattice.particles_per_side, sc.lattice.side);
    let lattice = if cx.opts.quick {
        format!(
            "a {WINDOW}x{WINDOW} window (box {}) of their {n}x{n} lattice at its spacing",
            side * WINDOW as f64 / n as f64
        )
    } else {
        format!("their {n}x{n} lattice")
    };
    writeln!(md, "## Figs. 9-10: surface tension at t = 300\n\nPaper: {n}x{n} particles at T_init 0.6 to t = 300 for q = 0, 0.35, 0.5, 1, not yet at equilibrium (box and D0 not given); the larger q, the wider the peaks of the histogram, the larger the domains and the wider the interfaces.\n\ndemix: the shipped scenes {} (box {side}, D0 = {}: the paper gives neither, the scan of `demix reproduce --scan` chose them), on {lattice}.\n\n| q | x_min | x_max | spread of x | domain size (spacings) | particles with 0.3 < x < 0.7 | snapshot |\n|---|---|---|---|---|---|---|",
        FIG10.join(", "), sc.transport.diffusion).unwrap();
    let mut sizes = Vec::new();
    let mut interfaces = Vec::new();
    for name in FIG10 {
        let q = shipped(name)?.surface_tension;
        let r = AtT300::run(cx, name, name, &in_box(cx, &sc, side))?;
        hist.add(q, format!("q = {q}"), &r.x);
        let png = dir.join(format!("q{q}_t300.png"));
        std::fs::copy(r.case.dir.join("snapshots/0001.png"), &png)
            .map_err(|e| Error::io("copying a snapshot", e))?;
        let p = r.pattern;
        sizes.push(p.domain_size());
        interfaces.push(p.interface);
        writeln!(
            md,
            "| {q} | {:.4} | {:.4} | {:.4} | {:.2} | {:.3} | ![q {q}](fig8-10/q{q}_t300.png) |",
            p.x_min,
            p.x_max,
            p.spread,
            p.domain_size(),
            p.interface
        )
        .unwrap();
    }
    let frame = histogram_frame("Fig. 9: histograms of x at t = 300");
    write_figure(
        dir,
        "fig9",
        "q,x,fraction",
        &hist.rows,
        &frame,
        &hist.series,
    )?;
    let yes = |b: bool| if b { "yes" } else { "no" };
    writeln!(md, "\nThe domain size (mean run of like particles along an axis) grows with q: {}; the fraction of particles between the phases grows with q: {}. ![fig9](fig8-10/fig9.png)\n",
        yes(increasing(&sizes)), yes(increasing(&interfaces))).unwrap();
    Ok(())
}
