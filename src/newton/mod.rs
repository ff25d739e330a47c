//! The Newton systems of the implicit integrators: the Jacobian's fixed pattern and its
//! analytic values, faer's sparse LU, and the FFT block-circulant preconditioner, serial
//! ([`circulant`]) or on a lattice distributed in slabs ([`slab_fft`]); and restarted GMRES
//! ([`gmres`]) for the Newton iteration of the implicit stochastic scheme.

pub mod circulant;
pub mod gmres;
pub mod jacobian;
pub mod linsolve;
pub mod pattern;
pub mod slab_fft;
