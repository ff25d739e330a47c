//! The fluctuations report's lattices and runs: a scene above `T_c`, its sampler, and its
//! dynamics from the sampler's last state, in a work directory.

use demix::app::run::{run, scene_spectrum, RunOptions};
use demix::app::sample::{sample, SampleOptions, SampleSettings, SampleSummary};
use demix::app::summary::{PairReport, SolverReport, StochasticReport, WindowReport};
use demix::error::Error;
use demix::integrate::stability::mode_symbol;
use demix::physics::gaussian::Gaussian;
use demix::physics::lattice::OffsetWeights;
use demix::scene::{self, ValidScene};
use std::path::{Path, PathBuf};

/// A lattice case: `dim`, `q`, `k_B`, `D0` on 8x8 (2D) or 6^3 (3D) of `N0 = 9.49` at
/// `x = 1/2`, `T = 1.3`.
#[derive(Clone, Copy, Debug)]
pub struct Case {
    /// Space dimension.
    pub dim: usize,
    /// Surface tension.
    pub q: f64,
    /// `k_B`.
    pub k_b: f64,
    /// `D0`.
    pub d0: f64,
    /// Particles per side.
    pub n: usize,
}

impl Case {
    /// The default lattice of `dim` (8x8 or 6^3).
    pub fn new(dim: usize, q: f64, k_b: f64, d0: f64) -> Self {
        let n = if dim == 2 { 8 } else { 6 };
        Case { dim, q, k_b, d0, n }
    }

    /// A label for tables.
    pub fn label(&self) -> String {
        let side = if self.dim == 2 {
            format!("{0}x{0}", self.n)
        } else {
            format!("{}^3", self.n)
        };
        format!("{}D {side}, q = {}", self.dim, self.q)
    }

    /// The scene with `sets` (the method among them) applied.
    pub fn scene(&self, sets: &[String]) -> Result<ValidScene, Error> {
        let text = format!(
            r#"{{ "name": "fluctuations", "lattice": {{ "dim": {}, "particles_per_side": {},
            "box": {} }}, "transport": {{ "diffusion": {} }}, "surface_tension": {},
            "initial": {{ "mass_fraction": 0.5, "temperature": 1.3 }},
            "fluctuations": {{ "k_B": {} }},
            "solver": {{ "method": "euler_maruyama" }},
            "run": {{ "t_end": 100, "snapshots": 0 }} }}"#,
            self.dim,
            self.n,
            5.625 * self.n as f64,
            self.d0,
            self.q,
            self.k_b
        );
        Ok(scene::parse(&text, sets)?.validate()?)
    }

    /// Euler-Maruyama's stability limit `2 / rho` at the uniform start.
    pub fn euler_limit(&self) -> Result<f64, Error> {
        let sp = scene_spectrum(&self.scene(&[])?)?;
        Ok(2.0 / sp.spectral.rho)
    }

    /// The slowest mode's relaxation time `-1 / lambda` (of `m = (1, 0, 0)`, at the
    /// uniform state), from the lattice symbol.
    pub fn tau(&self) -> Result<f64, Error> {
        let sc = self.scene(&[])?;
        let p = sc.physics();
        let u = p.fluid.energy(0.5, 1.3);
        let l = mode_symbol(&p, 0.5, u, [1, 0, 0])
            .map_err(|what| Error::Unphysical { what, t: 0.0 })?;
        let tr = l[0][0] + l[1][1];
        let det = l[0][0] * l[1][1] - l[0][1] * l[1][0];
        let slow = tr / 2.0 + (tr * tr / 4.0 - det).max(0.0).sqrt();
        Ok(-1.0 / slow)
    }

    /// The Gaussian theory about `(1/2, t)`.
    pub fn gaussian(&self, t: f64) -> Result<Gaussian, Error> {
        let sc = self.scene(&[])?;
        let p = sc.physics();
        let w = OffsetWeights::new(&p.lattice, &p.kernel);
        let coef = sc.model().mu_hat_coefficient();
        Ok(Gaussian::new(p.lattice, w, p.fluid, coef, 0.5, t, self.k_b))
    }
}

/// A sampler's equilibrium: its summary and its last state's snapshot.
pub struct Reference {
    /// The summary.
    pub summary: SampleSummary,
    /// The last row's snapshot.
    pub snapshot: PathBuf,
    /// Its directory.
    pub dir: PathBuf,
}

/// The sampler of `case` into `dir`: `sweeps` (a tenth burn-in), a row every `every`.
pub fn reference(case: &Case, dir: &Path, sweeps: u64, every: u64) -> Result<Reference, Error> {
    let sets = ["run.snapshots=1".into(), "run.snapshot_format=csv".into()];
    let sc = case.scene(&sets)?;
    let settings = SampleSettings::new(sweeps, None, Some(every))?;
    let opts = SampleOptions {
        out: dir.to_path_buf(),
        force: true,
        quiet: true,
        settings,
        interrupt: None,
    };
    let summary = sample(sc, &opts)?;
    let snapshot = dir.join(format!("snapshots/{:04}.csv", settings.rows()));
    Ok(Reference {
        summary,
        snapshot,
        dir: dir.to_path_buf(),
    })
}

/// A stochastic scheme's report: a fixed-step scheme's or the pair scheme's.
pub enum Scheme {
    /// Euler-Maruyama or the trapezoidal scheme.
    Fixed(StochasticReport),
    /// The Metropolis-adjusted pair steps.
    Pairs(PairReport),
}

/// What one dynamics run measured.
pub struct Dynamics {
    /// The equilibrium window.
    pub window: WindowReport,
    /// The scheme's report.
    pub solver: Scheme,
    /// Its directory.
    pub dir: PathBuf,
    /// The physical time it ran.
    pub time: f64,
}

impl Dynamics {
    /// The fixed-step scheme's report (none for the pair scheme).
    pub fn fixed(&self) -> Option<&StochasticReport> {
        match &self.solver {
            Scheme::Fixed(r) => Some(r),
            Scheme::Pairs(_) => None,
        }
    }

    /// The pair scheme's report (none for a fixed-step scheme).
    pub fn pairs(&self) -> Option<&PairReport> {
        match &self.solver {
            Scheme::Pairs(r) => Some(r),
            Scheme::Fixed(_) => None,
        }
    }

    /// Wall seconds inside the integrator's steps.
    pub fn wall_s(&self) -> f64 {
        match &self.solver {
            Scheme::Fixed(r) => r.integrator_wall_s,
            Scheme::Pairs(r) => r.integrator_wall_s,
        }
    }

    /// The run's cost of a step in right-hand sides.
    pub fn rhs_equivalents_per_step(&self) -> Option<f64> {
        match &self.solver {
            Scheme::Fixed(r) => r.rhs_equivalents_per_step,
            Scheme::Pairs(r) => r.rhs_equivalents_per_step,
        }
    }
}

/// The dynamics of `case` with `sets` (method, step) from `r`'s last state into `dir`:
/// `outputs` outputs `spacing` apart, all averaged.
pub fn dynamics(
    case: &Case,
    r: &Reference,
    dir: &Path,
    outputs: usize,
    spacing: f64,
    sets: &[String],
) -> Result<Dynamics, Error> {
    let mut all = vec![
        format!("run.t_end={}", outputs as f64 * spacing),
        format!("run.outputs={outputs}"),
        "run.spacing=linear".into(),
        "run.average_from=0".into(),
        format!("run.checkpoint_outputs={}", outputs.max(1)),
    ];
    all.extend_from_slice(sets);
    let sc = case.scene(&all)?;
    let opts = RunOptions {
        out: dir.to_path_buf(),
        force: true,
        init: Some(r.snapshot.clone()),
        quiet: true,
        ..Default::default()
    };
    let s = run(sc, &opts)?;
    let solver = match s.solver {
        Some(SolverReport::EulerMaruyama(r)) | Some(SolverReport::Trapezoidal(r)) => {
            Scheme::Fixed(r)
        }
        Some(SolverReport::MetropolisPairs(r)) => Scheme::Pairs(r),
        other => panic!("a stochastic run reported {other:?}"),
    };
    Ok(Dynamics {
        window: s.window.expect("an averaged run"),
        solver,
        dir: dir.to_path_buf(),
        time: outputs as f64 * spacing,
    })
}
