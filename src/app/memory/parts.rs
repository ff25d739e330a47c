//! The allocation classes of a run, per particle, read off the code that allocates them;
//! [`super::MemoryEstimate`] adds them up.

use crate::scene::{LinearSpec, Method, ValidScene};

/// Bytes of one unknown pair `(x_i, U_i)` in one vector.
pub(super) const PAIR: u64 = 16;

/// Bytes of one particle's [`crate::physics::model::Point`] (one cache line).
pub(super) const POINT: u64 = 64;

/// Bytes of one particle's share of the lattice stencil's scratch in 3D
/// ([`crate::physics::stencil`]): its mass fraction on the padded grid (the ghost layers
/// left out, a few per cent at the sizes where memory matters), and a share of the bands'
/// rings of `2 r + 1` layers of fields. There are at most `n / (8 r)` bands, so the rings
/// hold at most `8 FIELDS (2 r + 1) / (8 r) (1 + 2 r / n)^2 <= 27` bytes a particle from
/// `16 r` particles a side up, on any number of threads.
pub(super) const GRID_3D: u64 = 8 + 28;

/// The same in 2D: the mass fraction, and a share of the bands' rings of `r + 1` rows of
/// fields. There are at most `n / (16 r)` bands, so the rings hold at most
/// `64 (r + 1) / (16 r) <= 8` bytes a particle (and the ghost columns' share) from
/// `16 r` particles a side up, on any number of threads.
pub(super) const GRID_2D: u64 = 20;

/// The 2D stencil's kept pair terms per neighbour: two `f64` per offset ahead (fewer than
/// half the neighbours) for each of a band's `r + 1` rows, at most `n / (16 r)` bands, so
/// at most `(r + 1) / r (1 + 2 r / n) / 2 <= 9 / 8` bytes a neighbour.
pub(super) const KEPT_2D: u64 = 2;

/// Bytes of one particle's point derivatives (`6 x 2` f64) in a preconditioner set-up.
pub(super) const DERIVS: u64 = 96;

/// Bytes of the transport derivatives of one point (six `f64`), in the noise's scratch.
const TRANSPORT_DERIVS: u64 = 48;

/// The observables' transforms at every output ([`crate::physics::structure`]): the
/// complex field (16 bytes) and its power spectrum (8), and the shells' wavenumbers and
/// indices (8).
pub(super) const OBSERVABLES: u64 = 32;

/// The copies of the state a run holds besides its integrator's: the start state the
/// checkpoint keeps, its serialised bytes when written, and the driver's output copy.
pub(super) const STATE_COPIES: u64 = 3 * PAIR;

/// What a process pays before any array: the binary's and the shared libraries' resident
/// pages (SUNDIALS, faer, rustfft, the C runtime), the allocator's arenas and the thread
/// pool's stacks as touched. An 8x8 run on 2 threads peaks at 13.2 MB (`VmHWM`); counted
/// with margin.
pub(super) const FIXED_SERIAL: u64 = 16 << 20;

/// The same for a rank of a distributed run: MPICH's libraries, its shared-memory
/// segments and its buffers besides. A 16x16 run on 2 ranks peaks at 24.6 MB a rank.
pub(super) const FIXED_RANK: u64 = 28 << 20;

/// What SUNDIALS' dense solver holds besides its two matrices and pivots, whatever the
/// size: 3.5 to 4.2 MB more than the matrices at 24^2 and 32^2 particles (not traced to
/// an allocation; counted as measured, with margin).
pub(super) const DENSE_FIXED: u64 = 5 << 20;

/// Per thread of the pool beyond the first two: its stack as touched and its kernels'
/// thread-local scratch (the stencil's bands are per particle, counted there).
pub(super) const PER_THREAD: u64 = 1 << 20;

/// Lattice offsets `o != 0` with `|o| < r` (in spacings), counted on a lattice of side `n`
/// in `dim` dimensions, at most `n^dim - 1` (small periodic lattices alias).
pub(super) fn offsets_within(dim: usize, n: u64, r: f64) -> u64 {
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

/// Bytes per particle of faer's sparse LU of a Newton matrix whose pattern reaches `reach`
/// spacings, on a periodic lattice of side `n` in `dim` dimensions: the factors' values
/// and row indices after COLAMD's ordering and partial pivoting, the numeric
/// factorisation's scratch (its dense fronts) and its growth slack.
///
/// The fill is not known before the symbolic analysis, so this is a law measured on the
/// lattices (`tests/it/memory.rs` holds it against runs), with its margin. In 2D the
/// fill a particle first grows with the side as `reach^0.9 n` (measured 31, 52, 65 kB a
/// particle at `n` = 32, 48, 64 for reach 2.5; 52, 93, 128 kB for reach 5), then, once the
/// lattice is some 30 reaches wide, as the logarithm of the side, as nested separators
/// would have it (77, 80, 85, 89, 96 kB at 96, 128, 192, 256, 384 for reach 2.5; 177,
/// 200, 219 kB at 96, 128, 192 for reach 5): the smaller of the two laws, the
/// logarithm's level at `n` = 128 and its slope powers of `reach / 2.5` through the two
/// reaches', with 8 % margin (5 % at 384), and past 384 a power 1/4 of the side. In 3D the periodic lattices the LU can afford are a few reaches wide, so the
/// fronts are nearly the whole lattice's cross-sections: `reach n^2` (73, 116, 179, 280 kB
/// at `n` = 10, 13, 16, 20 for reach 2.5; 130, 178, 280, 439 kB for reach 5). Never more
/// than a dense LU with its indices and scratch (`2 N` unknowns, 24 bytes an entry).
pub(super) fn lu_fill(dim: usize, n: u64, reach: f64) -> u64 {
    let particles = n.pow(dim as u32);
    let dense = 4 * particles * 24;
    let law = if dim == 3 {
        280.0 * reach.ceil() * (n * n) as f64
    } else {
        let rho = reach / 2.5;
        let linear = 1150.0 * rho.powf(0.9) * n as f64;
        let (level, slope) = (86_600.0 * rho.powf(1.32), 13_700.0 * rho.powf(1.86));
        let log = |n: f64| level + slope * (n / 128.0).ln();
        // Past the largest side measured, the fill a particle grows faster than the
        // logarithm (its local power of the side rose from 0.15 to 0.19 up to 384):
        // a power 1/4 of the side from there.
        let n = n as f64;
        let separators = if n <= 384.0 {
            log(n)
        } else {
            log(384.0) * (n / 384.0).powf(0.25)
        };
        linear.min(separators)
    };
    (law.ceil() as u64).min(dense)
}

/// Bytes of a pair-scheme block's copy of one particle it reads
/// ([`crate::integrate::stochastic::PairSteps`]' `Local`): `x`, `U`, `ln x`, `ln (1 - x)`,
/// its point, its transport derivatives and its global index (`u32`).
const PAIR_COPY: u64 = 4 * 8 + POINT + TRANSPORT_DERIVS + 4;

/// What the pair scheme holds, in bytes, on `threads` worker threads: its partition's
/// lists, a colour's moved values and its workers' block copies.
pub(super) struct PairScheme {
    /// The partition's fixed lists of what each block may write (a `u32` each: the block
    /// and `r` beyond it), held for the run.
    pub lists: u64,
    /// A colour's new values of what its blocks wrote and their counts (two and four
    /// `f64`), held from the colour's moves to their write-back (a rank gathers every
    /// rank's besides, twice: the flat buffer and its split).
    pub colour: u64,
    /// One copy of a block's neighbourhood (the block and `2 r` around it), its offsets
    /// and anchors per worker that can move a block at once (at most the blocks of a
    /// colour), held for a sweep; a lattice too small for two blocks a side sweeps one
    /// copy of the whole lattice.
    pub copies: u64,
}

impl PairScheme {
    /// The scheme's partition of a periodic lattice of side `n` in `dim` dimensions whose
    /// `neighbours` offsets lie within `h` spacings, as `PairSteps` cuts it (blocks at
    /// least `4 r` a side, `r` the offsets' largest component, at most 16 along an axis in
    /// 2D and 8 in 3D, an even number of them, `2^D` colours by parity), on `threads`
    /// worker threads.
    pub fn of(dim: usize, n: u64, (h, neighbours): (f64, u64), threads: u64) -> Self {
        // The largest component of an offset shorter than h: the largest integer below it.
        let reach = ((h.ceil() as u64).saturating_sub(1)).max(1);
        let mut nb = (n / (4 * reach)).min(if dim == 3 { 8 } else { 16 });
        nb -= nb % 2;
        let d = dim as u32;
        if nb < 2 {
            return PairScheme {
                lists: 0,
                colour: 0,
                copies: PAIR_COPY * n.pow(d),
            };
        }
        // The cuts `k n / nb`: sides of the floor or the ceiling of `n / nb`.
        let sides: Vec<u64> = (0..nb).map(|k| (k + 1) * n / nb - k * n / nb).collect();
        let side = *sides.iter().max().expect("two blocks a side");
        // Along an axis, the written spans of every block, and of a colour's (one parity).
        let span = |from: usize, step: usize| -> u64 {
            (sides.iter().skip(from).step_by(step))
                .map(|s| s + 2 * reach)
                .sum()
        };
        let per_colour = (nb / 2).pow(d);
        let copy = PAIR_COPY * (side + 4 * reach).pow(d) + 8 * (neighbours + side.pow(d));
        PairScheme {
            lists: 4 * span(0, 1).pow(d),
            colour: 16 * span(0, 2).max(span(1, 2)).pow(d) + 32 * per_colour,
            copies: threads.clamp(1, per_colour) * copy,
        }
    }

    /// The scheme of `scene`'s run on this process's worker threads.
    pub fn of_scene(scene: &ValidScene) -> Self {
        let l = &scene.scene().lattice;
        let n = l.particles_per_side as u64;
        let neighbours = offsets_within(l.dim, n, l.overlap);
        let threads = rayon::current_num_threads() as u64;
        Self::of(l.dim, n, (l.overlap, neighbours), threads)
    }

    /// The sum, as bytes a particle of `particles` (rounded up).
    pub fn per_particle(&self, particles: u64) -> u64 {
        (self.lists + self.colour + self.copies).div_ceil(particles.max(1))
    }
}

/// Per-particle bytes of a run's parts, from the scene.
pub(super) struct PerParticle {
    /// Neighbours within `h`.
    pub neighbours: u64,
    /// The neighbour graph (a `u32` per neighbour).
    pub graph: u64,
    /// Snapshot channels (`x, U, T, mu`, and `mu_hat` with surface tension).
    pub channels: u64,
    /// The integrator's vectors on the particle's unknowns.
    pub integrator: u64,
    /// The power iteration's four vectors (0 from a uniform start: the symbol is used).
    pub power: u64,
    /// The Newton systems' storage per particle, the set-up's point derivatives aside.
    pub newton: u64,
    /// Whether the run holds `dy/dt` (every integrator but the pair scheme, whose moves
    /// evaluate no right-hand side).
    pub rates: bool,
    /// Whether the solver is implicit (a problem holding its own copy of the model).
    pub implicit: bool,
    /// Whether the preconditioner's set-up holds points and their derivatives per
    /// particle (`gmres_fft`).
    pub averaging: bool,
}

impl PerParticle {
    /// The parts of `scene`'s run with its solver settings.
    pub fn of(scene: &ValidScene) -> Self {
        let s = scene.scene();
        let (dim, n) = (s.lattice.dim, s.lattice.particles_per_side as u64);
        let particles = n.pow(dim as u32);
        let h = s.lattice.overlap;
        let neighbours = offsets_within(dim, n, h);
        let sv = &s.solver;
        // CVODE's Nordsieck history (q_max + 1), its weights, correction, temporary and
        // three work vectors, CVLS's ytemp and x: 8 more.
        let cvode = (sv.max_order as u64 + 1 + 8) * PAIR;
        // Every Krylov vector SPGMR (or the trapezoidal scheme's GMRES) allocates, the
        // basis of `krylov_dim + 1` and its two work vectors (xcor, vtemp), whether GMRES
        // iterates that far or not.
        let krylov = (sv.krylov_dim as u64 + 1 + 2) * PAIR;
        let reach = if s.surface_tension > 0.0 { 2.0 * h } else { h };
        let slots = 1 + if s.surface_tension > 0.0 {
            offsets_within(dim, n, reach)
        } else {
            neighbours
        };
        // A 2x2 block per slot: 4 values (f64) and 4 row indices (u32), held twice (the
        // Jacobian's values and the Newton matrix I - gamma J built from them), and the LU.
        let assembled = 2 * 4 * slots * 12 + lu_fill(dim, n, reach);
        // gmres: the Jacobian for its analytic products, and the LU of its within-h part.
        let within_h = 2 * 4 * slots * 12 + lu_fill(dim, n, h);
        // The stochastic schemes' noise scratch, and Euler-Maruyama's copy of the points.
        let noise = TRANSPORT_DERIVS;
        let (integrator, newton, averaging) = match sv.method {
            Method::Rk4 => (5 * PAIR, 0, false),
            // f, the increment, the trial state, the noise's two draws; the system's own
            // scratch points.
            Method::EulerMaruyama => (5 * PAIR + noise + POINT, 0, false),
            // The Newton test's weights, f(y), the increment, r, z, f(z), the residual,
            // the Newton step, the trial state; GMRES's basis, its residual, work and
            // preconditioned vectors and the difference quotients' three
            // (`newton::gmres`), or the direct solver's values on the pattern.
            Method::Trapezoidal => match sv.linear {
                LinearSpec::Faer => (9 * PAIR + noise, assembled, false),
                _ => (15 * PAIR + noise + krylov, 2 * PAIR, true),
            },
            // IDA's history (as CVODE's), its residual's and IDALS's vectors.
            Method::Ida => (cvode + 3 * PAIR, assembled, false),
            // The partition's lists, a colour's moved values and the workers' block
            // copies ([`PairScheme`]).
            Method::MetropolisPairs => (
                PairScheme::of(dim, n, (h, neighbours), rayon::current_num_threads() as u64)
                    .per_particle(particles),
                0,
                false,
            ),
            Method::Cvode => match sv.linear {
                // The transform's complex buffer and its work copy.
                LinearSpec::GmresFft | LinearSpec::Auto => (cvode + krylov, 2 * PAIR, true),
                LinearSpec::Gmres => (cvode + krylov, within_h, false),
                LinearSpec::Faer => (cvode, assembled, false),
                // The dense Newton matrix, (2N)^2 reals (per particle 4 N f64), and
                // CVLS's saved Jacobian as large again; the pivots; the sparse Jacobian
                // they are filled from.
                LinearSpec::Dense => (cvode, 2 * 4 * particles * 8 + 16 + 48 * slots, false),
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
            rates: sv.method != Method::MetropolisPairs,
            implicit: !matches!(
                sv.method,
                Method::Rk4 | Method::EulerMaruyama | Method::MetropolisPairs
            ),
            averaging,
        }
    }
}
