//! Issue 7: the FFT block-circulant preconditioner, the automatic solver choice, and the
//! parallel kernels' thread-count independence.

use crate::common::scene;
use demix::app::run::Stepper;
use demix::newton::circulant::FftPreconditioner;
use demix::newton::jacobian::JacScratch;
use demix::newton::pattern::Pattern;
use demix::physics::model::Model;
use demix::scene::LinearSpec;

/// A deterministic pseudo-random vector in [-1, 1].
fn random(n: usize, seed: u64) -> Vec<f64> {
    let mut r = demix::physics::initial::SplitMix64::new(seed);
    (0..n).map(|_| r.symmetric()).collect()
}

/// `(I - gamma J) v` from the assembled Jacobian at `y`.
fn newton_apply(model: &Model, y: &[f64], gamma: f64, v: &[f64]) -> Vec<f64> {
    let pat = Pattern::new(model);
    let mut s = JacScratch::new(model, &pat);
    let mut vals = vec![0.0; pat.nnz()];
    model.jacobian(y, &pat, &mut vals, &mut s).unwrap();
    let mut jv = vec![0.0; v.len()];
    pat.mul_blocks(model, &s, v, &mut jv);
    v.iter().zip(&jv).map(|(a, b)| a - gamma * b).collect()
}

/// The FFT inverse of the averaged Newton matrix at `y`.
fn fft_inverse(model: &Model, y: &[f64], gamma: f64) -> FftPreconditioner {
    let mut c = FftPreconditioner::new(model);
    c.set_up(model, y, gamma).unwrap();
    c
}

/// `f` on a pool of `threads` threads.
fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let num = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt();
    num / b.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The scene `base` plus `extra` run by CVODE from its initial state to `t`: the final state
/// (its mass checked against the initial one to `1e-11`) and CVODE's counters.
fn cvode_run(base: &[&str], extra: &str, t: f64) -> (Vec<f64>, demix::sundials::Stats) {
    let mut o = base.to_vec();
    o.push(extra);
    let sc = scene(&o);
    let model = sc.model();
    let mut y = sc.initial_state();
    let m0: f64 = y.iter().step_by(2).sum();
    let mut st = Stepper::new(&sc, &model, &y, 0.0).unwrap();
    st.advance(&model, &mut y, 0.0, t).unwrap();
    let m1: f64 = y.iter().step_by(2).sum();
    assert!((m1 - m0).abs() < 1e-11 * m0, "{extra}: mass {m0} -> {m1}");
    let Stepper::Cvode(cv) = &st else {
        panic!("CVODE stepper expected")
    };
    (y, cv.stats())
}

/// The largest difference in mass fraction between two interleaved states.
fn max_dx(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .step_by(2)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// On a uniform state every particle has the same blocks: the averaged operator is the
/// Jacobian itself, so the FFT solve must invert the assembled Newton matrix exactly. The
/// assembled product and the FFT path share no code past the pair partials.
#[test]
fn fft_preconditioner_inverts_the_newton_matrix_of_a_uniform_state() {
    let cases: [&[&str]; 4] = [
        &["initial.noise=0"],
        &["initial.noise=0", "surface_tension=1"],
        &[
            "initial.noise=0",
            "surface_tension=1",
            "transport.soret=0.002",
        ],
        &[
            "initial.noise=0",
            "surface_tension=0.5",
            "lattice.dim=3",
            "lattice.particles_per_side=8",
            "lattice.box=45",
        ],
    ];
    for over in cases {
        let sc = scene(over);
        let model = sc.model();
        let y = sc.initial_state();
        // gamma large enough that I - gamma J is far from I (stiff regime).
        for gamma in [10.0, 1e3] {
            let mut c = fft_inverse(&model, &y, gamma);
            let v = random(y.len(), 7);
            let pv = newton_apply(&model, &y, gamma, &v);
            let mut back = vec![0.0; v.len()];
            c.solve(&pv, &mut back);
            let e = rel_err(&back, &v);
            assert!(
                e < 1e-10,
                "{over:?}, gamma {gamma}: |P^-1 M v - v| / |v| = {e}"
            );
            assert_eq!(c.singular_modes(), 0);
        }
    }
}

/// The single-precision solve is the double-precision one to single-precision rounding,
/// and exact on the lattice means (the conserved mass and energy): its x and U means are
/// the double solve's to double rounding.
#[test]
fn single_precision_fft_solves_agree_and_keep_the_means_exact() {
    use demix::newton::circulant::Precision;
    let sc = scene(&["surface_tension=1", "initial.noise=0.2"]);
    let model = sc.model();
    let y = sc.initial_state();
    let gamma = 1e3;
    let mut double = FftPreconditioner::with_precision(&model, Precision::Double);
    let mut single = FftPreconditioner::with_precision(&model, Precision::Single);
    double.set_up(&model, &y, gamma).unwrap();
    single.set_up(&model, &y, gamma).unwrap();
    // A residual with a large mean in both fields, where single rounding would show.
    let r: Vec<f64> = random(y.len(), 5)
        .iter()
        .enumerate()
        .map(|(k, v)| v + if k % 2 == 0 { 3.0 } else { -7.0 })
        .collect();
    let (mut zd, mut zs) = (vec![0.0; r.len()], vec![0.0; r.len()]);
    double.solve(&r, &mut zd);
    single.solve(&r, &mut zs);
    let e = rel_err(&zs, &zd);
    assert!(e < 1e-5 && e > 0.0, "single vs double: {e}");
    for field in 0..2 {
        let mean = |z: &[f64]| z.iter().skip(field).step_by(2).sum::<f64>() / (z.len() / 2) as f64;
        let (md, ms) = (mean(&zd), mean(&zs));
        assert!(
            (md - ms).abs() <= 1e-13 * md.abs(),
            "field {field}: mean {ms} vs {md}"
        );
    }
}

/// On a phase-separated state the averaged operator is only an approximation (the
/// coefficients differ between the phases and across interfaces): it must still remove
/// most of the stiff part, i.e. `P^-1 M` is two orders of magnitude closer to the identity
/// than `M` is on a random vector. (Measured: 768 -> 6.3; GMRES then needs ~2 iterations
/// per Newton solve, `gmres_fft_agrees_with_the_direct_solver`.)
#[test]
fn fft_preconditioner_clusters_the_spectrum_of_a_separated_state() {
    let sc = scene(&[
        "surface_tension=1",
        "lattice.particles_per_side=32",
        "lattice.box=180",
        "solver.linear=gmres_fft",
        "run.t_end=40000",
    ]);
    let model = sc.model();
    let mut y = sc.initial_state();
    let mut st = Stepper::new(&sc, &model, &y, 0.0).unwrap();
    st.advance(&model, &mut y, 0.0, 4e4).unwrap();
    let xs: Vec<f64> = y.iter().step_by(2).copied().collect();
    let (lo, hi) = xs
        .iter()
        .fold((1.0f64, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(hi - lo > 0.4, "the state has separated: x in [{lo}, {hi}]");
    let gamma = 1e3;
    let mut c = fft_inverse(&model, &y, gamma);
    let v = random(y.len(), 3);
    let mv = newton_apply(&model, &y, gamma, &v);
    let mut pmv = vec![0.0; v.len()];
    c.solve(&mv, &mut pmv);
    let (raw, pre) = (rel_err(&mv, &v), rel_err(&pmv, &v));
    assert!(raw > 10.0, "M is far from I: |Mv - v|/|v| = {raw}");
    assert!(pre < raw / 50.0, "preconditioned {pre} vs raw {raw}");
}

/// GMRES with the FFT preconditioner reaches the state the faer LU path reaches, with few
/// Krylov iterations per Newton solve and mass conserved to round-off.
#[test]
fn gmres_fft_agrees_with_the_direct_solver() {
    let base = [
        "surface_tension=1",
        "lattice.particles_per_side=24",
        "lattice.box=135",
        "solver.rtol=1e-9",
        "solver.atol=1e-12",
        "run.t_end=2000",
    ];
    let (faer, _) = cvode_run(&base, "solver.linear=faer", 2000.0);
    let (fft, s) = cvode_run(&base, "solver.linear=gmres_fft", 2000.0);
    let per = s.lin_iters as f64 / s.newton_iters as f64;
    assert!(per < 6.0, "GMRES iterations per Newton solve: {per}");
    assert_eq!(s.lin_conv_fails, 0);
    let dx = max_dx(&faer, &fft);
    assert!(dx < 1e-6, "max |x_faer - x_fft| = {dx}");
}

/// `solver.eps_lin` is the Krylov tolerance as a fraction of the Newton one: a looser
/// fraction takes fewer GMRES iterations per Newton iteration on the same scene, and
/// changes nothing else of the run's set-up (both runs reach the same state to tolerance).
#[test]
fn eps_lin_sets_the_krylov_tolerance_alone() {
    let base = [
        "surface_tension=1",
        "lattice.particles_per_side=24",
        "lattice.box=135",
        "solver.linear=gmres_fft",
        "solver.rtol=1e-7",
        "run.t_end=2000",
    ];
    let per = |s: demix::sundials::Stats| s.lin_iters as f64 / s.newton_iters as f64;
    let (y_tight, s_tight) = cvode_run(&base, "solver.eps_lin=0.005", 2000.0);
    let (y_loose, s_loose) = cvode_run(&base, "solver.eps_lin=0.5", 2000.0);
    let (tight, loose) = (per(s_tight), per(s_loose));
    assert!(
        loose < 0.8 * tight,
        "GMRES iterations per Newton iteration: {tight} at eps_lin 0.005, {loose} at 0.5"
    );
    let dx = max_dx(&y_tight, &y_loose);
    assert!(dx < 1e-4, "max |x| difference {dx}");
}

/// `solver.gram_schmidt = classical` reaches SUNDIALS' SPGMR: the run's counted passes
/// over memory are not modified Gram-Schmidt's (its fused `N_VDotProdMulti` and
/// `N_VLinearCombination`, and its reorthogonalisation test, which the well-preconditioned
/// Krylov vectors here trigger: more passes, not fewer), the state is the same to
/// tolerance, and a run stays bit-identical on any number of threads (its fused dot
/// products reduce over the fixed chunks like every reduction).
#[test]
fn classical_gram_schmidt_is_the_same_run_by_other_passes() {
    let base = [
        "surface_tension=1",
        "lattice.particles_per_side=40",
        "lattice.box=225",
        "solver.linear=gmres_fft",
        "solver.rtol=1e-7",
        "solver.eps_lin=1e-5",
        "run.t_end=3000",
    ];
    let run = |gs: &str, threads: usize| {
        on_threads(threads, || {
            let sc = scene(&[&base[..], &[gs]].concat());
            let model = sc.model();
            let mut y = sc.initial_state();
            let mut st = Stepper::new(&sc, &model, &y, 0.0).unwrap();
            st.advance(&model, &mut y, 0.0, 3000.0).unwrap();
            let Stepper::Cvode(cv) = &st else {
                panic!("CVODE stepper expected")
            };
            (y, cv.stats(), cv.vector_work().passes)
        })
    };
    let (y_mgs, s_mgs, p_mgs) = run("solver.gram_schmidt=modified", 1);
    let (y_cgs, s_cgs, p_cgs) = run("solver.gram_schmidt=classical", 1);
    let (y_cgs2, _, p_cgs2) = run("solver.gram_schmidt=classical", 2);
    assert!(
        s_mgs.lin_iters > s_mgs.newton_iters,
        "{} Krylov iterations in {} Newton iterations: too few to tell",
        s_mgs.lin_iters,
        s_mgs.newton_iters
    );
    assert!(
        p_cgs != p_mgs,
        "passes: classical {p_cgs} ({} Krylov iterations), modified {p_mgs} ({})",
        s_cgs.lin_iters,
        s_mgs.lin_iters
    );
    let bits = |a: &[f64]| a.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
    assert!(
        bits(&y_cgs) == bits(&y_cgs2),
        "classical Gram-Schmidt differs on 2 threads"
    );
    assert_eq!(p_cgs, p_cgs2);
    let dx = max_dx(&y_mgs, &y_cgs);
    assert!(dx < 1e-4, "max |x| difference {dx}");
}

#[test]
fn auto_chooses_the_direct_solver_for_small_lattices_and_fft_for_large() {
    let linear = |o: &[&str]| scene(o).scene().solver.linear;
    let small = ["lattice.particles_per_side=8", "lattice.box=45"];
    assert_eq!(linear(&small), LinearSpec::Faer);
    // The default is auto: 16x16 is past the crossover.
    assert_eq!(linear(&[]), LinearSpec::GmresFft);
    assert_eq!(linear(&["solver.linear=auto"]), LinearSpec::GmresFft);
    // The switch lies between 11x11 and 12x12, with the 2h pattern of surface tension too.
    let eleven = ["lattice.particles_per_side=11", "lattice.box=61.875"];
    let twelve = ["lattice.particles_per_side=12", "lattice.box=67.5"];
    for q in ["surface_tension=0", "surface_tension=1"] {
        assert_eq!(linear(&[eleven[0], eleven[1], q]), LinearSpec::Faer);
        assert_eq!(linear(&[twelve[0], twelve[1], q]), LinearSpec::GmresFft);
    }
    // An explicit choice is kept.
    assert_eq!(linear(&["solver.linear=faer"]), LinearSpec::Faer);
}

/// Every parallel kernel gives the same bits on 1, 2 and 3 threads, and so does a whole
/// CVODE run on top of them.
#[test]
fn parallel_kernels_are_bit_identical_for_any_thread_count() {
    let sc = scene(&[
        "surface_tension=1",
        "transport.soret=0.002",
        "lattice.particles_per_side=40",
        "lattice.box=225",
        "solver.linear=gmres_fft",
        "run.t_end=3000",
    ]);
    let model = sc.model();
    let y0 = sc.initial_state();
    let run = |threads: usize| {
        on_threads(threads, || {
            let mut s = model.scratch();
            let mut dy = vec![0.0; y0.len()];
            model.rhs(&y0, &mut dy, &mut s).unwrap();
            let pat = Pattern::new(&model);
            let mut js = JacScratch::new(&model, &pat);
            let mut vals = vec![0.0; pat.nnz()];
            model.jacobian(&y0, &pat, &mut vals, &mut js).unwrap();
            let v = random(y0.len(), 11);
            let mut jv = vec![0.0; v.len()];
            pat.mul_blocks(&model, &js, &v, &mut jv);
            let mut c = fft_inverse(&model, &y0, 50.0);
            let mut pz = vec![0.0; v.len()];
            c.solve(&v, &mut pz);
            let mut y = y0.clone();
            let mut st = Stepper::new(&sc, &model, &y, 0.0).unwrap();
            st.advance(&model, &mut y, 0.0, 3000.0).unwrap();
            let bits = |a: &[f64]| a.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
            [bits(&dy), bits(&vals), bits(&jv), bits(&pz), bits(&y)]
        })
    };
    let one = run(1);
    for threads in [2, 3] {
        let other = run(threads);
        for (k, name) in ["rhs", "jacobian", "J v", "FFT solve", "CVODE run"]
            .iter()
            .enumerate()
        {
            assert!(one[k] == other[k], "{name} differs on {threads} threads");
        }
    }
}

/// IDA (a fixed bath) gives the same bits on 1, 2 and 3 threads too: its state is several
/// chunks of the vector operations, which then run in parallel.
#[test]
fn ida_runs_are_bit_identical_for_any_thread_count() {
    let bath = r#"baths=[{"name": "cold", "shape": {"line": {"orientation": "horizontal", "at": 112}}, "temperature": 0.5, "mode": "fixed"}]"#;
    let sc = scene(&[
        bath,
        "initial.temperature=1.0",
        "surface_tension=0",
        "lattice.particles_per_side=40",
        "lattice.box=225",
        "run.t_end=5",
    ]);
    assert_eq!(sc.scene().solver.method, demix::scene::Method::Ida);
    let model = sc.model();
    assert!(model.len() > 3 * 2 * demix::physics::reduce::CHUNK);
    let y0 = demix::app::run::start_state(&sc, &model, None).unwrap();
    let run = |threads: usize| {
        on_threads(threads, || {
            let mut y = y0.clone();
            let mut st = Stepper::new(&sc, &model, &y, 0.0).unwrap();
            st.advance(&model, &mut y, 0.0, 5.0).unwrap();
            y.iter().map(|x| x.to_bits()).collect::<Vec<u64>>()
        })
    };
    let one = run(1);
    assert!(one != y0.iter().map(|x| x.to_bits()).collect::<Vec<u64>>());
    for threads in [2, 3] {
        assert!(run(threads) == one, "IDA run differs on {threads} threads");
    }
}
