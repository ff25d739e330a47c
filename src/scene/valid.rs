//! A validated scene and what it derives: the lattice, kernel and fluid, the physics
//! parameters the model is built from, the initial state, the output times.

use super::bath::bath_members;
use super::spec::{BathMode, LinearSpec, Method, Scene};
use crate::error::SceneError;
use crate::physics::initial::{self, Energy, Initial};
use crate::physics::kernel::Lucy;
use crate::physics::lattice::Lattice;
use crate::physics::model::{HeldBath, Model};
use crate::physics::thermo::Fluid;
use crate::physics::{Params, Transport};

/// A scene whose every parameter lies in MODEL.md's ranges. It cannot be changed: a
/// different setting makes a new scene that is validated again ([`ValidScene::with_dt`],
/// [`ValidScene::with_solver`]).
#[derive(Clone, Debug)]
pub struct ValidScene {
    pub(super) scene: Scene,
    pub(super) output_times: Vec<f64>,
    /// Whether the scene gave `solver.atol`; if not, it follows `rtol` through
    /// [`ValidScene::with_solver`] as it did at validation.
    pub(super) atol_given: bool,
}

/// Solver settings that replace a valid scene's ([`ValidScene::with_solver`]); `None` keeps
/// the scene's own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverChange {
    /// Integration method.
    pub method: Method,
    /// Linear solver (`auto` is resolved as in the scene file).
    pub linear: Option<LinearSpec>,
    /// Relative tolerance.
    pub rtol: Option<f64>,
    /// Absolute tolerance; `None` keeps the scene's own, or, if the scene left it out,
    /// follows the new `rtol` (`ATOL_PER_RTOL * rtol`).
    pub atol: Option<f64>,
    /// RK4 step.
    pub dt: Option<f64>,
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

    /// The fluctuations: `fluctuations.k_B` and the noise's seed (the initial state's when
    /// the scene gives none).
    pub fn thermal(&self) -> crate::physics::fluctuations::Thermal {
        let f = &self.scene.fluctuations;
        crate::physics::fluctuations::Thermal {
            k_b: f.k_b,
            seed: f.seed.unwrap_or(self.scene.initial.seed),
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

    /// The initial state's parameters when that state is uniform up to its noise (MODEL.md
    /// section 6: one mean mass fraction, no stripes) and the lattice translation-invariant
    /// (no bath: a fixed bath holds its particles at another temperature from the start, a
    /// penalty bath adds its rate to theirs); `None` otherwise.
    pub fn uniform_start(&self) -> Option<Initial> {
        let init = self.initial();
        (init.stripes.is_none() && self.scene.baths.is_empty()).then_some(init)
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

    /// This scene with the RK4 step `dt` (e.g. once the stability estimate has been made),
    /// validated again.
    pub fn with_dt(&self, dt: f64) -> Result<ValidScene, SceneError> {
        let mut scene = self.source();
        scene.solver.dt = Some(dt);
        scene.validate()
    }

    /// This scene with `change`'s solver settings, validated again: the same checks and
    /// the same resolution of `auto` (and of fixed baths to IDA) as a scene file gets.
    pub fn with_solver(&self, change: &SolverChange) -> Result<ValidScene, SceneError> {
        let mut scene = self.source();
        let sv = &mut scene.solver;
        sv.method = change.method;
        if let Some(l) = change.linear {
            sv.linear = l;
        }
        if let Some(r) = change.rtol {
            sv.rtol = r;
        }
        if let Some(a) = change.atol {
            sv.atol = Some(a);
        }
        if let Some(d) = change.dt {
            sv.dt = Some(d);
        }
        scene.validate()
    }

    /// The validated scene with `solver.atol` left out again if the file left it out, so
    /// that validating it again derives `atol` from the (possibly changed) `rtol`.
    fn source(&self) -> Scene {
        let mut scene = self.scene.clone();
        if !self.atol_given {
            scene.solver.atol = None;
        }
        scene
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{parse, BUILTIN_SCENES};

    fn text(name: &str) -> &'static str {
        BUILTIN_SCENES.iter().find(|(n, _)| *n == name).unwrap().1
    }

    fn builtin(name: &str) -> ValidScene {
        parse(text(name), &[]).unwrap().validate().unwrap()
    }

    /// `with_dt` and `with_solver` validate again; that changes nothing else only because
    /// validating a valid scene gives it back as it was.
    #[test]
    fn validating_a_valid_scene_again_changes_nothing() {
        for (name, _) in BUILTIN_SCENES {
            let sc = builtin(name);
            let again = sc.scene().clone().validate().unwrap();
            assert_eq!(again.scene(), sc.scene(), "{name}");
            assert_eq!(again.output_times(), sc.output_times(), "{name}");
        }
    }

    #[test]
    fn with_dt_sets_the_step_and_checks_it() {
        let sc = builtin("quickstart");
        let dt = sc.with_dt(0.5).unwrap();
        assert_eq!(dt.scene().solver.dt, Some(0.5));
        assert_eq!(sc.scene().solver.dt, None, "the original is unchanged");
        let e = sc.with_dt(0.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid scene: `solver.dt` = 0; allowed: > 0"
        );
    }

    #[test]
    fn with_solver_resolves_auto_and_refuses_what_a_file_may_not_say() {
        let sc = builtin("quickstart");
        let change = SolverChange {
            method: Method::Cvode,
            linear: Some(LinearSpec::Auto),
            rtol: Some(1e-8),
            atol: None,
            dt: None,
        };
        let c = sc.with_solver(&change).unwrap();
        assert_ne!(c.scene().solver.linear, LinearSpec::Auto);
        assert_eq!(c.scene().solver.rtol, 1e-8);
        let ida = SolverChange {
            method: Method::Ida,
            ..change
        };
        let e = sc.with_solver(&ida).unwrap_err();
        assert_eq!(e.key, "solver.method");
        let bad_rtol = SolverChange {
            rtol: Some(1.0),
            ..change
        };
        assert_eq!(sc.with_solver(&bad_rtol).unwrap_err().key, "solver.rtol");
    }

    /// Left out, `atol` follows `rtol` (`1e-3 rtol`), exactly 1e-9 at the default 1e-6; it
    /// is written into the validated scene, and follows a new `rtol` again in
    /// `with_solver` and `with_dt`. Given, it is kept.
    #[test]
    fn atol_follows_rtol_unless_given() {
        let sc = builtin("quickstart");
        assert_eq!(sc.scene().solver.rtol, 1e-6);
        assert_eq!(sc.scene().solver.atol, Some(1e-9));
        let text = text("quickstart");
        let tight = parse(text, &["solver.rtol=1e-11".into()]).unwrap();
        assert_eq!(tight.validate().unwrap().scene().solver.atol, Some(1e-14));
        let change = SolverChange {
            method: Method::Cvode,
            linear: None,
            rtol: Some(1e-7),
            atol: None,
            dt: None,
        };
        let c = sc.with_solver(&change).unwrap();
        assert_eq!(c.scene().solver.atol, Some(1e-10));
        let c = c.with_dt(0.5).unwrap().with_solver(&change).unwrap();
        assert_eq!(
            c.scene().solver.atol,
            Some(1e-10),
            "still derived after with_dt"
        );
        let given = parse(text, &["solver.atol=1e-12".into()]).unwrap();
        let given = given.validate().unwrap();
        let c = given.with_solver(&change).unwrap();
        assert_eq!(c.scene().solver.atol, Some(1e-12));
    }

    #[test]
    fn an_atol_above_rtol_is_refused() {
        let text = text("quickstart");
        let sets = ["solver.rtol=1e-11".into(), "solver.atol=1e-9".into()];
        let e = parse(text, &sets).unwrap().validate().unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid scene: `solver.atol` = 1e-9; allowed: <= solver.rtol = 1e-11: a larger \
             absolute tolerance decides the error test on x (which is O(1)) and the run is no \
             more accurate than at rtol = atol; leave solver.atol out to get 0.001 * rtol"
        );
        let equal = ["solver.rtol=1e-9".into(), "solver.atol=1e-9".into()];
        assert!(parse(text, &equal).unwrap().validate().is_ok());
    }
}
