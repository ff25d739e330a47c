//! The memory a run will need, estimated from the scene alone before anything is
//! allocated, and the refusal of a scene that cannot fit in this machine.
//!
//! The estimate is an upper bound of the run's peak resident memory: a scene it admits
//! fits, so a run is refused up front rather than left to abort in the allocator. It adds
//! up, per particle, every array a run holds at once for its solver choice, whether or not
//! the run touches all of it ([`parts`] names each class and the code that allocates it):
//! the model (state, right-hand side, per-particle scratch, neighbour graph), the copies of
//! the state (checkpoint, output), the observables' transforms and a snapshot's fields and
//! encoding, the integrator's vectors (RK4 stages; CVODE or IDA history; every Krylov
//! vector SPGMR allocates and CVLS's work vectors; the stochastic schemes' increments and
//! noise scratch; the pair scheme's partition, a colour's moved values and a block copy
//! per worker, without a `dy/dt`; the implicit problem's own copy of the model), and the
//! Newton systems' storage (the Jacobian, the Newton matrix and faer's LU with its fill,
//! the dense matrix and CVLS's saved copy, or the FFT preconditioner's inverse symbols and
//! transforms); and once per process the binary, its libraries and the thread pool's
//! stacks ([`MemoryEstimate::fixed_bytes`]). The LU's fill is the one class not known
//! before its symbolic analysis: it is a law measured on the lattices, with its margin
//! ([`parts::lu_fill`]). `tests/it/memory.rs` holds the total to between 1.0 and 1.3
//! times the measured peak (`VmHWM`) of child runs of every solver, the samplers and a
//! distributed run.
//!
//! A distributed run's rank holds its slab only ([`MemoryEstimate::distributed`]): the
//! neighbour graph and the integrator's vectors of its own particles, the extended state
//! and points of its particles and ghost layers, the halo's and the FFT transposes'
//! buffers; rank 0 holds besides the whole state and a snapshot's fields at outputs. A
//! machine's share is its ranks' slabs (and rank 0's whole state when every rank runs on
//! it).

mod parts;
#[cfg(test)]
mod tests;

use crate::error::{Error, Refusal};
use crate::parallel::blocks::Blocks;
use crate::physics::lattice::{BlockGeometry, OffsetWeights};
use crate::scene::{LinearSpec, Method, ValidScene};
use parts::*;

/// What a scene needs, by part.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryEstimate {
    /// Particles.
    pub particles: u64,
    /// Neighbours per particle within `h`.
    pub neighbours: u64,
    /// The model: state, right-hand side, per-particle scratch, neighbour graph (of one
    /// rank's slab and ghost layers, for a distributed run), and the state's copies.
    pub model_bytes: u64,
    /// The integrator's vectors (RK4 stages; CVODE or IDA history and work vectors and the
    /// implicit problem's copy of the model; every Krylov vector and CVLS's; the stochastic
    /// schemes' and the samplers' buffers; the stability estimate's power iteration from a
    /// non-uniform start; a rank's halo and transpose buffers).
    pub integrator_bytes: u64,
    /// The Newton systems: the assembled Jacobian, the Newton matrix and its LU with its
    /// fill, the FFT preconditioner's inverse symbols, set-up and transforms, or a dense
    /// matrix and its saved copy.
    pub newton_bytes: u64,
    /// The driver's outputs: its evaluation scratch, the observables' transforms, a
    /// snapshot's fields and their encoding (a serial run); zero for a distributed run's
    /// ranks, whose rank 0 holds [`MemoryEstimate::root_bytes`].
    #[serde(default)]
    pub output_bytes: u64,
    /// What the process holds whatever the scene: the binary and its libraries (SUNDIALS,
    /// MPI for a rank), the allocator's arenas and the thread pool's stacks.
    #[serde(default)]
    pub fixed_bytes: u64,
    /// The sum: an upper bound of the run's peak resident memory (of each rank's, for a
    /// distributed run, rank 0's extra aside).
    pub total_bytes: u64,
    /// Ranks of the run the estimate is for (1 serially).
    #[serde(default = "one")]
    pub ranks: usize,
    /// What rank 0 of a distributed run holds besides its slab: the whole state and a
    /// snapshot's fields at outputs (0 serially).
    #[serde(default)]
    pub root_bytes: u64,
}

fn one() -> usize {
    1
}

/// The process's fixed part: `base` and the thread pool's threads beyond two.
fn fixed(base: u64) -> u64 {
    base + PER_THREAD * (rayon::current_num_threads() as u64).saturating_sub(2)
}

/// Per-particle bytes of the stencil's scratch, in `dim` dimensions with `neighbours`.
fn grid(dim: usize, neighbours: u64) -> u64 {
    match dim {
        3 => GRID_3D,
        _ => GRID_2D + KEPT_2D * neighbours,
    }
}

impl MemoryEstimate {
    /// The estimate for `scene` with its solver settings, on one process.
    pub fn of(scene: &ValidScene) -> Self {
        let s = scene.scene();
        let particles = (s.lattice.particles_per_side as u64).pow(s.lattice.dim as u32);
        let pp = PerParticle::of(scene);
        let grid = grid(s.lattice.dim, pp.neighbours);
        // y, dy (none for the pair scheme), one stencil cell each (the right-hand side's
        // scratch; the points of a Jacobian or an observation are counted with them), a
        // u32 per neighbour; the state's copies.
        let model = (1 + u64::from(pp.rates)) * PAIR + grid + pp.graph + STATE_COPIES;
        // The implicit problem's copy of the model: its graph and scratch.
        let copy = if pp.implicit { pp.graph + grid } else { 0 };
        let integrator = pp.power + pp.integrator + copy;
        let newton = pp.newton + if pp.averaging { POINT + DERIVS } else { 0 };
        // The driver's scratch, the observables' transforms, a snapshot's fields and
        // their encoding.
        let output = POINT + OBSERVABLES + 16 * pp.channels;
        let dense = s.solver.linear == LinearSpec::Dense && s.solver.method == Method::Cvode;
        let fixed = fixed(FIXED_SERIAL) + if dense { DENSE_FIXED } else { 0 };
        Self::one_process(
            (particles, pp.neighbours),
            [model, integrator, newton, output],
            fixed,
        )
    }

    /// One process's estimate from its bytes a particle by part (`[model, integrator,
    /// newton, output]`) and its fixed bytes.
    fn one_process(
        (particles, neighbours): (u64, u64),
        [model, integrator, newton, output]: [u64; 4],
        fixed: u64,
    ) -> Self {
        let per = model + integrator + newton + output;
        MemoryEstimate {
            particles,
            neighbours,
            model_bytes: model * particles,
            integrator_bytes: integrator * particles,
            newton_bytes: newton * particles,
            output_bytes: output * particles,
            fixed_bytes: fixed,
            total_bytes: per.saturating_mul(particles).saturating_add(fixed),
            ranks: 1,
            root_bytes: 0,
        }
    }

    /// The estimate of `demix sample` on `scene` (`semigrand`: `--ensemble semigrand`),
    /// whatever the scene's solver: the model's graph, the state and the checkpoint's copy;
    /// the isolated sampler's proposals (the model's scratch it evaluates the entropy
    /// with, the pair list and the proposals, the block analysis and the equilibrium's sums
    /// of S(k), modes and histograms) and a snapshot's fields and encoding, or the
    /// semigrand sampler's fields (`x` and `phi(x)` as bits, `T`) and its clusters' stamps
    /// and colours; the observables' transforms.
    pub fn sampler(scene: &ValidScene, semigrand: bool) -> Self {
        let s = scene.scene();
        let particles = (s.lattice.particles_per_side as u64).pow(s.lattice.dim as u32);
        let pp = PerParticle::of(scene);
        let grid = grid(s.lattice.dim, pp.neighbours);
        let (model, integrator, snapshot) = if semigrand {
            // The sampler holds no dy/dt and no driver's copy; its snapshots are x and T.
            (pp.graph + 2 * PAIR, 3 * 8 + 4 + 4, 0)
        } else {
            // The model's scratch, the pair list and proposals (u32 and two f64), the
            // blocks' index (u32) and the equilibrium's S(k) sums (mean and square) and
            // modes (16).
            (
                2 * PAIR + pp.graph + STATE_COPIES,
                grid + 4 + 16 + 4 + 16 + 16,
                16 * pp.channels,
            )
        };
        let output = OBSERVABLES + snapshot;
        Self::one_process(
            (particles, pp.neighbours),
            [model, integrator, 0, output],
            fixed(FIXED_SERIAL),
        )
    }

    /// The estimate of one rank of `scene` distributed over `ranks` ranks (RK4 or CVODE
    /// with `gmres_fft`; the rank with the largest block, slab or pencil): its block's
    /// model (graph, state and `dy/dt` of its own particles; the extended state and points
    /// of its particles and ghosts; the halo's send and receive buffers), the integrator's
    /// vectors and the preconditioner of its own particles (the set-up's points and
    /// derivatives on the ghosts too; the FFT transposes' send and receive buffers), and in
    /// [`MemoryEstimate::root_bytes`] what rank 0 holds besides: the whole state, its
    /// copies and a snapshot's fields.
    pub fn distributed(scene: &ValidScene, ranks: usize) -> Self {
        let s = scene.scene();
        let (dim, n) = (s.lattice.dim, s.lattice.particles_per_side as u64);
        let particles = n.pow(dim as u32);
        let ranks = ranks.max(1);
        let p = scene.physics();
        let halo = OffsetWeights::new(&p.lattice, &p.kernel).halo(dim);
        // The cut the run would take (slabs while they fit, else pencils); past any cut
        // (the run is refused for it), slabs as if they fitted.
        let nn = n as usize;
        let blocks = Blocks::choose(nn, dim, ranks, halo).unwrap_or(Blocks::slabs(nn, dim, ranks));
        // Rank 0's block is the largest: the first parts take the extra indices.
        let g = BlockGeometry::of(&blocks, 0, halo);
        let (owned, extended) = (g.owned_len() as u64, g.extended_len() as u64);
        let pp = PerParticle::of(scene);
        // The halo's buffers: a pair a ghost, sent and received.
        let model =
            (2 * PAIR + pp.graph + OBSERVABLES) * owned + (PAIR + POINT + 2 * PAIR) * extended;
        // The slab problem's state and dy/dt (CVODE's), the power iteration's vectors; the
        // transposes' buffers (two complex fields, sent and received).
        let own = if pp.implicit { 2 * PAIR } else { 0 };
        let transposes = if pp.averaging { 4 * PAIR } else { 0 };
        let integrator = (pp.power + pp.integrator + own + transposes) * owned;
        let newton = pp.newton * owned + if pp.averaging { DERIVS * extended } else { 0 };
        let fixed = fixed(FIXED_RANK);
        MemoryEstimate {
            particles,
            neighbours: pp.neighbours,
            model_bytes: model,
            integrator_bytes: integrator,
            newton_bytes: newton,
            output_bytes: 0,
            fixed_bytes: fixed,
            total_bytes: model + integrator + newton + fixed,
            ranks,
            root_bytes: (STATE_COPIES + 8 * pp.channels) * particles,
        }
    }
    /// The estimate of one rank of the pair scheme on `ranks` ranks: its slab model for
    /// the outputs (as [`MemoryEstimate::distributed`]'s), the whole state and the serial
    /// model's graph (no driver's copies or outputs: rank 0 writes from the slabs and
    /// holds its whole state in `root_bytes`), the serial right-hand side that times the
    /// moves (its `dy/dt` and scratch), the power iteration's vectors from a non-uniform
    /// start, and the scheme's partition, a colour's moved values and every rank's
    /// gathered (a flat buffer and its split) and its workers' block copies.
    fn distributed_pairs(scene: &ValidScene, ranks: usize) -> Self {
        let slab = Self::distributed(scene, ranks);
        let pp = PerParticle::of(scene);
        let grid = grid(scene.scene().lattice.dim, pp.neighbours);
        let whole = (2 * PAIR + grid + pp.graph) * slab.particles;
        let scheme = PairScheme::of_scene(scene);
        let integrator =
            pp.power * slab.particles + scheme.lists + 3 * scheme.colour + scheme.copies;
        MemoryEstimate {
            model_bytes: slab.model_bytes + whole,
            integrator_bytes: integrator,
            newton_bytes: 0,
            total_bytes: slab.model_bytes + whole + integrator + slab.fixed_bytes,
            ..slab
        }
    }

    /// The estimate of a run of `scene` on `ranks` ranks: [`MemoryEstimate::distributed`]
    /// when `distributed` (the pair scheme's ranks hold more), else [`MemoryEstimate::of`].
    pub fn for_run(scene: &ValidScene, distributed: bool, ranks: usize) -> Self {
        match (distributed, scene.scene().solver.method) {
            (true, Method::MetropolisPairs) => Self::distributed_pairs(scene, ranks),
            (true, _) => Self::distributed(scene, ranks),
            _ => Self::of(scene),
        }
    }

    /// What `ranks_here` ranks of the run need on one machine: each rank's estimate, and
    /// rank 0's whole state when every rank of the run is here.
    pub fn on_machine(&self, ranks_here: usize) -> u64 {
        let here = ranks_here.max(1);
        let root = if here >= self.ranks {
            self.root_bytes
        } else {
            0
        };
        self.total_bytes
            .saturating_mul(here as u64)
            .saturating_add(root)
    }

    /// Refuses the scene when this upper bound exceeds the memory the machine has
    /// available (`MemAvailable` of `/proc/meminfo`; nothing is refused where it cannot be
    /// read).
    pub fn refuse_if_too_big(&self) -> Result<(), Error> {
        self.refuse_if_too_big_for(1)
    }

    /// As [`MemoryEstimate::refuse_if_too_big`] for `ranks_here` ranks of the run on this
    /// machine ([`MemoryEstimate::on_machine`]).
    pub fn refuse_if_too_big_for(&self, ranks_here: usize) -> Result<(), Error> {
        self.refuse_if_too_big_at_once(ranks_here, 1)
    }

    /// As [`MemoryEstimate::refuse_if_too_big_for`] for `runs` such runs side by side (a
    /// study's children, `--jobs` at a time).
    pub fn refuse_if_too_big_at_once(&self, ranks_here: usize, runs: usize) -> Result<(), Error> {
        let needs = self
            .on_machine(ranks_here)
            .saturating_mul(runs.max(1) as u64);
        match available_bytes() {
            Some(available) if needs > available => Err(Refusal::TooBig {
                needs,
                available,
                particles: self.particles,
                neighbours: self.neighbours,
                ranks_here,
                runs: runs.max(1),
            }
            .into()),
            _ => Ok(()),
        }
    }

    /// Says the estimate on stderr (unless `quiet`), then refuses the run as
    /// [`MemoryEstimate::refuse_if_too_big_for`] does: what every run and sampler does
    /// before it allocates.
    pub fn admit(&self, ranks_here: usize, quiet: bool) -> Result<(), Error> {
        if !quiet {
            let available = available_bytes()
                .map(|a| format!(", {:.1} MB available", a as f64 / 1e6))
                .unwrap_or_default();
            eprintln!(
                "demix: memory estimate {:.1} MB{} (an upper bound of the peak{available})",
                self.on_machine(ranks_here) as f64 / 1e6,
                if ranks_here > 1 {
                    format!(" for {ranks_here} ranks here")
                } else {
                    String::new()
                }
            );
        }
        self.refuse_if_too_big_for(ranks_here)
    }
}

/// The memory the machine has available now, in bytes.
pub fn available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// This process's peak resident set so far (`VmHWM` of `/proc/self/status`), in bytes.
pub fn peak_resident_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}
