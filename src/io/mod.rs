//! Files: atomic writes, the trace, snapshots, pictures and checkpoints.

pub mod checkpoint;
pub mod output;
