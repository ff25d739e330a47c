//! The scan behind Figs. 9-10 (`demix reproduce --scan`): the paper gives neither the box
//! of its 256x256 runs nor `D0`, and both set how far the separation has got at `t = 300`
//! (its rates scale as `D0 / spacing^2`). Each shipped `fig10` scene is run in each box of
//! `BOXES` with each `D0` of `DIFFUSION`, and the report says which of them show what the
//! paper's figures show.

use super::common::{figure_dir, shipped, write_csv, Ctx};
use super::fig8_10::{in_box, increasing, AtT300, FIG10};
use crate::error::Error;
use std::fmt::Write as _;

/// The boxes of the 256x256 lattice scanned: MODEL.md's choice (1440, the `N0` of E1-E4)
/// and three smaller ones, down to a spacing of 0.7.
const BOXES: [f64; 4] = [1440.0, 720.0, 360.0, 180.0];

/// The `D0` scanned: MODEL.md's argon-like 0.01 and three times that (a Fickian
/// diffusivity `D0 T / n0` of 0.06 at `T = 0.6`, twice liquid argon's), the loosest this
/// reproduction calls argon-like.
const DIFFUSION: [f64; 2] = [0.01, 0.03];

/// The `x` range at `t = 300` above which a snapshot (grey scale 0 to 1) shows domains.
const VISIBLE: f64 = 0.5;

/// The columns of `scan.csv`: one row per run.
const COLUMNS: &str = "box,D0,q,x_min,x_max,spread,domain_size,interface,steps,cpu_s";

/// Runs the scan and writes `fig9-10-scan/scan.csv` and the report's section.
pub fn write(cx: &Ctx, md: &mut String) -> Result<(), Error> {
    let dir = figure_dir(&cx.opts.out, "fig9-10-scan")?;
    let sc = shipped(FIG10[0])?;
    let n = sc.lattice.particles_per_side;
    let t_init = sc.initial.temperature.unwrap_or(f64::NAN);
    let n0 = sc.fluid.density;
    writeln!(md, "## Figs. 9-10: which box and D0\n\nProduced with `--scan`. Each shipped fig10 scene (q = 0, 0.35, 0.5, 1) in each box of its {n}x{n} lattice with each D0{}; x at t = 300. A snapshot shows domains when its x range is at least {VISIBLE} (half its grey scale). N0 is the number of molecules per particle, D_F = D0 T_init / n0 the Fickian diffusivity at T_init = {t_init}; cost is CVODE's steps and the run's CPU seconds.\n\n| box | spacing | N0 | D0 | D_F | q | x_min | x_max | spread of x | domain size (spacings) | particles with 0.3 < x < 0.7 | domains visible | steps | CPU s |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        if cx.opts.quick { format!(" (on a {}x{} window at the same spacing)", super::fig8_10::WINDOW, super::fig8_10::WINDOW) } else { String::new() }).unwrap();
    let mut rows = Vec::new();
    let mut matches = Vec::new();
    for side in BOXES {
        let spacing = side / n as f64;
        for d0 in DIFFUSION {
            let mut sizes = Vec::new();
            let mut all_visible = true;
            for name in FIG10 {
                let q = shipped(name)?.surface_tension;
                let mut sets = in_box(cx, &sc, side);
                sets.push(format!("transport.diffusion={d0}"));
                let r = AtT300::run(cx, &format!("scan_L{side}_D{d0}_{name}"), name, &sets)?;
                let p = r.pattern;
                let visible = p.range() >= VISIBLE;
                all_visible &= visible;
                sizes.push(p.domain_size());
                let (steps, cpu) = (r.last("steps"), r.last("cpu_s"));
                writeln!(md, "| {side} | {spacing:.3} | {:.3} | {d0} | {:.3} | {q} | {:.4} | {:.4} | {:.4} | {:.2} | {:.3} | {} | {steps} | {cpu:.2} |",
                    n0 * spacing * spacing, d0 * t_init / n0, p.x_min, p.x_max, p.spread, p.domain_size(), p.interface,
                    if visible { "yes" } else { "no" }).unwrap();
                rows.push(vec![
                    side,
                    d0,
                    q,
                    p.x_min,
                    p.x_max,
                    p.spread,
                    p.domain_size(),
                    p.interface,
                    steps,
                    cpu,
                ]);
            }
            if all_visible && increasing(&sizes) {
                matches.push((side, d0));
            }
        }
    }
    write_csv(&dir, "scan", COLUMNS, &rows)?;
    let list = |m: &[(f64, f64)]| {
        m.iter()
            .map(|(l, d)| format!("box {l} with D0 {d}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    // The best match keeps the most molecules per particle (the largest box), then the
    // D0 nearest MODEL.md's (the smallest).
    let best = matches
        .iter()
        .copied()
        .max_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
    let n0_of = |side: f64| n0 * (side / n as f64).powi(2);
    let verdict = match best {
        None => "no box and D0 scanned shows domains for every q at t = 300.".to_string(),
        Some((l, d)) => format!(
            "Every q shows domains, growing with q, at t = 300 with: {}. The best of these (the largest box, then the smallest D0) is box {l} with D0 {d}, at N0 = {:.3} molecules per particle against {:.3} in box {}; the shipped fig10 scenes use box {} with D0 {}{}.",
            list(&matches),
            n0_of(l),
            n0_of(BOXES[0]),
            BOXES[0],
            sc.lattice.side,
            sc.transport.diffusion,
            if (l, d) == (sc.lattice.side, sc.transport.diffusion) { "" } else { " (not the best: re-ship them)" }
        ),
    };
    writeln!(md, "\n{verdict} Data: [scan.csv](fig9-10-scan/scan.csv).\n").unwrap();
    Ok(())
}
