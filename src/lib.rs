//! demix: a thermodynamically consistent fluid-particle (SPH) model of a van der Waals
//! binary mixture that demixes by diffusion, after Thieulot, Janssen and Español,
//! Phys. Rev. E 72, 016714 (2005). `../shared/MODEL.md` (mirrored in the README) is the
//! specification; each module names the section it implements.
//!
//! - [`scene`]: input, defaults and validation;
//! - [`thermo`]: equations of state, coexistence, spinodal (sections 3, 7);
//! - [`kernel`]: the Lucy kernel (section 2);
//! - [`lattice`]: the periodic lattice and its neighbour graph (section 2);
//! - [`model`]: right-hand side and invariants (sections 4, 5);
//! - [`initial`]: the initial state (section 6);
//! - [`rk4`], [`stability`]: the explicit integrator and its step limit;
//! - [`jacobian`], [`linsolve`], [`implicit`], [`sundials`]: the analytic sparse Jacobian,
//!   faer's sparse LU, and CVODE (the only module with `unsafe`);
//! - [`circulant`]: the FFT inverse of the lattice-averaged Newton matrix (GMRES's
//!   scalable preconditioner);
//! - [`study`]: accuracy against cost;
//! - [`output`], [`run`]: files and the run driver.

#![warn(missing_docs)]
// `unsafe` lives in the SUNDIALS wrapper alone.
#![deny(unsafe_code)]
// `!(v > 0.0)` is deliberate throughout: unlike `v <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops mirror the sums of MODEL.md over particles and pairs.
#![allow(clippy::needless_range_loop)]

pub mod checkpoint;
pub mod circulant;
pub mod error;
pub mod implicit;
pub mod initial;
pub mod jacobian;
pub mod kernel;
pub mod lattice;
pub mod linsolve;
pub mod model;
pub mod output;
pub mod reproduce;
pub mod rk4;
pub mod run;
pub mod scene;
pub mod stability;
pub mod study;
#[allow(unsafe_code)]
pub mod sundials;
pub mod thermo;

pub use error::{Error, SceneError};
