//! Files: atomic writes, the trace, snapshots, pictures, plots and checkpoints.

pub mod atomic;
pub mod checkpoint;
pub mod picture;
pub mod plot;
pub mod snapshot;
pub mod trace;
