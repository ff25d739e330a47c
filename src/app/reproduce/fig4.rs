//! Fig. 4: histograms of `x` over time in E4.

use super::common::{
    figure_dir, histogram_frame, lattice_label, quick_table_run, write_figure, Ctx, Histograms,
    QuickTableRun,
};
use crate::error::Error;
use crate::scene;
use std::fmt::Write as _;

/// The snapshot times after `t = 0`.
const TIMES: [f64; 6] = [1000.0, 3000.0, 10000.0, 30000.0, 100000.0, 1000000.0];

/// Runs E4 with a snapshot at each of `TIMES` (on a 32x32 lattice with E4's quick seed in
/// quick mode) and writes
/// `fig4/fig4.csv`, `fig4/fig4.png` and the report's section.
pub fn write(cx: &Ctx, md: &mut String) -> Result<(), Error> {
    let dir = figure_dir(&cx.opts.out, "fig4")?;
    let t_end = TIMES[TIMES.len() - 1];
    let mut sets = cx.quick_lattice(32, 180.0);
    if let (true, QuickTableRun::Reduced { seed }) = (cx.opts.quick, quick_table_run("e4")) {
        // E4's quick seed, so that this is not E2's quick run again.
        sets.push(format!("initial.seed={seed}"));
    }
    sets.push(format!("run.t_end={t_end}"));
    sets.push(format!("run.outputs={:?}", TIMES));
    sets.push(format!("run.snapshots={}", TIMES.len() + 1));
    let c = cx.case("e4_histograms", "e4", &sets)?;
    let mut hist = Histograms::default();
    for k in 0..=TIMES.len() {
        let t = if k == 0 { 0.0 } else { TIMES[k - 1] };
        hist.add(t, format!("t = {t}"), &c.snapshot_x(k)?);
    }
    let frame = histogram_frame("Fig. 4: histograms of x over time (E4)");
    write_figure(
        &dir,
        "fig4",
        "t,x,fraction",
        &hist.rows,
        &frame,
        &hist.series,
    )?;
    let eq = &c.summary.equilibrium;
    writeln!(md, "## Fig. 4: histograms of x (E4)\n\nPaper: one peak at x = 0.5 splits into two narrow peaks.\n\ndemix ({lat}): at t = 0 one peak at 0.5; at t = {t_end} two peaks, at x_d = {:.4} and x_l = {:.4} (set means), against the coexistence values {:.4} and {:.4} at the final T = {:.4}. ![fig4](fig4/fig4.png)\n",
        eq.x_d, eq.x_l, eq.coexistence.0, eq.coexistence.1, eq.t_mean, lat = lattice_label(&scene::parse(&scene::load_text("e4")?, &sets)?)).unwrap();
    Ok(())
}
