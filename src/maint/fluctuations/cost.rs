//! The fluctuations report's cost sections: one 256x256 run of each scheme, and each
//! scheme's wall time per unit of physical time on the lattices section's runs.

use super::lattice::Case;
use super::{num, pair_default, text, Section, Table};
use demix::error::Error;
use std::path::Path;

/// One scheme's run on a 2D lattice of the lattices section, for the cost per unit time.
pub(super) struct PerTime {
    pub(super) label: String,
    pub(super) method: &'static str,
    pub(super) dt: f64,
    pub(super) rhs_per_step: Option<f64>,
    pub(super) wall_per_time: f64,
    /// `Var x`'s deviation from the sampler and its error, relative.
    pub(super) dev_x: (f64, f64),
    /// The same, in per cent (the table's cell).
    pub(super) cell_x: (String, String),
}

pub(super) fn cost(work: &Path, quick: bool) -> Result<Section, Error> {
    let n = if quick { 64 } else { 256 };
    let case = Case {
        n,
        ..Case::new(2, 1.0, 0.1, 0.01)
    };
    let limit = case.euler_limit()?;
    let mut t = Table::new(
        "cost",
        &[
            "scheme",
            "lattice",
            "dt",
            "steps",
            "RHS-equivalents per step",
            "noise and drift in RHS-equivalents",
            "wall per step (s)",
            "time per wall second",
            "RHS-equivalents per sweep",
            "acceptance",
        ],
    );
    let mut pair_speed = (f64::NAN, f64::NAN);
    // Physical time per wall second: Euler-Maruyama's and the pair scheme's.
    let (mut em_rate, mut pair_rate) = (f64::NAN, f64::NAN);
    for (method, dt, steps) in [
        ("euler_maruyama", 0.05 * limit, 40.0),
        ("trapezoidal", limit, 10.0),
        ("metropolis_pairs", pair_default(limit), 10.0),
    ] {
        let sets = [
            format!("solver.method={method}"),
            "solver.linear=gmres_fft".into(),
            format!("solver.dt={dt}"),
            format!("run.t_end={}", steps * dt),
            "run.outputs=1".into(),
        ];
        let sc = case.scene(&sets)?;
        let opts = demix::app::run::RunOptions {
            out: work.join(format!("cost-{method}")),
            force: true,
            quiet: true,
            ..Default::default()
        };
        let s = demix::app::run::run(sc, &opts)?;
        use demix::app::summary::SolverReport;
        match s.solver {
            Some(SolverReport::EulerMaruyama(r) | SolverReport::Trapezoidal(r)) => {
                let wall = r.integrator_wall_s / r.statistics.steps.max(1) as f64;
                if method == "euler_maruyama" {
                    em_rate = dt / wall;
                }
                t.row(vec![
                    text(method),
                    text(case.label()),
                    num(dt, 3),
                    num(r.statistics.steps as f64, 1),
                    num(r.rhs_equivalents_per_step.unwrap_or(f64::NAN), 3),
                    num(r.noise_rhs_equivalents.unwrap_or(f64::NAN), 3),
                    num(wall, 3),
                    num(dt / wall, 3),
                    text("-"),
                    text("-"),
                ]);
            }
            Some(SolverReport::MetropolisPairs(r)) => {
                let wall = r.integrator_wall_s / r.steps.max(1) as f64;
                let per_sweep = r.rhs_equivalents_per_sweep.unwrap_or(f64::NAN);
                pair_speed = (per_sweep, r.acceptance);
                pair_rate = dt / wall;
                t.row(vec![
                    text(method),
                    text(case.label()),
                    num(dt, 3),
                    num(r.steps as f64, 1),
                    num(r.rhs_equivalents_per_step.unwrap_or(f64::NAN), 3),
                    text("-"),
                    num(wall, 3),
                    num(dt / wall, 3),
                    num(per_sweep, 3),
                    num(r.acceptance, 3),
                ]);
            }
            _ => {}
        }
    }
    Ok(Section {
        title: "Cost",
        text: format!(
            "One run of each scheme on a 256x256 lattice with surface tension at `k_B = 0.1` \
               (`summary.json`'s `rhs_equivalents_per_step` and `noise_rhs_equivalents`: the \
               mean time of one pass of the noise and Ito drift over that of one right-hand \
               side of the same run). The issue's target for the noise and drift is 1 \
               RHS-equivalent; the measured cost is above it (each ordered pair draws its \
               Gaussians and takes two square roots; issue 27 vectorises the rest). The pair \
               scheme (`metropolis_pairs`) at its default step, twice the explicit limit: a \
               step is a sweep over every pair and its reverse, each sweep {:.2} \
               RHS-equivalents (`rhs_equivalents_per_sweep`; issue 38's target is at most 3 \
               with surface tension), acceptance {:.3}. Per wall second it advances {:.1} \
               times the physical time Euler-Maruyama does at its default step, on this \
               lattice and machine.",
            pair_speed.0,
            pair_speed.1,
            pair_rate / em_rate
        ),
        tables: vec![t],
        pictures: vec![],
    })
}

/// Each scheme's wall time per unit of physical time at its step, from the 2D runs of the
/// lattices section, with its `Var x` deviation from the sampler.
pub(super) fn cost_per_time(rows: Vec<PerTime>) -> Section {
    let mut t = Table::new(
        "cost_per_time",
        &[
            "lattice",
            "scheme",
            "dt",
            "RHS-equivalents per step",
            "RHS-equivalents per unit time",
            "wall s per unit time",
            "wall against euler_maruyama",
            "Var x deviation",
        ],
    );
    let mut sentences = Vec::new();
    for r in &rows {
        let em = rows
            .iter()
            .find(|e| e.label == r.label && e.method == "euler_maruyama")
            .map_or(f64::NAN, |e| e.wall_per_time);
        let per_step = r.rhs_per_step.unwrap_or(f64::NAN);
        t.row(vec![
            text(r.label.clone()),
            text(r.method),
            num(r.dt, 3),
            num(per_step, 3),
            num(per_step / r.dt, 3),
            num(r.wall_per_time, 3),
            num(r.wall_per_time / em, 3),
            r.cell_x.clone(),
        ]);
        if r.method == "metropolis_pairs" {
            sentences.push(format!(
                "on {} the pair scheme takes {:.3} of Euler-Maruyama's wall time per unit \
                 of physical time ({:.1} times less), its `Var x` {:+.2} ± {:.2} % from the \
                 sampler",
                r.label,
                r.wall_per_time / em,
                em / r.wall_per_time,
                100.0 * r.dev_x.0,
                100.0 * r.dev_x.1
            ));
        }
    }
    Section {
        title: "Cost per unit time",
        text: format!(
            "Each scheme's wall seconds per unit of physical time at the step of the lattices \
             section (the integrator's wall time, `integrator_wall_s` of `summary.json`, over \
             the time run), on the same runs: 8x8 above `T_c` at `k_B = 0.1`, `D0 = 0.3`, \
             Euler-Maruyama at 0.02 of its limit (its accurate step: the time step section \
             gives its deviations at larger ones), the trapezoidal scheme at the limit, the \
             pair scheme at its default step, twice the limit; with each run's `Var x` \
             deviation from the sampler. The RHS-equivalents are each run's own \
             (`rhs_equivalents_per_step`, timed on this small lattice). In short: {}. This \
             is not yet issue 38's measurement, which is on 128^2 at `k_B = 1` just above \
             `T_c`, with the slowest mode's relaxation time within 2 % and `Var x` within 1 % \
             of the sampler as the test of equal accuracy: here the lattice is 8x8, well \
             above `T_c`, only `Var x` is compared, and its errors are {:.1} to {:.1} %.",
            sentences.join("; "),
            100.0 * rows.iter().map(|r| r.dev_x.1).fold(f64::INFINITY, f64::min),
            100.0 * rows.iter().map(|r| r.dev_x.1).fold(0.0, f64::max),
        ),
        tables: vec![t],
        pictures: vec![],
    }
}
