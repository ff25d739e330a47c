//! A safe wrapper over SUNDIALS CVODE (BDF with Newton, for ODEs) and IDA (BDF for DAEs),
//! the only module with `unsafe`.
//!
//! The rest of the crate implements [`Problem`] (or [`DaeProblem`]) in plain Rust and
//! drives a [`Cvode`] (or an [`Ida`]); it cannot tell that C is underneath. Both are one
//! [`Handle`] that owns every SUNDIALS object through a Rust value freed by `Drop`; they
//! differ only by their [`Engine`], a table of entry points. Every callback runs inside
//! `catch_unwind`, so no panic unwinds into C: a panic is recorded and reported as an
//! unrecoverable failure. A callback reports an unphysical trial state as recoverable, so
//! the integrator retries with a smaller step. A [`Failure`] names the integrator, its
//! flag and what the callbacks said; a [`SetupError`] the set-up call that failed.
//!
//! Three linear solvers are offered for the Newton systems `(I - gamma J) x = b`:
//! - [`Linear::Custom`]: a matrix-based SUNLinearSolver implemented in Rust: CVODE forms
//!   `I - gamma J` in a SUNDIALS compressed-column matrix on the problem's pattern, and
//!   the problem factors and solves it ([`NewtonMatrix::matrix_setup`],
//!   [`NewtonMatrix::matrix_solve`]); IDA uses it for `dF/dy + c_j dF/dy'`;
//! - [`Linear::Dense`]: SUNDIALS' dense LU, for small cross-checks;
//! - [`Linear::Gmres`]: SUNDIALS SPGMR with the problem's `J v` and left preconditioner.
//!
//! The vectors are an N_Vector implemented in Rust (`nvector`): their operations run over
//! fixed chunks of entries on rayon, bit-identical for any number of threads. A
//! [`DistributedCvode`] holds one rank's slab of a state distributed over the ranks of a
//! borrowed [`World`](crate::parallel::comm::World): its vectors' reductions combine across
//! the ranks in rank order (deterministic for a fixed rank count), its callbacks see the
//! local slab, and SUNDIALS (built without MPI) keeps its null communicator.
//!
//! Files: `handle` (what CVODE and IDA share), `cvode` and `ida` (what differs),
//! `context` (the owned SUNDIALS objects), `nvector` (the vectors), `callbacks` (the
//! guarded C callbacks), `linear` (the linear solvers), `flags` (failures, set-up errors,
//! flag names).

mod callbacks;
mod context;
mod cvode;
mod flags;
mod handle;
mod ida;
mod linear;
mod nvector;
mod slices;

pub use cvode::{Cvode, CvodeEngine, DistributedCvode};
pub use flags::{Failure, Integrator, SetupError};
#[doc(hidden)]
pub use handle::{Api, Call};
pub use handle::{Engine, Handle};
pub use ida::{Ida, IdaEngine};
pub use nvector::VectorCounts;

/// What a callback tells the integrator.
#[derive(Clone, Debug, PartialEq)]
pub enum Flow {
    /// Success.
    Ok,
    /// The trial state is unusable (e.g. unphysical): retry with a smaller step.
    Recoverable(String),
    /// Stop the integration.
    Fatal(String),
}

/// The Newton-system linear algebra on the problem's own pattern ([`Linear::Custom`]).
pub trait NewtonMatrix {
    /// Factors the Newton matrix, given by its values on the pattern (`I - gamma J` for
    /// CVODE, `dF/dy + c_j dF/dy'` for IDA).
    fn matrix_setup(&mut self, m: &[f64]) -> Flow;
    /// Solves with the last factorisation, in place.
    fn matrix_solve(&mut self, x: &mut [f64]) -> Flow;
}

/// The problem CVODE integrates, `dy/dt = f(t, y)`, with its Jacobian on a fixed
/// compressed-column pattern and the linear algebra of the Newton systems.
pub trait Problem: NewtonMatrix {
    /// `ydot = f(t, y)`.
    fn rhs(&mut self, t: f64, y: &[f64], ydot: &mut [f64]) -> Flow;
    /// The Jacobian `df/dy` at `(t, y)`, written into `values` on the pattern.
    fn jacobian(&mut self, t: f64, y: &[f64], values: &mut [f64]) -> Flow;
    /// Prepares `J v` products at `(t, y)` ([`Linear::Gmres`]).
    fn jtimes_setup(&mut self, t: f64, y: &[f64]) -> Flow;
    /// `jv = J v` ([`Linear::Gmres`]).
    fn jtimes(&mut self, v: &[f64], jv: &mut [f64]) -> Flow;
    /// Prepares the preconditioner `P ~ I - gamma J`; `jok` says the last Jacobian may be
    /// reused. Returns whether the Jacobian was recomputed ([`Linear::Gmres`]).
    fn prec_setup(&mut self, t: f64, y: &[f64], jok: bool, gamma: f64) -> Result<bool, Flow>;
    /// Solves `P z = r` ([`Linear::Gmres`]).
    fn prec_solve(&mut self, r: &[f64], z: &mut [f64]) -> Flow;
}

/// The linear solver of the Newton systems.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Linear {
    /// The problem's own sparse direct solver on its pattern.
    Custom,
    /// SUNDIALS dense LU.
    Dense,
    /// SUNDIALS SPGMR with this Krylov dimension, left-preconditioned.
    Gmres {
        /// Maximum Krylov subspace dimension.
        max_krylov: usize,
        /// `J v` from the problem's [`Problem::jtimes`]; otherwise SUNDIALS' own
        /// difference quotient of the right-hand side (one RHS per product, matrix-free).
        analytic_jv: bool,
    },
}

/// Integrator settings.
#[derive(Clone, Debug)]
pub struct Options {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance per component.
    pub atol: Vec<f64>,
    /// Maximum BDF order (1 to 5).
    pub max_order: usize,
    /// Maximum steps per output interval.
    pub max_steps: u64,
    /// First step size; `None` lets CVODE estimate it.
    pub initial_step: Option<f64>,
    /// Never step past this time.
    pub stop_time: f64,
    /// Relative change of `gamma` that triggers a new Newton-matrix setup (CVODE's
    /// `dgmax_lsetup`, default 0.3).
    pub max_gamma_change: f64,
    /// Krylov solves (`Linear::Gmres`): the linear tolerance as a fraction of the Newton
    /// iteration's (CVODE's `eplifac`, default 0.05).
    pub eps_lin: f64,
    /// Krylov solves (`Linear::Gmres`): classical Gram-Schmidt (fused dot products)
    /// instead of SUNDIALS' default modified Gram-Schmidt.
    pub classical_gram_schmidt: bool,
    /// Entries per chunk of the vector operations: they run over these fixed chunks in
    /// parallel, so results do not depend on the number of threads; a vector of one chunk
    /// gives the bits of SUNDIALS' serial vector.
    pub chunk: usize,
}

/// Integrator statistics (CVODE's counters).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    /// Steps taken.
    pub steps: u64,
    /// RHS evaluations by the integrator.
    pub rhs_evals: u64,
    /// RHS evaluations by the linear solver interface (difference-quotient `J v`).
    pub lin_rhs_evals: u64,
    /// Jacobian evaluations.
    pub jac_evals: u64,
    /// Linear-solver setups (Newton-matrix factorisations or preconditioner setups).
    pub lin_setups: u64,
    /// Newton iterations.
    pub newton_iters: u64,
    /// Newton convergence failures.
    pub newton_conv_fails: u64,
    /// Local error-test failures.
    pub err_test_fails: u64,
    /// Krylov iterations (GMRES only).
    pub lin_iters: u64,
    /// Krylov convergence failures (GMRES only).
    pub lin_conv_fails: u64,
    /// Preconditioner setups (GMRES only).
    pub prec_evals: u64,
    /// Preconditioner solves (GMRES only).
    pub prec_solves: u64,
    /// `J v` products (GMRES only).
    pub jtimes_evals: u64,
    /// Last step size.
    pub last_step: f64,
    /// Last method order.
    pub last_order: u64,
}

/// The residual problem IDA solves, `F(t, y, y') = 0`, with its iteration matrix
/// `dF/dy + c_j dF/dy'` on a fixed compressed-column pattern.
pub trait DaeProblem: NewtonMatrix {
    /// `r = F(t, y, y')`.
    fn residual(&mut self, t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Flow;
    /// `dF/dy + c_j dF/dy'` at `(t, y, y')`, written into `values` on the pattern.
    fn iteration_matrix(
        &mut self,
        t: f64,
        cj: f64,
        y: &[f64],
        yp: &[f64],
        values: &mut [f64],
    ) -> Flow;
}

/// An integrator that takes one internal step at a time and interpolates within the last.
pub trait OneStep {
    /// The current time.
    fn time(&self) -> f64;
    /// One internal step towards `tout`; the time reached.
    fn one_step(&mut self, tout: f64) -> Result<f64, Failure>;
    /// The current state.
    fn state(&self) -> &[f64];
    /// The state at `t` within the last step.
    fn state_at(&mut self, t: f64, out: &mut [f64]) -> Result<(), Failure>;
}
