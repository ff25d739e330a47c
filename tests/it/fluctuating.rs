//! Fluctuating lattices above `T_c` (MODEL.md section 9) against independent references:
//! `demix sample`'s Monte Carlo of `exp(S / k_B)` against the Gaussian theory written here
//! from MODEL.md, and the dynamics (Euler-Maruyama and trapezoidal) against the sampler;
//! the conservation laws; determinism over threads, checkpoints and `k_B = 0`.
//!
//! The Gaussian theory: at small `k_B` the fluctuations of each lattice mode `k != 0` of
//! `(x, U)` are Gaussian with precision `(-H + diag(N0^2 (-c) phi(k) / T, 0)) / k_B`,
//! `H` the Hessian of one particle's `S(x, U)` and `phi(k) = sum_r F(r) (1 - cos k.r)` the
//! surface term (0 without surface tension): `S(k)` is `k_B` times the `xx` entry of its
//! inverse, flat in `k` for `q = 0`; the per-particle variances are the means over the
//! `N - 1` modes.

use crate::linear_theory::{base, Theory};
use demix::app::run::{run, RunOptions};
use demix::app::sample::{sample, SampleOptions, SampleSettings};
use demix::app::summary::{SolverReport, Summary, WindowReport};
use demix::scene::{self, ValidScene};
use std::f64::consts::PI;
use std::path::Path;

/// An 8x8 lattice of `N0 = 9.49` at `T = 1.3` above `T_c`, faster mass diffusion than the
/// default (`D0 = 0.1`), with `overrides`.
fn theory(q: f64, dim: usize) -> Theory {
    let (n, side) = if dim == 2 {
        (8, 45.0)
    } else {
        (6, 6.0 * 5.625)
    };
    Theory {
        dim,
        n,
        side,
        d0: 0.1,
        t0: 1.3,
        q,
        ..base()
    }
}

fn scene_of(th: &Theory, extra: &[String]) -> ValidScene {
    let mut o = th.overrides();
    o.extend_from_slice(extra);
    let base = r#"{ "name": "fluctuating", "run": { "t_end": 1000, "snapshots": 0 } }"#;
    scene::parse(base, &o).unwrap().validate().unwrap()
}

/// The Gaussian theory at `k_B` about the uniform state `(x0, t0)` of `th`.
struct Gaussian {
    th: Theory,
    k_b: f64,
}

impl Gaussian {
    /// `T_x`, `T_U`: the temperature's derivatives at fixed `U` and `x`.
    fn t_grad(&self) -> [f64; 2] {
        let d = self.th.dim as f64;
        [-4.0 * self.th.eps0() / d, 2.0 / (d * self.th.n_mol())]
    }

    /// The covariance of mode `m`'s `(x, U)` amplitudes (2x2).
    fn covariance(&self, m: [i64; 3]) -> [[f64; 2]; 2] {
        let th = &self.th;
        let (x, t, mass) = (th.x0, th.t0, th.n_mol());
        let [tx, tu] = self.t_grad();
        let mu_x = t / (x * (1.0 - x)) - 4.0 * th.alpha * th.n0 * th.a();
        let sxx = -mass * (mu_x / t - 2.0 * th.eps0() * tx / (t * t));
        let sxu = -tx / (t * t);
        let suu = -tu / (t * t);
        let (_, phi) = th.symbols(m);
        let c = -2.0 * th.q * th.alpha * th.a() / th.integral_f();
        let p = [[-sxx + mass * mass * (-c) * phi / t, -sxu], [-sxu, -suu]];
        let det = p[0][0] * p[1][1] - p[0][1] * p[1][0];
        let kb = self.k_b;
        [
            [kb * p[1][1] / det, -kb * p[0][1] / det],
            [-kb * p[1][0] / det, kb * p[0][0] / det],
        ]
    }

    /// Every lattice wavevector `m != 0`, each coordinate in `0..n`.
    fn modes(&self) -> Vec<[i64; 3]> {
        let n = self.th.n as i64;
        let z = if self.th.dim == 3 { n } else { 1 };
        let mut v = Vec::new();
        for c in 0..z {
            for b in 0..n {
                for a in 0..n {
                    if (a, b, c) != (0, 0, 0) {
                        v.push([a, b, c]);
                    }
                }
            }
        }
        v
    }

    /// The per-particle variances of `x` and `T` within one state (the means over the
    /// modes `k != 0`, as a sample's variance across its particles is).
    fn variances(&self) -> (f64, f64) {
        let [tx, tu] = self.t_grad();
        let modes = self.modes();
        let n = (modes.len() + 1) as f64;
        let (mut vx, mut vt) = (0.0, 0.0);
        for m in modes {
            let c = self.covariance(m);
            vx += c[0][0];
            vt += tx * tx * c[0][0] + 2.0 * tx * tu * c[0][1] + tu * tu * c[1][1];
        }
        (vx / n, vt / n)
    }

    /// `S` of each shell `s = round(|m|)` (the minimal alias of `m`), averaged over its
    /// wavevectors as `structure_mean.csv` averages, by shell index.
    fn shells(&self) -> Vec<(usize, f64)> {
        let n = self.th.n as i64;
        let mut sums: std::collections::BTreeMap<usize, (f64, usize)> = Default::default();
        for m in self.modes() {
            let alias = |c: i64| {
                let c = c.rem_euclid(n);
                c.min(n - c)
            };
            let m2: i64 = m
                .iter()
                .take(self.th.dim)
                .map(|&c| alias(c) * alias(c))
                .sum();
            let shell = (m2 as f64).sqrt().round() as usize;
            let e = sums.entry(shell).or_default();
            e.0 += self.covariance(m)[0][0];
            e.1 += 1;
        }
        sums.into_iter()
            .map(|(s, (v, c))| (s, v / c as f64))
            .collect()
    }
}

/// The sampler of `sc` in `dir` for `sweeps` (a tenth burn-in, a row every `every`).
fn sampled(
    sc: ValidScene,
    dir: &Path,
    sweeps: u64,
    every: u64,
) -> demix::app::sample::SampleSummary {
    let opts = SampleOptions {
        out: dir.to_path_buf(),
        force: false,
        quiet: true,
        settings: SampleSettings::new(sweeps, None, Some(every)).unwrap(),
        interrupt: None,
    };
    let summary = sample(sc, &opts).unwrap();
    // Its trace carries a sampler's columns only (no integrator counters), by sweep.
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    let head = lines.next().unwrap();
    assert_eq!(head, demix::io::trace::SAMPLER_COLUMNS.join(","));
    let last = lines.last().unwrap().split(',').next().unwrap();
    assert_eq!(last, sweeps.to_string(), "the last row's sweep");
    summary
}

/// `structure_mean.csv` of `dir`: `(k, S, S_err)` by row.
fn structure_mean(dir: &Path) -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(dir.join("structure_mean.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l
                .split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect();
            (f[0], f[1], f[2])
        })
        .collect()
}

/// `a` against `want` within `sigmas` standard errors `se` plus the relative bias `bias`.
fn within(what: &str, a: f64, se: f64, want: f64, sigmas: f64, bias: f64) {
    let allowed = sigmas * se + bias * want.abs();
    eprintln!(
        "{what}: {a:.6e} +- {se:.1e} against {want:.6e} ({:+.2} %, allowed {:.2} %)",
        100.0 * (a / want - 1.0),
        100.0 * allowed / want.abs()
    );
    assert!(
        (a - want).abs() <= allowed,
        "{what}: {a} +- {se} against {want}"
    );
}

/// At small `k_B` the sampler's per-particle variances of `x` and `T` and its `S(k)`
/// (flat without surface tension, rising towards small `k` with it) are the Gaussian
/// theory's, within 3 standard errors and 1 % for the non-Gaussian corrections (of order
/// `k_B`).
#[test]
fn the_sampler_reaches_the_gaussian_theory_at_small_kb() {
    for q in [0.0, 1.0] {
        let th = theory(q, 2);
        let k_b = 0.002;
        let sc = scene_of(
            &th,
            &[
                format!("fluctuations.k_B={k_b}"),
                "solver.method=euler_maruyama".into(),
            ],
        );
        let dir = tempfile::TempDir::new().unwrap();
        let s = sampled(sc, dir.path(), 20_000, 400);
        let (vx, ex) = s.variance_x.unwrap();
        let (vt, et) = s.variance_t.unwrap();
        let g = Gaussian {
            th: Theory {
                t0: s.mean_t.unwrap(),
                ..th
            },
            k_b,
        };
        let (gx, gt) = g.variances();
        within(&format!("q = {q}: Var x"), vx, ex, gx, 3.0, 0.01);
        within(&format!("q = {q}: Var T"), vt, et, gt, 3.0, 0.01);
        let dk = 2.0 * PI / th.side;
        let measured = structure_mean(dir.path());
        for (shell, want) in g.shells() {
            let (k, got, se) = measured
                .iter()
                .copied()
                .find(|(k, _, _)| (k / dk).round() as usize == shell)
                .expect("the shell is measured");
            within(&format!("q = {q}: S(k = {k:.3})"), got, se, want, 3.0, 0.01);
        }
        if q == 0.0 {
            let flat = g.shells();
            assert!(flat
                .iter()
                .all(|(_, v)| (v / flat[0].1 - 1.0).abs() < 1e-12));
        }
    }
}

/// The equilibrium of `sc` by the sampler (20 000 sweeps), its last state's snapshot, and
/// its variances.
struct Reference {
    _dir: tempfile::TempDir,
    snapshot: std::path::PathBuf,
    var_x: (f64, f64),
    var_t: (f64, f64),
    blocks: Vec<BlockRow>,
}

/// A row of `block_moments.csv`: `l`, and `<dx^2>`, the Binder cumulant and the width of
/// `P_l`, each with its jackknife error.
#[derive(Debug)]
struct BlockRow {
    l: usize,
    m2: (f64, f64),
    binder: (f64, f64),
    width: (f64, f64),
}

fn block_rows(dir: &Path) -> Vec<BlockRow> {
    let text = std::fs::read_to_string(dir.join("block_moments.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = |name: &str| head.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|c| c.parse().unwrap_or(f64::NAN))
                .collect();
            let pair = |name: &str| (v[at(name)], v[at(&format!("{name}_err"))]);
            BlockRow {
                l: v[0] as usize,
                m2: pair("m2"),
                binder: pair("binder"),
                width: pair("width"),
            }
        })
        .collect()
}

fn reference(sc: &ValidScene) -> Reference {
    let text = serde_json::to_string(sc.scene()).unwrap();
    let sets = [
        "run.snapshots=1".to_string(),
        "run.snapshot_format=csv".into(),
    ];
    let sc = scene::parse(&text, &sets).unwrap().validate().unwrap();
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("sample");
    let s = sampled(sc, &out, 20_000, 200);
    Reference {
        snapshot: out.join("snapshots/0100.csv"),
        var_x: s.variance_x.unwrap(),
        var_t: s.variance_t.unwrap(),
        blocks: block_rows(&out),
        _dir: dir,
    }
}

/// The dynamics of `sc` (with `sets`) from the reference's last state to `t_end`, averaged
/// over 200 outputs: its window and its summary's solver report.
fn dynamics(
    sc: &ValidScene,
    r: &Reference,
    t_end: f64,
    sets: &[String],
) -> (WindowReport, SolverReport, Vec<BlockRow>) {
    let text = serde_json::to_string(sc.scene()).unwrap();
    let mut all = vec![
        format!("run.t_end={t_end}"),
        "run.outputs=200".into(),
        "run.spacing=linear".into(),
        "run.average_from=0".into(),
        "run.snapshots=0".into(),
    ];
    all.extend_from_slice(sets);
    let sc = scene::parse(&text, &all).unwrap().validate().unwrap();
    let dir = tempfile::TempDir::new().unwrap();
    let opts = RunOptions {
        out: dir.path().join("run"),
        init: Some(r.snapshot.clone()),
        quiet: true,
        ..Default::default()
    };
    let s: Summary = run(sc, &opts).unwrap();
    let blocks = block_rows(&opts.out);
    (s.window.unwrap(), s.solver.unwrap(), blocks)
}

/// The step of a stochastic run's report.
fn stochastic_dt(s: &SolverReport) -> f64 {
    match s {
        SolverReport::MetropolisPairs(p) => p.dt,
        other => stochastic(other).dt,
    }
}

/// The dynamics' `dt` and its stochastic statistics.
fn stochastic(s: &SolverReport) -> &demix::app::summary::StochasticReport {
    match s {
        SolverReport::EulerMaruyama(r) | SolverReport::Trapezoidal(r) => r,
        other => panic!("not a stochastic run: {other:?}"),
    }
}

/// The dynamics from the sampler's equilibrium above `T_c` (`k_B = 0.1`, `D0 = 0.3` so
/// that the slowest mode relaxes in a few hundred time units): averaged over 200 outputs
/// half the slowest mode's relaxation time apart (so nearly independent), their
/// per-particle variances of `x` and `T` are the sampler's within 3 standard errors plus
/// the scheme's step error: Euler-Maruyama at 0.02 of its stability limit (its variances
/// then at most 2 % high: docs/fluctuations), the trapezoidal scheme at the limit (1 %).
/// 2D with and without surface tension, 3D; faer's LU and GMRES with the FFT
/// preconditioner on the trapezoidal Newton systems.
#[test]
fn the_dynamics_reach_the_sampler_above_tc() {
    let cases = [
        (
            "2D, Euler-Maruyama",
            theory(0.0, 2),
            "euler_maruyama",
            "faer",
            0.02,
        ),
        (
            "2D, trapezoidal",
            theory(0.0, 2),
            "trapezoidal",
            "faer",
            0.01,
        ),
        (
            "2D, q = 1, trapezoidal",
            theory(1.0, 2),
            "trapezoidal",
            "gmres_fft",
            0.01,
        ),
        (
            "3D, trapezoidal",
            theory(0.0, 3),
            "trapezoidal",
            "gmres_fft",
            0.01,
        ),
        // The pair scheme at its default step, every term in 2D, without a step error.
        (
            "2D, every term, metropolis_pairs",
            theory(1.0, 2),
            "metropolis_pairs",
            "auto",
            0.0,
        ),
        (
            "3D, metropolis_pairs",
            theory(0.0, 3),
            "metropolis_pairs",
            "auto",
            0.0,
        ),
    ];
    for (name, th, method, linear, bias) in cases {
        let th = Theory { d0: 0.3, ..th };
        let pairs = method == "metropolis_pairs";
        let mut sets = vec![
            "fluctuations.k_B=0.1".into(),
            format!("solver.method={method}"),
            format!("solver.linear={linear}"),
            "solver.rtol=1e-4".into(),
        ];
        if pairs && th.dim == 2 {
            sets.extend([
                "fluid.alpha=0.8".into(),
                "fluid.delta=0.2".into(),
                "transport.soret=0.002".into(),
            ]);
        }
        let sc = scene_of(&th, &sets);
        let r = reference(&sc);
        // The explicit limit at the reference's state, from the default step.
        let (_, s, _) = dynamics(&sc, &r, 10.0, &[]);
        let default = stochastic_dt(&s);
        let limit = if method == "euler_maruyama" {
            default / 0.05
        } else {
            default
        };
        let dt = if method == "euler_maruyama" {
            0.02 * limit
        } else {
            // The trapezoidal scheme at the limit, the pair scheme at its default step.
            default
        };
        let tau = -1.0 / th.rates([1, 0, 0]).0;
        let spacing = (0.5 * tau / dt).ceil() * dt;
        let (w, s, blocks) = dynamics(&sc, &r, 200.0 * spacing, &[format!("solver.dt={dt}")]);
        match &s {
            SolverReport::MetropolisPairs(p) => {
                eprintln!("{name}: dt {dt:.3}, tau {tau:.0}: {:?}", p.moves)
            }
            other => eprintln!(
                "{name}: dt {dt:.3}, tau {tau:.0}: {:?}",
                stochastic(other).statistics
            ),
        }
        let (vx, vt) = (w.variance_x.unwrap(), w.variance_t.unwrap());
        within(
            &format!("{name}: Var x"),
            vx.0,
            vx.1.hypot(r.var_x.1),
            r.var_x.0,
            3.0,
            bias,
        );
        within(
            &format!("{name}: Var T"),
            vt.0,
            vt.1.hypot(r.var_t.1),
            r.var_t.0,
            3.0,
            bias,
        );
        // The block analysis (issue 26): per block size the variance of the block means
        // agrees within 3 jackknife errors plus the step's bias; the Binder cumulant and the
        // width of P_l within 3 errors without surface tension. With it (q = 1, the
        // trapezoidal scheme at the explicit limit) U_2 measured 0.072 +- 0.023 against the
        // sampler's -0.004 +- 0.005 (3.3 errors): chance on both sides, not a step error
        // (the_trapezoidal_block_cumulant_with_surface_tension_is_the_samplers, below), but
        // 200 outputs and a 20 000-sweep reference are too short to assert U_l with the
        // fixed-step schemes here. The pair scheme, exact at any step, asserts it.
        assert_eq!(blocks.len(), r.blocks.len(), "{blocks:?}");
        assert_eq!(
            blocks.is_empty(),
            th.n < 8,
            "{name}: block sizes on {}^D",
            th.n
        );
        for (d, m) in blocks.iter().zip(&r.blocks) {
            assert_eq!(d.l, m.l);
            let what = format!("{name}: l = {}", d.l);
            within(
                &format!("{what} <dx^2>"),
                d.m2.0,
                d.m2.1.hypot(m.m2.1),
                m.m2.0,
                3.0,
                bias,
            );
            // The width of a one-peaked P_l (above T_c) is a bin or two of each side's
            // highest bin: within a bin of P_l (0.005) per peak more.
            let bins = 2.0 / demix::physics::blocks::BLOCK_BINS as f64;
            for (q, a, b, slack) in [
                ("U_l", d.binder, m.binder, 0.0),
                ("width", d.width, m.width, bins),
            ] {
                let se = a.1.hypot(b.1);
                eprintln!("{what} {q}: dynamics {a:?} sampler {b:?}");
                if th.q > 0.0 && !pairs {
                    // Measured, not asserted: see the comment above.
                    continue;
                }
                assert!(
                    (a.0 - b.0).abs() <= 3.0 * se + slack,
                    "{what} {q}: dynamics {a:?} against the sampler {b:?}"
                );
            }
        }
    }
}

/// A trace column of `dir`.
fn column(dir: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = head.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
        .collect()
}

/// Without surface tension every scheme keeps the A-mass and `sum U` to round-off, at the
/// physical `k_B = 1` where particles reach `x = 0` and are reflected (Euler-Maruyama),
/// or are kept inside by the implicit drift (trapezoidal, with both Newton solvers).
#[test]
fn mass_and_energy_are_kept_to_round_off_without_surface_tension() {
    let th = theory(0.0, 2);
    for (method, linear) in [
        ("euler_maruyama", "faer"),
        ("trapezoidal", "faer"),
        ("trapezoidal", "gmres_fft"),
    ] {
        let sc = scene_of(
            &th,
            &[
                "fluctuations.k_B=1".into(),
                format!("solver.method={method}"),
                format!("solver.linear={linear}"),
                "run.t_end=3000".into(),
                "run.outputs=30".into(),
            ],
        );
        let dir = tempfile::TempDir::new().unwrap();
        let opts = RunOptions {
            out: dir.path().join("run"),
            quiet: true,
            ..Default::default()
        };
        let s = run(sc, &opts).unwrap();
        let st = stochastic(s.solver.as_ref().unwrap());
        let (mass, energy) = (column(&opts.out, "mass_a"), column(&opts.out, "energy"));
        let scale = column(&opts.out, "T_mean")[0] * th.n_mol() * th.particles() as f64;
        for (m, e) in mass.iter().zip(&energy) {
            assert!(
                (m - mass[0]).abs() <= 1e-13 * mass[0],
                "{method} {linear}: mass {m} from {}",
                mass[0]
            );
            assert!(
                (e - energy[0]).abs() <= 1e-12 * scale,
                "{method} {linear}: energy {e} from {}",
                energy[0]
            );
        }
        eprintln!("{method} {linear}: {:?}", st.statistics);
        if method == "euler_maruyama" {
            assert!(
                st.statistics.reflections > 0,
                "no particle reached the boundary"
            );
        }
    }
}

/// `demix run` of a fluctuating scene on 1, 2 and 3 threads writes the same trace (but its
/// timings) and the same final state, bit for bit (48x48: five chunks of particles).
#[test]
fn a_fluctuating_run_is_the_same_on_any_number_of_threads() {
    let dir = tempfile::TempDir::new().unwrap();
    let mut traces = Vec::new();
    for (method, threads) in [
        ("euler_maruyama", 1),
        ("euler_maruyama", 2),
        ("euler_maruyama", 3),
        ("trapezoidal", 1),
        ("trapezoidal", 3),
        ("metropolis_pairs", 1),
        ("metropolis_pairs", 2),
        ("metropolis_pairs", 3),
    ] {
        let out = dir.path().join(format!("{method}-{threads}"));
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_demix"))
            .args(["--threads", &threads.to_string(), "run", "quickstart"])
            .args([
                "--set",
                "lattice.particles_per_side=48",
                "--set",
                "lattice.box=270",
            ])
            .args([
                "--set",
                "initial.temperature=1.3",
                "--set",
                "fluctuations.k_B=1",
            ])
            .args([
                "--set",
                &format!("solver.method={method}"),
                "--set",
                "solver.linear=gmres_fft",
            ])
            .args([
                "--set",
                "run.t_end=100",
                "--set",
                "run.outputs=4",
                "--set",
                "run.snapshots=0",
            ])
            .arg("--out")
            .arg(&out)
            .arg("--quiet")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let cp = crate::resume::checkpoint_json(&out);
        traces.push((
            method,
            threads,
            crate::mpi_run::trace_without_timing(&out),
            cp["y"].clone(),
        ));
    }
    for w in traces.windows(2) {
        if w[0].0 == w[1].0 {
            assert_eq!(
                w[0].2, w[1].2,
                "{} trace: {} and {} threads",
                w[0].0, w[0].1, w[1].1
            );
            assert_eq!(
                w[0].3, w[1].3,
                "{} state: {} and {} threads",
                w[0].0, w[0].1, w[1].1
            );
        }
    }
}

/// `fluctuations.k_B = 0` is the deterministic run, bit for bit: the same scene file,
/// trace and checkpoint as without the key (RK4 and CVODE).
#[test]
fn kb_zero_is_the_deterministic_run_bit_for_bit() {
    let dir = tempfile::TempDir::new().unwrap();
    for method in ["rk4", "cvode"] {
        let mut files = Vec::new();
        for extra in [None, Some("fluctuations.k_B=0")] {
            let out = dir.path().join(format!("{method}-{}", extra.is_some()));
            let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_demix"));
            c.args([
                "run",
                "quickstart",
                "--set",
                "lattice.particles_per_side=16",
                "--set",
                "lattice.box=90",
            ])
            .args([
                "--set",
                &format!("solver.method={method}"),
                "--set",
                "run.t_end=500",
            ])
            .args([
                "--set",
                "run.outputs=3",
                "--set",
                "run.snapshots=0",
                "--quiet",
                "--out",
            ])
            .arg(&out);
            if let Some(e) = extra {
                c.args(["--set", e]);
            }
            let o = c.output().unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let read = |f: &str| std::fs::read_to_string(out.join(f)).unwrap();
            let cp = crate::resume::checkpoint_json(&out);
            files.push((
                read("scene.json"),
                crate::mpi_run::trace_without_timing(&out),
                cp["y"].clone(),
            ));
        }
        assert_eq!(files[0], files[1], "{method}");
    }
}

/// Fluctuation-dissipation: at equilibrium the slowest modes' `x` autocorrelation decays
/// as the deterministic linear theory's symbol `L(k)` (tests/it/linear_theory.rs) says a
/// perturbation of those modes decays, `C(t) / C(0) = [exp(t L) C0]_xx / C0_xx` with `C0`
/// the Gaussian theory's covariance of the mode: at `k_B = 0.01`, Euler-Maruyama at a
/// fortieth of the slowest relaxation time `tau`, over 3200 outputs `tau / 4` apart, at
/// lags up to `2 tau`, within 4 standard errors (taken over the time origins as if they
/// were independent) and 0.02. (Measured over 6400 outputs with the trapezoidal scheme:
/// within 0.007 of the theory at every lag; docs/fluctuations.)
#[test]
fn equilibrium_fluctuations_decay_at_the_linear_theory_rate() {
    decay_at_the_linear_theory_rate("euler_maruyama", |tau, _| tau / 40.0, 10.0, 3200);
}

/// The same with the pair scheme at its default step (twice the explicit limit, about
/// `tau / 7`), outputs `tau / 4` apart: its moves follow the dynamics, not only the
/// equilibrium, at the step it takes by default.
#[test]
fn equilibrium_fluctuations_decay_at_the_linear_theory_rate_with_pair_steps() {
    decay_at_the_linear_theory_rate("metropolis_pairs", |_, default| default, 0.0, 3200);
}

/// The check of [`equilibrium_fluctuations_decay_at_the_linear_theory_rate`] for
/// `method` at the step `dt(tau, default step)`, outputs `spacing` steps apart (0: a
/// quarter of `tau`).
fn decay_at_the_linear_theory_rate(
    method: &str,
    dt: impl Fn(f64, f64) -> f64,
    spacing: f64,
    outputs: usize,
) {
    let th = Theory {
        d0: 0.3,
        ..theory(0.0, 2)
    };
    let k_b = 0.01;
    let sc = scene_of(
        &th,
        &[
            format!("fluctuations.k_B={k_b}"),
            format!("solver.method={method}"),
        ],
    );
    let r = reference(&sc);
    let (l_slow, l_fast) = th.rates([1, 0, 0]);
    let tau = -1.0 / l_slow;
    let (_, s, _) = dynamics(&sc, &r, 10.0, &[]);
    let dt = dt(tau, stochastic_dt(&s));
    let spacing = if spacing > 0.0 {
        spacing * dt
    } else {
        0.25 * tau
    };
    let text = serde_json::to_string(sc.scene()).unwrap();
    let sets = [
        format!("run.t_end={}", outputs as f64 * spacing),
        format!("run.outputs={outputs}"),
        "run.spacing=linear".into(),
        "run.average_from=0".into(),
        "run.snapshots=0".into(),
        "run.checkpoint_outputs=400".into(),
        format!("solver.dt={dt}"),
    ];
    let sc = scene::parse(&text, &sets).unwrap().validate().unwrap();
    let dir = tempfile::TempDir::new().unwrap();
    let opts = RunOptions {
        out: dir.path().join("run"),
        init: Some(r.snapshot.clone()),
        quiet: true,
        ..Default::default()
    };
    run(sc, &opts).unwrap();
    let text = std::fs::read_to_string(opts.out.join("autocorrelation.csv")).unwrap();
    let measured: Vec<(f64, f64, f64)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (f[1], f[2], f[3])
        })
        .collect();
    let g = Gaussian { th, k_b };
    let c0 = g.covariance([1, 0, 0]);
    let l = th.matrix([1, 0, 0]);
    // exp(tL) = sum_k e^(t lambda_k) (L - lambda_j I) / (lambda_k - lambda_j).
    let predict = |t: f64| {
        let mut e = [[0.0; 2]; 2];
        for (a, b) in [(l_slow, l_fast), (l_fast, l_slow)] {
            let w = (a * t).exp() / (a - b);
            for r in 0..2 {
                for c in 0..2 {
                    e[r][c] += w * (l[r][c] - if r == c { b } else { 0.0 });
                }
            }
        }
        (e[0][0] * c0[0][0] + e[0][1] * c0[1][0]) / c0[0][0]
    };
    for &(t, c, se) in &measured[1..=8] {
        let want = predict(t);
        eprintln!("{method}, dt {dt:.2}: lag {t:.1}: C = {c:.4} +- {se:.4}, theory {want:.4}");
        assert!(
            (c - want).abs() <= 4.0 * se + 0.02,
            "lag {t}: {c} +- {se} against {want}"
        );
    }
}

/// The library's Gaussian theory and mode symbol (what the fluctuations report plots)
/// are the ones written here from MODEL.md, to round-off.
#[test]
fn the_library_gaussian_theory_and_symbol_are_the_ones_written_here() {
    for (q, dim) in [(0.0, 2), (1.0, 2), (0.5, 3)] {
        let th = theory(q, dim);
        let sc = scene_of(&th, &[]);
        let p = sc.physics();
        let model = sc.model();
        let w = demix::physics::lattice::OffsetWeights::new(&p.lattice, &p.kernel);
        let lib = demix::physics::gaussian::Gaussian::new(
            p.lattice,
            w,
            p.fluid,
            model.mu_hat_coefficient(),
            th.x0,
            th.t0,
            0.01,
        );
        let mine = Gaussian { th, k_b: 0.01 };
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        let (a, b) = (lib.variances(), mine.variances());
        assert!(
            close(a.0, b.0) && close(a.1, b.1),
            "q {q} {dim}D: {a:?} {b:?}"
        );
        for ((_, s1), (_, s2)) in lib.shells().iter().zip(mine.shells()) {
            assert!(close(*s1, s2), "q {q} {dim}D: S {s1} {s2}");
        }
        let u = p.fluid.energy(th.x0, th.t0);
        let sym = demix::integrate::stability::mode_symbol(&p, th.x0, u, [1, 0, 0]).unwrap();
        let m = th.matrix([1, 0, 0]);
        for r in 0..2 {
            for c in 0..2 {
                let scale = m[r][0].abs().max(m[r][1].abs());
                assert!(
                    (sym[r][c] - m[r][c]).abs() <= 1e-9 * scale,
                    "q {q} {dim}D: L {sym:?} {m:?}"
                );
            }
        }
    }
}

/// Issue 38 item 5: the trapezoidal scheme's block cumulant `U_2` with surface tension
/// (`q = 1`, 8x8, `k_B = 0.1`, `D0 = 0.3`, at the explicit limit, its default step) is the
/// sampler's. The disagreement first printed by `the_dynamics_reach_the_sampler_above_tc`
/// (0.072 +- 0.023 against -0.004 +- 0.005, 3.3 errors) was chance on both sides, not a
/// step error. Measured at e755204: two 400 000-sweep chains give 0.0085 and 0.0086
/// (+- 0.0011 each), while 20 000-sweep chains (that test's reference) scatter by 0.005
/// about 0.013, seed 1's at -0.004 the lowest of 21; 200-output trapezoidal runs (that
/// test's) scatter by 0.030 about 0.001 over 20 seeds, so 0.072 is 2.2 of their spreads
/// high. Five runs of 4000 outputs give 0.0060 +- 0.0028: the step's effect on U_2 is
/// -0.0026 +- 0.0029, below 0.01. Here one such run (0.0036 +- 0.0062 with seed 1)
/// against a 400 000-sweep chain, within 3 combined errors, the errors small enough (at
/// most 0.01) that the 0.07 first printed would fail. About a minute of CPU and two of
/// wall on this machine, beyond `make test`'s budget: `make slow-tests` runs it.
#[test]
#[ignore = "a minute of CPU: make slow-tests"]
fn the_trapezoidal_block_cumulant_with_surface_tension_is_the_samplers() {
    let th = Theory {
        d0: 0.3,
        ..theory(1.0, 2)
    };
    let sc = scene_of(
        &th,
        &[
            "fluctuations.k_B=0.1".into(),
            "solver.method=trapezoidal".into(),
            "solver.linear=gmres_fft".into(),
            "solver.rtol=1e-4".into(),
        ],
    );
    // The sampler's reference, 400 000 sweeps (its state every 4000: snapshot 0100 the last).
    let text = serde_json::to_string(sc.scene()).unwrap();
    let sets = [
        "run.snapshots=1".to_string(),
        "run.snapshot_format=csv".into(),
    ];
    let with_snapshots = scene::parse(&text, &sets).unwrap().validate().unwrap();
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("sample");
    let s = sampled(with_snapshots, &out, 400_000, 4000);
    let r = Reference {
        snapshot: out.join("snapshots/0100.csv"),
        var_x: s.variance_x.unwrap(),
        var_t: s.variance_t.unwrap(),
        blocks: block_rows(&out),
        _dir: dir,
    };
    // The default step (the explicit limit at the reference's state), then 4000 outputs
    // half the slowest mode's relaxation time apart (the spacing of the test above).
    let (_, s, _) = dynamics(&sc, &r, 10.0, &[]);
    let dt = stochastic(&s).dt;
    let tau = -1.0 / th.rates([1, 0, 0]).0;
    let spacing = (0.5 * tau / dt).ceil() * dt;
    let outputs = 4000;
    let (_, s, blocks) = dynamics(
        &sc,
        &r,
        outputs as f64 * spacing,
        &[
            format!("solver.dt={dt}"),
            format!("run.outputs={outputs}"),
            format!("run.checkpoint_outputs={outputs}"),
        ],
    );
    let (d, m) = (&blocks[0], &r.blocks[0]);
    assert_eq!((d.l, m.l), (2, 2));
    let se = d.binder.1.hypot(m.binder.1);
    eprintln!(
        "U_2: trapezoidal (dt {dt:.3}) {:?} sampler {:?}, difference {:+.4} +- {se:.4}: {:?}",
        d.binder,
        m.binder,
        d.binder.0 - m.binder.0,
        stochastic(&s).statistics
    );
    assert!(se <= 0.01, "U_2's errors too large to pin it: {se}");
    assert!(
        (d.binder.0 - m.binder.0).abs() <= 3.0 * se,
        "U_2: trapezoidal {:?} against the sampler {:?}",
        d.binder,
        m.binder
    );
}
