//! A validated scene and what it derives: the lattice, kernel and fluid, the physics
//! parameters the model is built from, the initial state, the output times.

use super::bath::bath_members;
use super::spec::{BathMode, LinearSpec, Method, Scene};
use crate::physics::initial::{self, Energy, Initial};
use crate::physics::kernel::Lucy;
use crate::physics::lattice::Lattice;
use crate::physics::model::{HeldBath, Model};
use crate::physics::thermo::Fluid;
use crate::physics::{Params, Transport};

/// A scene whose every parameter lies in MODEL.md's ranges.
#[derive(Clone, Debug)]
pub struct ValidScene {
    pub(super) scene: Scene,
    pub(super) output_times: Vec<f64>,
}

impl ValidScene {
    /// The scene as validated (defaults filled in).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The lattice.
    pub fn lattice(&self) -> Lattice {
        self.scene.lattice.lattice()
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
        let linear = linear.map(|l| l.resolved(&self.scene));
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
