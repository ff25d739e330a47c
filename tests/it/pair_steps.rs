//! The Metropolis-adjusted pair steps (MODEL.md section 10) against independent
//! references: two particles against quadrature of `exp(S / k_B)` at steps up to 1000
//! times the accurate Euler-Maruyama step; the rejection rate's order in the step, with
//! and without the drift; conservation of A-mass and energy with every term; runs that
//! the fixed-step schemes could not finish; the default method of a fluctuating scene.

use crate::common::cli;
use crate::fluctuations::TwoParticles;
use demix::integrate::stochastic::{isolated_pair_move, Outcome, PairSteps};
use demix::physics::fluctuations::Thermal;
use rayon::prelude::*;

/// The accurate Euler-Maruyama step of the two-particle check (0.3 % in `Var x_1`:
/// tests/it/fluctuations.rs).
const EM_STEP: f64 = 0.02;

/// Per replica: the sums of `x_1`, `x_1^2`, `T_1`, `T_1^2` over its samples, and the
/// moves accepted of those made.
type ReplicaSums = ([f64; 4], u64, u64);

/// `replicas` chains of pair moves of step `h`, each from an equilibrium state (500 moves
/// of step 2 from `x = 1/2`, `T = 1.3`: 1000 time units, hundreds of relaxation times),
/// `burn` moves and then `samples` samples `every` moves apart. A chain that starts at
/// equilibrium stays there, however slowly it mixes: a stationary test at any step.
fn chains(
    two: &TwoParticles,
    h: f64,
    replicas: u32,
    (burn, every, samples): (u64, u64, u64),
) -> Vec<ReplicaSums> {
    (0..replicas)
        .into_par_iter()
        .map(|r| {
            let mut s = [two.x, two.u, two.x, two.u];
            let (f, tr) = (&two.fluid, &two.transport);
            for step in 0..500 {
                isolated_pair_move(f, tr, two.k_b, 1.0, 2.0, (78, r, step), true, &mut s);
            }
            let mut sums = [0.0; 4];
            let mut accepted = 0;
            let moves = burn + every * samples;
            for step in 0..moves {
                let (o, _) = isolated_pair_move(
                    &two.fluid,
                    &two.transport,
                    two.k_b,
                    1.0,
                    h,
                    (77, r, step),
                    true,
                    &mut s,
                );
                accepted += u64::from(o == Outcome::Accepted);
                if step >= burn && (step + 1 - burn) % every == 0 {
                    let t = two.fluid.temperature(s[0], s[1]);
                    sums[0] += s[0];
                    sums[1] += s[0] * s[0];
                    sums[2] += t;
                    sums[3] += t * t;
                }
            }
            (sums, accepted, moves)
        })
        .collect()
}

/// `Var x_1`, `<T_1>` and `Var T_1` with their standard errors, over the replicas (each an
/// independent chain, so the errors hold whatever the correlation within a chain).
fn moments(rs: &[ReplicaSums], samples: u64) -> [(f64, f64); 3] {
    let n = samples as f64;
    // About the means over every chain (a chain's own mean would bias its variance low
    // by its correlation time over its length).
    let all = n * rs.len() as f64;
    let mx = rs.iter().map(|r| r.0[0]).sum::<f64>() / all;
    let mt = rs.iter().map(|r| r.0[2]).sum::<f64>() / all;
    let per: Vec<[f64; 3]> = rs
        .iter()
        .map(|(s, _, _)| {
            let vx = s[1] / n - 2.0 * mx * s[0] / n + mx * mx;
            let vt = s[3] / n - 2.0 * mt * s[2] / n + mt * mt;
            [vx, s[2] / n, vt]
        })
        .collect();
    let r = per.len() as f64;
    std::array::from_fn(|k| {
        let m = per.iter().map(|p| p[k]).sum::<f64>() / r;
        let v = per.iter().map(|p| (p[k] - m).powi(2)).sum::<f64>() / (r - 1.0);
        (m, (v / r).sqrt())
    })
}

/// Two particles (K = 1, `D0 = 2`, `kappa = 0.45`, `k_B = 0.1`, `T = 1.3`, Soret off and
/// on): the pair moves' stationary `Var x_1`, `<T_1>` and `Var T_1` are quadrature's
/// within 3 standard errors at 1, 10, 100 and 1000 times the accurate Euler-Maruyama
/// step, with no allowance for a step error (there is none). Each chain samples every 10
/// time units (and at least 10 moves) apart, the errors over 400 independent chains
/// (2000 at the largest step, whose chains mix slowly: acceptance about 0.04).
#[test]
fn two_particles_meet_quadrature_at_any_step() {
    for soret in [0.0, 0.5] {
        let two = TwoParticles::new(soret);
        let (vx, vt, mt) = two.quadrature_with_mean();
        for multiple in [1.0, 10.0, 100.0, 1000.0] {
            let h = multiple * EM_STEP;
            // Samples 10 time units and at least 10 moves apart (rejections slow the
            // chain at the largest step), after 60 time units and at least 2000 moves.
            let every = ((10.0 / h).round() as u64).max(10);
            // Fewer samples at the smallest step, where each costs 500 moves.
            let samples = if multiple == 1.0 { 40 } else { 200 };
            let burn = ((60.0 / h).round() as u64).max(200);
            // The largest step's chains mix slowly (rejections) but cost little: more.
            let reps = if multiple == 1000.0 { 2000 } else { 400 };
            let rs = chains(&two, h, reps, (burn, every, samples));
            let [(dx, ex), (dm, em), (dt, et)] = moments(&rs, samples);
            let acc = rs.iter().map(|r| r.1).sum::<u64>() as f64
                / rs.iter().map(|r| r.2).sum::<u64>() as f64;
            eprintln!(
                "S0 = {soret}, h = {h}: acceptance {acc:.3}; Var x {:+.2} +- {:.2} %, \
                 <T> {:+.3} +- {:.3} %, Var T {:+.2} +- {:.2} %",
                100.0 * (dx / vx - 1.0),
                100.0 * ex / vx,
                100.0 * (dm / mt - 1.0),
                100.0 * em / mt,
                100.0 * (dt / vt - 1.0),
                100.0 * et / vt,
            );
            let what = format!("S0 = {soret}, h = {h}");
            assert!((dx - vx).abs() <= 3.0 * ex, "{what}: Var x {dx} vs {vx}");
            assert!((dm - mt).abs() <= 3.0 * em, "{what}: <T> {dm} vs {mt}");
            assert!((dt - vt).abs() <= 3.0 * et, "{what}: Var T {dt} vs {vt}");
        }
    }
}

/// The mean rejection probability `1 - min(1, a)` of proposals from the same states with
/// the same draws at steps `hs`, with or without the drift.
fn rejection(two: &TwoParticles, states: &[[f64; 4]], hs: &[f64], drift: bool) -> Vec<f64> {
    hs.iter()
        .map(|&h| {
            let sum: f64 = states
                .par_iter()
                .enumerate()
                .map(|(k, s)| {
                    let mut probe = *s;
                    let key = (5, k as u32, 0);
                    let f = &two.fluid;
                    let tr = &two.transport;
                    let (_, log_a) =
                        isolated_pair_move(f, tr, two.k_b, 1.0, h, key, drift, &mut probe);
                    1.0 - log_a.exp().min(1.0)
                })
                .sum();
            sum / states.len() as f64
        })
        .collect()
}

/// The rejection rate against the step, from equilibrium states with common draws over
/// steps 0.005 to 0.08. MODEL.md section 10 says it falls as `h^(3/2)` with the pair's
/// drift in the proposal and as `h^(1/2)` without. Measured: `h^(1/2)` both ways, the drift
/// lowering it about 47 times. The mobility depends on the state: expanding the log ratio,
/// its `h^(1/2)` term is `sqrt(2 k_B h) (M' / sqrt(M)) (xi^3 - 3 xi) / 2` in one dimension
/// (from `M(w') != M(w)` in the reverse density and its determinant, and the Ito drift),
/// odd in `xi` and nonzero for any drift, so only a constant mobility gives `h^(3/2)`. The
/// drift cancels the larger `sqrt(h) dS/dw` term. Asserted: both slopes 0.5 within 0.15,
/// and the drift lowering the rate at every step at least tenfold.
#[test]
fn the_rejection_rate_falls_as_h_to_the_one_half_and_the_drift_lowers_it() {
    let two = TwoParticles::new(0.0);
    // Equilibrium states: chains at the accurate step, their last states.
    let states: Vec<[f64; 4]> = (0..4000u32)
        .into_par_iter()
        .map(|r| {
            let mut s = [two.x, two.u, two.x, two.u];
            for step in 0..400 {
                let key = (9, r, step);
                let (f, tr) = (&two.fluid, &two.transport);
                isolated_pair_move(f, tr, two.k_b, 1.0, 0.2, key, true, &mut s);
            }
            s
        })
        .collect();
    let hs = [0.005, 0.01, 0.02, 0.04, 0.08];
    let with = rejection(&two, &states, &hs, true);
    let without = rejection(&two, &states, &hs, false);
    for (drift, rates) in [(true, &with), (false, &without)] {
        let slope = cli::log_slope(&hs, rates);
        eprintln!("drift {drift}: rejection {rates:?}, slope {slope:.3}");
        assert!((slope - 0.5).abs() <= 0.15, "drift {drift}: slope {slope}");
    }
    for (k, h) in hs.iter().enumerate() {
        assert!(
            without[k] >= 10.0 * with[k],
            "h = {h}: rejection {} with the drift, {} without",
            with[k],
            without[k]
        );
    }
}

/// A 32x32 lattice at the physical `k_B = 1` with every term (`alpha = 0.7`,
/// `delta = 0.3`, `S0`, `q = 1`): over 2 million pair moves the A-mass and the energy
/// `sum U + E_st` stay what they were to round-off, no state leaves `0 < x < 1`, `T > 0`,
/// and the moves are counted (proposed = accepted + refused).
#[test]
fn every_term_keeps_mass_and_energy_to_round_off() {
    let sc = crate::common::scene(&[
        "lattice.particles_per_side=32",
        "lattice.box=180",
        "fluid.alpha=0.7",
        "fluid.delta=0.3",
        "transport.soret=0.01",
        "surface_tension=1",
        "initial.temperature=0.9",
        "fluctuations.k_B=1",
    ]);
    assert_eq!(sc.scene().solver.method.name(), "metropolis_pairs");
    let model = sc.model();
    let mut y = sc.initial_state();
    let energy = |y: &[f64]| {
        let u: f64 = y.iter().skip(1).step_by(2).sum();
        u + model.surface_energy(y)
    };
    let (m0, e0) = (y.iter().step_by(2).sum::<f64>(), energy(&y));
    let th = Thermal { k_b: 1.0, seed: 3 };
    let mut ps = PairSteps::new(&model, 20.0, th, 0);
    for _ in 0..100 {
        ps.whole_step(&model, &mut y, 20.0);
    }
    let (m1, e1) = (y.iter().step_by(2).sum::<f64>(), energy(&y));
    let mv = ps.moves;
    eprintln!("{mv:?}, acceptance {:.3}", mv.acceptance());
    assert!(mv.proposed >= 2_000_000);
    assert!(mv.accepted > mv.proposed / 2 && mv.accepted < mv.proposed);
    assert!((m1 - m0).abs() <= 1e-12 * m0, "A-mass {m0} -> {m1}");
    assert!((e1 - e0).abs() <= 1e-11 * e0.abs(), "energy {e0} -> {e1}");
    let f = model.fluid();
    for p in y.chunks(2) {
        let t = f.temperature(p[0], p[1]);
        assert!(p[0] > 0.0 && p[0] < 1.0 && t > 0.0, "unphysical {p:?}");
    }
}

/// The columns and the rows (as numbers, an empty cell NaN) of `dir`'s `trace.csv`.
fn trace(dir: &std::path::Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|c| c.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    (head, rows)
}

/// The runs that stopped the fixed-step schemes (Euler-Maruyama's temperature below zero
/// at `t = 10026`, the trapezoidal scheme's non-finite state at `t = 13.8`; 32x32
/// quickstart at `k_B = 3` from `T = 0.3` and `0.45`, at `k_B = 1` from `0.62`) run past
/// those times with the default method, every state physical, mass and energy kept.
#[test]
fn the_runs_that_died_run_on() {
    for (k_b, t0) in [(3.0, 0.3), (3.0, 0.45), (1.0, 0.62)] {
        let dir = tempfile::TempDir::new().unwrap();
        let out = dir.path().join("run");
        let o = cli::run(&[
            "run",
            "quickstart",
            "--set",
            "lattice.particles_per_side=32",
            "--set",
            "lattice.box=180",
            "--set",
            &format!("fluctuations.k_B={k_b}"),
            "--set",
            &format!("initial.temperature={t0}"),
            "--set",
            "run.t_end=15000",
            "--set",
            "run.snapshots=0",
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        cli::ok(&o);
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s["solver"]["method"], "metropolis_pairs");
        let (head, rows) = trace(&out);
        let col = |name: &str| head.iter().position(|h| h == name).unwrap();
        let (first, last) = (&rows[0], rows.last().unwrap());
        assert_eq!(last[col("t")], 15000.0);
        for r in &rows {
            assert!(
                r[col("x_min")] > 0.0 && r[col("x_max")] < 1.0,
                "{k_b}, {t0}"
            );
            assert!(
                r[col("T_min")] > 0.0,
                "{k_b}, {t0}: T_min {}",
                r[col("T_min")]
            );
        }
        let (e0, e1) = (first[col("energy")], last[col("energy")]);
        assert!(
            (e1 - e0).abs() <= 1e-11 * e0.abs(),
            "{k_b}, {t0}: {e0} -> {e1}"
        );
        let proposed = last[col("moves_proposed")];
        let refused = last[col("refused_mass_edge")] + last[col("refused_heat_edge")];
        assert!(proposed > 0.0 && last[col("moves_accepted")] + refused <= proposed);
        eprintln!(
            "k_B {k_b}, T {t0}: acceptance {:.3}, refused at the edge {refused}",
            last[col("moves_accepted")] / proposed
        );
    }
}

/// The stress matrix to `t = 1e4`: `k_B` in {0.1, 1, 3}, `T_init` in {0.3, 0.62, 1.3}, `q`
/// in {0, 1}, 2D (16x16) and 3D (6^3): every run ends, every state physical.
#[test]
fn the_stress_matrix_runs_to_the_end() {
    let mut cases = Vec::new();
    for dim3 in [false, true] {
        for k_b in [0.1, 1.0, 3.0] {
            for t0 in [0.3, 0.62, 1.3] {
                for q in [0.0, 1.0] {
                    cases.push((dim3, k_b, t0, q));
                }
            }
        }
    }
    let failures: Vec<String> = cases
        .par_iter()
        .filter_map(|&(dim3, k_b, t0, q)| {
            let (scene, n, side) = if dim3 {
                ("coarsening_64cube", "6", "33.75")
            } else {
                ("quickstart", "16", "90")
            };
            let dir = tempfile::TempDir::new().unwrap();
            let out = dir.path().join("run");
            let o = cli::run(&[
                "--threads",
                "1",
                "run",
                scene,
                "--set",
                &format!("lattice.particles_per_side={n}"),
                "--set",
                &format!("lattice.box={side}"),
                "--set",
                &format!("fluctuations.k_B={k_b}"),
                "--set",
                &format!("initial.temperature={t0}"),
                "--set",
                &format!("surface_tension={q}"),
                "--set",
                "run.t_end=10000",
                "--set",
                "run.outputs=10",
                "--set",
                "run.snapshots=0",
                "--out",
                out.to_str().unwrap(),
                "--quiet",
            ]);
            let what = format!("3D {dim3}, k_B {k_b}, T {t0}, q {q}");
            if !o.status.success() {
                return Some(format!("{what}: {}", String::from_utf8_lossy(&o.stderr)));
            }
            let (head, rows) = trace(&out);
            let col = |name: &str| head.iter().position(|h| h == name).unwrap();
            for v in rows {
                if !(v[col("x_min")] > 0.0 && v[col("x_max")] < 1.0 && v[col("T_min")] > 0.0) {
                    return Some(format!("{what}: unphysical row {v:?}"));
                }
            }
            None
        })
        .collect();
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A fluctuating scene that names no method (the built-in scenes name none) runs the pair
/// scheme; a method named by `--set` or in the file is kept as given (`cvode` refused by
/// name); Euler-Maruyama stays selectable.
#[test]
fn a_fluctuating_scene_defaults_to_the_pair_scheme() {
    let sc = crate::common::scene(&["fluctuations.k_B=1"]);
    assert_eq!(sc.scene().solver.method.name(), "metropolis_pairs");
    let text = demix::scene::load_text("quickstart").unwrap();
    let sets = ["fluctuations.k_B=0.5".to_string()];
    let parsed = demix::scene::parse(&text, &sets).unwrap();
    assert_eq!(parsed.solver.method.name(), "metropolis_pairs");
    let sets = [
        "fluctuations.k_B=0.5".to_string(),
        "solver.method=euler_maruyama".into(),
    ];
    let parsed = demix::scene::parse(&text, &sets).unwrap();
    assert_eq!(parsed.solver.method.name(), "euler_maruyama");
    cli::refused(
        &[
            "check",
            "quickstart",
            "--set",
            "fluctuations.k_B=1",
            "--set",
            "solver.method=cvode",
        ],
        &["solver.method", "cvode", "metropolis_pairs"],
    );
    cli::refused(
        &[
            "check",
            "quickstart",
            "--set",
            "fluctuations.k_B=1",
            "--set",
            "transport.diffusion=0",
        ],
        &["transport.diffusion", "metropolis_pairs", "euler_maruyama"],
    );
    // Without fluctuations nothing changes.
    let parsed = demix::scene::parse(&text, &[]).unwrap();
    assert_eq!(parsed.solver.method.name(), "cvode");
}
