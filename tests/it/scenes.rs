//! Every built-in scene is valid and starts a physical run with its invariants intact.

use demix::app::run::scene_spectrum;
use demix::integrate::rk4::Rk4;
use demix::scene::{self, BathMode, BUILTIN_SCENES};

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
        // The step limit a run takes (the symbol at a uniform start: power iteration on
        // the 64^3 scene alone took most of this test's time).
        let dt = frac * scene_spectrum(&sc).unwrap().spectral.rk4_dt_max;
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
    // The first 1 % of each run (every scene runs fully with CVODE; see the scene table in docs/reference.md).
    // The fluctuating scenes (critical_2d, critical_3d) as their mean-field model: CVODE
    // integrates the deterministic equations only.
    for (name, text) in BUILTIN_SCENES {
        let sc = scene::parse(text, &[CVODE.to_string(), "fluctuations.k_B=0".to_string()])
            .unwrap()
            .validate()
            .unwrap();
        if sc.lattice().len() > 4096 {
            continue; // e4 (16384 particles) is covered by its 4096-particle siblings here.
        }
        let sc = with_small_dae(sc);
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

const CVODE: &str = "solver.method=cvode";

/// A scene with a fixed bath (a DAE, IDA's) on a lattice above 32x32 as the same scene on
/// half the side in half the box: the spacing, `N0` and the baths' places in the box kept.
/// Each IDA step factors the whole Newton matrix, 0.9 s on the 2h pattern at 64x64 and
/// about 16 times less at 32x32; the start's invariants are the same assertion there.
/// Any other scene as it is.
fn with_small_dae(sc: scene::ValidScene) -> scene::ValidScene {
    let s = sc.scene();
    let fixed = s.baths.iter().any(|b| b.mode == BathMode::Fixed);
    let n = s.lattice.particles_per_side;
    if !fixed || n <= 32 {
        return sc;
    }
    let mut baths = s.baths.clone();
    baths.iter_mut().for_each(|b| b.shape.scale(0.5));
    let text = serde_json::to_string(s).unwrap();
    let overrides = [
        CVODE.to_string(),
        format!("lattice.particles_per_side={}", n / 2),
        format!("lattice.box={}", s.lattice.side / 2.0),
        format!("baths={}", serde_json::to_string(&baths).unwrap()),
    ];
    let small = scene::parse(&text, &overrides).unwrap().validate().unwrap();
    assert_eq!(small.fluid().n_mol(), sc.fluid().n_mol(), "N0 kept");
    small
}
