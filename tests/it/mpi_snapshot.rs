//! Parallel npy snapshots on 1, 2 and 3 MPI ranks: each rank writes its slab of a field at
//! its offset, and the file is the serial writer's, byte for byte.

use crate::common::mpi::{asked_ranks, on_ranks};
use demix::io::snapshot::npy;
use demix::io::snapshot::Fields;
use demix::parallel::blocks::Blocks;
use demix::parallel::comm::World;
use demix::physics::lattice::Lattice;

#[test]
fn parallel_npy_snapshots_on_1_to_4_ranks() {
    for ranks in 1..=4 {
        on_ranks(ranks, module_path!(), "worker_parallel_npy");
    }
}

/// Channel `c` of particle `i`: distinct, irregular values.
fn value(i: usize, c: usize) -> f64 {
    ((i * 7 + c) as f64 * 0.731).sin() * 10f64.powi((i % 5) as i32 - 2)
}

#[test]
#[ignore = "an MPI worker: run by parallel_npy_snapshots_on_1_to_4_ranks under mpiexec"]
fn worker_parallel_npy() {
    let w = World::from_environment().expect("an MPI world");
    assert_eq!(w.size(), asked_ranks());
    // The ranks of one launch share their parent, the launcher's proxy.
    let dir = std::env::temp_dir().join(format!(
        "demix-parallel-npy-{}",
        std::os::unix::process::parent_id()
    ));
    if w.is_root() {
        std::fs::create_dir_all(&dir).unwrap();
    }
    w.barrier();
    // 2D with 5 channels on a side 3 does not divide; 3D with 4.
    for (dim, n, width) in [(2, 7, 5), (3, 5, 4)] {
        let lattice = Lattice {
            dim,
            n,
            side: n as f64,
        };
        // Slabs, and in 3D on an even number of ranks pencils (one run per row).
        let rows = if dim == 3 && w.size().is_multiple_of(2) {
            2
        } else {
            1
        };
        let cut = Blocks {
            n,
            dim,
            rows,
            layers: w.size() / rows,
        };
        let runs = cut.runs(w.rank());
        let values: Vec<f64> = (runs.iter().cloned().flatten())
            .flat_map(|i| (0..width).map(move |c| value(i, c)))
            .collect();
        let path = dir.join(format!("{dim}d.npy"));
        npy::write_parallel(&w, &path, &lattice, width, &runs, &values).unwrap();
        if w.is_root() {
            let whole = Fields {
                lattice,
                width,
                values: (0..lattice.len())
                    .flat_map(|i| (0..width).map(move |c| value(i, c)))
                    .collect(),
            };
            let serial = dir.join(format!("{dim}d-serial.npy"));
            npy::write(&serial, &whole).unwrap();
            assert_eq!(
                std::fs::read(&path).unwrap(),
                std::fs::read(&serial).unwrap(),
                "{dim}D on {} ranks",
                w.size()
            );
            assert!(!path.with_extension("npy.part").exists());
        }
        w.barrier();
    }
    // A directory that does not exist: every rank fails, and no file is left.
    let missing = dir.join("no-such-dir").join("0001.npy");
    let lattice = Lattice {
        dim: 2,
        n: 7,
        side: 7.0,
    };
    let runs = Blocks::slabs(7, 2, w.size()).runs(w.rank());
    let values = vec![1.0; 4 * runs[0].len()];
    let r = npy::write_parallel(&w, &missing, &lattice, 4, &runs, &values);
    assert!(r.is_err(), "rank {}: {r:?}", w.rank());
    assert!(!missing.exists());
    w.barrier();
    if w.is_root() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
