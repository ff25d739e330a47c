//! The memory a run will need, estimated from the scene alone before anything is
//! allocated, and the refusal of a scene that cannot fit in this machine.
//!
//! The estimate adds up the large arrays a run holds at once for its solver choice, per
//! particle: the state and right-hand side, the per-particle scratch, the neighbour graph,
//! the driver's scratch and a snapshot's fields, the integrator's vectors (the implicit
//! problem's own copy of the model), and the Newton systems' storage. It leaves out what
//! is small or hard to predict (fill of an LU beyond the matrix itself, allocator slack,
//! Krylov vectors beyond the first few, which are allocated but touched only when GMRES
//! iterates that far, the start state's copies), so it is a lower bound: a scene refused
//! by it cannot run here, whatever else happens.
//!
//! A distributed run's rank holds its slab only ([`MemoryEstimate::distributed`]): the
//! neighbour graph and the integrator's vectors of its own particles, the extended state
//! and points of its particles and ghost layers; rank 0 holds besides the whole state and
//! a snapshot's fields at outputs. A machine's share is its ranks' slabs (and rank 0's
//! whole state when every rank runs on it).

use crate::error::{Error, Refusal};
use crate::parallel::blocks::Blocks;
use crate::physics::lattice::{BlockGeometry, OffsetWeights};
use crate::scene::{LinearSpec, Method, ValidScene};

/// Bytes of one unknown pair `(x_i, U_i)` in one vector.
const PAIR: u64 = 16;

/// Bytes of one particle's [`crate::physics::model::Point`] (one cache line).
const POINT: u64 = 64;

/// Bytes of one particle's share of the lattice stencil's scratch in 3D
/// ([`crate::physics::stencil`]): its mass fraction on the padded grid (the ghost layers
/// left out, a few per cent at the sizes where memory matters), and a share of the bands'
/// rings of `2 r + 1` layers of fields. There are at most `n / (8 r)` bands, so the rings
/// hold at most `8 FIELDS (2 r + 1) / (8 r) (1 + 2 r / n)^2 <= 27` bytes a particle from
/// `16 r` particles a side up, on any number of threads.
const GRID_3D: u64 = 8 + 28;

/// The same in 2D: the mass fraction, and a share of the bands' rings of `r + 1` rows of
/// fields. There are at most `n / (16 r)` bands, so the rings hold at most
/// `64 (r + 1) / (16 r) <= 8` bytes a particle (and the ghost columns' share) from
/// `16 r` particles a side up, on any number of threads.
const GRID_2D: u64 = 20;

/// The 2D stencil's kept pair terms per neighbour: two `f64` per offset ahead (fewer than
/// half the neighbours) for each of a band's `r + 1` rows, at most `n / (16 r)` bands, so
/// at most `(r + 1) / r (1 + 2 r / n) / 2 <= 9 / 8` bytes a neighbour.
const KEPT_2D: u64 = 2;

/// Bytes of one particle's point derivatives (`6 x 2` f64) in a preconditioner set-up.
const DERIVS: u64 = 96;

/// Bytes of the transport derivatives of one point (six `f64`), in the noise's scratch.
const TRANSPORT_DERIVS: u64 = 48;

/// Krylov vectors counted: GMRES touches its basis vector by vector, so only the first
/// few are certainly resident.
const KRYLOV_TOUCHED: u64 = 3;

/// What a scene needs, by part.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryEstimate {
    /// Particles.
    pub particles: u64,
    /// Neighbours per particle within `h`.
    pub neighbours: u64,
    /// The model: state, right-hand side, per-particle scratch, neighbour graph (of one
    /// rank's slab and ghost layers, for a distributed run).
    pub model_bytes: u64,
    /// The integrator's vectors (RK4 stages; CVODE or IDA history and work vectors and the
    /// implicit problem's copy of the model; GMRES's first Krylov vectors; the stability
    /// estimate's power iteration from a non-uniform start).
    pub integrator_bytes: u64,
    /// The Newton systems: the assembled Jacobian and (at least) as much again for its LU,
    /// the FFT preconditioner's set-up and transforms, or a dense matrix.
    pub newton_bytes: u64,
    /// The driver's outputs: its evaluation scratch and a snapshot's fields (a serial run);
    /// zero for a distributed run's ranks, whose rank 0 holds [`MemoryEstimate::root_bytes`].
    #[serde(default)]
    pub output_bytes: u64,
    /// The sum: a lower bound of the run's peak memory (of each rank's, for a distributed
    /// run, rank 0's extra aside).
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

/// Lattice offsets `o != 0` with `|o| < r` (in spacings), counted on a lattice of side `n`
/// in `dim` dimensions, at most `n^dim - 1` (small periodic lattices alias).
fn offsets_within(dim: usize, n: u64, r: f64) -> u64 {
    let reach = r.ceil() as i64;
    let zr = if dim == 3 { reach } else { 0 };
    let mut count = 0u64;
    for a in -reach..=reach {
        for b in -reach..=reach {
            for c in -zr..=zr {
                if (a, b, c) != (0, 0, 0) && (((a * a + b * b + c * c) as f64).sqrt()) < r {
                    count += 1;
                }
            }
        }
    }
    count.min(n.pow(dim as u32).saturating_sub(1))
}

/// Per-particle bytes of a run's parts, from the scene.
struct PerParticle {
    /// Neighbours within `h`.
    neighbours: u64,
    /// The neighbour graph (a `u32` per neighbour).
    graph: u64,
    /// Snapshot channels (`x, U, T, mu`, and `mu_hat` with surface tension).
    channels: u64,
    /// The integrator's vectors on the particle's unknowns.
    integrator: u64,
    /// The power iteration's four vectors (0 from a uniform start: the symbol is used).
    power: u64,
    /// The Newton systems' storage per particle, the set-up's point derivatives aside.
    newton: u64,
    /// Whether the solver is implicit (a problem holding its own copy of the model).
    implicit: bool,
    /// Whether the preconditioner's set-up holds points and their derivatives per
    /// particle (`gmres_fft`).
    averaging: bool,
}

impl PerParticle {
    fn of(scene: &ValidScene) -> Self {
        let s = scene.scene();
        let (dim, n) = (s.lattice.dim, s.lattice.particles_per_side as u64);
        let particles = n.pow(dim as u32);
        let neighbours = offsets_within(dim, n, s.lattice.overlap);
        let sv = &s.solver;
        let cvode = (sv.max_order as u64 + 1 + 8) * PAIR;
        let krylov = (sv.krylov_dim as u64 + 1).min(KRYLOV_TOUCHED) * PAIR;
        let slots = 1 + if s.surface_tension > 0.0 {
            offsets_within(dim, n, 2.0 * s.lattice.overlap)
        } else {
            neighbours
        };
        // A 2x2 block per slot: 4 values (f64) and 4 row indices (u32); the LU at least as
        // large again.
        let assembled = 2 * 4 * slots * 12;
        // The stochastic schemes' noise scratch, and Euler-Maruyama's copy of the points.
        let noise = TRANSPORT_DERIVS;
        let (integrator, newton, averaging) = match sv.method {
            Method::Rk4 => (5 * PAIR, 0, false),
            // f, the increment, the trial state; the system's own scratch points.
            Method::EulerMaruyama => (3 * PAIR + noise + POINT, 0, false),
            // f(y), the increment, r, z, f(z), the residual, the Newton step; GMRES's
            // basis and its difference quotients' two vectors.
            Method::Trapezoidal => match sv.linear {
                LinearSpec::Faer => (7 * PAIR + noise, assembled, false),
                _ => (9 * PAIR + noise + krylov, 2 * PAIR, true),
            },
            Method::Ida => (cvode, assembled, false),
            // A colour's block copies (x, U and three logarithms of each particle a block
            // reads, its neighbourhood twice the reach wide: at most 4 times the block in
            // 2D, 8 in 3D, 2^D colours), the list of what each wrote, and the partition's
            // fixed lists of what each block may write (u32, at most 3 a particle in 2D,
            // 4 in 3D).
            Method::MetropolisPairs => (
                if dim == 3 {
                    5 * 8 + 8 + 16
                } else {
                    5 * 8 + 4 + 12
                },
                0,
                false,
            ),
            Method::Cvode => match sv.linear {
                // The transform's complex buffer and its work copy.
                LinearSpec::GmresFft | LinearSpec::Auto => (cvode + krylov, 2 * PAIR, true),
                LinearSpec::Gmres => (cvode + krylov, assembled, false),
                LinearSpec::Faer => (cvode, assembled, false),
                // The dense Newton matrix: (2N)^2 reals, per particle 4 N f64.
                LinearSpec::Dense => (cvode, 4 * particles * 8, false),
            },
        };
        PerParticle {
            neighbours,
            graph: 4 * neighbours,
            channels: if s.surface_tension > 0.0 { 5 } else { 4 },
            integrator,
            power: if scene.uniform_start().is_some() {
                0
            } else {
                4 * PAIR
            },
            newton,
            implicit: !matches!(
                sv.method,
                Method::Rk4 | Method::EulerMaruyama | Method::MetropolisPairs
            ),
            averaging,
        }
    }
}

impl MemoryEstimate {
    /// The estimate for `scene` with its solver settings, on one process.
    pub fn of(scene: &ValidScene) -> Self {
        let s = scene.scene();
        let particles = (s.lattice.particles_per_side as u64).pow(s.lattice.dim as u32);
        let pp = PerParticle::of(scene);
        let grid = match s.lattice.dim {
            3 => GRID_3D,
            _ => GRID_2D + KEPT_2D * pp.neighbours,
        };
        // y, dy, one stencil cell each (the right-hand side's scratch; the points of a
        // Jacobian or an observation are counted with them), a u32 per neighbour.
        let model = 2 * PAIR + grid + pp.graph;
        // The implicit problem's copy of the model: its graph and scratch.
        let copy = if pp.implicit { pp.graph + grid } else { 0 };
        let integrator = pp.power + pp.integrator + copy;
        let newton = pp.newton + if pp.averaging { POINT + DERIVS } else { 0 };
        // The driver's scratch, and a snapshot's fields.
        let output = POINT + 8 * pp.channels;
        let per = model + integrator + newton + output;
        MemoryEstimate {
            particles,
            neighbours: pp.neighbours,
            model_bytes: model * particles,
            integrator_bytes: integrator * particles,
            newton_bytes: newton * particles,
            output_bytes: output * particles,
            total_bytes: per.saturating_mul(particles),
            ranks: 1,
            root_bytes: 0,
        }
    }

    /// The estimate of one rank of `scene` distributed over `ranks` ranks (RK4 or CVODE
    /// with `gmres_fft`; the rank with the largest block, slab or pencil): its block's
    /// model (graph, state and `dy/dt` of its own particles; the extended state and points
    /// of its particles and ghosts), the integrator's vectors and the preconditioner of its own
    /// particles (the set-up's points and derivatives on the ghosts too), and in
    /// [`MemoryEstimate::root_bytes`] what rank 0 holds besides: the whole state and a
    /// snapshot's fields.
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
        let model = (2 * PAIR + pp.graph) * owned + (PAIR + POINT) * extended;
        // The slab problem's state and dy/dt (CVODE's), the power iteration's vectors.
        let own = if pp.implicit { 2 * PAIR } else { 0 };
        let integrator = (pp.power + pp.integrator + own) * owned;
        let newton = pp.newton * owned + if pp.averaging { DERIVS * extended } else { 0 };
        let total = model + integrator + newton;
        MemoryEstimate {
            particles,
            neighbours: pp.neighbours,
            model_bytes: model,
            integrator_bytes: integrator,
            newton_bytes: newton,
            output_bytes: 0,
            total_bytes: total,
            ranks,
            root_bytes: (PAIR + 8 * pp.channels) * particles,
        }
    }

    /// The estimate of a run of `scene` on `ranks` ranks: [`MemoryEstimate::distributed`]
    /// when `distributed`, else [`MemoryEstimate::of`].
    pub fn for_run(scene: &ValidScene, distributed: bool, ranks: usize) -> Self {
        if distributed && scene.scene().solver.method == Method::MetropolisPairs {
            // Every rank of the pair scheme holds the whole model and state, and its slab
            // model for the outputs.
            let (whole, slab) = (Self::of(scene), Self::distributed(scene, ranks));
            MemoryEstimate {
                model_bytes: whole.model_bytes + slab.model_bytes,
                total_bytes: whole.total_bytes + slab.model_bytes,
                ranks: ranks.max(1),
                root_bytes: slab.root_bytes,
                ..whole
            }
        } else if distributed {
            Self::distributed(scene, ranks)
        } else {
            Self::of(scene)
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

    /// Refuses the scene when even this lower bound exceeds the memory the machine has
    /// available (`MemAvailable` of `/proc/meminfo`; nothing is refused where it cannot be
    /// read).
    pub fn refuse_if_too_big(&self) -> Result<(), Error> {
        self.refuse_if_too_big_for(1)
    }

    /// As [`MemoryEstimate::refuse_if_too_big`] for `ranks_here` ranks of the run on this
    /// machine ([`MemoryEstimate::on_machine`]).
    pub fn refuse_if_too_big_for(&self, ranks_here: usize) -> Result<(), Error> {
        let needs = self.on_machine(ranks_here);
        match available_bytes() {
            Some(available) if needs > available => Err(Refusal::TooBig {
                needs,
                available,
                particles: self.particles,
                neighbours: self.neighbours,
                ranks_here,
            }
            .into()),
            _ => Ok(()),
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbour_counts_are_the_lattice_stencils() {
        // s = 2.5: 20 neighbours in 2D, 80 in 3D (MODEL.md section 2).
        assert_eq!(offsets_within(2, 64, 2.5), 20);
        assert_eq!(offsets_within(3, 64, 2.5), 80);
        // A lattice smaller than the stencil aliases: at most N - 1.
        assert_eq!(offsets_within(2, 3, 2.5), 8);
    }

    fn scene(sets: &[&str]) -> ValidScene {
        let text = crate::scene::load_text("quickstart").unwrap();
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        crate::scene::parse(&text, &sets)
            .unwrap()
            .validate()
            .unwrap()
    }

    const RK4_64: &[&str] = &[
        "lattice.particles_per_side=64",
        "lattice.box=360",
        "solver.method=rk4",
        "solver.dt=10",
    ];

    #[test]
    fn a_serial_rk4_run_counts_model_stages_driver_and_snapshot() {
        let e = MemoryEstimate::of(&scene(RK4_64));
        // Per particle: y, dy (32), a 2D stencil cell (20) and its kept pair terms (40), 20
        // neighbours (80); 5 stage pairs (80);
        // the driver's scratch (64) and 5 snapshot channels (q > 0: 40). A uniform start:
        // no power iteration.
        let n = 64 * 64;
        assert_eq!(e.particles, n);
        assert_eq!(e.neighbours, 20);
        assert_eq!(e.model_bytes, 172 * n);
        assert_eq!(e.integrator_bytes, 80 * n);
        assert_eq!(e.output_bytes, 104 * n);
        assert_eq!(e.total_bytes, 356 * n);
        assert_eq!(e.on_machine(2), 2 * 356 * n);
    }

    #[test]
    fn a_distributed_rank_holds_its_slab_and_ghosts_and_rank_0_the_whole_state() {
        let sc = scene(RK4_64);
        let n = 64 * 64;
        // h = 2.5 spacings: 2 ghost layers each side; 3 ranks: slabs of at most 22 rows.
        let e = MemoryEstimate::distributed(&sc, 3);
        let (owned, ext) = (22 * 64, 26 * 64);
        assert_eq!(e.model_bytes, (32 + 80) * owned + (16 + 64) * ext);
        assert_eq!(e.integrator_bytes, 80 * owned);
        assert_eq!(e.newton_bytes, 0);
        assert_eq!(e.total_bytes, e.model_bytes + e.integrator_bytes);
        // Rank 0's whole state and a snapshot's 5 channels.
        assert_eq!(e.root_bytes, (16 + 40) * n);
        // Every rank here: three slabs and rank 0's state; one of three: its slab alone.
        assert_eq!(e.on_machine(3), 3 * e.total_bytes + e.root_bytes);
        assert_eq!(e.on_machine(1), e.total_bytes);
        // A rank's share is well below the serial run's, and shrinks with the ranks.
        let serial = MemoryEstimate::of(&sc).total_bytes;
        assert!(3 * e.total_bytes < serial);
        assert!(MemoryEstimate::distributed(&sc, 4).total_bytes < e.total_bytes);
    }

    #[test]
    fn cvode_gmres_fft_counts_its_history_its_problem_and_its_set_up() {
        let mut sets = RK4_64[..2].to_vec();
        sets.extend(["solver.method=cvode", "solver.linear=gmres_fft"]);
        let sc = scene(&sets);
        let e = MemoryEstimate::of(&sc);
        let n = 64 * 64;
        let sv = &sc.scene().solver;
        let cvode = (sv.max_order as u64 + 9) * 16;
        // Three Krylov vectors; the problem's copy of the graph (80) and its scratch (60).
        assert_eq!(e.integrator_bytes, (cvode + 48 + 80 + 60) * n);
        // The transforms (32), the set-up's points (64) and derivatives (96).
        assert_eq!(e.newton_bytes, (32 + 64 + 96) * n);
        // Distributed on 2: the set-up's derivatives on owned and ghost particles.
        let d = MemoryEstimate::distributed(&sc, 2);
        let (owned, ext) = (32 * 64, 36 * 64);
        assert_eq!(d.newton_bytes, 32 * owned + 96 * ext);
        assert_eq!(d.integrator_bytes, (cvode + 48 + 32) * owned);
    }

    #[test]
    fn a_wider_kernel_costs_its_neighbours_in_the_graph_and_the_stencil() {
        let mut sets = RK4_64.to_vec();
        sets.push("lattice.overlap=6");
        let wide = MemoryEstimate::of(&scene(&sets));
        let narrow = MemoryEstimate::of(&scene(RK4_64));
        // A u32 in the graph and the stencil's kept terms per neighbour.
        let extra = (4 + 2) * (wide.neighbours - narrow.neighbours) * 64 * 64;
        assert!(wide.neighbours > 100);
        assert_eq!(wide.total_bytes - narrow.total_bytes, extra);
    }
}
