//! Distributed runs: the model of a run cut into blocks over the ranks of a
//! [`World`](crate::parallel::comm::World), RK4 and Euler-Maruyama on it, and CVODE with
//! `gmres_fft` on it ([`cvode`]: the distributed vectors and the distributed FFT
//! preconditioner).
//!
//! Rank `r` owns the particles of its block ([`crate::parallel::blocks::Blocks`]: a slab
//! of layers along the last axis, or in 3D past what slabs allow a pencil of rows and
//! layers) and its state is theirs, interleaved `x, U` in its local order, followed by
//! the baths' heat unknowns (every rank holds all of them, and all ranks compute the same
//! values). An evaluation of `dy/dt` ([`SlabModel::rhs`]) fills the block's ghosts from
//! the neighbouring ranks (the halo: as many layers as the kernel reaches, along each cut
//! axis; a pencil's along the middle axis first, then along the last with its ghost rows,
//! so the corners come too), computes the thermodynamics of every point it holds,
//! `mu_hat` of the owned ones, and with surface tension fills the ghosts' `mu_hat` by a
//! second exchange of that one field (`mu_hat` reaches `h` further than `x`), then sums
//! the pair fluxes.
//!
//! Every owned particle's row is summed over its neighbours in the serial graph's offset
//! order from the same values, so it is the serial row bit for bit, whichever rank
//! computes it, however many ranks there are and however the lattice is cut: RK4 on the
//! blocks is the serial run.

pub mod cvode;
pub mod rk4;
pub mod slab_model;
pub mod spectrum;
pub mod stochastic;

pub use cvode::{slab_cvode, SlabProblem};
pub use rk4::SlabRk4;
pub use slab_model::SlabModel;
pub use stochastic::{SlabEulerMaruyama, SlabPairs};
