//! Observables of an equilibrium state, accumulated over a window of outputs (of a
//! fluctuating run, or of `demix sample`'s sweeps): the mean structure factor, the pooled
//! histograms of the particles' `x` and `T` with their moments, and the slowest Fourier
//! modes of `x` and `U`, whose autocorrelation measures how fluctuations decay.

use crate::physics::blocks::BlockSums;
use crate::physics::lattice::Lattice;
use crate::physics::structure::StructureFactor;
use crate::physics::thermo::Fluid;
use std::f64::consts::PI;

/// Bins of each histogram.
pub const BINS: usize = 100;

/// What a window of equilibrium samples has accumulated: sums, so that a resumed run goes
/// on adding to them and ends with the uninterrupted run's numbers.
///
/// Samples come in blocks (a run's output is a block of one sample; a sampler's row closes
/// a block of the sweeps since the last): the means are over all samples, their standard
/// errors from the spread of the block means, which stay independent where consecutive
/// samples are not.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Accumulated {
    /// Samples so far.
    pub samples: u64,
    /// Per shell of `S(k)`: its centre, its wavevectors, the sums of `S` and `S^2`.
    pub shells: Vec<ShellSums>,
    /// Counts of the particles' `x` in [`BINS`] bins over `[0, 1]`.
    pub x_counts: Vec<u64>,
    /// Counts of the particles' `T` in [`BINS`] bins over `[0, t_top]`.
    pub t_counts: Vec<u64>,
    /// The top of the `T` histogram (fixed at the first sample: three times its mean `T`).
    pub t_top: f64,
    /// Samples of `T` above `t_top`.
    pub t_above: u64,
    /// Sums over particles and samples of `x`, `x^2`, `T`, `T^2`, `x T`.
    pub moments: [f64; 5],
    /// Per block, the mean over its samples of each sample's variance over particles of
    /// `x` and of `T`: their sums and the sums of their squares over blocks.
    pub variances: [f64; 4],
    /// Blocks closed.
    pub blocks: u64,
    /// The open block: its samples, the sums of their `x` and `T` variances, and its
    /// shells' sums of `S`.
    pub open: OpenBlock,
    /// The block analysis' sums ([`crate::physics::blocks`]; empty in a checkpoint
    /// written before it existed, which then starts them at its resumption).
    #[serde(default)]
    pub lattice_blocks: BlockSums,
}

/// The block being filled.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenBlock {
    /// Samples in it.
    pub samples: u64,
    /// Sums of the samples' variances of `x` and `T`.
    pub variances: [f64; 2],
    /// Sums of the samples' `S` per shell.
    pub shells: Vec<f64>,
}

/// The sums of one shell.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShellSums {
    /// The shell's centre, 1 / length.
    pub k: f64,
    /// Its lattice wavevectors.
    pub count: usize,
    /// The sum of its `S` over samples.
    pub s: f64,
    /// The sum over blocks of each block's mean `S`.
    pub sb: f64,
    /// The sum over blocks of the square of each block's mean `S`.
    pub s2: f64,
}

impl Accumulated {
    /// Adds the sample of the state `y` (interleaved `x, U`), its structure factor `sf`.
    /// Returns the sample's mean temperature.
    pub fn push(&mut self, fluid: &Fluid, y: &[f64], n: usize, sf: &StructureFactor) -> f64 {
        let t_of = |i: usize| fluid.temperature(y[2 * i], y[2 * i + 1]);
        if self.samples == 0 {
            let t_mean = (0..n).map(t_of).sum::<f64>() / n as f64;
            self.t_top = 3.0 * t_mean;
            self.x_counts = vec![0; BINS];
            self.t_counts = vec![0; BINS];
            self.shells = sf
                .shells
                .iter()
                .map(|s| ShellSums {
                    k: s.k,
                    count: s.count,
                    ..Default::default()
                })
                .collect();
        }
        if self.open.shells.len() != self.shells.len() {
            self.open.shells = vec![0.0; self.shells.len()];
        }
        for ((sum, open), sh) in self
            .shells
            .iter_mut()
            .zip(&mut self.open.shells)
            .zip(&sf.shells)
        {
            sum.s += sh.s;
            *open += sh.s;
        }
        let (mut sx, mut st) = (0.0, 0.0);
        for i in 0..n {
            let (x, t) = (y[2 * i], t_of(i));
            let bx = ((x * BINS as f64) as usize).min(BINS - 1);
            self.x_counts[bx] += 1;
            if t < self.t_top {
                self.t_counts[(t / self.t_top * BINS as f64) as usize] += 1;
            } else {
                self.t_above += 1;
            }
            let m = &mut self.moments;
            m[0] += x;
            m[1] += x * x;
            m[2] += t;
            m[3] += t * t;
            m[4] += x * t;
            sx += x;
            st += t;
        }
        let (mx, mt) = (sx / n as f64, st / n as f64);
        let (mut vx, mut vt) = (0.0, 0.0);
        for i in 0..n {
            vx += (y[2 * i] - mx).powi(2);
            vt += (t_of(i) - mt).powi(2);
        }
        let (vx, vt) = (vx / n as f64, vt / n as f64);
        self.open.variances[0] += vx;
        self.open.variances[1] += vt;
        self.open.samples += 1;
        self.samples += 1;
        mt
    }

    /// Closes the open block (nothing if it is empty).
    pub fn close_block(&mut self) {
        let k = self.open.samples as f64;
        if k == 0.0 {
            return;
        }
        let (vx, vt) = (self.open.variances[0] / k, self.open.variances[1] / k);
        self.variances[0] += vx;
        self.variances[1] += vx * vx;
        self.variances[2] += vt;
        self.variances[3] += vt * vt;
        for (sum, open) in self.shells.iter_mut().zip(&self.open.shells) {
            let mean = open / k;
            sum.sb += mean;
            sum.s2 += mean * mean;
        }
        self.open = OpenBlock::default();
        self.blocks += 1;
        self.lattice_blocks.close();
    }

    /// The standard error of the mean of a quantity whose block means sum to `s` and
    /// their squares to `s2` (none below two blocks).
    pub fn block_error(&self, s: f64, s2: f64) -> Option<f64> {
        let n = self.blocks as f64;
        (self.blocks >= 2).then(|| {
            let m = s / n;
            ((s2 / n - m * m).max(0.0) / (n - 1.0)).sqrt()
        })
    }

    /// The per-particle variances of `x` and `T` (within each sample, averaged over the
    /// closed blocks' samples), each with its standard error from the blocks' spread.
    pub fn variances(&self) -> Option<[(f64, f64); 2]> {
        let n = self.blocks as f64;
        let v = &self.variances;
        let one = |s: f64, s2: f64| Some((s / n, self.block_error(s, s2)?));
        Some([one(v[0], v[1])?, one(v[2], v[3])?])
    }
}

/// The slowest Fourier modes of a lattice: the wavevectors `m` with `|m| = 1` (one of each
/// pair `m`, `-m`), in a fixed order.
pub fn slowest_modes(lattice: &Lattice) -> Vec<[i64; 3]> {
    let mut v = vec![[1, 0, 0], [0, 1, 0]];
    if lattice.dim == 3 {
        v.push([0, 0, 1]);
    }
    v
}

/// The amplitudes of `x` and `U` in the modes `modes`:
/// `f(m) = sum_j (f_j - <f>) exp(-i k . r_j) / sqrt(N)` (so `|x(m)|^2` is `S(k)`), as
/// `[Re x, Im x, Re U, Im U]` per mode. The sums run over particles in index order.
pub fn mode_amplitudes(lattice: &Lattice, y: &[f64], modes: &[[i64; 3]]) -> Vec<[f64; 4]> {
    let n = lattice.len();
    let (mut mx, mut mu) = (0.0, 0.0);
    for i in 0..n {
        mx += y[2 * i];
        mu += y[2 * i + 1];
    }
    let (mx, mu) = (mx / n as f64, mu / n as f64);
    let norm = 1.0 / (n as f64).sqrt();
    modes
        .iter()
        .map(|m| {
            let mut a = [0.0; 4];
            for i in 0..n {
                let c = lattice.coords(i);
                let phase = 2.0 * PI / lattice.n as f64
                    * (m[0] * c[0] as i64 + m[1] * c[1] as i64 + m[2] * c[2] as i64) as f64;
                let (s, co) = phase.sin_cos();
                let (dx, du) = (y[2 * i] - mx, y[2 * i + 1] - mu);
                a[0] += dx * co;
                a[1] -= dx * s;
                a[2] += du * co;
                a[3] -= du * s;
            }
            a.map(|v| v * norm)
        })
        .collect()
}

/// The normalised autocorrelation of the modes' `x` amplitudes at lags `0, 1, ...,
/// max_lag` samples, from their series (`series[t][mode]`, as [`mode_amplitudes`] gives):
/// `C(l) = <Re(x(t) x*(t + l))> / <|x|^2>`, averaged over modes and time origins, with
/// the standard error of the mean over those products (the origins taken as independent:
/// a lower bound where they are not).
pub fn autocorrelation(series: &[Vec<[f64; 4]>], max_lag: usize) -> Vec<(f64, f64)> {
    let len = series.len();
    if len == 0 {
        return Vec::new();
    }
    let var: f64 = series
        .iter()
        .flat_map(|s| s.iter().map(|a| a[0] * a[0] + a[1] * a[1]))
        .sum::<f64>()
        / (len * series[0].len()).max(1) as f64;
    if !(var > 0.0) {
        return Vec::new();
    }
    (0..=max_lag.min(len - 1))
        .map(|lag| {
            let products: Vec<f64> = (0..len - lag)
                .flat_map(|t| {
                    series[t]
                        .iter()
                        .zip(&series[t + lag])
                        .map(|(a, b)| (a[0] * b[0] + a[1] * b[1]) / var)
                })
                .collect();
            let k = products.len() as f64;
            let mean = products.iter().sum::<f64>() / k;
            let sd = (products.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / k).sqrt();
            (mean, sd / k.sqrt())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cosine mode of known amplitude: its amplitude in that mode is `A sqrt(N) / 2`
    /// (real), and nothing in the other.
    #[test]
    fn a_cosine_mode_has_its_amplitude() {
        let lat = Lattice {
            dim: 2,
            n: 8,
            side: 40.0,
        };
        let amp = 0.01;
        let y: Vec<f64> = (0..lat.len())
            .flat_map(|i| {
                let c = lat.coords(i);
                let x = 0.5 + amp * (2.0 * PI * c[0] as f64 / 8.0).cos();
                [x, 3.0]
            })
            .collect();
        let a = mode_amplitudes(&lat, &y, &slowest_modes(&lat));
        let want = amp * 8.0 / 2.0;
        assert!((a[0][0] - want).abs() < 1e-14, "{:?}", a[0]);
        assert!(a[0][1].abs() < 1e-14 && a[1][0].abs() < 1e-14 && a[1][1].abs() < 1e-14);
        assert!(a[0][2].abs() < 1e-14, "U is uniform");
    }

    /// An AR(1) series of known correlation `phi` gives `C(l) = phi^l` within its errors.
    #[test]
    fn the_autocorrelation_of_an_ar1_series_is_geometric() {
        let phi: f64 = 0.8;
        let mut s = 12345u64;
        let mut gauss = || {
            let mut u = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (a, b) = (u(), u());
            (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()
        };
        let mut v = [0.0f64; 2];
        let mut series = Vec::new();
        for _ in 0..40_000 {
            for c in v.iter_mut() {
                *c = phi * *c + (1.0 - phi * phi).sqrt() * gauss();
            }
            series.push(vec![[v[0], v[1], 0.0, 0.0]]);
        }
        let c = autocorrelation(&series, 5);
        for (l, (m, se)) in c.iter().enumerate() {
            let want = phi.powi(l as i32);
            // The origins are correlated: allow 6 naive standard errors.
            assert!(
                (m - want).abs() < 6.0 * se + 0.01,
                "lag {l}: {m} +- {se} vs {want}"
            );
        }
    }
}
