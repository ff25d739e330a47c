use super::parts::{offsets_within, PairScheme};
use super::*;

#[test]
fn neighbour_counts_are_the_lattice_stencils() {
    // s = 2.5: 20 neighbours in 2D, 80 in 3D (MODEL.md section 2).
    assert_eq!(offsets_within(2, 64, 2.5), 20);
    assert_eq!(offsets_within(3, 64, 2.5), 80);
    // A lattice smaller than the stencil aliases: at most N - 1.
    assert_eq!(offsets_within(2, 3, 2.5), 8);
}

fn scene(sets: &[&str]) -> ValidScene {
    let text = crate::scene::load_text("quickstart").unwrap();
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    crate::scene::parse(&text, &sets)
        .unwrap()
        .validate()
        .unwrap()
}

const RK4_64: &[&str] = &[
    "lattice.particles_per_side=64",
    "lattice.box=360",
    "solver.method=rk4",
    "solver.dt=10",
];

#[test]
fn a_serial_rk4_run_counts_model_copies_stages_outputs_and_the_process() {
    let e = MemoryEstimate::of(&scene(RK4_64));
    // Per particle: y, dy (32), a 2D stencil cell (20) and its kept pair terms (40), 20
    // neighbours (80), three copies of the state (48); 5 stage pairs (80); the driver's
    // scratch (64), the observables' transforms (32) and 5 snapshot channels and their
    // encoding (q > 0: 80). A uniform start: no power iteration.
    let n = 64 * 64;
    assert_eq!(e.particles, n);
    assert_eq!(e.neighbours, 20);
    assert_eq!(e.model_bytes, 220 * n);
    assert_eq!(e.integrator_bytes, 80 * n);
    assert_eq!(e.output_bytes, 176 * n);
    assert!(e.fixed_bytes >= 16 << 20);
    assert_eq!(e.total_bytes, 476 * n + e.fixed_bytes);
    assert_eq!(e.on_machine(2), 2 * e.total_bytes);
}

#[test]
fn a_distributed_rank_holds_its_slab_and_ghosts_and_rank_0_the_whole_state() {
    let sc = scene(RK4_64);
    let n = 64 * 64;
    // h = 2.5 spacings: 2 ghost layers each side; 3 ranks: slabs of at most 22 rows.
    let e = MemoryEstimate::distributed(&sc, 3);
    let (owned, ext) = (22 * 64, 26 * 64);
    // Own: y, dy, graph, the observables' transforms; extended: the state, the points
    // and the halo's buffers.
    assert_eq!(e.model_bytes, (32 + 80 + 32) * owned + (16 + 64 + 32) * ext);
    assert_eq!(e.integrator_bytes, 80 * owned);
    assert_eq!(e.newton_bytes, 0);
    assert!(e.fixed_bytes >= 28 << 20);
    assert_eq!(
        e.total_bytes,
        e.model_bytes + e.integrator_bytes + e.fixed_bytes
    );
    // Rank 0's whole state with its copies and a snapshot's 5 channels.
    assert_eq!(e.root_bytes, (48 + 40) * n);
    // Every rank here: three slabs and rank 0's state; one of three: its slab alone.
    assert_eq!(e.on_machine(3), 3 * e.total_bytes + e.root_bytes);
    assert_eq!(e.on_machine(1), e.total_bytes);
    // A rank's arrays shrink with the ranks.
    let arrays = |e: &MemoryEstimate| e.total_bytes - e.fixed_bytes;
    let serial = MemoryEstimate::of(&sc);
    assert!(3 * arrays(&e) < arrays(&serial));
    assert!(arrays(&MemoryEstimate::distributed(&sc, 4)) < arrays(&e));
}

#[test]
fn cvode_gmres_fft_counts_its_history_every_krylov_vector_its_problem_and_its_set_up() {
    let mut sets = RK4_64[..2].to_vec();
    sets.extend(["solver.method=cvode", "solver.linear=gmres_fft"]);
    let sc = scene(&sets);
    let e = MemoryEstimate::of(&sc);
    let n = 64 * 64;
    let sv = &sc.scene().solver;
    let cvode = (sv.max_order as u64 + 9) * 16;
    let krylov = (sv.krylov_dim as u64 + 3) * 16;
    // Every Krylov vector and SPGMR's two; the problem's copy of the graph (80) and its
    // scratch (60).
    assert_eq!(e.integrator_bytes, (cvode + krylov + 80 + 60) * n);
    // The inverse symbols and transforms (32), the set-up's points (64) and derivatives (96).
    assert_eq!(e.newton_bytes, (32 + 64 + 96) * n);
    // Distributed on 2: the set-up's derivatives on owned and ghost particles, the
    // transposes' buffers (64).
    let d = MemoryEstimate::distributed(&sc, 2);
    let (owned, ext) = (32 * 64, 36 * 64);
    assert_eq!(d.newton_bytes, 32 * owned + 96 * ext);
    assert_eq!(d.integrator_bytes, (cvode + krylov + 32 + 64) * owned);
}

#[test]
fn the_lu_fill_grows_with_the_side_and_the_reach_and_never_passes_a_dense_lu() {
    // 2D: about reach n entries a particle; 3D: reach n^2.
    assert!(lu_fill(2, 64, 5.0) > lu_fill(2, 64, 2.5));
    assert!(lu_fill(2, 128, 2.5) > lu_fill(2, 64, 2.5));
    assert_eq!(lu_fill(2, 64, 2.5), 1150 * 64);
    assert_eq!(lu_fill(3, 16, 2.5), 280 * 3 * 256);
    // Some 30 reaches wide and on, the logarithm of the side: between 1.0 and 1.1 times
    // the fills measured (bytes a particle, the runs' peaks less their other arrays) at
    // 256^2 and 384^2 for reach 2.5 and 192^2 for reach 5, far below the first law's 294,
    // 442 and 412 kB; and growing on past the sides measured.
    assert!(lu_fill(2, 1024, 2.5) > lu_fill(2, 384, 2.5) * 5 / 4);
    let measured = [
        (256, 2.5, 89_000.0),
        (384, 2.5, 96_300.0),
        (192, 5.0, 218_700.0),
    ];
    for (n, reach, measured) in measured {
        let r = lu_fill(2, n, reach) as f64 / measured;
        assert!((1.0..1.1).contains(&r), "{n}^2, reach {reach}: {r}");
    }
    // A lattice smaller than the stencil: the dense LU's 2N x 2N entries, 24 bytes each.
    assert_eq!(lu_fill(3, 4, 5.0), 4 * 64 * 24);
}

#[test]
fn the_samplers_count_neither_an_integrator_nor_newton_systems() {
    let mut sets = RK4_64[..2].to_vec();
    sets.push("fluctuations.k_B=1");
    let sc = scene(&sets);
    let (iso, semi) = (
        MemoryEstimate::sampler(&sc, false),
        MemoryEstimate::sampler(&sc, true),
    );
    assert_eq!((iso.newton_bytes, semi.newton_bytes), (0, 0));
    // The semigrand sampler holds the graph and its fields, no dy/dt or stencil.
    let n = 64 * 64;
    assert_eq!(semi.total_bytes - semi.fixed_bytes, (80 + 32 + 32 + 32) * n);
    assert!(semi.total_bytes < iso.total_bytes);
}

#[test]
fn a_wider_kernel_costs_its_neighbours_in_the_graph_and_the_stencil() {
    let mut sets = RK4_64.to_vec();
    sets.push("lattice.overlap=6");
    let wide = MemoryEstimate::of(&scene(&sets));
    let narrow = MemoryEstimate::of(&scene(RK4_64));
    // A u32 in the graph and the stencil's kept terms per neighbour.
    let extra = (4 + 2) * (wide.neighbours - narrow.neighbours) * 64 * 64;
    assert!(wide.neighbours > 100);
    assert_eq!(wide.total_bytes - narrow.total_bytes, extra);
}

#[test]
fn the_pair_scheme_counts_its_partition_a_colour_and_a_copy_per_worker_and_no_rates() {
    // 64^2 at h = 2.5: the offsets reach 2 spacings, so blocks of 8 (at least 4 r) a side,
    // 8 along an axis, in 4 colours of 16, as the scheme cuts them.
    let mut sets = RK4_64[..2].to_vec();
    sets.extend(["fluctuations.k_B=1", "solver.method=metropolis_pairs"]);
    let sc = scene(&sets);
    let steps = crate::integrate::stochastic::PairSteps::new(&sc.model(), 1.0, sc.thermal(), 0);
    assert_eq!(steps.partition(), (8, 4));
    let p = PairScheme::of(2, 64, (2.5, 20), 3);
    // Each of the 64 blocks may write itself and 2 beyond: 12^2 u32.
    assert_eq!(p.lists, 64 * 144 * 4);
    // A colour's 16 blocks' moved values (2 f64 a particle written) and 4 counts each.
    assert_eq!(p.colour, 16 * (144 * 16 + 4 * 8));
    // Three workers, a copy each: the block and 4 around it (16^2 particles of 148
    // bytes), the 20 offsets and 64 anchors (8 bytes each).
    assert_eq!(p.copies, 3 * (256 * 148 + 8 * (20 + 64)));
    // More workers than a colour's blocks: a copy per block.
    let many = PairScheme::of(2, 64, (2.5, 20), 64);
    assert_eq!(many.copies, 16 * (256 * 148 + 8 * 84));
    // Too small for two blocks a side: one copy of the whole lattice, in place.
    let whole = PairScheme::of(2, 12, (2.5, 20), 4);
    assert_eq!((whole.lists, whole.colour, whole.copies), (0, 0, 144 * 148));
    // The scheme holds no dy/dt: the model one state less than Euler-Maruyama's.
    let mut em = sets[..3].to_vec();
    em.push("solver.method=euler_maruyama");
    let (pairs, em) = (MemoryEstimate::of(&sc), MemoryEstimate::of(&scene(&em)));
    assert_eq!(pairs.model_bytes + 16 * 64 * 64, em.model_bytes);
}
