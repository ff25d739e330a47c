//! Block analysis of a fluctuating equilibrium (Binder, Z. Phys. B 43, 119, 1981; Rovere,
//! Heermann & Binder, J. Phys.: Condens. Matter 2, 7009, 1990): the lattice cut into cubes
//! of `l^D` particles, and per block size `l` the distribution `P_l(x)` of the blocks' mean
//! composition and the moments of its deviation `dx` from the lattice mean.
//!
//! At fixed total composition the lattice mean never moves, so the order parameter is
//! local: below `T_c` blocks small against the box sit in one phase or the other and
//! `P_l` has two peaks, at the coexisting compositions `x_d < x_l` (blocks on an interface
//! fill the valley between). The Binder cumulant `U_l = 1 - <dx^4> / (3 <dx^2>^2)` is 0
//! for a Gaussian `P_l` (far above `T_c`), 2/3 for two sharp peaks (far below), and the
//! curves `U_l(T)` of different `l` cross near `T_c`.
//!
//! The sums are kept in groups of consecutive time blocks, between [`GROUPS`] and twice
//! as many (when they fill up, neighbouring pairs are merged and each later group takes
//! twice the blocks), so that every estimate carries a jackknife error over the groups
//! ([`Estimates`]) that holds for samples correlated over less than a group; a study of
//! several temperatures drops the same group from each ([`jackknife`]).

use crate::physics::lattice::Lattice;
use serde::{Deserialize, Serialize};

/// The fewest groups of time blocks a window's sums are kept in, once it has as many
/// blocks (the jackknife's samples); at most twice as many.
pub const GROUPS: usize = 16;

/// Bins of `P_l(x)` over `[0, 1]`.
pub const BLOCK_BINS: usize = 200;

/// Which block of each size every particle lies in.
#[derive(Clone, Debug)]
pub struct BlockLayout {
    /// The block sizes `l`: the powers of two from 2 to a quarter of the side that divide
    /// it (blocks small against the box).
    pub sizes: Vec<usize>,
    /// Per size, the block of each particle.
    of: Vec<Vec<u32>>,
    /// Per size, the number of blocks `(n / l)^D`.
    blocks: Vec<usize>,
}

impl BlockLayout {
    /// The blocks of `lattice`.
    pub fn of(lattice: &Lattice) -> Self {
        Self::with_sizes(lattice, &Self::sizes_of(lattice.n))
    }

    /// The block sizes of a lattice of side `n` ([`BlockLayout::sizes`]), without laying
    /// its particles out.
    pub fn sizes_of(n: usize) -> Vec<usize> {
        (1..)
            .map(|k| 1usize << k)
            .take_while(|&l| 4 * l <= n)
            .filter(|&l| n.is_multiple_of(l))
            .collect()
    }

    /// The blocks of `lattice` of the sizes `sizes` (each dividing the side).
    pub fn with_sizes(lattice: &Lattice, sizes: &[usize]) -> Self {
        let (n, dim) = (lattice.n, lattice.dim);
        let mut of = Vec::with_capacity(sizes.len());
        let mut blocks = Vec::with_capacity(sizes.len());
        for &l in sizes {
            assert!(
                l >= 1 && n.is_multiple_of(l),
                "block size {l} divides the side {n}"
            );
            let m = n / l;
            let per: Vec<u32> = (0..lattice.len())
                .map(|i| {
                    let c = lattice.coords(i);
                    let b = [c[0] / l, c[1] / l, c[2] / l];
                    (b[0] + m * (b[1] + m * b[2])) as u32
                })
                .collect();
            of.push(per);
            blocks.push(m.pow(dim as u32));
        }
        BlockLayout {
            sizes: sizes.to_vec(),
            of,
            blocks,
        }
    }

    /// The mean composition of every block of size index `s` of the field `x` (one value
    /// per particle).
    pub fn means(&self, s: usize, x: &[f64]) -> Vec<f64> {
        let mut sum = vec![0.0; self.blocks[s]];
        for (&b, &v) in self.of[s].iter().zip(x) {
            sum[b as usize] += v;
        }
        // Every block holds l^D particles.
        let volume = (x.len() / self.blocks[s]) as f64;
        sum.iter().map(|s| s / volume).collect()
    }
}

/// The sums of one group of time blocks for one block size.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupSums {
    /// Samples (states) added.
    pub samples: u64,
    /// Sum over samples of the lattice mean composition.
    pub mean: f64,
    /// Sum over samples of the lattice mean temperature (the equilibrium's own: at fixed
    /// energy it is not the starting one).
    #[serde(default)]
    pub temperature: f64,
    /// Sums over samples of the block average of `dx^2` and of `dx^4`.
    pub m2: f64,
    /// See `m2`.
    pub m4: f64,
    /// Counts of the block means in [`BLOCK_BINS`] bins over `[0, 1]`.
    pub counts: Vec<u64>,
}

/// The window's sums for one block size `l`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SizeSums {
    /// The block side `l` (particles).
    pub l: usize,
    /// Blocks per sample.
    pub blocks: usize,
    /// The groups, in time order.
    pub groups: Vec<GroupSums>,
}

/// A window's block sums: every size, and the time blocks closed so far (which group the
/// next samples go to).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockSums {
    /// Time blocks closed.
    pub closed: u64,
    /// Time blocks per group (a power of two).
    pub per: u64,
    /// Per block size.
    pub sizes: Vec<SizeSums>,
}

impl BlockSums {
    /// Adds the sample of the field `x` (one composition per particle), of mean
    /// temperature `t_mean`, to the current time block's group.
    pub fn push(&mut self, layout: &BlockLayout, x: &[f64], t_mean: f64) {
        if self.sizes.is_empty() {
            self.sizes = (layout.sizes.iter().zip(&layout.blocks))
                .map(|(&l, &blocks)| SizeSums {
                    l,
                    blocks,
                    groups: Vec::new(),
                })
                .collect();
            self.per = self.per.max(1);
        }
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let g = (self.closed / self.per) as usize;
        for (s, size) in self.sizes.iter_mut().enumerate() {
            let means = layout.means(s, x);
            while size.groups.len() <= g {
                size.groups.push(GroupSums {
                    counts: vec![0; BLOCK_BINS],
                    ..Default::default()
                });
            }
            let group = &mut size.groups[g];
            let (mut m2, mut m4) = (0.0, 0.0);
            for &v in &means {
                let d2 = (v - mean).powi(2);
                m2 += d2;
                m4 += d2 * d2;
                let bin = ((v * BLOCK_BINS as f64) as usize).min(BLOCK_BINS - 1);
                group.counts[bin] += 1;
            }
            let k = means.len() as f64;
            group.m2 += m2 / k;
            group.m4 += m4 / k;
            group.mean += mean;
            group.temperature += t_mean;
            group.samples += 1;
        }
    }

    /// Closes the current time block; when the groups are full (twice [`GROUPS`]),
    /// neighbouring pairs are merged and each later group takes twice the blocks.
    pub fn close(&mut self) {
        self.closed += 1;
        self.per = self.per.max(1);
        if self.closed / self.per >= 2 * GROUPS as u64 {
            for size in &mut self.sizes {
                let old = std::mem::take(&mut size.groups);
                size.groups = old.chunks(2).map(|pair| merged(pair.iter())).collect();
            }
            self.per *= 2;
        }
    }
}

/// One group of the sums of `parts`.
fn merged<'a>(parts: impl Iterator<Item = &'a GroupSums>) -> GroupSums {
    let mut total = GroupSums {
        counts: vec![0; BLOCK_BINS],
        ..Default::default()
    };
    for p in parts {
        total.samples += p.samples;
        total.mean += p.mean;
        total.temperature += p.temperature;
        total.m2 += p.m2;
        total.m4 += p.m4;
        for (t, c) in total.counts.iter_mut().zip(&p.counts) {
            *t += c;
        }
    }
    total
}

/// What one block size gives over a selection of groups.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The mean lattice composition.
    pub mean: f64,
    /// The mean temperature.
    pub t_mean: f64,
    /// `<dx^2>`, `<dx^4>`.
    pub m2: f64,
    /// See `m2`.
    pub m4: f64,
    /// The Binder cumulant `1 - <dx^4> / (3 <dx^2>^2)` (NaN when `<dx^2> = 0`).
    pub binder: f64,
    /// The peaks of `P_l` below and above the mean (the B-rich and A-rich phases).
    pub x_d: f64,
    /// See `x_d`.
    pub x_l: f64,
}

impl Estimate {
    /// The coexistence width `x_l - x_d`.
    pub fn width(&self) -> f64 {
        self.x_l - self.x_d
    }
}

impl SizeSums {
    /// The estimate over the groups `keep` selects (by group index).
    pub fn estimate(&self, keep: &dyn Fn(usize) -> bool) -> Option<Estimate> {
        let kept = (self.groups.iter().enumerate())
            .filter(|(g, _)| keep(*g))
            .map(|(_, group)| group);
        let total = merged(kept);
        if total.samples == 0 {
            return None;
        }
        let k = total.samples as f64;
        let (mean, m2, m4) = (total.mean / k, total.m2 / k, total.m4 / k);
        let (x_d, x_l) = peaks(&total.counts, mean);
        Some(Estimate {
            mean,
            t_mean: total.temperature / k,
            m2,
            m4,
            binder: 1.0 - m4 / (3.0 * m2 * m2),
            x_d,
            x_l,
        })
    }

    /// The groups holding samples.
    pub fn filled(&self) -> Vec<usize> {
        (0..self.groups.len())
            .filter(|&g| self.groups[g].samples > 0)
            .collect()
    }
}

/// The highest bin of `counts` (over `[0, 1]`) below `mean` and the highest above, each
/// refined by the parabola through it and its neighbours: `(x_d, x_l)`.
pub fn peaks(counts: &[u64], mean: f64) -> (f64, f64) {
    let bins = counts.len();
    let w = 1.0 / bins as f64;
    let centre = |b: usize| (b as f64 + 0.5) * w;
    let split = ((mean * bins as f64) as usize).min(bins - 1);
    let best = |range: std::ops::Range<usize>| -> f64 {
        let Some(b) = range
            .clone()
            .max_by_key(|&b| (counts[b], std::cmp::Reverse(b)))
        else {
            return mean;
        };
        if b == 0 || b + 1 >= bins || counts[b] == 0 {
            return centre(b);
        }
        let (a, c, e) = (counts[b - 1] as f64, counts[b] as f64, counts[b + 1] as f64);
        let den = a - 2.0 * c + e;
        let shift = if den < 0.0 { 0.5 * (a - e) / den } else { 0.0 };
        centre(b) + shift.clamp(-0.5, 0.5) * w
    };
    // The bin holding the mean belongs to neither side.
    (best(0..split), best(split + 1..bins))
}

/// A value and its jackknife standard error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct WithError {
    /// The estimate from every group.
    pub value: f64,
    /// The jackknife standard error over the groups (NaN below two groups).
    pub error: f64,
}

/// The jackknife of `f` over the groups `groups`: `f(None)` from every group, `f(Some(g))`
/// with group `g` left out. Non-finite replicates are left out of the error.
pub fn jackknife(groups: &[usize], f: &dyn Fn(Option<usize>) -> f64) -> WithError {
    let value = f(None);
    let reps: Vec<f64> = groups
        .iter()
        .map(|&g| f(Some(g)))
        .filter(|v| v.is_finite())
        .collect();
    let n = reps.len() as f64;
    let error = if reps.len() >= 2 {
        let m = reps.iter().sum::<f64>() / n;
        ((n - 1.0) / n * reps.iter().map(|r| (r - m).powi(2)).sum::<f64>()).sqrt()
    } else {
        f64::NAN
    };
    WithError { value, error }
}

/// Every estimate of one block size with its jackknife error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimates {
    /// The block side.
    pub l: usize,
    /// `<dx^2>`.
    pub m2: WithError,
    /// The Binder cumulant.
    pub binder: WithError,
    /// The peaks' compositions.
    pub x_d: WithError,
    /// See `x_d`.
    pub x_l: WithError,
    /// `x_l - x_d`.
    pub width: WithError,
}

impl SizeSums {
    /// Every estimate with its jackknife error over the filled groups (`None` without
    /// samples).
    pub fn estimates(&self) -> Option<Estimates> {
        let reps = Replicates::of(self, &self.filled());
        reps.full?;
        let of = |pick: fn(&Estimate) -> f64| reps.jackknife(pick);
        Some(Estimates {
            l: self.l,
            m2: of(|e| e.m2),
            binder: of(|e| e.binder),
            x_d: of(|e| e.x_d),
            x_l: of(|e| e.x_l),
            width: of(Estimate::width),
        })
    }
}

/// The estimates of one block size from every group and with each group of `groups` left
/// out in turn, each computed once for every quantity's jackknife.
#[derive(Clone, Debug)]
pub struct Replicates {
    /// From every group.
    pub full: Option<Estimate>,
    /// The groups left out, and the estimate without each.
    pub groups: Vec<usize>,
    /// See `groups`.
    pub without: Vec<Option<Estimate>>,
}

impl Replicates {
    /// The replicates of `size` over `groups`.
    pub fn of(size: &SizeSums, groups: &[usize]) -> Self {
        Replicates {
            full: size.estimate(&|_| true),
            groups: groups.to_vec(),
            without: (groups.iter())
                .map(|&out| size.estimate(&|g| g != out))
                .collect(),
        }
    }

    /// The estimate with group `out` left out (`None`: from every group).
    pub fn at(&self, out: Option<usize>) -> Option<Estimate> {
        match out {
            None => self.full,
            Some(g) => {
                let k = self.groups.iter().position(|&h| h == g)?;
                self.without[k]
            }
        }
    }

    /// [`jackknife`] of the quantity `pick`.
    pub fn jackknife(&self, pick: fn(&Estimate) -> f64) -> WithError {
        jackknife(&self.groups, &|out| {
            self.at(out).map_or(f64::NAN, |e| pick(&e))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(n: usize) -> Lattice {
        Lattice {
            dim: 2,
            n,
            side: n as f64,
        }
    }

    /// Samples of `field(sample)` into groups of `per` samples each.
    fn sums(
        lat: &Lattice,
        samples: usize,
        per: usize,
        field: &dyn Fn(usize) -> Vec<f64>,
    ) -> BlockSums {
        let layout = BlockLayout::of(lat);
        let mut s = BlockSums::default();
        for k in 0..samples {
            s.push(&layout, &field(k), 1.0);
            if (k + 1) % per == 0 {
                s.close();
            }
        }
        s
    }

    #[test]
    fn block_sizes_are_the_powers_of_two_up_to_a_quarter_of_the_side() {
        assert_eq!(BlockLayout::of(&lattice(32)).sizes, [2, 4, 8]);
        assert_eq!(BlockLayout::of(&lattice(24)).sizes, [2, 4]);
        assert!(BlockLayout::of(&lattice(4)).sizes.is_empty());
        let l3 = Lattice {
            dim: 3,
            n: 8,
            side: 8.0,
        };
        let b = BlockLayout::of(&l3);
        assert_eq!(b.sizes, [2]);
        // Block means of a field that is its x coordinate: each block's mean coordinate.
        let x: Vec<f64> = (0..l3.len()).map(|i| l3.coords(i)[0] as f64).collect();
        let m = b.means(0, &x);
        assert_eq!(m.len(), 64);
        assert_eq!(&m[..4], &[0.5, 2.5, 4.5, 6.5]);
    }

    #[test]
    fn groups_hold_consecutive_blocks_and_merge_in_pairs_when_full() {
        let lat = lattice(16);
        for blocks in [10, 31, 32, 100, 1000] {
            let s = sums(&lat, blocks, 1, &|k| vec![k as f64 / 1000.0; 256]);
            let g = &s.sizes[0].groups;
            let per = s.per as usize;
            assert!(per.is_power_of_two());
            assert!(
                blocks < GROUPS || (GROUPS..=2 * GROUPS).contains(&g.len()),
                "{blocks}: {} groups of {per}",
                g.len()
            );
            assert_eq!(g.iter().map(|g| g.samples).sum::<u64>(), blocks as u64);
            for (k, group) in g.iter().enumerate() {
                // Consecutive: group k holds blocks k per .. (k + 1) per, each one sample
                // of mean k' / 1000 for block k'.
                let first = k * per;
                let n = group.samples as usize;
                assert!(n == per || k + 1 == g.len(), "group {k}: {n} of {per}");
                let want: f64 = (first..first + n).map(|b| b as f64 / 1000.0).sum();
                assert!((group.mean - want).abs() < 1e-12, "group {k}");
            }
        }
    }

    #[test]
    fn two_slabs_give_their_compositions_and_a_cumulant_of_two_thirds() {
        let lat = lattice(32);
        let (lo, hi) = (0.2, 0.8);
        let slab: Vec<f64> = (0..lat.len())
            .map(|i| if lat.coords(i)[1] < 16 { lo } else { hi })
            .collect();
        let s = sums(&lat, 40, 5, &|_| slab.clone());
        for size in &s.sizes {
            let e = size.estimates().unwrap();
            let w = 1.0 / BLOCK_BINS as f64;
            assert!((e.x_d.value - lo).abs() <= w, "l {}: {:?}", size.l, e.x_d);
            assert!((e.x_l.value - hi).abs() <= w, "l {}: {:?}", size.l, e.x_l);
            assert!((e.width.value - 0.6).abs() <= 2.0 * w);
            assert!((e.m2.value - 0.09).abs() < 1e-12);
            assert!((e.binder.value - 2.0 / 3.0).abs() < 1e-12, "{:?}", e.binder);
            // Every group is the same state: no spread.
            assert!(e.binder.error < 1e-12 && e.width.error < 1e-12);
        }
    }

    #[test]
    fn a_uniform_field_has_no_spread_and_no_cumulant() {
        let lat = lattice(16);
        let s = sums(&lat, 20, 2, &|_| vec![0.5; 256]);
        for size in &s.sizes {
            let e = size.estimates().unwrap();
            assert_eq!(e.m2.value, 0.0);
            assert!(e.binder.value.is_nan());
        }
    }

    #[test]
    fn gaussian_noise_gives_variance_over_block_volume_and_a_zero_cumulant() {
        use crate::physics::random::{key_of, normal_pair, Site};
        let lat = lattice(32);
        let sigma = 0.05;
        let key = key_of(7);
        let field = |k: usize| -> Vec<f64> {
            (0..lat.len())
                .map(|i| {
                    let site = Site {
                        lo: i as u32,
                        hi: u32::MAX,
                        step: k as u64,
                        node: 0,
                    };
                    0.5 + sigma * normal_pair(key, site)[0]
                })
                .collect()
        };
        let s = sums(&lat, 1600, 100, &field);
        for size in &s.sizes {
            let e = size.estimates().unwrap();
            // The lattice mean is removed: the block variance is sigma^2 (1/l^2 - 1/N).
            let l2 = (size.l * size.l) as f64;
            let want = sigma * sigma * (1.0 / l2 - 1.0 / lat.len() as f64);
            let z = (e.m2.value - want) / e.m2.error;
            assert!(
                z.abs() < 4.0,
                "l {}: <dx^2> {:?} against {want}",
                size.l,
                e.m2
            );
            assert!(
                e.binder.value.abs() < 4.0 * e.binder.error + 0.01,
                "l {}: U {:?}",
                size.l,
                e.binder
            );
        }
    }
}
