//! The structure factor against numbers found without an FFT: a direct O(N^2) DFT, and
//! cosine modes whose power is known in closed form.

use demix::physics::initial::SplitMix64;
use demix::physics::lattice::Lattice;
use demix::physics::structure::{power_spectrum, structure_factor, wavenumber};
use std::f64::consts::PI;

/// A snapshot-like field: x in (0.2, 0.8), smooth part plus noise.
fn rough_field(lat: &Lattice, seed: u64) -> Vec<f64> {
    let mut rng = SplitMix64::new(seed);
    (0..lat.len())
        .map(|i| {
            let p = lat.position(i);
            0.5 + 0.2 * (2.0 * PI * p[0] / lat.side).sin() * (2.0 * PI * p[1] / lat.side).cos()
                + 0.05 * rng.symmetric()
        })
        .collect()
}

/// `S` by the definition: `|sum_j (x_j - <x>) exp(-i k . r_j)|^2 / N` with `k = 2 pi m / L`
/// and `r_j` the particle's position, at the integer wavevector `m` of index `q`.
fn direct_dft(lat: &Lattice, x: &[f64]) -> Vec<f64> {
    let n_t = lat.len();
    let mean = x.iter().sum::<f64>() / n_t as f64;
    (0..n_t)
        .map(|q| {
            let m = lat.coords(q);
            let (mut re, mut im) = (0.0, 0.0);
            for (j, &xj) in x.iter().enumerate() {
                let r = lat.position(j);
                let phase: f64 = (0..lat.dim)
                    .map(|d| 2.0 * PI * m[d] as f64 / lat.side * r[d])
                    .sum();
                re += (xj - mean) * phase.cos();
                im -= (xj - mean) * phase.sin();
            }
            (re * re + im * im) / n_t as f64
        })
        .collect()
}

fn assert_matches_direct_dft(lat: Lattice, seed: u64) {
    let x = rough_field(&lat, seed);
    let fast = power_spectrum(&lat, &x);
    let slow = direct_dft(&lat, &x);
    let scale = slow.iter().cloned().fold(0.0, f64::max);
    assert!(scale > 0.1, "the field has power: {scale}");
    for (q, (a, b)) in fast.iter().zip(&slow).enumerate() {
        assert!(
            (a - b).abs() <= 1e-11 * scale,
            "q = {q}: FFT {a} against direct {b}"
        );
    }
    // Parseval: the total power is the variance sum.
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let var: f64 = x.iter().map(|v| (v - mean).powi(2)).sum();
    let total: f64 = fast.iter().sum();
    assert!((total - var).abs() <= 1e-12 * var, "{total} against {var}");
}

#[test]
fn power_spectrum_matches_a_direct_dft_in_2d_even_and_odd() {
    assert_matches_direct_dft(
        Lattice {
            dim: 2,
            n: 16,
            side: 90.0,
        },
        7,
    );
    assert_matches_direct_dft(
        Lattice {
            dim: 2,
            n: 9,
            side: 13.0,
        },
        8,
    );
}

#[test]
fn power_spectrum_matches_a_direct_dft_in_3d() {
    assert_matches_direct_dft(
        Lattice {
            dim: 3,
            n: 6,
            side: 20.0,
        },
        9,
    );
    assert_matches_direct_dft(
        Lattice {
            dim: 3,
            n: 5,
            side: 7.0,
        },
        10,
    );
}

#[test]
fn a_cosine_mode_puts_n_a2_over_4_at_plus_and_minus_k() {
    // n = 16, L = 90, m = 3, a = 0.1: S = N a^2 / 4 = 256 * 0.01 / 4 = 0.64 at m = (+-3, 0).
    let lat = Lattice {
        dim: 2,
        n: 16,
        side: 90.0,
    };
    let (m, a) = (3usize, 0.1);
    let x: Vec<f64> = (0..lat.len())
        .map(|i| 0.5 + a * (2.0 * PI * m as f64 * lat.position(i)[0] / lat.side).cos())
        .collect();
    let power = power_spectrum(&lat, &x);
    for (q, &s) in power.iter().enumerate() {
        let c = lat.coords(q);
        let expected = if c[1] == 0 && (c[0] == m || c[0] == lat.n - m) {
            0.64
        } else {
            0.0
        };
        assert!((s - expected).abs() < 1e-13, "q = {q} {c:?}: {s}");
    }
    let sf = structure_factor(&lat, &x);
    // Shell 3 holds |m| in [2.5, 3.5): (+-2, +-2), (+-3, 0), (0, +-3), (+-3, +-1), (+-1, +-3).
    let shell = sf.shells[2];
    assert_eq!(shell.count, 16);
    assert!((shell.k - 2.0 * PI * 3.0 / 90.0).abs() < 1e-15);
    assert!((shell.s - 2.0 * 0.64 / 16.0).abs() < 1e-14, "{}", shell.s);
    for (k, other) in sf.shells.iter().enumerate().filter(|(k, _)| *k != 2) {
        assert!(other.s.abs() < 1e-25, "shell {}: {}", k + 1, other.s);
    }
    let mo = sf.moments.expect("a field with power");
    assert!((mo.l1() - 30.0).abs() < 1e-12, "L1 = {}", mo.l1());
    assert!((mo.l2() - 30.0).abs() < 1e-12, "L2 = {}", mo.l2());
}

#[test]
fn two_cosines_in_3d_give_their_weighted_moments() {
    // x = 0.5 + a cos(2 pi pz / L) + b cos(2 pi 2 px / L) on 6^3, L = 12: power N a^2 / 4
    // at m = (0, 0, +-1) and N b^2 / 4 at (+-2, 0, 0); with dk = 2 pi / L,
    // k1 = dk (a^2 + 2 b^2) / (a^2 + b^2), k2 = dk^2 (a^2 + 4 b^2) / (a^2 + b^2).
    let lat = Lattice {
        dim: 3,
        n: 6,
        side: 12.0,
    };
    let (a, b) = (0.1, 0.05);
    let x: Vec<f64> = (0..lat.len())
        .map(|i| {
            let p = lat.position(i);
            0.5 + a * (2.0 * PI * p[2] / lat.side).cos()
                + b * (2.0 * PI * 2.0 * p[0] / lat.side).cos()
        })
        .collect();
    let n_t = lat.len() as f64;
    let power = power_spectrum(&lat, &x);
    for (q, &s) in power.iter().enumerate() {
        let c = lat.coords(q);
        let expected = match c {
            [0, 0, 1] | [0, 0, 5] => n_t * a * a / 4.0,
            [2, 0, 0] | [4, 0, 0] => n_t * b * b / 4.0,
            _ => 0.0,
        };
        assert!(
            (s - expected).abs() < 1e-13,
            "{c:?}: {s} against {expected}"
        );
    }
    // |k| of a wavevector is that of its shortest alias: m = 5 is m = -1.
    assert!((wavenumber(&lat, lat.index([0, 0, 5])) - 2.0 * PI / 12.0).abs() < 1e-15);
    let dk = 2.0 * PI / 12.0;
    let mo = structure_factor(&lat, &x).moments.expect("power");
    let (a2, b2) = (a * a, b * b);
    let k1 = dk * (a2 + 2.0 * b2) / (a2 + b2);
    let k2 = dk * dk * (a2 + 4.0 * b2) / (a2 + b2);
    assert!((mo.k1 - k1).abs() < 1e-13 * k1, "{} against {k1}", mo.k1);
    assert!((mo.k2 - k2).abs() < 1e-13 * k2, "{} against {k2}", mo.k2);
    assert!((mo.l1() - 12.0 * (a2 + b2) / (a2 + 2.0 * b2)).abs() < 1e-12);
}

#[test]
fn the_3d_shells_sum_to_the_total_power() {
    let lat = Lattice {
        dim: 3,
        n: 8,
        side: 30.0,
    };
    let x = rough_field(&lat, 3);
    let sf = structure_factor(&lat, &x);
    // Every nonzero wavevector is in exactly one shell; the corner (4, 4, 4) has
    // |m| = 6.93, shell 7 = floor(sqrt(3) * 8 / 2).
    assert_eq!(sf.shells.iter().map(|s| s.count).sum::<usize>(), 511);
    let last = sf.shells.last().expect("shells");
    assert!((last.k - 7.0 * 2.0 * PI / 30.0).abs() < 1e-15, "{}", last.k);
    assert_eq!(sf.shells.len(), 7);
    let by_shell: f64 = sf.shells.iter().map(|s| s.s * s.count as f64).sum();
    let total: f64 = power_spectrum(&lat, &x).iter().sum();
    assert!((by_shell - total).abs() < 1e-12 * total);
}
