//! The RK4 stability limit and lattice spectrum from the Fourier symbol at a uniform state
//! (what `demix check` and `demix run` use when the initial state is uniform up to its
//! noise), against power iteration on the model's right-hand side.

use crate::common::scene;
use demix::integrate::rk4::Rk4;
use demix::integrate::stability::{
    lattice_spectrum, noisy_uniform, power_iteration, uniform_spectrum, Estimate,
};
use demix::physics::initial::Energy;
use demix::scene::ValidScene;
use std::process::Command;

/// The mean state `(x, U)` of a scene's uniform initial state.
fn mean_state(sc: &ValidScene) -> (f64, f64) {
    let init = sc.uniform_start().expect("a uniform start");
    let fl = sc.fluid();
    let x = init.mass_fraction;
    let u = match init.energy {
        Energy::Temperature(t) => fl.energy(x, t),
        Energy::PerMolecule(e) => fl.n_mol() * e,
    };
    (x, u)
}

/// 2D and 3D, with surface tension (the 2h stencil), Soret, an asymmetric fluid off
/// x = 1/2, and a start given by its energy per molecule.
const CASES: &[&[&str]] = &[
    &[],
    &["surface_tension=1"],
    &[
        "transport.soret=0.03",
        "initial.mass_fraction=0.4",
        "initial.temperature=1.2",
    ],
    &[
        "fluid.alpha=0.8",
        "fluid.delta=-0.3",
        "initial.mass_fraction=0.6",
        "initial.temperature=0.9",
        "transport.soret=0.02",
        "surface_tension=0.5",
    ],
    &[
        "initial.mass_fraction=0.3",
        "initial.energy_per_molecule=0.1",
    ],
    &[
        "lattice.dim=3",
        "lattice.particles_per_side=8",
        "lattice.box=45",
        "surface_tension=0.5",
    ],
    &[
        "lattice.dim=3",
        "lattice.particles_per_side=8",
        "lattice.box=45",
        "transport.soret=0.02",
        "initial.mass_fraction=0.35",
        "initial.temperature=0.8",
    ],
];

/// At an exactly uniform state (noise 0) the operator is block-circulant, so the symbol's
/// largest `|lambda|` is the spectral radius itself. Power iteration converged to a change
/// of 1e-13 per iteration on these small lattices (the gap below the top is several per
/// cent) agrees with it to 1e-6: what is left is the finite-difference `J v` (round-off
/// near 1e-9 relative at its step 1e-7) and the last creep of the iteration. The rates
/// equal those of the model's lattice-averaged blocks to round-off.
#[test]
fn the_symbol_gives_the_power_iteration_radius_at_a_uniform_state() {
    for case in CASES {
        let mut set = case.to_vec();
        set.push("initial.noise=0");
        let sc = scene(&set);
        let (x, u) = mean_state(&sc);
        let sym = uniform_spectrum(&sc.physics(), x, u).unwrap();
        let model = sc.model();
        let y = sc.initial_state();
        let pi = power_iteration(&model, &y, 200_000, 1e-13).unwrap();
        let rel = pi.rho / sym.rho - 1.0;
        eprintln!(
            "{case:?}: symbol {:e}, power iteration {:e} ({} iterations), rel {rel:e}",
            sym.rho, pi.rho, pi.iterations
        );
        assert!(
            rel.abs() < 1e-6,
            "{case:?}: symbol rho {:e}, power iteration {:e}",
            sym.rho,
            pi.rho
        );
        let avg = lattice_spectrum(&model, &y).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs());
        assert!(
            close(avg.fastest_decay, sym.lattice.fastest_decay),
            "{case:?}: {avg:?} {:?}",
            sym.lattice
        );
        assert!(
            close(avg.slowest_decay, sym.lattice.slowest_decay),
            "{case:?}: {avg:?} {:?}",
            sym.lattice
        );
        assert!(
            close(avg.fastest_growth, sym.lattice.fastest_growth),
            "{case:?}: {avg:?} {:?}",
            sym.lattice
        );
        assert_eq!(avg.growing_modes, sym.lattice.growing_modes, "{case:?}");
        // The radius is the fastest decay here: nothing grows faster than the heat decays.
        assert!(close(
            sym.rho,
            sym.lattice.fastest_decay.max(sym.lattice.fastest_growth)
        ));
    }
}

/// The step limit `demix run` takes at a noisy uniform start bounds the radius of the
/// noisy state itself (power iteration converged to 1e-12), also where that radius exceeds
/// the mean state's: when mass diffusion is the fastest process off x = 1/2, the radius
/// grows to first order in the noise (by 0.7 % at noise 0.02).
#[test]
fn the_symbol_bound_holds_at_the_noisy_state() {
    let fast_mass: &[&str] = &[
        "transport.diffusion=1",
        "transport.conductivity=0.02",
        "initial.mass_fraction=0.2",
        "initial.temperature=0.4",
        "surface_tension=1",
    ];
    let mut cases: Vec<Vec<String>> = Vec::new();
    for noise in ["0.002", "0.02", "0.1"] {
        for base in [fast_mass, CASES[4], CASES[2], CASES[5]] {
            let mut c: Vec<String> = base.iter().map(|s| s.to_string()).collect();
            c.push(format!("initial.noise={noise}"));
            cases.push(c);
        }
    }
    let mut exceeded = false;
    for c in &cases {
        let set: Vec<&str> = c.iter().map(String::as_str).collect();
        let sc = scene(&set);
        let (x, u) = mean_state(&sc);
        let p = sc.physics();
        let mean = uniform_spectrum(&p, x, u).unwrap().rho;
        let bound = noisy_uniform(&p, &sc.uniform_start().unwrap())
            .unwrap()
            .spectral;
        assert_eq!(bound.method, Estimate::Symbol);
        let model = sc.model();
        let noisy = power_iteration(&model, &sc.initial_state(), 200_000, 1e-12).unwrap();
        eprintln!(
            "{c:?}: mean {mean:e}, noisy {:e}, bound {:e}",
            noisy.rho, bound.rho
        );
        assert!(
            noisy.rho <= bound.rho,
            "{c:?}: noisy radius {:e} above the bound {:e}",
            noisy.rho,
            bound.rho
        );
        exceeded |= noisy.rho > mean * (1.0 + 1e-3);
    }
    assert!(
        exceeded,
        "no case where the noise raises the radius: the bound is not tested"
    );
}

/// RK4 at the symbol's limit stays stable on a noisy state whose radius exceeds the mean
/// state's (mass diffusion fastest, off x = 1/2, above the spinodal so that the noise
/// decays rather than grows: stability at the start is all a start-up estimate can give).
#[test]
fn rk4_at_the_symbol_limit_is_stable_on_the_noisy_state() {
    let sc = scene(&[
        "transport.diffusion=1",
        "transport.conductivity=0.02",
        "initial.mass_fraction=0.2",
        "initial.temperature=0.9",
        "surface_tension=1",
        "initial.noise=0.1",
    ]);
    let (x, u) = mean_state(&sc);
    let p = sc.physics();
    let dt = noisy_uniform(&p, &sc.uniform_start().unwrap())
        .unwrap()
        .spectral
        .rk4_dt_max;
    let mean = uniform_spectrum(&p, x, u).unwrap().rho;
    let model = sc.model();
    let noisy = power_iteration(&model, &sc.initial_state(), 200_000, 1e-12).unwrap();
    assert!(
        noisy.rho > mean * (1.0 + 1e-3),
        "the noise does not raise the radius"
    );
    let survives = |dt: f64| {
        let mut y = sc.initial_state();
        Rk4::new(&model, dt)
            .advance(&model, &mut y, 0.0, 2000.0 * dt)
            .is_ok()
    };
    // 2000 steps do tell: 5 % above the noisy state's own limit, RK4 fails.
    let above = 1.05 * demix::integrate::stability::RK4_REAL_STABILITY / noisy.rho;
    assert!(
        !survives(above),
        "RK4 at {above}, above the limit, survived"
    );
    assert!(survives(dt), "RK4 at the symbol's step {dt} failed");
}

/// `demix check` at 256^3 (16.8 million particles; the model needs at least 9.4 GB) under
/// an address-space limit of 1 GiB: it answers from the symbol without building the model,
/// and prints the memory estimate and the step limit.
#[test]
fn check_at_256_cubed_builds_no_model() {
    let limit = 1u64 << 30;
    let probe = Command::new("prlimit")
        .arg(format!("--as={limit}"))
        .arg("true")
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        eprintln!("SKIPPED check_at_256_cubed_builds_no_model: prlimit (util-linux) cannot limit memory here");
        return;
    }
    let o = Command::new("prlimit")
        .arg(format!("--as={limit}"))
        .arg(env!("CARGO_BIN_EXE_demix"))
        .args([
            "check",
            "coarsening_64cube",
            "--set",
            "lattice.particles_per_side=256",
            "--set",
            "surface_tension=0",
            "--set",
            "solver.method=rk4",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "demix check failed under a 1 GiB limit:\n{stderr}"
    );
    let d: demix::app::summary::Derived = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(d.particles, 1 << 24);
    let m = d.memory_estimate.expect("an estimate");
    assert!(
        m.total_bytes > 8 * limit,
        "{m:?}: not a test of building no model"
    );
    assert!(d.rk4_dt_max > 0.0 && d.rk4_dt_max.is_finite());
    assert!(
        d.rk4_dt_max_method.contains("Fourier symbols"),
        "{}",
        d.rk4_dt_max_method
    );
    assert_eq!(d.power_iterations, 0);
    let ls = d.lattice_spectrum.expect("the lattice spectrum");
    assert!(ls.fastest_decay > 0.0 && ls.stiffness_ratio > 1.0);
}
