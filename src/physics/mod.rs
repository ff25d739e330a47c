//! The physics of MODEL.md sections 2-6 and nothing else: the Lucy kernel, the periodic
//! lattice and its neighbour graph, the van der Waals equations of state, the pair fluxes,
//! surface tension, baths, the model's right-hand side and invariants, the initial state.
//!
//! Built from typed parameters ([`Params`]); it knows nothing of JSON, files or C.
//!
//! Where each equation of MODEL.md is, under its symbols:
//!
//! | MODEL.md | symbols | module |
//! |---|---|---|
//! | 1 | `a = 1/(alpha n0)`, `N0` | [`thermo::Fluid::new`] |
//! | 2 | `W`, `F` | [`kernel`] |
//! | 2 | lattice, neighbours, `d_i`, `K_ij` | [`lattice`] |
//! | 3 | `T(x, U)`, `U(x, T)`, `eps`, `mu`, `S`, `dT/dx`, `dT/dU` | [`thermo`] |
//! | 4 | `mu_hat_i`, `E_st` | [`surface`] |
//! | 5 | `XJ`, `XQ`, `D_i`, `S_i`, `C_ij`, `J`, `Q` and their partials | [`pair`] |
//! | 5 | `bath_i` | [`bath`] |
//! | 5 | `dx_i/dt`, `dU_i/dt` summed over pairs | [`model`], by the lattice stencil in [`stencil`] |
//! | 3-5 | `E`, `S`, `dS/dt` | [`observe`] |
//! | 6 | the initial state | [`initial`] |
//! | | `S(k)`, its shells and moments, `L1`, `L2` (coarsening) | [`structure`] |
//! | | interface density, connected A-rich domains (coarsening) | [`domains`] |
//! | | fixed-order parallel chunks, compensated sums | [`reduce`] |
//! | | the SIMD loops' instruction set, found at run time | [`simd`] |

pub mod bath;
pub mod blocks;
pub mod domains;
pub mod equilibrium;
pub mod fluctuations;
pub mod gaussian;
pub mod initial;
pub mod kernel;
pub mod lattice;
pub mod model;
pub mod observe;
pub mod pair;
pub mod random;
pub mod reduce;
pub mod sampler;
pub mod semigrand;
pub mod simd;
pub mod stencil;
pub mod structure;
pub mod surface;
pub mod thermo;

use bath::HeldBath;
use kernel::Lucy;
use lattice::Lattice;
use thermo::Fluid;

/// The transport constants of MODEL.md section 5.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transport {
    /// `D0`: `D_i = D0 x_i (1 - x_i)`.
    pub diffusion: f64,
    /// `S0`: `S_i = S0 x_i (1 - x_i)`; 0 in every published run.
    pub soret: f64,
    /// `kappa`: `C_ij = kappa (T_i^2 + T_j^2)`.
    pub conductivity: f64,
}

/// Everything the discrete system of one run is made of: what [`model::Model::new`] takes.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    /// The periodic lattice.
    pub lattice: Lattice,
    /// The kernel, `h = overlap * spacing`.
    pub kernel: Lucy,
    /// The particle fluid.
    pub fluid: Fluid,
    /// `D0`, `S0`, `kappa`.
    pub transport: Transport,
    /// The `q` of MODEL.md section 4 (0: no surface tension).
    pub surface_tension: f64,
    /// Regions held at a temperature (empty: no bath code runs).
    pub baths: Vec<HeldBath>,
}
