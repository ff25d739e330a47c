//! The scene file's sections as serde structs, with MODEL.md section 1's defaults for what a
//! file leaves out, and the choices that `solver.linear = auto` and `run.snapshot_format =
//! auto` stand for.

use crate::physics::lattice::Lattice;
use serde::{Deserialize, Serialize};

/// The lattice: `dim`, `particles_per_side`, `box`, `overlap` (`h = overlap * spacing`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct LatticeSpec {
    /// Space dimension, 2 or 3.
    pub dim: usize,
    /// Lattice side `n`; `n^D` particles.
    pub particles_per_side: usize,
    /// Periodic box side `L`, in molecular lengths.
    #[serde(rename = "box")]
    pub side: f64,
    /// `s = h / spacing`.
    pub overlap: f64,
}

impl LatticeSpec {
    /// The lattice this section describes.
    pub fn lattice(&self) -> Lattice {
        Lattice {
            dim: self.dim,
            n: self.particles_per_side,
            side: self.side,
        }
    }
}

impl Default for LatticeSpec {
    fn default() -> Self {
        LatticeSpec {
            dim: 2,
            particles_per_side: 64,
            side: 360.0,
            overlap: 2.5,
        }
    }
}

/// The van der Waals fluid: `density` (`n0`), `alpha`, `delta`, `thermal_wavelength`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FluidSpec {
    /// Reduced density `n0 = n0* b`.
    pub density: f64,
    /// `alpha = 1 - a_AB / a`.
    pub alpha: f64,
    /// `delta = (a_BB - a_AA)/(a_AA + a_BB)`.
    pub delta: f64,
    /// `lambda_c`, the thermal wavelength at `T = 1`.
    pub thermal_wavelength: f64,
}

impl Default for FluidSpec {
    fn default() -> Self {
        FluidSpec {
            density: 0.3,
            alpha: 1.0,
            delta: 0.0,
            thermal_wavelength: 0.06,
        }
    }
}

/// Transport constants: `diffusion` (`D0`), `soret` (`S0`), `conductivity` (`kappa`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TransportSpec {
    /// `D0`; argon-like 0.01.
    pub diffusion: f64,
    /// `S0`; 0 in every published run.
    pub soret: f64,
    /// `kappa`; argon-like 0.45.
    pub conductivity: f64,
}

impl Default for TransportSpec {
    fn default() -> Self {
        TransportSpec {
            diffusion: 0.01,
            soret: 0.0,
            conductivity: 0.45,
        }
    }
}

/// The initial state (MODEL.md section 6).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct InitialSpec {
    /// Mean mass fraction of A.
    pub mass_fraction: f64,
    /// Uniform initial temperature (give this or `energy_per_molecule`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub temperature: Option<f64>,
    /// Uniform energy per molecule, `U_i = N0 e` (give this or `temperature`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy_per_molecule: Option<f64>,
    /// Relative amplitude of the uniform perturbation of `x_i`.
    pub noise: f64,
    /// Seed of the perturbation.
    pub seed: u64,
    /// Two mass fractions `[low, high]`: the lower half of the lattice (`i_y < n/2`) starts
    /// at `low`, the upper half at `high`, each perturbed by `noise` (instead of the uniform
    /// `mass_fraction`, which is then ignored). Flat interfaces, or states near x = 0 and 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stripes: Option<[f64; 2]>,
}

impl Default for InitialSpec {
    fn default() -> Self {
        InitialSpec {
            mass_fraction: 0.5,
            temperature: None,
            energy_per_molecule: None,
            noise: 0.002,
            seed: 1,
            stripes: None,
        }
    }
}

/// How many outputs, or at which times.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Outputs {
    /// This many output times after `t = 0`, spaced by `run.spacing`.
    Count(usize),
    /// These output times, increasing, in `(0, t_end]`.
    Times(Vec<f64>),
}

/// Spacing of a counted set of outputs.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Spacing {
    /// Geometric from `first_output` to `t_end`.
    Log,
    /// Equal steps from `t_end / count` to `t_end`.
    Linear,
}

/// The run: horizon and outputs.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RunSpec {
    /// Final time.
    pub t_end: f64,
    /// Output times after the initial one (which is always written).
    pub outputs: Outputs,
    /// Spacing of a counted set of outputs.
    pub spacing: Spacing,
    /// First output time for log spacing; default `t_end / 1000`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_output: Option<f64>,
    /// How many outputs (the initial one included) also write snapshots and images.
    pub snapshots: usize,
    /// Write a checkpoint after every this many outputs.
    pub checkpoint_outputs: usize,
    /// Write a checkpoint after this many wall seconds, also between outputs.
    pub checkpoint_seconds: f64,
    /// The snapshots' file format; `auto` is resolved at validation
    /// ([`SnapshotFormat::automatic`]), so a run's `scene.json` names the one it wrote.
    pub snapshot_format: SnapshotFormat,
    /// The time from which outputs are averaged into the equilibrium files
    /// (`structure_mean.csv`, `histograms.csv`, `modes.csv`, `autocorrelation.csv`);
    /// none by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub average_from: Option<f64>,
}

/// File format of a run's snapshots.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum SnapshotFormat {
    /// Text, one row per particle with its position (`NNNN.csv`).
    Csv,
    /// A NumPy float64 array, the channels on the last axis (`NNNN.npy`, `fields.json`).
    Npy,
    /// VTK XML ImageData for ParaView (`NNNN.vti`, `snapshots.pvd`).
    Vti,
    /// Chosen by lattice size at validation ([`SnapshotFormat::automatic`]).
    Auto,
}

/// Particles up to which `auto` writes CSV snapshots; beyond, npy. 128 x 128 (25^3 in
/// 3D): the largest lattice of the paper's Table I (E4), so every Table I run keeps
/// snapshots a spreadsheet or `pandas.read_csv` opens, each about a megabyte. The binary
/// formats hold 8 bytes per channel and particle (npy: a 128-byte header and `8 C N`
/// bytes); CSV holds the index and positions too, at up to 24 characters per number in
/// shortest round-trip form: 2.6 to 3.2 times the npy size, slower to write on large
/// lattices and tens of times slower to read (the report docs/snapshots/formats.md of
/// `cargo bench --bench snapshots`). Beyond, text stops being cheap: a CSV snapshot is
/// 7 MB at 256 x 256 (the scaling target, Figs. 9-10) and 34 MB at 64^3, where writing
/// and reading it take a large fraction of a second.
pub const AUTO_CSV_MAX_PARTICLES: usize = 16_384;

impl SnapshotFormat {
    /// The name a scene spells it with (and the file extension).
    pub fn name(&self) -> &'static str {
        match self {
            SnapshotFormat::Csv => "csv",
            SnapshotFormat::Npy => "npy",
            SnapshotFormat::Vti => "vti",
            SnapshotFormat::Auto => "auto",
        }
    }

    /// The format `auto` stands for on a lattice of `particles`: CSV up to
    /// [`AUTO_CSV_MAX_PARTICLES`], npy beyond. npy rather than vti: it is the smaller file
    /// (no XML, no per-array counts), loads with one call in NumPy, the tool most analyses
    /// use, without VTK, and its array is the lattice as NumPy indexes it; vti is one
    /// setting away for ParaView.
    pub fn automatic(particles: usize) -> SnapshotFormat {
        if particles <= AUTO_CSV_MAX_PARTICLES {
            SnapshotFormat::Csv
        } else {
            SnapshotFormat::Npy
        }
    }

    /// This format with `auto` replaced by the one it stands for on `scene`'s lattice.
    pub(crate) fn resolved(self, scene: &Scene) -> SnapshotFormat {
        if self != SnapshotFormat::Auto {
            return self;
        }
        let l = &scene.lattice;
        SnapshotFormat::automatic(l.particles_per_side.pow(l.dim as u32))
    }
}

impl Default for RunSpec {
    fn default() -> Self {
        RunSpec {
            t_end: 10_000.0,
            outputs: Outputs::Count(60),
            spacing: Spacing::Log,
            first_output: None,
            snapshots: 5,
            checkpoint_outputs: 1,
            checkpoint_seconds: 300.0,
            snapshot_format: SnapshotFormat::Auto,
            average_from: None,
        }
    }
}

/// Integration method.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Classical fixed-step fourth-order Runge-Kutta (the paper's integrator).
    Rk4,
    /// SUNDIALS CVODE, BDF with Newton (issue 3).
    Cvode,
    /// SUNDIALS IDA, for fixed-temperature baths (issue 5).
    Ida,
    /// Euler-Maruyama, fixed step: the explicit scheme of the fluctuating equations
    /// (MODEL.md section 9).
    #[serde(rename = "euler_maruyama")]
    EulerMaruyama,
    /// The drift-implicit trapezoidal scheme (Crank-Nicolson on the drift, the noise
    /// explicit), fixed step: steps past the explicit limit of stiff scenes.
    Trapezoidal,
    /// Metropolis-adjusted pair steps (MODEL.md section 10): each pair's Euler-Maruyama
    /// step accepted or refused by Metropolis-Hastings, so the equilibrium is exactly
    /// `exp(S / k_B)` at any step and no state leaves the physical domain. The default of
    /// a fluctuating scene that names no method.
    #[serde(rename = "metropolis_pairs")]
    MetropolisPairs,
}

impl Method {
    /// The name a scene spells it with.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Rk4 => "rk4",
            Method::Cvode => "cvode",
            Method::Ida => "ida",
            Method::EulerMaruyama => "euler_maruyama",
            Method::Trapezoidal => "trapezoidal",
            Method::MetropolisPairs => "metropolis_pairs",
        }
    }

    /// Whether this is a fixed-step method of the fluctuating equations.
    pub fn is_stochastic(&self) -> bool {
        matches!(
            self,
            Method::EulerMaruyama | Method::Trapezoidal | Method::MetropolisPairs
        )
    }

    /// Whether this method takes fixed steps (`solver.dt`).
    pub fn is_fixed_step(&self) -> bool {
        matches!(self, Method::Rk4) || self.is_stochastic()
    }
}

/// Thermal fluctuations (MODEL.md section 9).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FluctuationsSpec {
    /// `k_B` in the model's units: 0 (the default) is the deterministic system, 1 the
    /// physical value (particles of `N0` molecules); `k_B < 1` stands for particles of
    /// `N0 / k_B` molecules with the same transport.
    #[serde(rename = "k_B")]
    pub k_b: f64,
    /// Seed of the noise; left out, the initial state's seed (filled in at validation, so
    /// a run's `scene.json` names the one used).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

impl FluctuationsSpec {
    /// Off and without a seed: left out of a written scene, which then reads as before
    /// fluctuations existed.
    pub fn is_off(&self) -> bool {
        self.k_b == 0.0 && self.seed.is_none()
    }
}

/// Linear solver of CVODE's Newton systems.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum LinearSpec {
    /// faer sparse LU on the Jacobian's pattern (symbolic analysis once, numeric per update).
    Faer,
    /// SUNDIALS dense LU (small cross-checks only).
    Dense,
    /// SUNDIALS SPGMR, preconditioned by the faer LU of the within-h part of I - gamma J.
    Gmres,
    /// SUNDIALS SPGMR, matrix-free, preconditioned by the FFT inverse of the
    /// lattice-averaged I - gamma J: the solver that scales to large lattices.
    #[serde(rename = "gmres_fft")]
    GmresFft,
    /// Chosen by lattice size and pattern at validation ([`LinearSpec::automatic`]).
    Auto,
}

/// How GMRES orthogonalises each new Krylov vector against the basis.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum GramSchmidt {
    /// Modified Gram-Schmidt (SUNDIALS' default): one dot product and one update per basis
    /// vector, each a pass over the vector, in turn.
    #[default]
    Modified,
    /// Classical Gram-Schmidt with SUNDIALS' reorthogonalisation test: the dot products
    /// with the whole basis in one fused pass (`N_VDotProdMulti`) and the update as one
    /// linear combination; fewer passes, less robust when the basis is nearly dependent.
    Classical,
}

/// Particles up to which `auto` chooses faer's sparse LU without surface tension (the
/// `h` pattern); beyond, GMRES with the FFT preconditioner. Measured by `make
/// targets-report` (docs/targets/targets.md, "The `auto` crossover"; `tests/it/claims.rs`
/// keeps the two within one measured step).
pub const AUTO_DIRECT_MAX_PARTICLES: usize = 121;

/// As [`AUTO_DIRECT_MAX_PARTICLES`], with surface tension (the wider `2h` pattern). The
/// same report measured the crossover at the same side as without.
pub const AUTO_DIRECT_MAX_PARTICLES_2H: usize = 121;

impl LinearSpec {
    /// The name a scene spells it with.
    pub fn name(&self) -> &'static str {
        match self {
            LinearSpec::Faer => "faer",
            LinearSpec::Dense => "dense",
            LinearSpec::Gmres => "gmres",
            LinearSpec::GmresFft => "gmres_fft",
            LinearSpec::Auto => "auto",
        }
    }

    /// The solver `auto` stands for on a lattice of `particles` with or without the `2h`
    /// pattern of surface tension: faer's LU while its fill is affordable, the FFT-
    /// preconditioned GMRES beyond.
    pub fn automatic(particles: usize, reach_2h: bool) -> LinearSpec {
        let max = if reach_2h {
            AUTO_DIRECT_MAX_PARTICLES_2H
        } else {
            AUTO_DIRECT_MAX_PARTICLES
        };
        if particles <= max {
            LinearSpec::Faer
        } else {
            LinearSpec::GmresFft
        }
    }

    /// This solver with `auto` replaced by the one it stands for on `scene`'s lattice and
    /// pattern ([`LinearSpec::automatic`]); any other solver as it is.
    pub(crate) fn resolved(self, scene: &Scene) -> LinearSpec {
        if self != LinearSpec::Auto {
            return self;
        }
        let l = &scene.lattice;
        LinearSpec::automatic(
            l.particles_per_side.pow(l.dim as u32),
            scene.surface_tension > 0.0,
        )
    }
}

/// Solver settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSpec {
    /// Integration method.
    pub method: Method,
    /// Fixed step of RK4 and the stochastic methods; default RK4's 0.8 of its estimated
    /// stability limit, Euler-Maruyama's and the trapezoidal scheme's the fractions of the
    /// explicit limit that `demix check` prints.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Relative tolerance of the adaptive integrators.
    pub rtol: f64,
    /// Absolute tolerance, on the scaled state: applied as is to x (O(1)) and times
    /// `N0 T` to U (O(N0 T)). A scene that leaves it out gets
    /// [`ATOL_PER_RTOL`]` * rtol`, filled in at validation (so a run's `scene.json`
    /// records the value used); a given value must not exceed `rtol`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub atol: Option<f64>,
    /// CVODE: linear solver of the Newton systems.
    pub linear: LinearSpec,
    /// CVODE: largest BDF order, 1 to 5.
    pub max_order: usize,
    /// CVODE: most steps between two outputs.
    pub max_steps: u64,
    /// CVODE: first step; default CVODE's own estimate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_step: Option<f64>,
    /// CVODE with GMRES: Krylov subspace dimension.
    pub krylov_dim: usize,
    /// CVODE with GMRES: the orthogonalisation of the Krylov basis.
    pub gram_schmidt: GramSchmidt,
    /// CVODE: relative change of gamma = h beta_0 that triggers a new Newton matrix
    /// (CVODE's default 0.3); larger reuses factorisations longer.
    pub max_gamma_change: f64,
    /// CVODE with GMRES: the Krylov iteration stops when the preconditioned residual is
    /// below `eps_lin` times the Newton iteration's convergence tolerance (CVODE's
    /// `eplifac`, default 0.05); larger takes fewer Krylov iterations per Newton iteration.
    pub eps_lin: f64,
    /// CVODE with GMRES: the preconditioner's factorisation is kept while gamma stays
    /// within this factor of the gamma it was built with (and the Jacobian is current).
    pub prec_gamma_ratio: f64,
}

/// The default `solver.atol` per unit of `solver.rtol`: `atol = 1e-3 * rtol` (1e-9 at the
/// default rtol 1e-6). The absolute tolerance on x then stays below the relative one for
/// every mass fraction above 1e-3, so a tighter `rtol` alone tightens the whole error test.
pub const ATOL_PER_RTOL: f64 = 1e-3;

impl SolverSpec {
    /// The absolute tolerance: `atol` as given, else [`ATOL_PER_RTOL`]` * rtol`.
    pub fn absolute_tolerance(&self) -> f64 {
        self.atol.unwrap_or(ATOL_PER_RTOL * self.rtol)
    }
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            method: Method::Cvode,
            dt: None,
            rtol: 1e-6,
            atol: None,
            linear: LinearSpec::Auto,
            max_order: 5,
            max_steps: 500_000,
            initial_step: None,
            krylov_dim: 20,
            gram_schmidt: GramSchmidt::Modified,
            max_gamma_change: 0.3,
            eps_lin: 0.05,
            prec_gamma_ratio: 4.0,
        }
    }
}

/// The region a bath holds.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum BathShape {
    /// Whole lattice rows (`horizontal`, at a y) or columns (`vertical`, at an x),
    /// `width` particles wide, centred on the row or column nearest `at`.
    Line {
        /// `horizontal` or `vertical`.
        orientation: Orientation,
        /// The coordinate of the line, in box units.
        at: f64,
        /// Rows or columns held.
        #[serde(default = "one")]
        width: usize,
    },
    /// The particle nearest `position`.
    Point {
        /// A position in the box.
        position: Vec<f64>,
    },
    /// The particles with `min <= position <= max` in every coordinate.
    Box {
        /// Lower corner.
        min: Vec<f64>,
        /// Upper corner.
        max: Vec<f64>,
    },
    /// The particles within `radius` (minimum image) of `center`.
    Disk {
        /// Centre.
        center: Vec<f64>,
        /// Radius.
        radius: f64,
    },
}

fn one() -> usize {
    1
}

/// Orientation of a line bath.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Orientation {
    /// A row: constant y.
    Horizontal,
    /// A column: constant x.
    Vertical,
}

impl BathShape {
    /// The same region in a box `factor` times as large: every position and length in box
    /// units multiplied (a line's width, in particles, is kept).
    pub fn scale(&mut self, factor: f64) {
        match self {
            BathShape::Line { at, .. } => *at *= factor,
            BathShape::Point { position } => position.iter_mut().for_each(|c| *c *= factor),
            BathShape::Box { min, max } => min
                .iter_mut()
                .chain(max.iter_mut())
                .for_each(|c| *c *= factor),
            BathShape::Disk { center, radius } => {
                center.iter_mut().for_each(|c| *c *= factor);
                *radius *= factor;
            }
        }
    }
}

/// How a bath holds its temperature.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum BathMode {
    /// The paper's eq. 34: `lambda_g (T* - T_i)` added to `dU_i/dt`.
    Penalty,
    /// `T_i = T*` exactly (a differential-algebraic system, solved by IDA).
    Fixed,
}

/// A region held at a temperature.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BathSpec {
    /// A label for the trace column `heat_<name>`; default `bath<k>`.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub name: String,
    /// The region: `{"line": {"orientation": "horizontal", "at": 180, "width": 1}}`,
    /// `{"point": {"position": [180, 180]}}`, `{"box": {"min": [..], "max": [..]}}` or
    /// `{"disk": {"center": [..], "radius": r}}`.
    pub shape: BathShape,
    /// Target temperature `T*`.
    pub temperature: f64,
    /// `penalty` or `fixed`.
    #[serde(default = "penalty")]
    pub mode: BathMode,
    /// `lambda_g` of a penalty bath, energy per time per temperature.
    #[serde(default = "default_rate")]
    pub rate: f64,
}

fn penalty() -> BathMode {
    BathMode::Penalty
}

fn default_rate() -> f64 {
    10.0
}

/// A scene as written in its file, with MODEL.md's defaults for what it leaves out.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Short name; the default output dir is `runs/<name>`.
    pub name: String,
    /// One line on what the scene shows.
    #[serde(default)]
    pub description: String,
    /// Lattice section.
    #[serde(default)]
    pub lattice: LatticeSpec,
    /// Fluid section.
    #[serde(default)]
    pub fluid: FluidSpec,
    /// Transport section.
    #[serde(default)]
    pub transport: TransportSpec,
    /// The `q` of MODEL.md section 4.
    #[serde(default)]
    pub surface_tension: f64,
    /// Initial state.
    #[serde(default)]
    pub initial: InitialSpec,
    /// Regions held at a temperature (MODEL.md section 5, `bath_i`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub baths: Vec<BathSpec>,
    /// Horizon and outputs.
    #[serde(default)]
    pub run: RunSpec,
    /// Solver settings.
    #[serde(default)]
    pub solver: SolverSpec,
    /// Thermal fluctuations (off by default).
    #[serde(default, skip_serializing_if = "FluctuationsSpec::is_off")]
    pub fluctuations: FluctuationsSpec,
}
