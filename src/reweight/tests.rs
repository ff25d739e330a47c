//! The reweighting against the gamma model's analytic means and free energies, and its
//! refusals.

use super::*;

/// splitmix64: a deterministic stream of uniforms in (0, 1).
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn uniform(&mut self) -> f64 {
        ((self.next() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Exactly Gamma(shape, scale) for an integer shape: a sum of exponentials.
    fn gamma(&mut self, shape: usize, scale: f64) -> f64 {
        -scale * (0..shape).map(|_| self.uniform().ln()).sum::<f64>()
    }
}

/// `n` energies of `d` quadratic degrees of freedom at `t` (`k_B = k_b`): Gamma(d / 2,
/// k_b t), `d` even.
fn gamma_energies(seed: u64, d: usize, k_b: f64, t: f64, n: usize) -> Vec<f64> {
    let mut rng = SplitMix(seed);
    (0..n).map(|_| rng.gamma(d / 2, k_b * t)).collect()
}

/// A chain at `t` with the observables `E` and `E^2`.
fn chain_e_e2(t: f64, energy: Vec<f64>) -> Chain {
    let e2 = energy.iter().map(|e| e * e).collect();
    Chain {
        temperature: t,
        observables: vec![energy.clone(), e2],
        energy,
    }
}

/// The single histogram written out directly on raw energies: `ln w = -(1/t - 1/t1) E / k_B`
/// with a two-pass log-sum-exp.
fn single_histogram(energy: &[f64], obs: &[Vec<f64>], t1: f64, k_b: f64, t: f64) -> Vec<f64> {
    let lw: Vec<f64> = energy
        .iter()
        .map(|e| -(1.0 / t - 1.0 / t1) * e / k_b)
        .collect();
    let top = lw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = lw.iter().map(|l| (l - top).exp()).collect();
    let sw: f64 = w.iter().sum();
    obs.iter()
        .map(|o| o.iter().zip(&w).map(|(o, w)| o * w).sum::<f64>() / sw)
        .collect()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs()
}

/// The asymptotic standard deviation of the single-histogram ratio estimator of `<E>` at
/// `b2` from `n` independent Gamma(k, 1 / b1) samples:
/// `Var = E_1[w^2 (E - mu)^2] / (n E_1[w]^2)`, `w = exp(-(b2 - b1) E)`, `mu = k / b2`.
fn reweighted_sd(k: f64, b1: f64, b2: f64, n: f64) -> f64 {
    let c = 2.0 * b2 - b1;
    let mu = k / b2;
    let second = (b1 / c).powf(k) * (k / (c * c) + (k / c - mu).powi(2));
    let first = (b1 / b2).powf(k);
    (second / (first * first) / n).sqrt()
}

#[test]
fn single_histogram_gamma_within_errors_and_errors_are_the_spread() {
    let (d, t1, n, groups) = (40, 1.0, 200_000, 20);
    let k = d as f64 / 2.0;
    let targets = [1.05, 0.95];
    let sd: Vec<f64> = targets
        .iter()
        .map(|t| reweighted_sd(k, 1.0 / t1, 1.0 / t, n as f64))
        .collect();
    let (mut z2, mut err_ratio) = (vec![0.0; 2], vec![0.0; 2]);
    let seeds = 20;
    for seed in 0..seeds {
        let energy = gamma_energies(1000 + seed, d, 1.0, t1, n);
        let chain = Chain {
            temperature: t1,
            observables: vec![energy.clone()],
            energy,
        };
        let rw = Reweighting::new(vec![chain], 1.0, groups).unwrap();
        for (i, &t) in targets.iter().enumerate() {
            let est = rw.estimate(t, &|m| m[0]);
            let exact = k * t;
            let z = (est.value - exact) / est.error;
            eprintln!(
                "seed {seed} T {t}: {} +- {} (exact {exact}, analytic sd {}, z {z:.2})",
                est.value, est.error, sd[i]
            );
            assert!(
                z.abs() < 3.0,
                "T {t}: {} +- {} vs {exact}",
                est.value,
                est.error
            );
            let ratio = est.error / sd[i];
            assert!(
                (0.5..2.0).contains(&ratio),
                "T {t}: error {} vs sd {}",
                est.error,
                sd[i]
            );
            z2[i] += ((est.value - exact) / sd[i]).powi(2) / seeds as f64;
            err_ratio[i] += ratio / seeds as f64;
        }
    }
    for i in 0..2 {
        let spread = z2[i].sqrt();
        eprintln!(
            "T {}: spread/sd {spread:.3}, mean error/sd {:.3}",
            targets[i], err_ratio[i]
        );
        // The spread of the estimates over seeds is the analytic sd within a factor 2...
        assert!((0.5..2.0).contains(&spread), "spread / sd {spread}");
        // ...and so, more tightly, the errors (each 20-group error scatters by ~16 %, their
        // mean over 20 seeds by ~4 %).
        assert!(
            (0.85..1.15).contains(&err_ratio[i]),
            "error / sd {}",
            err_ratio[i]
        );
    }
}

/// `-ln sum_x exp(-b E_x) / sum_l N_l exp(f_l - b_l E_x)` on the raw energies, written
/// out independently of the module: the right side of the FS equation for `f` at `b`.
fn fs_right_side(energies: &[&[f64]], beta: &[f64], f: &[f64], b: f64) -> f64 {
    let counts: Vec<f64> = energies.iter().map(|e| e.len() as f64).collect();
    let terms: Vec<f64> = energies
        .iter()
        .flat_map(|e| e.iter())
        .map(|&e| {
            let a: Vec<f64> = (0..beta.len())
                .map(|l| counts[l].ln() + f[l] - beta[l] * e)
                .collect();
            let top = a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            -b * e - (top + a.iter().map(|a| (a - top).exp()).sum::<f64>().ln())
        })
        .collect();
    let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    -(top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln())
}

#[test]
fn multiple_histogram_gamma_means_and_free_energies() {
    let (d, k_b) = (40, 1.0);
    let k = d as f64 / 2.0;
    let temps = [0.9, 1.0, 1.1];
    let lengths = [100_000, 80_000, 120_000];
    let energies: Vec<Vec<f64>> = (0..3)
        .map(|i| gamma_energies(77 + i as u64, d, k_b, temps[i], lengths[i]))
        .collect();
    let chains = (0..3)
        .map(|i| chain_e_e2(temps[i], energies[i].clone()))
        .collect();
    let rw = Reweighting::new(chains, k_b, 20).unwrap();
    assert_eq!(rw.range(), (0.9, 1.1));
    for t in [0.9, 0.93, 0.95, 1.0, 1.04, 1.07, 1.1] {
        let est = rw.estimates(t, &[&|m: &[f64]| m[0], &|m: &[f64]| m[1]]);
        let exact = [k * t, k * (k + 1.0) * t * t];
        for i in 0..2 {
            let z = (est[i].value - exact[i]) / est[i].error;
            eprintln!(
                "T {t} obs {i}: {} +- {} exact {} z {z:.2}",
                est[i].value, est[i].error, exact[i]
            );
            assert!(
                z.abs() < 3.0,
                "T {t} observable {i}: {:?} vs {}",
                est[i],
                exact[i]
            );
            assert!(est[i].error < 2e-3 * exact[i], "error {:?}", est[i]);
        }
        let e = rw.mean_energy(t, None);
        assert!(close(e, est[0].value, 1e-12), "<E> {e} vs {}", est[0].value);
    }
    let free = rw.free_energies();
    assert_eq!(
        free[0],
        Estimate {
            value: 0.0,
            error: 0.0
        }
    );
    for i in 1..3 {
        let exact = -k * (temps[i] / temps[0]).ln();
        let dev = free[i].value - exact;
        eprintln!(
            "f_{i} = {} +- {} exact {exact} ({:.2} errors)",
            free[i].value,
            free[i].error,
            dev / free[i].error
        );
        assert!(
            dev.abs() < 3.0 * free[i].error,
            "f_{i} {:?} vs {exact}",
            free[i]
        );
        assert!(
            dev.abs() < 1e-2 && free[i].error < 1e-2,
            "f_{i} {:?} vs {exact}",
            free[i]
        );
    }
    // The solution is the FS fixed point, to far below the statistics.
    let raw: Vec<&[f64]> = energies.iter().map(|e| e.as_slice()).collect();
    let beta: Vec<f64> = temps.iter().map(|t| 1.0 / (k_b * t)).collect();
    let f: Vec<f64> = free.iter().map(|e| e.value).collect();
    let rhs: Vec<f64> = beta
        .iter()
        .map(|&b| fs_right_side(&raw, &beta, &f, b))
        .collect();
    for i in 0..3 {
        let residual = (rhs[i] - rhs[0]) - f[i];
        eprintln!("FS residual f_{i}: {residual:e}");
        assert!(
            residual.abs() < 1e-9,
            "f_{i} {} vs its FS image {}",
            f[i],
            rhs[i] - rhs[0]
        );
    }
}

#[test]
fn one_chain_is_the_single_histogram() {
    let (k_b, t1, n, groups) = (1.3, 1.0, 50_000, 10);
    let energy = gamma_energies(5, 40, k_b, t1, n);
    let cube = energy.iter().map(|e| e * e * e / 100.0).collect();
    let mut chain = chain_e_e2(t1, energy.clone());
    chain.observables.push(cube);
    let obs = chain.observables.clone();
    let rw = Reweighting::new(vec![chain], k_b, groups).unwrap();
    for t in [0.9, 0.97, 1.0, 1.03, 1.1] {
        for replicate in [None, Some(0), Some(3), Some(groups - 1)] {
            let (lo, hi) = replicate.map_or((n, n), |g| (g * n / groups, (g + 1) * n / groups));
            let keep = |s: &[f64]| [&s[..lo], &s[hi..]].concat();
            let e = keep(&energy);
            let o: Vec<Vec<f64>> = obs.iter().map(|s| keep(s)).collect();
            let reference = single_histogram(&e, &o, t1, k_b, t);
            let means = rw.means(t, replicate);
            for (m, r) in means.iter().zip(&reference) {
                assert!(close(*m, *r, 1e-12), "T {t} {replicate:?}: {m} vs {r}");
            }
            let r = single_histogram(&e, std::slice::from_ref(&e), t1, k_b, t)[0];
            assert!(close(rw.mean_energy(t, replicate), r, 1e-12));
        }
    }
}

#[test]
fn two_chains_at_one_temperature_are_their_concatenation() {
    let (k_b, t1, groups) = (1.0, 1.0, 5);
    let (a, b) = (
        gamma_energies(11, 40, k_b, t1, 30_000),
        gamma_energies(12, 40, k_b, t1, 45_000),
    );
    let rw = Reweighting::new(
        vec![chain_e_e2(t1, a.clone()), chain_e_e2(t1, b.clone())],
        k_b,
        groups,
    )
    .unwrap();
    let free = rw.free_energies();
    assert!(
        free[1].value.abs() < 1e-10 && free[1].error < 1e-10,
        "{free:?}"
    );
    for t in [0.95, 1.0, 1.05] {
        for replicate in [None, Some(2)] {
            let keep = |s: &[f64]| match replicate {
                None => s.to_vec(),
                Some(g) => {
                    let n = s.len();
                    [&s[..g * n / groups], &s[(g + 1) * n / groups..]].concat()
                }
            };
            let e = [keep(&a), keep(&b)].concat();
            let e2: Vec<f64> = e.iter().map(|e| e * e).collect();
            let reference = single_histogram(&e, &[e.clone(), e2], t1, k_b, t);
            for (m, r) in rw.means(t, replicate).iter().zip(&reference) {
                assert!(close(*m, *r, 1e-11), "T {t} {replicate:?}: {m} vs {r}");
            }
        }
    }
}

#[test]
fn extensive_energies_shift_only_the_free_energies() {
    // |E| ~ 1e5 with b ~ 1: exp(-b E) underflows, so only log-sum-exps can work.
    let (k_b, offset) = (1.0, 1e5);
    let temps = [1.0, 1.03, 1.06];
    let base: Vec<Vec<f64>> = (0..3)
        .map(|i| gamma_energies(31 + i as u64, 40, k_b, temps[i], 20_000))
        .collect();
    let chains = |shift: f64| -> Vec<Chain> {
        (0..3)
            .map(|i| Chain {
                temperature: temps[i],
                energy: base[i].iter().map(|e| e + shift).collect(),
                observables: vec![base[i].clone()],
            })
            .collect()
    };
    let (plain, shifted) = (
        Reweighting::new(chains(0.0), k_b, 10).unwrap(),
        Reweighting::new(chains(offset), k_b, 10).unwrap(),
    );
    for t in [1.0, 1.02, 1.05] {
        for replicate in [None, Some(4)] {
            let (a, b) = (plain.means(t, replicate)[0], shifted.means(t, replicate)[0]);
            assert!(close(b, a, 1e-9), "T {t}: {b} vs {a}");
            let (ea, eb) = (
                plain.mean_energy(t, replicate),
                shifted.mean_energy(t, replicate),
            );
            assert!(
                (eb - ea - offset).abs() < 1e-6,
                "T {t}: <E> {eb} vs {ea} + {offset}"
            );
        }
    }
    let (fa, fb) = (plain.free_energies(), shifted.free_energies());
    for i in 0..3 {
        let expected = fa[i].value + (1.0 / temps[i] - 1.0 / temps[0]) / k_b * offset;
        assert!(
            (fb[i].value - expected).abs() < 1e-6,
            "f_{i}: {} vs {expected}",
            fb[i].value
        );
        assert!(
            (fb[i].error - fa[i].error).abs() < 1e-6,
            "f_{i}: {:?} vs {:?}",
            fb[i],
            fa[i]
        );
    }
}

#[test]
fn jackknife_at_the_sampled_temperature_is_the_block_means_error() {
    // Without reweighting the jackknife error of a mean over equal blocks is the
    // standard error of the block means, sd(block means) / sqrt(G).
    let (n, groups) = (12_000, 12);
    let energy = gamma_energies(3, 10, 1.0, 1.0, n);
    let x: Vec<f64> = {
        let mut rng = SplitMix(99);
        (0..n).map(|i| (i / 500) as f64 + rng.uniform()).collect()
    };
    let chain = Chain {
        temperature: 1.0,
        observables: vec![x.clone()],
        energy,
    };
    let rw = Reweighting::new(vec![chain], 1.0, groups).unwrap();
    let est = rw.estimate(1.0, &|m| m[0]);
    let block: Vec<f64> = x
        .chunks(n / groups)
        .map(|c| c.iter().sum::<f64>() / c.len() as f64)
        .collect();
    let mean = block.iter().sum::<f64>() / groups as f64;
    let ss: f64 = block.iter().map(|b| (b - mean) * (b - mean)).sum();
    let stderr = (ss / (groups - 1) as f64 / groups as f64).sqrt();
    assert!(close(est.value, mean, 1e-12), "{} vs {mean}", est.value);
    assert!(close(est.error, stderr, 1e-9), "{} vs {stderr}", est.error);
}

#[test]
fn jackknife_drops_non_finite_replicates() {
    let est = jackknife(2.0, &[1.0, f64::NAN, 3.0, f64::INFINITY]);
    assert_eq!(est.value, 2.0);
    // G' = 2 finite: sqrt(1/2 ((1 - 2)^2 + (3 - 2)^2)) = 1.
    assert!((est.error - 1.0).abs() < 1e-15, "{est:?}");
    assert!(jackknife(2.0, &[f64::NAN, 3.0]).error.is_nan());
    let energy = gamma_energies(8, 10, 1.0, 1.0, 100);
    let rw = Reweighting::new(vec![chain_e_e2(1.0, energy)], 1.0, 4).unwrap();
    let cut = rw.means(1.0, Some(0))[0];
    let est = rw.estimate(1.0, &|m| if m[0] == cut { f64::NAN } else { m[0] });
    let others: Vec<f64> = (1..4).map(|g| rw.means(1.0, Some(g))[0]).collect();
    assert_eq!(est, jackknife(rw.means(1.0, None)[0], &others));
    assert!(rw.means(-1.0, None)[0].is_nan() && rw.mean_energy(f64::NAN, None).is_nan());
}

#[test]
fn bad_input_names_the_problem() {
    let good = || chain_e_e2(1.0, vec![1.0, 2.0, 3.0, 4.0]);
    let err = |chains: Vec<Chain>, k_b: f64, groups: usize| {
        Reweighting::new(chains, k_b, groups).unwrap_err()
    };
    assert_eq!(err(vec![], 1.0, 2), ReweightError::NoChains);
    let mut short = good();
    short.observables[1].pop();
    assert_eq!(
        err(vec![good(), short], 1.0, 2),
        ReweightError::UnequalLengths {
            chain: 1,
            observable: 1,
            energy: 4,
            found: 3
        }
    );
    let mut fewer = good();
    fewer.observables.pop();
    assert_eq!(
        err(vec![good(), fewer], 1.0, 2),
        ReweightError::ObservableCount {
            chain: 1,
            expected: 2,
            found: 1
        }
    );
    assert_eq!(
        err(vec![good()], 1.0, 5),
        ReweightError::TooFewSamples {
            chain: 0,
            samples: 4,
            groups: 5
        }
    );
    assert_eq!(
        err(vec![good()], 1.0, 1),
        ReweightError::TooFewGroups { groups: 1 }
    );
    let mut nan = good();
    nan.energy[2] = f64::NAN;
    assert!(matches!(
        err(vec![good(), nan], 1.0, 2),
        ReweightError::NonFiniteEnergy { chain: 1, sample: 2, value } if value.is_nan()
    ));
    let mut inf = good();
    inf.observables[0][3] = f64::INFINITY;
    assert_eq!(
        err(vec![inf], 1.0, 2),
        ReweightError::NonFiniteObservable {
            chain: 0,
            observable: 0,
            sample: 3,
            value: f64::INFINITY
        }
    );
    for t in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let mut cold = good();
        cold.temperature = t;
        let e = err(vec![good(), cold], 1.0, 2);
        assert!(
            matches!(e, ReweightError::TemperatureNotPositive { chain: 1, .. }),
            "{e:?}"
        );
    }
    for k_b in [0.0, -1.0, f64::NAN] {
        let e = err(vec![good()], k_b, 2);
        assert!(
            matches!(e, ReweightError::BoltzmannNotPositive { .. }),
            "{e:?}"
        );
    }
    let message = err(vec![good()], 1.0, 5).to_string();
    assert_eq!(
        message,
        "chain 0 has 4 samples, fewer than the 5 jackknife groups"
    );
    let message = ReweightError::TemperatureNotPositive {
        chain: 2,
        value: -0.5,
    }
    .to_string();
    assert!(
        message.contains("chain 2") && message.contains("-0.5"),
        "{message}"
    );
}
