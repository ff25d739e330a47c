//! demix: a thermodynamically consistent fluid-particle (SPH) model of a van der Waals
//! binary mixture that demixes by diffusion, after Thieulot, Janssen and Español,
//! Phys. Rev. E 72, 016714 (2005). `../shared/MODEL.md` (mirrored in the README) is the
//! specification; each module names the section it implements.
//!
//! The layers, from the bottom up (each imports only from those below it):
//!
//! - [`error`], [`number`]: typed errors and numbers as text;
//! - [`physics`]: MODEL.md sections 2-6 (kernel, lattice, thermodynamics, pair fluxes,
//!   surface tension, baths, the model and its invariants, the initial state), built from
//!   typed parameters;
//! - [`sundials`]: the safe wrapper of CVODE and IDA, the only module with `unsafe`;
//! - [`newton`]: the Jacobian's pattern and values, faer's sparse LU, the FFT
//!   block-circulant preconditioner;
//! - [`integrate`]: RK4 and its stability limit, the model packaged for CVODE and IDA;
//! - [`scene`]: the scene file, its defaults, `--set` overrides and validation, producing
//!   the physics' parameters;
//! - [`io`]: atomic files, trace, snapshots, pictures, checkpoints;
//! - [`app`]: a run, the accuracy study, the paper's reproduction.

#![warn(missing_docs)]
// `unsafe` lives in the SUNDIALS wrapper alone.
#![deny(unsafe_code)]
// `!(v > 0.0)` is deliberate throughout: unlike `v <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops mirror the sums of MODEL.md over particles and pairs.
#![allow(clippy::needless_range_loop)]

pub mod app;
pub mod error;
pub mod integrate;
pub mod io;
pub mod newton;
pub mod number;
pub mod physics;
pub mod scene;
#[allow(unsafe_code)]
pub mod sundials;

pub use error::{Error, SceneError};
