//! Runs over many processes: the communicator ([`comm`]) and the cut of the periodic
//! lattice into one block per rank, slabs or pencils ([`blocks`]).
//!
//! Nothing here knows the physics. A [`comm::World`] is either the one process of a plain
//! `demix run` (every collective is a copy) or, with the `mpi` feature and a launch by an
//! MPI launcher (`mpiexec`, `srun`), MPI's world communicator through the `mpi` crate. The
//! collectives are the few a distributed run needs, on `f64` buffers: gathers in rank
//! order (so that every rank folds the same partials in the same order and reductions are
//! deterministic), all-to-all transposes, the halo swap with a neighbour, and broadcasts.

pub mod blocks;
pub mod comm;
