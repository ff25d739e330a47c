//! Property tests over random valid scenes and random states (MODEL.md sections 3-5):
//!
//! - the right-hand side equals MODEL.md section 5 written out here pair by pair, from the
//!   per-particle `T`, `mu`, `eps` and `mu_hat` computed with the library's equations of
//!   state (and `mu_hat`'s coefficient from section 4, not from the model);
//! - the rates of the invariants vanish: `sum_i dU_i/dt + dE_st/dt = 0` with
//!   `dE_st/dt = sum_i m mu_hat_i dx_i/dt`, and `sum_i dx_i/dt = 0`, to round-off;
//! - `dS/dt >= 0` pair by pair (`J XJ + Q XQ` of every ordered pair), and the model's
//!   `entropy_production` equals both half the sum over ordered pairs and the chain rule
//!   `sum_i (dS/dx_i dx_i/dt + dS/dU_i dU_i/dt)` with `dS/dx = -m mu / T`, `dS/dU = 1 / T`
//!   (checked against finite differences of the library's `S(x, U)`);
//! - the specialised right-hand side equals the general one.
//!
//! Scenes: 2D (6..=12 per side) and 3D (6 or 7 per side), `alpha` in (0.3, 1.7), `delta`
//! in (-0.5, 0.5), `x0`, `T0`, `q` in [0, 2], Soret within `S0^2 T_max <= 4 D0 kappa` at
//! the state's highest temperature, noise. States: the scene's initial state with every
//! `x_i` and `T_i` perturbed independently (`x` within 90 % of its distance to 0 and 1,
//! `T` by up to 50 %).

use demix::physics::model::{Model, Terms};
use demix::physics::thermo::Fluid;
use demix::scene::{self, ValidScene};
use proptest::prelude::*;
use serde_json::json;

/// Cases per property: the file runs in about a second in release.
const CASES: u32 = 1000;

/// The cases are drawn from a fixed seed, so CI tests the same 1000 scenes every time and
/// a failure reproduces; `PROPTEST_RNG_SEED` does not override it (change it here to
/// explore other cases).
fn config() -> ProptestConfig {
    ProptestConfig {
        cases: CASES,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_2026),
        ..ProptestConfig::default()
    }
}

/// One random scene and state.
#[derive(Clone, Debug)]
struct Case {
    dim: usize,
    n: usize,
    overlap: f64,
    side: f64,
    density: f64,
    alpha: f64,
    delta: f64,
    x0: f64,
    t0: f64,
    noise_frac: f64,
    seed: u64,
    q: f64,
    diffusion: f64,
    conductivity: f64,
    soret_frac: f64,
    dx_amp: f64,
    dt_amp: f64,
    state_seed: u64,
}

fn lattice() -> impl Strategy<Value = (usize, usize, f64, f64)> {
    prop_oneof![(Just(2usize), 6usize..=12), (Just(3usize), 6usize..=7)]
        .prop_flat_map(|(dim, n)| (Just(dim), Just(n), 1.5..2.5f64, 10.0..400.0f64))
}

fn case() -> impl Strategy<Value = Case> {
    (
        lattice(),
        (0.1..0.6f64, 0.3..1.7f64, -0.5..0.5f64),
        (0.05..0.95f64, 0.2..2.0f64, 0.0..1.0f64, any::<u64>()),
        (
            prop_oneof![Just(0.0), 0.0..2.0f64],
            0.001..0.1f64,
            0.01..1.0f64,
            prop_oneof![Just(0.0), -1.0..1.0f64],
        ),
        (0.0..0.9f64, 0.0..0.5f64, any::<u64>()),
    )
        .prop_map(
            |(
                (dim, n, overlap, side),
                (density, alpha, delta),
                (x0, t0, noise_frac, seed),
                (q, diffusion, conductivity, soret_frac),
                (dx_amp, dt_amp, state_seed),
            )| Case {
                dim,
                n,
                overlap,
                side,
                density,
                alpha,
                delta,
                x0,
                t0,
                noise_frac,
                seed,
                q,
                diffusion,
                conductivity,
                soret_frac,
                dx_amp,
                dt_amp,
                state_seed,
            },
        )
}

impl Case {
    /// The highest temperature the perturbed state can reach.
    fn t_max(&self) -> f64 {
        self.t0 * (1.0 + self.dt_amp)
    }

    /// `S0` within the entropy bound at the state's highest temperature.
    fn soret(&self) -> f64 {
        self.soret_frac * (4.0 * self.diffusion * self.conductivity / self.t_max()).sqrt()
    }

    /// The scene, validated (a case outside validation's ranges is a bug of this test).
    fn scene(&self) -> ValidScene {
        // x (1 +- 2 noise) stays in (0, 1).
        let noise = self.noise_frac * 0.49 * (1.0f64).min((1.0 - self.x0) / self.x0);
        let text = json!({
            "name": "property",
            "lattice": { "dim": self.dim, "particles_per_side": self.n, "box": self.side,
                         "overlap": self.overlap },
            "fluid": { "density": self.density, "alpha": self.alpha, "delta": self.delta },
            "transport": { "diffusion": self.diffusion, "soret": self.soret(),
                           "conductivity": self.conductivity },
            "surface_tension": self.q,
            "initial": { "mass_fraction": self.x0, "temperature": self.t0, "noise": noise,
                         "seed": self.seed },
            "run": { "t_end": 1, "outputs": 1, "snapshots": 0 }
        })
        .to_string();
        scene::parse(&text, &[])
            .expect("the case parses")
            .validate()
            .unwrap_or_else(|e| panic!("{self:?}: {e}"))
    }

    /// The scene's initial state with each `x_i` and `T_i` perturbed independently.
    fn state(&self, sc: &ValidScene) -> Vec<f64> {
        let f = sc.fluid();
        let mut y = sc.initial_state();
        let mut rng = SplitMix(self.state_seed);
        for p in y.chunks_exact_mut(2) {
            let (x, t) = (p[0], f.temperature(p[0], p[1]));
            let x = x + self.dx_amp * x.min(1.0 - x) * rng.symmetric();
            let t = t * (1.0 + self.dt_amp * rng.symmetric());
            p[0] = x;
            p[1] = f.energy(x, t);
        }
        y
    }
}

/// A small deterministic generator for the state's perturbations.
struct SplitMix(u64);

impl SplitMix {
    /// Uniform in [-1, 1).
    fn symmetric(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        2.0 * (z >> 11) as f64 / (1u64 << 53) as f64 - 1.0
    }
}

/// Per-particle thermodynamics from the library's equations of state (MODEL.md 3, 4).
struct Particle {
    t: f64,
    mu: f64,
    eps: f64,
    mu_hat: f64,
}

/// MODEL.md section 5 written out: the RHS, each ordered pair's entropy production, and
/// scales of the sums (sums of absolute values of what is added).
struct Reference {
    particles: Vec<Particle>,
    dx: Vec<f64>,
    du: Vec<f64>,
    /// Per particle: `sum_j |J| / m` and `sum_j |Q| + |sig J / 2| + |dmh J / 2|`.
    dx_scale: Vec<f64>,
    du_scale: Vec<f64>,
    /// `J XJ + Q XQ` of each ordered pair, and the sum of the absolute values of its terms.
    pair_production: Vec<(f64, f64)>,
    /// `sum |J| / m` over ordered pairs.
    mass_scale: f64,
    /// `sum |Q| + |sig J / 2| + |dmh J / 2|` over ordered pairs.
    energy_scale: f64,
}

/// `mu_hat`'s coefficient from MODEL.md section 4: `-(N0 / m0) c` with
/// `c = c_AA - 2 c_AB + c_BB`, `c_ab = -q a_ab / integral(F)`, `a_AA = a (1 - delta)`,
/// `a_BB = a (1 + delta)`, `a_AB = a (1 - alpha)`.
fn mu_hat_coefficient(sc: &ValidScene) -> f64 {
    let f = sc.fluid();
    let q = sc.scene().surface_tension;
    let (a_aa, a_bb, a_ab) = (
        f.a() * (1.0 - f.delta()),
        f.a() * (1.0 + f.delta()),
        f.a() * (1.0 - f.alpha()),
    );
    let integral = sc.kernel().integral_f();
    let c = -q * a_aa / integral + 2.0 * q * a_ab / integral - q * a_bb / integral;
    -f.n_mol() * c
}

fn reference(sc: &ValidScene, model: &Model, y: &[f64]) -> Reference {
    let f: Fluid = sc.fluid();
    let (d0, s0, kappa) = {
        let t = &sc.scene().transport;
        (t.diffusion, t.soret, t.conductivity)
    };
    let g = model.graph();
    let n = g.len();
    let coef = mu_hat_coefficient(sc);
    let particles: Vec<Particle> = (0..n)
        .map(|i| {
            let (x, u) = (y[2 * i], y[2 * i + 1]);
            let t = f.temperature(x, u);
            let mut acc = 0.0;
            for (&j, &fk) in g.neighbours(i).iter().zip(g.f()) {
                acc += fk * (x - y[2 * j as usize]);
            }
            Particle {
                t,
                mu: f.mu(x, t),
                eps: f.eps(x),
                mu_hat: coef * acc,
            }
        })
        .collect();
    let m = f.n_mol();
    let mut r = Reference {
        particles: Vec::new(),
        dx: vec![0.0; n],
        du: vec![0.0; n],
        dx_scale: vec![0.0; n],
        du_scale: vec![0.0; n],
        pair_production: Vec::new(),
        mass_scale: 0.0,
        energy_scale: 0.0,
    };
    for i in 0..n {
        let (pi, xi) = (&particles[i], y[2 * i]);
        for (&j, &k) in g.neighbours(i).iter().zip(g.k()) {
            let (pj, xj_) = (&particles[j as usize], y[2 * j as usize]);
            assert!(k > 0.0, "K_ij = {k}");
            let xq = 1.0 / pi.t - 1.0 / pj.t;
            let sig = pi.eps + pj.eps;
            let dmh = pi.mu_hat - pj.mu_hat;
            let xj = -(pi.mu / pi.t - pj.mu / pj.t) + 0.5 * sig * xq
                - 0.5 * dmh * (1.0 / pi.t + 1.0 / pj.t);
            let a = d0 * xi * (1.0 - xi) * pi.t + d0 * xj_ * (1.0 - xj_) * pj.t;
            let b = s0 * xi * (1.0 - xi) * pi.t * pi.t + s0 * xj_ * (1.0 - xj_) * pj.t * pj.t;
            let c = kappa * (pi.t * pi.t + pj.t * pj.t);
            let jf = k * (a * xj + b * xq);
            let qf = k * (b * xj + c * xq);
            r.dx[i] += jf / m;
            r.du[i] += qf + 0.5 * (sig - dmh) * jf;
            let terms = [k * a * xj * xj, 2.0 * k * b * xj * xq, k * c * xq * xq];
            r.pair_production.push((
                jf * xj + qf * xq,
                terms.iter().map(|v| v.abs()).sum::<f64>(),
            ));
            r.dx_scale[i] += jf.abs() / m;
            r.du_scale[i] += qf.abs() + (0.5 * sig * jf).abs() + (0.5 * dmh * jf).abs();
        }
    }
    r.particles = particles;
    r.mass_scale = r.dx_scale.iter().sum();
    r.energy_scale = r.du_scale.iter().sum();
    r
}

/// A case's scene, model, state, the model's `dy/dt` there, and MODEL.md's reference.
fn evaluate(c: &Case) -> (ValidScene, Model, Vec<f64>, Vec<f64>, Reference) {
    let sc = c.scene();
    let model = sc.model();
    let y = c.state(&sc);
    let dy = rhs(&model, &y);
    let r = reference(&sc, &model, &y);
    (sc, model, y, dy, r)
}

fn rhs(model: &Model, y: &[f64]) -> Vec<f64> {
    let mut dy = vec![0.0; y.len()];
    model
        .rhs(y, &mut dy, &mut model.scratch())
        .expect("a physical state");
    dy
}

const GENERAL: Terms = Terms {
    surface_tension: true,
    soret: true,
};

proptest! {
    #![proptest_config(config())]

    /// The model's RHS is MODEL.md section 5, and it conserves energy and `mass_a`.
    #[test]
    fn rhs_is_model_md_and_conserves_energy_and_mass(c in case()) {
        let (sc, model, _, dy, r) = evaluate(&c);
        let m = sc.fluid().n_mol();
        let coef = mu_hat_coefficient(&sc);
        prop_assert!((coef - model.mu_hat_coefficient()).abs() <= 1e-13 * coef.abs());
        let n = model.particles();
        for i in 0..n {
            let ex = (dy[2 * i] - r.dx[i]).abs();
            let eu = (dy[2 * i + 1] - r.du[i]).abs();
            prop_assert!(ex <= 1e-13 * r.dx_scale[i],
                "dx_{i}/dt: model {} vs MODEL.md {}", dy[2 * i], r.dx[i]);
            prop_assert!(eu <= 1e-13 * r.du_scale[i],
                "dU_{i}/dt: model {} vs MODEL.md {}", dy[2 * i + 1], r.du[i]);
        }
        let (mut de, mut de_abs, mut dm, mut dm_abs) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..n {
            let (dx, du) = (dy[2 * i], dy[2 * i + 1]);
            let dst = m * r.particles[i].mu_hat * dx;
            de += du + dst;
            de_abs += du.abs() + dst.abs();
            dm += dx;
            dm_abs += dx.abs();
        }
        let e_scale = de_abs + r.energy_scale;
        prop_assert!(de.abs() <= 1e-12 * e_scale, "dE/dt = {de:e} (scale {e_scale:e})");
        let m_scale = dm_abs + r.mass_scale;
        prop_assert!(dm.abs() <= 1e-12 * m_scale, "d sum x/dt = {dm:e} (scale {m_scale:e})");
    }

    /// `dS/dt >= 0` pair by pair; the model's production is half the sum over ordered
    /// pairs and the chain rule through `dS/dx = -m mu / T`, `dS/dU = 1 / T`.
    #[test]
    fn entropy_production_is_nonnegative_pair_by_pair(c in case()) {
        let (sc, model, y, dy, r) = evaluate(&c);
        let f = sc.fluid();
        let m = f.n_mol();
        let (mut pairs, mut pairs_abs) = (0.0, 0.0);
        for &(p, scale) in &r.pair_production {
            prop_assert!(p >= -1e-14 * scale, "a pair produces {p:e} (scale {scale:e})");
            pairs += p;
            pairs_abs += scale;
        }
        let (mut chain, mut chain_abs) = (0.0, 0.0);
        for (i, p) in r.particles.iter().enumerate() {
            let (x, u) = (y[2 * i], y[2 * i + 1]);
            let (ds_dx, ds_du) = (-m * p.mu / p.t, 1.0 / p.t);
            // The derivatives against central differences of the library's S(x, U).
            let hx = 1e-6 * x.min(1.0 - x);
            let fd_x = (f.entropy(x + hx, u) - f.entropy(x - hx, u)) / (2.0 * hx);
            let hu = 1e-6 * m * p.t;
            let fd_u = (f.entropy(x, u + hu) - f.entropy(x, u - hu)) / (2.0 * hu);
            let s_scale = f.entropy(x, u).abs() + m;
            prop_assert!((fd_x - ds_dx).abs() <= 1e-6 * ds_dx.abs() + 1e-14 * s_scale / hx,
                "dS/dx_{i}: {fd_x} vs -m mu / T = {ds_dx}");
            prop_assert!((fd_u - ds_du).abs() <= 1e-6 * ds_du.abs() + 1e-14 * s_scale / hu,
                "dS/dU_{i}: {fd_u} vs 1 / T = {ds_du}");
            let terms = [ds_dx * dy[2 * i], ds_du * dy[2 * i + 1]];
            chain += terms[0] + terms[1];
            chain_abs += terms[0].abs() + terms[1].abs();
        }
        let mut s = model.scratch();
        model.thermo_pass(&y, &mut s).expect("a physical state");
        let production = model.entropy_production(&s);
        let half = 0.5 * pairs;
        prop_assert!(production >= -1e-14 * pairs_abs, "dS/dt = {production:e}");
        prop_assert!((production - half).abs() <= 1e-12 * pairs_abs,
            "dS/dt = {production:e}, half the pair sum {half:e}");
        prop_assert!((production - chain).abs() <= 1e-11 * (chain_abs + pairs_abs),
            "dS/dt = {production:e}, chain rule {chain:e} (scale {chain_abs:e})");
    }

    /// The specialised RHS (only the terms the scene needs) equals the general one.
    #[test]
    fn specialised_rhs_equals_general(c in case()) {
        let sc = c.scene();
        let y = c.state(&sc);
        let special = rhs(&sc.model(), &y);
        let general = rhs(&Model::with_terms(&sc.physics(), GENERAL), &y);
        let scale = special.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (k, (u, v)) in special.iter().zip(&general).enumerate() {
            prop_assert!((u - v).abs() <= 1e-13 * scale, "component {k}: {u} vs {v}");
        }
    }
}

/// The absolute entropy of one particle against MODEL.md section 3 written out here,
/// `S = N0 [(D + 2)/2 - ln(n0 Lambda^D / (1 - n0))] - N0 [x ln x + (1 - x) ln(1 - x)]`
/// with `Lambda = lambda_c T^(-1/2)`, in 2D and 3D and for two thermal wavelengths (the
/// derivative checks cannot see the constant `lambda_c` shifts it by).
#[test]
fn the_entropy_is_model_md_section_3_to_round_off() {
    for (dim, n0, n_mol, lambda_c) in [(2usize, 0.3f64, 9.49f64, 0.06f64), (3, 0.25, 31.0, 0.2)] {
        let f = Fluid::new(dim, n0, 1.3, 0.2, n_mol, lambda_c);
        assert_eq!(f.lambda_c(), lambda_c);
        for (x, t) in [(0.3f64, 0.7f64), (0.81, 1.6)] {
            let d = dim as f64;
            let lambda = lambda_c * t.powf(-0.5);
            let expect = n_mol * ((d + 2.0) / 2.0 - (n0 * lambda.powf(d) / (1.0 - n0)).ln())
                - n_mol * (x * x.ln() + (1.0 - x) * (1.0 - x).ln());
            let got = f.entropy(x, f.energy(x, t));
            assert!(
                (got - expect).abs() < 1e-12 * expect.abs().max(1.0),
                "D = {dim}, x = {x}, T = {t}: {got} against {expect}"
            );
        }
    }
}

/// `(d mu / d x)_T` against central differences of `mu`, and the spinodal's two roots:
/// one either side of the critical composition, each where `(d mu / d x)_T` vanishes
/// (by differences of `mu`, not through `dmu_dx`), on an asymmetric fluid.
#[test]
fn the_spinodal_is_where_mu_stops_rising() {
    let f = Fluid::new(2, 0.3, 1.3, 0.2, 9.49, 0.06);
    let dmu = |x: f64, t: f64| {
        let h = 1e-6;
        (f.mu(x + h, t) - f.mu(x - h, t)) / (2.0 * h)
    };
    for (x, t) in [(0.3f64, 0.7f64), (0.62, 1.2), (0.9, 0.4)] {
        let (a, b) = (f.dmu_dx(x, t), dmu(x, t));
        assert!(
            (a - b).abs() < 1e-6 * b.abs().max(1.0),
            "x {x}, T {t}: {a} against {b}"
        );
    }
    let tc = f.critical_temperature();
    for t in [0.3 * tc, 0.8 * tc] {
        let (lo, hi) = f.spinodal(t).expect("below T_c");
        assert!(lo < 0.5 && hi > 0.5 && lo > 0.0 && hi < 1.0, "{lo}, {hi}");
        for x in [lo, hi] {
            assert!(
                dmu(x, t).abs() < 1e-6,
                "T {t}: d mu/dx at {x} = {}",
                dmu(x, t)
            );
        }
    }
    assert!(f.spinodal(1.01 * tc).is_none());
}
