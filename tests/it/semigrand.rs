//! The semigrand sampler (MODEL.md section 11) against independent references: on a 2x2
//! lattice with surface tension the histogram of `m` against quadrature of the exact
//! density over the four `x` (the `U_i` integrated out analytically), with and without
//! the cluster moves; the `T_i` against their Gamma law; the same bits on any number of
//! threads and after SIGKILL and resume.

use crate::common::cli;
use demix::physics::kernel::Lucy;
use demix::physics::lattice::Lattice;
use demix::physics::model::Model;
use demix::physics::semigrand::{Ensemble, Semigrand, SemigrandChain};
use demix::physics::thermo::{mixing, Fluid};
use demix::physics::{Params, Transport};

/// Bins of the histogram of `m` over `(-1/2, 1/2)`: hat functions centred `1 / (BINS - 1)`
/// apart, a partition of unity, so that the quadrature's integrands are continuous (a
/// sharp bin edge would cost the midpoint rule its order).
const BINS: usize = 11;

/// The 2x2 lattice at the quickstart's spacing (so `N0 = 9.49`), surface tension 1, its
/// kernel 1.5 spacings wide: each particle meets the others through the periodic images
/// (its side neighbours twice, its diagonal one four times), a graph the scene validation
/// refuses but whose `E_st` the model defines all the same. Built from the physics' parts.
fn tiny() -> (Params, Vec<f64>) {
    let lattice = Lattice {
        dim: 2,
        n: 2,
        side: 11.25,
    };
    let kernel = Lucy::new(2, 1.5 * lattice.spacing());
    let n0 = 0.3;
    let fluid = Fluid::new(2, n0, 1.0, 0.0, n0 * lattice.volume(), 0.06);
    let params = Params {
        lattice,
        kernel,
        fluid,
        transport: Transport {
            diffusion: 0.01,
            soret: 0.0,
            conductivity: 0.45,
        },
        surface_tension: 1.0,
        baths: Vec::new(),
    };
    let y = [0.3, 0.6, 0.45, 0.7]
        .iter()
        .flat_map(|&x| [x, fluid.energy(x, 0.6)])
        .collect();
    (params, y)
}

/// The hats' weights at `m`.
fn hats(m: f64) -> [f64; BINS] {
    let w = 1.0 / (BINS - 1) as f64;
    std::array::from_fn(|b| (1.0 - ((m + 0.5) - b as f64 * w).abs() / w).max(0.0))
}

/// The exact histogram of `m` by the midpoint rule on `g^4` points: the density of the
/// `x` is `exp(sum_i [-(N0 / k_B) mix(x_i) + N0 n0 a g(x_i) / (k_B T)] - E_st / (k_B T))`
/// once each `U_i` is integrated out at fixed `x_i` (a Gamma integral that depends on `T`
/// alone), `E_st` the model's own (section 4), not the sampler's local update.
fn exact_histogram(p: &Params, e: &Ensemble, g: usize) -> Vec<f64> {
    let model = Model::new(p);
    let f = *model.fluid();
    let m = f.n_mol();
    let beta = 1.0 / (e.k_b * e.temperature);
    let xs: Vec<f64> = (0..g).map(|k| (k as f64 + 0.5) / g as f64).collect();
    let local: Vec<f64> = xs
        .iter()
        .map(|&x| -(m / e.k_b) * mixing(x) + beta * m * f.n0() * f.a() * f.g(x))
        .collect();
    let mut hist = [0.0; BINS];
    let mut y = vec![0.0; 8];
    for a in 0..g {
        for b in 0..g {
            for c in 0..g {
                for d in 0..g {
                    let idx = [a, b, c, d];
                    for (p, &k) in idx.iter().enumerate() {
                        y[2 * p] = xs[k];
                    }
                    let e_st = model.surface_energy(&y);
                    let lw: f64 = idx.iter().map(|&k| local[k]).sum::<f64>() - beta * e_st;
                    let mm = idx.iter().map(|&k| xs[k]).sum::<f64>() / 4.0 - 0.5;
                    let p = lw.exp();
                    for (h, w) in hist.iter_mut().zip(hats(mm)) {
                        *h += p * w;
                    }
                }
            }
        }
    }
    let total: f64 = hist.iter().sum();
    hist.iter().map(|h| h / total).collect()
}

/// The chain's histogram of `m` over `batches` batches of `per` sweeps (after a burn-in
/// that tunes the widths), each bin's mean and standard error over the batches; the mean
/// `T_i` and the mean of `T_i^2`.
fn sampled_histogram(
    (p, y0): &(Params, Vec<f64>),
    e: Ensemble,
    clusters: bool,
    (batches, per): (usize, usize),
) -> (Vec<(f64, f64)>, [f64; 2]) {
    let model = Model::new(p);
    let s = Semigrand::of(&model);
    assert!(s.clusters_exact(&e));
    let mut chain = SemigrandChain::new(e, 11, clusters);
    let mut field = s.field(&e, y0);
    for _ in 0..2000 {
        s.sweep(&mut chain, &mut field, true);
        chain.tune(s.len());
    }
    let mut per_batch = vec![vec![0.0; BINS]; batches];
    let mut t_sums = [0.0; 2];
    for h in per_batch.iter_mut() {
        for _ in 0..per {
            s.sweep(&mut chain, &mut field, false);
            let o = s.observe(&e, &field);
            for (h, w) in h.iter_mut().zip(hats(o.m)) {
                *h += w / per as f64;
            }
            let y = field.state(model.fluid());
            for p in 0..4 {
                let t = model.fluid().temperature(y[2 * p], y[2 * p + 1]);
                t_sums[0] += t;
                t_sums[1] += t * t;
            }
        }
    }
    let nb = batches as f64;
    let bins = (0..BINS)
        .map(|b| {
            let mean = per_batch.iter().map(|h| h[b]).sum::<f64>() / nb;
            let var = per_batch.iter().map(|h| (h[b] - mean).powi(2)).sum::<f64>() / (nb - 1.0);
            (mean, (var / nb).sqrt())
        })
        .collect();
    let samples = 4.0 * (batches * per) as f64;
    (bins, [t_sums[0] / samples, t_sums[1] / samples])
}

#[test]
fn on_two_by_two_the_histogram_of_m_is_the_exact_one_with_and_without_clusters() {
    // k_B = 1 and T = 0.6: a double-peaked m (mean field's T_c is 1), E_st joining the four.
    let sc = tiny();
    let e = Ensemble {
        temperature: 0.6,
        field: 0.0,
        k_b: 1.0,
    };
    // The midpoint rule's error falls as the square of the spacing: extrapolated from two
    // grids, with their difference kept as the quadrature's own error (far below the
    // chains').
    let (fine, coarse) = (
        exact_histogram(&sc.0, &e, 80),
        exact_histogram(&sc.0, &e, 56),
    );
    let r = (80.0f64 / 56.0).powi(2);
    let exact: Vec<f64> = (fine.iter().zip(&coarse))
        .map(|(f, c)| (r * f - c) / (r - 1.0))
        .collect();
    let quad_err: Vec<f64> = (fine.iter().zip(&coarse))
        .map(|(f, c)| (f - c).abs())
        .collect();
    for clusters in [false, true] {
        let (bins, _) = sampled_histogram(&sc, e, clusters, (40, 20000));
        let mut chi2 = 0.0;
        for (b, (&p, &(mean, err))) in exact.iter().zip(&bins).enumerate() {
            assert!(quad_err[b] < err, "bin {b}: quadrature {}", quad_err[b]);
            let z = (mean - p) / err.hypot(quad_err[b]).max(1e-12);
            assert!(
                z.abs() < 4.5,
                "clusters {clusters}, bin {b}: {mean} +- {err} vs exact {p}"
            );
            chi2 += z * z;
        }
        // Ten bins summing to one: nine degrees of freedom; 30 is p < 1e-3.
        assert!(
            chi2 < 30.0,
            "clusters {clusters}: chi2 {chi2} over {BINS} bins"
        );
        // The double peak is there: the chain would not meet it by being flat.
        assert!(exact[BINS / 2] < exact[2] && exact[BINS / 2] < exact[BINS - 3]);
        eprintln!("clusters {clusters}: chi2 {chi2:.1}; exact {exact:.4?}");
    }
}

#[test]
fn the_temperatures_follow_their_gamma_law() {
    // T_i ~ Gamma(N0 D / (2 k_B) + 1, 2 k_B T / (N0 D)): mean T (1 + 2 k_B / (N0 D)).
    let sc = tiny();
    let e = Ensemble {
        temperature: 0.8,
        field: 0.0,
        k_b: 1.0,
    };
    let (_, [t1, t2]) = sampled_histogram(&sc, e, true, (10, 5000));
    let n0 = sc.0.fluid.n_mol();
    let rate = n0 * 2.0 / 2.0;
    let mean = (rate + 1.0) * e.temperature / rate;
    let var = (rate + 1.0) * (e.temperature / rate).powi(2);
    // 200000 independent draws of each of four particles.
    let se = (var / 200_000.0).sqrt();
    assert!((t1 - mean).abs() < 4.0 * se, "<T_i> {t1} vs {mean} +- {se}");
    let v = t2 - t1 * t1;
    assert!((v / var - 1.0).abs() < 0.01, "Var T_i {v} vs {var}");
}

/// `demix sample --ensemble semigrand` of a 32x32 quickstart near its transition, into
/// `out`, with `RAYON_NUM_THREADS` = `threads`.
fn semigrand_cli(out: &std::path::Path, threads: usize, extra: &[&str]) -> std::process::Output {
    let mut args: Vec<String> = [
        "sample",
        "quickstart",
        "--set",
        "fluctuations.k_B=1",
        "--set",
        "lattice.particles_per_side=32",
        "--set",
        "lattice.box=180",
        "--ensemble",
        "semigrand",
        "--temperature",
        "0.67",
        "--quiet",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.push(out.display().to_string());
    let default = ["--sweeps", "400", "--every", "20"];
    let extra = if extra.is_empty() {
        &default[..]
    } else {
        extra
    };
    args.extend(extra.iter().map(|s| s.to_string()));
    std::process::Command::new(env!("CARGO_BIN_EXE_demix"))
        .args(&args)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .output()
        .expect("demix runs")
}

#[test]
fn a_semigrand_chain_is_the_same_on_any_number_of_threads() {
    let dir = tempfile::tempdir().unwrap();
    let mut series = Vec::new();
    for threads in [1, 2, 3] {
        let out = dir.path().join(format!("t{threads}"));
        cli::ok(&semigrand_cli(&out, threads, &[]));
        series.push(std::fs::read_to_string(out.join("series.csv")).unwrap());
    }
    assert_eq!(series[0].lines().count(), 1 + 400 - 40);
    assert_eq!(series[0], series[1]);
    assert_eq!(series[0], series[2]);
}

#[test]
fn a_semigrand_chain_killed_and_resumed_is_the_uninterrupted_chain() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let long = ["--sweeps", "3000", "--every", "10"];
    cli::ok(&semigrand_cli(&a, 2, &long));
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_demix"))
        .args([
            "sample",
            "quickstart",
            "--set",
            "fluctuations.k_B=1",
            "--set",
            "lattice.particles_per_side=32",
            "--set",
            "lattice.box=180",
            "--set",
            "run.checkpoint_outputs=1",
            "--ensemble",
            "semigrand",
            "--temperature",
            "0.67",
            "--quiet",
            "--out",
        ])
        .arg(&b)
        .args(long)
        .spawn()
        .unwrap();
    // Past the burn-in and some rows in.
    let series = b.join("series.csv");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&series).map_or(0, |s| s.lines().count()) < 600 {
        assert!(t0.elapsed().as_secs() < 120, "no rows");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!b.join("summary.json").exists(), "killed after the end");
    let r = cli::run(&["resume", "--quiet", b.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let read = |d: &std::path::Path| std::fs::read_to_string(d.join("series.csv")).unwrap();
    assert_eq!(read(&a).lines().count(), 1 + 3000 - 300);
    assert_eq!(read(&a), read(&b));
}

/// A chain of `sweeps` sweeps after a burn-in of `burn` on the model of `sc` in `e`: per
/// sample `(m^2, m^4, H, mean (x_i - 1/2)^2, S(k_min))`.
fn chain_of(
    sc: &demix::scene::ValidScene,
    e: Ensemble,
    seed: u64,
    (burn, sweeps): (usize, usize),
) -> Vec<[f64; 5]> {
    let model = sc.model();
    let s = Semigrand::of(&model);
    let mut chain = SemigrandChain::new(e, seed, s.clusters_exact(&e));
    let mut field = s.field(&e, &sc.initial_state());
    for _ in 0..burn {
        s.sweep(&mut chain, &mut field, true);
        chain.tune(s.len());
    }
    (0..sweeps)
        .map(|_| {
            s.sweep(&mut chain, &mut field, false);
            let o = s.observe(&e, &field);
            let x = field.x();
            let var = x.iter().map(|v| (v - 0.5).powi(2)).sum::<f64>() / x.len() as f64;
            [o.m * o.m, o.m.powi(4), o.h, var, o.s_kmin]
        })
        .collect()
}

/// The mean of column `c` and its standard error over 20 batches.
fn batch_mean(rows: &[[f64; 5]], c: usize) -> (f64, f64) {
    let b = 20;
    let per = rows.len() / b;
    let means: Vec<f64> = (0..b)
        .map(|k| {
            rows[k * per..(k + 1) * per]
                .iter()
                .map(|r| r[c])
                .sum::<f64>()
                / per as f64
        })
        .collect();
    let m = means.iter().sum::<f64>() / b as f64;
    let v = means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (b - 1) as f64;
    (m, (v / b as f64).sqrt())
}

#[test]
fn at_small_k_b_above_t_c_var_x_and_s_k_are_the_gaussian_theorys() {
    // k_B = 1e-3, T = 1.3 (above mean field's T_c = 1), q = 1 on 16x16: the x field is
    // Gaussian about 1/2 with Hessian per Fourier mode
    // Hs(k) = (4 m / k_B)(1 - 1/T) + (1 / (k_B T)) sum_m W_m (1 - cos(k . o_m)),
    // W_m = m coef F_m (MODEL.md sections 4 and 11): S(k) = 1 / Hs(k), Var x the mean of
    // 1 / Hs over every k (k = 0 too: in the semigrand ensemble m fluctuates).
    let (k_b, t) = (1e-3, 1.3);
    let sc = crate::common::scene(&[
        "surface_tension=1",
        &format!("fluctuations.k_B={k_b}"),
        "solver.method=euler_maruyama",
        "initial.mass_fraction=0.5",
    ]);
    let model = sc.model();
    let (n, m) = (model.lattice().n, model.fluid().n_mol());
    let coef = model.mu_hat_coefficient();
    let g = model.graph();
    let offsets = g.weights().offsets();
    let hs = |kx: usize, ky: usize| {
        let mut s = 4.0 * m / k_b * (1.0 - 1.0 / t);
        for (o, f) in offsets.iter().zip(g.f()) {
            let ph = std::f64::consts::TAU * (kx as f64 * o[0] as f64 + ky as f64 * o[1] as f64)
                / n as f64;
            s += m * coef * f * (1.0 - ph.cos()) / (k_b * t);
        }
        s
    };
    let var_theory = (0..n)
        .flat_map(|a| (0..n).map(move |b| (a, b)))
        .map(|(a, b)| 1.0 / hs(a, b))
        .sum::<f64>()
        / (n * n) as f64;
    let s_theory = 0.5 * (1.0 / hs(1, 0) + 1.0 / hs(0, 1));
    let e = Ensemble {
        temperature: t,
        field: 0.0,
        k_b,
    };
    let rows = chain_of(&sc, e, 5, (2000, 40000));
    let (var, var_err) = batch_mean(&rows, 3);
    let (s, s_err) = batch_mean(&rows, 4);
    assert!(
        (var - var_theory).abs() < 3.0 * var_err,
        "Var x {var} +- {var_err} vs Gaussian {var_theory}"
    );
    assert!(
        (s - s_theory).abs() < 3.0 * s_err,
        "S(k_min) {s} +- {s_err} vs Gaussian {s_theory}"
    );
    // The surface tension is seen: S(k_min) is many errors below the local
    // (k-independent) value, which a sampler without E_st would give.
    assert!(
        1.0 / hs(0, 0) - s > 5.0 * s_err,
        "{s} vs {}",
        1.0 / hs(0, 0)
    );
    assert!(
        var_err < 0.01 * var && s_err < 0.03 * s,
        "{var_err} {s_err}"
    );
}

#[test]
fn a_chain_reweighted_to_another_temperature_is_the_direct_chain_there() {
    // 8x8 near T_c (0.67 at k_B = 1): <m^2> and U_L from the chain at T1 = 0.68
    // reweighted to T2 = 0.675 (on H, the x field's energy), against a direct chain at
    // T2; the errors of the two independent estimates added.
    let sc = crate::common::scene(&[
        "lattice.particles_per_side=8",
        "lattice.box=45",
        "surface_tension=1",
        "fluctuations.k_B=1",
        "solver.method=euler_maruyama",
    ]);
    let at = |t: f64, seed: u64| {
        let e = Ensemble {
            temperature: t,
            field: 0.0,
            k_b: 1.0,
        };
        chain_of(&sc, e, seed, (1000, 60000))
    };
    let (t1, t2) = (0.68, 0.675);
    let one = at(t1, 3);
    let two = at(t2, 4);
    let rw = demix::reweight::Reweighting::new(
        vec![demix::reweight::Chain {
            temperature: t1,
            energy: one.iter().map(|r| r[2]).collect(),
            observables: vec![
                one.iter().map(|r| r[0]).collect(),
                one.iter().map(|r| r[1]).collect(),
            ],
        }],
        1.0,
        20,
    )
    .unwrap();
    let binder = |mm: &[f64]| 1.0 - mm[1] / (3.0 * mm[0] * mm[0]);
    let rw_m2 = rw.estimate(t2, &|mm| mm[0]);
    let rw_u = rw.estimate(t2, &binder);
    let (d_m2, d_m2_err) = batch_mean(&two, 0);
    let d_m4 = batch_mean(&two, 1);
    let d_u = 1.0 - d_m4.0 / (3.0 * d_m2 * d_m2);
    // The direct U's error by propagation from the batch errors (conservative: as if
    // independent).
    let d_u_err =
        (1.0 - d_u) * ((d_m4.1 / d_m4.0).powi(2) + (2.0 * d_m2_err / d_m2).powi(2)).sqrt();
    let z_m2 = (rw_m2.value - d_m2) / rw_m2.error.hypot(d_m2_err);
    let z_u = (rw_u.value - d_u) / rw_u.error.hypot(d_u_err);
    assert!(
        z_m2.abs() < 3.0,
        "<m^2>: reweighted {rw_m2:?}, direct {d_m2} +- {d_m2_err}"
    );
    assert!(
        z_u.abs() < 3.0,
        "U: reweighted {rw_u:?}, direct {d_u} +- {d_u_err}"
    );
    // The reweighting moved it: T1's own value is many errors away.
    let own = rw.estimate(t1, &|mm| mm[0]);
    assert!(
        (own.value - d_m2).abs() > 3.0 * own.error.hypot(d_m2_err),
        "{own:?} vs {d_m2}"
    );
}

/// `S(k)` of `x` at the two smallest wavevectors, averaged, and the within-box variance
/// `mean (x_i - xbar)^2`, computed here from the field alone (no sampler's observable).
fn conditional_statistics(x: &[f64], n: usize) -> [f64; 2] {
    let xbar = x.iter().sum::<f64>() / x.len() as f64;
    let s = |kx: f64, ky: f64| {
        let (mut re, mut im) = (0.0, 0.0);
        for (j, v) in x.iter().enumerate() {
            let ph = std::f64::consts::TAU * (kx * (j % n) as f64 + ky * (j / n) as f64) / n as f64;
            re += (v - xbar) * ph.cos();
            im += (v - xbar) * ph.sin();
        }
        (re * re + im * im) / x.len() as f64
    };
    let within = x.iter().map(|v| (v - xbar).powi(2)).sum::<f64>() / x.len() as f64;
    [0.5 * (s(1.0, 0.0) + s(0.0, 1.0)), within]
}

#[test]
fn at_fixed_composition_its_statistics_are_the_isolated_samplers() {
    // The isolated sampler (`demix sample`'s pair exchanges) holds the box's composition
    // and energy fixed; the semigrand ensemble lets them fluctuate. What is conditional on
    // the composition -- S(k) at k != 0 and the within-box variance, which leave the k = 0
    // mode out -- is the same in both at Gaussian order (k_B = 1e-3, T = 1.3 above T_c,
    // x = 1/2 and delta = 0, where x and T decouple), up to O(1/n). The bath temperature is
    // the one whose particles' mean temperature is the isolated chain's:
    // T_bath = <T> / (1 + 2 k_B / (N0 D)).
    let (k_b, t) = (1e-3, 1.3);
    let sc = crate::common::scene(&[
        "surface_tension=1",
        &format!("fluctuations.k_B={k_b}"),
        &format!("initial.temperature={t}"),
        "solver.method=euler_maruyama",
        "initial.mass_fraction=0.5",
    ]);
    let model = sc.model();
    let (n, fluid) = (model.lattice().n, model.fluid());
    let (burn, sweeps) = (1000, 20000);
    let mut y = sc.initial_state();
    let mut chain = demix::physics::sampler::Chain::new(fluid, k_b, 3, 0.5, t);
    let coef = model.mu_hat_coefficient();
    let mut iso = Vec::new();
    let mut t_sum = 0.0;
    for s in 0..burn + sweeps {
        demix::physics::sampler::sweep(fluid, model.graph(), coef, &mut chain, &mut y);
        if s < burn {
            chain.tune();
            continue;
        }
        let x: Vec<f64> = y.chunks(2).map(|p| p[0]).collect();
        let ts = y.chunks(2).map(|p| fluid.temperature(p[0], p[1]));
        t_sum += ts.sum::<f64>() / x.len() as f64;
        let [sk, within] = conditional_statistics(&x, n);
        iso.push([0.0, 0.0, 0.0, within, sk]);
    }
    let t_mean = t_sum / sweeps as f64;
    let e = Ensemble {
        temperature: t_mean / (1.0 + 2.0 * k_b / (fluid.n_mol() * 2.0)),
        field: 0.0,
        k_b,
    };
    let s = Semigrand::of(&model);
    let mut sg = SemigrandChain::new(e, 5, s.clusters_exact(&e));
    let mut field = s.field(&e, &sc.initial_state());
    let mut semi = Vec::new();
    for k in 0..burn + sweeps {
        s.sweep(&mut sg, &mut field, k < burn);
        if k < burn {
            sg.tune(s.len());
            continue;
        }
        let [sk, within] = conditional_statistics(&field.x(), n);
        semi.push([0.0, 0.0, 0.0, within, sk]);
    }
    for (c, what) in [(3, "within-box variance"), (4, "S(k_min)")] {
        let (a, ea) = batch_mean(&iso, c);
        let (b, eb) = batch_mean(&semi, c);
        let err = ea.hypot(eb);
        assert!(
            (a - b).abs() < 3.0 * err,
            "{what}: isolated {a} +- {ea}, semigrand {b} +- {eb}"
        );
        assert!(
            err < 0.03 * a,
            "{what}: errors {ea} {eb} too wide to test {a}"
        );
    }
}
