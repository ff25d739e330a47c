//! Metropolis-adjusted pair steps (MODEL.md section 10): the fluctuating equations of
//! section 9 split into their pairs, each pair's Euler-Maruyama step proposed and then
//! accepted or refused by Metropolis-Hastings with the exact ratio.
//!
//! # One pair move
//!
//! Pair `{i, j}` with every other particle held. Its state is `w = (N_i, U_i)`; the
//! partner follows from the conserved totals, `N_j' = N_i + N_j - N_i'` and
//! `U_j' = U_i + U_j - U_i' - dE_st` (the surface energy's change, exact: `E_st` is
//! quadratic in `x`, so for `x_i += d`, `x_j -= d` it changes by
//! `m d (mu_hat_i - mu_hat_j) + m mu' d^2`, `mu' = coef (sum_k F_ik + F_ij)`). The proposal
//! is `w' = w + h f(w) + sqrt(2 k_B h K) P l xi`, with `f = M_w dS/dw + k_B div_w M_w` the
//! pair's drift (its fluxes `(J, Q + g J)` and Ito term, the same
//! [`crate::physics::fluctuations::pair_increment`] the Euler-Maruyama scheme sums),
//! `P = [[1, 0], [g, 1]]`, `g = (sig - dmh) / 2`, and `l l^T = L_p = [[A, B], [B, C]]`. It is
//! accepted with probability
//! `min(1, exp(dS / k_B) q(w | w') / q(w' | w))`; a proposal with `x` outside `(0, 1)` or
//! `T <= 0` for either particle has density 0 and is refused, the pair keeping its state.
//! Given the rest of the lattice the pair's density in `w` is `exp(S / k_B)` with unit
//! Jacobian, so every move keeps `exp(S / k_B)` on the surface of fixed A-mass and energy
//! exactly, at any step, and keeps both totals to round-off, surface tension included.
//!
//! # Sweeps
//!
//! A step of length `dt` is a sweep over every pair with pair steps of `dt / 2`, then the
//! same sweep in reverse order (a symmetric splitting: second order as `dt -> 0`). The
//! pairs are `(i, i + o_m)` for the forward half of the neighbour offsets. The lattice is
//! cut into `nb^D` blocks, `nb` even, at least `4 r` particles a side (`r` the stencil's
//! reach), coloured by the parity of their coordinates (`2^D` colours): a block's pairs
//! write at most `r` beyond it and read at most `2 r` beyond it (the `mu_hat` of their
//! ends), so two blocks of one colour, a block apart, neither read nor write what the
//! other writes. The blocks of a colour move in parallel, each its pairs in a fixed order
//! on a copy of its neighbourhood, and the colours one after the other: the same bits on
//! any number of threads. A lattice too small for two blocks a side moves its pairs one
//! after another. The random numbers are counter-based (Philox), keyed on the seed, the
//! step, the pair and the stage (forward, reverse), so a run resumed from a checkpoint
//! continues the same chain.

use crate::error::Unphysical;
use crate::integrate::rk4::{equal_steps, Interval};
use crate::parallel::comm::World;
use crate::physics::fluctuations::Thermal;
use crate::physics::model::{by_terms, Model};
use crate::physics::random::key_of;
use rayon::prelude::*;

mod moves;

pub use moves::{isolated_pair_move, Outcome};
use moves::{pair_move, tally, Boxed, Consts, Local, Neighbours, Whole};
use std::time::Instant;

/// The step the pair scheme takes when a scene gives no `solver.dt`, as a multiple of
/// Euler-Maruyama's stability limit `2 / rho`.
pub const PAIR_DEFAULT_MULTIPLE: f64 = 2.0;

/// Fewest particles a block has along an axis, in units of the stencil's reach.
const BLOCK_REACHES: usize = 4;
/// Most blocks along an axis (larger lattices get larger blocks).
const MOST_BLOCKS: [usize; 2] = [16, 8];

/// What the pair moves did: proposed, accepted, and refused at the edge of the physical
/// domain, for mass (an `x` outside `(0, 1)`) and for heat (a `T <= 0`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoveStats {
    /// Pair moves proposed.
    pub proposed: u64,
    /// Pair moves accepted.
    pub accepted: u64,
    /// Proposals refused because an `x` left `(0, 1)`.
    pub refused_mass_edge: u64,
    /// Proposals refused because a `T` was not positive (and finite).
    pub refused_heat_edge: u64,
    /// One-direction sweeps over every pair (two a step).
    pub sweeps: u64,
}

impl MoveStats {
    /// The fraction of proposals accepted (0 before any).
    pub fn acceptance(&self) -> f64 {
        self.accepted as f64 / self.proposed.max(1) as f64
    }

    fn add(&mut self, o: &MoveStats) {
        self.proposed += o.proposed;
        self.accepted += o.accepted;
        self.refused_mass_edge += o.refused_mass_edge;
        self.refused_heat_edge += o.refused_heat_edge;
    }
}

/// The fixed partition of the lattice's pairs into blocks and colours.
#[derive(Clone, Debug)]
struct Plan {
    n: usize,
    dim: usize,
    reach: usize,
    /// Block boundaries along each axis (`nb + 1` values from 0 to `n`); one block when
    /// the lattice is too small for two.
    cuts: Vec<usize>,
    /// The blocks of each colour, by block coordinates.
    colours: Vec<Vec<[usize; 3]>>,
    /// Per colour and block, the particles its pairs may write ([`Region::written`]),
    /// fixed with the partition.
    written: Vec<Vec<Vec<u32>>>,
    /// The offsets' indices of the forward half, in offset order.
    forward: Vec<usize>,
    /// Every offset, as lattice vectors.
    offsets: Vec<[i64; 3]>,
}

impl Plan {
    fn new(model: &Model) -> Self {
        let lat = model.lattice();
        let (n, dim) = (lat.n, lat.dim);
        let offsets: Vec<[i64; 3]> = model
            .graph()
            .weights()
            .offsets()
            .iter()
            .map(|o| [o[0], o[1], o[2]])
            .collect();
        let reach = offsets
            .iter()
            .flat_map(|o| o.iter().map(|c| c.unsigned_abs() as usize))
            .max()
            .unwrap_or(0)
            .max(1);
        // The offsets run in lexicographic order of (z, y, x) and the set is symmetric,
        // so the mirror of offset m is per - 1 - m: the second half is the forward one.
        let per = offsets.len();
        let forward = (per / 2..per).collect();
        let most = MOST_BLOCKS[usize::from(dim == 3)];
        let mut nb = (n / (BLOCK_REACHES * reach)).min(most);
        nb -= nb % 2;
        if nb < 2 {
            nb = 1;
        }
        let cuts = (0..=nb).map(|k| k * n / nb).collect();
        let mut colours = vec![Vec::new(); if nb == 1 { 1 } else { 1 << dim }];
        let nz = if dim == 3 { nb } else { 1 };
        for bz in 0..nz {
            for by in 0..nb {
                for bx in 0..nb {
                    let c = if nb == 1 {
                        0
                    } else {
                        (bx % 2) | (by % 2) << 1 | (bz % 2) << 2
                    };
                    colours[c].push([bx, by, bz]);
                }
            }
        }
        let mut plan = Plan {
            n,
            dim,
            reach,
            cuts,
            colours,
            written: Vec::new(),
            forward,
            offsets,
        };
        if nb > 1 {
            plan.written = (plan.colours.iter())
                .map(|bs| bs.iter().map(|b| Region::of(&plan, *b).written()).collect())
                .collect();
        }
        plan
    }

    fn whole(&self) -> bool {
        self.cuts.len() == 2
    }
}

/// The Metropolis-adjusted pair scheme, with its plan and counters.
#[derive(Clone, Debug)]
pub struct PairSteps {
    dt: f64,
    thermal: Thermal,
    step: u64,
    plan: Plan,
    /// The moves' counters since construction.
    pub moves: MoveStats,
    /// Whole steps (a sweep and its reverse) since construction.
    pub steps: u64,
    /// Wall seconds in the moves since construction.
    pub wall_s: f64,
    /// Whether the proposals carry the pairs' drift (always, but in a check).
    pub drift: bool,
}

type SweepFn = fn(&PairSteps, &Consts, &mut [f64], u32, Option<&World>) -> MoveStats;

impl PairSteps {
    /// The scheme on `model` with steps of at most `dt` and noise `thermal`, whose next
    /// step is global step `step` (0 at a run's start, the checkpoint's on resuming).
    pub fn new(model: &Model, dt: f64, thermal: Thermal, step: u64) -> Self {
        PairSteps {
            dt,
            thermal,
            step,
            plan: Plan::new(model),
            moves: MoveStats::default(),
            steps: 0,
            wall_s: 0.0,
            drift: true,
        }
    }

    /// The largest step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The global index of the next step (what its random numbers are keyed on).
    pub fn next_step(&self) -> u64 {
        self.step
    }

    /// Blocks along each axis and colours of the partition (1 and 1: one after another).
    pub fn partition(&self) -> (usize, usize) {
        (self.plan.cuts.len() - 1, self.plan.colours.len())
    }

    /// Advances `y` over `span` in equal steps as
    /// [`crate::integrate::rk4::Rk4::advance_from`], asking `pause` after each. A move
    /// never leaves the physical domain, so this fails only on a state that was not
    /// physical to begin with.
    pub fn advance_from(
        &mut self,
        model: &Model,
        y: &mut [f64],
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        self.advance_from_on(None, model, y, span, pause)
    }

    /// [`PairSteps::advance_from`] on the ranks of `world`, each holding the whole state
    /// ([`PairSteps::whole_step_on`]; `pause` agreed by the ranks). Collective.
    pub fn advance_from_on(
        &mut self,
        world: Option<&World>,
        model: &Model,
        y: &mut [f64],
        span: Interval,
        pause: &mut dyn FnMut() -> bool,
    ) -> Result<Option<(f64, u64)>, (Unphysical, f64)> {
        if let Some(bad) = super::first_unphysical(model.fluid(), y, model.particles()) {
            return Err((bad, span.t0));
        }
        let t_wall = Instant::now();
        let r = equal_steps(self.dt, span, pause, &mut |h, _t| {
            self.whole_step_on(world, model, y, h);
            Ok::<(), (Unphysical, f64)>(())
        });
        self.wall_s += t_wall.elapsed().as_secs_f64();
        r
    }

    /// One step of length `h`: the forward sweep and the reverse, each with pair steps
    /// `h / 2`.
    pub fn whole_step(&mut self, model: &Model, y: &mut [f64], h: f64) {
        self.whole_step_on(None, model, y, h);
    }

    /// [`PairSteps::whole_step`] on the ranks of `world` (each holding the whole state
    /// `y`): each colour's blocks shared out among the ranks, every rank's results then
    /// applied on every rank in the blocks' order, so that each rank's state is the serial
    /// run's, bit for bit. Collective.
    pub fn whole_step_on(&mut self, world: Option<&World>, model: &Model, y: &mut [f64], h: f64) {
        let g = model.graph();
        let coef = model.mu_hat_coefficient();
        let mu_prime: Vec<f64> = g.f().iter().map(|fm| coef * (g.f_sum() + fm)).collect();
        let amp: Vec<f64> = (g.k().iter())
            .map(|k| (2.0 * self.thermal.k_b * 0.5 * h * k).sqrt())
            .collect();
        let c = Consts {
            graph: Some(g),
            fluid: model.fluid(),
            tr: model.transport(),
            k_b: self.thermal.k_b,
            m: model.fluid().n_mol(),
            half_dim: 0.5 * model.fluid().dim() as f64,
            coef,
            k: g.k(),
            f: g.f(),
            mu_prime: &mu_prime,
            key: key_of(self.thermal.seed),
            step: self.step,
            h: 0.5 * h,
            amp: &amp,
            drift: self.drift,
        };
        let run: SweepFn = by_terms!(model.terms(), sweep_impl);
        for stage in 0..2 {
            let s = run(self, &c, y, stage, world);
            self.moves.add(&s);
            self.moves.sweeps += 1;
        }
        self.steps += 1;
        self.step += 1;
    }
}

fn sweep_impl<const ST: bool, const SR: bool>(
    ps: &PairSteps,
    c: &Consts,
    y: &mut [f64],
    stage: u32,
    world: Option<&World>,
) -> MoveStats {
    let plan = &ps.plan;
    if plan.whole() {
        // Every rank alike (the same numbers from the same state).
        return whole_sweep::<ST, SR>(plan, c, y, stage);
    }
    let (rank, ranks) = world.map_or((0, 1), |w| (w.rank(), w.size()));
    let copies = plan.copies();
    let mut stats = MoveStats::default();
    let order: Vec<usize> = if stage == 0 {
        (0..plan.colours.len()).collect()
    } else {
        (0..plan.colours.len()).rev().collect()
    };
    for colour in order {
        let (blocks, written) = (&plan.colours[colour], &plan.written[colour]);
        // This rank's blocks of the colour (every `ranks`-th), each with its place in
        // `mine` for the new values of what it may have written and its four counts.
        let ks: Vec<usize> = (rank..blocks.len()).step_by(ranks).collect();
        let mut mine = vec![0.0; ks.iter().map(|&k| 2 * written[k].len() + 4).sum()];
        let mut places = Vec::with_capacity(ks.len());
        let mut rest = &mut mine[..];
        for &k in &ks {
            let (place, after) = rest.split_at_mut(2 * written[k].len() + 4);
            places.push((k, place));
            rest = after;
        }
        places.into_par_iter().for_each(|(k, place)| {
            let slot = rayon::current_thread_index().unwrap_or(0) % copies.len();
            let mut copy = copies[slot].lock().expect("a worker's block copy");
            let (values, counts) = place.split_at_mut(2 * written[k].len());
            let s = block_sweep::<ST, SR>(plan, c, y, (blocks[k], stage), &mut copy, values);
            counts.copy_from_slice(&counts_of(&s));
        });
        // Every rank's blocks' values and counts on every rank, then applied in the
        // colour's block order: each rank's state the same.
        let all = match world {
            Some(w) if ranks > 1 => w.all_gather_varcount(&mine),
            _ => vec![mine],
        };
        let mut at = vec![0; ranks];
        for (k, written) in written.iter().enumerate() {
            let owner = k % ranks;
            let from = &all[owner][at[owner]..];
            let (values, counts) = from[..2 * written.len() + 4].split_at(2 * written.len());
            write_back(y, written, values);
            stats.add(&MoveStats {
                proposed: counts[0] as u64,
                accepted: counts[1] as u64,
                refused_mass_edge: counts[2] as u64,
                refused_heat_edge: counts[3] as u64,
                sweeps: 0,
            });
            at[owner] += 2 * written.len() + 4;
        }
    }
    stats
}

/// A block's counts as reals (exact below 2^53) for the gather.
fn counts_of(s: &MoveStats) -> [f64; 4] {
    [
        s.proposed as f64,
        s.accepted as f64,
        s.refused_mass_edge as f64,
        s.refused_heat_edge as f64,
    ]
}

/// Writes `values` (`x, U` interleaved) to the particles `written` of `y`.
fn write_back(y: &mut [f64], written: &[u32], values: &[f64]) {
    for (g, v) in written.iter().zip(values.chunks_exact(2)) {
        let g = *g as usize;
        y[2 * g] = v[0];
        y[2 * g + 1] = v[1];
    }
}

/// A lattice too small for blocks: every pair in order, in place.
fn whole_sweep<const ST: bool, const SR: bool>(
    plan: &Plan,
    c: &Consts,
    y: &mut [f64],
    stage: u32,
) -> MoveStats {
    let n = plan.n.pow(plan.dim as u32);
    let mut loc = Local::with_capacity(n);
    for g in 0..n {
        loc.push(c, y, g);
    }
    let nb = Whole(c.graph.expect("a lattice's sweep has its graph"));
    let mut stats = MoveStats::default();
    let pairs = n * plan.forward.len();
    for q in 0..pairs {
        let q = if stage == 0 { q } else { pairs - 1 - q };
        let (i, m) = (q / plan.forward.len(), plan.forward[q % plan.forward.len()]);
        let j = nb.of(i, m);
        let (o, _) = pair_move::<ST, SR, _>(c, &mut loc, &nb, (i, j, m), stage);
        tally(&mut stats, o);
    }
    for g in 0..n {
        y[2 * g] = loc.x[g];
        y[2 * g + 1] = loc.u[g];
    }
    stats
}

/// A block's copy of its neighbourhood: the block and `2 r` around it, in a box of its
/// own (no wrap: a block is at least `4 r` a side and at most half the lattice).
struct Region {
    n: i64,
    r: i64,
    axes: usize,
    lo: [i64; 3],
    size: [i64; 3],
    width: [i64; 3],
}

impl Region {
    fn of(plan: &Plan, b: [usize; 3]) -> Self {
        let r = plan.reach as i64;
        let mut lo = [0i64; 3];
        let mut size = [1i64; 3];
        let mut width = [1i64; 3];
        for a in 0..plan.dim {
            lo[a] = plan.cuts[b[a]] as i64;
            size[a] = plan.cuts[b[a] + 1] as i64 - lo[a];
            width[a] = size[a] + 4 * r;
        }
        Region {
            n: plan.n as i64,
            r,
            axes: plan.dim,
            lo,
            size,
            width,
        }
    }

    /// The padding before the block along axis `a`.
    fn pad(&self, a: usize) -> i64 {
        if a < self.axes {
            2 * self.r
        } else {
            0
        }
    }

    /// The global index of the box's point `c`.
    fn global(&self, c: [i64; 3]) -> u32 {
        let n = self.n;
        let g = |a: usize| (self.lo[a] - self.pad(a) + c[a]).rem_euclid(n);
        let z = if self.axes == 3 { g(2) } else { 0 };
        (g(0) + n * (g(1) + n * z)) as u32
    }

    /// The local index of the box's point `c`.
    fn local(&self, c: [i64; 3]) -> usize {
        (c[0] + self.width[0] * (c[1] + self.width[1] * c[2])) as usize
    }

    /// The box's points in local order.
    fn points(&self) -> impl Iterator<Item = [i64; 3]> + '_ {
        let w = self.width;
        (0..w[2]).flat_map(move |z| (0..w[1]).flat_map(move |y| (0..w[0]).map(move |x| [x, y, z])))
    }

    /// What the block's pairs may write: the block and `r` beyond it, box points in the
    /// box's order.
    fn written_points(&self) -> impl Iterator<Item = [i64; 3]> + '_ {
        let span = |a: usize| {
            if a < self.axes {
                (self.pad(a) - self.r)..(self.pad(a) + self.size[a] + self.r)
            } else {
                0..1
            }
        };
        let (sx, sy) = (span(0), span(1));
        span(2).flat_map(move |z| {
            let sx = sx.clone();
            sy.clone()
                .flat_map(move |y| sx.clone().map(move |x| [x, y, z]))
        })
    }

    /// [`Region::written_points`] as global indices (held for the run: no room to spare).
    fn written(&self) -> Vec<u32> {
        let along = |a: usize| {
            if a < self.axes {
                self.size[a] + 2 * self.r
            } else {
                1
            }
        };
        let mut v = Vec::with_capacity((along(0) * along(1) * along(2)) as usize);
        v.extend(self.written_points().map(|p| self.global(p)));
        v
    }
}

/// A worker's copy of a block's neighbourhood, its offsets in the box and the block's
/// anchors, reused block after block: a sweep allocates one per worker thread (at most
/// one per block of a colour), on its own thread, before the workers start, so no
/// worker's allocator arena keeps the copies of the blocks it moved.
struct BlockCopy {
    loc: Local,
    deltas: Vec<isize>,
    anchors: Vec<usize>,
}

impl Plan {
    /// The largest block's side along each axis the lattice has (1 along the others).
    fn block_size(&self) -> [usize; 3] {
        let side = (self.cuts.windows(2).map(|w| w[1] - w[0]).max()).unwrap_or(self.n);
        std::array::from_fn(|a| if a < self.dim { side } else { 1 })
    }

    /// One block copy for each worker thread that can move a block at once (at most
    /// the blocks of a colour), each with room for the largest block's neighbourhood.
    fn copies(&self) -> Vec<std::sync::Mutex<BlockCopy>> {
        let size = self.block_size();
        let (block, boxed) = (0..self.dim).fold((1, 1), |(b, x), a| {
            (b * size[a], x * (size[a] + 4 * self.reach))
        });
        let most = self.colours.iter().map(Vec::len).max().unwrap_or(1);
        (0..rayon::current_num_threads().clamp(1, most.max(1)))
            .map(|_| {
                std::sync::Mutex::new(BlockCopy {
                    loc: Local::with_capacity(boxed),
                    deltas: Vec::with_capacity(self.offsets.len()),
                    anchors: Vec::with_capacity(block),
                })
            })
            .collect()
    }
}

/// One block's sweep on a copy of its neighbourhood (in `copy`): the new `x, U` of what
/// it may have written ([`Region::written_points`]' order) into `values`, and the counts.
fn block_sweep<const ST: bool, const SR: bool>(
    plan: &Plan,
    c: &Consts,
    y: &[f64],
    (b, stage): ([usize; 3], u32),
    copy: &mut BlockCopy,
    values: &mut [f64],
) -> MoveStats {
    let reg = Region::of(plan, b);
    let w = reg.width;
    let BlockCopy {
        loc,
        deltas,
        anchors,
    } = copy;
    loc.clear();
    for p in reg.points() {
        loc.push(c, y, reg.global(p) as usize);
    }
    deltas.clear();
    deltas.extend((plan.offsets.iter()).map(|o| (o[0] + w[0] * (o[1] + w[1] * o[2])) as isize));
    let nb = Boxed(deltas);
    let size = reg.size;
    anchors.clear();
    for cz in 0..size[2] {
        for cy in 0..size[1] {
            for cx in 0..size[0] {
                anchors.push(reg.local([cx + reg.pad(0), cy + reg.pad(1), cz + reg.pad(2)]));
            }
        }
    }
    let per = plan.forward.len();
    let pairs = anchors.len() * per;
    let mut stats = MoveStats::default();
    for q in 0..pairs {
        let q = if stage == 0 { q } else { pairs - 1 - q };
        let (i, m) = (anchors[q / per], plan.forward[q % per]);
        let j = nb.of(i, m);
        let (o, _) = pair_move::<ST, SR, _>(c, loc, &nb, (i, j, m), stage);
        tally(&mut stats, o);
    }
    for (v, p) in values.chunks_exact_mut(2).zip(reg.written_points()) {
        let p = reg.local(p);
        (v[0], v[1]) = (loc.x[p], loc.u[p]);
    }
    stats
}
