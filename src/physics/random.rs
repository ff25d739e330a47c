//! The thermal noise's random numbers: a counter-based stream, so that every number is a
//! function of where it is used and not of the order it is drawn in.
//!
//! Each unordered neighbour pair draws its two Gaussians of a step from the key `seed` and
//! the counter `(pair, step, node)` (MODEL.md section 9: `dW_p`, two per pair and step).
//! Nothing is carried from one draw to the next, so a run gives the same numbers on any
//! number of threads or MPI ranks (a pair on a slab edge draws them on both sides), and
//! after a checkpoint and resume.
//!
//! - The generator is Philox4x32-10 (Salmon, Moraes, Dror & Shaw, "Parallel random numbers:
//!   as easy as 1, 2, 3", SC 2011), the counter-based generator of Random123, cuRAND and
//!   NumPy: 128 random bits per counter, checked against the published known answers.
//! - Gaussians come from 64 bits each by the ziggurat method (Marsaglia & Tsang, J. Stat.
//!   Softw. 5, 8, 2000) with 256 layers, exact: a draw that the ziggurat rejects draws
//!   again from the next counters of its own stream.

use std::sync::OnceLock;

/// Philox4x32's round multipliers and key increments (the Weyl sequence).
const M0: u32 = 0xD251_1F53;
const M1: u32 = 0xCD9E_8D57;
const W0: u32 = 0x9E37_79B9;
const W1: u32 = 0xBB67_AE85;

/// Philox4x32-10: the 128 bits of `counter` under the 64-bit `key`.
#[inline(always)]
pub fn philox4x32(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = counter;
    let mut k = key;
    for r in 0..10 {
        if r > 0 {
            k = [k[0].wrapping_add(W0), k[1].wrapping_add(W1)];
        }
        let p0 = u64::from(M0) * u64::from(c[0]);
        let p1 = u64::from(M1) * u64::from(c[2]);
        c = [
            (p1 >> 32) as u32 ^ c[1] ^ k[0],
            p1 as u32,
            (p0 >> 32) as u32 ^ c[3] ^ k[1],
            p0 as u32,
        ];
    }
    c
}

/// Most levels of step subdivision a counter can name (the node field's 12 bits hold the
/// nodes of a binary tree of this depth below each step).
pub const MAX_DEPTH: u32 = 11;

/// Where a draw is used: the unordered pair (its two particles' global indices, lower
/// first), the step, and the node of the step's subdivision tree (0 for the step's own
/// increment, `v >= 1` for the Brownian bridge variable that splits node `v`'s interval).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Site {
    /// The lower global index of the pair.
    pub lo: u32,
    /// The higher global index of the pair.
    pub hi: u32,
    /// The step (below 2^48).
    pub step: u64,
    /// The node (below 2^12).
    pub node: u32,
}

impl Site {
    /// The counter of attempt `attempt` (below 16) at this site: `lo`, `hi`, the step's
    /// low 32 bits, then its next 16 bits, the node's 12 and the attempt's 4.
    #[inline(always)]
    fn counter(&self, attempt: u32) -> [u32; 4] {
        debug_assert!(self.step < 1 << 48 && self.node < 1 << 12 && attempt < 16);
        [
            self.lo,
            self.hi,
            self.step as u32,
            ((self.step >> 32) as u32) << 16 | self.node << 4 | attempt,
        ]
    }
}

/// A seed as Philox's key.
#[inline(always)]
pub fn key_of(seed: u64) -> [u32; 2] {
    [seed as u32, (seed >> 32) as u32]
}

/// The further 64-bit words of one site, after the two of its first counter: two per
/// further attempt (counters 1 to 15), for the ziggurat's rare second looks.
struct Words {
    key: [u32; 2],
    site: Site,
    attempt: u32,
    buf: [u64; 2],
    used: usize,
}

impl Words {
    fn after_first(key: [u32; 2], site: Site) -> Self {
        Words {
            key,
            site,
            attempt: 0,
            buf: [0; 2],
            used: 2,
        }
    }

    /// The next word, or `None` once the site's 16 counters are spent.
    fn next(&mut self) -> Option<u64> {
        if self.used == 2 {
            if self.attempt == 15 {
                return None;
            }
            self.attempt += 1;
            self.buf = words_of(philox4x32(self.site.counter(self.attempt), self.key));
            self.used = 0;
        }
        self.used += 1;
        Some(self.buf[self.used - 1])
    }
}

/// Philox's four 32-bit outputs as two 64-bit words.
#[inline(always)]
fn words_of(r: [u32; 4]) -> [u64; 2] {
    [
        u64::from(r[0]) | u64::from(r[1]) << 32,
        u64::from(r[2]) | u64::from(r[3]) << 32,
    ]
}

/// A uniform in `(0, 1]` from the top 53 bits of `w`.
#[inline(always)]
fn open_unit(w: u64) -> f64 {
    // Through i64: x86 converts signed integers in one instruction, unsigned in several.
    ((w >> 11) + 1) as i64 as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Layers of the ziggurat.
const LAYERS: usize = 256;
/// The start of the tail, `r`, and the area of each layer, `v`, of the 256-layer normal
/// ziggurat (Marsaglia & Tsang's constants).
const TAIL: f64 = 3.654_152_885_361_009;
const AREA: f64 = 0.004_928_673_233_99;

/// The ziggurat's layer edges `x[0..=256]` (`x[0] = v / f(r)` the base layer's width
/// with its tail, `x[1] = r`, decreasing to `x[256] = 0`) and `f(x) = exp(-x^2 / 2)` at
/// each.
struct Ziggurat {
    x: [f64; LAYERS + 1],
    f: [f64; LAYERS + 1],
}

fn density(x: f64) -> f64 {
    (-0.5 * x * x).exp()
}

fn ziggurat() -> &'static Ziggurat {
    static Z: OnceLock<Ziggurat> = OnceLock::new();
    Z.get_or_init(|| {
        let mut x = [0.0; LAYERS + 1];
        x[0] = AREA / density(TAIL);
        x[1] = TAIL;
        for i in 1..LAYERS - 1 {
            x[i + 1] = (-2.0 * (AREA / x[i] + density(x[i])).ln()).sqrt();
        }
        x[LAYERS] = 0.0;
        let mut f = [0.0; LAYERS + 1];
        for i in 0..=LAYERS {
            f[i] = density(x[i]);
        }
        Ziggurat { x, f }
    })
}

/// The ziggurat's first look at a 64-bit word: the layer (8 bits), the sign (1) and the
/// position in the layer (53); the point if it lies in the layer's inner rectangle (the
/// usual case, 98.8 %), else `Err` with what the second look needs.
#[inline(always)]
fn first_look(z: &Ziggurat, w: u64) -> Result<f64, (usize, f64, f64)> {
    let layer = (w & 0xff) as usize;
    let sign = if w & 0x100 == 0 { 1.0 } else { -1.0 };
    let u = (w >> 11) as i64 as f64 * (1.0 / (1u64 << 53) as f64);
    let v = u * z.x[layer];
    if v < z.x[layer + 1] {
        Ok(sign * v)
    } else {
        Err((layer, sign, v))
    }
}

/// The ziggurat's second look at a point outside its layer's rectangle, and the tries
/// after it, drawing from `words`: exact, since the ziggurat's accepted points are
/// Gaussian, and so is the Box-Muller value taken in the (never yet met) case that a
/// site's 32 words run out.
#[cold]
fn second_look(z: &Ziggurat, mut at: (usize, f64, f64), words: &mut Words) -> f64 {
    loop {
        let (layer, sign, v) = at;
        if layer == 0 {
            // The tail beyond r (Marsaglia's method): exact, by rejection.
            loop {
                let (Some(a), Some(b)) = (words.next(), words.next()) else {
                    return box_muller(words.buf);
                };
                let t = -open_unit(a).ln() / TAIL;
                let e = -open_unit(b).ln();
                if 2.0 * e > t * t {
                    return sign * (TAIL + t);
                }
            }
        }
        // The wedge between the layer's rectangle and the curve.
        let Some(w2) = words.next() else {
            return box_muller(words.buf);
        };
        let h = z.f[layer + 1] + open_unit(w2) * (z.f[layer] - z.f[layer + 1]);
        if h < density(v) {
            return sign * v;
        }
        // Rejected: a new point.
        let Some(w) = words.next() else {
            return box_muller(words.buf);
        };
        match first_look(z, w) {
            Ok(g) => return g,
            Err(next) => at = next,
        }
    }
}

/// A Gaussian from two words by the Box-Muller transform.
fn box_muller(w: [u64; 2]) -> f64 {
    let (a, b) = (open_unit(w[0]), open_unit(w[1]));
    (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
}

/// The two independent standard Gaussians of `site` under `key`: one from each word of
/// the site's first counter, a rare second look drawing from its further counters (the
/// first Gaussian's before the second's).
#[inline(always)]
pub fn normal_pair(key: [u32; 2], site: Site) -> [f64; 2] {
    let w = words_of(philox4x32(site.counter(0), key));
    gaussians(ziggurat(), w, key, &site)
}

/// A uniform in `(0, 1]` of `site` under `key`, from the top 53 bits of its first
/// counter's first word: the acceptance draw of a Metropolis move, keyed like the
/// Gaussians (a site used for Gaussians is not also used for a uniform).
#[inline(always)]
pub fn uniform(key: [u32; 2], site: Site) -> f64 {
    open_unit(words_of(philox4x32(site.counter(0), key))[0])
}

/// The counters of many sites, word by word (structure of arrays), and after
/// [`Counters::philox`] their Philox outputs in their place.
#[derive(Clone, Debug, Default)]
pub struct Counters {
    words: [Vec<u32>; 4],
}

impl Counters {
    /// No sites.
    pub fn new() -> Self {
        Self::default()
    }

    /// Drops every site.
    pub fn clear(&mut self) {
        self.words.iter_mut().for_each(Vec::clear);
    }

    /// Adds the first counter of `site`.
    #[inline(always)]
    pub fn push(&mut self, site: &Site) {
        for (w, v) in self.words.iter_mut().zip(site.counter(0)) {
            w.push(v);
        }
    }

    /// Sites held.
    pub fn len(&self) -> usize {
        self.words[0].len()
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Replaces every counter by its Philox4x32-10 output under `key`, in SIMD lanes of the
    /// widest instruction set the processor has (found at run time): the same bits as
    /// [`philox4x32`] per site.
    pub fn philox(&mut self, key: [u32; 2]) {
        self.philox_in(pulp::Arch::new(), key);
    }

    /// [`Counters::philox`] in the instruction set of `arch`.
    fn philox_in(&mut self, arch: pulp::Arch, key: [u32; 2]) {
        let [c0, c1, c2, c3] = &mut self.words;
        arch.dispatch(PhiloxLanes {
            key,
            c: [c0, c1, c2, c3],
        });
    }

    /// The two Gaussians of site `k` (after [`Counters::philox`]; `site` the same site, for
    /// a rare second look).
    #[inline(always)]
    pub fn normals(&self, k: usize, key: [u32; 2], site: &Site) -> [f64; 2] {
        let w = &self.words;
        let r = [w[0][k], w[1][k], w[2][k], w[3][k]];
        gaussians(ziggurat(), words_of(r), key, site)
    }
}

/// Philox over structure-of-arrays counters, for [`pulp`]'s dispatch.
struct PhiloxLanes<'a> {
    key: [u32; 2],
    c: [&'a mut Vec<u32>; 4],
}

impl pulp::WithSimd for PhiloxLanes<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let n = self.c[0].len();
        let lanes = S::U32_LANES;
        let (m0, m1) = (simd.splat_u32s(M0), simd.splat_u32s(M1));
        let [c0, c1, c2, c3] = self.c;
        let mut start = 0;
        while start < n {
            let end = (start + lanes).min(n);
            let (mut a, mut b, mut c, mut d) = (
                simd.partial_load_u32s(&c0[start..end]),
                simd.partial_load_u32s(&c1[start..end]),
                simd.partial_load_u32s(&c2[start..end]),
                simd.partial_load_u32s(&c3[start..end]),
            );
            let mut k = self.key;
            for r in 0..10 {
                if r > 0 {
                    k = [k[0].wrapping_add(W0), k[1].wrapping_add(W1)];
                }
                let (lo0, hi0) = simd.widening_mul_u32s(m0, a);
                let (lo1, hi1) = simd.widening_mul_u32s(m1, c);
                let na = simd.xor_u32s(simd.xor_u32s(hi1, b), simd.splat_u32s(k[0]));
                let nc = simd.xor_u32s(simd.xor_u32s(hi0, d), simd.splat_u32s(k[1]));
                (a, b, c, d) = (na, lo1, nc, lo0);
            }
            simd.partial_store_u32s(&mut c0[start..end], a);
            simd.partial_store_u32s(&mut c1[start..end], b);
            simd.partial_store_u32s(&mut c2[start..end], c);
            simd.partial_store_u32s(&mut c3[start..end], d);
            start = end;
        }
    }
}

/// The two Gaussians of a site from its first counter's Philox output `[w0, w1]`.
#[inline(always)]
fn gaussians(z: &Ziggurat, [w0, w1]: [u64; 2], key: [u32; 2], site: &Site) -> [f64; 2] {
    match (first_look(z, w0), first_look(z, w1)) {
        (Ok(a), Ok(b)) => [a, b],
        (a, b) => {
            let mut more = Words::after_first(key, *site);
            let a = a.unwrap_or_else(|at| second_look(z, at, &mut more));
            let b = b.unwrap_or_else(|at| second_look(z, at, &mut more));
            [a, b]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::simd::InstructionSet;

    /// Random123's known-answer vectors for philox4x32-10 (kat_vectors).
    #[test]
    fn philox_gives_the_published_known_answers() {
        assert_eq!(
            philox4x32([0; 4], [0; 2]),
            [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8]
        );
        assert_eq!(
            philox4x32([u32::MAX; 4], [u32::MAX; 2]),
            [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd]
        );
        assert_eq!(
            philox4x32(
                [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
                [0xa4093822, 0x299f31d0]
            ),
            [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1]
        );
    }

    #[test]
    fn the_ziggurat_closes_at_zero() {
        let z = ziggurat();
        // The recurrence's last layer ends at 0 up to the constants' precision.
        let last = (-2.0 * (AREA / z.x[LAYERS - 1] + density(z.x[LAYERS - 1])).ln()).max(0.0);
        assert!(last.sqrt() < 1e-3, "{}", last.sqrt());
        assert!(z.x.windows(2).all(|w| w[0] > w[1]));
    }

    fn cdf(x: f64) -> f64 {
        // Abramowitz & Stegun 7.1.26 on erf, to 1.5e-7.
        let t = 1.0 / (1.0 + 0.327_591_1 * x.abs() / std::f64::consts::SQRT_2);
        let poly = t
            * (0.254_829_592
                + t * (-0.284_496_736
                    + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
        let erf = 1.0 - poly * (-0.5 * x * x).exp();
        0.5 * (1.0 + x.signum() * erf)
    }

    /// 400 000 Gaussians: mean, variance, fourth moment within 5 standard errors, and the
    /// Kolmogorov-Smirnov distance to the normal CDF below its 0.1 % critical value.
    #[test]
    fn normal_pairs_are_standard_gaussians() {
        let key = key_of(0x1234_5678_9abc_def0);
        let mut v = Vec::new();
        for p in 0..200_000u32 {
            let site = Site {
                lo: p,
                hi: p + 7,
                step: 3 + (u64::from(p) << 33),
                node: p % 5,
            };
            v.extend(normal_pair(key, site));
        }
        let n = v.len() as f64;
        let m1 = v.iter().sum::<f64>() / n;
        let m2 = v.iter().map(|x| x * x).sum::<f64>() / n;
        let m4 = v.iter().map(|x| x.powi(4)).sum::<f64>() / n;
        assert!(m1.abs() < 5.0 / n.sqrt(), "mean {m1}");
        assert!(
            (m2 - 1.0).abs() < 5.0 * 2f64.sqrt() / n.sqrt(),
            "variance {m2}"
        );
        assert!(
            (m4 - 3.0).abs() < 5.0 * 96f64.sqrt() / n.sqrt(),
            "fourth moment {m4}"
        );
        v.sort_by(f64::total_cmp);
        let d = v
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let c = cdf(x);
                (c - i as f64 / n).abs().max((c - (i + 1) as f64 / n).abs())
            })
            .fold(0.0, f64::max);
        assert!(d < 1.95 / n.sqrt(), "KS distance {d}");
        // The tail beyond r is drawn too (P(|z| > 3.65) = 2.6e-4: about 100 here).
        let tail = v.iter().filter(|x| x.abs() > TAIL).count();
        assert!((40..200).contains(&tail), "{tail} beyond the tail's start");
    }

    /// The SIMD lanes give each site's own Philox output and pair, across a partial last
    /// vector, in every instruction set.
    #[test]
    fn simd_lanes_draw_each_sites_own_numbers() {
        let key = key_of(0xfeed_beef_1234);
        let sites: Vec<Site> = (0..37u32)
            .map(|p| Site {
                lo: 7 * p,
                hi: 7 * p + 3,
                step: 5 + (u64::from(p) << 33),
                node: p % 3,
            })
            .collect();
        // Every instruction set the processor has (the widest is what `philox` runs).
        for set in InstructionSet::available() {
            let mut c = Counters::new();
            for s in &sites {
                c.push(s);
            }
            c.philox_in(set.arch().expect("available"), key);
            for (k, s) in sites.iter().enumerate() {
                let w = &c.words;
                assert_eq!(
                    [w[0][k], w[1][k], w[2][k], w[3][k]],
                    philox4x32(s.counter(0), key),
                    "{set:?}"
                );
                assert_eq!(c.normals(k, key, s), normal_pair(key, *s));
            }
        }
    }

    /// Draws depend on every field of the site and on the key, and on nothing else.
    #[test]
    fn every_field_of_the_site_changes_the_draw() {
        let key = key_of(7);
        let s = Site {
            lo: 10,
            hi: 30,
            step: 5,
            node: 0,
        };
        let base = normal_pair(key, s);
        assert_eq!(base, normal_pair(key, s));
        for other in [
            Site { lo: 11, ..s },
            Site { hi: 31, ..s },
            Site { step: 6, ..s },
            Site {
                step: 5 + (1 << 32),
                ..s
            },
            Site { node: 1, ..s },
        ] {
            assert_ne!(base, normal_pair(key, other), "{other:?}");
        }
        assert_ne!(base, normal_pair(key_of(8), s));
        assert_ne!(base, normal_pair(key_of(7 + (1 << 32)), s));
    }
}
