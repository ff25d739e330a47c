//! Figs. 8-10: E3 with and without surface tension, at the end (Fig. 8) and at `t = 300`
//! (Figs. 9-10).

use super::common::{figure_dir, histogram_frame, lattice, write_figure, Ctx, Histograms};
use crate::error::Error;
use std::fmt::Write as _;
use std::path::Path;

/// The paper's lattice side for Figs. 9-10 (in box 1440, the density of E3).
const PAPER_SIDE: usize = 256;

/// Writes `fig8-10/` (CSV, PNG, the t = 300 snapshots) and the report's sections.
pub fn write(cx: &Ctx, md: &mut String) -> Result<(), Error> {
    let dir = figure_dir(&cx.opts.out, "fig8-10")?;
    fig8(cx, &dir, md)?;
    fig9_10(cx, &dir, md)
}

/// Fig. 8: E3 with q = 0 and 1 to the end, final histograms.
fn fig8(cx: &Ctx, dir: &Path, md: &mut String) -> Result<(), Error> {
    let mut hist = Histograms::default();
    writeln!(md, "## Fig. 8: E3 with and without surface tension\n\nPaper: with surface tension the final distribution of x changes: particles on the smooth interfaces take intermediate values.\n\n| q | final T | x_d | x_l | particles with 0.3 < x < 0.7 |\n|---|---|---|---|---|").unwrap();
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
        writeln!(
            md,
            "| {q} | {:.4} | {:.4} | {:.4} | {mid} of {} |",
            eq.t_mean,
            eq.x_d,
            eq.x_l,
            x.len()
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

/// Figs. 9-10: E3 for q = 0, 0.35, 0.5, 1 to t = 300 (the paper's 256x256 lattice in full
/// mode, E3's own in quick), histograms and snapshots.
fn fig9_10(cx: &Ctx, dir: &Path, md: &mut String) -> Result<(), Error> {
    let mut hist = Histograms::default();
    writeln!(md, "## Figs. 9-10: surface tension at t = 300\n\nPaper: {n0}x{n0} at T_init 0.6 to t = 300 for q = 0, 0.35, 0.5, 1; with q > 0 the domains are smooth and larger, and the histogram narrower around the coexistence values.\n\n| q | x_min at t = 300 | x_max at t = 300 | snapshot |\n|---|---|---|---|", n0 = PAPER_SIDE).unwrap();
    for q in [0.0, 0.35, 0.5, 1.0] {
        let mut sets = if cx.opts.quick {
            vec![]
        } else {
            lattice(PAPER_SIDE, 1440.0)
        };
        sets.push(format!("surface_tension={q}"));
        sets.push("run.t_end=300".into());
        sets.push("run.outputs=[300]".into());
        sets.push("run.snapshots=2".into());
        sets.push("solver.linear=gmres".into());
        let c = cx.case(&format!("st_q{q}"), "e3", &sets)?;
        let x = c.snapshot_x(1)?;
        hist.add(q, format!("q = {q}"), &x);
        let png = dir.join(format!("q{q}_t300.png"));
        std::fs::copy(c.dir.join("snapshots/0001.png"), &png)
            .map_err(|e| Error::io("copying a snapshot", e))?;
        let xmin = x.iter().cloned().fold(f64::INFINITY, f64::min);
        let xmax = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        writeln!(
            md,
            "| {q} | {xmin:.4} | {xmax:.4} | ![q {q}](fig8-10/q{q}_t300.png) |"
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
    writeln!(md, "\ndemix (MODEL.md's argon-like transport): at t = 300 the spinodal growth (rate ~1e-3) has barely begun, so the histograms are still one narrow peak; the paper's differences appear at later times in these units (see the quickstart and e3_surface scenes for q = 1 at t = 10^5). ![fig9](fig8-10/fig9.png)\n").unwrap();
    Ok(())
}
