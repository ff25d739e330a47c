//! The lattice stencil's right-hand side is the neighbour list's, to the bit, in every
//! instruction set the processor has: every term combination, 2D and 3D, rows shorter and
//! longer than the stencil's block of 128, the 2D sums' pairs of rows computed once (at two
//! kernel reaches), baths, and the unphysical state's error.

use crate::common::scene;
use demix::integrate::rk4::Rk4;
use demix::physics::model::{Model, Terms};
use demix::physics::simd::InstructionSet;

/// A state far from uniform: the initial noise, and each `U` moved by a few percent.
fn rough_state(model: &Model, sc: &demix::scene::ValidScene) -> Vec<f64> {
    let mut y = sc.initial_state();
    let mut z: u64 = 0x9e37_79b9_7f4a_7c15;
    for i in 0..model.particles() {
        z = z.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
        let u = (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        y[2 * i + 1] *= 1.0 + 0.06 * u;
    }
    y
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The stencil's and the list's `dy/dt` of `model` at a rough state, bit for bit, in every
/// instruction set the processor has (scalar, AVX2, AVX-512).
fn assert_same_bits(model: Model, sc: &demix::scene::ValidScene) {
    assert!(model.uses_stencil(), "the serial model sums by the stencil");
    assert_eq!(model.instruction_set(), Some(InstructionSet::detect()));
    let list = model.clone().by_neighbour_list();
    assert!(!list.uses_stencil());
    let y = rough_state(&model, sc);
    let mut b = vec![0.0; y.len()];
    list.rhs(&y, &mut b, &mut list.scratch()).unwrap();
    assert!(b.iter().any(|v| *v != 0.0), "a nontrivial dy/dt");
    for set in InstructionSet::available() {
        let m = model.clone().with_instruction_set(set).expect("available");
        assert_eq!(m.instruction_set(), Some(set));
        let mut a = vec![0.0; y.len()];
        m.rhs(&y, &mut a, &mut m.scratch()).unwrap();
        assert_eq!(bits(&a), bits(&b), "{:?} in {set:?}", model.terms());
    }
}

const GENERAL: Terms = Terms {
    surface_tension: true,
    soret: true,
};

#[test]
fn every_term_combination_in_2d_gives_the_lists_bits() {
    for (set, n) in [
        (&["initial.noise=0.3"][..], 16),
        (&["initial.noise=0.3", "surface_tension=0.7"], 16),
        (&["initial.noise=0.3", "transport.soret=0.05"], 16),
        // Rows of 70 and 130: one block of 128 and a remainder, and two and four bands of
        // the ring path (the last of 130 shorter); an odd side; a wider kernel (reach 3,
        // 36 offsets), whose pairs of rows apart are computed once too.
        (
            &[
                "initial.noise=0.3",
                "surface_tension=0.7",
                "transport.soret=0.05",
            ],
            70,
        ),
        (&["initial.noise=0.3", "surface_tension=0.3"], 130),
        (&["initial.noise=0.3"], 17),
        (
            &[
                "initial.noise=0.3",
                "surface_tension=0.5",
                "lattice.overlap=3.4",
            ],
            100,
        ),
    ] {
        let side = format!("lattice.particles_per_side={n}");
        let bx = format!("lattice.box={}", 90.0 * n as f64 / 16.0);
        let mut all = vec![side.as_str(), bx.as_str()];
        all.extend_from_slice(set);
        let sc = scene(&all);
        assert_same_bits(sc.model(), &sc);
        assert_same_bits(Model::with_terms(&sc.physics(), GENERAL), &sc);
    }
}

/// 3D sums by a ring of layers: one band (9 a side), or two of 17 and 16 layers (33 a
/// side: bands of at least 8 r = 16 layers), each making its first 2 r layers again.
#[test]
fn three_d_lattices_give_the_lists_bits() {
    for (set, n) in [
        (&["initial.noise=0.3"][..], 9),
        (&["initial.noise=0.3", "surface_tension=0.5"], 9),
        (&["initial.noise=0.3", "surface_tension=0.5"], 33),
        (&["initial.noise=0.3", "transport.soret=0.05"], 33),
    ] {
        let side = format!("lattice.particles_per_side={n}");
        let bx = format!("lattice.box={}", 5.625 * n as f64);
        let mut all = vec!["lattice.dim=3", side.as_str(), bx.as_str()];
        all.extend_from_slice(set);
        let sc = scene(&all);
        assert_same_bits(sc.model(), &sc);
        assert_same_bits(Model::with_terms(&sc.physics(), GENERAL), &sc);
    }
}

#[test]
fn baths_read_the_stencils_temperatures() {
    let sc = scene(&[
        r#"baths=[
            {"name": "cold", "shape": {"line": {"orientation": "horizontal", "at": 45}}, "temperature": 0.5, "rate": 10},
            {"name": "hot", "shape": {"point": {"position": [0, 0]}}, "temperature": 1.3, "rate": 10}]"#,
        "initial.noise=0.3",
        "surface_tension=1",
    ]);
    let model = sc.model();
    assert_eq!(model.baths().len(), 2);
    assert_same_bits(model, &sc);
    // In 3D, where the sums run by layers.
    let sc = scene(&[
        "lattice.dim=3",
        "lattice.particles_per_side=9",
        "lattice.box=50.625",
        r#"baths=[{"name": "hot", "shape": {"point": {"position": [0, 0, 0]}}, "temperature": 1.3, "rate": 10}]"#,
        "initial.noise=0.3",
        "surface_tension=1",
    ]);
    let model = sc.model();
    assert_eq!(model.baths().len(), 1);
    assert!(!model.baths()[0].members.is_empty());
    assert_same_bits(model, &sc);
}

#[test]
fn an_rk4_run_by_the_stencil_is_the_lists_run() {
    let sc = scene(&["initial.noise=0.05", "surface_tension=1"]);
    let model = sc.model();
    let list = model.clone().by_neighbour_list();
    let mut ya = sc.initial_state();
    let mut yb = ya.clone();
    Rk4::new(&model, 0.5)
        .advance(&model, &mut ya, 0.0, 200.0)
        .unwrap();
    Rk4::new(&list, 0.5)
        .advance(&list, &mut yb, 0.0, 200.0)
        .unwrap();
    assert_ne!(bits(&ya), bits(&sc.initial_state()), "the state moved");
    assert_eq!(bits(&ya), bits(&yb));
}

#[test]
fn an_unphysical_state_names_the_lists_particle() {
    let sc = scene(&["initial.noise=0.3", "surface_tension=0.7"]);
    let model = sc.model();
    let list = model.clone().by_neighbour_list();
    let mut y = sc.initial_state();
    // Two bad particles: the lowest index is the one named, whichever row saw one first.
    y[2 * 200] = 1.2;
    y[2 * 37 + 1] = -5.0;
    let mut dy = vec![0.0; y.len()];
    let a = model.rhs(&y, &mut dy, &mut model.scratch()).unwrap_err();
    let b = list.rhs(&y, &mut dy, &mut list.scratch()).unwrap_err();
    assert_eq!((a.particle, a.x.to_bits()), (b.particle, b.x.to_bits()));
    assert_eq!(a.particle, 37);
}
