//! The Lucy kernel and the lattice (MODEL.md section 2).

mod common;

use demix::physics::kernel::Lucy;
use demix::physics::lattice::{Graph, Lattice};
use std::f64::consts::PI;

/// Composite Simpson rule on [0, h] with 2000 intervals.
fn simpson(h: f64, f: impl Fn(f64) -> f64) -> f64 {
    let n = 2000;
    let dx = h / n as f64;
    let mut s = f(0.0) + f(h);
    for k in 1..n {
        s += if k % 2 == 1 { 4.0 } else { 2.0 } * f(k as f64 * dx);
    }
    s * dx / 3.0
}

#[test]
fn w_integrates_to_one_in_2d_and_3d() {
    for h in [0.7, 3.0, 14.0625] {
        let k2 = Lucy::new(2, h);
        let i2 = simpson(h, |r| k2.w(r) * 2.0 * PI * r);
        assert!((i2 - 1.0).abs() < 1e-10, "2D integral of W = {i2}");
        let k3 = Lucy::new(3, h);
        let i3 = simpson(h, |r| k3.w(r) * 4.0 * PI * r * r);
        assert!((i3 - 1.0).abs() < 1e-10, "3D integral of W = {i3}");
    }
}

#[test]
fn f_is_minus_w_prime_over_r() {
    for dim in [2, 3] {
        let k = Lucy::new(dim, 2.0);
        for r in [0.05, 0.3, 0.9, 1.5, 1.99] {
            let e = 1e-6;
            let wp = (k.w(r + e) - k.w(r - e)) / (2.0 * e);
            let f = -wp / r;
            assert!(
                (k.f(r) - f).abs() < 1e-7 * k.f(0.0),
                "dim {dim}, r {r}: F = {}, -W'/r = {f}",
                k.f(r)
            );
        }
        assert_eq!(k.w(2.0), 0.0);
        assert_eq!(k.f(2.5), 0.0);
    }
}

#[test]
fn integral_of_f_matches_quadrature() {
    let h = 5.0;
    let k2 = Lucy::new(2, h);
    let q2 = simpson(h, |r| k2.f(r) * 2.0 * PI * r);
    assert!((k2.integral_f() - q2).abs() < 1e-10 * q2);
    assert!((k2.integral_f() - 10.0 / (h * h)).abs() < 1e-14);
    let k3 = Lucy::new(3, h);
    let q3 = simpson(h, |r| k3.f(r) * 4.0 * PI * r * r);
    assert!((k3.integral_f() - q3).abs() < 1e-10 * q3);
}

#[test]
fn neighbour_counts_at_overlap_2_5() {
    let l2 = Lattice {
        dim: 2,
        n: 16,
        side: 90.0,
    };
    let g2 = Graph::new(&l2, &Lucy::new(2, 2.5 * l2.spacing()));
    let l3 = Lattice {
        dim: 3,
        n: 8,
        side: 40.0,
    };
    let g3 = Graph::new(&l3, &Lucy::new(3, 2.5 * l3.spacing()));
    for i in 0..l2.len() {
        assert_eq!(g2.neighbours(i).len(), 20);
    }
    for i in 0..l3.len() {
        assert_eq!(g3.neighbours(i).len(), 80);
    }
}

#[test]
fn graph_is_symmetric_and_density_is_one_over_volume() {
    let lat = Lattice {
        dim: 2,
        n: 12,
        side: 60.0,
    };
    let g = Graph::new(&lat, &Lucy::new(2, 2.5 * lat.spacing()));
    for i in 0..g.len() {
        for (m, &j) in g.neighbours(i).iter().enumerate() {
            let j = j as usize;
            assert_ne!(i, j);
            // The pair seen from j sits at the opposite offset, with the same F and K.
            let back = g
                .neighbours(j)
                .iter()
                .position(|&b| b as usize == i)
                .expect("j lists i");
            assert_eq!(g.k()[m], g.k()[back]);
            assert_eq!(g.f()[m], g.f()[back]);
            // Each offset reaches a distinct particle.
            assert_eq!(
                g.neighbours(i).iter().filter(|&&b| b as usize == j).count(),
                1
            );
        }
    }
    // MODEL.md: the lattice sum of W agrees with 1/V to 0.03 % at s = 2.5.
    let dv = g.density() * lat.volume();
    assert!((dv - 1.0).abs() < 4e-4, "d V = {dv}");
}

#[test]
fn minimum_image_distances() {
    let lat = Lattice {
        dim: 2,
        n: 8,
        side: 16.0,
    };
    let i = lat.index([0, 0, 0]);
    let j = lat.index([-1, 0, 0]);
    assert_eq!(lat.coords(j), [7, 0, 0]);
    let g = Graph::new(&lat, &Lucy::new(2, 2.5 * lat.spacing()));
    assert!(g.neighbours(i).contains(&(j as u32)));
}
