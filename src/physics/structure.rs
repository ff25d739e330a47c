//! The structure factor of the mass-fraction field and its domain sizes (issue 13,
//! coarsening observables).
//!
//! On the periodic `n^D` lattice of side `L`, with `x_j` the mass fraction of particle `j`
//! (row-major index `j = j_x + n j_y (+ n^2 j_z)`, as [`Lattice`] numbers them),
//!
//! `S(k) = |sum_j (x_j - <x>) exp(-i k . r_j)|^2 / N`,  `N = n^D`,
//!
//! at the lattice wavevectors `k = (2 pi / L) m`, `m` integer per axis, taken in its
//! minimal alias `m_d in (-n/2, n/2]` so that `|k|` is the shortest of the aliases. `k` is
//! in units of 1 / length (the length of the scene, the box side `L`). Parseval:
//! `sum_k S(k) = sum_j (x_j - <x>)^2`.

use crate::physics::lattice::Lattice;
use rustfft::num_complex::Complex64 as C;
use rustfft::FftPlanner;
use std::f64::consts::PI;

/// The power `S(k)` at every lattice wavevector, in the lattice's row-major order of the
/// integer wavevector `(m_x, m_y[, m_z])` with each `m_d` in `0..n` (index
/// `m_x + n m_y (+ n^2 m_z)`, the same order as the particles).
///
/// The mean `<x>` is removed first, so `S(0) = 0` (to round-off); a field whose values
/// are all equal gives `S = 0` exactly everywhere. `x.len()` must be `lattice.len()`.
pub fn power_spectrum(lattice: &Lattice, x: &[f64]) -> Vec<f64> {
    let (n, dim, len) = (lattice.n, lattice.dim, lattice.len());
    assert_eq!(x.len(), len, "one mass fraction per particle");
    // All equal: the mean is that value exactly, not a rounded sum / N.
    let mean = if x.iter().all(|&v| v == x[0]) {
        x[0]
    } else {
        x.iter().sum::<f64>() / len as f64
    };
    let mut data: Vec<C> = x.iter().map(|&v| C::new(v - mean, 0.0)).collect();
    let fft = FftPlanner::new().plan_fft_forward(n);
    let mut line = vec![C::default(); n];
    let mut scratch = vec![C::default(); fft.get_inplace_scratch_len()];
    // Axis d has stride n^d; the lines along it start at the indices whose d-th
    // coordinate is 0.
    for d in 0..dim {
        let stride = n.pow(d as u32);
        for start in (0..len).filter(|&j| (j / stride) % n == 0) {
            for (c, l) in line.iter_mut().enumerate() {
                *l = data[start + c * stride];
            }
            fft.process_with_scratch(&mut line, &mut scratch);
            for (c, l) in line.iter().enumerate() {
                data[start + c * stride] = *l;
            }
        }
    }
    data.iter().map(|z| z.norm_sqr() / len as f64).collect()
}

/// `|m|^2` of the wavevector at index `q` of [`power_spectrum`], `m` in its minimal alias.
fn m_squared(lattice: &Lattice, q: usize) -> usize {
    let n = lattice.n;
    lattice
        .coords(q)
        .iter()
        .take(lattice.dim)
        .map(|&c| {
            let m = c.min(n - c); // |alias in (-n/2, n/2]|
            m * m
        })
        .sum()
}

/// `|k|` of the wavevector at index `q` of [`power_spectrum`], in 1 / length.
pub fn wavenumber(lattice: &Lattice, q: usize) -> f64 {
    2.0 * PI / lattice.side * (m_squared(lattice, q) as f64).sqrt()
}

/// One shell of the radially averaged structure factor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shell {
    /// The shell's centre `k_s = 2 pi s / L` (not the mean `|k|` of its members).
    pub k: f64,
    /// The mean of `S(k)` over the shell's wavevectors.
    pub s: f64,
    /// How many lattice wavevectors the shell holds.
    pub count: usize,
}

/// The first two moments of `S(k)` over `k != 0`, and the domain sizes they give.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Moments {
    /// `k1 = sum |k| S(k) / sum S(k)`, 1 / length.
    pub k1: f64,
    /// `k2 = sum |k|^2 S(k) / sum S(k)`, 1 / length^2.
    pub k2: f64,
}

impl Moments {
    /// `L1 = 2 pi / k1`, a length.
    pub fn l1(&self) -> f64 {
        2.0 * PI / self.k1
    }

    /// `L2 = 2 pi / sqrt(k2)`, a length.
    pub fn l2(&self) -> f64 {
        2.0 * PI / self.k2.sqrt()
    }
}

/// The radially averaged structure factor of one field and its moments.
#[derive(Clone, Debug, PartialEq)]
pub struct StructureFactor {
    /// Shells `s = 1, 2, ...` in order, those with no wavevector left out (none is, up to
    /// `s = floor(sqrt(D) n / 2)`). The `k = 0` mode, zero once the mean is removed, is not
    /// a shell.
    pub shells: Vec<Shell>,
    /// `None` when `sum_{k != 0} S(k) = 0`: a field with all values equal (no length to
    /// measure), so no `k1`, `k2`, `L1`, `L2` and no NaN.
    pub moments: Option<Moments>,
}

/// `S(k)` of the mass-fraction field `x` on `lattice`, radially averaged.
///
/// Binning: the wavevector `k = (2 pi / L) m` goes to shell `s = round(|m|)`, i.e.
/// `|k|` in `[(s - 1/2) dk, (s + 1/2) dk)` with `dk = 2 pi / L` (no `|m|` is a
/// half-integer, since `|m|^2` is an integer, so no wavevector lies on a boundary). A
/// shell's `S` is the mean over its wavevectors, and its `k` the centre `s dk`. Shells
/// above `s = n/2` reach into the corners of the Brillouin zone and are only partly
/// filled (their `count` says how much).
///
/// The moments are sums over every wavevector `k != 0` with its own `|k|` (not the
/// shell centre), so they do not depend on the binning: `k1 = sum |k| S / sum S`,
/// `k2 = sum |k|^2 S / sum S`.
///
/// `x.len()` must be `lattice.len()`.
pub fn structure_factor(lattice: &Lattice, x: &[f64]) -> StructureFactor {
    let power = power_spectrum(lattice, x);
    let dk = 2.0 * PI / lattice.side;
    let mut sums: Vec<(f64, usize)> = Vec::new();
    let (mut total, mut first, mut second) = (0.0, 0.0, 0.0);
    for (q, &s) in power.iter().enumerate().skip(1) {
        let m2 = m_squared(lattice, q);
        let m = (m2 as f64).sqrt();
        let shell = m.round() as usize;
        if sums.len() < shell {
            sums.resize(shell, (0.0, 0));
        }
        sums[shell - 1].0 += s;
        sums[shell - 1].1 += 1;
        total += s;
        first += m * dk * s;
        second += m2 as f64 * dk * dk * s;
    }
    let shells = sums
        .iter()
        .enumerate()
        .filter(|(_, &(_, count))| count > 0)
        .map(|(k, &(sum, count))| Shell {
            k: (k + 1) as f64 * dk,
            s: sum / count as f64,
            count,
        })
        .collect();
    let moments = Some(Moments {
        k1: first / total,
        k2: second / total,
    })
    .filter(|m| total > 0.0 && m.k1.is_finite() && m.k2.is_finite() && m.k1 > 0.0);
    StructureFactor { shells, moments }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shells_of_a_4x4_lattice_are_counted_by_hand() {
        // n = 4: m_d in {0, 1, 2, -1}; |m|^2 of the 15 nonzero m: 1 (x4), 2 (x4), 4 (x2),
        // 5 (x4), 8 (x1). Shells: round(1) = 1: 4; round(1.414) = 1: 4 more; round(2) = 2:
        // 2; round(2.236) = 2: 4 more; round(2.828) = 3: 1.
        let lat = Lattice {
            dim: 2,
            n: 4,
            side: 2.0 * PI,
        };
        let x: Vec<f64> = (0..16).map(|j| 0.3 + 0.01 * (j * j % 7) as f64).collect();
        let sf = structure_factor(&lat, &x);
        let counts: Vec<usize> = sf.shells.iter().map(|s| s.count).collect();
        assert_eq!(counts, vec![8, 6, 1]);
        let ks: Vec<f64> = sf.shells.iter().map(|s| s.k).collect();
        assert_eq!(ks, vec![1.0, 2.0, 3.0]);
    }

    #[test]
    fn a_uniform_field_has_no_moments_and_no_nan() {
        let lat = Lattice {
            dim: 2,
            n: 8,
            side: 10.0,
        };
        let sf = structure_factor(&lat, &[0.3; 64]);
        assert_eq!(sf.moments, None);
        assert!(sf.shells.iter().all(|s| s.s == 0.0));
    }
}
