//! The integration tests, one binary: each module is the suite of one subject (its own
//! doc comment says what it checks and against what), `common` the helpers they share.
//!
//! One binary links the crate, SUNDIALS and MPI once instead of once per suite. A test
//! needing MPI ranks starts this same binary under the launcher, running one of its
//! `#[ignore]`d workers by its full name (`common::mpi::on_ranks`).

mod common;

mod analyze;
mod bad_input;
mod baths;
mod claims;
mod conservation;
mod critical;
mod cvode;
mod distributed_cvode;
mod distributed_fft;
mod distributed_gmres_fft;
mod domains;
mod ensemble;
mod equilibrium;
mod fluctuating;
mod fluctuations;
mod fss;
mod jacobian;
mod linear_theory;
mod lock;
mod memory;
mod mpi_comm;
mod mpi_cvode_run;
mod mpi_rhs;
mod mpi_run;
mod mpi_snapshot;
mod outputs;
mod pair_steps;
mod properties;
mod reproduce;
mod resume;
mod scaling;
mod scenes;
mod semigrand;
mod slowing;
mod snapshot_formats;
mod spectrum;
mod stability;
mod stencil;
mod stiff;
mod structure;
mod study;
mod terms;
mod three_d;
mod tolerance;
mod tolerances;
