//! Every built-in scene is valid and starts a physical run with its invariants intact.

use demix::integrate::rk4::Rk4;
use demix::integrate::stability::spectral_radius;
use demix::scene::{self, BUILTIN_SCENES};

#[test]
fn catalogue_holds_the_paper_runs_and_quickstart() {
    let names: Vec<&str> = BUILTIN_SCENES.iter().map(|(n, _)| *n).collect();
    for want in [
        "quickstart",
        "e1",
        "e2",
        "e3",
        "e4",
        "e5",
        "e6",
        "e7",
        "e8",
        "e9",
        "e10",
        "e11",
    ] {
        assert!(names.contains(&want), "no built-in scene {want}");
    }
}

#[test]
fn every_builtin_scene_validates_and_steps_physically() {
    for (name, text) in BUILTIN_SCENES {
        let sc = scene::parse(text, &[])
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .validate()
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            sc.scene().name,
            name.rsplit('/').next().unwrap(),
            "name matches file"
        );
        assert!(
            !sc.scene().description.is_empty(),
            "{name} has a description"
        );
        let model = sc.model();
        let mut y = sc.initial_state();
        let mut s = model.scratch();
        let o0 = model.observe(&y, &mut s).unwrap();
        // A cold bath's first transient takes RK4's stages below T = 0 near the stability
        // limit (stability is not positivity): a smaller step there.
        let frac = if model.baths().is_empty() { 0.8 } else { 0.2 };
        let dt = frac * spectral_radius(&model, &y, 2000).unwrap().rk4_dt_max;
        let mut rk = Rk4::new(&model, dt);
        rk.advance(&model, &mut y, 0.0, 10.0 * dt).unwrap();
        let o1 = model.observe(&y, &mut s).unwrap();
        // Entropy of an isolated system never decreases; a bath may take entropy out.
        assert!(
            !model.baths().is_empty() || o1.entropy >= o0.entropy,
            "{name}: entropy decreased"
        );
        assert!(
            (o1.mass_a - o0.mass_a).abs() <= 1e-12 * o0.mass_a,
            "{name}: mass_a"
        );
        if !model.terms().surface_tension {
            let heat: f64 = y[model.state_len()..].iter().sum();
            let de = (o1.energy - o0.energy - heat).abs() / o0.energy_scale;
            assert!(de <= 1e-12, "{name}: energy drift {de:e}");
        }
    }
}

#[test]
fn every_builtin_scene_starts_with_cvode() {
    // The first 1 % of each run (every scene runs fully with CVODE; see the README table).
    for (name, text) in BUILTIN_SCENES {
        let sc = scene::parse(text, &["solver.method=cvode".to_string()])
            .unwrap()
            .validate()
            .unwrap();
        if sc.lattice().len() > 4096 {
            continue; // e4 (16384 particles) is covered by its 4096-particle siblings here.
        }
        let model = sc.model();
        let mut y = sc.initial_state();
        let mut s = model.scratch();
        let o0 = model.observe(&y, &mut s).unwrap();
        let t1 = 0.01 * sc.output_times().last().unwrap();
        let mut st = demix::app::run::Stepper::new(&sc, &model, &y, 0.0).unwrap();
        st.advance(&model, &mut y, 0.0, t1)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let o1 = model.observe(&y, &mut s).unwrap();
        assert!(
            !model.baths().is_empty() || o1.entropy >= o0.entropy,
            "{name}: entropy decreased"
        );
        assert!(
            (o1.mass_a - o0.mass_a).abs() <= 1e-12 * o0.mass_a,
            "{name}: mass_a"
        );
    }
}
