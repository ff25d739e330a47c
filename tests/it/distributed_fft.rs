//! The distributed FFT block-circulant preconditioner on 1, 2, 3 and 4 MPI ranks against
//! the serial `Circulant`: random blocks on 2D and 3D lattices whose side 3 does not
//! divide (odd and even), on every cut of the ranks (slabs; in 3D every pencil grid,
//! `2 x 2` on 4 ranks among them), and the averaged blocks of a model summed per rank.

use crate::common::mpi::{asked_ranks, on_ranks};
use crate::common::scene;
use demix::newton::circulant::{Circulant, FftPreconditioner, Precision};
use demix::newton::jacobian::JacScratch;
use demix::newton::pattern::Stencil;
use demix::newton::slab_fft::SlabCirculant;
use demix::parallel::blocks::Blocks;
use demix::parallel::comm::World;
use demix::physics::lattice::Offset;

/// `n` pseudo-random numbers in [-1, 1) from `seed`.
fn random(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        })
        .collect()
}

/// Random 2x2 blocks at every offset within 2 along each axis, small enough that
/// `I - gamma S(k)` is well conditioned for `gamma <= 1`.
fn stencil(dim: usize, seed: u64) -> (Vec<Offset>, Vec<[f64; 4]>) {
    let reach = |d: usize| if d < dim { -2..=2 } else { 0..=0 };
    let mut offsets = Vec::new();
    for dz in reach(2) {
        for dy in reach(1) {
            for dx in reach(0) {
                offsets.push(Offset::new(dx, dy, dz));
            }
        }
    }
    let v = random(4 * offsets.len(), seed);
    let scale = 0.5 / offsets.len() as f64;
    let blocks = v
        .chunks_exact(4)
        .map(|b| [b[0] * scale, b[1] * scale, b[2] * scale, b[3] * scale])
        .collect();
    (offsets, blocks)
}

/// The largest difference of `a` from `b`, relative to `b`'s largest entry.
fn relative(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    worst / scale
}

#[test]
fn distributed_preconditioner_solves_as_the_serial_one_on_1_to_4_ranks() {
    for ranks in 1..=4 {
        on_ranks(ranks, module_path!(), "worker_slab_fft");
    }
}

#[test]
#[ignore = "an MPI worker: run by distributed_preconditioner_solves_as_the_serial_one_on_1_to_4_ranks"]
fn worker_slab_fft() {
    let world = World::from_environment().expect("an MPI world");
    let p = world.size();
    assert_eq!(p, asked_ranks(), "a different MPI than the build's");
    for (n, dim) in [(10usize, 2usize), (7, 2), (8, 3), (5, 3)] {
        let (offsets, blocks) = stencil(dim, 7 * n as u64 + dim as u64);
        let len = n.pow(dim as u32);
        // Two bath heats after the lattice's unknowns: copied by both.
        let r = random(2 * len + 2, 3 + n as u64);
        for (precision, tol) in [(Precision::Double, 1e-12), (Precision::Single, 2e-6)] {
            let mut serial = Circulant::new(n, dim, precision);
            serial.set_blocks(&offsets, &blocks);
            serial.set_gamma(0.8);
            let mut want = vec![0.0; r.len()];
            serial.solve(&r, &mut want);

            // Slabs, and in 3D every grid rows x layers of the ranks (rows > 1: pencils).
            let grids = (1..=p).filter(|&rows| p.is_multiple_of(rows) && (dim == 3 || rows == 1));
            for rows in grids {
                let cut = Blocks {
                    n,
                    dim,
                    rows,
                    layers: p / rows,
                };
                let mut slab = SlabCirculant::new(&world, &cut, precision);
                slab.set_blocks(&offsets, &blocks);
                slab.set_gamma(0.8);
                assert_eq!(slab.singular_modes, serial.singular_modes);
                let mut local = cut.part_of(world.rank(), &r[..2 * len], 2);
                local.extend_from_slice(&[7.0, 8.0]);
                let mut out = vec![0.0; local.len()];
                slab.solve(&local, &mut out);
                assert_eq!(&out[out.len() - 2..], &[7.0, 8.0], "heats copied");
                out.truncate(out.len() - 2);
                let all = cut.to_global(&world.all_gather_varcount(&out).concat(), 2);
                assert_eq!(all.len(), 2 * len);
                let e = relative(&all, &want[..2 * len]);
                let what = format!("{n}^{dim}, {precision:?}, {rows} x {} ranks", p / rows);
                eprintln!("{what}: {e:e}");
                assert!(e < tol, "{what}: {e:e}");
                if precision == Precision::Single {
                    // The conserved mode exact: the means of x and U as the serial ones.
                    let mean =
                        |v: &[f64], q: usize| v.iter().skip(q).step_by(2).sum::<f64>() / len as f64;
                    for q in 0..2 {
                        let (a, b) = (mean(&all, q), mean(&want[..2 * len], q));
                        assert!(
                            (a - b).abs() < 1e-12 * b.abs().max(1e-3),
                            "mean {q}: {a} {b}"
                        );
                    }
                }
            }
        }
    }

    // A model's averaged blocks, summed per rank over its own particles and combined, give
    // the serial average and the same solve.
    let sc = scene(&["lattice.particles_per_side=10", "surface_tension=1"]);
    let model = sc.model();
    let y = sc.initial_state();
    let mut pre = FftPreconditioner::new(&model);
    pre.set_up(&model, &y, 50.0).expect("set up");
    let st = Stencil::new(&model);
    let mut scratch = JacScratch::averaging(&model, &st);
    let cut = Blocks::slabs(10, 2, p);
    let mut slab = SlabCirculant::new(&world, &cut, Precision::Double);
    let mut sums = vec![[0.0; 4]; st.slots()];
    let mine = cut.runs(world.rank()).remove(0);
    model
        .block_sums(&y, &st, &mut scratch, mine.clone(), &mut sums)
        .expect("block sums");
    let mut avg = slab.combine_sums(&sums);
    model.scale_block_sums(&mut avg);
    // To round-off of the largest entry (some entries are sums that cancel to 1e-7 of
    // it: their own relative round-off is larger).
    let scale = pre
        .blocks()
        .iter()
        .flatten()
        .fold(0.0f64, |m, b| m.max(b.abs()));
    for (a, b) in avg.iter().zip(pre.blocks()) {
        for q in 0..4 {
            assert!((a[q] - b[q]).abs() <= 1e-14 * scale, "{a:?} {b:?}");
        }
    }
    slab.set_blocks(st.offsets(), &avg);
    slab.set_gamma(50.0);
    let r = random(y.len(), 99);
    let mut want = vec![0.0; y.len()];
    pre.solve(&r, &mut want);
    let local = r[2 * mine.start..2 * mine.end].to_vec();
    let mut out = vec![0.0; local.len()];
    slab.solve(&local, &mut out);
    let all = world.all_gather_varcount(&out).concat();
    let e = relative(&all, &want[..all.len()]);
    assert!(e < 1e-12, "model blocks on {p} ranks: {e:e}");
    world.barrier();
}
