//! The kernel bench's cases: the lattices, their scenes, the kernel names and the memory
//! estimates of `cargo bench --bench kernels`. The maintainers' scaling report
//! (`demix-maint scaling-report`) reads the bench's timings through the same definitions,
//! so it knows what the bench measured and what it skipped.

use crate::error::SceneError;
use crate::newton::jacobian::{PointDerivs, Stencil};
use crate::physics::model::{Model, Point};
use crate::scene::{self, LinearSpec, ValidScene};
use std::mem::size_of;

/// A typical BDF `gamma` of these runs, for the Newton matrices `I - gamma J`.
pub const GAMMA: f64 = 100.0;
/// The STREAM-like arrays of the bandwidth benchmarks: 512 MiB of f64.
pub const STREAM_BYTES: usize = 512 << 20;
/// The untimed CVODE steps from the initial state before steps are timed.
pub const WARM_STEPS: usize = 30;
/// The CVODE steps timed from one start, after the warm steps; then the run restarts.
pub const WINDOW_STEPS: usize = 60;
/// The scene every lattice starts from (its density, fluid and initial state).
pub const BASE_SCENE: &str = "quickstart";

/// The benchmarked kernels in report order, with what one call is.
pub const KERNELS: [(&str, &str); 10] = [
    ("rhs", "`Model::rhs`: thermo pass (with `mu_hat` when q > 0) and the pair loop"),
    ("jac_assemble", "`Model::jacobian`: analytic blocks and their CSC values"),
    ("jv_assembled", "`Pattern::mul_blocks`: J v from the assembled blocks"),
    ("avg_blocks", "`FftPreconditioner::average`: lattice-averaged blocks (preconditioner set-up, part 1)"),
    ("fft_setup", "`FftPreconditioner::transform` + `set_gamma` (preconditioner set-up, part 2)"),
    ("fft_solve", "`FftPreconditioner::solve`: one application of P^-1 (two multidimensional FFTs)"),
    ("cvode_gmres_fft", "one step of a running CVODE with `solver.linear = gmres_fft` (SUNDIALS SPGMR, DQ J v, FFT preconditioner), as `demix run` sets it up"),
    ("cvode_faer", "one step of a running CVODE with `solver.linear = faer` (analytic Jacobian, faer sparse LU), as `demix run` sets it up"),
    ("lu_factor", "`SparseLu::factor` of I - gamma J (numeric; symbolic done once in `new`)"),
    ("lu_solve", "`SparseLu::solve_in_place` with that factor"),
];

/// Kernels whose throughput is counted in pair interactions (the others in particles).
pub fn pair_kernel(kernel: &str) -> bool {
    matches!(
        kernel,
        "rhs" | "jac_assemble" | "jv_assembled" | "avg_blocks"
    )
}

/// One benchmarked lattice: dimension, surface tension on or off, particles per side.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Lat {
    /// 2 or 3.
    pub dim: usize,
    /// Surface tension on (q = 1 in 2D, 0.5 in 3D): the `2h` stencil.
    pub q: bool,
    /// Particles per side.
    pub n: usize,
}

impl Lat {
    /// The pattern name in benchmark ids, e.g. `2d_q1`.
    pub fn pattern(&self) -> String {
        format!("{}d_q{}", self.dim, self.q as u8)
    }

    /// Particles of the lattice.
    pub fn particles(&self) -> usize {
        self.n.pow(self.dim as u32)
    }

    /// The benchmark id `kernel/pattern/particles`, criterion's directory of its results.
    pub fn id(&self, kernel: &str) -> String {
        format!("{kernel}/{}/{}", self.pattern(), self.particles())
    }

    /// Whether faer's LU kernels are measured here (its fill grows too fast beyond).
    pub fn lu_measured(&self) -> bool {
        match (self.dim, self.q) {
            (2, false) => self.n <= 128,
            (2, true) => self.n <= 64,
            (3, false) => self.n <= 16,
            _ => false,
        }
    }

    /// Whether CVODE steps with faer are measured here (a factorisation every few steps
    /// costs seconds at the LU kernels' largest sizes).
    pub fn cvode_faer_measured(&self) -> bool {
        self.dim == 2 && self.n <= 64
    }

    /// The surface tension `q` of the scene.
    pub fn surface_tension(&self) -> f64 {
        match (self.q, self.dim) {
            (false, _) => 0.0,
            (true, 2) => 1.0,
            (true, _) => 0.5,
        }
    }

    /// The `--set` overrides that turn the base scene into this lattice with `linear`:
    /// the box keeps the base scene's density (5.625 per particle spacing), the run is
    /// one output at `t_end`, no snapshots.
    pub fn overrides(&self, linear: LinearSpec, t_end: f64) -> Vec<String> {
        vec![
            format!("name=kernels-{}-{}", self.pattern(), self.n),
            format!("lattice.dim={}", self.dim),
            format!("lattice.particles_per_side={}", self.n),
            format!("lattice.box={}", 5.625 * self.n as f64),
            format!("surface_tension={}", self.surface_tension()),
            format!("run.t_end={t_end}"),
            "run.outputs=1".into(),
            "run.snapshots=0".into(),
            format!("solver.linear={}", linear.name()),
        ]
    }

    /// The validated scene of this lattice with `linear`, run to `t_end`.
    pub fn scene(&self, linear: LinearSpec, t_end: f64) -> Result<ValidScene, SceneError> {
        let text = scene::load_text(BASE_SCENE)?;
        scene::parse(&text, &self.overrides(linear, t_end))?.validate()
    }
}

/// The benchmarked lattices: 2D n = 32..512 and 3D n = 16..64, each without and with
/// surface tension; `quick`: 2D n = 32, 64 and 3D n = 16.
pub fn lattices(quick: bool) -> Vec<Lat> {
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

/// The memory cap, bytes, of an assembled-Jacobian case: `DEMIX_BENCH_MEM_GB` (default 1.5).
pub fn mem_budget() -> f64 {
    std::env::var("DEMIX_BENCH_MEM_GB")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(1.5)
        * 1e9
}

/// The stencil's size of one model: `(slots, slots within h)`.
pub fn stencil_slots(model: &Model) -> (usize, usize) {
    let st = Stencil::new(model);
    (st.slots(), st.full_slots())
}

/// Estimated bytes of the assembled case, `(steady, peak)`: `JacScratch::new` (points,
/// derivatives, 2x2 blocks per slot), the pattern (position `[u32; 4]` and column `u32`
/// per slot; `row_idx` usize, `source` u32 and the values f64 per entry), and, at the
/// peak, `Pattern::new`'s transient per-column row lists (up to 2x by Vec growth).
pub fn assembled_bytes(particles: usize, slots: usize, full: usize) -> (f64, f64) {
    let n = particles as f64;
    let nnz = n * (2 * slots + 2 * full) as f64;
    let per_slot = (size_of::<[f64; 4]>() + size_of::<[u32; 4]>() + size_of::<u32>()) as f64;
    let per_entry = (size_of::<usize>() + size_of::<u32>() + size_of::<f64>()) as f64;
    let steady = n * slots as f64 * per_slot
        + nnz * per_entry
        + n * (size_of::<Point>() + size_of::<PointDerivs>() + 2 * size_of::<usize>()) as f64;
    (steady, steady + 2.0 * nnz * size_of::<usize>() as f64)
}

/// The machine's one-minute load average (`/proc/loadavg`), for reports measured on a
/// shared machine to state what else was running.
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}
