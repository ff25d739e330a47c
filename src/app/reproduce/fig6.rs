//! Fig. 6: the entropy test (E10 above critical, E11 below): the equilibrium entropy per
//! molecule against the one-particle entropy and its concave hull.

use super::common::{figure_dir, shipped, write_figure, Ctx};
use crate::error::Error;
use crate::io::plot::{Axis, Frame, Series};
use crate::physics::thermo::Fluid;
use std::fmt::Write as _;

/// The columns of `fig6.csv`: one row per run.
const COLUMNS: &str = "energy_per_molecule,x,s_simulated,s_theory,s_mixed";

/// Sweeps `x` for E10 and E11 and writes `fig6/fig6.csv`, `fig6/fig6.png` and the report's
/// section.
pub fn write(cx: &Ctx, md: &mut String) -> Result<(), Error> {
    let dir = figure_dir(&cx.opts.out, "fig6")?;
    let xs: Vec<f64> = if cx.opts.quick {
        vec![0.075, 0.2, 0.35, 0.5, 0.65, 0.8, 0.925]
    } else {
        (0..18).map(|k| 0.075 + 0.05 * k as f64).collect()
    };
    writeln!(md, "## Fig. 6: the entropy test (E10, E11)\n\nPaper: the equilibrium total entropy per molecule equals the entropy of one fluid particle holding the whole system's N, x and E (E10, e = 0.6); below critical (E11, e = 0.1) it follows the straight line between the coexistence points.\n\n| run | x | s simulated | s theory (one particle, concave hull) | difference | s one particle, mixed | final state |\n|---|---|---|---|---|---|---|").unwrap();
    let frame = Frame::new(
        "Fig. 6: equilibrium entropy per molecule",
        Axis::linear("x"),
        Axis::linear("s"),
    );
    let mut series = Vec::new();
    let mut rows = Vec::new();
    for name in ["e10", "e11"] {
        sweep(cx, name, &xs, md, &mut rows, &mut series)?;
    }
    write_figure(&dir, "fig6", COLUMNS, &rows, &frame, &series)?;
    writeln!(md, "\ndemix: above critical (E10) the simulated entropy equals the one-particle value to round-off. Below critical (E11) the separated runs lie on the straight line (the concave hull) to ~1e-6; a run that stays mixed has the one-particle (mixed) entropy instead: its x lies between binodal and spinodal, where the mixture is metastable and the 0.2 % noise does not nucleate a phase. ![fig6](fig6/fig6.png)\n").unwrap();
    Ok(())
}

/// Runs scene `name` at each mass fraction of `xs` (its energy per molecule `e` as shipped)
/// and compares the final entropies with theory: report rows, CSV rows and two series.
fn sweep(
    cx: &Ctx,
    name: &str,
    xs: &[f64],
    md: &mut String,
    rows: &mut Vec<Vec<f64>>,
    series: &mut Vec<Series>,
) -> Result<(), Error> {
    let sc = shipped(name)?;
    let e = sc.initial.energy_per_molecule.unwrap_or(f64::NAN);
    let mut sim = Vec::new();
    let mut separated = Vec::new();
    let mut fl: Option<Fluid> = None;
    for &x in xs {
        let mut sets = cx.reduced_lattice();
        sets.push(format!("initial.mass_fraction={x}"));
        sets.push("run.t_end=1e6".into());
        sets.push("run.snapshots=0".into());
        let c = cx.case(&format!("{name}_x{x}"), name, &sets)?;
        let n_mic = c.summary.molecules;
        sim.push((x, c.summary.invariants.entropy_final / n_mic));
        separated.push(c.summary.equilibrium.phase_separated);
        if fl.is_none() {
            let f = &sc.fluid;
            fl = Some(Fluid::new(
                sc.lattice.dim,
                f.density,
                f.alpha,
                f.delta,
                n_mic,
                f.thermal_wavelength,
            ));
        }
    }
    let f = fl.expect("at least one point");
    let hull = concave_hull(&one_particle_entropy(&f, e));
    for (&(x, s), sep) in sim.iter().zip(&separated) {
        let th = interp(&hull, x);
        let mixed = f.entropy(x, f.n_mol() * e) / f.n_mol();
        let state = if *sep { "separated" } else { "mixed" };
        writeln!(
            md,
            "| {name} | {x} | {s:.6} | {th:.6} | {:.1e} | {mixed:.6} | {state} |",
            s - th
        )
        .unwrap();
        rows.push(vec![e, x, s, th, mixed]);
    }
    series.push(Series::markers(format!("{name} simulated"), sim));
    series.push(Series::line(format!("{name} theory"), hull));
    Ok(())
}

/// The entropy per molecule of one particle holding all `N_mic` molecules and energy
/// `N_mic e`, on a grid of `x` (where its temperature is positive).
fn one_particle_entropy(f: &Fluid, e: f64) -> Vec<(f64, f64)> {
    (1..400)
        .map(|k| {
            let x = k as f64 / 400.0;
            let u = f.n_mol() * e;
            let t = f.temperature(x, u);
            (
                x,
                if t > 0.0 {
                    f.entropy(x, u) / f.n_mol()
                } else {
                    f64::NAN
                },
            )
        })
        .filter(|p| p.1.is_finite())
        .collect()
}

/// The upper concave hull of points sorted by x (the double tangent below critical).
fn concave_hull(p: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut h: Vec<(f64, f64)> = Vec::new();
    for &q in p {
        while h.len() >= 2 {
            let (a, b) = (h[h.len() - 2], h[h.len() - 1]);
            // Drop b if it lies on or below the chord a-q.
            if (b.1 - a.1) * (q.0 - a.0) <= (q.1 - a.1) * (b.0 - a.0) {
                h.pop();
            } else {
                break;
            }
        }
        h.push(q);
    }
    h
}

/// Linear interpolation in points sorted by x; NaN outside them.
fn interp(p: &[(f64, f64)], x: f64) -> f64 {
    for w in p.windows(2) {
        if x >= w[0].0 && x <= w[1].0 {
            let f = (x - w[0].0) / (w[1].0 - w[0].0);
            return w[0].1 + f * (w[1].1 - w[0].1);
        }
    }
    f64::NAN
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concave_hull_bridges_a_dip_and_interp_follows_it() {
        let p = [(0.0, 0.0), (1.0, 1.0), (2.0, 0.5), (3.0, 1.0), (4.0, 0.0)];
        let h = concave_hull(&p);
        assert_eq!(h, vec![(0.0, 0.0), (1.0, 1.0), (3.0, 1.0), (4.0, 0.0)]);
        assert_eq!(interp(&h, 2.0), 1.0);
        assert_eq!(interp(&h, 0.5), 0.5);
        assert!(interp(&h, 5.0).is_nan());
    }
}
