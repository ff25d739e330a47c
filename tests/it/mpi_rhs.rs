//! The distributed `dy/dt` and observables on 1 to 4 MPI ranks: each rank's rows are the
//! serial model's rows of its particles, and the reduced observables the serial ones, bit
//! for bit (2D with surface tension, Soret and a penalty bath, on a side 3 does not
//! divide; 3D on sides of 10, slabs, and of 7 and 5, which 4 ranks cut into 2 x 2
//! pencils), and a lattice too thin for any cut of the ranks is refused by name. The preconditioner's block sums of each rank's rows, from its
//! slab and halo alone, combined in rank order, are the serial lattice average to
//! round-off.

use crate::common::mpi::{asked_ranks, on_ranks};
use demix::distributed::SlabModel;
use demix::error::DistributedProblem;
use demix::newton::circulant::Precision;
use demix::newton::jacobian::{JacScratch, Stencil};
use demix::newton::slab_fft::SlabCirculant;
use demix::parallel::comm::World;
use demix::physics::initial::{initial_state, Energy, Initial};
use demix::physics::kernel::Lucy;
use demix::physics::lattice::Lattice;
use demix::physics::model::{HeldBath, Model};
use demix::physics::thermo::Fluid;
use demix::physics::{Params, Transport};

#[test]
fn distributed_rhs_equals_serial_rows_on_1_to_4_ranks() {
    for ranks in 1..=4 {
        on_ranks(ranks, module_path!(), "worker_rhs");
    }
}

#[test]
fn distributed_block_sums_are_the_serial_average_on_1_to_4_ranks() {
    for ranks in 1..=4 {
        on_ranks(ranks, module_path!(), "worker_block_sums");
    }
}

/// A scene of side `n` in `dim` dimensions with surface tension `q`, Soret, a penalty
/// bath on every seventh particle, and a state far from uniform in `x` and `T`.
fn case(dim: usize, n: usize, q: f64) -> (Params, Vec<f64>) {
    let lattice = Lattice {
        dim,
        n,
        side: 5.0 * n as f64,
    };
    let kernel = Lucy::new(dim, 2.5 * lattice.spacing());
    let n0 = 0.3;
    let fluid = Fluid::new(dim, n0, 1.0, 0.0, n0 * lattice.volume(), 0.06);
    let bath = HeldBath {
        name: "hot".into(),
        members: (0..lattice.len() as u32).step_by(7).collect(),
        target: 0.9,
        rate: 0.01,
        fixed: false,
    };
    let params = Params {
        lattice,
        kernel,
        fluid,
        transport: Transport {
            diffusion: 0.01,
            soret: 0.002,
            conductivity: 0.45,
        },
        surface_tension: q,
        baths: vec![bath],
    };
    let init = Initial {
        mass_fraction: 0.5,
        energy: Energy::Temperature(0.6),
        noise: 0.2,
        seed: 3,
        stripes: None,
    };
    let mut y = initial_state(&lattice, &fluid, &init, 1);
    // Temperatures varying from particle to particle, so heat flows too.
    for i in 0..lattice.len() {
        let t = 0.6 * (1.0 + 0.1 * ((i * 37 % 11) as f64 / 11.0 - 0.5));
        y[2 * i + 1] = fluid.energy(y[2 * i], t);
    }
    y[2 * lattice.len()] = 0.25;
    (params, y)
}

#[test]
#[ignore = "an MPI worker: run by distributed_rhs_equals_serial_rows_on_1_to_4_ranks"]
fn worker_rhs() {
    let w = World::from_environment().expect("an MPI world");
    assert_eq!(w.size(), asked_ranks());
    for (dim, n, q) in [
        (2, 17, 1.0),
        (2, 17, 0.0),
        (3, 10, 1.0),
        (3, 7, 1.0),
        (3, 5, 0.0),
    ] {
        if dim == 3 && n == 5 && w.size() == 3 {
            continue; // refused below
        }
        let (p, y) = case(dim, n, q);
        let serial = Model::new(&p);
        let mut dy = vec![0.0; serial.len()];
        serial
            .rhs(&y, &mut dy, &mut serial.scratch())
            .expect("physical");
        let mut slab = SlabModel::new(&w, &p).expect("thick enough blocks");
        // 4 ranks take pencils where slabs would be too thin (sides 7 and 5).
        let cut = *slab.blocks();
        assert_eq!(
            cut.is_pencils(),
            dim == 3 && n < 10 && w.size() == 4,
            "{cut:?}"
        );
        let mine = slab.slab_of(&y);
        let mut dmine = vec![f64::NAN; slab.len()];
        slab.rhs(&mine, &mut dmine).expect("physical");
        let mut want = cut.part_of(w.rank(), &dy[..2 * p.lattice.len()], 2);
        want.extend_from_slice(&dy[2 * p.lattice.len()..]);
        for (k, (a, b)) in dmine.iter().zip(&want).enumerate() {
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "dim {dim} n {n} q {q} rank {} entry {k}: {a:e} != {b:e}",
                w.rank()
            );
        }
        // The bath's heat row is the sum over members on every rank; nonzero here.
        assert!(want[want.len() - 1] != 0.0);
        // The observables, reduced per layer over the ranks, are the serial model's; and
        // those are the sums of the state computed here.
        let want = serial.observe(&y, &mut serial.scratch()).expect("physical");
        let got = slab.observe(&mine).expect("physical");
        for (name, a, b) in [
            ("entropy", got.entropy, want.entropy),
            ("energy", got.energy, want.energy),
            ("surface", got.surface_energy, want.surface_energy),
            ("mass", got.mass_a, want.mass_a),
            ("T mean", got.t_mean, want.t_mean),
            ("x max", got.x_max, want.x_max),
            ("mu total min", got.mu_total_min, want.mu_total_min),
            (
                "production",
                got.entropy_production,
                want.entropy_production,
            ),
        ] {
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "{name} dim {dim} q {q}: {a:e} {b:e}"
            );
        }
        let n_t = p.lattice.len();
        let mass: f64 = (0..n_t).map(|i| y[2 * i]).sum();
        let u: f64 = (0..n_t).map(|i| y[2 * i + 1]).sum();
        assert!((want.mass_a - mass).abs() < 1e-12 * mass);
        assert!((want.internal_energy - u).abs() < 1e-12 * u.abs());
        let x_max = (0..n_t).map(|i| y[2 * i]).fold(f64::MIN, f64::max);
        assert_eq!(want.x_max, x_max);
        assert_eq!(want.surface_energy > 0.0, q > 0.0);
        // The global state comes back whole on rank 0.
        let back = slab.gather(&mine);
        if w.is_root() {
            assert_eq!(back.as_deref(), Some(&y[..]));
        }

        // An unphysical particle on the last rank: every rank reports it, by global index.
        let mut bad = y.clone();
        let last = p.lattice.len() - 3;
        bad[2 * last] = 1.5;
        let mine = slab.slab_of(&bad);
        let e = slab.rhs(&mine, &mut dmine).expect_err("x > 1");
        assert_eq!((e.particle, e.x), (last, 1.5));
    }

    // Side 5 with a halo of 2 layers: 2 ranks at most in 2D; in 3D 2, or 4 as pencils.
    for (dim, max_ranks) in [(2, 2), (3, 4)] {
        let (p, _) = case(dim, 5, 1.0);
        let fits = w.size() <= 2 || (dim == 3 && w.size() == 4);
        match SlabModel::new(&w, &p) {
            Ok(_) => assert!(fits, "dim {dim} on {}", w.size()),
            Err(e) => {
                assert!(!fits, "dim {dim} on {}: {e}", w.size());
                assert_eq!(
                    e,
                    DistributedProblem::ThinSlab {
                        ranks: w.size(),
                        side: 5,
                        dim,
                        halo: 2,
                        max_ranks
                    }
                );
            }
        }
    }
    w.barrier();
}

#[test]
#[ignore = "an MPI worker: run by distributed_block_sums_are_the_serial_average_on_1_to_4_ranks"]
fn worker_block_sums() {
    let w = World::from_environment().expect("an MPI world");
    assert_eq!(w.size(), asked_ranks());
    for (dim, n, q) in [
        (2, 17, 1.0),
        (2, 17, 0.0),
        (3, 10, 1.0),
        (3, 7, 1.0),
        (3, 5, 0.0),
    ] {
        if dim == 3 && n == 5 && w.size() == 3 {
            continue; // refused below
        }
        let (p, y) = case(dim, n, q);
        // The serial average over the whole lattice, and its 2h slots with q > 0.
        let serial = Model::new(&p);
        let st = Stencil::new(&serial);
        assert_eq!(st.reaches_2h(), q > 0.0);
        let mut want = vec![[0.0; 4]; st.slots()];
        let mut s = JacScratch::averaging(&serial, &st);
        serial
            .averaged_blocks(&y, &st, &mut s, &mut want)
            .expect("physical");
        // Each rank's own rows from its slab and ghosts, combined in rank order.
        let mut slab = SlabModel::new(&w, &p).expect("thick enough blocks");
        let local_st = Stencil::new(slab.local());
        assert_eq!(local_st.offsets(), st.offsets());
        let mut ls = JacScratch::averaging_of_points(slab.local(), &local_st);
        let mut sums = vec![[f64::NAN; 4]; st.slots()];
        let mine = slab.slab_of(&y);
        slab.block_sums(&mine, &local_st, &mut ls, &mut sums)
            .expect("physical");
        let fft = SlabCirculant::new(&w, slab.blocks(), Precision::Double);
        let mut got = fft.combine_sums(&sums);
        slab.local().scale_block_sums(&mut got);
        let scale = want.iter().flatten().fold(0.0f64, |m, b| m.max(b.abs()));
        assert!(scale > 0.0);
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            for c in 0..4 {
                assert!(
                    (a[c] - b[c]).abs() <= 1e-13 * scale,
                    "dim {dim} q {q} rank {} slot {k}: {a:?} {b:?}",
                    w.rank()
                );
            }
        }
        // A slot beyond h is nonzero with surface tension (the 2h reach is there).
        if q > 0.0 {
            let far = (0..st.slots()).find(|&k| !st.is_full(k)).expect("2h slots");
            assert!(want[far].iter().any(|v| *v != 0.0));
        }
        // An unphysical particle on the last rank: every rank reports it, by global index.
        let mut bad = y.clone();
        let last = p.lattice.len() - 3;
        bad[2 * last] = 1.5;
        let e = slab
            .block_sums(&slab.slab_of(&bad), &local_st, &mut ls, &mut sums)
            .expect_err("x > 1");
        assert_eq!((e.particle, e.x), (last, 1.5));
    }
    w.barrier();
}
