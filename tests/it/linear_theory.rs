//! Rates against linear theory derived from MODEL.md alone.
//!
//! Around a uniform state `(x0, T0)` the lattice equations of MODEL.md section 5 are
//! linear in the perturbation `(xi_i, u_i) = (x_i - x0, U_i - U0)`. A lattice Fourier mode
//! `cos(k . r_i)` turns every pair sum `sum_j K_ij (f_i - f_j)` into `lambda(k) f`, with
//!
//! ```text
//! lambda(k) = sum_r K(r) (1 - cos(k . r)),   K(r) = F(r) / d^2,   d = W(0) + sum_r W(r)
//! phi(k)    = sum_r F(r) (1 - cos(k . r))     (the mu_hat sum)
//! ```
//!
//! over the neighbour offsets `r`. With `theta = (2/D)(u / N0 - 2 eps0 xi)` (from `U(x, T)`),
//! `g_x = d(mu/T)/dx = 1/(x0 (1 - x0)) - 4 alpha n0 a / T0`, `A = 2 D0 x0 (1 - x0) T0`,
//! `B = 2 S0 x0 (1 - x0) T0^2`, `C = 2 kappa T0^2` and `c = -2 q alpha a / integral(F)`,
//!
//! ```text
//! XJ = (-g_x + N0 c phi / T0) xi + (eps0 / T0^2) theta,    XQ = -theta / T0^2
//! m dxi/dt = lambda (A XJ + B XQ),    du/dt = lambda (B XJ + C XQ) + eps0 m dxi/dt
//! ```
//!
//! a 2x2 symbol `M(k)` per wavevector, whose eigenvalues are the growth (> 0) or decay
//! (< 0) rates of the mode. Everything here (kernel, lattice sums, equations of state) is
//! written from MODEL.md in this file; the code under test is only the model's right-hand
//! side and the RK4 integrator. Its long-wavelength limits are the continuum coefficients
//! `D_F = (D0 / n0)(T - 4 alpha a n0 x (1 - x))` and `chi = 2 kappa / (D n0)`.

use demix::integrate::rk4::Rk4;
use demix::physics::model::Model;
use demix::scene::{self, ValidScene};
use std::f64::consts::PI;

/// The physical constants of one uniform state, from MODEL.md sections 1-5.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Theory {
    pub(crate) dim: usize,
    pub(crate) n: usize,
    pub(crate) side: f64,
    pub(crate) overlap: f64,
    pub(crate) n0: f64,
    pub(crate) alpha: f64,
    pub(crate) delta: f64,
    pub(crate) d0: f64,
    pub(crate) s0: f64,
    pub(crate) kappa: f64,
    pub(crate) q: f64,
    pub(crate) x0: f64,
    pub(crate) t0: f64,
}

impl Theory {
    pub(crate) fn spacing(&self) -> f64 {
        self.side / self.n as f64
    }
    pub(crate) fn h(&self) -> f64 {
        self.overlap * self.spacing()
    }
    pub(crate) fn particles(&self) -> usize {
        self.n.pow(self.dim as u32)
    }
    /// `N0 = n0 L^D / N_T`, also the particle mass `m`.
    pub(crate) fn n_mol(&self) -> f64 {
        self.n0 * self.side.powi(self.dim as i32) / self.particles() as f64
    }
    pub(crate) fn a(&self) -> f64 {
        1.0 / (self.alpha * self.n0)
    }
    pub(crate) fn c_d(&self) -> f64 {
        let h = self.h();
        match self.dim {
            2 => 5.0 / (PI * h * h),
            _ => 105.0 / (16.0 * PI * h * h * h),
        }
    }
    /// Lucy's `W(r)`.
    pub(crate) fn w(&self, r: f64) -> f64 {
        let u = r / self.h();
        if u >= 1.0 {
            0.0
        } else {
            self.c_d() * (1.0 + 3.0 * u) * (1.0 - u).powi(3)
        }
    }
    /// `F(r) = 12 C_D / h^2 (1 - r/h)^2`.
    pub(crate) fn f(&self, r: f64) -> f64 {
        let u = r / self.h();
        if u >= 1.0 {
            0.0
        } else {
            12.0 * self.c_d() / (self.h() * self.h()) * (1.0 - u).powi(2)
        }
    }
    /// `integral of F`: 10/h^2 in 2D, 10.5/h^2 in 3D.
    pub(crate) fn integral_f(&self) -> f64 {
        let h2 = self.h() * self.h();
        if self.dim == 2 {
            10.0 / h2
        } else {
            10.5 / h2
        }
    }
    /// The neighbour offsets (integer, minimum image) within `h`, with their distances.
    pub(crate) fn offsets(&self) -> Vec<([i64; 3], f64)> {
        let n = self.n as i64;
        let reach = self.overlap.ceil() as i64;
        let zr = if self.dim == 3 { reach } else { 0 };
        let mut out = Vec::new();
        for a in -reach..=reach {
            for b in -reach..=reach {
                for c in -zr..=zr {
                    if (a, b, c) == (0, 0, 0) || a.abs() * 2 > n || b.abs() * 2 > n {
                        continue;
                    }
                    let r = self.spacing() * ((a * a + b * b + c * c) as f64).sqrt();
                    if r < self.h() {
                        out.push(([a, b, c], r));
                    }
                }
            }
        }
        out
    }
    pub(crate) fn density(&self) -> f64 {
        self.w(0.0) + self.offsets().iter().map(|&(_, r)| self.w(r)).sum::<f64>()
    }
    /// `(lambda(k), phi(k))` for the lattice wavevector with integer indices `m`.
    pub(crate) fn symbols(&self, m: [i64; 3]) -> (f64, f64) {
        let d = self.density();
        let (mut lam, mut phi) = (0.0, 0.0);
        for (o, r) in self.offsets() {
            let arg = 2.0 * PI * (0..3).map(|k| (m[k] * o[k]) as f64).sum::<f64>() / self.n as f64;
            let one_minus_cos = 1.0 - arg.cos();
            lam += self.f(r) / (d * d) * one_minus_cos;
            phi += self.f(r) * one_minus_cos;
        }
        (lam, phi)
    }
    pub(crate) fn eps0(&self) -> f64 {
        self.n0 * self.a() * (self.alpha + self.delta - 2.0 * self.alpha * self.x0)
    }
    /// The 2x2 symbol acting on `(xi, u)` amplitudes.
    pub(crate) fn matrix(&self, m: [i64; 3]) -> [[f64; 2]; 2] {
        let (lam, phi) = self.symbols(m);
        let (x, t, dd) = (self.x0, self.t0, self.dim as f64);
        let mass = self.n_mol();
        let eps0 = self.eps0();
        let g_x = 1.0 / (x * (1.0 - x)) - 4.0 * self.alpha * self.n0 * self.a() / t;
        let c = -2.0 * self.q * self.alpha * self.a() / self.integral_f();
        let a_ = 2.0 * self.d0 * x * (1.0 - x) * t;
        let b_ = 2.0 * self.s0 * x * (1.0 - x) * t * t;
        let c_ = 2.0 * self.kappa * t * t;
        // theta = th_x xi + th_u u.
        let (th_x, th_u) = (-4.0 * eps0 / dd, 2.0 / (dd * mass));
        // XJ and XQ as linear forms in (xi, u).
        let xj = [
            -g_x + mass * c * phi / t + eps0 / (t * t) * th_x,
            eps0 / (t * t) * th_u,
        ];
        let xq = [-th_x / (t * t), -th_u / (t * t)];
        let mut out = [[0.0; 2]; 2];
        for col in 0..2 {
            let jx = lam * (a_ * xj[col] + b_ * xq[col]); // m dxi/dt
            out[0][col] = jx / mass;
            out[1][col] = lam * (b_ * xj[col] + c_ * xq[col]) + eps0 * jx;
        }
        out
    }
    /// Eigenvalues of the symbol, `(larger, smaller)`: for decaying modes the slow one first.
    pub(crate) fn rates(&self, m: [i64; 3]) -> (f64, f64) {
        let mm = self.matrix(m);
        let tr = mm[0][0] + mm[1][1];
        let det = mm[0][0] * mm[1][1] - mm[0][1] * mm[1][0];
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        (tr / 2.0 + disc, tr / 2.0 - disc)
    }
    /// The eigenvector `(xi, u)` of eigenvalue `sigma`.
    pub(crate) fn eigenvector(&self, m: [i64; 3], sigma: f64) -> [f64; 2] {
        let mm = self.matrix(m);
        // (M - sigma) v = 0: take the row with the larger entries.
        let v = if mm[0][1].abs() > 1e-300 {
            [mm[0][1], sigma - mm[0][0]]
        } else if mm[1][0].abs() > 1e-300 {
            [sigma - mm[1][1], mm[1][0]]
        } else if (mm[0][0] - sigma).abs() < (mm[1][1] - sigma).abs() {
            [1.0, 0.0]
        } else {
            [0.0, 1.0]
        };
        let s = v[0].abs().max(v[1].abs() / self.n_mol());
        [v[0] / s, v[1] / s]
    }
    /// `U(x, T) = N0 ((D/2) T - n0 a g(x))`.
    pub(crate) fn energy(&self, x: f64, t: f64) -> f64 {
        let g = 2.0 * self.alpha * x * x - 2.0 * (self.alpha + self.delta) * x + 1.0 + self.delta;
        self.n_mol() * (0.5 * self.dim as f64 * t - self.n0 * self.a() * g)
    }
    pub(crate) fn overrides(&self) -> Vec<String> {
        vec![
            format!("lattice.dim={}", self.dim),
            format!("lattice.particles_per_side={}", self.n),
            format!("lattice.box={}", self.side),
            format!("lattice.overlap={}", self.overlap),
            format!("fluid.density={}", self.n0),
            format!("fluid.alpha={}", self.alpha),
            format!("fluid.delta={}", self.delta),
            format!("transport.diffusion={}", self.d0),
            format!("transport.soret={}", self.s0),
            format!("transport.conductivity={}", self.kappa),
            format!("surface_tension={}", self.q),
            format!("initial.mass_fraction={}", self.x0),
            format!("initial.temperature={}", self.t0),
        ]
    }
    pub(crate) fn scene(&self) -> ValidScene {
        let base = r#"{ "name": "linear", "run": { "t_end": 1000, "snapshots": 0 } }"#;
        scene::parse(base, &self.overrides())
            .expect("scene parses")
            .validate()
            .expect("scene is valid")
    }
    /// `cos(k . r_i)` over the particles, index `i = i_x + n i_y (+ n^2 i_z)`.
    pub(crate) fn mode(&self, m: [i64; 3]) -> Vec<f64> {
        let n = self.n;
        (0..self.particles())
            .map(|i| {
                let c = [i % n, (i / n) % n, i / (n * n)];
                let arg: f64 = (0..self.dim).map(|k| (m[k] * c[k] as i64) as f64).sum();
                (2.0 * PI * arg / n as f64).cos()
            })
            .collect()
    }
    /// The uniform state plus `amp * v * cos(k . r_i)`, interleaved `[x_0, U_0, ...]`.
    pub(crate) fn seeded(&self, m: [i64; 3], v: [f64; 2], amp: f64) -> Vec<f64> {
        let u0 = self.energy(self.x0, self.t0);
        self.mode(m)
            .iter()
            .flat_map(|&c| [self.x0 + amp * v[0] * c, u0 + amp * v[1] * c])
            .collect()
    }
    /// The state's `(xi, u)` amplitudes on mode `m`.
    pub(crate) fn project(&self, m: [i64; 3], y: &[f64]) -> [f64; 2] {
        let cos = self.mode(m);
        let norm: f64 = cos.iter().map(|c| c * c).sum();
        let u0 = self.energy(self.x0, self.t0);
        let mut p = [0.0; 2];
        for (i, c) in cos.iter().enumerate() {
            p[0] += (y[2 * i] - self.x0) * c / norm;
            p[1] += (y[2 * i + 1] - u0) * c / norm;
        }
        p
    }
}

/// E1-like: 16x16, L = 90 (N0 = 9.49), argon-like transport, above T_c.
pub(crate) fn base() -> Theory {
    Theory {
        dim: 2,
        n: 16,
        side: 90.0,
        overlap: 2.5,
        n0: 0.3,
        alpha: 1.0,
        delta: 0.0,
        d0: 0.01,
        s0: 0.0,
        kappa: 0.45,
        q: 0.0,
        x0: 0.5,
        t0: 1.1,
    }
}

/// The cases: above T_c, inside the spinodal, with surface tension, Soret on, an
/// asymmetric fluid off x = 1/2, and 3D.
fn cases() -> Vec<(&'static str, Theory)> {
    let b = base();
    vec![
        ("above T_c", b),
        ("inside the spinodal", Theory { t0: 0.6, ..b }),
        (
            "surface tension",
            Theory {
                t0: 0.6,
                q: 1.0,
                ..b
            },
        ),
        (
            "soret",
            Theory {
                s0: 0.05,
                x0: 0.4,
                t0: 1.2,
                ..b
            },
        ),
        (
            "asymmetric fluid",
            Theory {
                alpha: 1.3,
                delta: 0.2,
                x0: 0.3,
                t0: 1.0,
                ..b
            },
        ),
        (
            "asymmetric, soret, q",
            Theory {
                alpha: 0.8,
                delta: -0.3,
                x0: 0.6,
                t0: 0.9,
                s0: 0.03,
                q: 0.5,
                ..b
            },
        ),
        (
            "3D, q",
            Theory {
                dim: 3,
                n: 8,
                side: 8.0 * 90.0 / 16.0,
                q: 0.5,
                t0: 0.7,
                ..b
            },
        ),
    ]
}

fn rhs(model: &Model, y: &[f64]) -> Vec<f64> {
    let mut dy = vec![0.0; model.len()];
    let mut s = model.scratch();
    model.rhs(y, &mut dy, &mut s).expect("physical state");
    dy
}

/// The right-hand side at a state seeded with one mode is the symbol times the mode, for
/// each unit vector of `(xi, u)` and several wavevectors, in every case.
#[test]
fn the_rhs_on_one_mode_is_the_symbol_of_linear_theory() {
    for (name, th) in cases() {
        let model = th.scene().model();
        let wavevectors: &[[i64; 3]] = &[[1, 0, 0], [1, 2, 0], [3, 3, 0], [0, 2, 1]];
        for &m in wavevectors {
            if th.dim == 2 && m[2] != 0 {
                continue;
            }
            let mm = th.matrix(m);
            for (col, v) in [[1.0, 0.0], [0.0, th.n_mol()]].into_iter().enumerate() {
                let amp = 1e-6;
                let dy = rhs(&model, &th.seeded(m, v, amp));
                let got = th.project(m, &dy);
                let want = [mm[0][col] * v[col] * amp, mm[1][col] * v[col] * amp];
                // The two rows have their own scales: x rates, and U rates ~ N0 times those.
                let scale = [
                    mm[0][0].abs() + mm[0][1].abs() * th.n_mol(),
                    mm[1][0].abs() + mm[1][1].abs() * th.n_mol(),
                ];
                for r in 0..2 {
                    let err = (got[r] - want[r]).abs() / (scale[r] * amp);
                    assert!(
                        err < 1e-4,
                        "{name}, k = {m:?}, column {col}, row {r}: rhs {:e} against theory {:e} (rel {err:e})",
                        got[r],
                        want[r]
                    );
                }
            }
        }
    }
}

/// A real run: seed the eigenvector of each eigenvalue and integrate with RK4 for about
/// one e-folding time of the slow mode; the mode's amplitude follows `exp(sigma t)`.
#[test]
fn a_seeded_mode_grows_or_decays_at_its_rate() {
    for (name, th) in cases() {
        let sc = th.scene();
        let model = sc.model();
        let m = [1, 0, 0];
        let (s_slow, s_fast) = th.rates(m);
        for sigma in [s_slow, s_fast] {
            let v = th.eigenvector(m, sigma);
            let amp = 1e-5;
            let mut y = th.seeded(m, v, amp);
            let t_end = (1.0 / sigma.abs()).min(3000.0);
            let dt = (t_end / 200.0).min(2.0);
            Rk4::new(&model, dt)
                .advance(&model, &mut y, 0.0, t_end)
                .expect("physical run");
            let p = th.project(m, &y);
            let k = if v[0].abs() >= v[1].abs() / th.n_mol() {
                0
            } else {
                1
            };
            let measured = (p[k] / (amp * v[k])).ln() / t_end;
            let err = (measured - sigma).abs() / sigma.abs();
            eprintln!("{name}: sigma {sigma:e}, measured {measured:e}, rel {err:e}");
            assert!(
                err < 2e-3,
                "{name}: rate {measured:e} measured, {sigma:e} from linear theory (rel {err:e})"
            );
        }
    }
}

/// Inside the spinodal with surface tension the growth rate has a maximum at a finite
/// wavevector; the lattice modes grow in the order theory gives, the fastest included.
#[test]
fn surface_tension_selects_the_fastest_growing_wavevector() {
    let th = Theory {
        n: 32,
        side: 180.0,
        t0: 0.6,
        q: 1.0,
        ..base()
    };
    let model = th.scene().model();
    let rates: Vec<(i64, f64)> = (1..=8).map(|k| (k, th.rates([k, 0, 0]).0)).collect();
    let &(k_star, s_star) = rates
        .iter()
        .max_by(|a, b| a.1.partial_cmp(&b.1).unwrap())
        .unwrap();
    assert!(
        k_star > 1 && k_star < 8 && s_star > 0.0,
        "theory: fastest growth at an interior k ({rates:?})"
    );
    let measured: Vec<f64> = rates
        .iter()
        .map(|&(k, sigma)| {
            let v = th.eigenvector([k, 0, 0], sigma);
            let y0 = th.seeded([k, 0, 0], v, 1e-6);
            let dy = rhs(&model, &y0);
            th.project([k, 0, 0], &dy)[0] / (1e-6 * v[0])
        })
        .collect();
    for (&(k, sigma), got) in rates.iter().zip(&measured) {
        assert!(
            (got - sigma).abs() < 1e-4 * s_star,
            "k = {k}: measured rate {got:e}, theory {sigma:e}"
        );
    }
    let fastest = measured
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.partial_cmp(b.1).unwrap())
        .unwrap()
        .0 as i64
        + 1;
    assert_eq!(fastest, k_star, "the fastest-growing lattice mode");
    // Without surface tension the rate grows monotonically towards the lattice scale.
    let plain = Theory { q: 0.0, ..th };
    let r0: Vec<f64> = (1..=8).map(|k| plain.rates([k, 0, 0]).0).collect();
    assert!(r0.windows(2).all(|w| w[1] > w[0]), "q = 0: {r0:?}");
}

/// The long-wavelength rates are MODEL.md's continuum coefficients, `D_F k^2` with
/// `D_F = (D0 / n0)(T - 4 alpha a n0 x (1 - x))` and `chi k^2` with `chi = 2 kappa / (D n0)`,
/// about 1.4 % lower on the `s = 2.5` lattice in 2D (MODEL.md section 1). Measured on the
/// model's right-hand side at the smallest wavevector of a 128x128 lattice.
#[test]
fn long_wavelength_rates_are_the_continuum_coefficients() {
    for t0 in [1.5, 1.1, 0.9] {
        let th = Theory {
            n: 128,
            side: 720.0,
            t0,
            ..base()
        };
        let model = th.scene().model();
        let m = [1, 0, 0];
        let k = 2.0 * PI / th.side;
        // x = 1/2, alpha = 1, delta = 0: eps0 = 0, so mass and heat modes decouple.
        let y = th.seeded(m, [1.0, 0.0], 1e-6);
        let rate_x = -th.project(m, &rhs(&model, &y))[0] / 1e-6;
        let d_f = th.d0 / th.n0 * (t0 - 4.0 * th.alpha * th.a() * th.n0 * th.x0 * (1.0 - th.x0));
        let ratio = rate_x / (d_f * k * k);
        eprintln!("T = {t0}: mass-mode ratio {ratio}");
        assert!(
            (ratio - 0.986).abs() < 0.004,
            "T = {t0}: mass-mode rate / (D_F k^2) = {ratio} (continuum 1, lattice about 0.986)"
        );
        let u_amp = 1e-6 * th.n_mol();
        let y = th.seeded(m, [0.0, 1.0], u_amp);
        let rate_u = -th.project(m, &rhs(&model, &y))[1] / u_amp;
        let chi = 2.0 * th.kappa / (th.dim as f64 * th.n0);
        let ratio = rate_u / (chi * k * k);
        eprintln!("T = {t0}: heat-mode ratio {ratio}");
        assert!(
            (ratio - 0.986).abs() < 0.004,
            "T = {t0}: heat-mode rate / (chi k^2) = {ratio} (continuum 1, lattice about 0.986)"
        );
    }
}

/// The FFT preconditioner at a uniform state is `(I - gamma M(k))^-1` mode by mode, with
/// `M(k)` the symbol above (computed here from MODEL.md, not from the Jacobian code), also
/// where the x-U coupling blocks do not vanish: off `x = 1/2`, with `alpha != 1`,
/// `delta != 0`, Soret on, with surface tension, and in 3D.
#[test]
fn the_fft_preconditioner_inverts_the_symbol_of_linear_theory() {
    use demix::newton::circulant::FftPreconditioner;
    for (name, th) in cases() {
        let model = th.scene().model();
        let y0 = th.seeded([1, 0, 0], [0.0, 0.0], 0.0);
        for gamma in [10.0, 1e3] {
            let mut p = FftPreconditioner::new(&model);
            p.set_up(&model, &y0, gamma).expect("uniform state");
            for m in [[1, 0, 0], [2, 1, 0], [1, 1, 1]] {
                if th.dim == 2 && m[2] != 0 {
                    continue;
                }
                let mm = th.matrix(m);
                // (I - gamma M)^-1 by the adjugate.
                let a = [
                    [1.0 - gamma * mm[0][0], -gamma * mm[0][1]],
                    [-gamma * mm[1][0], 1.0 - gamma * mm[1][1]],
                ];
                let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
                let inv = [
                    [a[1][1] / det, -a[0][1] / det],
                    [-a[1][0] / det, a[0][0] / det],
                ];
                for v in [[1.0, 0.0], [0.0, th.n_mol()], [0.3, -0.7 * th.n_mol()]] {
                    let cos = th.mode(m);
                    let r: Vec<f64> = cos.iter().flat_map(|&c| [v[0] * c, v[1] * c]).collect();
                    let mut z = vec![0.0; model.len()];
                    p.solve(&r, &mut z);
                    let norm: f64 = cos.iter().map(|c| c * c).sum();
                    let got = [0, 1].map(|k| {
                        cos.iter()
                            .enumerate()
                            .map(|(i, c)| z[2 * i + k] * c)
                            .sum::<f64>()
                            / norm
                    });
                    let want = [
                        inv[0][0] * v[0] + inv[0][1] * v[1],
                        inv[1][0] * v[0] + inv[1][1] * v[1],
                    ];
                    let scale = [
                        want[0].abs().max(v[0].abs()).max(v[1].abs() / th.n_mol()),
                        want[1].abs().max(v[1].abs()).max(v[0].abs() * th.n_mol()),
                    ];
                    for k in 0..2 {
                        let err = (got[k] - want[k]).abs() / scale[k];
                        assert!(
                            err < 1e-9,
                            "{name}, gamma {gamma}, k = {m:?}, v = {v:?}, row {k}: P^-1 gives {:e}, \
                             (I - gamma M)^-1 {:e} (rel {err:e})",
                            got[k],
                            want[k]
                        );
                    }
                }
            }
        }
    }
}
