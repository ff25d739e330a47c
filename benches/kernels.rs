//! Kernel scaling: criterion benchmarks of the hot kernels over lattice sizes, then a
//! report written from criterion's own estimates into `docs/scaling/`: `scaling.csv`,
//! `scaling.png` (log-log time per call against particles) and `scaling.md` (tables,
//! fitted exponents `time ~ N^p`, the faer-LU / FFT-GMRES crossover, memory per particle,
//! the RHS memory-bandwidth ratio), the markdown also printed to stdout.
//!
//! `cargo bench --bench kernels` runs 2D n = 32..512 and 3D n = 16..64 (about 10-15 min on
//! 2 cores); `DEMIX_BENCH_QUICK=1 cargo bench --bench kernels` is the smoke run (2D n = 32,
//! 64, 3D n = 16, minimum sampling). `DEMIX_BENCH_MEM_GB` (default 1.5) caps the estimated
//! memory of an assembled-Jacobian case. A criterion filter (`-- rhs`) runs a subset (and
//! skips the set-up of the rest); the report then covers only what ran in this process
//! (estimates older than the process start are ignored). Only a full unfiltered run writes
//! `docs/scaling/`; quick and filtered runs write `target/criterion/demix-scaling/`. Under `cargo test --benches` (or
//! `-- --test`) every kernel runs once at the quick sizes and nothing is written.
//!
//! Benchmark ids are `kernel/pattern/particles`, e.g. `rhs/2d_q1/65536`; the pattern
//! `2d_q1` is a 2D lattice with surface tension (the `2h` stencil).

use criterion::{BatchSize, Bencher, BenchmarkId, Criterion, SamplingMode, Throughput};
use demix::newton::circulant::FftPreconditioner;
use demix::newton::jacobian::{JacScratch, Pattern, PointDerivs, Stencil};
use demix::newton::linsolve::SparseLu;
use demix::physics::model::{Model, Point, Scratch, CHUNK};
use rayon::prelude::*;
use rustfft::num_complex::Complex64;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::hint::black_box;
use std::mem::size_of;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// A typical BDF `gamma` of these runs.
const GAMMA: f64 = 100.0;
/// GMRES: Krylov dimension, relative tolerance, iteration cap (10 restarts).
const KRYLOV: usize = 20;
const GMRES_TOL: f64 = 1e-6;
const GMRES_MAX_ITERS: usize = 200;
/// CVODE-like weights `1 / (rtol |y| + atol_i)`, `atol_i` from `run::absolute_tolerances`.
const RTOL: f64 = 1e-6;
const ATOL: f64 = 1e-9;
/// The STREAM-like arrays: 512 MiB of f64.
const STREAM_BYTES: usize = 512 << 20;

/// Kernels in report order, with what one call is.
const KERNELS: [(&str, &str); 9] = [
    ("rhs", "`Model::rhs`: thermo pass (+ `mu_hat` pass with q > 0) and the pair loop"),
    ("jac_assemble", "`Model::jacobian`: analytic blocks and their CSC values"),
    ("jv_assembled", "`Pattern::mul_blocks`: J v from the assembled blocks"),
    ("avg_blocks", "`FftPreconditioner::average`: lattice-averaged blocks (FFT preconditioner set-up, part 1)"),
    ("fft_setup", "`FftPreconditioner::transform` + `set_gamma` (preconditioner set-up, part 2)"),
    ("fft_solve", "`FftPreconditioner::solve`: one application of P^-1 (two multidimensional FFTs)"),
    ("gmres_fft", "one right-preconditioned GMRES(20) solve of (I - gamma J) d = f(y), DQ J v, P^-1 by the Circulant"),
    ("lu_factor", "`SparseLu::factor` of I - gamma J (numeric; symbolic done once in `new`)"),
    ("lu_solve", "`SparseLu::solve_in_place` with that factor"),
];

/// Kernels whose throughput criterion reports in pair interactions.
fn pair_kernel(k: &str) -> bool {
    matches!(k, "rhs" | "jac_assemble" | "jv_assembled" | "avg_blocks")
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Lat {
    dim: usize,
    q: bool,
    n: usize,
}

impl Lat {
    fn pattern(&self) -> String {
        format!("{}d_q{}", self.dim, self.q as u8)
    }

    fn particles(&self) -> usize {
        self.n.pow(self.dim as u32)
    }

    /// Whether faer's LU is measured here (its fill grows too fast beyond).
    fn lu_measured(&self) -> bool {
        match (self.dim, self.q) {
            (2, false) => self.n <= 128,
            (2, true) => self.n <= 64,
            (3, false) => self.n <= 16,
            _ => false,
        }
    }

    fn scene_json(&self) -> String {
        let st = match (self.q, self.dim) {
            (false, _) => 0.0,
            (true, 2) => 1.0,
            (true, _) => 0.5,
        };
        format!(
            r#"{{
                "name": "kernels-{p}-{n}",
                "lattice": {{ "dim": {d}, "particles_per_side": {n}, "box": {side}, "overlap": 2.5 }},
                "surface_tension": {st},
                "initial": {{ "mass_fraction": 0.5, "temperature": 0.6, "noise": 0.002, "seed": 1 }},
                "run": {{ "t_end": 1000, "outputs": 1, "spacing": "linear", "snapshots": 0 }}
            }}"#,
            p = self.pattern(),
            n = self.n,
            d = self.dim,
            side = 5.625 * self.n as f64,
        )
    }
}

fn lattices(quick: bool) -> Vec<Lat> {
    let (two, three): (&[usize], &[usize]) = if quick {
        (&[32, 64], &[16])
    } else {
        (&[32, 64, 128, 256, 512], &[16, 32, 64])
    };
    let mut v = Vec::new();
    for q in [false, true] {
        v.extend(two.iter().map(|&n| Lat { dim: 2, q, n }));
        v.extend(three.iter().map(|&n| Lat { dim: 3, q, n }));
    }
    v
}

/// One benchmark registered with criterion.
#[derive(Clone, Debug)]
struct Planned {
    kernel: &'static str,
    lat: Lat,
    pairs: usize,
}

impl Planned {
    fn id(&self) -> String {
        format!(
            "{}/{}/{}",
            self.kernel,
            self.lat.pattern(),
            self.lat.particles()
        )
    }
}

/// What one GMRES solve did.
#[derive(Clone, Copy, Debug)]
struct GmresOut {
    iterations: usize,
    rhs_evals: usize,
    rel_residual: f64,
    converged: bool,
}

/// One-off facts about faer's LU of one lattice (not criterion timings).
#[derive(Clone, Copy, Debug)]
struct LuFacts {
    symbolic_s: f64,
    /// `||d_lu - d_gmres|| / ||d_lu||` (in the weighted norm).
    vs_gmres: f64,
}

/// Per-lattice facts for the report.
#[derive(Clone, Debug)]
struct Facts {
    lat: Lat,
    per: usize,
    slots: usize,
    full_slots: usize,
    /// Estimated bytes of the assembled-Jacobian case: steady state and peak.
    jac_bytes: f64,
    jac_peak_bytes: f64,
    /// Measured nnz of the assembled pattern (when built).
    nnz: Option<usize>,
    gmres: Option<GmresOut>,
    lu: Option<LuFacts>,
    probe: Option<Probe>,
}

/// Memory measured in a fresh child process (`DEMIX_BENCH_PROBE`): RSS growth, bytes, of
/// each stage with the earlier stages still allocated; peaks are VmHWM (reset at the
/// stage's start) minus the RSS before the stage.
#[derive(Clone, Copy, Debug, Default)]
struct Probe {
    /// Scene, model (graph), y, f(y), the RHS scratch.
    model: f64,
    /// Stencil, averaging scratch and blocks, Circulant, ewt, GMRES vectors, one solve.
    matrix_free: f64,
    /// Pattern, JacScratch, Jacobian values, one assembly (cases within the budget).
    assembled: Option<f64>,
    assembled_peak: Option<f64>,
    /// Newton-matrix values, `SparseLu::new` and the first `factor` (the LU cases).
    lu: Option<f64>,
    lu_peak: Option<f64>,
}

const PROBE_ENV: &str = "DEMIX_BENCH_PROBE";

/// The scene, model and initial state of a lattice.
fn build(lat: Lat) -> (Model, Vec<f64>) {
    let sc = demix::scene::parse(&lat.scene_json(), &[])
        .expect("bench scene parses")
        .validate()
        .expect("bench scene is valid");
    let y = sc.initial_state();
    (sc.model(), y)
}

fn weights(model: &Model, y: &[f64]) -> Vec<f64> {
    demix::app::run::absolute_tolerances(model, y, ATOL)
        .iter()
        .zip(y)
        .map(|(a, y)| 1.0 / (RTOL * y.abs() + a))
        .collect()
}

fn mem_budget() -> f64 {
    std::env::var("DEMIX_BENCH_MEM_GB")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(1.5)
        * 1e9
}

/// The child: builds each stage of one lattice, prints the growth as one JSON line.
fn probe_child(spec: &str) {
    let v: Vec<usize> = spec
        .split(',')
        .map(|s| s.parse().expect("probe spec dim,n,q"))
        .collect();
    let lat = Lat {
        dim: v[0],
        n: v[1],
        q: v[2] == 1,
    };
    let mem = || proc_memory().expect("/proc/self/status");
    let r0 = mem().0;
    let (model, y) = build(lat);
    let mut fy = vec![0.0; model.len()];
    let mut scratch = model.scratch();
    model.rhs(&y, &mut fy, &mut scratch).expect("physical");
    let r1 = mem().0;
    let mut circ = FftPreconditioner::new(&model);
    circ.set_up(&model, &y, GAMMA).expect("averaged blocks");
    let ewt = weights(&model, &y);
    let op = Newton {
        model: &model,
        y: &y,
        fy: &fy,
        ewt: &ewt,
        gamma: GAMMA,
    };
    let mut gm = Gmres::new(&model, KRYLOV);
    let mut d = vec![0.0; model.len()];
    gm.solve(&op, &mut circ, &fy, &mut d);
    let r2 = mem().0;
    let mut out = serde_json::json!({ "model": r1 - r0, "matrix_free": r2 - r1 });
    let st = circ.stencil();
    let (_, peak) = jacobian_bytes(model.particles(), st.slots(), st.full_slots());
    if peak <= mem_budget() {
        let reset = reset_peak();
        let pat = Pattern::new(&model);
        let mut js = JacScratch::new(&model, &pat);
        let mut vals = vec![0.0; pat.nnz()];
        model
            .jacobian(&y, &pat, &mut vals, &mut js)
            .expect("jacobian");
        let (r3, h3) = mem();
        out["assembled"] = (r3 - r2).into();
        if reset {
            out["assembled_peak"] = (h3 - r2).into();
        }
        if lat.lu_measured() {
            let reset = reset_peak();
            let mut m: Vec<f64> = vals.iter().map(|v| -GAMMA * v).collect();
            for col in 0..pat.dim() {
                m[pat.diagonal(col)] += 1.0;
            }
            let mut lu = SparseLu::new(&pat).expect("symbolic LU");
            lu.factor(&m).expect("numeric LU");
            let (r4, h4) = mem();
            out["lu"] = (r4 - r3).into();
            if reset {
                out["lu_peak"] = (h4 - r3).into();
            }
            black_box(&lu);
        }
        black_box((&js, &vals));
    }
    black_box((&gm, &circ, &scratch));
    println!("{out}");
}

/// Runs the child for `lat` (this executable, `DEMIX_BENCH_PROBE=dim,n,q`).
fn run_probe(lat: Lat) -> Option<Probe> {
    let exe = std::env::current_exe().ok()?;
    let out = std::process::Command::new(exe)
        .env(PROBE_ENV, format!("{},{},{}", lat.dim, lat.n, lat.q as u8))
        .stderr(std::process::Stdio::inherit())
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("   memory probe failed: {}", out.status);
        return None;
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(text.lines().last()?).ok()?;
    let f = |k: &str| v[k].as_f64();
    Some(Probe {
        model: f("model")?,
        matrix_free: f("matrix_free")?,
        assembled: f("assembled"),
        assembled_peak: f("assembled_peak"),
        lu: f("lu"),
        lu_peak: f("lu_peak"),
    })
}

impl Facts {
    /// Stored entries per particle of the pattern: 2 rows per x column of every slot, 2 per
    /// U column of every slot within h.
    fn nnz_per_particle(&self) -> f64 {
        match self.nnz {
            Some(z) => z as f64 / self.lat.particles() as f64,
            None => (2 * self.slots + 2 * self.full_slots) as f64,
        }
    }
}

struct Settings {
    quick: bool,
    bench_mode: bool,
    warm_up: Duration,
    measure: Duration,
    mem_budget: f64,
    /// A plain-text criterion filter (substring of the id), when one was given.
    filter: Option<String>,
    exact: bool,
}

impl Settings {
    fn from_env() -> Self {
        let args: Vec<String> = std::env::args().skip(1).collect();
        let has = |f: &str| args.iter().any(|a| a == f);
        let bench_mode = has("--bench") && !has("--test") && !has("--list");
        let quick_env = std::env::var("DEMIX_BENCH_QUICK")
            .map(|v| !v.is_empty() && v != "0")
            .unwrap_or(false);
        let quick = quick_env || !bench_mode;
        let mem_budget = mem_budget();
        let (warm_up, measure) = if quick {
            (Duration::from_millis(50), Duration::from_millis(100))
        } else {
            (Duration::from_secs(1), Duration::from_secs(3))
        };
        Settings {
            quick,
            bench_mode,
            warm_up,
            measure,
            mem_budget,
            filter: criterion_filter(&args),
            exact: has("--exact"),
        }
    }

    /// Whether criterion's filter would run `id` (a regex filter with metacharacters is
    /// not interpreted here: everything is set up and criterion decides).
    fn wanted(&self, id: &str) -> bool {
        match &self.filter {
            None => true,
            Some(f) if f.chars().any(|c| "\\^$.|?*+()[]{}".contains(c)) => true,
            Some(f) if self.exact => id == f,
            Some(f) => id.contains(f.as_str()),
        }
    }

    fn wants_any(&self, kernels: &[&str], lat: &Lat) -> bool {
        kernels
            .iter()
            .any(|k| self.wanted(&format!("{k}/{}/{}", lat.pattern(), lat.particles())))
    }
}

/// The positional FILTER of criterion's command line, if any.
fn criterion_filter(args: &[String]) -> Option<String> {
    const WITH_VALUE: [&str; 16] = [
        "--save-baseline",
        "-s",
        "--baseline",
        "-b",
        "--baseline-lenient",
        "--load-baseline",
        "--sample-size",
        "--warm-up-time",
        "--measurement-time",
        "--nresamples",
        "--noise-threshold",
        "--confidence-level",
        "--significance-level",
        "--format",
        "--profile-time",
        "--plotting-backend",
    ];
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if WITH_VALUE.contains(&a.as_str()) || a == "--color" || a == "-c" {
            it.next();
        } else if !a.starts_with('-') {
            return Some(a.clone());
        }
    }
    None
}

/// Registers and runs one benchmark `kernel/pattern/particles`.
fn bench<F>(
    c: &mut Criterion,
    plan: &mut Vec<Planned>,
    kernel: &'static str,
    lat: Lat,
    pairs: usize,
    f: F,
) where
    F: FnMut(&mut Bencher),
{
    let throughput = if pair_kernel(kernel) {
        Throughput::Elements(pairs as u64)
    } else {
        Throughput::Elements(lat.particles() as u64)
    };
    let mut g = c.benchmark_group(kernel);
    g.sampling_mode(SamplingMode::Flat).throughput(throughput);
    g.bench_function(BenchmarkId::new(lat.pattern(), lat.particles()), f);
    g.finish();
    plan.push(Planned { kernel, lat, pairs });
}

// ---------------------------------------------------------------------------------------
// GMRES

/// The Newton system `(I - gamma J) d = r` at `y`, with CVODE's weights.
struct Newton<'a> {
    model: &'a Model,
    y: &'a [f64],
    fy: &'a [f64],
    ewt: &'a [f64],
    gamma: f64,
}

/// Work vectors of one operator application.
struct OpWork {
    t: Vec<f64>,
    z: Vec<f64>,
    yp: Vec<f64>,
    fp: Vec<f64>,
    scratch: Scratch,
    rhs_evals: usize,
}

impl OpWork {
    /// `out = W (I - gamma J) P^-1 W^-1 v` (W = diag(ewt)): the scaled, right-preconditioned
    /// operator, J z by CVODE's difference quotient `(f(y + sigma z) - f(y)) / sigma`,
    /// `sigma = 1 / ||z||_WRMS`.
    fn apply(&mut self, op: &Newton, prec: &mut FftPreconditioner, v: &[f64], out: &mut [f64]) {
        for ((t, v), w) in self.t.iter_mut().zip(v).zip(op.ewt) {
            *t = v / w;
        }
        prec.solve(&self.t, &mut self.z);
        let wrms = (self
            .z
            .iter()
            .zip(op.ewt)
            .map(|(z, w)| (z * w) * (z * w))
            .sum::<f64>()
            / self.z.len() as f64)
            .sqrt();
        if wrms == 0.0 {
            out.iter_mut().for_each(|o| *o = 0.0);
            return;
        }
        let sigma = 1.0 / wrms;
        for ((p, y), z) in self.yp.iter_mut().zip(op.y).zip(&self.z) {
            *p = y + sigma * z;
        }
        op.model
            .rhs(&self.yp, &mut self.fp, &mut self.scratch)
            .expect("the perturbed state is physical");
        self.rhs_evals += 1;
        for (k, o) in out.iter_mut().enumerate() {
            let jz = (self.fp[k] - op.fy[k]) / sigma;
            *o = op.ewt[k] * (self.z[k] - op.gamma * jz);
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Restarted right-preconditioned GMRES(m): modified Gram-Schmidt, Givens rotations, in
/// the weighted space of CVODE's SPGMR (scaling vectors `ewt`). Serial vector operations
/// (as SUNDIALS' serial N_Vector); the RHS and the FFTs inside are rayon-parallel.
struct Gmres {
    m: usize,
    /// Krylov basis, `m + 1` vectors.
    v: Vec<Vec<f64>>,
    /// Hessenberg matrix, column-major `(m + 1) x m`.
    h: Vec<f64>,
    cs: Vec<f64>,
    sn: Vec<f64>,
    g: Vec<f64>,
    ycoef: Vec<f64>,
    /// Scaled right-hand side and solution.
    wb: Vec<f64>,
    u: Vec<f64>,
    work: OpWork,
}

impl Gmres {
    fn new(model: &Model, m: usize) -> Self {
        let n = model.len();
        Gmres {
            m,
            v: vec![vec![0.0; n]; m + 1],
            h: vec![0.0; (m + 1) * m],
            cs: vec![0.0; m],
            sn: vec![0.0; m],
            g: vec![0.0; m + 1],
            ycoef: vec![0.0; m],
            wb: vec![0.0; n],
            u: vec![0.0; n],
            work: OpWork {
                t: vec![0.0; n],
                z: vec![0.0; n],
                yp: vec![0.0; n],
                fp: vec![0.0; n],
                scratch: model.scratch(),
                rhs_evals: 0,
            },
        }
    }

    /// Bytes per unknown pair (particle) of its vectors.
    fn bytes_per_particle(m: usize) -> f64 {
        // v (m + 1), wb, u, t, z, yp, fp: each 2 f64 per particle.
        ((m + 1 + 6) * 2 * size_of::<f64>()) as f64
    }

    /// Solves `(I - gamma J) x = b` from `x = 0`.
    fn solve(
        &mut self,
        op: &Newton,
        prec: &mut FftPreconditioner,
        b: &[f64],
        x: &mut [f64],
    ) -> GmresOut {
        let m = self.m;
        let hi = |i: usize, j: usize| i + (m + 1) * j;
        self.work.rhs_evals = 0;
        for ((wb, b), w) in self.wb.iter_mut().zip(b).zip(op.ewt) {
            *wb = w * b;
        }
        let beta0 = dot(&self.wb, &self.wb).sqrt();
        self.u.iter_mut().for_each(|u| *u = 0.0);
        let mut out = GmresOut {
            iterations: 0,
            rhs_evals: 0,
            rel_residual: 0.0,
            converged: true,
        };
        if beta0 == 0.0 {
            x.iter_mut().for_each(|x| *x = 0.0);
            return out;
        }
        let target = GMRES_TOL * beta0;
        self.v[0].copy_from_slice(&self.wb);
        let mut beta = beta0;
        loop {
            let inv = 1.0 / beta;
            self.v[0].iter_mut().for_each(|v| *v *= inv);
            self.g.iter_mut().for_each(|g| *g = 0.0);
            self.g[0] = beta;
            let mut k = 0;
            for j in 0..m {
                let (lo, up) = self.v.split_at_mut(j + 1);
                let w = &mut up[0];
                self.work.apply(op, prec, &lo[j], w);
                out.iterations += 1;
                for (i, vi) in lo.iter().enumerate() {
                    let hij = dot(w, vi);
                    self.h[hi(i, j)] = hij;
                    w.iter_mut().zip(vi).for_each(|(w, v)| *w -= hij * v);
                }
                let hn = dot(w, w).sqrt();
                self.h[hi(j + 1, j)] = hn;
                if hn > 0.0 {
                    let inv = 1.0 / hn;
                    w.iter_mut().for_each(|w| *w *= inv);
                }
                for i in 0..j {
                    let (a, b) = (self.h[hi(i, j)], self.h[hi(i + 1, j)]);
                    self.h[hi(i, j)] = self.cs[i] * a + self.sn[i] * b;
                    self.h[hi(i + 1, j)] = -self.sn[i] * a + self.cs[i] * b;
                }
                let (a, b) = (self.h[hi(j, j)], self.h[hi(j + 1, j)]);
                let r = a.hypot(b);
                self.cs[j] = a / r;
                self.sn[j] = b / r;
                self.h[hi(j, j)] = r;
                self.h[hi(j + 1, j)] = 0.0;
                self.g[j + 1] = -self.sn[j] * self.g[j];
                self.g[j] *= self.cs[j];
                k = j + 1;
                if self.g[j + 1].abs() <= target || hn == 0.0 || out.iterations >= GMRES_MAX_ITERS {
                    break;
                }
            }
            for i in (0..k).rev() {
                let mut s = self.g[i];
                for l in i + 1..k {
                    s -= self.h[hi(i, l)] * self.ycoef[l];
                }
                self.ycoef[i] = s / self.h[hi(i, i)];
            }
            for (vi, &c) in self.v.iter().zip(&self.ycoef[..k]) {
                self.u.iter_mut().zip(vi).for_each(|(u, v)| *u += c * v);
            }
            let estimate = self.g[k].abs();
            out.rel_residual = estimate / beta0;
            if estimate <= target {
                break;
            }
            if out.iterations >= GMRES_MAX_ITERS {
                out.converged = false;
                break;
            }
            // Restart from the true residual.
            let (first, _) = self.v.split_at_mut(1);
            self.work.apply(op, prec, &self.u, &mut first[0]);
            for (r, wb) in first[0].iter_mut().zip(&self.wb) {
                *r = wb - *r;
            }
            beta = dot(&first[0], &first[0]).sqrt();
            out.rel_residual = beta / beta0;
            if beta <= target {
                break;
            }
        }
        // x = P^-1 W^-1 u.
        for ((t, u), w) in self.work.t.iter_mut().zip(&self.u).zip(op.ewt) {
            *t = u / w;
        }
        prec.solve(&self.work.t, x);
        out.rhs_evals = self.work.rhs_evals;
        out
    }
}

// ---------------------------------------------------------------------------------------
// The benchmarks of one lattice

/// Resets this process's VmHWM to its current RSS (Linux `clear_refs` value 5).
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// VmRSS and VmHWM of this process, bytes.
fn proc_memory() -> Option<(f64, f64)> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let field = |name: &str| -> Option<f64> {
        let l = s.lines().find(|l| l.starts_with(name))?;
        let kib: f64 = l.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib * 1024.0)
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// Estimated bytes of the assembled case: `JacScratch::new` (points, derivatives, 2x2
/// blocks per slot), the pattern (position `[u32; 4]` and column `u32` per slot; `row_idx`
/// usize, `source` u32 and the values f64 per entry; `col_ptr`), and `Pattern::new`'s
/// transient per-column row lists (up to 2x their length by Vec growth).
fn jacobian_bytes(particles: usize, slots: usize, full: usize) -> (f64, f64) {
    let n = particles as f64;
    let nnz = n * (2 * slots + 2 * full) as f64;
    let per_slot = (size_of::<[f64; 4]>() + size_of::<[u32; 4]>() + size_of::<u32>()) as f64;
    let per_entry = (size_of::<usize>() + size_of::<u32>() + size_of::<f64>()) as f64;
    let steady = n * slots as f64 * per_slot
        + nnz * per_entry
        + n * (size_of::<Point>() + size_of::<PointDerivs>() + 2 * size_of::<usize>()) as f64;
    (steady, steady + 2.0 * nnz * size_of::<usize>() as f64)
}

fn run_lattice(
    c: &mut Criterion,
    set: &Settings,
    lat: Lat,
    plan: &mut Vec<Planned>,
    facts: &mut Vec<Facts>,
    skips: &mut Vec<(String, String)>,
) {
    let all: Vec<&str> = KERNELS.iter().map(|k| k.0).collect();
    if !set.wants_any(&all, &lat) {
        return;
    }
    // Memory first, in a fresh process, while this one holds nothing of the lattice.
    let probe = if set.bench_mode && set.filter.is_none() {
        run_probe(lat)
    } else {
        None
    };
    let (model, y) = build(lat);
    let np = model.particles();
    assert_eq!(np, lat.particles());
    let pairs = model.graph().pairs();
    let pid = |k: &str| format!("{k}/{}/{np}", lat.pattern());
    eprintln!(
        "== {} n = {} ({np} particles, {} neighbours each, {pairs} pairs)",
        lat.pattern(),
        lat.n,
        model.graph().per()
    );

    let mut fy = vec![0.0; model.len()];
    let mut scratch = model.scratch();
    model
        .rhs(&y, &mut fy, &mut scratch)
        .expect("physical state");
    if set.wanted(&pid("rhs")) {
        let mut dy = vec![0.0; model.len()];
        bench(c, plan, "rhs", lat, pairs, |b| {
            b.iter(|| {
                model
                    .rhs(black_box(&y), &mut dy, &mut scratch)
                    .expect("rhs")
            })
        });
    }
    drop(scratch);

    let st = Stencil::new(&model);
    let mut fact = Facts {
        lat,
        per: model.graph().per(),
        slots: st.slots(),
        full_slots: st.full_slots(),
        jac_bytes: 0.0,
        jac_peak_bytes: 0.0,
        nnz: None,
        gmres: None,
        lu: None,
        probe,
    };
    (fact.jac_bytes, fact.jac_peak_bytes) = jacobian_bytes(np, st.slots(), st.full_slots());

    // The matrix-free path: averaged blocks, the FFT preconditioner, GMRES.
    let ewt = weights(&model, &y);
    let mut d_gmres = vec![0.0; model.len()];
    let mf = ["avg_blocks", "fft_setup", "fft_solve", "gmres_fft"];
    let needs_gmres = set.wants_any(&mf, &lat)
        || (lat.lu_measured() && set.wants_any(&["lu_factor", "lu_solve"], &lat));
    if needs_gmres {
        let mut circ = FftPreconditioner::new(&model);
        circ.average(&model, &y).expect("averaged blocks");
        if set.wanted(&pid("avg_blocks")) {
            bench(c, plan, "avg_blocks", lat, pairs, |b| {
                b.iter(|| {
                    circ.average(&model, black_box(&y))
                        .expect("averaged blocks")
                })
            });
        }
        circ.transform();
        circ.set_gamma(GAMMA);
        if set.wanted(&pid("fft_setup")) {
            bench(c, plan, "fft_setup", lat, pairs, |b| {
                b.iter(|| {
                    circ.transform();
                    circ.set_gamma(GAMMA);
                })
            });
        }
        if circ.singular_modes() > 0 {
            eprintln!("   note: {} near-singular modes", circ.singular_modes());
        }
        if set.wanted(&pid("fft_solve")) {
            let mut z = vec![0.0; model.len()];
            bench(c, plan, "fft_solve", lat, pairs, |b| {
                b.iter(|| circ.solve(black_box(&fy), &mut z))
            });
        }
        let op = Newton {
            model: &model,
            y: &y,
            fy: &fy,
            ewt: &ewt,
            gamma: GAMMA,
        };
        let mut gm = Gmres::new(&model, KRYLOV);
        let out = gm.solve(&op, &mut circ, &fy, &mut d_gmres);
        eprintln!(
            "   gmres: {} iterations, {} RHS evaluations, relative residual {:.2e}{}",
            out.iterations,
            out.rhs_evals,
            out.rel_residual,
            if out.converged {
                ""
            } else {
                " (NOT converged)"
            }
        );
        fact.gmres = Some(out);
        if set.wanted(&pid("gmres_fft")) {
            let mut d = vec![0.0; model.len()];
            bench(c, plan, "gmres_fft", lat, pairs, |b| {
                b.iter(|| gm.solve(&op, &mut circ, black_box(&fy), &mut d))
            });
        }
    }

    // The assembled path: the Jacobian on its pattern, J v, faer's LU.
    let assembled = ["jac_assemble", "jv_assembled", "lu_factor", "lu_solve"];
    if !set.wants_any(&assembled, &lat) {
        facts.push(fact);
        return;
    }
    if fact.jac_peak_bytes > set.mem_budget {
        let why = format!(
            "assembled Jacobian ({} slots/particle, {:.0} entries/particle): estimated {:.1} GB \
             ({:.1} GB peak while building the pattern) > the {:.1} GB budget (DEMIX_BENCH_MEM_GB)",
            fact.slots,
            fact.nnz_per_particle(),
            fact.jac_bytes / 1e9,
            fact.jac_peak_bytes / 1e9,
            set.mem_budget / 1e9
        );
        skips.push((format!("jac_assemble, jv_assembled {}", pid("*")), why));
        facts.push(fact);
        return;
    }
    let pat = Pattern::new(&model);
    fact.nnz = Some(pat.nnz());
    let mut js = JacScratch::new(&model, &pat);
    let mut vals = vec![0.0; pat.nnz()];
    model
        .jacobian(&y, &pat, &mut vals, &mut js)
        .expect("jacobian");
    if set.wanted(&pid("jac_assemble")) {
        bench(c, plan, "jac_assemble", lat, pairs, |b| {
            b.iter(|| {
                model
                    .jacobian(black_box(&y), &pat, &mut vals, &mut js)
                    .expect("jacobian")
            })
        });
    }
    if set.wanted(&pid("jv_assembled")) {
        let mut jv = vec![0.0; model.len()];
        bench(c, plan, "jv_assembled", lat, pairs, |b| {
            b.iter(|| pat.mul_blocks(&model, &js, black_box(&fy), &mut jv))
        });
    }
    drop(js);
    if lat.lu_measured() && set.wants_any(&["lu_factor", "lu_solve"], &lat) {
        let mut m: Vec<f64> = vals.iter().map(|v| -GAMMA * v).collect();
        for col in 0..pat.dim() {
            m[pat.diagonal(col)] += 1.0;
        }
        drop(vals);
        let t0 = Instant::now();
        let mut lu = SparseLu::new(&pat).expect("symbolic LU");
        let symbolic_s = t0.elapsed().as_secs_f64();
        lu.factor(&m).expect("numeric LU");
        let mut d_lu = fy.clone();
        lu.solve_in_place(&mut d_lu).expect("LU solve");
        let (num, den) = d_lu
            .iter()
            .zip(&d_gmres)
            .zip(&ewt)
            .fold((0.0, 0.0), |(n, d), ((a, b), w)| {
                (n + (w * (a - b)).powi(2), d + (w * a).powi(2))
            });
        let lf = LuFacts {
            symbolic_s,
            vs_gmres: (num / den).sqrt(),
        };
        eprintln!(
            "   faer LU: symbolic {:.3} s (one measurement), |d_lu - d_gmres|/|d_lu| = {:.1e}",
            symbolic_s, lf.vs_gmres
        );
        fact.lu = Some(lf);
        if set.wanted(&pid("lu_factor")) {
            bench(c, plan, "lu_factor", lat, pairs, |b| {
                b.iter(|| lu.factor(black_box(&m)).expect("numeric LU"))
            });
        }
        if set.wanted(&pid("lu_solve")) {
            bench(c, plan, "lu_solve", lat, pairs, |b| {
                b.iter_batched_ref(
                    || fy.clone(),
                    |r| lu.solve_in_place(r).expect("LU solve"),
                    BatchSize::LargeInput,
                )
            });
        }
    }
    facts.push(fact);
}

// ---------------------------------------------------------------------------------------
// Memory bandwidth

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

fn bench_bandwidth(c: &mut Criterion, set: &Settings) -> bool {
    let ids = ["bandwidth/sum", "bandwidth/copy"];
    if !ids
        .iter()
        .any(|i| set.wanted(&format!("{i}/{STREAM_BYTES}")))
    {
        return false;
    }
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
    true
}

// ---------------------------------------------------------------------------------------
// Reading criterion's estimates

/// Where criterion writes (its own rule: `$CRITERION_HOME`, `$CARGO_TARGET_DIR/criterion`,
/// the target directory of `cargo metadata`, `target/criterion`).
fn criterion_dir() -> PathBuf {
    if let Some(h) = std::env::var_os("CRITERION_HOME") {
        return PathBuf::from(h);
    }
    if let Some(t) = std::env::var_os("CARGO_TARGET_DIR") {
        return PathBuf::from(t).join("criterion");
    }
    let meta = std::env::var_os("CARGO").and_then(|cargo| {
        let out = std::process::Command::new(cargo)
            .args(["metadata", "--format-version", "1", "--no-deps"])
            .output()
            .ok()?;
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
        Some(PathBuf::from(v["target_directory"].as_str()?).join("criterion"))
    });
    meta.unwrap_or_else(|| PathBuf::from("target/criterion"))
}

/// A file written by this run (not left over from an earlier one).
fn fresh_json(path: &Path, start: SystemTime) -> Option<serde_json::Value> {
    let modified = std::fs::metadata(path).ok()?.modified().ok()?;
    if modified < start {
        return None;
    }
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

#[derive(Clone, Copy, Debug)]
struct Estimate {
    mean_ns: f64,
    lo_ns: f64,
    hi_ns: f64,
}

fn estimate(dir: &Path, id: &str, start: SystemTime) -> Option<Estimate> {
    let v = fresh_json(&dir.join(id).join("new/estimates.json"), start)?;
    let m = &v["mean"];
    Some(Estimate {
        mean_ns: m["point_estimate"].as_f64()?,
        lo_ns: m["confidence_interval"]["lower_bound"].as_f64()?,
        hi_ns: m["confidence_interval"]["upper_bound"].as_f64()?,
    })
}

/// The fastest sample's time per iteration (best of the samples), ns.
fn best_sample(dir: &Path, id: &str, start: SystemTime) -> Option<f64> {
    let v = fresh_json(&dir.join(id).join("new/sample.json"), start)?;
    let iters = v["iters"].as_array()?;
    let times = v["times"].as_array()?;
    iters
        .iter()
        .zip(times)
        .filter_map(|(i, t)| Some(t.as_f64()? / i.as_f64()?))
        .min_by(f64::total_cmp)
}

// ---------------------------------------------------------------------------------------
// The report

struct Row {
    p: Planned,
    e: Estimate,
    gmres: Option<GmresOut>,
}

fn fmt_time(ns: f64) -> String {
    if !ns.is_finite() {
        return "-".into();
    }
    let (v, u) = if ns < 1e3 {
        (ns, "ns")
    } else if ns < 1e6 {
        (ns / 1e3, "µs")
    } else if ns < 1e9 {
        (ns / 1e6, "ms")
    } else {
        (ns / 1e9, "s")
    };
    if v < 10.0 {
        format!("{v:.2} {u}")
    } else if v < 100.0 {
        format!("{v:.1} {u}")
    } else {
        format!("{v:.0} {u}")
    }
}

fn fmt_n(n: f64) -> String {
    if n >= 1e6 {
        format!("{:.2}e6", n / 1e6)
    } else {
        format!("{n:.0}")
    }
}

/// Least squares of `ln t = ln a + p ln N`: `(p, ln a, standard error of p)`.
fn fit(points: &[(f64, f64)]) -> Option<(f64, f64, Option<f64>)> {
    if points.len() < 2 {
        return None;
    }
    let k = points.len() as f64;
    let xs: Vec<f64> = points.iter().map(|p| p.0.ln()).collect();
    let ys: Vec<f64> = points.iter().map(|p| p.1.ln()).collect();
    let (mx, my) = (xs.iter().sum::<f64>() / k, ys.iter().sum::<f64>() / k);
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    if sxx == 0.0 {
        return None;
    }
    let p = sxy / sxx;
    let a = my - p * mx;
    let se = (points.len() > 2).then(|| {
        let rss: f64 = xs
            .iter()
            .zip(&ys)
            .map(|(x, y)| (y - a - p * x).powi(2))
            .sum();
        (rss / (k - 2.0) / sxx).sqrt()
    });
    Some((p, a, se))
}

/// Series `(kernel, pattern)` -> sorted `(particles, ns)`.
type Series = BTreeMap<(String, String), Vec<(f64, f64)>>;

fn series(rows: &[Row]) -> Series {
    let mut s: Series = BTreeMap::new();
    for r in rows {
        s.entry((r.p.kernel.to_string(), r.p.lat.pattern()))
            .or_default()
            .push((r.p.lat.particles() as f64, r.e.mean_ns));
    }
    for v in s.values_mut() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    s
}

fn kernel_rank(k: &str) -> usize {
    KERNELS
        .iter()
        .position(|q| q.0 == k)
        .unwrap_or(KERNELS.len())
}

/// Sum of two series at their common sizes.
fn add_series(a: &[(f64, f64)], b: &[(f64, f64)]) -> Vec<(f64, f64)> {
    a.iter()
        .filter_map(|&(n, t)| b.iter().find(|q| q.0 == n).map(|q| (n, t + q.1)))
        .collect()
}

/// Where `slow` (cheaper at small N) overtakes `fast`: measured bracket, or extrapolated
/// by the power-law fits.
fn crossover(lu: &[(f64, f64)], gm: &[(f64, f64)], dim: usize) -> String {
    let both: Vec<(f64, f64, f64)> = lu
        .iter()
        .filter_map(|&(n, t)| gm.iter().find(|q| q.0 == n).map(|q| (n, t, q.1)))
        .collect();
    if both.is_empty() {
        return "no size with both measured".into();
    }
    let side = |n: f64| format!("n ≈ {:.0}", n.powf(1.0 / dim as f64));
    if both[0].1 > both[0].2 {
        let below = match (fit(lu), fit(gm)) {
            (Some((p, a, _)), Some((r, b, _))) if p > r => {
                let n = ((b - a) / (p - r)).exp();
                format!(
                    "; the fits extrapolated down cross at N ≈ {} ({}), below any lattice measured",
                    fmt_n(n),
                    side(n)
                )
            }
            _ => String::new(),
        };
        return format!(
            "LU already slower at the smallest size measured (N = {}: {} vs {}){below}",
            both[0].0,
            fmt_time(both[0].1),
            fmt_time(both[0].2)
        );
    }
    for w in both.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b.1 > b.2 {
            // ln(lu/gm) is linear in ln N between the two sizes.
            let (ra, rb) = ((a.1 / a.2).ln(), (b.1 / b.2).ln());
            let x = a.0.ln() + (b.0.ln() - a.0.ln()) * (-ra) / (rb - ra);
            let n = x.exp();
            return format!(
                "**N ≈ {} ({})**, measured between N = {} and {} (log-log interpolation)",
                fmt_n(n),
                side(n),
                a.0,
                b.0
            );
        }
    }
    match (fit(lu), fit(gm)) {
        (Some((p, a, _)), Some((r, b, _))) if p > r => {
            let n = ((b - a) / (p - r)).exp();
            let last = both.last().map(|l| l.0).unwrap_or(0.0);
            format!(
                "**N ≈ {} ({})**, extrapolated beyond the largest common size N = {} by the fits \
                 (LU ~ N^{p:.2}, GMRES ~ N^{r:.2})",
                fmt_n(n),
                side(n),
                last
            )
        }
        (Some((p, _, _)), Some((r, _, _))) => format!(
            "none predicted: LU is faster at every size measured and its fitted exponent \
             ({p:.2}) does not exceed GMRES's ({r:.2})"
        ),
        _ => "LU faster at every size measured; too few sizes to extrapolate".into(),
    }
}

struct Machine {
    threads: usize,
    cpu: String,
    sum_bw: Option<f64>,
    copy_bw: Option<f64>,
}

fn report(
    set: &Settings,
    rows: &[Row],
    facts: &[Facts],
    skips: &[(String, String)],
    machine: &Machine,
) -> String {
    let mut md = String::new();
    let w = &mut md;
    let _ = writeln!(w, "# Kernel scaling\n");
    if set.quick {
        let _ = writeln!(
            w,
            "**QUICK MODE (`DEMIX_BENCH_QUICK=1`, a smoke run): few sizes, minimum sampling; \
             rerun `cargo bench --bench kernels` for the real numbers.**\n"
        );
    }
    let _ = writeln!(
        w,
        "`cargo bench --bench kernels` (benches/kernels.rs). Machine: {} ({} rayon threads; \
         shared, so other load inflates times). criterion: flat sampling, 10 samples, warm-up \
         {:.2} s, measurement {:.2} s per benchmark; a time is criterion's mean per call (its \
         95% interval in `scaling.csv`). Initial state of the runs (x = 0.5 ± 0.2%, T = 0.6, \
         box 5.625 n, overlap 2.5); gamma = {GAMMA}. Ids `kernel/pattern/particles`, \
         pattern `2d_q1` = 2D with surface tension (q = 1; 3D: q = 0.5).\n",
        machine.cpu,
        machine.threads,
        set.warm_up.as_secs_f64(),
        set.measure.as_secs_f64()
    );
    let _ = writeln!(w, "| kernel | one call |\n|---|---|");
    for (k, d) in KERNELS {
        let _ = writeln!(w, "| `{k}` | {d} |");
    }
    let _ = writeln!(
        w,
        "\nThe RHS, J v, Jacobian, averaging and FFT kernels run on rayon's pool; faer's LU \
         runs sequentially (`Par::Seq`, as in the solver); GMRES's vector operations are \
         serial (as SUNDIALS' serial N_Vector) around parallel RHS and FFT calls.\n"
    );

    // Time per call, one table per dimension.
    let s = series(rows);
    for dim in [2, 3] {
        let sizes: BTreeSet<usize> = rows
            .iter()
            .filter(|r| r.p.lat.dim == dim)
            .map(|r| r.p.lat.n)
            .collect();
        if sizes.is_empty() {
            continue;
        }
        let _ = writeln!(w, "## Time per call, {dim}D\n");
        let mut head = "| kernel | q |".to_string();
        let mut rule = "|---|---|".to_string();
        for n in &sizes {
            let _ = write!(head, " {n}^{dim} = {} |", n.pow(dim as u32));
            rule.push_str("---|");
        }
        let _ = writeln!(w, "{head}\n{rule}");
        let mut keys: Vec<(&String, &String)> = s
            .keys()
            .filter(|k| k.1.starts_with(&format!("{dim}d")))
            .map(|k| (&k.0, &k.1))
            .collect();
        keys.sort_by_key(|k| (kernel_rank(k.0), k.1.clone()));
        for (k, p) in &keys {
            let q = if p.ends_with("q1") { "1" } else { "0" };
            let mut line = format!("| `{k}` | {q} |");
            for n in &sizes {
                let np = n.pow(dim as u32) as f64;
                let cell = s[&((*k).clone(), (*p).clone())]
                    .iter()
                    .find(|v| v.0 == np)
                    .map(|v| fmt_time(v.1))
                    .unwrap_or_else(|| "-".into());
                let _ = write!(line, " {cell} |");
            }
            let _ = writeln!(w, "{line}");
        }
        for q in [false, true] {
            let mut line = format!("| GMRES iterations | {} |", q as u8);
            let mut any = false;
            for n in &sizes {
                let cell = facts
                    .iter()
                    .find(|f| f.lat == Lat { dim, q, n: *n })
                    .and_then(|f| f.gmres)
                    .map(|g| {
                        any = true;
                        format!(
                            "{}{}",
                            g.iterations,
                            if g.converged { "" } else { " (not conv.)" }
                        )
                    })
                    .unwrap_or_else(|| "-".into());
                let _ = write!(line, " {cell} |");
            }
            if any {
                let _ = writeln!(w, "{line}");
            }
        }
        let _ = writeln!(w);
    }

    // Fits.
    let _ = writeln!(
        w,
        "## Fitted exponents `time ~ N^p`\n\nLeast squares on log time against log N over the \
         sizes measured (± its standard error with 3 or more sizes). Rate: pair interactions \
         per second for the pair kernels, particles per second for the others.\n"
    );
    let _ = writeln!(
        w,
        "| kernel | pattern | sizes | N range | p | time at largest N | ns per particle | rate at largest N |\n|---|---|---|---|---|---|---|---|"
    );
    let mut keys: Vec<&(String, String)> = s.keys().collect();
    keys.sort_by_key(|k| (kernel_rank(&k.0), k.1.clone()));
    for k in keys {
        let pts = &s[k];
        let (n_last, t_last) = *pts.last().expect("non-empty series");
        let pairs = rows
            .iter()
            .find(|r| {
                r.p.kernel == k.0
                    && r.p.lat.pattern() == k.1
                    && r.p.lat.particles() as f64 == n_last
            })
            .map(|r| r.p.pairs)
            .unwrap_or(0);
        let rate = if pair_kernel(&k.0) {
            format!("{:.3e} pairs/s", pairs as f64 / (t_last * 1e-9))
        } else {
            format!("{:.3e} particles/s", n_last / (t_last * 1e-9))
        };
        let p = match fit(pts) {
            Some((p, _, Some(se))) => format!("{p:.2} ± {se:.2}"),
            Some((p, _, None)) => format!("{p:.2}"),
            None => "-".into(),
        };
        let _ = writeln!(
            w,
            "| `{}` | {} | {} | {}..{} | {p} | {} | {:.1} | {rate} |",
            k.0,
            k.1,
            pts.len(),
            pts[0].0,
            n_last,
            fmt_time(t_last),
            t_last / n_last
        );
    }
    let _ = writeln!(w);

    // Crossover.
    let _ = writeln!(
        w,
        "## faer LU against FFT-preconditioned GMRES\n\nPer Newton matrix: LU = `lu_factor` + \
         one `lu_solve` of the full Newton matrix (2h pattern with surface tension); GMRES = \
         one `gmres_fft` solve of the same system (r = f(y), from d = 0). \"With set-up\" adds \
         each side's per-matrix set-up: `jac_assemble` to the LU, `avg_blocks` + `fft_setup` \
         to GMRES. Symbolic analysis (`SparseLu::new`, once per run) is a single wall-clock \
         measurement, not criterion's. LU memory (measured in a fresh child process, after the \
         assembled Jacobian): RSS growth across the Newton-matrix values, `SparseLu::new` and \
         the first `factor`; peak: VmHWM (reset at the start) minus the RSS before. Break-even iterations: how many GMRES iterations one solve \
         could take before it costs as much as LU factor + solve, taking the GMRES time as \
         proportional to its iterations (the initial, nearly uniform state is the FFT \
         preconditioner's best case: the averaged operator is almost the true one; iteration \
         counts rise once domains form). `|d_lu - d_gmres|` is relative, in the weighted norm \
         (GMRES relative residual tolerance 1e-6).\n"
    );
    for pattern in ["2d_q0", "2d_q1", "3d_q0", "3d_q1"] {
        let get = |k: &str| {
            s.get(&(k.to_string(), pattern.to_string()))
                .cloned()
                .unwrap_or_default()
        };
        let (fac, sol, gm) = (get("lu_factor"), get("lu_solve"), get("gmres_fft"));
        let lu_facts: Vec<&Facts> = facts
            .iter()
            .filter(|f| f.lat.pattern() == pattern && f.lu.is_some())
            .collect();
        if fac.is_empty() && gm.is_empty() {
            continue;
        }
        let dim = if pattern.starts_with('2') { 2 } else { 3 };
        let _ = writeln!(w, "### {pattern}\n");
        if !fac.is_empty() {
            let _ = writeln!(
                w,
                "| N | nnz/particle | symbolic (once) | factor | solve | factor + solve | GMRES solve (iters) | (factor + solve) / GMRES | solve / GMRES | break-even GMRES iterations | LU RSS growth | LU peak RSS growth | \\|d_lu - d_gmres\\| |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|"
            );
            for f in &lu_facts {
                let n = f.lat.particles() as f64;
                let at = |v: &[(f64, f64)]| v.iter().find(|q| q.0 == n).map(|q| q.1);
                let (tf, ts, tg) = (at(&fac), at(&sol), at(&gm));
                let lu = f.lu.expect("lu facts");
                let mb = |b: Option<f64>| {
                    b.map(|b| format!("{:.1} MB ({:.0} B/particle)", b / 1e6, b / n))
                        .unwrap_or_else(|| "-".into())
                };
                let sum = tf.zip(ts).map(|(a, b)| a + b);
                let iters = f.gmres.map(|g| g.iterations).unwrap_or(0);
                let ratio = |a: Option<f64>, d: &str| {
                    a.zip(tg)
                        .map(|(a, b)| format!("{:.2}", a / b))
                        .unwrap_or_else(|| d.into())
                };
                let _ =
                    writeln!(
                    w,
                    "| {n} | {:.0} | {:.3} s | {} | {} | {} | {} ({iters}) | {} | {} | {} | {} | {} | {:.1e} |",
                    f.nnz_per_particle(),
                    lu.symbolic_s,
                    fmt_time(tf.unwrap_or(f64::NAN)),
                    fmt_time(ts.unwrap_or(f64::NAN)),
                    fmt_time(sum.unwrap_or(f64::NAN)),
                    fmt_time(tg.unwrap_or(f64::NAN)),
                    ratio(sum, "-"),
                    ratio(ts, "-"),
                    sum.zip(tg)
                        .map(|(a, b)| format!("{:.0}", iters as f64 * a / b))
                        .unwrap_or_else(|| "-".into()),
                    mb(f.probe.and_then(|p| p.lu)),
                    mb(f.probe.and_then(|p| p.lu_peak)),
                    lu.vs_gmres
                );
            }
            let _ = writeln!(w);
        }
        if fac.is_empty() {
            let _ = writeln!(w, "LU not measured for this pattern (see Skipped).\n");
            continue;
        }
        let lu = add_series(&fac, &sol);
        let _ = writeln!(w, "- crossover (solve only): {}", crossover(&lu, &gm, dim));
        let lu_set = add_series(&lu, &get("jac_assemble"));
        let gm_set = add_series(&add_series(&gm, &get("avg_blocks")), &get("fft_setup"));
        let _ = writeln!(
            w,
            "- crossover (with set-up): {}",
            crossover(&lu_set, &gm_set, dim)
        );
        if let (Some((p, a, _)), Some(last)) = (fit(&lu), lu.last()) {
            let larger: Vec<String> = gm
                .iter()
                .filter(|q| q.0 > last.0)
                .map(|q| {
                    format!(
                        "N = {}: LU ≈ {} vs GMRES {}",
                        q.0,
                        fmt_time((a + p * q.0.ln()).exp()),
                        fmt_time(q.1)
                    )
                })
                .collect();
            if !larger.is_empty() {
                let _ = writeln!(
                    w,
                    "- LU extrapolated by its fit (N^{p:.2}) to the sizes it was not run at: {}",
                    larger.join("; ")
                );
            }
        }
        let _ = writeln!(w);
    }

    // Memory per particle.
    let _ = writeln!(
        w,
        "## Memory per particle\n\nComputed (size_of and lengths, from the element types in the \
         source) unless marked measured; at each pattern's largest lattice run. Measured: RSS \
         growth of each stage in a fresh child process, with the earlier stages still \
         allocated (page granularity and allocator slack included; small lattices are noisy), \
         at the largest lattice where the stage was built. With a \
         full-size lattice the per-particle counts do not depend on n (small lattices can fold \
         periodic offsets together).\n"
    );
    let largest: Vec<&Facts> = ["2d_q0", "2d_q1", "3d_q0", "3d_q1"]
        .iter()
        .filter_map(|p| {
            facts
                .iter()
                .filter(|f| f.lat.pattern() == *p)
                .max_by_key(|f| f.lat.n)
        })
        .collect();
    if !largest.is_empty() {
        let mut head = "| bytes per particle |".to_string();
        let mut rule = "|---|".to_string();
        for f in &largest {
            let _ = write!(head, " {} (n = {}) |", f.lat.pattern(), f.lat.n);
            rule.push_str("---|");
        }
        let _ = writeln!(w, "{head}\n{rule}");
        let f64s = size_of::<f64>() as f64;
        let c64 = size_of::<Complex64>() as f64;
        type RowFn<'a> = Box<dyn Fn(&Facts) -> String + 'a>;
        // A probe value per particle at the largest lattice of `f`'s pattern that has it.
        let measured = |f: &Facts, sel: fn(&Probe) -> Option<f64>| -> String {
            facts
                .iter()
                .filter(|g| g.lat.pattern() == f.lat.pattern())
                .filter_map(|g| Some((g, g.probe.as_ref().and_then(sel)?)))
                .max_by_key(|(g, _)| g.lat.n)
                .map(|(g, b)| {
                    let at = if g.lat.n == f.lat.n {
                        String::new()
                    } else {
                        format!(" (n = {})", g.lat.n)
                    };
                    format!("{:.0}{at}", b / g.lat.particles() as f64)
                })
                .unwrap_or_else(|| "-".into())
        };
        let num = |v: f64| format!("{v:.0}");
        let rows_mem: Vec<(&str, RowFn)> = vec![
            (
                "neighbours per particle / stencil slots (within h)",
                Box::new(|f: &Facts| format!("{} / {} ({})", f.per, f.slots, f.full_slots)),
            ),
            ("state y (2 f64)", Box::new(move |_| num(2.0 * f64s))),
            ("RHS output dy (2 f64)", Box::new(move |_| num(2.0 * f64s))),
            (
                "graph neighbour indices (u32 x per)",
                Box::new(move |f: &Facts| num(4.0 * f.per as f64)),
            ),
            (
                "Point scratch",
                Box::new(move |_| num(size_of::<Point>() as f64)),
            ),
            (
                "**RHS total** (y, dy, graph, Point)",
                Box::new(move |f: &Facts| {
                    num(4.0 * f64s + 4.0 * f.per as f64 + size_of::<Point>() as f64)
                }),
            ),
            (
                "averaging scratch (Point + PointDerivs + chunk partials)",
                Box::new(move |f: &Facts| {
                    num((size_of::<Point>() + size_of::<PointDerivs>()) as f64
                        + 32.0 * f.slots as f64 / CHUNK as f64)
                }),
            ),
            (
                "Circulant (3 complex fields + 2 2x2 complex symbols)",
                Box::new(move |_| num(3.0 * c64 + 2.0 * 4.0 * c64)),
            ),
            (
                "GMRES(20) vectors (21 basis + 6 work, 2 f64 each)",
                Box::new(move |_| num(Gmres::bytes_per_particle(KRYLOV))),
            ),
            (
                "**matrix-free total** (RHS total + ewt + averaging + Circulant + GMRES)",
                Box::new(move |f: &Facts| {
                    num(
                        (2.0 * size_of::<Point>() as f64 + size_of::<PointDerivs>() as f64)
                            + 11.0 * c64
                            + Gmres::bytes_per_particle(KRYLOV)
                            + 6.0 * f64s
                            + 4.0 * f.per as f64,
                    )
                }),
            ),
            (
                "Jacobian blocks (32 B x slots)",
                Box::new(|f: &Facts| num(32.0 * f.slots as f64)),
            ),
            (
                "Pattern position + cols ((16 + 4) B x slots)",
                Box::new(|f: &Facts| num(20.0 * f.slots as f64)),
            ),
            (
                "entries per particle (nnz / N)",
                Box::new(|f: &Facts| {
                    format!(
                        "{:.0}{}",
                        f.nnz_per_particle(),
                        if f.nnz.is_some() {
                            ""
                        } else {
                            " (from the stencil)"
                        }
                    )
                }),
            ),
            (
                "CSC row_idx + values + source ((8 + 8 + 4) B x entries)",
                Box::new(|f: &Facts| num(20.0 * f.nnz_per_particle())),
            ),
            (
                "**assembled total** (estimate used for the budget)",
                Box::new(|f: &Facts| num(f.jac_bytes / f.lat.particles() as f64)),
            ),
            (
                "measured: scene + model + y + f(y) + RHS scratch",
                Box::new(|f: &Facts| measured(f, |p| Some(p.model))),
            ),
            (
                "measured: matrix-free set-up and one GMRES solve",
                Box::new(|f: &Facts| measured(f, |p| Some(p.matrix_free))),
            ),
            (
                "measured: assembled Jacobian (pattern, scratch, values)",
                Box::new(|f: &Facts| measured(f, |p| p.assembled)),
            ),
            (
                "measured: peak while assembling (Pattern::new's transient lists)",
                Box::new(|f: &Facts| measured(f, |p| p.assembled_peak)),
            ),
            (
                "measured: faer LU (Newton values + symbolic + numeric factor)",
                Box::new(|f: &Facts| measured(f, |p| p.lu)),
            ),
            (
                "measured: faer LU peak",
                Box::new(|f: &Facts| measured(f, |p| p.lu_peak)),
            ),
        ];
        for (name, f) in &rows_mem {
            let mut line = format!("| {name} |");
            for fa in &largest {
                let _ = write!(line, " {} |", f(fa));
            }
            let _ = writeln!(w, "{line}");
        }
        let _ = writeln!(w);
    }

    // Bandwidth.
    let _ = writeln!(w, "## RHS memory bandwidth\n");
    match (machine.sum_bw, machine.copy_bw) {
        (Some(sum), copy) => {
            let _ = writeln!(
                w,
                "Measured (criterion, best sample, {} threads, 512 MiB f64 arrays): read (sum) \
                 {:.1} GB/s; copy {} (read + write counted, write-allocate not).\n",
                machine.threads,
                sum / 1e9,
                copy.map(|c| format!("{:.1} GB/s", c / 1e9))
                    .unwrap_or_else(|| "-".into())
            );
            let bw = sum.max(copy.unwrap_or(0.0));
            let _ = writeln!(
                w,
                "Bytes the RHS must move per call (computed; neighbour `Point` and neighbour `y` \
                 reads assumed to hit cache): q = 0: read y 16 + write and read `Point` 64 + 64 + \
                 neighbour indices 4 per + write dy 16; q > 0 adds the `mu_hat` pass: read y 16 + \
                 neighbour indices 4 per + read-modify-write of the `Point` line 128. The ratio is \
                 against the larger of the two bandwidths ({:.1} GB/s).\n",
                bw / 1e9
            );
            let _ = writeln!(
                w,
                "| pattern | N | bytes/particle | RHS time | achieved GB/s | ratio to bandwidth |\n|---|---|---|---|---|---|"
            );
            for q in [false, true] {
                let Some(r) = rows
                    .iter()
                    .filter(|r| r.p.kernel == "rhs" && r.p.lat.dim == 2 && r.p.lat.q == q)
                    .max_by_key(|r| r.p.lat.n)
                else {
                    continue;
                };
                let per = r.p.pairs as f64 / r.p.lat.particles() as f64;
                let mut bytes = 16.0 + 128.0 + 4.0 * per + 16.0;
                if q {
                    bytes += 16.0 + 4.0 * per + 128.0;
                }
                let achieved = bytes * r.p.lat.particles() as f64 / (r.e.mean_ns * 1e-9);
                let _ = writeln!(
                    w,
                    "| {}{} | {} | {bytes:.0} | {} | {:.2} | {:.3} |",
                    r.p.lat.pattern(),
                    if r.p.lat.n == 512 {
                        ""
                    } else {
                        " (512^2 not run)"
                    },
                    r.p.lat.particles(),
                    fmt_time(r.e.mean_ns),
                    achieved / 1e9,
                    achieved / bw
                );
            }
            let _ = writeln!(w);
        }
        _ => {
            let _ = writeln!(w, "Bandwidth not measured in this run.\n");
        }
    }

    // Skipped.
    let _ = writeln!(w, "## Skipped\n");
    let _ = writeln!(
        w,
        "- faer LU is measured only for 2D q = 0 up to 128^2, 2D q = 1 up to 64^2 and 3D q = 0 \
         at 16^3: its fill (and time) grows much faster than N (the fits above), so larger \
         sizes would take minutes per factorisation (and gigabytes); 3D q = 1 not at all: \
         its 2h stencil couples ~{} particles to each one, 6 times the 81 of 3D q = 0, whose \
         16^3 factor is already of the order of a dense 8192^2 matrix (0.5 GB; see its \
         measured memory above).",
        facts
            .iter()
            .find(|f| f.lat.pattern() == "3d_q1")
            .map(|f| f.slots.to_string())
            .unwrap_or_else(|| "500".into())
    );
    for (what, why) in skips {
        let _ = writeln!(w, "- `{what}`: {why}");
    }
    if set.quick {
        let _ = writeln!(
            w,
            "- quick mode: only 2D n = 32, 64 and 3D n = 16 were run."
        );
    }
    if set.filter.is_some() {
        let _ = writeln!(
            w,
            "- a criterion filter was given: only the matching benchmarks ran."
        );
    }
    md
}

fn write_csv(path: &Path, rows: &[Row]) -> std::io::Result<()> {
    let mut s = String::from(
        "kernel,pattern,dim,n,particles,pairs,mean_ns,ci_low_ns,ci_high_ns,ns_per_particle,pairs_per_s,particles_per_s,gmres_iterations,gmres_rhs_evals,gmres_rel_residual\n",
    );
    for r in rows {
        let np = r.p.lat.particles() as f64;
        let (gi, ge, gr) = match r.gmres {
            Some(g) if r.p.kernel == "gmres_fft" => (
                g.iterations.to_string(),
                g.rhs_evals.to_string(),
                format!("{:.3e}", g.rel_residual),
            ),
            _ => (String::new(), String::new(), String::new()),
        };
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{:.1},{:.1},{:.1},{:.3},{},{:.4e},{gi},{ge},{gr}",
            r.p.kernel,
            r.p.lat.pattern(),
            r.p.lat.dim,
            r.p.lat.n,
            r.p.lat.particles(),
            r.p.pairs,
            r.e.mean_ns,
            r.e.lo_ns,
            r.e.hi_ns,
            r.e.mean_ns / np,
            if pair_kernel(r.p.kernel) {
                format!("{:.4e}", r.p.pairs as f64 / (r.e.mean_ns * 1e-9))
            } else {
                String::new()
            },
            np / (r.e.mean_ns * 1e-9)
        );
    }
    std::fs::write(path, s)
}

/// Legend names of the kernels.
fn legend_name(kernel: &str) -> String {
    match kernel {
        "rhs" => "RHS",
        "jac_assemble" => "Jacobian assembly",
        "jv_assembled" => "J v, assembled",
        "avg_blocks" => "averaged blocks",
        "fft_setup" => "FFT set-up",
        "fft_solve" => "FFT solve (P^-1 r)",
        "gmres_fft" => "GMRES solve, FFT-preconditioned",
        "lu_factor" => "faer LU factor",
        "lu_solve" => "faer LU solve",
        other => other,
    }
    .to_string()
}

/// Matplotlib's tab10 colours, one per kernel.
const TAB10: [plotters::style::RGBColor; 10] = {
    use plotters::style::RGBColor as C;
    [
        C(0x1f, 0x77, 0xb4),
        C(0xff, 0x7f, 0x0e),
        C(0x2c, 0xa0, 0x2c),
        C(0xd6, 0x27, 0x28),
        C(0x94, 0x67, 0xbd),
        C(0x8c, 0x56, 0x4b),
        C(0xe3, 0x77, 0xc2),
        C(0x7f, 0x7f, 0x7f),
        C(0xbc, 0xbd, 0x22),
        C(0x17, 0xbe, 0xcf),
    ]
};

fn plot(path: &Path, rows: &[Row], quick: bool) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    let s = series(rows);
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (1500, 720)).into_drawing_area();
        root.fill(&WHITE)?;
        let title = if quick {
            "demix kernels: time per call (QUICK smoke run)"
        } else {
            "demix kernels: time per call"
        };
        let root = root.titled(title, ("sans-serif", 24))?;
        let panels = root.split_evenly((1, 2));
        for (panel, dim) in panels.iter().zip([2usize, 3]) {
            let mine: Vec<_> = s
                .iter()
                .filter(|(k, _)| k.1.starts_with(&format!("{dim}d")))
                .collect();
            if mine.is_empty() {
                continue;
            }
            let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
            for (_, pts) in &mine {
                for &(n, t) in pts.iter() {
                    x0 = x0.min(n);
                    x1 = x1.max(n);
                    y0 = y0.min(t * 1e-9);
                    y1 = y1.max(t * 1e-9);
                }
            }
            if x1 / x0 < 8.0 {
                let gm = (x0 * x1).sqrt();
                (x0, x1) = (gm / 2.9, gm * 2.9);
            }
            let mut chart = ChartBuilder::on(panel)
                .caption(
                    format!("{dim}D (solid, filled: q = 0; dashed, open: q > 0)"),
                    ("sans-serif", 18),
                )
                .margin(15)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d(
                    (x0 / 1.5..x1 * 1.5).log_scale(),
                    (y0 / 2.0..y1 * 2.0).log_scale(),
                )?;
            chart
                .configure_mesh()
                .x_desc("particles N")
                .y_desc("seconds per call")
                .x_label_formatter(&|v| format!("{v:.0e}"))
                .y_label_formatter(&|v| format!("{v:.0e}"))
                .draw()?;
            let mut labelled = BTreeSet::new();
            let mut ordered = mine.clone();
            ordered.sort_by_key(|(k, _)| (kernel_rank(&k.0), k.1.clone()));
            for ((kernel, pattern), pts) in ordered {
                let color = TAB10[kernel_rank(kernel) % TAB10.len()].to_rgba();
                let line: Vec<(f64, f64)> = pts.iter().map(|&(n, t)| (n, t * 1e-9)).collect();
                let q1 = pattern.ends_with("q1");
                let style = color.stroke_width(2);
                let anno = if q1 {
                    chart.draw_series(DashedLineSeries::new(line.clone(), 8, 5, style))?
                } else {
                    chart.draw_series(LineSeries::new(line.clone(), style))?
                };
                if labelled.insert(kernel.clone()) {
                    anno.label(legend_name(kernel)).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
                }
                if q1 {
                    chart.draw_series(
                        line.iter()
                            .map(|&p| Circle::new(p, 4, color.stroke_width(2))),
                    )?;
                } else {
                    chart.draw_series(line.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
                }
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                // At 12-13 px plotters' TrueType rendering loses the top of 'J' and 'j'.
                .label_font(("sans-serif", 14))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(())
}

fn main() {
    if let Ok(spec) = std::env::var(PROBE_ENV) {
        probe_child(&spec);
        return;
    }
    let start = SystemTime::now();
    let set = Settings::from_env();
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(set.warm_up)
        .measurement_time(set.measure)
        .without_plots()
        .configure_from_args();
    eprintln!(
        "kernels: {} mode, {} rayon threads",
        if set.quick { "quick" } else { "full" },
        rayon::current_num_threads()
    );
    let bandwidth = bench_bandwidth(&mut c, &set);
    let mut plan = Vec::new();
    let mut facts = Vec::new();
    let mut skips = Vec::new();
    for lat in lattices(set.quick) {
        run_lattice(&mut c, &set, lat, &mut plan, &mut facts, &mut skips);
    }
    c.final_summary();
    if !set.bench_mode {
        return;
    }

    let dir = criterion_dir();
    let mut rows = Vec::new();
    let mut missing = Vec::new();
    for p in plan {
        match estimate(&dir, &p.id(), start) {
            Some(e) => {
                let gmres = facts.iter().find(|f| f.lat == p.lat).and_then(|f| f.gmres);
                rows.push(Row { p, e, gmres });
            }
            None => missing.push(p.id()),
        }
    }
    if !missing.is_empty() {
        eprintln!(
            "kernels: no fresh estimates under {} for: {}",
            dir.display(),
            missing.join(", ")
        );
    }
    if rows.is_empty() {
        eprintln!("kernels: nothing measured in this run; docs/scaling left unchanged");
        return;
    }
    let bw = |id: &str, bytes: f64| {
        if !bandwidth {
            return None;
        }
        best_sample(&dir, &format!("bandwidth/{id}/{STREAM_BYTES}"), start)
            .map(|ns| bytes / (ns * 1e-9))
    };
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let machine = Machine {
        threads: rayon::current_num_threads(),
        cpu: format!(
            "{cpu}, {} logical CPUs",
            std::thread::available_parallelism().map_or(0, |n| n.get())
        ),
        sum_bw: bw("sum", STREAM_BYTES as f64),
        copy_bw: bw("copy", 2.0 * STREAM_BYTES as f64),
    };
    let md = report(&set, &rows, &facts, &skips, &machine);
    // Only a full, unfiltered run replaces the committed report; quick or filtered runs
    // write theirs under target/ (never a partial report over the full one).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = if set.quick || set.filter.is_some() {
        criterion_dir().join("demix-scaling")
    } else {
        root.join("docs/scaling")
    };
    std::fs::create_dir_all(&out).expect("report directory");
    write_csv(&out.join("scaling.csv"), &rows).expect("scaling.csv");
    if let Err(e) = plot(&out.join("scaling.png"), &rows, set.quick) {
        eprintln!("kernels: drawing scaling.png failed: {e}");
    }
    std::fs::write(out.join("scaling.md"), &md).expect("scaling.md");
    println!("{md}");
    eprintln!("kernels: wrote {}/scaling.{{csv,png,md}}", out.display());
}
