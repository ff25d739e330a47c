//! Thermal fluctuations, MODEL.md section 9 (only when `fluctuations.k_B > 0`): each
//! pair's noise and its Ito drift.
//!
//! In the extensive variables `z_i = (N_i, U_i)`, `N_i = m x_i`, the equations are
//!
//! ```text
//! dz = [ M dS/dz + k_B div M ] dt + sum_p G_p sqrt(2 k_B K_ij) l_p dW_p
//! M  = sum_p K_ij G_p L_p G_p^T,   L_p = [[A, B], [B, C]],   l_p l_p^T = L_p
//! G_p = [[1, 0], [g_i, 1], [-1, 0], [-g_j, -1]]   (rows N_i, U_i, N_j, U_j)
//! g_i = (sig - dmh) / 2,   g_j = (sig + dmh) / 2
//! ```
//!
//! `M dS/dz` is the deterministic right-hand side ([`crate::physics::model`]). This module
//! adds, over a (sub)step of length `h`, each pair's `k_B div M h` and its noise
//! `G_p sqrt(2 k_B K_ij) l_p dW_p` ([`pair_increment`]), with `l11 = sqrt(A)`,
//! `l21 = B / sqrt(A)`, `l22 = sqrt(C - B^2 / A)`, and `dW_p` the pair's two Wiener
//! increments over the step, drawn once per unordered pair
//! ([`crate::physics::random`]): the same draw enters both ends through `G_p`, so the
//! A-mass is conserved exactly, and `sum U` too when `q = 0` (then `g_i = g_j`).
//!
//! # The Ito drift, analytic
//!
//! `(div M)_a = sum_b dM_ab / dz_b` runs over the pair's own four variables (`M_p` has no
//! other entries), with `d/dN = (1/m) d/dx` at fixed `U`. `A`, `B`, `C` depend on the `x`
//! and `T` of both particles (the points' derivatives, [`PointDerivs`], chained through
//! `T(x, U)`), `g` on `x` only: `sig` through `eps` (linear in `x`), `dmh` through
//! `mu_hat`, for which `d dmh / dx_i = -d dmh / dx_j = mu' = coef (sum_k F_ik + F_ij)` on
//! the lattice. Writing `A_Ni = dA/dN_i`, `A_Ui = dA/dU_i` and so on, the rows of
//! particle `i` are
//!
//! ```text
//! R_N = (A_Ni + g_i A_Ui + B_Ui) - (A_Nj + g_j A_Uj + B_Uj)
//! R_U = (g_i A_Ni + B_Ni + g_i^2 A_Ui + 2 g_i B_Ui + C_Ui)
//!     - (g_i A_Nj + B_Nj + g_i g_j A_Uj + (g_i + g_j) B_Uj + C_Uj) - A mu' / m
//! ```
//!
//! times `K_ij`; particle `j`'s rows are the same with `i` and `j` exchanged, which is how
//! the pair loop meets them. `R_N` is written as a difference of one end's terms and the
//! other's, so that the two ends' mass terms cancel to the bit; so is `R_U` when `q = 0`
//! (`g_i = g_j`, `mu' = 0`), and then the energy terms cancel to the bit too. The drift is
//! analytic rather than a random finite difference (Delong et al. 2014): exact, and one
//! pass over the pairs with no second evaluation of `M`; `tests/it/fluctuations.rs`
//! checks it against central differences of `M` built pair by pair.

use crate::physics::model::{by_terms, Model, Scratch};
use crate::physics::pair::{Point, PointDerivs};
use crate::physics::random::{key_of, normal_pair, Counters, Site};
use crate::physics::reduce::CHUNK;
use rayon::prelude::*;

/// The fluctuations of a run: `k_B` (MODEL.md section 9; 1 is the physical value) and the
/// seed of its noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thermal {
    /// `k_B` in the model's units: 1 for particles of `N0` molecules, smaller for particles
    /// of `N0 / k_B` molecules with the same transport.
    pub k_b: f64,
    /// The noise's seed (the key of every pair's stream).
    pub seed: u64,
}

/// Which parts of the fluctuations a pass adds: a run adds both ([`Parts::BOTH`]); a test
/// takes either alone (the drift against finite differences of `M`, the noise's
/// covariance against `2 k_B M h`, a run without the drift to show that it matters).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Parts {
    /// The Ito drift `k_B div M`.
    pub drift: bool,
    /// The noise.
    pub noise: bool,
}

impl Parts {
    /// The drift and the noise: the fluctuations of MODEL.md section 9.
    pub const BOTH: Parts = Parts {
        drift: true,
        noise: true,
    };
}

/// Scratch memory of the fluctuations' pass: the transport derivatives of every point.
#[derive(Clone, Debug)]
pub struct NoiseScratch {
    derivs: Vec<TransportDerivs>,
}

/// Per offset `m`: `sqrt(K_m)`, and `mu' = coef (sum_k F_k + F_m)` (0 without surface
/// tension).
struct Offsets {
    sqrt_k: Vec<f64>,
    mu_prime: Vec<f64>,
}

impl Model {
    /// Fresh scratch for [`Model::fluctuation_increment`].
    pub fn noise_scratch(&self) -> NoiseScratch {
        NoiseScratch {
            derivs: vec![TransportDerivs::default(); self.extended_len()],
        }
    }

    /// The fluctuations' increment `(dx_i, dU_i)` of every row over node `node` of step
    /// `step` (of length `dt`: the node's interval is [`node_length`]): the Ito drift
    /// `k_B div M` times the node's length and the noise of its Wiener increments, summed
    /// over each particle's pairs in neighbour order, from the state `y` whose points `s`
    /// holds ([`Model::thermo_pass`], with `mu_hat` of every point read). In parallel over
    /// fixed chunks: the same bits for any thread count, and for any cut into slabs.
    #[allow(clippy::too_many_arguments)]
    pub fn fluctuation_increment(
        &self,
        th: &Thermal,
        parts: Parts,
        y: &[f64],
        s: &Scratch,
        ns: &mut NoiseScratch,
        step: u64,
        node: u32,
        dt: f64,
        inc: &mut [f64],
    ) {
        let (f, tr) = (self.fluid(), self.transport());
        let pts = &s.points;
        ns.derivs
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, out) in chunk.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    *out = TransportDerivs::of(&PointDerivs::new(f, tr, &pts[i], y[2 * i]));
                }
            });
        let g = self.graph();
        let coef = self.mu_hat_coefficient();
        let offsets = Offsets {
            sqrt_k: g.k().iter().map(|k| k.sqrt()).collect(),
            mu_prime: g.f().iter().map(|fm| coef * (g.f_sum() + fm)).collect(),
        };
        let run: IncrementFn = by_terms!(self.terms(), increment_impl);
        let h = node_length(node, dt);
        let mut scale = StepScale::new(th.k_b, h, f.n_mol());
        if !parts.drift {
            scale.kb_h = 0.0;
        }
        let at = Node {
            noise: parts.noise,
            key: key_of(th.seed),
            step,
            node,
            dt,
        };
        run(self, &offsets, &scale, &at, pts, &ns.derivs, inc);
        inc[2 * self.particles()..]
            .iter_mut()
            .for_each(|v| *v = 0.0);
    }
}

/// One particle's conormal reflection back into `0 < x < 1` (see
/// [`Model::reflection`]): its global index and the amount `c` along `M e_{N_i}`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reflection {
    /// The particle's global index.
    pub global: u32,
    /// The amount along the column `N_i` of `M`.
    pub amount: f64,
}

impl Model {
    /// The reflection of this model's own particle `i` of the trial state `trial` when its
    /// `x` lies outside `(0, 1)` (`None` inside): `N_i` mirrored in the boundary it crossed
    /// (`-N_i`, or `2 m - N_i`) by a move along the column `N_i` of `M` at the step's
    /// start (its points `pts`): `v = M e_{N_i} = sum_j K_ij (A, A g_i + B, -A, -(A g_j + B))`
    /// on `(N_i, U_i, N_j, U_j)`.
    ///
    /// Why that direction: `x = 0` and `x = 1` are regular boundaries of the fluctuating
    /// equations (the noise on `N_i` keeps the neighbours' share `D_j T_j` of `A` as
    /// `x_i -> 0`, while the entropy's push, `-mu_i / T_i`, grows only as `ln(1/x_i)`), and
    /// `exp(S / k_B)`, finite at the boundary, is stationary with the zero-flux condition,
    /// whose reflection is along `M n` (the conormal). `v` moves no A-mass, and no energy
    /// when `q = 0` (`M dE/dz = 0`).
    pub fn reflection(&self, pts: &[Point], trial: &[f64], i: usize) -> Option<Reflection> {
        let x = trial[2 * i];
        if x > 0.0 && x < 1.0 {
            return None;
        }
        let m = self.fluid().n_mol();
        let n = m * x;
        let target = if x <= 0.0 { -n } else { 2.0 * m - n };
        let g = self.graph();
        let v_n: f64 = (g.neighbours(i).iter().zip(g.k()))
            .map(|(&j, &k)| k * (pts[i].a + pts[j as usize].a))
            .sum();
        Some(Reflection {
            global: self.global_of(i),
            amount: (target - n) / v_n,
        })
    }

    /// Applies `r` to this model's own particles of `trial`: the reflected particle's
    /// `(N_i, U_i)` if it is its own, and its own neighbours' `(N_j, U_j)`, each pair's
    /// part of `v` from the points `pts` of the step's start (a slab's model: the
    /// reflected particle may be a ghost, its neighbours on either side of the cut).
    pub fn apply_reflection(&self, pts: &[Point], trial: &mut [f64], r: &Reflection) {
        let (g, lat, geo) = (self.graph(), self.lattice(), self.geometry());
        let inv_m = 1.0 / self.fluid().n_mol();
        let offsets = g.weights().offsets();
        let gi = r.global as usize;
        for (mi, o) in offsets.iter().enumerate() {
            let Some(j) = geo.local(lat.neighbour(gi, o)) else {
                continue;
            };
            // The point of i as j's neighbour at the opposite offset.
            let back = offsets
                .iter()
                .position(|b| b == &(-o))
                .expect("a symmetric stencil");
            let ie = g.neighbours(j)[back] as usize;
            let (pi, pj) = (&pts[ie], &pts[j]);
            let k = g.k()[mi];
            let a = pi.a + pj.a;
            let b = pi.b + pj.b;
            let sig = pi.eps + pj.eps;
            let dmh = pi.mu_hat - pj.mu_hat;
            let gj = 0.5 * (sig + dmh);
            trial[2 * j] -= r.amount * k * a * inv_m;
            trial[2 * j + 1] -= r.amount * k * (a * gj + b);
        }
        if let Some(i) = geo.local(gi) {
            let (mut v_n, mut v_u) = (0.0, 0.0);
            for (&j, &k) in g.neighbours(i).iter().zip(g.k()) {
                let (pi, pj) = (&pts[i], &pts[j as usize]);
                let a = pi.a + pj.a;
                let gi = 0.5 * (pi.eps + pj.eps - (pi.mu_hat - pj.mu_hat));
                v_n += k * a;
                v_u += k * (a * gi + pi.b + pj.b);
            }
            trial[2 * i] += r.amount * v_n * inv_m;
            trial[2 * i + 1] += r.amount * v_u;
        }
    }
}

/// Where in the noise a pass is: the key, the step, the node of its subdivision and the
/// step's length.
struct Node {
    noise: bool,
    key: [u32; 2],
    step: u64,
    node: u32,
    dt: f64,
}

type IncrementFn =
    fn(&Model, &Offsets, &StepScale, &Node, &[Point], &[TransportDerivs], &mut [f64]);

fn increment_impl<const ST: bool, const SR: bool>(
    m: &Model,
    o: &Offsets,
    scale: &StepScale,
    at: &Node,
    pts: &[Point],
    derivs: &[TransportDerivs],
    inc: &mut [f64],
) {
    let g = m.graph();
    let n2 = 2 * g.len();
    let sqrt_dt = at.dt.sqrt();
    let per = g.per();
    // The pair's lower and higher global index, and the sign of its increment at `i`.
    let ends = |i: usize, j: usize| {
        let (gi, gj) = (m.global_of(i), m.global_of(j));
        if gi < gj {
            (gi, gj, 1.0)
        } else {
            (gj, gi, -1.0)
        }
    };
    let site = |lo, hi| Site {
        lo,
        hi,
        step: at.step,
        node: 0,
    };
    let simd = at.noise && at.node <= 1;
    inc[..n2]
        .par_chunks_mut(2 * CHUNK)
        .enumerate()
        .for_each_init(Counters::new, |counters, (c, out)| {
            let first = c * CHUNK;
            // Every pair's counter of the chunk, then all their Philox rounds in SIMD.
            if simd {
                counters.clear();
                for i in first..first + out.len() / 2 {
                    for &j in g.neighbours(i) {
                        let (lo, hi, _) = ends(i, j as usize);
                        counters.push(&site(lo, hi));
                    }
                }
                counters.philox(at.key);
            }
            for (k, o2) in out.chunks_exact_mut(2).enumerate() {
                let i = first + k;
                let mut sum = [0.0; 2];
                for (mi, &j) in g.neighbours(i).iter().enumerate() {
                    let j = j as usize;
                    let (lo, hi, sign) = ends(i, j);
                    let w = if !at.noise {
                        [0.0; 2]
                    } else if simd {
                        let z = counters.normals(k * per + mi, at.key, &site(lo, hi));
                        [sqrt_dt * z[0], sqrt_dt * z[1]]
                    } else {
                        wiener_increment(at.key, lo, hi, at.step, at.node, at.dt)
                    };
                    let d = pair_increment::<ST, SR>(
                        &pts[i],
                        &pts[j],
                        &derivs[i],
                        &derivs[j],
                        g.k()[mi],
                        o.sqrt_k[mi],
                        o.mu_prime[mi],
                        [sign * w[0], sign * w[1]],
                        scale,
                    );
                    sum[0] += d[0];
                    sum[1] += d[1];
                }
                o2[0] = sum[0] * scale.inv_m;
                o2[1] = sum[1];
            }
        });
}

/// What the fluctuations need of a particle beyond its [`Point`]: the derivatives of its
/// transport quantities `a = D T`, `b = S T^2`, `c = kappa T^2` with respect to `x` and `U`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TransportDerivs {
    /// `[da/dx, da/dU, db/dx, db/dU, dc/dx, dc/dU]`.
    pub d: [f64; 6],
}

impl TransportDerivs {
    /// The transport rows (`a`, `b`, `c`) of a point's derivatives.
    #[inline(always)]
    pub fn of(p: &PointDerivs) -> Self {
        TransportDerivs {
            d: [
                p.d[3][0], p.d[3][1], p.d[4][0], p.d[4][1], p.d[5][0], p.d[5][1],
            ],
        }
    }
}

/// The constants of one (sub)step's pair increments.
#[derive(Clone, Copy, Debug)]
pub struct StepScale {
    /// `k_B h`: the drift's factor (times `K_ij`).
    pub kb_h: f64,
    /// `sqrt(2 k_B)`: the noise's factor (times `sqrt(K_ij)` and the increment `dW`).
    pub noise: f64,
    /// `1 / m`.
    pub inv_m: f64,
}

impl StepScale {
    /// The scale of a step of length `h` at `k_B`, for particles of mass `m`.
    pub fn new(k_b: f64, h: f64, m: f64) -> Self {
        StepScale {
            kb_h: k_b * h,
            noise: (2.0 * k_b).sqrt(),
            inv_m: 1.0 / m,
        }
    }
}

/// One ordered pair's `(dN_i, dU_i)` over a step: the Ito drift `k_B (div M)` times the
/// step and the noise, for the pair `(i, j)` of weight `k = K_ij` (`sqrt_k` its root),
/// `mu'` (surface tension, `ST`: `coef (sum_k F_ik + F_ij)`), and the Wiener increments
/// `dw` of the pair as seen from `i` (the negative of what `j` sees).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn pair_increment<const ST: bool, const SR: bool>(
    pi: &Point,
    pj: &Point,
    di: &TransportDerivs,
    dj: &TransportDerivs,
    k: f64,
    sqrt_k: f64,
    mu_prime: f64,
    dw: [f64; 2],
    s: &StepScale,
) -> [f64; 2] {
    let sig = pi.eps + pj.eps;
    let (gi, gj) = if ST {
        let dmh = pi.mu_hat - pj.mu_hat;
        (0.5 * (sig - dmh), 0.5 * (sig + dmh))
    } else {
        (0.5 * sig, 0.5 * sig)
    };
    let a = pi.a + pj.a;
    let c = pi.c + pj.c;
    // The noise: G_p sqrt(2 k_B K) l_p dW.
    let l11 = a.sqrt();
    let amp = s.noise * sqrt_k;
    let (wj, wq) = if SR {
        let b = pi.b + pj.b;
        let l21 = if l11 > 0.0 { b / l11 } else { 0.0 };
        let l22 = if a > 0.0 {
            (c - b * b / a).max(0.0).sqrt()
        } else {
            c.sqrt()
        };
        (amp * l11 * dw[0], amp * (l21 * dw[0] + l22 * dw[1]))
    } else {
        (amp * l11 * dw[0], amp * c.sqrt() * dw[1])
    };
    // The drift: k_B K (R_N, R_U) h.
    let [r_n, r_u] = ito_rows::<ST, SR>(di, dj, (gi, gj), a, mu_prime, s.inv_m);
    let kd = s.kb_h * k;
    [kd * r_n + wj, kd * r_u + gi * wj + wq]
}

/// The rows `(R_N, R_U)` of the Ito drift `k_B K (R_N, R_U)` of the ordered pair `(i, j)`
/// (the module's formula): from the ends' transport derivatives `di`, `dj`, the energy
/// factors `(g_i, g_j)`, `A = a_i + a_j`, `mu'` (surface tension) and `1 / m`.
#[inline(always)]
pub fn ito_rows<const ST: bool, const SR: bool>(
    di: &TransportDerivs,
    dj: &TransportDerivs,
    (gi, gj): (f64, f64),
    a: f64,
    mu_prime: f64,
    im: f64,
) -> [f64; 2] {
    let [ax_i, au_i, bx_i, bu_i, _, cu_i] = di.d;
    let [ax_j, au_j, bx_j, bu_j, _, cu_j] = dj.d;
    let (an_i, an_j) = (ax_i * im, ax_j * im);
    let (bn_i, bn_j) = if SR {
        (bx_i * im, bx_j * im)
    } else {
        (0.0, 0.0)
    };
    let (bu_i, bu_j) = if SR { (bu_i, bu_j) } else { (0.0, 0.0) };
    let r_n = (an_i + gi * au_i + bu_i) - (an_j + gj * au_j + bu_j);
    let r_u = if ST {
        (gi * an_i + bn_i + gi * gi * au_i + 2.0 * gi * bu_i + cu_i)
            - (gi * an_j + bn_j + gi * gj * au_j + (gi + gj) * bu_j + cu_j)
            - a * mu_prime * im
    } else {
        let g = gi;
        (g * an_i + bn_i + g * g * au_i + 2.0 * g * bu_i + cu_i)
            - (g * an_j + bn_j + g * g * au_j + 2.0 * g * bu_j + cu_j)
    };
    [r_n, r_u]
}

/// The pair's Wiener increments over node `node` of step `step`'s subdivision tree, as
/// seen from its lower-index end, for a step of length `dt`: node 1 is the whole step,
/// `sqrt(dt) xi` with `xi` the draw at node 0; the children `2v` and `2v + 1` of node `v`
/// (of length `h`) split its increment `w` as `w / 2 + sqrt(h) eta_v / 2` and
/// `w / 2 - sqrt(h) eta_v / 2`, `eta_v` the draw at node `v` (the Brownian bridge: the
/// halves are independent, each of variance `h / 2`, and sum to `w`).
#[inline(always)]
pub fn wiener_increment(
    key: [u32; 2],
    lo: u32,
    hi: u32,
    step: u64,
    node: u32,
    dt: f64,
) -> [f64; 2] {
    let site = |node| Site { lo, hi, step, node };
    let xi = normal_pair(key, site(0));
    let mut w = [dt.sqrt() * xi[0], dt.sqrt() * xi[1]];
    if node <= 1 {
        return w;
    }
    let depth = 31 - node.leading_zeros();
    let mut h = dt;
    for level in (0..depth).rev() {
        let parent = node >> (level + 1);
        let right = (node >> level) & 1 == 1;
        let eta = normal_pair(key, site(parent));
        let half = 0.5 * h.sqrt();
        for (wk, ek) in w.iter_mut().zip(eta) {
            *wk = 0.5 * *wk + if right { -half * ek } else { half * ek };
        }
        h *= 0.5;
    }
    w
}

/// The length of node `node`'s interval in a step of length `dt`.
pub fn node_length(node: u32, dt: f64) -> f64 {
    let depth = 31 - node.max(1).leading_zeros();
    dt * 0.5f64.powi(depth as i32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::random::key_of;

    /// The bridge's nodes: children sum to their parent, and each node's increment has the
    /// variance of its length (over many pairs).
    #[test]
    fn bridge_halves_sum_to_the_whole_and_have_their_length_as_variance() {
        let key = key_of(99);
        let dt = 0.37;
        let mut var = [0.0; 8];
        let pairs = 40_000u32;
        for p in 0..pairs {
            let w = |node| wiener_increment(key, p, p + 1, 12, node, dt);
            for v in 1..8u32 {
                if v < 4 {
                    let (a, b, c) = (w(v), w(2 * v), w(2 * v + 1));
                    for k in 0..2 {
                        assert!((b[k] + c[k] - a[k]).abs() < 1e-14, "node {v}");
                    }
                }
                var[v as usize] += w(v)[0] * w(v)[0] + w(v)[1] * w(v)[1];
            }
        }
        for v in 1..8u32 {
            let got = var[v as usize] / (2.0 * pairs as f64);
            let want = node_length(v, dt);
            // 80 000 squares: a relative standard error of 0.5 %.
            assert!(
                (got / want - 1.0).abs() < 0.025,
                "node {v}: {got} vs {want}"
            );
        }
        // Sibling halves are uncorrelated.
        let cov: f64 = (0..pairs)
            .map(|p| {
                wiener_increment(key, p, p + 1, 12, 2, dt)[0]
                    * wiener_increment(key, p, p + 1, 12, 3, dt)[0]
            })
            .sum::<f64>()
            / pairs as f64;
        assert!(
            cov.abs() < 5.0 * (dt / 2.0) / (pairs as f64).sqrt(),
            "{cov}"
        );
    }
}
