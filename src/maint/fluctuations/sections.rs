//! The sections of the fluctuations report, each its runs, tables and sentences.

use super::lattice::{dynamics, reference, Case, Dynamics, Reference};
use super::pair::Pair;
use super::{deviation, num, text, Table};
use demix::error::Error;
use demix::integrate::stochastic::PAIR_DEFAULT_MULTIPLE;
use demix::io::plot::{plot, Axis, Frame, Series};
use std::path::Path;

/// One section of the report.
pub struct Section {
    /// Its heading.
    pub title: &'static str,
    /// Its sentences (numbers from its tables).
    pub text: String,
    /// Its tables.
    pub tables: Vec<Table>,
    /// Its pictures: file and caption.
    pub pictures: Vec<(String, String)>,
}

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

/// One scheme's run on a 2D lattice of the lattices section, for the cost per unit time.
struct PerTime {
    label: String,
    method: &'static str,
    dt: f64,
    rhs_per_step: Option<f64>,
    wall_per_time: f64,
    /// `Var x`'s deviation from the sampler and its error, relative.
    dev_x: (f64, f64),
    /// The same, in per cent (the table's cell).
    cell_x: (String, String),
}

/// The lattice scale's default step of the pair scheme, as the run takes it.
fn pair_default(limit: f64) -> f64 {
    PAIR_DEFAULT_MULTIPLE * limit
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

/// The linear theory's `C(t) / C(0)` of the slowest modes of `case` about its uniform
/// state at `t_mean`: `[exp(t L) C0]_xx / C0_xx`, `L` the deterministic symbol and `C0`
/// the Gaussian theory's covariance of the mode.
fn linear_decay(case: &Case, t_mean: f64) -> Result<impl Fn(f64) -> f64, Error> {
    let sc = case.scene(&[])?;
    let p = sc.physics();
    let u = p.fluid.energy(0.5, t_mean);
    let l = demix::integrate::stability::mode_symbol(&p, 0.5, u, [1, 0, 0])
        .map_err(|what| Error::Unphysical { what, t: 0.0 })?;
    let c0 = case.gaussian(t_mean)?.covariance([1, 0, 0]);
    let tr = l[0][0] + l[1][1];
    let disc = (tr * tr / 4.0 - (l[0][0] * l[1][1] - l[0][1] * l[1][0]))
        .max(0.0)
        .sqrt();
    let (a, b) = (tr / 2.0 + disc, tr / 2.0 - disc);
    Ok(move |t: f64| {
        let mut e = [[0.0; 2]; 2];
        for (x, y) in [(a, b), (b, a)] {
            let w = (x * t).exp() / (x - y);
            for r in 0..2 {
                for c in 0..2 {
                    e[r][c] += w * (l[r][c] - if r == c { y } else { 0.0 });
                }
            }
        }
        (e[0][0] * c0[0][0] + e[0][1] * c0[1][0]) / c0[0][0]
    })
}

/// The first 13 rows of a run's `autocorrelation.csv`, as numbers.
fn autocorrelation_rows(dir: &Path) -> Result<Vec<Vec<f64>>, Error> {
    let text = std::fs::read_to_string(dir.join("autocorrelation.csv"))
        .map_err(|e| Error::io("reading autocorrelation.csv", e))?;
    Ok(text
        .lines()
        .skip(1)
        .take(13)
        .map(|line| {
            line.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect())
}

fn fdt(work: &Path, out: &Path, scale: f64) -> Result<Section, Error> {
    let case = Case::new(2, 0.0, 0.01, 0.3);
    let tau = case.tau()?;
    let r = reference(&case, &work.join("fdt-sample"), 20_000, 200)?;
    let dt = tau / 16.0;
    let outputs = ((6400.0 * scale) as usize).max(200);
    let sets = [
        "solver.method=trapezoidal".into(),
        "solver.rtol=1e-6".into(),
        format!("solver.dt={dt}"),
    ];
    let d = dynamics(&case, &r, &work.join("fdt-run"), outputs, 4.0 * dt, &sets)?;
    // The pair scheme over the same outputs, at the largest step not above its default
    // that divides their spacing.
    let spacing = 4.0 * dt;
    let pair_dt = spacing / (spacing / pair_default(case.euler_limit()?)).ceil();
    let sets = [
        "solver.method=metropolis_pairs".into(),
        format!("solver.dt={pair_dt}"),
    ];
    let dp = dynamics(&case, &r, &work.join("fdt-pairs"), outputs, spacing, &sets)?;
    let pair_acceptance = dp.pairs().map_or(f64::NAN, |p| p.acceptance);
    let predict = linear_decay(&case, d.window.mean_t)?;
    let mut t = Table::new(
        "autocorrelation",
        &[
            "lag",
            "C (measured)",
            "C_err",
            "C (linear theory)",
            "C (pair scheme)",
            "C_err (pair scheme)",
        ],
    );
    let (mut meas, mut theory, mut pairs) = (Vec::new(), Vec::new(), Vec::new());
    let mut worst: f64 = 0.0;
    for (f, g) in autocorrelation_rows(&d.dir)?
        .iter()
        .zip(autocorrelation_rows(&dp.dir)?)
    {
        let want = predict(f[1]);
        t.row(vec![
            num(f[1], 4),
            num(f[2], 4),
            num(f[3], 2),
            num(want, 4),
            num(g[2], 4),
            num(g[3], 2),
        ]);
        if f[1] > 0.0 {
            worst = worst.max((g[2] - want).abs() / g[3]);
        }
        meas.push((f[1], f[2]));
        theory.push((f[1], want));
        pairs.push((g[1], g[2]));
    }
    let frame = Frame::new(
        "The slowest modes' x autocorrelation (8x8, k_B = 0.01)",
        Axis::linear("lag"),
        Axis::linear("C"),
    );
    plot(
        &out.join("autocorrelation.png"),
        &frame,
        &[
            Series::markers("measured (trapezoidal)", meas),
            Series::markers("measured (pair scheme)", pairs),
            Series::line("exp(t L) C0, linear theory", theory),
        ],
    )?;
    Ok(Section {
        title: "Fluctuation-dissipation",
        text: format!(
            "At equilibrium the slowest modes' `x` autocorrelation decays as the deterministic \
             linear theory's symbol `L(k)` says a perturbation decays, `C(t) / C(0) = \
             [exp(t L) C0]_xx / C0_xx` with `C0` the Gaussian theory's covariance of the mode \
             (no fit). 8x8 at `k_B = 0.01`, `D0 = 0.3`: the trapezoidal scheme at a sixteenth \
             of the slowest relaxation time ({tau:.1}), over {outputs} outputs a quarter of it \
             apart. Errors are over time origins taken as independent (they are not: a lower \
             bound, most so at the longest lags). The pair scheme (`metropolis_pairs`) over the \
             same outputs at `dt = {pair_dt:.2}` ({pair_multiple:.2} times the explicit limit, \
             the largest step not above its default that divides the outputs' spacing; \
             acceptance {pair_acceptance:.3}): its largest deviation from the linear theory \
             at a lag above 0 is {worst:.1} of its errors.",
            pair_multiple = pair_dt / case.euler_limit()?,
        ),
        tables: vec![t],
        pictures: vec![(
            "autocorrelation.png".into(),
            "C(t) / C(0) of the slowest modes: measured (points; the trapezoidal scheme and the pair scheme) and the linear theory (line)"
                .into(),
        )],
    })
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

fn cost(work: &Path, quick: bool) -> Result<Section, Error> {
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
fn cost_per_time(rows: Vec<PerTime>) -> Section {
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
