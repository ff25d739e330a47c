//! Scenes: the JSON input of a run, its defaults (MODEL.md section 1), overrides by dotted
//! key, and validation.
//!
//! A [`Scene`] is what the file says; a [`ValidScene`] is a scene every parameter of which
//! has been checked against MODEL.md's ranges. Code that takes a `ValidScene` takes it as
//! given and checks nothing again.

use crate::error::SceneError;
use crate::physics::initial::{self, Energy, Initial};
use crate::physics::kernel::Lucy;
use crate::physics::lattice::Lattice;
use crate::physics::model::{HeldBath, Model};
use crate::physics::thermo::Fluid;
use crate::physics::{Params, Transport};
use serde::{Deserialize, Serialize};
use serde_json::Value;

include!(concat!(env!("OUT_DIR"), "/scenes.rs"));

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

/// Particles up to which `auto` chooses faer's sparse LU without surface tension (the
/// `h` pattern); beyond, GMRES with the FFT preconditioner. Measured crossover (wall time
/// of a quench to t = 2e4, README "Scaling"): between 10x10 and 12x12.
pub const AUTO_DIRECT_MAX_PARTICLES: usize = 121;

/// As [`AUTO_DIRECT_MAX_PARTICLES`], with surface tension (the wider `2h` pattern, whose
/// LU fills sooner): measured between 8x8 and 10x10.
pub const AUTO_DIRECT_MAX_PARTICLES_2H: usize = 81;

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
}

/// Solver settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSpec {
    /// Integration method.
    pub method: Method,
    /// RK4 step; default 0.8 of the estimated stability limit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Relative tolerance of the adaptive integrators.
    pub rtol: f64,
    /// Absolute tolerance, on the scaled state: applied as is to x (O(1)) and times
    /// `N0 T` to U (O(N0 T)).
    pub atol: f64,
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
    /// CVODE: relative change of gamma = h beta_0 that triggers a new Newton matrix
    /// (CVODE's default 0.3); larger reuses factorisations longer.
    pub max_gamma_change: f64,
    /// CVODE with GMRES: the preconditioner's factorisation is kept while gamma stays
    /// within this factor of the gamma it was built with (and the Jacobian is current).
    pub prec_gamma_ratio: f64,
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            method: Method::Cvode,
            dt: None,
            rtol: 1e-6,
            atol: 1e-9,
            linear: LinearSpec::Auto,
            max_order: 5,
            max_steps: 500_000,
            initial_step: None,
            krylov_dim: 20,
            max_gamma_change: 0.3,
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
}

/// Where a scene came from: a built-in name or a file.
pub fn load_text(name_or_path: &str) -> Result<String, SceneError> {
    let path = std::path::Path::new(name_or_path);
    if path.is_file() {
        return std::fs::read_to_string(path)
            .map_err(|e| SceneError::new("scene", name_or_path, format!("a readable file ({e})")));
    }
    let key = name_or_path.trim_end_matches(".json");
    if let Some((_, text)) = BUILTIN_SCENES.iter().find(|(n, _)| *n == key) {
        return Ok((*text).to_string());
    }
    Err(SceneError::new(
        "scene",
        name_or_path,
        "a scene file or a built-in scene (see `demix scenes`)",
    ))
}

/// Parses scene text, applies `KEY=VALUE` overrides by dotted path, and deserialises.
pub fn parse(text: &str, overrides: &[String]) -> Result<Scene, SceneError> {
    let mut value: Value = serde_json::from_str(text)
        .map_err(|e| SceneError::new("scene", "(file)", format!("valid JSON ({e})")))?;
    for o in overrides {
        apply_override(&mut value, o)?;
    }
    serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        SceneError::new(&key, "(as given)", e.inner().to_string())
    })
}

/// Sets `key.path=value` in a JSON tree. The value is read as JSON, else as a string.
pub fn apply_override(root: &mut Value, assignment: &str) -> Result<(), SceneError> {
    let Some((key, raw)) = assignment.split_once('=') else {
        return Err(SceneError::new(
            "--set",
            assignment,
            "KEY=VALUE with a dotted key, e.g. initial.temperature=0.95",
        ));
    };
    let key = key.trim();
    let value: Value =
        serde_json::from_str(raw.trim()).unwrap_or_else(|_| Value::String(raw.trim().into()));
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(SceneError::new(
            "--set",
            assignment,
            "a dotted key such as run.t_end",
        ));
    }
    let mut node = root;
    for p in &parts[..parts.len() - 1] {
        let Value::Object(map) = node else {
            return Err(SceneError::new(key, raw, "a key inside a section"));
        };
        node = map
            .entry(p.to_string())
            .or_insert_with(|| Value::Object(Default::default()));
    }
    let Value::Object(map) = node else {
        return Err(SceneError::new(key, raw, "a key inside a section"));
    };
    let last = parts[parts.len() - 1].to_string();
    // Giving one of the two initial-energy keys replaces the other.
    if parts.len() == 2 && parts[0] == "initial" {
        match last.as_str() {
            "temperature" => {
                map.remove("energy_per_molecule");
            }
            "energy_per_molecule" => {
                map.remove("temperature");
            }
            _ => {}
        }
    }
    map.insert(last, value);
    Ok(())
}

/// A scene whose every parameter lies in MODEL.md's ranges.
#[derive(Clone, Debug)]
pub struct ValidScene {
    scene: Scene,
    output_times: Vec<f64>,
}

fn check(ok: bool, key: &str, value: f64, allowed: &str) -> Result<(), SceneError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(SceneError::new(key, crate::number::fmt_f64(value), allowed))
    }
}

impl Scene {
    /// `linear` with `auto` replaced by the solver it stands for on this scene's lattice
    /// and pattern ([`LinearSpec::automatic`]).
    pub fn resolve_linear(&self, linear: LinearSpec) -> LinearSpec {
        if linear != LinearSpec::Auto {
            return linear;
        }
        let l = &self.lattice;
        LinearSpec::automatic(
            l.particles_per_side.pow(l.dim as u32),
            self.surface_tension > 0.0,
        )
    }

    /// Checks every parameter against MODEL.md, before any work is done.
    pub fn validate(self) -> Result<ValidScene, SceneError> {
        let s = &self;
        let l = &s.lattice;
        if s.name.is_empty() || s.name.contains(['/', '\\']) || s.name.starts_with('.') {
            return Err(SceneError::new(
                "name",
                &s.name,
                "a non-empty name without path separators",
            ));
        }
        if l.dim != 2 && l.dim != 3 {
            return Err(SceneError::new("lattice.dim", l.dim.to_string(), "2 or 3"));
        }
        let max_n = if l.dim == 2 { 4096 } else { 256 };
        if l.particles_per_side == 0 || l.particles_per_side > max_n {
            return Err(SceneError::new(
                "lattice.particles_per_side",
                l.particles_per_side.to_string(),
                format!("an integer in 1..={max_n} for dim {}", l.dim),
            ));
        }
        check(l.side > 0.0, "lattice.box", l.side, "> 0")?;
        check(
            l.overlap > 1.0,
            "lattice.overlap",
            l.overlap,
            "> 1 (h = overlap * spacing must reach the nearest neighbours)",
        )?;
        let n = l.particles_per_side as f64;
        if !(2.0 * l.overlap < n) {
            return Err(SceneError::new(
                "lattice.particles_per_side",
                l.particles_per_side.to_string(),
                format!(
                    "> 2 * overlap = {}: the kernel range h = overlap * box / n must stay below \
                     half the periodic box, or a particle would meet its own periodic image \
                     among its neighbours",
                    crate::number::fmt_f64(2.0 * l.overlap)
                ),
            ));
        }
        let f = &s.fluid;
        check(
            f.density > 0.0 && f.density < 1.0,
            "fluid.density",
            f.density,
            "in (0, 1)",
        )?;
        check(
            f.alpha > 0.0 && f.alpha < 2.0,
            "fluid.alpha",
            f.alpha,
            "in (0, 2)",
        )?;
        check(
            f.delta > -1.0 && f.delta < 1.0,
            "fluid.delta",
            f.delta,
            "in (-1, 1)",
        )?;
        check(
            f.thermal_wavelength > 0.0,
            "fluid.thermal_wavelength",
            f.thermal_wavelength,
            "> 0",
        )?;
        let t = &s.transport;
        check(
            t.diffusion >= 0.0,
            "transport.diffusion",
            t.diffusion,
            ">= 0",
        )?;
        check(
            t.conductivity >= 0.0,
            "transport.conductivity",
            t.conductivity,
            ">= 0",
        )?;
        check(
            t.soret.is_finite(),
            "transport.soret",
            t.soret,
            "a finite number",
        )?;
        check(
            s.surface_tension >= 0.0,
            "surface_tension",
            s.surface_tension,
            ">= 0",
        )?;

        let i = &s.initial;
        let x = i.mass_fraction;
        check(x > 0.0 && x < 1.0, "initial.mass_fraction", x, "in (0, 1)")?;
        check(
            i.noise >= 0.0 && i.noise < 1.0,
            "initial.noise",
            i.noise,
            "in [0, 1)",
        )?;
        // The perturbed x_i = x (1 + noise u), shifted to mean x, stays within x (1 +- 2 noise).
        let (x_lo, x_hi) = (x * (1.0 - 2.0 * i.noise), x * (1.0 + 2.0 * i.noise));
        if i.stripes.is_none() && !(x_lo > 0.0 && x_hi < 1.0) {
            return Err(SceneError::new(
                "initial.noise",
                crate::number::fmt_f64(i.noise),
                format!(
                    "small enough that x (1 +- 2 noise) stays in (0, 1) for mass_fraction {}",
                    crate::number::fmt_f64(x)
                ),
            ));
        }
        let (x_lo, x_hi) = match i.stripes {
            None => (x_lo, x_hi),
            Some([lo, hi]) => {
                for (k, v) in [lo, hi].iter().enumerate() {
                    check(
                        *v > 0.0 && *v < 1.0,
                        &format!("initial.stripes[{k}]"),
                        *v,
                        "in (0, 1)",
                    )?;
                }
                let (a, b) = (lo.min(hi) * (1.0 - i.noise), lo.max(hi) * (1.0 + i.noise));
                if !(a > 0.0 && b < 1.0) {
                    return Err(SceneError::new(
                        "initial.noise",
                        crate::number::fmt_f64(i.noise),
                        format!(
                            "small enough that the stripes [{}, {}] stay in (0, 1) when \
                             perturbed by x (1 +- noise)",
                            crate::number::fmt_f64(lo),
                            crate::number::fmt_f64(hi)
                        ),
                    ));
                }
                (a, b)
            }
        };
        let fluid = Fluid::new(
            l.dim,
            f.density,
            f.alpha,
            f.delta,
            1.0,
            f.thermal_wavelength,
        );
        let t_max = match (i.temperature, i.energy_per_molecule) {
            (Some(t0), None) => {
                check(t0 > 0.0, "initial.temperature", t0, "> 0")?;
                t0
            }
            (None, Some(e)) => {
                check(
                    e.is_finite(),
                    "initial.energy_per_molecule",
                    e,
                    "a finite number",
                )?;
                // T = (2/D)(e + n0 a g(x)); g is a convex quadratic, so its extremes over
                // [x_lo, x_hi] are at the ends or at its vertex.
                let vertex = (f.alpha + f.delta) / (2.0 * f.alpha);
                let g_min = fluid.g(vertex.clamp(x_lo, x_hi));
                let g_max = fluid.g(x_lo).max(fluid.g(x_hi));
                // With N0 = 1 the particle fluid reads U as the energy per molecule.
                let t_min = fluid.temperature(vertex.clamp(x_lo, x_hi), e);
                if !(t_min > 0.0) {
                    return Err(SceneError::new(
                        "initial.energy_per_molecule",
                        crate::number::fmt_f64(e),
                        format!(
                            "large enough that every particle starts with T > 0 (here the \
                             coldest would start at T = {}); need e > {}",
                            crate::number::fmt_f64(t_min),
                            crate::number::fmt_f64(-f.density * fluid.a() * g_min)
                        ),
                    ));
                }
                (2.0 / l.dim as f64) * (e + f.density * fluid.a() * g_max)
            }
            (Some(_), Some(_)) => {
                return Err(SceneError::new(
                    "initial",
                    "both temperature and energy_per_molecule",
                    "exactly one of `temperature` or `energy_per_molecule`",
                ))
            }
            (None, None) => {
                return Err(SceneError::new(
                    "initial",
                    "neither temperature nor energy_per_molecule",
                    "exactly one of `temperature` or `energy_per_molecule`",
                ))
            }
        };
        if t.soret != 0.0 && !(t.soret * t.soret * t_max <= 4.0 * t.diffusion * t.conductivity) {
            return Err(SceneError::new(
                "transport.soret",
                crate::number::fmt_f64(t.soret),
                format!(
                    "|soret| <= sqrt(4 diffusion conductivity / T_max) = {} so that entropy \
                     cannot decrease (MODEL.md section 5, S0^2 T <= 4 D0 kappa at the initial \
                     T_max = {})",
                    crate::number::fmt_f64((4.0 * t.diffusion * t.conductivity / t_max).sqrt()),
                    crate::number::fmt_f64(t_max)
                ),
            ));
        }

        let r = &s.run;
        check(r.t_end > 0.0, "run.t_end", r.t_end, "> 0")?;
        let output_times = match &r.outputs {
            Outputs::Count(k) => {
                if *k == 0 || *k > 1_000_000 {
                    return Err(SceneError::new(
                        "run.outputs",
                        k.to_string(),
                        "a count in 1..=1000000 or a list of times",
                    ));
                }
                match r.spacing {
                    Spacing::Linear => (1..=*k).map(|j| r.t_end * j as f64 / *k as f64).collect(),
                    Spacing::Log => {
                        let t1 = r.first_output.unwrap_or(r.t_end / 1000.0);
                        check(
                            t1 > 0.0 && t1 <= r.t_end,
                            "run.first_output",
                            t1,
                            "in (0, t_end]",
                        )?;
                        if *k == 1 {
                            vec![r.t_end]
                        } else {
                            let ratio = (r.t_end / t1).ln();
                            let mut v: Vec<f64> = (0..*k)
                                .map(|j| t1 * (ratio * j as f64 / (*k - 1) as f64).exp())
                                .collect();
                            *v.last_mut().unwrap() = r.t_end;
                            v
                        }
                    }
                }
            }
            Outputs::Times(ts) => {
                if ts.is_empty() {
                    return Err(SceneError::new(
                        "run.outputs",
                        "[]",
                        "a non-empty list of times",
                    ));
                }
                let mut prev = 0.0;
                for (k, &tk) in ts.iter().enumerate() {
                    if !(tk > prev && tk <= r.t_end && tk.is_finite()) {
                        return Err(SceneError::new(
                            &format!("run.outputs[{k}]"),
                            crate::number::fmt_f64(tk),
                            "strictly increasing times in (0, t_end]",
                        ));
                    }
                    prev = tk;
                }
                ts.clone()
            }
        };
        if r.snapshots > output_times.len() + 1 {
            return Err(SceneError::new(
                "run.snapshots",
                r.snapshots.to_string(),
                format!(
                    "at most the number of outputs plus the initial one ({})",
                    output_times.len() + 1
                ),
            ));
        }
        if r.checkpoint_outputs == 0 {
            return Err(SceneError::new("run.checkpoint_outputs", "0", ">= 1"));
        }
        check(
            r.checkpoint_seconds > 0.0,
            "run.checkpoint_seconds",
            r.checkpoint_seconds,
            "> 0",
        )?;
        let sv = &s.solver;
        if let Some(dt) = sv.dt {
            check(dt > 0.0, "solver.dt", dt, "> 0")?;
        }
        check(
            sv.rtol > 0.0 && sv.rtol < 1.0,
            "solver.rtol",
            sv.rtol,
            "in (0, 1)",
        )?;
        check(sv.atol > 0.0, "solver.atol", sv.atol, "> 0")?;
        let has_fixed = s.baths.iter().any(|b| b.mode == BathMode::Fixed);
        if sv.method == Method::Ida && !has_fixed {
            return Err(SceneError::new(
                "solver.method",
                "ida",
                "rk4 or cvode (IDA is for scenes with a fixed-temperature bath)",
            ));
        }
        if !(1..=5).contains(&sv.max_order) {
            return Err(SceneError::new(
                "solver.max_order",
                sv.max_order.to_string(),
                "1 to 5",
            ));
        }
        if sv.max_steps == 0 {
            return Err(SceneError::new("solver.max_steps", "0", ">= 1"));
        }
        if let Some(h0) = sv.initial_step {
            check(h0 > 0.0, "solver.initial_step", h0, "> 0")?;
        }
        if !(1..=500).contains(&sv.krylov_dim) {
            return Err(SceneError::new(
                "solver.krylov_dim",
                sv.krylov_dim.to_string(),
                "1 to 500",
            ));
        }
        check(
            sv.max_gamma_change > 0.0,
            "solver.max_gamma_change",
            sv.max_gamma_change,
            "> 0",
        )?;
        check(
            sv.prec_gamma_ratio >= 1.0,
            "solver.prec_gamma_ratio",
            sv.prec_gamma_ratio,
            ">= 1",
        )?;
        let unknowns = 2 * l.particles_per_side.pow(l.dim as u32);
        if sv.method == Method::Cvode && sv.linear == LinearSpec::Dense && unknowns > 8192 {
            return Err(SceneError::new(
                "solver.linear",
                "dense",
                format!(
                    "faer or gmres for {unknowns} unknowns (dense LU is for cross-checks up to 8192 \
                     unknowns, i.e. 4096 particles)"
                ),
            ));
        }
        let lat = Lattice {
            dim: l.dim,
            n: l.particles_per_side,
            side: l.side,
        };
        let mut owner = vec![usize::MAX; lat.len()];
        for (b, bath) in s.baths.iter().enumerate() {
            let key = |k: &str| format!("baths[{b}].{k}");
            check(
                bath.temperature > 0.0,
                &key("temperature"),
                bath.temperature,
                "> 0",
            )?;
            if bath.mode == BathMode::Fixed && s.solver.method == Method::Rk4 {
                return Err(SceneError::new(
                    &key("mode"),
                    "fixed",
                    "penalty with solver.method = rk4 (a fixed temperature is an algebraic \
                     constraint: it needs IDA, chosen automatically with method cvode or ida)",
                ));
            }
            check(bath.rate > 0.0, &key("rate"), bath.rate, "> 0")?;
            let members = bath_members(&lat, &bath.shape)
                .map_err(|(k, v, a)| SceneError::new(&key(&k), v, a))?;
            if members.is_empty() {
                return Err(SceneError::new(
                    &key("shape"),
                    format!("{:?}", bath.shape),
                    "a region that holds at least one particle",
                ));
            }
            for i in members {
                if owner[i] != usize::MAX {
                    return Err(SceneError::new(
                        &key("shape"),
                        format!("{:?}", bath.shape),
                        format!(
                            "a region that does not overlap baths[{}] (particle {i} is in both)",
                            owner[i]
                        ),
                    ));
                }
                owner[i] = b;
            }
        }
        let mut scene = self;
        if scene.baths.iter().any(|b| b.mode == BathMode::Fixed) {
            // A fixed temperature makes the system a DAE: IDA, whatever method was asked.
            scene.solver.method = Method::Ida;
            scene.solver.linear = LinearSpec::Faer;
        }
        scene.solver.linear = scene.resolve_linear(scene.solver.linear);
        Ok(ValidScene {
            scene,
            output_times,
        })
    }
}

/// The particles a bath shape holds, or `(key, value, allowed)` if the shape is invalid.
pub fn bath_members(
    lat: &Lattice,
    shape: &BathShape,
) -> Result<Vec<usize>, (String, String, String)> {
    let d = lat.dim;
    let dl = lat.spacing();
    let fmt = crate::number::fmt_f64;
    let coords_ok = |k: &str, v: &[f64]| -> Result<(), (String, String, String)> {
        if v.len() != d || v.iter().any(|c| !c.is_finite()) {
            return Err((
                k.into(),
                format!("{v:?}"),
                format!("{d} finite coordinates"),
            ));
        }
        Ok(())
    };
    let n = lat.n;
    let mut out = Vec::new();
    match shape {
        BathShape::Line {
            orientation,
            at,
            width,
        } => {
            if !at.is_finite() {
                return Err(("at".into(), fmt(*at), "a finite coordinate".into()));
            }
            if *width == 0 || *width > n {
                return Err(("width".into(), width.to_string(), format!("1 to {n}")));
            }
            let centre = (at / dl).round() as i64;
            let lo = centre - (*width as i64 - 1) / 2;
            let rows: Vec<usize> = (0..*width as i64)
                .map(|k| (lo + k).rem_euclid(n as i64) as usize)
                .collect();
            let axis = match orientation {
                Orientation::Horizontal => 1,
                Orientation::Vertical => 0,
            };
            for i in 0..lat.len() {
                if rows.contains(&lat.coords(i)[axis]) {
                    out.push(i);
                }
            }
        }
        BathShape::Point { position } => {
            coords_ok("position", position)?;
            let mut c = [0i64; 3];
            for k in 0..d {
                c[k] = (position[k] / dl).round() as i64;
            }
            out.push(lat.index(c));
        }
        BathShape::Box { min, max } => {
            coords_ok("min", min)?;
            coords_ok("max", max)?;
            for i in 0..lat.len() {
                let p = lat.position(i);
                if (0..d).all(|k| p[k] >= min[k] && p[k] <= max[k]) {
                    out.push(i);
                }
            }
        }
        BathShape::Disk { center, radius } => {
            coords_ok("center", center)?;
            if !(*radius >= 0.0 && radius.is_finite()) {
                return Err(("radius".into(), fmt(*radius), ">= 0".into()));
            }
            for i in 0..lat.len() {
                let p = lat.position(i);
                let r2: f64 = (0..d)
                    .map(|k| {
                        let mut dx = (p[k] - center[k]).rem_euclid(lat.side);
                        if dx > 0.5 * lat.side {
                            dx -= lat.side;
                        }
                        dx * dx
                    })
                    .sum();
                if r2 <= radius * radius {
                    out.push(i);
                }
            }
        }
    }
    Ok(out)
}

impl ValidScene {
    /// The scene as validated (defaults filled in).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The lattice.
    pub fn lattice(&self) -> Lattice {
        let l = &self.scene.lattice;
        Lattice {
            dim: l.dim,
            n: l.particles_per_side,
            side: l.side,
        }
    }

    /// The kernel, `h = overlap * spacing`.
    pub fn kernel(&self) -> Lucy {
        let lat = self.lattice();
        Lucy::new(lat.dim, self.scene.lattice.overlap * lat.spacing())
    }

    /// Molecules per particle `N0 = n0 L^D / N_T`.
    pub fn molecules_per_particle(&self) -> f64 {
        self.scene.fluid.density * self.lattice().volume()
    }

    /// The particle fluid.
    pub fn fluid(&self) -> Fluid {
        let f = &self.scene.fluid;
        Fluid::new(
            self.scene.lattice.dim,
            f.density,
            f.alpha,
            f.delta,
            self.molecules_per_particle(),
            f.thermal_wavelength,
        )
    }

    /// The physics of this scene: what [`Model::new`] is built from.
    pub fn physics(&self) -> Params {
        let s = &self.scene;
        let lattice = self.lattice();
        Params {
            lattice,
            kernel: self.kernel(),
            fluid: self.fluid(),
            transport: Transport {
                diffusion: s.transport.diffusion,
                soret: s.transport.soret,
                conductivity: s.transport.conductivity,
            },
            surface_tension: s.surface_tension,
            baths: s
                .baths
                .iter()
                .enumerate()
                .map(|(b, spec)| HeldBath {
                    name: if spec.name.is_empty() {
                        format!("bath{b}")
                    } else {
                        spec.name.clone()
                    },
                    members: bath_members(&lattice, &spec.shape)
                        .expect("a valid scene's bath shapes are valid")
                        .into_iter()
                        .map(|i| i as u32)
                        .collect(),
                    target: spec.temperature,
                    rate: spec.rate,
                    fixed: spec.mode == BathMode::Fixed,
                })
                .collect(),
        }
    }

    /// The model of this scene, with exactly the terms it needs.
    pub fn model(&self) -> Model {
        Model::new(&self.physics())
    }

    /// The initial state's parameters.
    pub fn initial(&self) -> Initial {
        let i = &self.scene.initial;
        Initial {
            mass_fraction: i.mass_fraction,
            energy: match (i.temperature, i.energy_per_molecule) {
                (Some(t), _) => Energy::Temperature(t),
                (None, Some(e)) => Energy::PerMolecule(e),
                (None, None) => unreachable!("a valid scene gives one of temperature or energy"),
            },
            noise: i.noise,
            seed: i.seed,
            stripes: i.stripes,
        }
    }

    /// The scene's initial state (MODEL.md section 6), with its baths' heat variables.
    pub fn initial_state(&self) -> Vec<f64> {
        initial::initial_state(
            &self.lattice(),
            &self.fluid(),
            &self.initial(),
            self.scene.baths.len(),
        )
    }

    /// Output times after `t = 0`, increasing, the last equal to `t_end`.
    pub fn output_times(&self) -> &[f64] {
        &self.output_times
    }

    /// Output indices (0 = initial state) that also write snapshots, spread evenly and
    /// always including the first and the last when there are at least two.
    pub fn snapshot_indices(&self) -> Vec<usize> {
        let k = self.output_times.len();
        let s = self.scene.run.snapshots;
        match s {
            0 => vec![],
            1 => vec![k],
            _ => {
                let mut v: Vec<usize> = (0..s)
                    .map(|j| ((j as f64) * k as f64 / (s - 1) as f64).round() as usize)
                    .collect();
                v.dedup();
                v
            }
        }
    }

    /// Replaces the RK4 step (after the stability estimate has been made).
    pub fn set_dt(&mut self, dt: f64) {
        self.scene.solver.dt = Some(dt);
    }

    /// Replaces solver settings that keep the scene valid: a method other than IDA, a
    /// linear solver (dense only where validation allows it), positive tolerances and step.
    pub fn set_solver(
        &mut self,
        method: Method,
        linear: Option<LinearSpec>,
        rtol: Option<f64>,
        atol: Option<f64>,
        dt: Option<f64>,
    ) {
        let linear = linear.map(|l| self.scene.resolve_linear(l));
        let sv = &mut self.scene.solver;
        assert!(method != Method::Ida, "IDA needs a scene with a fixed bath");
        sv.method = method;
        if let Some(l) = linear {
            sv.linear = l;
        }
        if let Some(r) = rtol {
            assert!(r > 0.0 && r < 1.0);
            sv.rtol = r;
        }
        if let Some(a) = atol {
            assert!(a > 0.0);
            sv.atol = a;
        }
        if let Some(d) = dt {
            assert!(d > 0.0);
            sv.dt = Some(d);
        }
    }
}
