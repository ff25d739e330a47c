//! Thermal fluctuations (MODEL.md section 9) against numbers made here: the friction
//! matrix `M` built pair by pair from MODEL.md's `G_p` and `L_p`, its divergence by
//! central differences, the noise's covariance against `2 k_B M h`, and the conservation
//! laws of the pair increments.

use demix::physics::fluctuations::{Parts, Thermal};
use demix::physics::model::Model;
use demix::scene::ValidScene;

use crate::common::scene;

/// A small lattice with every term: `alpha = 0.7`, `delta = 0.3`, Soret, surface tension.
fn every_term(n: usize) -> ValidScene {
    let side = format!("lattice.box={}", 90.0 * n as f64 / 16.0);
    let n = format!("lattice.particles_per_side={n}");
    scene(&[
        &n,
        &side,
        "fluid.alpha=0.7",
        "fluid.delta=0.3",
        "transport.diffusion=0.02",
        "transport.soret=0.05",
        "transport.conductivity=0.45",
        "surface_tension=0.7",
        "initial.mass_fraction=0.4",
        "initial.temperature=1.3",
        "initial.noise=0.3",
    ])
}

/// The scene's initial state with the temperatures spread by +-20 %, so that every
/// derivative of `A`, `B`, `C` is exercised.
fn spread_state(sc: &ValidScene) -> Vec<f64> {
    let f = sc.fluid();
    let mut y = sc.initial_state();
    for (i, p) in y.chunks_exact_mut(2).enumerate() {
        let t = f.temperature(p[0], p[1]) * (1.0 + 0.2 * ((i * 7919 % 13) as f64 / 6.0 - 1.0));
        p[1] = f.energy(p[0], t);
    }
    y
}

/// MODEL.md section 9's friction matrix `M = sum_p K G_p L_p G_p^T` in the extensive
/// variables `z = (N_0, U_0, N_1, U_1, ...)`, dense, from the state `y = (x, U)`, written
/// out from MODEL.md sections 3-5 (the library's equations of state, `mu_hat` from its
/// definition with the coefficient of section 4).
fn friction(sc: &ValidScene, model: &Model, y: &[f64]) -> Vec<Vec<f64>> {
    let f = sc.fluid();
    let tr = &sc.scene().transport;
    let g = model.graph();
    let n = g.len();
    let q = sc.scene().surface_tension;
    let (a_aa, a_bb, a_ab) = (
        f.a() * (1.0 - f.delta()),
        f.a() * (1.0 + f.delta()),
        f.a() * (1.0 - f.alpha()),
    );
    let coef = f.n_mol() * q * (a_aa - 2.0 * a_ab + a_bb) / sc.kernel().integral_f();
    let t: Vec<f64> = (0..n)
        .map(|i| f.temperature(y[2 * i], y[2 * i + 1]))
        .collect();
    let mu_hat: Vec<f64> = (0..n)
        .map(|i| {
            let s: f64 = (g.neighbours(i).iter().zip(g.f()))
                .map(|(&j, &fk)| fk * (y[2 * i] - y[2 * j as usize]))
                .sum();
            coef * s
        })
        .collect();
    let mut m = vec![vec![0.0; 2 * n]; 2 * n];
    for i in 0..n {
        for (&j, &k) in g.neighbours(i).iter().zip(g.k()) {
            let j = j as usize;
            if j < i {
                continue;
            }
            let (xi, xj) = (y[2 * i], y[2 * j]);
            let a = tr.diffusion * (xi * (1.0 - xi) * t[i] + xj * (1.0 - xj) * t[j]);
            let b = tr.soret * (xi * (1.0 - xi) * t[i] * t[i] + xj * (1.0 - xj) * t[j] * t[j]);
            let c = tr.conductivity * (t[i] * t[i] + t[j] * t[j]);
            let sig = f.eps(xi) + f.eps(xj);
            let dmh = mu_hat[i] - mu_hat[j];
            let (gi, gj) = (0.5 * (sig - dmh), 0.5 * (sig + dmh));
            let rows = [
                (2 * i, [1.0, 0.0]),
                (2 * i + 1, [gi, 1.0]),
                (2 * j, [-1.0, 0.0]),
                (2 * j + 1, [-gj, -1.0]),
            ];
            for (ra, va) in rows {
                for (rb, vb) in rows {
                    let l_vb = [a * vb[0] + b * vb[1], b * vb[0] + c * vb[1]];
                    m[ra][rb] += k * (va[0] * l_vb[0] + va[1] * l_vb[1]);
                }
            }
        }
    }
    m
}

/// `dS/dz`: `(-mu_i / T_i, 1 / T_i)` per particle.
fn entropy_gradient(sc: &ValidScene, y: &[f64]) -> Vec<f64> {
    let f = sc.fluid();
    y.chunks_exact(2)
        .flat_map(|p| {
            let t = f.temperature(p[0], p[1]);
            [-f.mu(p[0], t) / t, 1.0 / t]
        })
        .collect()
}

/// The library's fluctuation increment of `parts` at `y` over node 1 of `step`, of length
/// `h`, in `z` units (`dN = m dx`).
fn increment(model: &Model, th: &Thermal, parts: Parts, y: &[f64], step: u64, h: f64) -> Vec<f64> {
    let mut s = model.scratch();
    model.thermo_pass(y, &mut s).expect("a physical state");
    let mut ns = model.noise_scratch();
    let mut inc = vec![0.0; y.len()];
    model.fluctuation_increment(th, parts, y, &s, &mut ns, step, 1, h, &mut inc);
    let m = model.fluid().n_mol();
    inc.chunks_exact(2).flat_map(|p| [m * p[0], p[1]]).collect()
}

/// MODEL.md section 9's check: `M dS/dz` with `M` built pair by pair is the right-hand
/// side of section 5 (in `z` units), and `M` is symmetric.
#[test]
fn the_friction_matrix_gives_the_right_hand_side() {
    let sc = every_term(7);
    let model = sc.model();
    let y = spread_state(&sc);
    let m = friction(&sc, &model, &y);
    let grad = entropy_gradient(&sc, &y);
    let mut dy = vec![0.0; y.len()];
    model.rhs(&y, &mut dy, &mut model.scratch()).unwrap();
    let mass = sc.fluid().n_mol();
    let scale = |r: usize| {
        m[r].iter()
            .zip(&grad)
            .map(|(a, b)| (a * b).abs())
            .sum::<f64>()
    };
    for r in 0..y.len() {
        let md: f64 = m[r].iter().zip(&grad).map(|(a, b)| a * b).sum();
        let want = if r % 2 == 0 { mass * dy[r] } else { dy[r] };
        assert!(
            (md - want).abs() <= 1e-13 * scale(r),
            "row {r}: M dS/dz = {md}, rhs {want}"
        );
        for c in 0..y.len() {
            let (a, b) = (m[r][c], m[c][r]);
            assert!(
                (a - b).abs() <= 1e-15 * a.abs().max(b.abs()),
                "M symmetric at {r}, {c}"
            );
        }
    }
}

/// The analytic Ito drift against central differences of `M` (built pair by pair here),
/// `(div M)_a = sum_b dM_ab / dz_b`, with every term; and, without surface tension, the
/// two ends' energy terms cancel to the bit (`sum U` is kept exactly).
#[test]
fn the_ito_drift_is_the_divergence_of_the_friction_matrix() {
    for q in ["surface_tension=0.7", "surface_tension=0"] {
        let base = every_term(7);
        let text = serde_json::to_string(base.scene()).unwrap();
        let sc = demix::scene::parse(&text, &[q.to_string()])
            .unwrap()
            .validate()
            .unwrap();
        let model = sc.model();
        let y = spread_state(&sc);
        let th = Thermal { k_b: 1.0, seed: 1 };
        let drift_only = Parts {
            drift: true,
            noise: false,
        };
        let got = increment(&model, &th, drift_only, &y, 0, 1.0);
        let mass = sc.fluid().n_mol();
        let n2 = y.len();
        let mut want = vec![0.0; n2];
        let mut scale = vec![0.0f64; n2];
        for b in 0..n2 {
            // z_b moved by +-e: N through x = N / m.
            let e = if b % 2 == 0 {
                1e-5 * mass
            } else {
                1e-5 * y[b].abs()
            };
            let moved = |s: f64| {
                let mut z = y.clone();
                z[b] += if b % 2 == 0 { s * e / mass } else { s * e };
                friction(&sc, &model, &z)
            };
            let (up, down) = (moved(1.0), moved(-1.0));
            for a in 0..n2 {
                let d = (up[a][b] - down[a][b]) / (2.0 * e);
                want[a] += d;
                scale[a] += d.abs();
            }
        }
        for a in 0..n2 {
            assert!(
                (got[a] - want[a]).abs() <= 1e-6 * scale[a] + 1e-12,
                "{q}: row {a}: analytic {} against differences {} (scale {})",
                got[a],
                want[a],
                scale[a]
            );
        }
        let sum_n: f64 = got.iter().step_by(2).sum();
        let abs_n: f64 = got.iter().step_by(2).map(|v| v.abs()).sum();
        assert!(sum_n.abs() <= 1e-14 * abs_n, "{q}: the drift moves A-mass");
        if q.ends_with("=0") {
            let sum_u: f64 = got.iter().skip(1).step_by(2).sum();
            let abs_u: f64 = got.iter().skip(1).step_by(2).map(|v| v.abs()).sum();
            assert!(sum_u.abs() <= 1e-14 * abs_u, "{q}: the drift moves energy");
        }
    }
}

/// The noise's covariance is `2 k_B M h`: for fixed directions `v`, the variance of
/// `v . dz` over 20 000 steps' draws against `2 k_B h v^T M v`, within 5 standard errors;
/// every draw keeps the A-mass, and without surface tension `sum U`, to round-off.
#[test]
fn the_noise_has_covariance_two_kb_m_h() {
    let sc = every_term(6);
    let model = sc.model();
    let y = spread_state(&sc);
    let m = friction(&sc, &model, &y);
    let (k_b, h) = (0.3, 0.7);
    let th = Thermal { k_b, seed: 42 };
    let noise_only = Parts {
        drift: false,
        noise: true,
    };
    let n2 = y.len();
    // Directions: single unknowns, and smooth and rough combinations.
    let dirs: Vec<Vec<f64>> = (0..6)
        .map(|d| {
            (0..n2)
                .map(|a| match d {
                    0 => (a == 0) as u8 as f64,
                    1 => (a == 1) as u8 as f64,
                    2 => (a == 2 * 7) as u8 as f64 - (a == 2 * 8 + 1) as u8 as f64,
                    3 => ((a as f64) * 0.37).sin(),
                    4 => ((a / 2) as f64 * 0.9).cos() * if a % 2 == 0 { 1.0 } else { -0.3 },
                    _ => {
                        if a % 3 == 0 {
                            1.0
                        } else {
                            -0.5
                        }
                    }
                })
                .collect()
        })
        .collect();
    let draws = 20_000;
    let mut sums = vec![(0.0, 0.0); dirs.len()];
    for step in 0..draws {
        let dz = increment(&model, &th, noise_only, &y, step, h);
        let sum_n: f64 = dz.iter().step_by(2).sum();
        let abs_n: f64 = dz.iter().step_by(2).map(|v| v.abs()).sum();
        assert!(sum_n.abs() <= 1e-14 * abs_n, "the noise moves A-mass");
        for (d, v) in dirs.iter().enumerate() {
            let p: f64 = v.iter().zip(&dz).map(|(a, b)| a * b).sum();
            sums[d].0 += p;
            sums[d].1 += p * p;
        }
    }
    for (d, v) in dirs.iter().enumerate() {
        let vmv: f64 = (0..n2)
            .map(|a| v[a] * m[a].iter().zip(v).map(|(x, y)| x * y).sum::<f64>())
            .sum();
        let want = 2.0 * k_b * h * vmv;
        let n = draws as f64;
        let mean = sums[d].0 / n;
        let var = sums[d].1 / n - mean * mean;
        // A Gaussian's sample variance has relative standard error sqrt(2 / n).
        let se = want * (2.0 / n).sqrt();
        assert!(
            (var - want).abs() <= 5.0 * se,
            "direction {d}: variance {var} against 2 k_B h v M v = {want} (se {se})"
        );
        assert!(
            mean.abs() <= 5.0 * (want / n).sqrt(),
            "direction {d}: mean {mean}"
        );
    }
    // Without surface tension the energy terms cancel too.
    let text = serde_json::to_string(sc.scene()).unwrap();
    let flat = demix::scene::parse(&text, &["surface_tension=0".to_string()])
        .unwrap()
        .validate()
        .unwrap();
    let model = flat.model();
    for step in 0..50 {
        let dz = increment(&model, &th, noise_only, &y, step, h);
        let sum_u: f64 = dz.iter().skip(1).step_by(2).sum();
        let abs_u: f64 = dz.iter().skip(1).step_by(2).map(|v| v.abs()).sum();
        assert!(sum_u.abs() <= 1e-14 * abs_u, "the noise moves energy");
    }
}
