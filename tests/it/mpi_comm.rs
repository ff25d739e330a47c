//! The communicator's collectives on 1, 2 and 3 MPI ranks, against what each must give,
//! computed here from the ranks' known contributions.

use crate::common::mpi::{asked_ranks, on_ranks};
use demix::parallel::blocks::Blocks;
use demix::parallel::comm::World;

#[test]
fn collectives_on_1_2_and_3_ranks() {
    for ranks in 1..=3 {
        on_ranks(ranks, module_path!(), "worker_collectives");
    }
}

/// Rank `r`'s `k`-th contribution.
fn value(r: usize, k: usize) -> f64 {
    (100 * r + k) as f64 + 0.25
}

#[test]
#[ignore = "an MPI worker: run by collectives_on_1_2_and_3_ranks under mpiexec"]
fn worker_collectives() {
    let w = World::from_environment().expect("an MPI world");
    let (r, n) = (w.rank(), w.size());
    assert!(w.is_mpi());
    assert_eq!(
        n,
        asked_ranks(),
        "the launcher started singletons: a different MPI than the build's"
    );

    // Gathers in rank order.
    let all = w.all_gather(&[value(r, 0), value(r, 1)]);
    let want: Vec<f64> = (0..n).flat_map(|q| [value(q, 0), value(q, 1)]).collect();
    assert_eq!(all, want);
    let var = w.all_gather_varcount(&(0..=r).map(|k| value(r, k)).collect::<Vec<_>>());
    for (q, part) in var.iter().enumerate() {
        assert_eq!(part, &(0..=q).map(|k| value(q, k)).collect::<Vec<_>>());
    }
    let sum = (0..n).map(|q| value(q, 0)).fold(0.0, |a, b| a + b);
    assert_eq!(w.all_sum(value(r, 0)), sum);
    assert_eq!(w.all_max(value(r, 0)), value(n - 1, 0));
    assert!(w.any(r == n - 1));
    assert!(!w.any(false));

    // The ring swap: send to the next rank, receive from the one before.
    let s = Blocks::slabs(7, 2, n);
    let (prev, next) = s.layer_neighbours(r);
    let mut got = [0.0; 3];
    w.send_receive(&[value(r, 0); 3], next, &mut got, prev);
    assert_eq!(got, [value(prev, 0); 3]);
    let t = w.traffic();
    assert_eq!((t.halo_messages, t.halo_values), (1, 3));
    // The swap's wall time is counted, and only the swap's.
    assert!(t.halo_s > 0.0 && t.transpose_s == 0.0, "{t:?}");

    // All-to-all: rank r sends q + 1 copies of value(r, q) to rank q.
    let send_counts: Vec<usize> = (0..n).map(|q| q + 1).collect();
    let send: Vec<f64> = (0..n).flat_map(|q| vec![value(r, q); q + 1]).collect();
    let recv_counts = vec![r + 1; n];
    let mut recv = vec![0.0; n * (r + 1)];
    w.all_to_all(&send, &send_counts, &mut recv, &recv_counts);
    let want: Vec<f64> = (0..n).flat_map(|q| vec![value(q, r); r + 1]).collect();
    assert_eq!(recv, want);
    // Sent to the others: q + 1 values to each rank q but this one.
    let sent: usize = (0..n).filter(|&q| q != r).map(|q| q + 1).sum();
    let t = w.traffic();
    assert_eq!(t.transpose_values, sent as u64);
    assert!(t.transpose_s > 0.0, "{t:?}");

    // Broadcasts, gather and scatter through rank 0.
    let mut b = if r == 0 { vec![1.5, 2.5] } else { vec![0.0; 2] };
    w.broadcast(&mut b, 0);
    assert_eq!(b, [1.5, 2.5]);
    let mut bytes = if r == 0 {
        b"scene".to_vec()
    } else {
        Vec::new()
    };
    w.broadcast_bytes(&mut bytes, 0);
    assert_eq!(bytes, b"scene");
    let g = w.gather(&(0..=r).map(|k| value(r, k)).collect::<Vec<_>>(), 0);
    if r == 0 {
        let want: Vec<f64> = (0..n)
            .flat_map(|q| (0..=q).map(move |k| value(q, k)))
            .collect();
        assert_eq!(g, Some(want));
    } else {
        assert_eq!(g, None);
    }
    let counts: Vec<usize> = (0..n).map(|q| q + 2).collect();
    let all: Vec<f64> = (0..n).flat_map(|q| vec![value(q, 9); q + 2]).collect();
    assert_eq!(w.scatter(&all, &counts, 0), vec![value(r, 9); r + 2]);
    w.barrier();
}
