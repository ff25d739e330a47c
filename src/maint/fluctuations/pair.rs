//! Two particles joined by one pair (MODEL.md section 9's check): Euler-Maruyama on the
//! library's pair fluxes and pair increments, against quadrature of `exp(S / k_B)` at
//! fixed `x_1 + x_2` and `U_1 + U_2`.

use demix::integrate::stochastic::{isolated_pair_move, Outcome};
use demix::physics::fluctuations::{pair_increment, StepScale, TransportDerivs};
use demix::physics::pair::{pair_flux, Point, PointDerivs};
use demix::physics::random::{key_of, normal_pair, Site};
use demix::physics::thermo::Fluid;
use demix::physics::Transport;
use rayon::prelude::*;

/// The pair: `N0 = 9.49`, `x = 1/2`, `T = 1.3`, `D0 = 2`, `kappa = 0.45`, `K = 1`.
pub struct Pair {
    fluid: Fluid,
    transport: Transport,
    k_b: f64,
    x: f64,
    u: f64,
}

/// A variance and its standard error.
pub type Estimate = (f64, f64);

impl Pair {
    /// The pair at `k_B` with the Soret constant `soret`.
    pub fn new(soret: f64, k_b: f64) -> Self {
        let fluid = Fluid::new(2, 0.3, 1.0, 0.0, 9.49, 0.06);
        Pair {
            u: fluid.energy(0.5, 1.3),
            fluid,
            transport: Transport {
                diffusion: 2.0,
                soret,
                conductivity: 0.45,
            },
            k_b,
            x: 0.5,
        }
    }

    /// `(Var x_1, Var T_1, <T_1>)` by the midpoint rule over +-9 standard deviations of
    /// the Gaussian estimate in `(x_1, U_1)`, refined twice.
    pub fn quadrature(&self) -> (f64, f64, f64) {
        let f = &self.fluid;
        let (x0, u0) = (self.x, self.u);
        let log_p = |x: f64, u: f64| -> Option<f64> {
            let (x2, u2) = (2.0 * x0 - x, 2.0 * u0 - u);
            let ok = |x: f64, u: f64| x > 0.0 && x < 1.0 && f.temperature(x, u) > 0.0;
            (ok(x, u) && ok(x2, u2)).then(|| (f.entropy(x, u) + f.entropy(x2, u2)) / self.k_b)
        };
        let base = log_p(x0, u0).expect("the mean state is physical");
        let (mut wx, mut wu) = (0.2, 0.3 * f.n_mol());
        let mut out = (0.0, 0.0, 0.0);
        for _ in 0..3 {
            let k = 600;
            let mut m = [0.0; 7];
            for a in 0..k {
                let x = x0 - wx + 2.0 * wx * (a as f64 + 0.5) / k as f64;
                for b in 0..k {
                    let u = u0 - wu + 2.0 * wu * (b as f64 + 0.5) / k as f64;
                    let Some(lp) = log_p(x, u) else { continue };
                    let w = (lp - base).exp();
                    let t = f.temperature(x, u);
                    for (s, v) in m.iter_mut().zip([1.0, x, x * x, t, t * t, u, u * u]) {
                        *s += w * v;
                    }
                }
            }
            let var = |i: usize| m[i + 1] / m[0] - (m[i] / m[0]).powi(2);
            out = (var(1), var(3), m[3] / m[0]);
            wx = (9.0 * out.0.sqrt()).min(0.49);
            wu = 9.0 * var(5).sqrt();
        }
        out
    }

    /// One Euler-Maruyama step of `h` at `s = (x1, U1, x2, U2)` with the increments `w`
    /// seen from particle 1 (the drift left out unless `drift`).
    fn step(&self, s: [f64; 4], h: f64, w: [f64; 2], drift: bool) -> Option<[f64; 4]> {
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
        let one = |pa: &Point, pb: &Point, da, db, w: [f64; 2]| {
            let pf = pair_flux::<false, true>(pa, pb, 1.0);
            let inc = pair_increment::<false, true>(pa, pb, da, db, 1.0, 1.0, 0.0, w, &scale);
            [h * pf.j + inc[0], h * (pf.q + pf.carried * pf.j) + inc[1]]
        };
        let a = one(&p1, &p2, &d1, &d2, w);
        let b = one(&p2, &p1, &d2, &d1, [-w[0], -w[1]]);
        Some([s[0] + a[0] / m, s[1] + a[1], s[2] + b[0] / m, s[3] + b[1]])
    }

    /// `(Var x_1, Var T_1)` of Euler-Maruyama at step `h`: `replicas` pairs sampled every
    /// 10 time units after 60, `samples` times each, with their standard errors.
    pub fn dynamics(&self, h: f64, drift: bool, replicas: u32, samples: u32) -> [Estimate; 2] {
        let key = key_of(2026);
        let burn = (60.0 / h).round() as u64;
        let every = (10.0 / h).round() as u64;
        let all: Vec<(f64, f64)> = (0..replicas)
            .into_par_iter()
            .flat_map_iter(|r| {
                let mut s = [self.x, self.u, self.x, self.u];
                let mut out = Vec::with_capacity(samples as usize);
                for step in 0..burn + every * u64::from(samples) {
                    let site = Site {
                        lo: r,
                        hi: r,
                        step,
                        node: 0,
                    };
                    let xi = normal_pair(key, site);
                    let w = [h.sqrt() * xi[0], h.sqrt() * xi[1]];
                    s = self.step(s, h, w, drift).expect("the pair stays physical");
                    if step >= burn && (step + 1 - burn).is_multiple_of(every) {
                        out.push((s[0], self.fluid.temperature(s[0], s[1])));
                    }
                }
                out
            })
            .collect();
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

/// What the pair moves' chains measured: `Var x_1`, `<T_1>` and `Var T_1` with their
/// standard errors, and the fraction of moves accepted.
pub struct Chains {
    /// `Var x_1`, `<T_1>`, `Var T_1` and their standard errors.
    pub moments: [Estimate; 3],
    /// Moves accepted over moves made.
    pub acceptance: f64,
}

impl Pair {
    /// MODEL.md section 10's moves of step `h` (the library's
    /// [`isolated_pair_move`], with the drift) on `replicas` independent chains, each from
    /// an equilibrium state (500 moves of step 2 from the mean state: 1000 time units),
    /// then `burn` moves and `samples` samples `every` moves apart. The errors are over
    /// the chains (independent), whatever the correlation within one.
    pub fn pair_moves(
        &self,
        h: f64,
        replicas: u32,
        (burn, every, samples): (u64, u64, u64),
    ) -> Chains {
        let (f, tr, k_b) = (&self.fluid, &self.transport, self.k_b);
        let per: Vec<([f64; 4], u64)> = (0..replicas)
            .into_par_iter()
            .map(|r| {
                let mut s = [self.x, self.u, self.x, self.u];
                for step in 0..500 {
                    isolated_pair_move(f, tr, k_b, 1.0, 2.0, (2027, r, step), true, &mut s);
                }
                let mut sums = [0.0; 4];
                let mut accepted = 0;
                for step in 0..burn + every * samples {
                    let key = (2028, r, step);
                    let (o, _) = isolated_pair_move(f, tr, k_b, 1.0, h, key, true, &mut s);
                    accepted += u64::from(o == Outcome::Accepted);
                    if step >= burn && (step + 1 - burn).is_multiple_of(every) {
                        let t = f.temperature(s[0], s[1]);
                        for (a, v) in sums.iter_mut().zip([s[0], s[0] * s[0], t, t * t]) {
                            *a += v;
                        }
                    }
                }
                (sums, accepted)
            })
            .collect();
        let n = samples as f64;
        let all = n * per.len() as f64;
        // About the means over every chain (a chain's own mean would bias its variance
        // low by its correlation time over its length).
        let mx = per.iter().map(|p| p.0[0]).sum::<f64>() / all;
        let mt = per.iter().map(|p| p.0[2]).sum::<f64>() / all;
        let each: Vec<[f64; 3]> = per
            .iter()
            .map(|(s, _)| {
                let vx = s[1] / n - 2.0 * mx * s[0] / n + mx * mx;
                let vt = s[3] / n - 2.0 * mt * s[2] / n + mt * mt;
                [vx, s[2] / n, vt]
            })
            .collect();
        let r = each.len() as f64;
        let moments = std::array::from_fn(|k| {
            let m = each.iter().map(|p| p[k]).sum::<f64>() / r;
            let v = each.iter().map(|p| (p[k] - m).powi(2)).sum::<f64>() / (r - 1.0);
            (m, (v / r).sqrt())
        });
        let moves = (burn + every * samples) as f64 * r;
        Chains {
            moments,
            acceptance: per.iter().map(|p| p.1).sum::<u64>() as f64 / moves,
        }
    }
}
