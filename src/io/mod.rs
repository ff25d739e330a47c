//! Files: atomic writes, the trace, snapshots, pictures and checkpoints.

pub mod atomic;
pub mod checkpoint;
pub mod picture;
pub mod snapshot;
pub mod trace;
