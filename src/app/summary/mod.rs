//! What a run reports: `derived.json` (what `demix check` prints) and `summary.json`, as
//! typed records that are written and read back with serde. The keys are the files'
//! keys; a record read back refuses keys it does not know.

use crate::app::memory::MemoryEstimate;
use crate::integrate::stability::{Estimate, LatticeSpectrum, StartSpectrum};
use crate::io::checkpoint::History;
use crate::physics::lattice::OffsetWeights;
use crate::physics::model::Terms;
use crate::physics::observe::Observables;
use crate::physics::simd::InstructionSet;
use crate::physics::thermo::Fluid;
use crate::physics::Params;
use crate::scene::ValidScene;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

mod solver;

pub use solver::{
    rhs_equivalents_per_step, vector_passes_per_step, NewtonReport, PairReport, SolverReport,
    StochasticReport,
};

/// How `rk4_dt_max` is obtained by power iteration (reported beside it).
pub const DT_MAX_METHOD: &str = "estimate: 2.785 / spectral radius of the Jacobian at the \
     initial state, by power iteration on central finite-difference J v (converged to 1e-4)";

/// How `rk4_dt_max` is obtained from the Fourier symbol (reported beside it).
pub const DT_MAX_SYMBOL_METHOD: &str = "bound: 2.785 / spectral radius, the radius being \
     (1 + noise) times the largest max |lambda(k)| of the Jacobian's 2x2 Fourier symbols at \
     the uniform states x (1 - 2 noise), x and x (1 + 2 noise) (the initial state is \
     uniform up to its noise)";

/// How `lattice_spectrum` is obtained at a state that is not uniform (reported beside it).
pub const LATTICE_SPECTRUM_METHOD: &str = "eigenvalues of the 2x2 Fourier symbols of the \
     Jacobian at the initial state, its blocks averaged over particles per lattice offset";

/// How `lattice_spectrum` is obtained at a state uniform up to its noise.
pub const LATTICE_SPECTRUM_SYMBOL_METHOD: &str = "eigenvalues of the 2x2 Fourier symbols \
     of the Jacobian at the mean initial state (uniform: exactly block-circulant)";

/// How far the Jacobian couples particles: `h` by the pair fluxes, `2h` with surface tension.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Reach {
    /// Neighbours within the kernel support.
    #[serde(rename = "h")]
    H,
    /// Neighbours of neighbours (surface tension's `mu_hat`).
    #[serde(rename = "2h")]
    TwoH,
}

impl Reach {
    /// The reach of a model with or without surface tension.
    pub fn of(surface_tension: bool) -> Self {
        if surface_tension {
            Reach::TwoH
        } else {
            Reach::H
        }
    }
}

/// Which terms of MODEL.md a scene switches on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TermsUsed {
    /// The square-gradient term (`mu_hat`).
    pub surface_tension: bool,
    /// Thermal diffusion.
    pub soret: bool,
    /// At least one heat bath.
    pub bath: bool,
}

/// One heat bath of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BathInfo {
    /// Its label.
    pub name: String,
    /// Particles it holds.
    pub particles: usize,
    /// Its temperature `T*`.
    pub temperature: f64,
    /// Its rate `lambda_g`.
    pub rate: f64,
}

/// The derived parameters of a scene (`derived.json`, `demix check`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Derived {
    /// Scene name.
    pub name: String,
    /// An upper bound of the run's peak memory, by part, for its solver settings: of one
    /// rank in a distributed run (its `ranks` says how many).
    #[serde(default)]
    pub memory_estimate: Option<MemoryEstimate>,
    /// Dimension.
    pub dim: usize,
    /// Particles.
    pub particles: usize,
    /// `N0`, molecules per particle.
    pub molecules_per_particle: f64,
    /// Molecules in the box.
    pub molecules: f64,
    /// Lattice spacing.
    pub spacing: f64,
    /// Kernel support `h`.
    pub h: f64,
    /// Volume per particle.
    pub particle_volume: f64,
    /// Neighbours of a particle within `h`.
    pub neighbours: usize,
    /// Interacting pairs.
    pub pairs: usize,
    /// Unknowns of the ODE system.
    pub unknowns: usize,
    /// The terms switched on.
    pub terms: TermsUsed,
    /// The heat baths.
    pub baths: Vec<BathInfo>,
    /// The Jacobian's reach.
    pub jacobian_reach: Reach,
    /// The van der Waals `a`.
    pub a: f64,
    /// `T_c`.
    pub critical_temperature: f64,
    /// `sum_j W(r_ij) * volume`: 1 for a well-resolved kernel.
    pub density_sum_times_volume: f64,
    /// `sum_j F(r_ij) volume / integral of F`.
    pub sum_v_f_over_integral_f: f64,
    /// `D T / n0` at the initial temperature (none without one).
    pub fickian_diffusivity_at_t_init: Option<f64>,
    /// `2 kappa / (D n0)`.
    pub thermal_diffusivity: f64,
    /// The coexistence compositions at the initial temperature (none above `T_c`).
    pub coexistence_at_t_init: Option<[f64; 2]>,
    /// The spinodal compositions at the initial temperature (none above `T_c`).
    pub spinodal_at_t_init: Option<[f64; 2]>,
    /// The Jacobian's spectral radius at the initial state.
    pub spectral_radius: f64,
    /// The largest stable RK4 step (estimate).
    pub rk4_dt_max: f64,
    /// How `rk4_dt_max` is obtained ([`DT_MAX_METHOD`]).
    pub rk4_dt_max_method: String,
    /// Power iterations the estimate took.
    pub power_iterations: usize,
    /// `lattice_spectrum.stiffness_ratio`.
    pub stiffness_ratio: Option<f64>,
    /// The lattice-averaged spectrum at the initial state (none if it failed).
    pub lattice_spectrum: Option<LatticeSpectrum>,
    /// How `lattice_spectrum` is obtained ([`LATTICE_SPECTRUM_METHOD`]).
    pub lattice_spectrum_method: String,
    /// Number of output times.
    pub output_times: usize,
    /// Outputs that write a snapshot.
    pub snapshots: Vec<usize>,
}

impl Derived {
    /// The derived parameters of `scene`, with `spectrum` that of its start state. Built
    /// from the scene alone (the kernel per lattice offset, not the neighbour graph), so
    /// that `demix check` needs no model.
    pub fn new(scene: &ValidScene, spectrum: &StartSpectrum) -> Self {
        let p = scene.physics();
        let (lat, k, fl) = (&p.lattice, &p.kernel, &p.fluid);
        let s = scene.scene();
        let w = OffsetWeights::new(lat, k);
        let terms = Terms::of(&p);
        let t0 = s.initial.temperature;
        let vol = lat.volume();
        let sum_vf: f64 = w.f_sum() * vol;
        let spectral = &spectrum.spectral;
        let symbol = spectral.method == Estimate::Symbol;
        Derived {
            name: s.name.clone(),
            memory_estimate: Some(MemoryEstimate::of(scene)),
            dim: lat.dim,
            particles: lat.len(),
            molecules_per_particle: fl.n_mol(),
            molecules: fl.n_mol() * lat.len() as f64,
            spacing: lat.spacing(),
            h: k.h(),
            particle_volume: vol,
            neighbours: w.per(),
            pairs: lat.len() * w.per(),
            unknowns: 2 * lat.len() + p.baths.len(),
            terms: TermsUsed {
                surface_tension: terms.surface_tension,
                soret: terms.soret,
                bath: !p.baths.is_empty(),
            },
            baths: p
                .baths
                .iter()
                .map(|b| BathInfo {
                    name: b.name.clone(),
                    particles: b.members.len(),
                    temperature: b.target,
                    rate: b.rate,
                })
                .collect(),
            jacobian_reach: Reach::of(terms.surface_tension),
            a: fl.a(),
            critical_temperature: fl.critical_temperature(),
            density_sum_times_volume: w.density() * vol,
            sum_v_f_over_integral_f: sum_vf / k.integral_f(),
            fickian_diffusivity_at_t_init: t0.map(|t| s.transport.diffusion * t / fl.n0()),
            thermal_diffusivity: 2.0 * s.transport.conductivity / (lat.dim as f64 * fl.n0()),
            coexistence_at_t_init: t0.and_then(|t| fl.coexistence(t)).map(|(a, b)| [a, b]),
            spinodal_at_t_init: t0.and_then(|t| fl.spinodal(t)).map(|(a, b)| [a, b]),
            spectral_radius: spectral.rho,
            rk4_dt_max: spectral.rk4_dt_max,
            rk4_dt_max_method: if symbol {
                DT_MAX_SYMBOL_METHOD
            } else {
                DT_MAX_METHOD
            }
            .to_string(),
            power_iterations: spectral.iterations,
            stiffness_ratio: spectrum.lattice.map(|l| l.stiffness_ratio),
            lattice_spectrum: spectrum.lattice,
            lattice_spectrum_method: if symbol {
                LATTICE_SPECTRUM_SYMBOL_METHOD
            } else {
                LATTICE_SPECTRUM_METHOD
            }
            .to_string(),
            output_times: scene.output_times().len(),
            snapshots: scene.snapshot_indices(),
        }
    }
}

/// Whether a run reached its end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// All outputs written.
    Complete,
    /// Stopped by an error (named in `error`).
    Failed,
}

/// The conservation laws and the second law over a run (MODEL.md section 5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Invariants {
    /// Total energy at the first output.
    pub energy_initial: f64,
    /// Total energy at the last output.
    pub energy_final: f64,
    /// `(E_end - E_0 - heat of the baths) / energy scale`.
    pub energy_drift_relative: f64,
    /// Heat each bath put in, by name.
    pub bath_heat: BTreeMap<String, f64>,
    /// Mass of A at the first output.
    pub mass_a_initial: f64,
    /// Mass of A at the last output.
    pub mass_a_final: f64,
    /// `(M_end - M_0) / M_0`.
    pub mass_a_drift_relative: f64,
    /// Entropy at the first output.
    pub entropy_initial: f64,
    /// Entropy at the last output.
    pub entropy_final: f64,
    /// Outputs at which the entropy was lower than at the one before.
    pub entropy_decreases_between_outputs: usize,
    /// The largest such decrease.
    pub largest_entropy_decrease: f64,
}

/// The coexistence compositions at a temperature.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Coexistence {
    /// The B-rich (dilute in A) composition.
    pub x_d: f64,
    /// The A-rich composition.
    pub x_l: f64,
    /// `x_l - x_d`.
    pub width: f64,
}

/// One phase of a separated state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Phase {
    /// Particles in it.
    pub count: usize,
    /// Their mean composition.
    pub x_mean: f64,
}

/// How close the final state is to equilibrium (MODEL.md section 7); the phases only
/// below `T_c`, and only when the state has separated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Equilibrium {
    /// Mean temperature.
    #[serde(rename = "T_mean")]
    pub t_mean: f64,
    /// `T_max - T_min`.
    #[serde(rename = "T_spread")]
    pub t_spread: f64,
    /// Spread of `mu + mu_hat`.
    pub mu_total_spread: f64,
    /// Spread of `mu`.
    pub mu_spread: f64,
    /// Whether two phases are present.
    pub phase_separated: bool,
    /// The coexistence curve at `T_mean` (below `T_c`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coexistence_predicted: Option<Coexistence>,
    /// The A-rich phase.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub a_rich: Option<Phase>,
    /// The B-rich phase.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub b_rich: Option<Phase>,
    /// Difference of the phases' mean compositions.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub width: Option<f64>,
    /// `width / coexistence width - 1`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub width_relative_error: Option<f64>,
    /// `mu` of the A-rich minus that of the B-rich mean composition.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mu_l_minus_mu_d: Option<f64>,
}

impl Equilibrium {
    /// An equilibrium at mean temperature `t_mean` with the spreads of `T`, `mu_total`
    /// and `mu`, and no phases.
    fn unseparated(t_mean: f64, [t_spread, mu_total_spread, mu_spread]: [f64; 3]) -> Self {
        Equilibrium {
            t_mean,
            t_spread,
            mu_total_spread,
            mu_spread,
            phase_separated: false,
            coexistence_predicted: None,
            a_rich: None,
            b_rich: None,
            width: None,
            width_relative_error: None,
            mu_l_minus_mu_d: None,
        }
    }

    /// Uniformity of `T` and `mu + mu_hat` of the particles' state `y` (interleaved `x, U`,
    /// no heats) of fluid `fl` with observables `o`, and, below
    /// `T_c`, the two phases against the coexistence curve at the mean temperature.
    pub fn check(fl: &Fluid, y: &[f64], o: &Observables) -> Self {
        let spreads = [
            o.t_max - o.t_min,
            o.mu_total_max - o.mu_total_min,
            o.mu_max - o.mu_min,
        ];
        let mut v = Equilibrium::unseparated(o.t_mean, spreads);
        let Some((xd, xl)) = fl.coexistence(o.t_mean) else {
            return v;
        };
        // The coexistence curve is symmetric about 1/2 (see Fluid::coexistence): split there.
        let split = 0.5 * (xd + xl);
        let (mut nl, mut sl, mut nd, mut sd) = (0usize, 0.0, 0usize, 0.0);
        for xi in y.iter().step_by(2) {
            if *xi > split {
                nl += 1;
                sl += xi;
            } else {
                nd += 1;
                sd += xi;
            }
        }
        let separated = nl > 0 && nd > 0 && (o.x_max - o.x_min) > 0.5 * (xl - xd);
        v.phase_separated = separated;
        v.coexistence_predicted = Some(Coexistence {
            x_d: xd,
            x_l: xl,
            width: xl - xd,
        });
        if separated {
            let (ml, md) = (sl / nl as f64, sd / nd as f64);
            v.a_rich = Some(Phase {
                count: nl,
                x_mean: ml,
            });
            v.b_rich = Some(Phase {
                count: nd,
                x_mean: md,
            });
            v.width = Some(ml - md);
            v.width_relative_error = Some((ml - md) / (xl - xd) - 1.0);
            v.mu_l_minus_mu_d = Some(fl.mu(ml, o.t_mean) - fl.mu(md, o.t_mean));
        }
        v
    }
}

/// `summary.json`: how a run ended, its derived parameters, solver, invariants and
/// equilibrium (the last three absent when it failed before its first output).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    /// Complete or failed.
    pub status: Status,
    /// Why it failed.
    pub error: Option<String>,
    /// The time reached.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t: Option<f64>,
    /// The scene's derived parameters (none if a resumed run's `derived.json` is unreadable).
    pub derived: Option<Derived>,
    /// The integrator.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverReport>,
    /// The invariants over the outputs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub invariants: Option<Invariants>,
    /// The final state against equilibrium.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub equilibrium: Option<Equilibrium>,
    /// The processes the run's last segment ran on (1 without an MPI launcher).
    #[serde(default = "one_rank")]
    pub ranks: usize,
    /// A distributed run's decomposition and what each rank sent, used and spent (absent
    /// for a serial run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distributed: Option<DistributedReport>,
    /// The equilibrium window's numbers (`run.average_from`; absent without one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<WindowReport>,
    /// The instruction set of the SIMD loops, the widest the processor has (every one
    /// gives the same bits; absent in summaries written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instruction_set: Option<InstructionSet>,
}

/// What an equilibrium window measured (the files hold the rest).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindowReport {
    /// Outputs averaged.
    pub samples: u64,
    /// The mean `x` and `T` over particles and outputs.
    pub mean_x: f64,
    /// See `mean_x`.
    pub mean_t: f64,
    /// The per-particle variance of `x` (within each output, averaged over the outputs),
    /// with its standard error across outputs (taken as independent).
    pub variance_x: Option<(f64, f64)>,
    /// The same of `T`.
    pub variance_t: Option<(f64, f64)>,
}

impl WindowReport {
    /// The report of the sums `acc` of a lattice of `particles`.
    pub fn of(acc: &crate::physics::equilibrium::Accumulated, particles: usize) -> Self {
        let n = (acc.samples as f64 * particles as f64).max(1.0);
        let v = acc.variances();
        WindowReport {
            samples: acc.samples,
            mean_x: acc.moments[0] / n,
            mean_t: acc.moments[2] / n,
            variance_x: v.map(|v| v[0]),
            variance_t: v.map(|v| v[1]),
        }
    }
}

fn one_rank() -> usize {
    1
}

/// A distributed run's decomposition, and each rank's exchanges, memory and time.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DistributedReport {
    /// Ranks of the run's last segment.
    pub ranks: usize,
    /// Ghost layers on each side of a block, along each axis it is cut along.
    pub halo_layers: usize,
    /// The cut: parts along the middle axis (1 for slabs) and along the last axis.
    #[serde(default)]
    pub grid: [usize; 2],
    /// Per rank, in rank order.
    pub per_rank: Vec<RankReport>,
}

/// One rank of a distributed run (its last segment).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct RankReport {
    /// What the rank sent, by kind of exchange.
    pub traffic: crate::parallel::comm::Traffic,
    /// Its peak resident set (`VmHWM`), bytes; 0 where unreadable.
    pub peak_bytes: f64,
    /// Its CPU seconds (user and system, all threads).
    pub cpu_s: f64,
}

impl RankReport {
    /// The values a rank sends to rank 0 for the report.
    pub const VALUES: usize = 12;

    /// This rank's report as [`RankReport::VALUES`] numbers.
    pub fn to_values(&self) -> Vec<f64> {
        let t = &self.traffic;
        [
            t.halo_messages,
            t.halo_values,
            t.transposes,
            t.transpose_values,
            t.all_gathers,
            t.all_gather_values,
            t.rooted,
            t.rooted_values,
        ]
        .iter()
        .map(|&v| v as f64)
        .chain([self.peak_bytes, self.cpu_s, t.halo_s, t.transpose_s])
        .collect()
    }

    /// The report of [`RankReport::to_values`]'s numbers.
    pub fn from_values(v: &[f64]) -> Self {
        let c = |k: usize| v[k] as u64;
        RankReport {
            traffic: crate::parallel::comm::Traffic {
                halo_messages: c(0),
                halo_values: c(1),
                transposes: c(2),
                transpose_values: c(3),
                all_gathers: c(4),
                all_gather_values: c(5),
                rooted: c(6),
                rooted_values: c(7),
                halo_s: v[10],
                transpose_s: v[11],
            },
            peak_bytes: v[8],
            cpu_s: v[9],
        }
    }
}

impl Summary {
    /// The summary of a run that reached time `t` in state `y`, with the outputs' history
    /// `h`, stopped by `failure` if any.
    pub(crate) fn new(
        derived: Option<Derived>,
        p: &Params,
        y: &[f64],
        h: &History,
        solver: SolverReport,
        t: f64,
        failure: Option<&crate::error::Error>,
    ) -> Self {
        let status = if failure.is_some() {
            Status::Failed
        } else {
            Status::Complete
        };
        let error = failure.map(|e| e.to_string());
        let (Some(first), Some(last)) = (&h.first, &h.last) else {
            return Summary {
                status: Status::Failed,
                error,
                t: None,
                derived,
                solver: None,
                invariants: None,
                equilibrium: None,
                ranks: 1,
                distributed: None,
                window: None,
                instruction_set: Some(InstructionSet::detect()),
            };
        };
        // With baths the energy changes by the heat they put in: the drift is the balance error.
        // A distributed run's ranks but 0 hold no state: their summary has no heats.
        let n2 = (2 * p.lattice.len()).min(y.len());
        let heats = &y[n2..];
        let heat: f64 = heats.iter().sum();
        let energy_drift = (last.energy - first.energy - heat) / first.energy_scale;
        let mass_drift = (last.mass_a - first.mass_a) / first.mass_a;
        let invariants = Invariants {
            energy_initial: first.energy,
            energy_final: last.energy,
            energy_drift_relative: energy_drift,
            bath_heat: p
                .baths
                .iter()
                .zip(heats)
                .map(|(b, q)| (b.name.clone(), *q))
                .collect(),
            mass_a_initial: first.mass_a,
            mass_a_final: last.mass_a,
            mass_a_drift_relative: mass_drift,
            entropy_initial: first.entropy,
            entropy_final: last.entropy,
            entropy_decreases_between_outputs: h.entropy_decreases,
            largest_entropy_decrease: h.largest_entropy_decrease,
        };
        Summary {
            status,
            error,
            t: Some(t),
            derived,
            solver: Some(solver),
            invariants: Some(invariants),
            equilibrium: Some(Equilibrium::check(&p.fluid, &y[..n2], last)),
            ranks: 1,
            distributed: None,
            window: None,
            instruction_set: Some(InstructionSet::detect()),
        }
    }

    /// Reads a `summary.json` written by demix.
    pub fn read(path: &std::path::Path) -> Result<Self, crate::error::Error> {
        let what = || format!("reading {}", path.display());
        let text = std::fs::read_to_string(path).map_err(|e| crate::error::Error::io(what(), e))?;
        serde_json::from_str(&text).map_err(|e| crate::error::Error::io(what(), e.into()))
    }
}

#[cfg(test)]
mod tests;
