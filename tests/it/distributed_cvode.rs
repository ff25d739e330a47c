//! CVODE with SPGMR on a state distributed over 1, 2 and 3 MPI ranks against the serial
//! CVODE run of the same problem: the stiff linear ODE `y_i' = -k_i y_i + s_i`, whose
//! right-hand side needs no halo, with rates `k_i` spread over decades by the global
//! index, so that every rank's slab holds stiff and slow components.

use crate::common::mpi::{asked_ranks, on_ranks};
use demix::parallel::comm::World;
use demix::sundials::{
    Cvode, DistributedCvode, Flow, Linear, NewtonMatrix, Options, Problem, SetupError, Stats,
};

/// The end of the run.
const T_END: f64 = 0.02;

/// Global number of unknowns (not divisible by 2 or 3).
const N: usize = 241;

/// The ODE's rate of unknown `i`: `10^(decades u)` with `u` in `[0, 1)` scattered by the
/// golden ratio.
fn rate(i: usize, decades: f64) -> f64 {
    let u = (i as f64 * 0.618_033_988_749_895).fract();
    10f64.powf(decades * u)
}

/// The source of unknown `i`.
fn source(i: usize) -> f64 {
    1.0 + (i as f64).sin()
}

/// The initial value of unknown `i`: its equilibrium `s_i / k_i` off by `cos(0.7 i) / k_i`
/// (so the stiff components start near their slow manifold and CVODE's first steps need
/// not resolve a large fast transient).
fn initial(i: usize, decades: f64) -> f64 {
    let k = rate(i, decades);
    (source(i) + (0.7 * i as f64).cos()) / k
}

/// `y_i' = -k_i y_i + s_i` for the global unknowns `offset..offset + len`, with a diagonal
/// preconditioner `1 + gamma k_i` (exact) or none.
struct Linear1 {
    k: Vec<f64>,
    s: Vec<f64>,
    gamma: f64,
    precondition: bool,
}

impl Linear1 {
    fn new(range: std::ops::Range<usize>, decades: f64, precondition: bool) -> Self {
        Linear1 {
            k: range.clone().map(|i| rate(i, decades)).collect(),
            s: range.map(source).collect(),
            gamma: 0.0,
            precondition,
        }
    }
}

impl NewtonMatrix for Linear1 {
    fn matrix_setup(&mut self, _m: &[f64]) -> Flow {
        Flow::Fatal("matrix-free".into())
    }
    fn matrix_solve(&mut self, _x: &mut [f64]) -> Flow {
        Flow::Fatal("matrix-free".into())
    }
}

impl Problem for Linear1 {
    fn rhs(&mut self, _t: f64, y: &[f64], ydot: &mut [f64]) -> Flow {
        for (i, d) in ydot.iter_mut().enumerate() {
            *d = -self.k[i] * y[i] + self.s[i];
        }
        Flow::Ok
    }
    fn jacobian(&mut self, _t: f64, _y: &[f64], _values: &mut [f64]) -> Flow {
        Flow::Fatal("matrix-free".into())
    }
    fn jtimes_setup(&mut self, _t: f64, _y: &[f64]) -> Flow {
        Flow::Ok
    }
    fn jtimes(&mut self, v: &[f64], jv: &mut [f64]) -> Flow {
        for (i, j) in jv.iter_mut().enumerate() {
            *j = -self.k[i] * v[i];
        }
        Flow::Ok
    }
    fn prec_setup(&mut self, _t: f64, _y: &[f64], _jok: bool, gamma: f64) -> Result<bool, Flow> {
        self.gamma = gamma;
        Ok(true)
    }
    fn prec_solve(&mut self, r: &[f64], z: &mut [f64]) -> Flow {
        for (i, z) in z.iter_mut().enumerate() {
            *z = if self.precondition {
                r[i] / (1.0 + self.gamma * self.k[i])
            } else {
                r[i]
            };
        }
        Flow::Ok
    }
}

fn options(len: usize) -> Options {
    Options {
        rtol: 1e-10,
        atol: vec![1e-9; len],
        max_order: 5,
        max_steps: 100_000,
        initial_step: None,
        stop_time: T_END,
        max_gamma_change: 0.3,
        eps_lin: 0.05,
        classical_gram_schmidt: false,
        chunk: 128,
    }
}

/// One case: the rates' spread, the preconditioner, the Krylov dimension, `J v` analytic
/// or by CVODE's difference quotient.
struct Case {
    decades: f64,
    precondition: bool,
    max_krylov: usize,
    analytic_jv: bool,
}

const CASES: [Case; 2] = [
    Case {
        decades: 6.0,
        precondition: true,
        max_krylov: 5,
        analytic_jv: false,
    },
    Case {
        decades: 2.0,
        precondition: false,
        max_krylov: 30,
        analytic_jv: true,
    },
];

/// The state at [`T_END`] and CVODE's counters, serial or on this rank's slab.
fn run(case: &Case, world: Option<&World>, range: std::ops::Range<usize>) -> (Vec<f64>, Stats) {
    let p = Linear1::new(range.clone(), case.decades, case.precondition);
    let y0: Vec<f64> = range.clone().map(|i| initial(i, case.decades)).collect();
    let linear = Linear::Gmres {
        max_krylov: case.max_krylov,
        analytic_jv: case.analytic_jv,
    };
    let opts = options(range.len());
    let (y, stats) = match world {
        None => {
            let mut cv = Cvode::new(p, 0.0, &y0, &[], &[], linear, &opts).expect("set up");
            cv.advance(T_END).expect("serial CVODE");
            (cv.y().to_vec(), cv.stats())
        }
        Some(w) => {
            let mut cv =
                DistributedCvode::distributed(p, w, 0.0, &y0, linear, &opts).expect("set up");
            assert_eq!(cv.global_len(), N);
            cv.advance(T_END).expect("distributed CVODE");
            (cv.y().to_vec(), cv.stats())
        }
    };
    (y, stats)
}

#[test]
fn distributed_cvode_follows_the_serial_run_on_1_2_and_3_ranks() {
    for ranks in 1..=3 {
        on_ranks(ranks, module_path!(), "worker_distributed_cvode");
    }
}

#[test]
#[ignore = "an MPI worker: run by distributed_cvode_follows_the_serial_run_on_1_2_and_3_ranks"]
fn worker_distributed_cvode() {
    let world = World::from_environment().expect("an MPI world");
    let (r, p) = (world.rank(), world.size());
    assert_eq!(p, asked_ranks(), "a different MPI than the build's");
    let part = N * r / p..N * (r + 1) / p;
    for (c, case) in CASES.iter().enumerate() {
        let (serial, ss) = run(case, None, 0..N);
        // The serial run against the exact solution (an independent check of the set-up).
        for (i, &y) in serial.iter().enumerate() {
            let (k, s) = (rate(i, case.decades), source(i));
            let exact = s / k + (initial(i, case.decades) - s / k) * (-k * T_END).exp();
            assert!(
                (y - exact).abs() < 1e-7 * exact.abs().max(1.0),
                "{i}: {y} vs {exact}"
            );
        }
        let (mine, ds) = run(case, Some(&world), part.clone());
        let all = world.all_gather_varcount(&mine).concat();
        assert_eq!(all.len(), N);
        let worst = all
            .iter()
            .zip(&serial)
            .map(|(a, b)| (a - b).abs() / b.abs().max(1e-3))
            .fold(0.0, f64::max);
        eprintln!(
            "case {c} on {p} ranks: worst relative difference {worst:e}; steps {} vs {}, \
             GMRES iterations {} vs {}",
            ds.steps, ss.steps, ds.lin_iters, ss.lin_iters
        );
        assert!(worst < 1e-8, "case {c} on {p} ranks: {worst:e}");
        assert!(ds.steps.abs_diff(ss.steps) <= 1, "{ds:?} vs {ss:?}");
        assert!(ds.lin_iters > 0);
        // Every rank took the same steps (CVODE's decisions come from global reductions).
        let steps = world.all_gather(&[ds.steps as f64, ds.lin_iters as f64]);
        assert!(steps.chunks_exact(2).all(|s| s == steps[..2].to_vec()));
    }
    world.barrier();
}

#[test]
fn a_distributed_state_refuses_a_matrix_based_solver() {
    let w = World::alone();
    let p = Linear1::new(0..4, 1.0, true);
    let e = DistributedCvode::distributed(p, &w, 0.0, &[1.0; 4], Linear::Dense, &options(4));
    let e = e.err().expect("refused");
    assert!(matches!(e, SetupError::Distributed { .. }), "{e}");
    assert!(
        e.to_string().contains("cannot run on a distributed state"),
        "{e}"
    );
}
