//! Interface density and domain counts against hand-built fields whose answers are known
//! by construction: stripes (wrapping or not), disks cut by the periodic boundary, corner
//! contacts, checkerboards, and 3D slabs.

use demix::physics::domains::{count_domains, interface_density, Coarsening};
use demix::physics::lattice::Lattice;
use demix::physics::thermo::Fluid;

const A: f64 = 0.95;
const B: f64 = 0.05;

fn lattice(dim: usize, n: usize) -> Lattice {
    Lattice {
        dim,
        n,
        side: n as f64,
    }
}

/// The field with `A` where `rich(coords)` and `B` elsewhere.
fn field(lat: &Lattice, rich: impl Fn(&[usize]) -> bool) -> Vec<f64> {
    (0..lat.len())
        .map(|j| {
            if rich(&lat.coords(j)[..lat.dim]) {
                A
            } else {
                B
            }
        })
        .collect()
}

/// The particle fluid of the paper's runs in `dim` dimensions (`n0 = 0.3`, `N0 = 9.49`, symmetric).
fn fluid(dim: usize) -> Fluid {
    Fluid::new(dim, 0.3, 1.0, 0.0, 9.49, 1.0)
}

#[test]
fn stripes_are_one_domain_each_and_one_across_the_boundary() {
    let lat = lattice(2, 32);
    // Four A-rich bands of 4 rows (rows 0-3, 8-11, 16-19, 24-27): each wraps in x.
    let bands = field(&lat, |c| (c[1] / 4) % 2 == 0);
    assert_eq!(count_domains(&lat, &bands), 4);
    // Rows 30, 31, 0, 1 are one band through the boundary, and rows 10-13 another.
    let wrapped = field(&lat, |c| matches!(c[1], 30 | 31 | 0 | 1 | 10..=13));
    assert_eq!(count_domains(&lat, &wrapped), 2);
    // Vertical bands: the same count along the other axis.
    let columns = field(&lat, |c| (c[0] / 8) % 2 == 1);
    assert_eq!(count_domains(&lat, &columns), 2);
}

#[test]
fn disks_cut_by_the_boundary_are_whole_domains() {
    let lat = lattice(2, 40);
    let n = lat.n as i64;
    // Periodic distance between lattice coordinates along one axis.
    let d = |a: usize, b: i64| {
        let r = (a as i64 - b).rem_euclid(n);
        r.min(n - r)
    };
    // Three disks of radius 4: one centred on the corner (cut into four pieces by the
    // boundaries), one on an edge, one inside.
    let centres = [(0, 0), (20, 0), (20, 20)];
    let x = field(&lat, |c| {
        centres
            .iter()
            .any(|&(cx, cy)| d(c[0], cx).pow(2) + d(c[1], cy).pow(2) <= 16)
    });
    assert_eq!(count_domains(&lat, &x), 3);
}

#[test]
fn corner_contacts_do_not_connect_and_a_checkerboard_is_all_singletons() {
    let lat = lattice(2, 8);
    // Two 2x2 squares touching at one corner only.
    let x = field(&lat, |c| {
        (c[0] < 2 && c[1] < 2) || ((2..4).contains(&c[0]) && (2..4).contains(&c[1]))
    });
    assert_eq!(count_domains(&lat, &x), 2);
    let board = field(&lat, |c| (c[0] + c[1]) % 2 == 0);
    assert_eq!(count_domains(&lat, &board), 32);
    assert_eq!(count_domains(&lat, &[B; 64]), 0);
    assert_eq!(count_domains(&lat, &[A; 64]), 1);
    // Exactly 1/2 is not A-rich.
    assert_eq!(count_domains(&lat, &[0.5; 64]), 0);
}

#[test]
fn three_d_slabs_rods_and_a_checkerboard() {
    let lat = lattice(3, 12);
    // Slabs normal to z: planes z in 0..3 and 6..9, each wrapping in x and y.
    let slabs = field(&lat, |c| (c[2] / 3) % 2 == 0);
    assert_eq!(count_domains(&lat, &slabs), 2);
    // Rods along x through (y, z) in {1, 7}^2: four rods.
    let rods = field(&lat, |c| [1, 7].contains(&c[1]) && [1, 7].contains(&c[2]));
    assert_eq!(count_domains(&lat, &rods), 4);
    let board = field(&lat, |c| (c[0] + c[1] + c[2]) % 2 == 0);
    assert_eq!(count_domains(&lat, &board), 12 * 12 * 12 / 2);
}

#[test]
fn the_interface_density_counts_the_middle_half_of_the_gap() {
    let fl = fluid(2);
    let t = 0.6;
    let (xd, xl) = fl.coexistence(t).expect("below T_c");
    let q = 0.25 * (xl - xd);
    // 10 particles: 3 clearly inside the middle half, 2 just inside its edges, 2 just
    // outside them, 3 in the bulk phases.
    let eps = 1e-9;
    let x = [
        0.5,
        0.5 + 0.5 * q,
        0.5 - 0.5 * q,
        0.5 + q - eps,
        0.5 - q + eps,
        0.5 + q + eps,
        0.5 - q - eps,
        xl,
        xd,
        0.999,
    ];
    assert_eq!(interface_density(&fl, &x, t), Some(0.5));
    // No gap at or above T_c: no interface density, and no domains either.
    assert_eq!(interface_density(&fl, &x, 1.0), None);
    assert_eq!(interface_density(&fl, &x, 1.3), None);
    let lat = lattice(2, 4);
    let field = vec![0.7; 16];
    let above = Coarsening::of(&lat, &fl, &field, 1.2);
    assert_eq!((above.interface_density, above.domains), (None, None));
    let below = Coarsening::of(&lat, &fl, &field, 0.6);
    assert_eq!(below.domains, Some(1));
    assert_eq!(below.moments(), None, "a uniform field has no moments");
}

#[test]
fn a_sharp_stripe_pattern_has_the_interface_of_its_walls() {
    // Bands of 8 rows with a two-row wall of x = 1/2 on each side of every band:
    // 4 of every 16 rows lie in the middle of the gap.
    let fl = fluid(2);
    let lat = lattice(2, 32);
    let x: Vec<f64> = (0..lat.len())
        .map(|j| match lat.coords(j)[1] % 16 {
            0..=5 => A,
            6 | 7 | 14 | 15 => 0.5,
            _ => B,
        })
        .collect();
    assert_eq!(interface_density(&fl, &x, 0.6), Some(0.25));
    assert_eq!(count_domains(&lat, &x), 2);
}
