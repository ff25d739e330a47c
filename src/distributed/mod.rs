//! Distributed runs: the model of a run split into slabs over the ranks of a
//! [`World`](crate::parallel::comm::World), RK4 on it, and CVODE with `gmres_fft` on it
//! ([`cvode`]: the distributed vectors and the slab FFT preconditioner).
//!
//! Rank `r` owns the particles of its slab ([`crate::parallel::slabs::Slabs`]) and its
//! state is theirs, interleaved `x, U` as in the serial state, followed by the baths' heat
//! unknowns (every rank holds all of them, and all ranks compute the same values). An
//! evaluation of `dy/dt` ([`SlabModel::rhs`]) fills the ghost layers before and after the
//! slab from the neighbouring ranks (the halo: as many layers as the kernel reaches along
//! the split axis), computes the thermodynamics of every point it holds, `mu_hat` of the
//! owned ones, and with surface tension fills the ghosts' `mu_hat` by a second exchange of
//! that one field (`mu_hat` reaches `h` further than `x`), then sums the pair fluxes.
//!
//! Every owned particle's row is summed over its neighbours in the serial graph's offset
//! order from the same values, so it is the serial row bit for bit, whichever rank
//! computes it and however many ranks there are: RK4 on the slabs is the serial run.

pub mod cvode;
pub mod rk4;
pub mod slab_model;
pub mod spectrum;

pub use cvode::{slab_cvode, SlabProblem};
pub use rk4::SlabRk4;
pub use slab_model::SlabModel;
