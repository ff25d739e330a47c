//! CVODE with `gmres_fft` distributed over 1, 2 and 3 MPI ranks (the slab model's
//! `dy/dt`, the distributed vectors, the slab FFT preconditioner) against the serial
//! `gmres_fft` run of the same scene at a tight tolerance.

use crate::common::mpi::{asked_ranks, on_ranks};
use crate::common::scene;
use demix::app::run::stepper::absolute_tolerances;
use demix::distributed::{slab_cvode, SlabModel, SlabProblem};
use demix::integrate::implicit::{Algebra, ModelProblem};
use demix::parallel::comm::World;
use demix::sundials::{Cvode, Linear, Options};

const KRYLOV: usize = 10;

/// A heat bath along a row: its heat unknown is in rank 0's vector only.
const BATH: &str = r#"baths=[
    {"name": "warm", "shape": {"line": {"orientation": "horizontal", "at": 30}}, "temperature": 0.62, "rate": 0.001}]"#;

/// The cases: scene settings and the end time.
const CASES: [(&[&str], f64); 2] = [
    (&["surface_tension=1"], 1e4),
    (&["surface_tension=0", BATH], 60.0),
];

#[test]
fn distributed_gmres_fft_follows_the_serial_run_on_1_2_and_3_ranks() {
    for ranks in 1..=3 {
        on_ranks(ranks, module_path!(), "worker_gmres_fft");
    }
}

#[test]
#[ignore = "an MPI worker: run by distributed_gmres_fft_follows_the_serial_run_on_1_2_and_3_ranks"]
fn worker_gmres_fft() {
    let world = World::from_environment().expect("an MPI world");
    let p = world.size();
    assert_eq!(p, asked_ranks(), "a different MPI than the build's");
    for (extra, t_end) in CASES {
        case(&world, extra, t_end);
    }
    world.barrier();
}

/// The serial and the distributed run of the test scene with `extra` settings to `t_end`.
fn case(world: &World, extra: &[&str], t_end: f64) {
    let p = world.size();
    let mut set = vec!["lattice.particles_per_side=12", "lattice.box=67.5"];
    set.extend_from_slice(extra);
    let sc = scene(&set);
    let model = sc.model();
    let y0 = sc.initial_state();
    let opts = Options {
        rtol: 1e-10,
        atol: absolute_tolerances(&model, &y0, 1e-12),
        max_order: 5,
        max_steps: 100_000,
        initial_step: None,
        stop_time: t_end,
        max_gamma_change: 0.3,
        eps_lin: 0.05,
        classical_gram_schmidt: false,
        chunk: 128,
    };
    let linear = Linear::Gmres {
        max_krylov: KRYLOV,
        analytic_jv: false,
    };
    let problem = ModelProblem::new(model.clone(), Algebra::GmresFft).expect("problem");
    let mut serial = Cvode::new(problem, 0.0, &y0, &[], &[], linear, &opts).expect("set up");
    serial.advance(t_end).expect("serial CVODE");
    let ss = serial.stats();

    let slab = SlabModel::new(world, &sc.physics()).expect("thick enough slabs");
    let problem = SlabProblem::new(slab);
    let mut cv = slab_cvode(problem, 0.0, &y0, KRYLOV, &opts).expect("set up");
    cv.advance(t_end).expect("distributed CVODE");
    let ds = cv.stats();
    let per_step = |s: &demix::sundials::Stats| s.lin_iters as f64 / s.steps as f64;
    // The state, gathered on rank 0, against the serial run's.
    if let Some(all) = cv.problem().gather(cv.y()) {
        assert_eq!(all.len(), y0.len());
        let want = serial.y();
        // Per kind of unknown (x, U), relative to its scale.
        let mut worst: f64 = 0.0;
        for q in 0..2 {
            let scale = want
                .iter()
                .skip(q)
                .step_by(2)
                .fold(0.0f64, |m, v| m.max(v.abs()));
            for (a, b) in all.iter().zip(want).skip(q).step_by(2) {
                worst = worst.max((a - b).abs() / scale);
            }
        }
        eprintln!(
            "{extra:?} on {p} ranks: worst relative difference {worst:e}; steps {} vs {}; GMRES \
             iterations per step {:.3} vs {:.3}",
            ds.steps,
            ss.steps,
            per_step(&ds),
            per_step(&ss)
        );
        assert!(worst < 1e-8, "{p} ranks: {worst:e}");
        assert_eq!(all.len() - 2 * model.particles(), model.baths().len());
    }
    assert!(ds.steps.abs_diff(ss.steps) <= 1, "{ds:?} vs {ss:?}");
    assert!(
        (per_step(&ds) - per_step(&ss)).abs() <= 1.0,
        "{ds:?} vs {ss:?}"
    );
}
