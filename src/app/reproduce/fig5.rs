//! Fig. 5: the particle-scale pattern of a separated run without surface tension, the final
//! snapshot of the Table I run E3 (64x64, the lattice of the paper's caption).

use super::common::{figure_dir, Ctx, TableRun};
use super::pattern::Pattern;
use crate::error::Error;
use std::fmt::Write as _;

/// The Table I run shown.
const RUN: &str = "e3";

/// Copies E3's final snapshot to `fig5/fig5.png` and writes the report's section with its
/// [`Pattern`].
pub fn write(cx: &Ctx, table1: &[TableRun], md: &mut String) -> Result<(), Error> {
    let dir = figure_dir(&cx.opts.out, "fig5")?;
    let run = table1
        .iter()
        .find(|r| r.name == RUN)
        .expect("Table I holds E3");
    let c = &run.case;
    let last = c.outputs() - 1;
    let p = Pattern::of(&c.snapshot_x(last)?, run.scene.lattice.particles_per_side);
    std::fs::copy(
        c.dir.join(format!("snapshots/{last:04}.png")),
        dir.join("fig5.png"),
    )
    .map_err(|e| Error::io("copying a snapshot", e))?;
    let t_end = c.col("t")[last];
    writeln!(md, "## Fig. 5: the pattern without surface tension\n\nPaper: in a separated run without surface tension (its caption says E4 and a 64x64 box) neighbouring particles become A- or B-rich independently; the domains are one particle across, an alternating pattern.\n\ndemix, {RUN} ({}) at t = {t_end}: {:.3} of the nearest-neighbour pairs lie in opposite phases (a checkerboard gives 1, independent particles 1/2, domains l spacings across 1/l), so a domain is {:.2} spacings across on average; x from {:.4} to {:.4}, {:.3} of the particles between 0.3 and 0.7. ![fig5](fig5/fig5.png)\n",
        run.lattice_label(), p.unlike, p.domain_size(), p.x_min, p.x_max, p.interface).unwrap();
    Ok(())
}
