//! Scenes: the JSON input of a run, its defaults (MODEL.md section 1), overrides by dotted
//! key, and validation.
//!
//! A [`Scene`] is what the file says; a [`ValidScene`] is a scene every parameter of which
//! has been checked against MODEL.md's ranges. Code that takes a `ValidScene` takes it as
//! given and checks nothing again.
//!
//! - `spec`: the sections as serde structs, their defaults, what `solver.linear = auto` and
//!   `run.snapshot_format = auto` mean;
//! - `source`: built-in scenes and files, `--set` overrides, parsing;
//! - `validate`: `Scene::validate`, one function per section;
//! - `valid`: [`ValidScene`] and what it derives ([`ValidScene::physics`] and the model);
//! - `bath`: the particles a bath's region holds.

mod bath;
mod source;
mod spec;
mod valid;
mod validate;

pub use source::{apply_override, load_text, parse, BUILTIN_SCENES};
pub use spec::{
    BathMode, BathShape, BathSpec, FluctuationsSpec, FluidSpec, GramSchmidt, InitialSpec,
    LatticeSpec, LinearSpec, Method, Orientation, Outputs, RunSpec, Scene, SnapshotFormat,
    SolverSpec, Spacing, TransportSpec, ATOL_PER_RTOL, AUTO_CSV_MAX_PARTICLES,
    AUTO_DIRECT_MAX_PARTICLES, AUTO_DIRECT_MAX_PARTICLES_2H,
};
pub use valid::{SolverChange, ValidScene};
