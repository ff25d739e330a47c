//! Kernel scaling: criterion benchmarks of the hot kernels and of one CVODE step over
//! lattice sizes. This bench only measures; `demix-maint scaling-report` (src/maint/scaling/)
//! writes `docs/scaling/` from the estimates criterion leaves in `target/criterion`.
//!
//! `cargo bench --bench kernels` runs 2D n = 32..512 and 3D n = 16..64 (about 15-20 min
//! on 2 cores); `DEMIX_BENCH_QUICK=1 cargo bench --bench kernels` is the smoke run (2D
//! n = 32, 64, 3D n = 16, minimum sampling). `DEMIX_BENCH_MEM_GB` (default 1.5) caps the
//! estimated memory of an assembled-Jacobian case. Under `cargo test --benches` every
//! kernel runs once at the quick sizes.
//!
//! Benchmark ids are `kernel/pattern/particles`, e.g. `rhs/2d_q1/65536`; the pattern
//! `2d_q1` is a 2D lattice with surface tension (the `2h` stencil). The lattices, their
//! scenes and the kernel names are `demix::bench`'s, shared with the report.

use criterion::{BatchSize, Bencher, BenchmarkId, Criterion, SamplingMode, Throughput};
use demix::app::run::Stepper;
use demix::bench::{
    assembled_bytes, lattices, mem_budget, pair_kernel, stencil_slots, Lat, GAMMA, STREAM_BYTES,
    WARM_STEPS, WINDOW_STEPS,
};
use demix::integrate::implicit::ModelProblem;
use demix::newton::circulant::FftPreconditioner;
use demix::newton::jacobian::{JacScratch, Pattern};
use demix::newton::linsolve::SparseLu;
use demix::physics::model::Model;
use demix::scene::{LinearSpec, ValidScene};
use demix::sundials::{Cvode, Stats};
use rayon::prelude::*;
use std::hint::black_box;
use std::mem::size_of;
use std::time::{Duration, Instant};

/// The bench scenes' end time: far beyond any step taken here.
const T_FAR: f64 = 1e12;

/// Registers and runs one benchmark `kernel/pattern/particles`.
fn bench<F>(c: &mut Criterion, kernel: &str, lat: Lat, pairs: usize, f: F)
where
    F: FnMut(&mut Bencher),
{
    let count = if pair_kernel(kernel) {
        pairs
    } else {
        lat.particles()
    };
    let mut g = c.benchmark_group(kernel);
    g.sampling_mode(SamplingMode::Flat)
        .throughput(Throughput::Elements(count as u64));
    g.bench_function(BenchmarkId::new(lat.pattern(), lat.particles()), f);
    g.finish();
}

/// One lattice's model, initial state and `f(y)`, as `demix run` builds them.
struct Case {
    lat: Lat,
    model: Model,
    y: Vec<f64>,
    fy: Vec<f64>,
    pairs: usize,
}

impl Case {
    fn new(lat: Lat) -> Self {
        let sc = lat
            .scene(LinearSpec::GmresFft, T_FAR)
            .expect("bench scene is valid");
        let (model, y) = (sc.model(), sc.initial_state());
        let mut fy = vec![0.0; model.len()];
        let mut scratch = model.scratch();
        model
            .rhs(&y, &mut fy, &mut scratch)
            .expect("physical state");
        let pairs = model.graph().pairs();
        Case {
            lat,
            model,
            y,
            fy,
            pairs,
        }
    }

    fn bench(&self, c: &mut Criterion, kernel: &str, f: impl FnMut(&mut Bencher)) {
        bench(c, kernel, self.lat, self.pairs, f);
    }
}

fn bench_rhs(c: &mut Criterion, k: &Case) {
    let mut scratch = k.model.scratch();
    let mut dy = vec![0.0; k.model.len()];
    k.bench(c, "rhs", |b| {
        b.iter(|| {
            k.model
                .rhs(black_box(&k.y), &mut dy, &mut scratch)
                .expect("rhs")
        })
    });
}

/// The FFT preconditioner's parts (production's `FftPreconditioner`): averaged blocks,
/// circulant set-up, one solve.
fn bench_matrix_free(c: &mut Criterion, k: &Case) {
    let mut circ = FftPreconditioner::new(&k.model);
    k.bench(c, "avg_blocks", |b| {
        b.iter(|| {
            circ.average(&k.model, black_box(&k.y))
                .expect("averaged blocks")
        })
    });
    k.bench(c, "fft_setup", |b| {
        b.iter(|| {
            circ.transform();
            circ.set_gamma(GAMMA);
        })
    });
    let mut z = vec![0.0; k.model.len()];
    k.bench(c, "fft_solve", |b| {
        b.iter(|| circ.solve(black_box(&k.fy), &mut z))
    });
}

/// The assembled path: the Jacobian on its pattern, J v, faer's LU of `I - gamma J`.
fn bench_assembled(c: &mut Criterion, k: &Case) {
    let (slots, full) = stencil_slots(&k.model);
    let (_, peak) = assembled_bytes(k.lat.particles(), slots, full);
    if peak > mem_budget() {
        eprintln!(
            "   assembled Jacobian skipped: {:.1} GB estimated",
            peak / 1e9
        );
        return;
    }
    let pat = Pattern::new(&k.model);
    let mut js = JacScratch::new(&k.model, &pat);
    let mut vals = vec![0.0; pat.nnz()];
    k.bench(c, "jac_assemble", |b| {
        b.iter(|| {
            k.model
                .jacobian(black_box(&k.y), &pat, &mut vals, &mut js)
                .expect("jacobian")
        })
    });
    let mut jv = vec![0.0; k.model.len()];
    k.bench(c, "jv_assembled", |b| {
        b.iter(|| pat.mul_blocks(&k.model, &js, black_box(&k.fy), &mut jv))
    });
    drop(js);
    if !k.lat.lu_measured() {
        return;
    }
    let mut m: Vec<f64> = vals.iter().map(|v| -GAMMA * v).collect();
    for col in 0..pat.dim() {
        m[pat.diagonal(col)] += 1.0;
    }
    drop(vals);
    let mut lu = SparseLu::new(&pat).expect("symbolic LU");
    k.bench(c, "lu_factor", |b| {
        b.iter(|| lu.factor(black_box(&m)).expect("numeric LU"))
    });
    k.bench(c, "lu_solve", |b| {
        b.iter_batched_ref(
            || k.fy.clone(),
            |r| lu.solve_in_place(r).expect("LU solve"),
            BatchSize::LargeInput,
        )
    });
}

/// A CVODE set up as `demix run` sets it up (`Stepper::new`), `WARM_STEPS` steps past
/// its start, and the steps it has taken since.
struct Window<'a> {
    cv: Box<Cvode<ModelProblem>>,
    since: usize,
    start: (Stats, f64),
    k: &'a Case,
    scene: &'a ValidScene,
}

impl<'a> Window<'a> {
    fn new(k: &'a Case, scene: &'a ValidScene) -> Self {
        let mut cv = match Stepper::new(scene, &k.model, &k.y, 0.0).expect("CVODE set-up") {
            Stepper::Cvode(cv) => cv,
            _ => unreachable!("the bench scenes run CVODE"),
        };
        for _ in 0..WARM_STEPS {
            cv.step(T_FAR).expect("a CVODE step");
        }
        let start = (cv.stats(), cv.t());
        Window {
            cv,
            since: 0,
            start,
            k,
            scene,
        }
    }

    /// One timed step; first a fresh window (untimed) once this one is `WINDOW` long.
    fn step(&mut self) -> Duration {
        if self.since == WINDOW_STEPS {
            *self = Window::new(self.k, self.scene);
        }
        let t0 = Instant::now();
        self.cv.step(T_FAR).expect("a CVODE step");
        self.since += 1;
        t0.elapsed()
    }

    /// What the steps of this window did.
    fn describe(&self) -> String {
        let (s0, t0) = &self.start;
        let s = self.cv.stats();
        let steps = (s.steps - s0.steps).max(1) as f64;
        let per = |a: u64, b: u64| (a - b) as f64 / steps;
        format!(
            "steps {}..{} covered t = {t0:.3e}..{:.3e} (order {}); per step: {:.2} Newton \
             iterations, {:.2} linear iterations, {:.3} linear set-ups",
            WARM_STEPS,
            WARM_STEPS + self.since,
            self.cv.t(),
            s.last_order,
            per(s.newton_iters, s0.newton_iters),
            per(s.lin_iters, s0.lin_iters),
            per(s.lin_setups, s0.lin_setups)
        )
    }
}

/// One CVODE step with `solver.linear = linear`: criterion times steps `WARM_STEPS` to
/// `WARM_STEPS + WINDOW_STEPS` of a run from the initial state, restarting it (untimed)
/// as often as it needs steps, so every lattice is timed over the same stretch of its run.
fn bench_cvode_step(c: &mut Criterion, k: &Case, kernel: &str, linear: LinearSpec) {
    let sc = k.lat.scene(linear, T_FAR).expect("bench scene is valid");
    let mut w = Window::new(k, &sc);
    k.bench(c, kernel, |b| {
        b.iter_custom(|iters| (0..iters).map(|_| w.step()).sum())
    });
    eprintln!("   {kernel}: last window: {}", w.describe());
}

fn run_lattice(c: &mut Criterion, lat: Lat) {
    let k = Case::new(lat);
    eprintln!(
        "== {} n = {} ({} particles, {} neighbours each, {} pairs)",
        lat.pattern(),
        lat.n,
        k.model.particles(),
        k.model.graph().per(),
        k.pairs
    );
    bench_rhs(c, &k);
    bench_matrix_free(c, &k);
    bench_cvode_step(c, &k, "cvode_gmres_fft", LinearSpec::GmresFft);
    if lat.cvode_faer_measured() {
        bench_cvode_step(c, &k, "cvode_faer", LinearSpec::Faer);
    }
    bench_assembled(c, &k);
}

fn par_sum(a: &[f64]) -> f64 {
    a.par_chunks(1 << 16)
        .map(|c| {
            let mut acc = [0.0f64; 8];
            let mut it = c.chunks_exact(8);
            for q in &mut it {
                acc.iter_mut().zip(q).for_each(|(a, v)| *a += v);
            }
            acc.iter().sum::<f64>() + it.remainder().iter().sum::<f64>()
        })
        .sum()
}

/// STREAM-like read (parallel sum) and copy bandwidth, for the RHS's bandwidth ratio.
fn bench_bandwidth(c: &mut Criterion) {
    let len = STREAM_BYTES / size_of::<f64>();
    let mut a = vec![0.0f64; len];
    let mut b = vec![0.0f64; len];
    // Touch every page before timing.
    a.par_iter_mut()
        .enumerate()
        .for_each(|(i, v)| *v = (i % 1024) as f64);
    b.par_iter_mut().for_each(|v| *v = 1.0);
    let mut g = c.benchmark_group("bandwidth");
    g.sampling_mode(SamplingMode::Flat)
        .throughput(Throughput::Bytes(STREAM_BYTES as u64));
    g.bench_function(BenchmarkId::new("sum", STREAM_BYTES), |bch| {
        bch.iter(|| par_sum(black_box(&a)))
    });
    g.throughput(Throughput::Bytes(2 * STREAM_BYTES as u64));
    g.bench_function(BenchmarkId::new("copy", STREAM_BYTES), |bch| {
        bch.iter(|| {
            b.par_chunks_mut(1 << 16)
                .zip(a.par_chunks(1 << 16))
                .for_each(|(d, s)| d.copy_from_slice(s));
            black_box(&b);
        })
    });
    g.finish();
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let full_run = args.iter().any(|a| a == "--bench") && !args.iter().any(|a| a == "--test");
    let quick =
        !full_run || std::env::var("DEMIX_BENCH_QUICK").is_ok_and(|v| !v.is_empty() && v != "0");
    let (warm_up, measure) = if quick {
        (Duration::from_millis(50), Duration::from_millis(100))
    } else {
        (Duration::from_secs(1), Duration::from_secs(3))
    };
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(warm_up)
        .measurement_time(measure)
        .without_plots()
        .configure_from_args();
    eprintln!(
        "kernels: {} sizes, {} rayon threads",
        if quick { "quick" } else { "full" },
        rayon::current_num_threads()
    );
    bench_bandwidth(&mut c);
    for lat in lattices(quick) {
        run_lattice(&mut c, lat);
    }
    c.final_summary();
}
