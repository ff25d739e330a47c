//! Files: atomic writes, append-only CSV, the trace, the structure factor, the equilibrium
//! window's files, snapshots, pictures, plots, checkpoints, and the lock of a run
//! directory.

pub mod append;
pub mod atomic;
pub mod checkpoint;
pub mod equilibrium;
pub mod lock;
pub mod picture;
pub mod plot;
pub mod snapshot;
pub mod structure;
pub mod trace;
