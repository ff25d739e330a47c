//! demix: a thermodynamically consistent fluid-particle (SPH) model of a van der Waals
//! binary mixture that demixes by diffusion, after Thieulot, Janssen and Español,
//! Phys. Rev. E 72, 016714 (2005). `../shared/MODEL.md` (mirrored in the README) is the
//! specification; each module names the section it implements.
//!
//! The layers, from the bottom up (each imports only from those above it in this list):
//!
//! - [`number`]: numbers as text, in shortest round-trip form;
//! - [`stats`]: means, standard errors and straight-line fits of the study commands;
//! - [`reweight`]: single- and multiple-histogram reweighting in temperature, with jackknife errors;
//! - [`parallel`]: the communicator of a run (one process, or MPI's world) and the split
//!   of the lattice into slabs;
//! - [`sundials`]: the safe wrapper of CVODE and IDA, the only module with `unsafe`;
//! - [`error`]: typed errors, each with the exit status the command line gives it;
//! - [`physics`]: MODEL.md sections 2-6 (kernel, lattice, thermodynamics, pair fluxes,
//!   surface tension, baths, the model and its invariants, the initial state), built from
//!   typed parameters;
//! - [`newton`]: the Jacobian's pattern and values, faer's sparse LU, the FFT
//!   block-circulant preconditioner;
//! - [`scene`]: the scene file, its defaults, `--set` overrides and validation, producing
//!   the physics' parameters;
//! - [`io`]: atomic files, trace, snapshots, pictures, checkpoints;
//! - [`integrate`]: RK4 and its stability limit, the model packaged for CVODE and IDA;
//! - [`distributed`]: the model split into slabs over the ranks of a run, its halo
//!   exchanges, RK4 on it, equal to the serial run bit for bit, and CVODE with
//!   `gmres_fft` on it (distributed vectors, the slab FFT preconditioner), within its
//!   tolerance of the serial run;
//! - [`app`]: a run and its typed summaries, its analysis (`S(k)`, domain sizes), the
//!   accuracy study, the paper's reproduction, the scaling report, and the studies of many
//!   runs (coarsening ensembles, relaxation against the distance to `T_c`).
//!
//! # Building a model and integrating it
//!
//! The physics needs no scene file: [`physics::Params`] is built from its parts
//! (MODEL.md section 1), [`physics::model::Model`] from it, and [`integrate::rk4::Rk4`]
//! steps the interleaved state `y = [x_0, U_0, x_1, U_1, ...]`. Without a bath or surface
//! tension the total energy `sum_i U_i` is linear in the state, so RK4 keeps it to
//! round-off (MODEL.md section 5), while the entropy grows.
//!
//! ```
//! use demix::integrate::rk4::Rk4;
//! use demix::integrate::stability::spectral_radius;
//! use demix::physics::initial::{initial_state, Energy, Initial};
//! use demix::physics::kernel::Lucy;
//! use demix::physics::lattice::Lattice;
//! use demix::physics::model::Model;
//! use demix::physics::thermo::Fluid;
//! use demix::physics::{Params, Transport};
//!
//! // A 16 x 16 periodic lattice in a box of side 90; the kernel reaches 2.5 spacings.
//! let lattice = Lattice { dim: 2, n: 16, side: 90.0 };
//! let kernel = Lucy::new(2, 2.5 * lattice.spacing());
//! // n0 = 0.3, alpha = 1, delta = 0; N0 = n0 V molecules per particle.
//! let n0 = 0.3;
//! let fluid = Fluid::new(2, n0, 1.0, 0.0, n0 * lattice.volume(), 0.06);
//! let transport = Transport { diffusion: 0.01, soret: 0.0, conductivity: 0.45 };
//! let params = Params {
//!     lattice,
//!     kernel,
//!     fluid,
//!     transport,
//!     surface_tension: 0.0,
//!     baths: Vec::new(),
//! };
//! let model = Model::new(&params);
//!
//! // x = 0.5 perturbed by 0.2 %, quenched to T = 0.6 (below the critical T = 1).
//! let init = Initial {
//!     mass_fraction: 0.5,
//!     energy: Energy::Temperature(0.6),
//!     noise: 0.002,
//!     seed: 1,
//!     stripes: None,
//! };
//! let mut y = initial_state(&lattice, &fluid, &init, 0);
//! let mut scratch = model.scratch();
//! let before = model.observe(&y, &mut scratch).expect("a physical state");
//!
//! // Ten RK4 steps at half the estimated stability limit.
//! let dt = 0.5 * spectral_radius(&model, &y, 200).expect("physical").rk4_dt_max;
//! let mut rk4 = Rk4::new(&model, dt);
//! rk4.advance(&model, &mut y, 0.0, 10.0 * dt).expect("no unphysical stage");
//! assert_eq!(rk4.stats.steps, 10);
//!
//! let after = model.observe(&y, &mut scratch).expect("a physical state");
//! let drift = (after.energy - before.energy).abs() / before.energy_scale;
//! assert!(drift < 1e-12, "energy drift {drift:e}");
//! assert!(after.entropy >= before.entropy);
//! assert!(after.entropy_production >= 0.0);
//! ```

#![warn(missing_docs)]
// `unsafe` lives in the SUNDIALS wrapper alone.
#![deny(unsafe_code)]
// `!(v > 0.0)` is deliberate throughout: unlike `v <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops mirror the sums of MODEL.md over particles and pairs.
#![allow(clippy::needless_range_loop)]

pub mod app;
pub mod bench;
pub mod distributed;
pub mod error;
pub mod integrate;
pub mod io;
pub mod newton;
pub mod number;
pub mod parallel;
pub mod physics;
pub mod reweight;
pub mod scene;
pub mod stats;
#[allow(unsafe_code)]
pub mod sundials;

pub use error::{Error, SceneError};
