//! Figs. 11-12: thermal patterns, the shipped `fig11` and `fig12` scenes (a 32x32 lattice
//! with the baths moved to scale in quick mode).

use super::common::{figure_dir, scaled_baths, shipped, Ctx};
use crate::error::Error;
use std::fmt::Write as _;

/// The quick mode's lattice side and box.
const QUICK: (usize, f64) = (32, 180.0);

/// Runs the two scenes, copies their snapshots to `fig11-12/` and writes the report's
/// section.
pub fn write(cx: &Ctx, md: &mut String) -> Result<(), Error> {
    let dir = figure_dir(&cx.opts.out, "fig11-12")?;
    writeln!(md, "## Figs. 11-12: thermal patterns\n\nPaper: with a cold middle row and hot border, domains align parallel to the isotherms within the band where T < 1; a cold needle grows rings and a drop.\n").unwrap();
    for fig in ["fig11", "fig12"] {
        let mut sets = cx.quick_lattice(QUICK.0, QUICK.1);
        if cx.opts.quick {
            let sc = shipped(fig)?;
            sets.push(scaled_baths(&sc, QUICK.1 / sc.lattice.side));
        }
        let c = cx.case(fig, fig, &sets)?;
        let mut line = format!("{fig}: ");
        for k in 1..=6 {
            let src = c.dir.join(format!("snapshots/{k:04}.png"));
            let dst = dir.join(format!("{fig}_{k}.png"));
            if src.is_file() {
                std::fs::copy(&src, &dst).map_err(|e| Error::io("copying a snapshot", e))?;
                write!(line, "![{fig} {k}](fig11-12/{fig}_{k}.png) ").unwrap();
            }
        }
        let inv = &c.summary.invariants;
        writeln!(
            md,
            "{line}\n\ndemix {fig}: energy balance error {:.1e}, heat {}.\n",
            inv.energy_drift_relative, inv.bath_heat
        )
        .unwrap();
    }
    Ok(())
}
