//! The fluctuations report's fluctuation-dissipation section: the slowest modes'
//! autocorrelation of the trapezoidal scheme and the pair scheme against the linear
//! theory.

use super::lattice::{dynamics, reference, Case};
use super::{num, pair_default, Section, Table};
use demix::error::Error;
use demix::io::plot::{plot, Axis, Frame, Series};
use std::path::Path;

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

pub(super) fn fdt(work: &Path, out: &Path, scale: f64) -> Result<Section, Error> {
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
