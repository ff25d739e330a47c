//! The communicator of a run: one process, or MPI's world.
//!
//! Every collective is called by every rank in the same order (MPI's rule); the one-rank
//! world implements each as the copy it reduces to, so a distributed code path run on one
//! process needs no MPI at all. Counts are in `f64` entries.

use std::fmt;

/// Environment variables that MPI launchers set in the processes they start: MPICH's
/// Hydra and Slurm's PMI (`PMI_RANK`), PMIx launchers (`PMIX_RANK`), Open MPI
/// (`OMPI_COMM_WORLD_RANK`). A process that sees none of them was not started by a
/// launcher and runs alone, without initialising MPI.
pub const LAUNCHER_VARIABLES: [&str; 3] = ["PMI_RANK", "PMIX_RANK", "OMPI_COMM_WORLD_RANK"];

/// True when an MPI launcher started this process (one of [`LAUNCHER_VARIABLES`] is set).
pub fn launched_by_mpi() -> bool {
    LAUNCHER_VARIABLES
        .iter()
        .any(|v| std::env::var_os(v).is_some())
}

/// The MPI launcher to start ranks with: `DEMIX_MPIEXEC` if set, else MPICH's
/// `mpiexec.mpich` if on `PATH` (the MPI `make` builds against), else `mpiexec`.
pub fn launcher() -> String {
    if let Ok(l) = std::env::var("DEMIX_MPIEXEC") {
        return l;
    }
    let on_path = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).any(|d| d.join("mpiexec.mpich").is_file()))
        .unwrap_or(false);
    if on_path { "mpiexec.mpich" } else { "mpiexec" }.into()
}

/// Why a distributed world could not be made.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum WorldError {
    /// Started by an MPI launcher, but this demix was built without the `mpi` feature.
    NoMpiSupport,
    /// MPI was already initialised in this process (a second world).
    AlreadyInitialised,
}

impl fmt::Display for WorldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WorldError::NoMpiSupport => write!(
                f,
                "this demix was built without MPI support (the `mpi` cargo feature), so it \
                 cannot run distributed under an MPI launcher; rebuild with the default \
                 features, or run it without mpiexec"
            ),
            WorldError::AlreadyInitialised => {
                write!(f, "MPI was already initialised in this process")
            }
        }
    }
}

impl std::error::Error for WorldError {}

/// The processes of a run and the collectives between them.
pub struct World {
    inner: Inner,
    traffic: Counters,
    /// Ranks on this machine (sharing its memory), this one included.
    ranks_here: usize,
}

/// What a rank has sent so far, by kind of exchange (values are `f64` entries; a rank's
/// part kept for itself is not counted): the measured volumes a scaling projection starts
/// from.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Traffic {
    /// Halo swaps ([`World::send_receive`]).
    pub halo_messages: u64,
    /// Values sent in halo swaps.
    pub halo_values: u64,
    /// All-to-all transposes ([`World::all_to_all`]).
    pub transposes: u64,
    /// Values sent to other ranks in transposes.
    pub transpose_values: u64,
    /// All-gathers ([`World::all_gather`] and its kin: every reduction is one).
    pub all_gathers: u64,
    /// Values this rank contributed to all-gathers.
    pub all_gather_values: u64,
    /// Gathers, scatters and broadcasts through a root (outputs, start-up).
    pub rooted: u64,
    /// Values sent in them by this rank (the root's broadcasts and scatters included).
    pub rooted_values: u64,
    /// Wall seconds inside the halo swaps (sending, receiving, and waiting for the
    /// neighbour: what overlapping the swap with the interior's work could hide).
    #[serde(default)]
    pub halo_s: f64,
    /// Wall seconds inside the transposes.
    #[serde(default)]
    pub transpose_s: f64,
}

/// [`Traffic`]'s counters, atomic so a `&World` may be shared.
#[derive(Debug, Default)]
struct Counters(
    [std::sync::atomic::AtomicU64; 8],
    [std::sync::atomic::AtomicU64; 2],
);

impl Counters {
    /// Adds the wall time since `t0` to the halo's (`0`) or the transposes' (`1`).
    fn time(&self, kind: usize, t0: std::time::Instant) {
        let ns = u64::try_from(t0.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.1[kind].fetch_add(ns, std::sync::atomic::Ordering::Relaxed);
    }

    fn add(&self, message: usize, values: usize) {
        use std::sync::atomic::Ordering::Relaxed;
        self.0[message].fetch_add(1, Relaxed);
        self.0[message + 1].fetch_add(values as u64, Relaxed);
    }

    fn get(&self) -> Traffic {
        use std::sync::atomic::Ordering::Relaxed;
        let v: Vec<u64> = self.0.iter().map(|c| c.load(Relaxed)).collect();
        Traffic {
            halo_messages: v[0],
            halo_values: v[1],
            transposes: v[2],
            transpose_values: v[3],
            all_gathers: v[4],
            all_gather_values: v[5],
            rooted: v[6],
            rooted_values: v[7],
            halo_s: self.1[0].load(Relaxed) as f64 * 1e-9,
            transpose_s: self.1[1].load(Relaxed) as f64 * 1e-9,
        }
    }
}

const HALO: usize = 0;
const TRANSPOSE: usize = 2;
const ALL_GATHER: usize = 4;
const ROOTED: usize = 6;

enum Inner {
    /// One process, no MPI.
    Alone,
    /// MPI's world communicator; the universe finalises MPI when the world is dropped.
    #[cfg(feature = "mpi")]
    Mpi {
        comm: mpi::topology::SimpleCommunicator,
        _universe: mpi::environment::Universe,
    },
}

impl fmt::Debug for World {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "World {{ rank: {}, size: {} }}",
            self.rank(),
            self.size()
        )
    }
}

impl World {
    /// The world of a process running alone.
    pub fn alone() -> Self {
        World {
            inner: Inner::Alone,
            traffic: Counters::default(),
            ranks_here: 1,
        }
    }

    /// The world of this process: MPI's when an MPI launcher started it (see
    /// [`launched_by_mpi`]), alone otherwise. Fails when launched by MPI but built without
    /// MPI support.
    pub fn from_environment() -> Result<Self, WorldError> {
        if launched_by_mpi() {
            Self::mpi()
        } else {
            Ok(Self::alone())
        }
    }

    /// MPI's world communicator (initialising MPI).
    #[cfg(feature = "mpi")]
    pub fn mpi() -> Result<Self, WorldError> {
        let universe = mpi::initialize().ok_or(WorldError::AlreadyInitialised)?;
        let comm = universe.world();
        let ranks_here = {
            use mpi::traits::Communicator;
            comm.split_shared(comm.rank()).size() as usize
        };
        Ok(World {
            inner: Inner::Mpi {
                comm,
                _universe: universe,
            },
            traffic: Counters::default(),
            ranks_here,
        })
    }

    /// Without the `mpi` feature there is no MPI world.
    #[cfg(not(feature = "mpi"))]
    pub fn mpi() -> Result<Self, WorldError> {
        Err(WorldError::NoMpiSupport)
    }

    /// The ranks on this machine, sharing its memory (MPI's shared-memory split; 1 alone).
    pub fn ranks_here(&self) -> usize {
        self.ranks_here
    }

    /// What this rank has sent so far.
    pub fn traffic(&self) -> Traffic {
        self.traffic.get()
    }

    /// True for a world made through MPI (even of one rank).
    pub fn is_mpi(&self) -> bool {
        !matches!(self.inner, Inner::Alone)
    }

    /// This process's rank, `0..size`.
    pub fn rank(&self) -> usize {
        match &self.inner {
            Inner::Alone => 0,
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::traits::Communicator;
                comm.rank() as usize
            }
        }
    }

    /// Number of ranks.
    pub fn size(&self) -> usize {
        match &self.inner {
            Inner::Alone => 1,
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::traits::Communicator;
                comm.size() as usize
            }
        }
    }

    /// True on rank 0, the rank that writes shared files.
    pub fn is_root(&self) -> bool {
        self.rank() == 0
    }

    /// Waits until every rank has called it.
    pub fn barrier(&self) {
        match &self.inner {
            Inner::Alone => {}
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::traits::CommunicatorCollectives;
                settle(comm.immediate_barrier())
            }
        }
    }

    /// Every rank's `local` (the same length on each), concatenated in rank order, on every
    /// rank.
    pub fn all_gather(&self, local: &[f64]) -> Vec<f64> {
        self.traffic.add(ALL_GATHER, local.len());
        match &self.inner {
            Inner::Alone => local.to_vec(),
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::traits::CommunicatorCollectives;
                let mut out = vec![0.0; local.len() * self.size()];
                mpi::request::scope(|scope| {
                    settle(comm.immediate_all_gather_into(scope, local, &mut out[..]));
                });
                out
            }
        }
    }

    /// Every rank's `local` (of any length), in rank order, on every rank: the lengths
    /// first, then the values.
    pub fn all_gather_varcount(&self, local: &[f64]) -> Vec<Vec<f64>> {
        self.traffic.add(ALL_GATHER, local.len());
        match &self.inner {
            Inner::Alone => vec![local.to_vec()],
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::datatype::PartitionMut;
                use mpi::traits::CommunicatorCollectives;
                let counts = self.counts_of(local.len());
                let displs = displacements(&counts);
                let total: usize = counts.iter().map(|&c| c as usize).sum();
                let mut flat = vec![0.0; total];
                {
                    let mut part = PartitionMut::new(&mut flat[..], &counts[..], &displs[..]);
                    mpi::request::scope(|scope| {
                        settle(comm.immediate_all_gather_varcount_into(scope, local, &mut part));
                    });
                }
                split(&flat, &counts)
            }
        }
    }

    /// The largest of every rank's `v`, on every rank (agreement on a flag or a size).
    pub fn all_max(&self, v: f64) -> f64 {
        self.all_gather(&[v])
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The sum of every rank's `v`, added in rank order, on every rank.
    pub fn all_sum(&self, v: f64) -> f64 {
        let all = self.all_gather(&[v]);
        let mut it = all.into_iter();
        let first = it.next().unwrap_or(0.0);
        it.fold(first, |a, b| a + b)
    }

    /// True on every rank if any rank passes true.
    pub fn any(&self, flag: bool) -> bool {
        self.all_max(if flag { 1.0 } else { 0.0 }) > 0.0
    }

    /// The all-to-all exchange: rank `r` sends `send[send_displs[q]..][..send_counts[q]]`
    /// to each rank `q` and receives rank `q`'s part for it into `recv` at the matching
    /// place of `recv_counts` (packed in rank order). On one rank, a copy.
    pub fn all_to_all(
        &self,
        send: &[f64],
        send_counts: &[usize],
        recv: &mut [f64],
        recv_counts: &[usize],
    ) {
        let own = send_counts.get(self.rank()).copied().unwrap_or(0);
        self.traffic
            .add(TRANSPOSE, send_counts.iter().sum::<usize>() - own);
        let t0 = std::time::Instant::now();
        match &self.inner {
            Inner::Alone => {
                debug_assert_eq!(send_counts, recv_counts);
                let n = send_counts[0];
                recv[..n].copy_from_slice(&send[..n]);
            }
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::datatype::{Partition, PartitionMut};
                use mpi::traits::CommunicatorCollectives;
                let sc: Vec<mpi::Count> = send_counts.iter().map(|&c| count(c)).collect();
                let rc: Vec<mpi::Count> = recv_counts.iter().map(|&c| count(c)).collect();
                let (sd, rd) = (displacements(&sc), displacements(&rc));
                let part = Partition::new(send, &sc[..], &sd[..]);
                let mut rpart = PartitionMut::new(recv, &rc[..], &rd[..]);
                mpi::request::scope(|scope| {
                    settle(comm.immediate_all_to_all_varcount_into(scope, &part, &mut rpart));
                });
            }
        }
        self.traffic.time(1, t0);
    }

    /// Sends `send` to rank `dest` and receives `recv.len()` values from rank `source`, at
    /// once (the halo swap; deadlock-free for any ring). On one rank `dest` and `source`
    /// are this rank and it is a copy.
    pub fn send_receive(&self, send: &[f64], dest: usize, recv: &mut [f64], source: usize) {
        self.traffic.add(HALO, send.len());
        let t0 = std::time::Instant::now();
        match &self.inner {
            Inner::Alone => {
                debug_assert_eq!((dest, source), (0, 0));
                recv.copy_from_slice(send);
            }
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::traits::{Communicator, Destination, Source};
                let d = comm.process_at_rank(dest as mpi::Rank);
                let s = comm.process_at_rank(source as mpi::Rank);
                mpi::request::scope(|scope| {
                    let r = s.immediate_receive_into(scope, recv);
                    let q = d.immediate_send(scope, send);
                    settle(q);
                    settle(r);
                });
            }
        }
        self.traffic.time(0, t0);
    }

    /// `data` of rank `root`, on every rank (every rank passes a buffer of the same
    /// length).
    pub fn broadcast(&self, data: &mut [f64], root: usize) {
        self.rooted(root, data.len());
        match &self.inner {
            Inner::Alone => debug_assert!(root == 0 && data.len() < usize::MAX),
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::traits::{Communicator, Root};
                let p = comm.process_at_rank(root as mpi::Rank);
                mpi::request::scope(|scope| settle(p.immediate_broadcast_into(scope, data)));
            }
        }
    }

    /// `bytes` of rank `root` (of any length there), on every rank: the length first,
    /// then the bytes (a scene, a checkpoint's header).
    // Resized on the other ranks (not in a build without MPI).
    #[cfg_attr(not(feature = "mpi"), allow(clippy::ptr_arg))]
    pub fn broadcast_bytes(&self, bytes: &mut Vec<u8>, root: usize) {
        self.rooted(root, bytes.len().div_ceil(8));
        match &self.inner {
            Inner::Alone => debug_assert!(root == 0 && bytes.len() < usize::MAX),
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::traits::{Communicator, Root};
                let p = comm.process_at_rank(root as mpi::Rank);
                let mut len = bytes.len() as u64;
                mpi::request::scope(|scope| settle(p.immediate_broadcast_into(scope, &mut len)));
                bytes.resize(len as usize, 0);
                let all = &mut bytes[..];
                mpi::request::scope(|scope| settle(p.immediate_broadcast_into(scope, all)));
            }
        }
    }

    /// Every rank's `local`, concatenated in rank order, on rank `root` (`None` on the
    /// others).
    pub fn gather(&self, local: &[f64], root: usize) -> Option<Vec<f64>> {
        self.traffic
            .add(ROOTED, if self.rank() == root { 0 } else { local.len() });
        match &self.inner {
            Inner::Alone => (root == 0).then(|| local.to_vec()),
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::datatype::PartitionMut;
                use mpi::traits::{Communicator, Root};
                let counts = self.counts_of(local.len());
                let p = comm.process_at_rank(root as mpi::Rank);
                if self.rank() == root {
                    let displs = displacements(&counts);
                    let total: usize = counts.iter().map(|&c| c as usize).sum();
                    let mut flat = vec![0.0; total];
                    {
                        let mut part = PartitionMut::new(&mut flat[..], &counts[..], &displs[..]);
                        mpi::request::scope(|scope| {
                            settle(p.immediate_gather_varcount_into_root(scope, local, &mut part))
                        });
                    }
                    Some(flat)
                } else {
                    mpi::request::scope(|scope| {
                        settle(p.immediate_gather_varcount_into(scope, local))
                    });
                    None
                }
            }
        }
    }

    /// Rank `root`'s `all` cut into consecutive parts of `counts[r]` values, part `r` to
    /// rank `r` (each rank passes the same `counts`; only the root's `all` is read).
    pub fn scatter(&self, all: &[f64], counts: &[usize], root: usize) -> Vec<f64> {
        self.rooted(root, counts.iter().sum::<usize>() - counts[self.rank()]);
        match &self.inner {
            Inner::Alone => {
                debug_assert_eq!(root, 0);
                all[..counts[0]].to_vec()
            }
            #[cfg(feature = "mpi")]
            Inner::Mpi { comm, .. } => {
                use mpi::datatype::Partition;
                use mpi::traits::{Communicator, Root};
                let c: Vec<mpi::Count> = counts.iter().map(|&c| count(c)).collect();
                let mut out = vec![0.0; counts[self.rank()]];
                let p = comm.process_at_rank(root as mpi::Rank);
                if self.rank() == root {
                    let d = displacements(&c);
                    let part = Partition::new(all, &c[..], &d[..]);
                    let mine = &mut out[..];
                    mpi::request::scope(|scope| {
                        settle(p.immediate_scatter_varcount_into_root(scope, &part, mine))
                    });
                } else {
                    let mine = &mut out[..];
                    mpi::request::scope(|scope| {
                        settle(p.immediate_scatter_varcount_into(scope, mine))
                    });
                }
                out
            }
        }
    }

    /// Counts one rooted collective; only the root sends `values`.
    fn rooted(&self, root: usize, values: usize) {
        self.traffic
            .add(ROOTED, if self.rank() == root { values } else { 0 });
    }

    /// Every rank's count of `len` entries, in rank order.
    #[cfg(feature = "mpi")]
    fn counts_of(&self, len: usize) -> Vec<mpi::Count> {
        self.all_gather(&[len as f64])
            .into_iter()
            .map(|c| count(c as usize))
            .collect()
    }
}

/// Tests of a pending request before each yield of the processor in [`settle`].
#[cfg(feature = "mpi")]
const TESTS_BEFORE_YIELD: u32 = 64;

/// Waits for `req` to complete: tests it (which drives MPI's progress), and after every
/// [`TESTS_BEFORE_YIELD`] tests yields the processor.
///
/// A blocking MPI call polls without ever yielding (MPICH over UCX does), so when a node
/// runs more ranks than it has cores, a rank waiting on a collective burns the time slice
/// of the rank it waits for: every collective then costs a scheduler time slice, and a
/// 17 x 17 CVODE run on 3 ranks of 2 cores took 29 s instead of 0.3 s. On a core of its
/// own a wait ends within its first tests, as `MPI_Wait` would; the collectives are MPI's
/// own, started with their non-blocking forms.
#[cfg(feature = "mpi")]
fn settle<'a, D: ?Sized, S: mpi::request::Scope<'a>>(mut req: mpi::request::Request<'a, D, S>) {
    let mut tests = 0u32;
    loop {
        match req.test() {
            Ok(_) => return,
            Err(r) => {
                req = r;
                tests += 1;
                if tests.is_multiple_of(TESTS_BEFORE_YIELD) {
                    std::thread::yield_now();
                }
            }
        }
    }
}

/// An entry count as MPI's `int`; a slab larger than MPI can address in one message is a
/// bug of the decomposition (refused up front), hence the panic.
#[cfg(feature = "mpi")]
fn count(c: usize) -> mpi::Count {
    mpi::Count::try_from(c).expect("an MPI message of at most 2^31 - 1 values")
}

/// Offsets of consecutive parts of the given counts.
#[cfg(feature = "mpi")]
fn displacements(counts: &[mpi::Count]) -> Vec<mpi::Count> {
    counts
        .iter()
        .scan(0, |acc, &c| {
            let d = *acc;
            *acc += c;
            Some(d)
        })
        .collect()
}

/// `flat` cut into consecutive parts of `counts`.
#[cfg(feature = "mpi")]
fn split(flat: &[f64], counts: &[mpi::Count]) -> Vec<Vec<f64>> {
    let mut at = 0;
    counts
        .iter()
        .map(|&c| {
            let part = flat[at..at + c as usize].to_vec();
            at += c as usize;
            part
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_process_collectives_are_copies() {
        let w = World::alone();
        assert_eq!(
            (w.rank(), w.size(), w.is_root(), w.is_mpi()),
            (0, 1, true, false)
        );
        assert_eq!(w.all_gather(&[1.0, 2.0]), vec![1.0, 2.0]);
        assert_eq!(w.all_gather_varcount(&[3.0]), vec![vec![3.0]]);
        assert_eq!(w.all_sum(2.5), 2.5);
        assert!(w.any(true) && !w.any(false));
        let mut r = [0.0; 2];
        w.send_receive(&[4.0, 5.0], 0, &mut r, 0);
        assert_eq!(r, [4.0, 5.0]);
        let mut t = [0.0; 3];
        w.all_to_all(&[1.0, 2.0, 3.0], &[3], &mut t, &[3]);
        assert_eq!(t, [1.0, 2.0, 3.0]);
        assert_eq!(w.gather(&[7.0], 0), Some(vec![7.0]));
        assert_eq!(w.scatter(&[1.0, 2.0], &[2], 0), vec![1.0, 2.0]);
        // One rank sends nothing to another: only the swaps (to itself) and gathers count.
        let t = w.traffic();
        assert_eq!((t.halo_messages, t.halo_values), (1, 2));
        assert_eq!((t.transposes, t.transpose_values), (1, 0));
        assert_eq!(t.rooted_values, 0);
    }
}
