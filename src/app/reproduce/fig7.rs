//! Fig. 7: the final `x` of the coexisting sets of E2-E9 and E12 against the coexistence
//! curve.

use super::common::{figure_dir, shipped, write_figure, Case, Ctx, TableRun};
use crate::error::Error;
use crate::io::plot::{Axis, Frame, Series};
use crate::physics::thermo::Fluid;
use std::fmt::Write as _;

/// The columns of `fig7.csv`: one row per separated run.
const COLUMNS: &str = "T_final,x_d,x_l,x_coex_low,x_coex_high";

/// Runs E12 (E3 at other initial temperatures) and writes `fig7/fig7.csv`, `fig7/fig7.png`
/// and the report's section from those and the Table I runs but E1.
pub fn write(cx: &Ctx, table1: &[TableRun], md: &mut String) -> Result<(), Error> {
    let dir = figure_dir(&cx.opts.out, "fig7")?;
    let temps: Vec<f64> = if cx.opts.quick {
        vec![0.35, 0.5, 0.7, 0.9]
    } else {
        vec![0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.9, 0.95, 0.98, 0.999]
    };
    let mut e12 = Vec::new();
    for t in &temps {
        let mut sets = cx.reduced_lattice();
        sets.push(format!("initial.temperature={t}"));
        sets.push(format!("run.t_end={}", cx.t_end()));
        sets.push("run.snapshots=0".into());
        let name = format!("e12_T{t}");
        e12.push((name.clone(), cx.case(&name, "e3", &sets)?));
    }
    let cases: Vec<(&str, &Case)> = table1
        .iter()
        .filter(|r| r.name != "e1")
        .map(|r| (r.name.as_str(), &r.case))
        .chain(e12.iter().map(|(n, c)| (n.as_str(), c)))
        .collect();
    let e3 = shipped("e3")?;
    let fl = &e3.fluid;
    let f = Fluid::new(
        e3.lattice.dim,
        fl.density,
        fl.alpha,
        fl.delta,
        1.0,
        fl.thermal_wavelength,
    );
    writeln!(md, "## Fig. 7: the coexistence curve (E2-E9, E12)\n\nPaper: the final x of the A-rich and B-rich sets lie on the coexistence curve T = 2(2x - 1)/ln(x/(1 - x)) at the final T.\n\n| run | final T | x_d | x_l | width | theory width | width error |\n|---|---|---|---|---|---|---|").unwrap();
    let Table { pts, rows, worst } = table(&f, &cases, md);
    let frame = Frame::new(
        "Fig. 7: coexisting phases",
        Axis::linear("x"),
        Axis::linear("T"),
    );
    let series = [
        Series::markers("demix", pts),
        Series::line("coexistence", curve(|t| f.coexistence(t))),
        Series::line("spinodal", curve(|t| f.spinodal(t))),
    ];
    write_figure(&dir, "fig7", COLUMNS, &rows, &frame, &series)?;
    writeln!(md, "\nLargest deviation of the width from theory: {:.2e} (relative), at {}. ![fig7](fig7/fig7.png)\n", worst.0, worst.1).unwrap();
    Ok(())
}

/// What the comparison with the coexistence curve gives besides the report's rows.
struct Table {
    /// The plotted points `(x, T)`, two per separated case.
    pts: Vec<(f64, f64)>,
    /// The CSV rows.
    rows: Vec<Vec<f64>>,
    /// The largest relative width error and the case it is at.
    worst: (f64, String),
}

/// The report's rows: each case's final sets against the coexistence curve of `f`.
fn table(f: &Fluid, cases: &[(&str, &Case)], md: &mut String) -> Table {
    let mut pts = Vec::new();
    let mut rows = Vec::new();
    let mut worst = (0.0f64, String::new());
    for (name, c) in cases {
        let eq = &c.summary.equilibrium;
        if !eq.phase_separated {
            writeln!(
                md,
                "| {name} | {:.4} | not separated at t_end | | | | |",
                eq.t_mean
            )
            .unwrap();
            continue;
        }
        let t = eq.t_mean;
        let (xd, xl) = (eq.x_d, eq.x_l);
        let (cd, cl) = f.coexistence(t).unwrap();
        let err = (xl - xd) / (cl - cd) - 1.0;
        if err.abs() > worst.0.abs() {
            worst = (err, format!("{name} (T = {t:.4})"));
        }
        writeln!(
            md,
            "| {name} | {t:.4} | {xd:.4} | {xl:.4} | {:.4} | {:.4} | {err:.1e} |",
            xl - xd,
            cl - cd
        )
        .unwrap();
        pts.push((xd, t));
        pts.push((xl, t));
        rows.push(vec![t, xd, xl, cd, cl]);
    }
    Table { pts, rows, worst }
}

/// The two branches `(x, T)` of a curve `T -> (x_low, x_high)` for T in [0.3, 1], sorted
/// by x.
fn curve(branches: impl Fn(f64) -> Option<(f64, f64)>) -> Vec<(f64, f64)> {
    let mut c: Vec<(f64, f64)> = (0..=200)
        .filter_map(|k| {
            let t = 0.3 + 0.7 * k as f64 / 200.0;
            branches(t).map(|(a, b)| [(a, t), (b, t)])
        })
        .flatten()
        .collect();
    c.sort_by(|a, b| a.0.total_cmp(&b.0));
    c
}
