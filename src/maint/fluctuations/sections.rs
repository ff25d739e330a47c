//! The sections of the fluctuations report, each its runs, tables and sentences.

use super::cost::{cost, cost_per_time, PerTime};
use super::fdt::fdt;
use super::lattice::{dynamics, reference, Case, Dynamics, Reference};
use super::pair::Pair;
use super::{deviation, num, pair_default, text, Section, Table};
use demix::error::Error;
use demix::integrate::stochastic::PAIR_DEFAULT_MULTIPLE;
use demix::io::plot::{plot, Axis, Frame, Series};
use std::path::Path;

/// Every section, in order.
pub fn all(work: &Path, out: &Path, quick: bool) -> Result<Vec<Section>, Error> {
    let scale = if quick { 0.1 } else { 1.0 };
    let (lattice_section, per_time) = lattices(work, scale)?;
    Ok(vec![
        two_particles(scale),
        two_particles_pairs(scale),
        gaussian(work, out, scale)?,
        lattice_section,
        timestep(work, out, scale)?,
        energy(work, scale)?,
        fdt(work, out, scale)?,
        boundary(work, scale)?,
        cost(work, quick)?,
        cost_per_time(per_time),
    ])
}

fn pm(v: (f64, f64)) -> String {
    format!("{:.5e} ± {:.1e}", v.0, v.1)
}

fn two_particles(scale: f64) -> Section {
    let mut t = Table::new(
        "two_particles",
        &[
            "S0",
            "drift",
            "h",
            "Var x_1",
            "quadrature",
            "deviation",
            "Var T_1",
            "quadrature T",
            "deviation T",
        ],
    );
    let replicas = (2000.0 * scale).max(50.0) as u32;
    let mut without = 0.0;
    for (soret, drift) in [(0.0, true), (0.0, false), (0.5, true), (0.5, false)] {
        let p = Pair::new(soret, 0.1);
        let (qx, qt, _) = p.quadrature();
        for h in [0.04, 0.02] {
            let [x, tt] = p.dynamics(h, drift, replicas, 200);
            if soret == 0.0 && !drift && h == 0.02 {
                without = 100.0 * (x.0 / qx - 1.0);
            }
            t.row(vec![
                num(soret, 2),
                text(if drift { "yes" } else { "no" }),
                num(h, 2),
                (demix::number::fmt_f64(x.0), pm(x)),
                num(qx, 6),
                deviation(x.0, x.1, qx),
                (demix::number::fmt_f64(tt.0), pm(tt)),
                num(qt, 6),
                deviation(tt.0, tt.1, qt),
            ]);
        }
    }
    Section {
        title: "Two particles against quadrature",
        text: format!(
            "MODEL.md section 9's check, with the library's pair fluxes and pair increments: \
             two particles of `N0 = 9.49` joined by one pair (`K = 1`, `D0 = 2`, \
             `kappa = 0.45`, `k_B = 0.1`, `x = 1/2`, `T = 1.3`), Euler-Maruyama on {replicas} \
             independent pairs sampled 200 times each (every 10 time units after 60), \
             against 2D quadrature of `exp((S_1 + S_2) / k_B)` at fixed totals. With the \
             Ito drift the variances approach quadrature as the step shrinks (first order); \
             without it `Var x_1` stays high ({without:+.2} % at `h = 0.02`, Soret off), as \
             MODEL.md section 9 says (`tests/it/fluctuations.rs` fails without the drift)."
        ),
        tables: vec![t],
        pictures: vec![],
    }
}

/// The accurate Euler-Maruyama step of the two-particle check (the table above).
const EM_STEP: f64 = 0.02;

/// The pair moves of MODEL.md section 10 on the same two particles, at 1 to 1000 times
/// [`EM_STEP`], against the same quadrature.
fn two_particles_pairs(scale: f64) -> Section {
    let mut t = Table::new(
        "two_particles_pairs",
        &[
            "S0",
            "h / 0.02",
            "h",
            "acceptance",
            "Var x_1",
            "deviation",
            "<T_1>",
            "quadrature <T_1>",
            "deviation <T>",
            "Var T_1",
            "deviation T",
        ],
    );
    let multiples = [1.0, 10.0, 100.0, 1000.0];
    let chains = (400.0 * scale).max(40.0) as u32;
    let many = (2000.0 * scale).max(40.0) as u32;
    let mut worst: f64 = 0.0;
    let mut last_acceptance = f64::NAN;
    for soret in [0.0, 0.5] {
        let p = Pair::new(soret, 0.1);
        let (qx, qt, qm) = p.quadrature();
        for multiple in multiples {
            let h = multiple * EM_STEP;
            // Samples 10 time units and at least 10 moves apart, after 60 time units and
            // at least 200 moves; fewer samples at the smallest step (500 moves each),
            // more chains at the largest (they mix slowly but cost little).
            let every = ((10.0 / h).round() as u64).max(10);
            let samples = if multiple == 1.0 { 40 } else { 200 };
            let burn = ((60.0 / h).round() as u64).max(200);
            let reps = if multiple == 1000.0 { many } else { chains };
            let c = p.pair_moves(h, reps, (burn, every, samples));
            let [x, m, tt] = c.moments;
            for (v, want) in [(x, qx), (m, qm), (tt, qt)] {
                worst = worst.max((v.0 - want).abs() / v.1);
            }
            last_acceptance = c.acceptance;
            t.row(vec![
                num(soret, 2),
                num(multiple, 1),
                num(h, 2),
                num(c.acceptance, 3),
                (demix::number::fmt_f64(x.0), pm(x)),
                deviation(x.0, x.1, qx),
                (
                    demix::number::fmt_f64(m.0),
                    format!("{:.6} ± {:.1e}", m.0, m.1),
                ),
                num(qm, 7),
                deviation(m.0, m.1, qm),
                (demix::number::fmt_f64(tt.0), pm(tt)),
                deviation(tt.0, tt.1, qt),
            ]);
        }
    }
    let text = format!(
        "The Metropolis-adjusted pair moves (MODEL.md section 10; `solver.method = \
         \"metropolis_pairs\"`, the library's `isolated_pair_move` with the drift) on the \
         same two particles, at move steps `h` of 1 to 1000 times the accurate \
         Euler-Maruyama step 0.02, against the same quadrature: independent chains, each \
         from an equilibrium state, sampled every 10 time units (and at least 10 moves \
         apart) after 60 (and at least 200 moves); {chains} chains ({many} at the largest \
         step) of 200 samples (40 at the smallest), the errors over the chains. The equilibrium \
         is exact at any step: the largest deviation is {worst:.1} standard errors, with no \
         step error to allow for, while the acceptance falls to {last_acceptance:.3} at \
         `h = 20`."
    );
    Section {
        title: "Two particles: the pair moves against quadrature",
        text,
        tables: vec![t],
        pictures: vec![],
    }
}

fn gaussian(work: &Path, out: &Path, scale: f64) -> Result<Section, Error> {
    let mut t = Table::new(
        "gaussian",
        &[
            "lattice",
            "k_B",
            "Var x (sampler)",
            "Var x (theory)",
            "deviation x",
            "Var T (sampler)",
            "Var T (theory)",
            "deviation T",
        ],
    );
    let mut s_table = Table::new(
        "structure",
        &["q", "k", "S (sampler)", "S_err", "S (theory)"],
    );
    let sweeps = (40_000.0 * scale) as u64;
    let mut series = Vec::new();
    for q in [0.0, 1.0] {
        let case = Case::new(2, q, 0.002, 0.01);
        let r = reference(
            &case,
            &work.join(format!("gaussian-q{q}")),
            sweeps.max(2000),
            400,
        )?;
        let t_mean = r.summary.mean_t.expect("a window");
        let g = case.gaussian(t_mean)?;
        let (gx, gt) = g.variances();
        let (vx, vt) = (
            r.summary.variance_x.expect("blocks"),
            r.summary.variance_t.expect("blocks"),
        );
        t.row(vec![
            text(case.label()),
            num(case.k_b, 3),
            (demix::number::fmt_f64(vx.0), pm(vx)),
            num(gx, 5),
            deviation(vx.0, vx.1, gx),
            (demix::number::fmt_f64(vt.0), pm(vt)),
            num(gt, 5),
            deviation(vt.0, vt.1, gt),
        ]);
        let text_of = std::fs::read_to_string(r.dir.join("structure_mean.csv"))
            .map_err(|e| Error::io("reading structure_mean.csv", e))?;
        let theory = g.shells();
        let mut points = Vec::new();
        for (line, (k, s)) in text_of.lines().skip(1).zip(&theory) {
            let f: Vec<f64> = line
                .split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect();
            s_table.row(vec![
                num(q, 1),
                num(*k, 4),
                num(f[1], 5),
                num(f[2], 2),
                num(*s, 5),
            ]);
            points.push((*k, f[1]));
        }
        series.push(Series::markers(format!("sampler, q = {q}"), points));
        series.push(Series::line(format!("Gaussian theory, q = {q}"), theory));
    }
    let frame = Frame::new(
        "S(k) at k_B = 0.002 (8x8, T = 1.3)",
        Axis::linear("k"),
        Axis::linear("S(k)"),
    );
    plot(&out.join("structure.png"), &frame, &series)?;
    Ok(Section {
        title: "The sampler against the Gaussian theory",
        text: format!(
            "`demix sample` ({sweeps} sweeps, a tenth burn-in, blocks of 400 sweeps) on 8x8 \
             (`N0 = 9.49`, `T = 1.3` above `T_c`) at `k_B = 0.002`, where the Gaussian \
             theory (`demix::physics::gaussian`, checked to round-off against the one \
             `tests/it/fluctuating.rs` writes from MODEL.md) is exact to first order: the \
             per-particle variances and `S(k)`, flat without surface tension and rising \
             towards small `k` with it."
        ),
        tables: vec![t, s_table],
        pictures: vec![("structure.png".into(), "S(k): the sampler (points) and the Gaussian theory (lines), without and with surface tension".into())],
    })
}

/// The dynamics of `case` from `r` with `method` at step `dt`: 400 outputs (times
/// `scale`) half the slowest relaxation time apart.
#[allow(clippy::too_many_arguments)]
fn on(
    case: &Case,
    r: &Reference,
    work: &Path,
    tag: &str,
    method: &str,
    linear: &str,
    dt: f64,
    scale: f64,
) -> Result<Dynamics, Error> {
    let tau = case.tau()?;
    let spacing = (0.5 * tau / dt).ceil() * dt;
    let outputs = ((400.0 * scale) as usize).max(20);
    let mut sets = vec![format!("solver.method={method}"), format!("solver.dt={dt}")];
    if method != "metropolis_pairs" {
        sets.push(format!("solver.linear={linear}"));
        sets.push("solver.rtol=1e-4".into());
    }
    dynamics(
        case,
        r,
        &work.join(format!("{tag}-{method}-{dt}")),
        outputs,
        spacing,
        &sets,
    )
}

fn lattices(work: &Path, scale: f64) -> Result<(Section, Vec<PerTime>), Error> {
    let mut t = Table::new(
        "lattices",
        &[
            "lattice",
            "scheme",
            "dt",
            "Var x",
            "sampler",
            "deviation x",
            "Var T",
            "sampler T",
            "deviation T",
            "splits",
            "reflections",
            "acceptance",
        ],
    );
    let mut per_time = Vec::new();
    for (case, linear) in [
        (Case::new(2, 0.0, 0.1, 0.3), "faer"),
        (Case::new(2, 1.0, 0.1, 0.3), "gmres_fft"),
        (Case::new(3, 0.0, 0.1, 0.3), "gmres_fft"),
    ] {
        let limit = case.euler_limit()?;
        let tag = format!("lattice-{}d-q{}", case.dim, case.q);
        let r = reference(&case, &work.join(format!("{tag}-sample")), 20_000, 200)?;
        for (method, dt) in [
            ("euler_maruyama", 0.02 * limit),
            ("trapezoidal", limit),
            ("metropolis_pairs", pair_default(limit)),
        ] {
            let d = on(&case, &r, work, &tag, method, linear, dt, scale)?;
            let (vx, vt) = (
                d.window.variance_x.expect("blocks"),
                d.window.variance_t.expect("blocks"),
            );
            let (sx, st) = (
                r.summary.variance_x.expect("blocks"),
                r.summary.variance_t.expect("blocks"),
            );
            let cell_x = deviation(vx.0, vx.1.hypot(sx.1), sx.0);
            let (splits, reflections, acceptance) = match (d.fixed(), d.pairs()) {
                (Some(f), _) => (
                    num(f.statistics.splits as f64, 1),
                    num(f.statistics.reflections as f64, 1),
                    text("-"),
                ),
                (None, Some(p)) => (text("-"), text("-"), num(p.acceptance, 3)),
                (None, None) => (text("-"), text("-"), text("-")),
            };
            if case.dim == 2 {
                per_time.push(PerTime {
                    label: case.label(),
                    method,
                    dt,
                    rhs_per_step: d.rhs_equivalents_per_step(),
                    wall_per_time: d.wall_s() / d.time,
                    dev_x: (vx.0 / sx.0 - 1.0, vx.1.hypot(sx.1) / sx.0),
                    cell_x: cell_x.clone(),
                });
            }
            t.row(vec![
                text(case.label()),
                text(method),
                num(dt, 3),
                (demix::number::fmt_f64(vx.0), pm(vx)),
                (demix::number::fmt_f64(sx.0), pm(sx)),
                cell_x,
                (demix::number::fmt_f64(vt.0), pm(vt)),
                (demix::number::fmt_f64(st.0), pm(st)),
                deviation(vt.0, vt.1.hypot(st.1), st.0),
                splits,
                reflections,
                acceptance,
            ]);
        }
    }
    let section = Section {
        title: "The dynamics against the sampler",
        text: "Above `T_c` at `k_B = 0.1` (`D0 = 0.3`, so the slowest mode relaxes in a few \
               hundred time units): the sampler (20 000 sweeps), then each scheme from the \
               sampler's last state, averaged over outputs half the slowest relaxation time \
               apart. Euler-Maruyama at 0.02 of its stability limit, the trapezoidal scheme at \
               the limit (GMRES with the FFT preconditioner on its Newton systems with surface \
               tension and in 3D, faer's LU otherwise), and the Metropolis-adjusted pair steps \
               (`metropolis_pairs`) at their default step, twice that limit (splits and \
               reflections are the fixed-step schemes'; the pair scheme never leaves the \
               domain, and its acceptance is the fraction of pair moves accepted). \
               `tests/it/fluctuating.rs` and `tests/it/pair_steps.rs` assert the same \
               comparison on shorter runs."
            .into(),
        tables: vec![t],
        pictures: vec![],
    };
    Ok((section, per_time))
}

/// The least-squares slope of `ln |d|` against `ln dt` over the points whose deviation
/// exceeds twice its error.
fn order(points: &[(f64, f64, f64)]) -> Option<f64> {
    let p: Vec<(f64, f64)> = points
        .iter()
        .filter(|(_, d, e)| d.abs() > 2.0 * e)
        .map(|(h, d, _)| (h.ln(), d.abs().ln()))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let (mx, my) = (
        p.iter().map(|q| q.0).sum::<f64>() / n,
        p.iter().map(|q| q.1).sum::<f64>() / n,
    );
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    Some(sxy / sxx)
}

fn timestep(work: &Path, out: &Path, scale: f64) -> Result<Section, Error> {
    let case = Case::new(2, 0.0, 0.1, 0.3);
    let limit = case.euler_limit()?;
    let r = reference(&case, &work.join("timestep-sample"), 40_000, 200)?;
    let (sx, st) = (
        r.summary.variance_x.expect("blocks"),
        r.summary.variance_t.expect("blocks"),
    );
    let mut t = Table::new(
        "timestep",
        &[
            "scheme",
            "dt / explicit limit",
            "dt",
            "Var x deviation",
            "Var T deviation",
            "acceptance",
        ],
    );
    let mut orders = Vec::new();
    let mut series = Vec::new();
    for (method, fractions) in [
        ("euler_maruyama", vec![0.16, 0.08, 0.04, 0.02]),
        ("trapezoidal", vec![4.0, 2.0, 1.0, 0.5]),
        ("metropolis_pairs", vec![8.0, 4.0, 2.0, 1.0, 0.5]),
    ] {
        let mut px = Vec::new();
        let mut pt = Vec::new();
        for f in fractions {
            let d = on(
                &case,
                &r,
                work,
                "timestep",
                method,
                "faer",
                f * limit,
                2.0 * scale,
            )?;
            let (vx, vt) = (
                d.window.variance_x.expect("blocks"),
                d.window.variance_t.expect("blocks"),
            );
            let ex = vx.1.hypot(sx.1);
            let et = vt.1.hypot(st.1);
            px.push((f * limit, vx.0 / sx.0 - 1.0, ex / sx.0));
            pt.push((f * limit, vt.0 / st.0 - 1.0, et / st.0));
            t.row(vec![
                text(method),
                num(f, 2),
                num(f * limit, 3),
                deviation(vx.0, ex, sx.0),
                deviation(vt.0, et, st.0),
                d.pairs().map_or(text("-"), |p| num(p.acceptance, 3)),
            ]);
        }
        orders.push((method, order(&px), order(&pt)));
        series.push(Series::markers(
            format!("{method}: Var T"),
            pt.iter().map(|p| (p.0, 100.0 * p.1.abs())).collect(),
        ));
        series.push(Series::markers(
            format!("{method}: Var x"),
            px.iter().map(|p| (p.0, 100.0 * p.1.abs())).collect(),
        ));
    }
    let frame = Frame::new(
        "|deviation| from the sampler against the step (8x8, k_B = 0.1)",
        Axis::log("dt"),
        Axis::log("|deviation|, %"),
    );
    plot(&out.join("timestep.png"), &frame, &series)?;
    let fmt = |o: Option<f64>| {
        o.map_or("not resolved (deviations within 2 errors)".into(), |v| {
            format!("{v:.2}")
        })
    };
    let mut text = format!(
        "The stationary variances against the step, on 8x8 above `T_c` (`k_B = 0.1`, \
         `D0 = 0.3`), from the sampler's equilibrium (40 000 sweeps), each run over outputs \
         half the slowest relaxation time apart. The explicit limit `2 / rho` is {limit:.3}. \
         The order is the slope of `ln |deviation|` against `ln dt` over the steps whose \
         deviation exceeds twice its error (the pair scheme, `metropolis_pairs`, has an \
         exact equilibrium at any step: its deviations are statistical, and its acceptance \
         is given):"
    );
    for (m, ox, ot) in orders {
        text += &format!("\n- {m}: Var x {}, Var T {}", fmt(ox), fmt(ot));
    }
    Ok(Section {
        title: "The time step",
        text,
        tables: vec![t],
        pictures: vec![(
            "timestep.png".into(),
            "The variances' deviation from the sampler against the step".into(),
        )],
    })
}

fn energy(work: &Path, scale: f64) -> Result<Section, Error> {
    let case = Case::new(2, 1.0, 0.1, 0.3);
    let limit = case.euler_limit()?;
    let r = reference(&case, &work.join("energy-sample"), 10_000, 200)?;
    let mut t = Table::new(
        "energy",
        &[
            "scheme",
            "dt",
            "steps",
            "mean |dE| per step / E",
            "largest |dE| / E",
            "energy drift",
        ],
    );
    let mut pair_drift: f64 = 0.0;
    for (method, linear, fractions) in [
        ("euler_maruyama", "faer", vec![0.08, 0.04, 0.02]),
        ("trapezoidal", "gmres_fft", vec![4.0, 2.0, 1.0]),
        ("metropolis_pairs", "", vec![8.0, PAIR_DEFAULT_MULTIPLE]),
    ] {
        for f in fractions {
            let d = on(
                &case,
                &r,
                work,
                "energy",
                method,
                linear,
                f * limit,
                0.25 * scale,
            )?;
            let e0 = first_energy(&d.dir)?;
            let drift = last_energy(&d.dir)? / e0 - 1.0;
            let row = match (d.fixed(), d.pairs()) {
                (Some(r), _) => {
                    let s = &r.statistics;
                    let steps = s.steps.max(1) as f64;
                    vec![
                        num(steps, 1),
                        num(s.energy_corrected / steps / e0, 3),
                        num(s.largest_energy_correction / e0, 3),
                    ]
                }
                (None, Some(p)) => {
                    pair_drift = pair_drift.max(drift.abs());
                    vec![num(p.steps as f64, 1), text("none"), text("none")]
                }
                (None, None) => vec![text("-"), text("-"), text("-")],
            };
            let mut cells = vec![text(method), num(f * limit, 3)];
            cells.extend(row);
            cells.push(num(drift, 2));
            t.row(cells);
        }
    }
    Ok(Section {
        title: "Energy with surface tension",
        text: format!(
            "Without surface tension both schemes keep `sum U` to round-off (pair by pair: \
               `tests/it/fluctuating.rs`). With it, a finite step does not keep `E = sum U + \
               E_st`: the change has zero mean to first order (the Ito drift cancels the \
               noise's second-order term), not to second: uncorrected, the errors add up to a \
               drift that heats the lattice in proportion to the step. Each step's error is \
               removed by an equal shift of every `U`; the table gives the error a step made \
               (`energy_corrected / steps` of `summary.json`, relative to `E`) against the \
               step, first order in it, and the drift left, round-off. The pair scheme \
               (`metropolis_pairs`, at {f8} and {fd} times the explicit limit) makes no \
               error to correct: each pair move takes its partner's `U` from the conserved \
               `E`, `E_st` included, so the energy's drift over the run, uncorrected, is \
               round-off (at most {pair_drift:.1e} relative).",
            f8 = 8.0,
            fd = PAIR_DEFAULT_MULTIPLE,
        ),
        tables: vec![t],
        pictures: vec![],
    })
}

/// The `energy` column of a run's trace: its first and last values.
fn trace_energy(dir: &Path) -> Result<Vec<f64>, Error> {
    let text = std::fs::read_to_string(dir.join("trace.csv"))
        .map_err(|e| Error::io("reading trace.csv", e))?;
    let mut lines = text.lines();
    let k = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .position(|h| h == "energy")
        .unwrap_or(2);
    Ok(lines
        .filter_map(|l| l.split(',').nth(k)?.parse().ok())
        .collect())
}

fn first_energy(dir: &Path) -> Result<f64, Error> {
    Ok(*trace_energy(dir)?.first().unwrap_or(&f64::NAN))
}

fn last_energy(dir: &Path) -> Result<f64, Error> {
    Ok(*trace_energy(dir)?.last().unwrap_or(&f64::NAN))
}

fn boundary(work: &Path, scale: f64) -> Result<Section, Error> {
    let case = Case {
        n: 32,
        ..Case::new(2, 0.0, 1.0, 0.01)
    };
    let r = reference(
        &case,
        &work.join("boundary-sample"),
        (4000.0 * scale).max(400.0) as u64,
        40,
    )?;
    let tau = 400.0;
    let limit = case.euler_limit()?;
    let d = dynamics(
        &case,
        &r,
        &work.join("boundary-em"),
        ((100.0 * scale) as usize).max(10),
        tau,
        &[
            "solver.method=euler_maruyama".into(),
            format!("solver.dt={}", 0.05 * limit),
        ],
    )?;
    let s = &d.fixed().expect("Euler-Maruyama's report").statistics;
    let time = d.window.samples as f64 * tau;
    let per = s.reflections as f64 / (case.n * case.n) as f64 / time;
    // The first bin's density and its Poisson error (outputs taken as independent).
    let hist = |dir: &Path| -> Result<(f64, f64), Error> {
        let text = std::fs::read_to_string(dir.join("histograms.csv"))
            .map_err(|e| Error::io("reading histograms.csv", e))?;
        let field = |k: usize| -> f64 {
            text.lines()
                .nth(1)
                .and_then(|l| l.split(',').nth(k)?.parse().ok())
                .unwrap_or(f64::NAN)
        };
        let (count, density) = (field(3), field(4));
        Ok((density, density / count.sqrt()))
    };
    let mut t = Table::new(
        "boundary",
        &[
            "run",
            "density of x in [0, 0.01)",
            "error",
            "reflections per particle per unit time",
        ],
    );
    let (sd, se) = hist(&r.dir)?;
    let (ed, ee) = hist(&d.dir)?;
    t.row(vec![text("sampler"), num(sd, 3), num(se, 2), text("-")]);
    t.row(vec![
        text("Euler-Maruyama"),
        num(ed, 3),
        num(ee, 2),
        num(per, 3),
    ]);
    Ok(Section {
        title: "The boundary x = 0",
        text: "MODEL.md section 9 says the continuous equations keep `0 < x < 1` because `A` \
               vanishes at `x = 0, 1`. `A = D_i T_i + D_j T_j` does not vanish when only `x_i` \
               does: the noise on `N_i` keeps its neighbours' share, while the entropy's push \
               away grows only as `ln(1 / x_i)`. So `x = 0` and `x = 1` are regular boundaries: \
               paths reach them, and `exp(S / k_B)`, finite there, is their law with the \
               zero-flux condition. At the physical `k_B = 1` (32x32, `T = 1.3`) the density of \
               `x` at the boundary is the sampler's, and Euler-Maruyama reflects particles \
               back (along `M e_i`, keeping mass and energy) at the rate below. Errors are the \
               counts' Poisson errors (outputs taken as independent). A finding against \
               MODEL.md, reported in the issue."
            .into(),
        tables: vec![t],
        pictures: vec![],
    })
}
