//! Thermal fluctuations (MODEL.md section 9) against numbers made here: the friction
//! matrix `M` built pair by pair from MODEL.md's `G_p` and `L_p`, its divergence by
//! central differences, the noise's covariance against `2 k_B M h`, and the conservation
//! laws of the pair increments.
#![allow(clippy::needless_range_loop)]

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

/// Two particles of `N0 = 9.49` molecules joined by one pair of weight `K = 1`, at
/// `x = 1/2`, `T = 1.3` (MODEL.md section 9's check: `q = 0`, `D0 = 2`, `kappa = 0.45`,
/// `k_B = 0.1`), with the Soret constant `S0`.
pub(crate) struct TwoParticles {
    pub(crate) fluid: demix::physics::thermo::Fluid,
    pub(crate) transport: demix::physics::Transport,
    pub(crate) k_b: f64,
    pub(crate) x: f64,
    pub(crate) u: f64,
}

impl TwoParticles {
    pub(crate) fn new(soret: f64) -> Self {
        let fluid = demix::physics::thermo::Fluid::new(2, 0.3, 1.0, 0.0, 9.49, 0.06);
        TwoParticles {
            u: fluid.energy(0.5, 1.3),
            fluid,
            transport: demix::physics::Transport {
                diffusion: 2.0,
                soret,
                conductivity: 0.45,
            },
            k_b: 0.1,
            x: 0.5,
        }
    }

    /// MODEL.md section 3's entropy of one particle, written out here.
    fn entropy(&self, x: f64, u: f64) -> Option<f64> {
        let f = &self.fluid;
        let (n0, a, d) = (f.n0(), f.a(), 2.0);
        let g = 2.0 * x * x - 2.0 * x + 1.0;
        let t = (2.0 / d) * (u / f.n_mol() + n0 * a * g);
        if !(x > 0.0 && x < 1.0 && t > 0.0) {
            return None;
        }
        let lambda = f.lambda_c() / t.sqrt();
        let n = f.n_mol();
        Some(
            n * ((d + 2.0) / 2.0 - (n0 * lambda.powf(d) / (1.0 - n0)).ln())
                - n * (x * x.ln() + (1.0 - x) * (1.0 - x).ln()),
        )
    }

    /// `Var x_1` and `Var T_1` over `exp((S_1 + S_2) / k_B)` at fixed `x_1 + x_2` and
    /// `U_1 + U_2`, by the midpoint rule on a grid of +-9 standard deviations (from the
    /// Gaussian estimate, refined once) in `(x_1, U_1)`.
    fn quadrature(&self) -> (f64, f64) {
        let (vx, vt, _) = self.quadrature_with_mean();
        (vx, vt)
    }

    /// [`TwoParticles::quadrature`] and `<T_1>`.
    pub(crate) fn quadrature_with_mean(&self) -> (f64, f64, f64) {
        let (x0, u0) = (self.x, self.u);
        let log_p = |x: f64, u: f64| -> Option<f64> {
            Some((self.entropy(x, u)? + self.entropy(2.0 * x0 - x, 2.0 * u0 - u)?) / self.k_b)
        };
        let moments = |wx: f64, wu: f64| {
            let k = 600;
            let (mut z, mut mx, mut mxx, mut mt, mut mtt) = (0.0, 0.0, 0.0, 0.0, 0.0);
            let (mut mu_, mut muu) = (0.0, 0.0);
            let base = log_p(x0, u0).unwrap();
            for a in 0..k {
                let x = x0 - wx + 2.0 * wx * (a as f64 + 0.5) / k as f64;
                for b in 0..k {
                    let u = u0 - wu + 2.0 * wu * (b as f64 + 0.5) / k as f64;
                    let Some(lp) = log_p(x, u) else { continue };
                    let w = (lp - base).exp();
                    let t = self.fluid.temperature(x, u);
                    z += w;
                    mx += w * x;
                    mxx += w * x * x;
                    mt += w * t;
                    mtt += w * t * t;
                    mu_ += w * u;
                    muu += w * u * u;
                }
            }
            let (mx, mt, mu_) = (mx / z, mt / z, mu_ / z);
            (
                mxx / z - mx * mx,
                mtt / z - mt * mt,
                muu / z - mu_ * mu_,
                mt,
            )
        };
        let (mut wx, mut wu) = (0.2, 0.3 * self.fluid.n_mol());
        let mut out = (0.0, 0.0, 0.0);
        for _ in 0..3 {
            let (vx, vt, vu, mt) = moments(wx, wu);
            out = (vx, vt, mt);
            wx = (9.0 * vx.sqrt()).min(0.49);
            wu = 9.0 * vu.sqrt();
        }
        out
    }

    /// `dz` of one Euler-Maruyama step of `h` at `(x1, u1, x2, u2)` (in `(x, U)`): the
    /// library's pair fluxes and pair increments (with or without the drift) for both
    /// ordered pairs, the noise `w` as seen from particle 1.
    fn step(&self, s: [f64; 4], h: f64, w: [f64; 2], drift: bool) -> Option<[f64; 4]> {
        use demix::physics::fluctuations::{pair_increment, StepScale, TransportDerivs};
        use demix::physics::pair::{pair_flux, Point, PointDerivs};
        let (f, tr) = (&self.fluid, &self.transport);
        let p1 = Point::new(f, tr, s[0], s[1])?;
        let p2 = Point::new(f, tr, s[2], s[3])?;
        let d1 = TransportDerivs::of(&PointDerivs::new(f, tr, &p1, s[0]));
        let d2 = TransportDerivs::of(&PointDerivs::new(f, tr, &p2, s[2]));
        let mut scale = StepScale::new(self.k_b, h, f.n_mol());
        if !drift {
            scale.kb_h = 0.0;
        }
        let m = f.n_mol();
        let soret = tr.soret != 0.0;
        let inc = |pa: &Point, pb: &Point, da, db, w: [f64; 2]| {
            if soret {
                pair_increment::<false, true>(pa, pb, da, db, 1.0, 1.0, 0.0, w, &scale)
            } else {
                pair_increment::<false, false>(pa, pb, da, db, 1.0, 1.0, 0.0, w, &scale)
            }
        };
        let flux = |pa: &Point, pb: &Point| {
            let pf = if soret {
                pair_flux::<false, true>(pa, pb, 1.0)
            } else {
                pair_flux::<false, false>(pa, pb, 1.0)
            };
            [pf.j, pf.q + pf.carried * pf.j]
        };
        let (f1, f2) = (flux(&p1, &p2), flux(&p2, &p1));
        let i1 = inc(&p1, &p2, &d1, &d2, w);
        let i2 = inc(&p2, &p1, &d2, &d1, [-w[0], -w[1]]);
        Some([
            s[0] + (h * f1[0] + i1[0]) / m,
            s[1] + h * f1[1] + i1[1],
            s[2] + (h * f2[0] + i2[0]) / m,
            s[3] + h * f2[1] + i2[1],
        ])
    }

    /// `Var x_1` and `Var T_1` of Euler-Maruyama at step `h` (with or without the drift):
    /// `replicas` independent pairs, each sampled every 10 time units after 60, `samples`
    /// times; with the standard errors of the two variances (the samples independent).
    fn dynamics(&self, h: f64, drift: bool, replicas: u32, samples: u32) -> [(f64, f64); 2] {
        use demix::physics::random::{key_of, normal_pair, Site};
        use rayon::prelude::*;
        let key = key_of(2026);
        let burn = (60.0 / h).round() as u64;
        let every = (10.0 / h).round() as u64;
        let per: Vec<Vec<(f64, f64)>> = (0..replicas)
            .into_par_iter()
            .map(|r| {
                let mut s = [self.x, self.u, self.x, self.u];
                let mut out = Vec::new();
                for step in 0..burn + every * samples as u64 {
                    let xi = normal_pair(
                        key,
                        Site {
                            lo: r,
                            hi: r,
                            step,
                            node: 0,
                        },
                    );
                    let w = [h.sqrt() * xi[0], h.sqrt() * xi[1]];
                    s = self.step(s, h, w, drift).expect("the pair stays physical");
                    if step >= burn && (step + 1 - burn).is_multiple_of(every) {
                        out.push((s[0], self.fluid.temperature(s[0], s[1])));
                    }
                }
                out
            })
            .collect();
        let all: Vec<(f64, f64)> = per.into_iter().flatten().collect();
        let n = all.len() as f64;
        let var = |v: &dyn Fn(&(f64, f64)) -> f64| {
            let m = all.iter().map(v).sum::<f64>() / n;
            let m2 = all.iter().map(|p| (v(p) - m).powi(2)).sum::<f64>() / n;
            let m4 = all.iter().map(|p| (v(p) - m).powi(4)).sum::<f64>() / n;
            (m2, ((m4 - m2 * m2) / n).sqrt())
        };
        [var(&|p| p.0), var(&|p| p.1)]
    }
}

/// Two particles: Euler-Maruyama's stationary `Var x_1` and `Var T_1` against quadrature
/// of `exp(S / k_B)`, with Soret off and on, within 3 standard errors (160 000 samples:
/// 0.34 %) plus the scheme's first-order bias at `h = 0.02`, 0.3 % (measured with 400 000
/// samples: +0.94 % and +0.49 % at h = 0.08 and 0.04, 0.0 +- 0.2 % at 0.02). Without the
/// Ito drift `Var x_1` is 2.5 % high (as MODEL.md section 9 says), and the same check
/// fails.
#[test]
fn two_particles_reach_exp_s_over_kb_and_only_with_the_drift() {
    for soret in [0.0, 0.5] {
        let two = TwoParticles::new(soret);
        let (vx, vt) = two.quadrature();
        let [(dx, ex), (dt, et)] = two.dynamics(0.02, true, 800, 200);
        eprintln!(
            "S0 = {soret}: Var x {dx:.6e} +- {ex:.1e} (quadrature {vx:.6e}, {:+.2} %), \
             Var T {dt:.6e} +- {et:.1e} (quadrature {vt:.6e}, {:+.2} %)",
            100.0 * (dx / vx - 1.0),
            100.0 * (dt / vt - 1.0)
        );
        assert!(
            (dx - vx).abs() <= 3.0 * ex + 3e-3 * vx,
            "S0 = {soret}: Var x"
        );
        assert!(
            (dt - vt).abs() <= 3.0 * et + 3e-3 * vt,
            "S0 = {soret}: Var T"
        );
        if soret == 0.0 {
            let [(nx, enx), _] = two.dynamics(0.02, false, 800, 200);
            eprintln!(
                "without the drift: Var x {nx:.6e} +- {enx:.1e}, {:+.2} %",
                100.0 * (nx / vx - 1.0)
            );
            assert!(
                (nx - vx).abs() > 3.0 * enx + 3e-3 * vx,
                "without the drift Var x = {nx} still passes against {vx}"
            );
        }
    }
}
