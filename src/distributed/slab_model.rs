//! The model of one rank's block (a slab, or a pencil), its halo exchanges, and the
//! agreement of all ranks on whether a state is physical.

use crate::error::{DistributedProblem, Unphysical};
use crate::io::snapshot::Fields;
use crate::newton::jacobian::{JacScratch, Stencil};
use crate::parallel::blocks::Blocks;
use crate::parallel::comm::World;
use crate::physics::lattice::{BlockGeometry, OffsetWeights};
use crate::physics::model::{Model, Point, Scratch};
use crate::physics::observe::{Observables, RowSum};
use crate::physics::Params;

/// Values one evaluation of `dy/dt` sends in its halo swaps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct HaloVolume {
    /// `x, U` values of the state's halo.
    pub state: usize,
    /// `mu_hat` values of the second exchange (0 without surface tension).
    pub mu_hat: usize,
}

/// One swap of a halo exchange: the points this rank sends to `to` (extended indices, in
/// the order of the receiver's ghost piece) and the ghost piece it receives from `from`.
#[derive(Clone, Debug)]
struct Swap {
    to: usize,
    send: Vec<u32>,
    from: usize,
    recv: std::ops::Range<usize>,
}

/// One rank's part of the discrete system: its block's model with its ghosts, the halo
/// swaps and buffers, and the world it exchanges them over.
#[derive(Debug)]
pub struct SlabModel<'w> {
    world: &'w World,
    blocks: Blocks,
    geometry: BlockGeometry,
    local: Model,
    scratch: Scratch,
    /// The extended state `[owned | ghosts]`, interleaved.
    y_ext: Vec<f64>,
    /// The halo's swaps in order: along the middle axis first (pencils), then along the
    /// last axis, whose ghost layers then carry the corners.
    swaps: Vec<Swap>,
    /// Values sent and received in one swap.
    send: Vec<f64>,
    recv: Vec<f64>,
    /// Per bath: the position in its global member list of each owned member.
    bath_positions: Vec<Vec<f64>>,
    /// Per bath: its global member count.
    bath_sizes: Vec<usize>,
}

impl<'w> SlabModel<'w> {
    /// This rank's part of the physics `p` cut over the ranks of `world`
    /// ([`Blocks::choose`]: slabs, or in 3D pencils past what slabs allow); refused when no
    /// cut gives every rank the kernel's halo along each cut axis.
    pub fn new(world: &'w World, p: &Params) -> Result<Self, DistributedProblem> {
        let (ranks, lat) = (world.size(), p.lattice);
        let halo = OffsetWeights::new(&lat, &p.kernel).halo(lat.dim);
        let Some(blocks) = Blocks::choose(lat.n, lat.dim, ranks, halo) else {
            return Err(DistributedProblem::ThinSlab {
                ranks,
                side: lat.n,
                dim: lat.dim,
                halo,
                max_ranks: Blocks::max_ranks(lat.n, lat.dim, halo),
            });
        };
        let geometry = BlockGeometry::of(&blocks, world.rank(), halo);
        let local = Model::slab(p, geometry.clone());
        let bath_positions = p
            .baths
            .iter()
            .map(|b| {
                (b.members.iter().enumerate())
                    .filter(|(_, &i)| geometry.local(i as usize).is_some())
                    .map(|(m, _)| m as f64)
                    .collect()
            })
            .collect();
        let swaps = swaps(&blocks, world.rank(), &geometry);
        let most = swaps.iter().map(|s| s.send.len()).max().unwrap_or(0);
        Ok(SlabModel {
            world,
            blocks,
            scratch: local.scratch(),
            y_ext: vec![0.0; 2 * geometry.extended_len()],
            swaps,
            send: vec![0.0; 2 * most],
            recv: vec![0.0; 2 * most],
            bath_positions,
            bath_sizes: p.baths.iter().map(|b| b.members.len()).collect(),
            geometry,
            local,
        })
    }

    /// The world the slabs are exchanged over.
    pub fn world(&self) -> &'w World {
        self.world
    }

    /// The cut of the lattice among the ranks.
    pub fn blocks(&self) -> &Blocks {
        &self.blocks
    }

    /// This rank's owned particles and ghosts.
    pub fn geometry(&self) -> &BlockGeometry {
        &self.geometry
    }

    /// The slab's model (its rows are the owned particles; it reads the extended array).
    pub fn local(&self) -> &Model {
        &self.local
    }

    /// Length of this rank's state: its particles' `2 n` values, then every bath's heat.
    pub fn len(&self) -> usize {
        self.local.len()
    }

    /// True for a rank owning no particle (never: thin slabs are refused).
    pub fn is_empty(&self) -> bool {
        self.local.is_empty()
    }

    /// What one evaluation sends to other ranks, in all its swaps (a rank's swap with
    /// itself, along an axis it holds whole, counted too: on a cluster it is a
    /// neighbour's).
    pub fn halo_volume(&self) -> HaloVolume {
        let points: usize = self.swaps.iter().map(|s| s.send.len()).sum();
        HaloVolume {
            state: 2 * points,
            mu_hat: if self.local.terms().surface_tension {
                points
            } else {
                0
            },
        }
    }

    /// This rank's part of the global state `y` (the serial layout): its particles' values
    /// in its local order and every bath's heat.
    pub fn slab_of(&self, y: &[f64]) -> Vec<f64> {
        let mut v = self.blocks.part_of(self.world.rank(), y, 2);
        v.extend_from_slice(&y[2 * self.local.lattice().len()..]);
        v
    }

    /// The global state (the serial layout) on rank 0, from every rank's `y`; `None` on
    /// the others. Collective.
    pub fn gather(&self, y: &[f64]) -> Option<Vec<f64>> {
        let n2 = self.local.state_len();
        let mut all = self.gather_particles(&y[..n2], 2)?;
        all.extend_from_slice(&y[n2..]);
        Some(all)
    }

    /// Every rank's per-particle values `mine` (`width` each, in its local order) in global
    /// order on rank 0; `None` on the others. Collective.
    pub fn gather_particles(&self, mine: &[f64], width: usize) -> Option<Vec<f64>> {
        let all = self.world.gather(mine, 0)?;
        Some(self.blocks.to_global(&all, width))
    }

    /// `dy/dt` of this rank's state `y` into `dy` (both [`SlabModel::len`] long): the halo
    /// exchange, the thermodynamics of every point held, `mu_hat` and its exchange, the
    /// pair fluxes. Collective; every rank returns the same result (on an unphysical state,
    /// the serial model's error: the lowest unphysical particle, by global index).
    pub fn rhs(&mut self, y: &[f64], dy: &mut [f64]) -> Result<(), Unphysical> {
        self.points(y)?;
        self.local.fluxes(dy, &self.scratch);
        self.fold_bath_heats(dy);
        Ok(())
    }

    /// The sums of the Jacobian's 2x2 blocks of this rank's rows at its state `y`, per slot
    /// of `stencil`, into `out` (unscaled: [`Model::block_sums`] over the owned particles),
    /// with `s` from [`JacScratch::averaging_of_points`] of [`SlabModel::local`]. The same
    /// exchanges as [`SlabModel::rhs`] (the state's halo, and `mu_hat`'s with surface
    /// tension), then the points' derivatives of the owned and ghost particles: a row's
    /// blocks read nothing beyond `h`. Collective; every rank returns the same result.
    pub fn block_sums(
        &mut self,
        y: &[f64],
        stencil: &Stencil,
        s: &mut JacScratch,
        out: &mut [[f64; 4]],
    ) -> Result<(), Unphysical> {
        self.points(y)?;
        let rows = 0..self.local.particles();
        let pts = &self.scratch.points;
        (self.local).block_sums_of_points(&self.y_ext, pts, stencil, s, rows, out);
        Ok(())
    }

    /// The snapshot fields of the global state whose part on this rank is `y`, on rank 0
    /// (`None` on the others): each rank's own particles' channels, `mu_hat` from its
    /// slab and halo, gathered in rank order. Collective; every rank returns the same
    /// result.
    pub fn fields(&mut self, y: &[f64]) -> Result<Option<Fields>, Unphysical> {
        let (_, mine) = self.own_fields(y)?;
        let st = self.local.terms().surface_tension;
        let width = Fields::width_of(st);
        let all = self.gather_particles(&mine, width);
        Ok(all.map(|v| Fields::new(*self.local.lattice(), st, v)))
    }

    /// This rank's share of [`SlabModel::fields`]: the runs of global particle indices it
    /// owns, in its local order, and its particles' channels, particle-major in that order
    /// (for a snapshot each rank writes at its runs' offsets). Collective; every rank
    /// returns the same result.
    pub fn own_fields(
        &mut self,
        y: &[f64],
    ) -> Result<(Vec<std::ops::Range<usize>>, Vec<f64>), Unphysical> {
        self.points(y)?;
        let n = self.geometry.owned_len();
        let st = self.local.terms().surface_tension;
        let pts = &self.scratch.points[..n];
        let mine = Fields::values(self.local.fluid(), st, &y[..2 * n], pts);
        Ok((self.blocks.runs(self.world.rank()), mine))
    }

    /// The [`Observables`] of the global state whose part on this rank is `y`: every
    /// rank's per-row sums folded in global row order, as the serial model folds them (the
    /// same bits for any number of ranks and any cut). Collective; every rank returns the
    /// same result.
    pub fn observe(&mut self, y: &[f64]) -> Result<Observables, Unphysical> {
        self.points(y)?;
        let sums = self.local.row_sums(&self.y_ext, &self.scratch);
        let flat: Vec<f64> = sums.rows.iter().flatten().copied().collect();
        let b = &self.blocks;
        let mut rows = vec![[0.0; 7]; b.middle() * b.n];
        for (r, part) in self.world.all_gather_varcount(&flat).iter().enumerate() {
            for (id, sum) in b.row_ids(r).into_iter().zip(part.chunks_exact(7)) {
                rows[id] = <RowSum>::try_from(sum).expect("7 sums per row");
            }
        }
        let every = self.world.all_gather(&sums.lows);
        let mut lows = [f64::INFINITY; 8];
        for rank in every.chunks_exact(8) {
            for (lo, &v) in lows.iter_mut().zip(rank) {
                *lo = lo.min(v);
            }
        }
        Ok(Observables::fold(&self.local, &rows, &lows))
    }

    /// The fluctuations' increment of this rank's particles from the state `y`
    /// ([`Model::fluctuation_increment`] on the extended state, after [`SlabModel::rhs`]'s
    /// exchanges): each pair draws its noise from its particles' global indices, so a pair
    /// on a slab edge draws the same numbers on both ranks and every row is the serial
    /// row bit for bit. The baths' heat rows are 0. Collective.
    #[allow(clippy::too_many_arguments)]
    pub fn rhs_and_fluctuations(
        &mut self,
        th: &crate::physics::fluctuations::Thermal,
        noise: &mut crate::physics::fluctuations::NoiseScratch,
        y: &[f64],
        dy: &mut [f64],
        dz: &mut [f64],
        step: u64,
        node: u32,
        dt: f64,
    ) -> Result<std::time::Duration, Unphysical> {
        self.rhs(y, dy)?;
        let t0 = std::time::Instant::now();
        if th.k_b > 0.0 {
            let parts = crate::physics::fluctuations::Parts::BOTH;
            let (s, y_ext) = (&self.scratch, &self.y_ext);
            self.local
                .fluctuation_increment(th, parts, y_ext, s, noise, step, node, dt, dz);
        } else {
            dz.iter_mut().for_each(|v| *v = 0.0);
        }
        Ok(t0.elapsed())
    }

    /// The lowest unphysical particle (global index) of this rank's state `y`, agreed by
    /// every rank, or `None` when every rank's particles are physical: the cheap check of
    /// a trial state (no logarithms). Collective.
    pub fn first_unphysical_of(&self, y: &[f64]) -> Option<Unphysical> {
        let g = &self.geometry;
        let mine =
            crate::integrate::stochastic::first_unphysical(self.local.fluid(), y, g.owned_len());
        if !self.world.any(mine.is_some()) {
            return None;
        }
        // The lowest global index among every rank's unphysical particles.
        let fl = self.local.fluid();
        let lowest = (0..g.owned_len())
            .filter_map(|i| {
                let (x, u) = (y[2 * i], y[2 * i + 1]);
                let t = fl.temperature(x, u);
                (!(x > 0.0 && x < 1.0 && t > 0.0 && t.is_finite()))
                    .then(|| [g.global(i) as f64, x, t])
            })
            .min_by(|a, b| a[0].total_cmp(&b[0]));
        let all = self
            .world
            .all_gather(&lowest.unwrap_or([f64::INFINITY, 0.0, 0.0]));
        let first = all
            .chunks_exact(3)
            .min_by(|a, b| a[0].total_cmp(&b[0]))
            .expect("one rank at least");
        Some(Unphysical {
            particle: first[0] as usize,
            x: first[1],
            temperature: first[2],
        })
    }

    /// `E = sum U + E_st` of the global state whose part on this rank is `y` (its halo
    /// exchanged first): every rank's rows folded in global row order, as the serial model
    /// folds them. Collective; every rank returns the same bits.
    pub fn total_energy(&mut self, y: &[f64]) -> f64 {
        let n = self.geometry.owned_len();
        self.y_ext[..2 * n].copy_from_slice(&y[..2 * n]);
        self.exchange_state();
        let mine: Vec<f64> = self.local.energy_rows(&self.y_ext).concat();
        let b = &self.blocks;
        let mut rows = vec![[0.0; 2]; b.middle() * b.n];
        for (r, part) in self.world.all_gather_varcount(&mine).iter().enumerate() {
            for (id, sum) in b.row_ids(r).into_iter().zip(part.chunks_exact(2)) {
                rows[id] = [sum[0], sum[1]];
            }
        }
        self.local.energy_of_rows(&rows)
    }

    /// Reflects the particles of this rank's trial state `trial` outside `0 < x < 1` back
    /// in as the serial system does (the globally lowest-index such particle next, until
    /// none is left or `most` were made), from the points of the last evaluation: each
    /// step the owner of that particle finds its reflection, every rank applies it to its
    /// own particles. The number made, the same on every rank. Collective.
    pub fn reflect(&mut self, trial: &mut [f64], most: u64) -> u64 {
        let g = &self.geometry;
        let outside = |t: &[f64], i: usize| !(t[2 * i] > 0.0 && t[2 * i] < 1.0);
        // Owned particles outside, by global index.
        let mut pending: std::collections::BTreeMap<usize, usize> = (0..g.owned_len())
            .filter(|&i| outside(trial, i))
            .map(|i| (g.global(i), i))
            .collect();
        let mut made = 0;
        while made < most {
            // The lowest of this rank's queue still outside (an earlier reflection may
            // have moved one back in).
            let mine = loop {
                let Some((&gk, &i)) = pending.first_key_value() else {
                    break None;
                };
                match self.local.reflection(&self.scratch.points, trial, i) {
                    Some(r) => break Some(r),
                    None => {
                        pending.remove(&gk);
                    }
                }
            };
            let mine = mine.map_or([f64::INFINITY, 0.0], |r| [r.global as f64, r.amount]);
            let all = self.world.all_gather(&mine);
            let lowest = all
                .chunks_exact(2)
                .min_by(|a, b| a[0].total_cmp(&b[0]))
                .expect("one rank at least");
            if !lowest[0].is_finite() {
                break;
            }
            let r = crate::physics::fluctuations::Reflection {
                global: lowest[0] as u32,
                amount: lowest[1],
            };
            pending.remove(&(r.global as usize));
            self.local.apply_reflection(&self.scratch.points, trial, &r);
            made += 1;
            // Its own neighbours pushed outside join the queue.
            let lat = *self.local.lattice();
            for o in self.local.graph().weights().offsets() {
                let j = lat.neighbour(r.global as usize, o);
                if let Some(lj) = g.local(j) {
                    if outside(trial, lj) {
                        pending.insert(j, lj);
                    }
                }
            }
        }
        made
    }

    /// The points of `y` and its ghosts in the scratch, their `mu_hat` too: the halo
    /// exchange, the thermodynamics agreed physical by every rank, `mu_hat` and its
    /// exchange. Collective.
    fn points(&mut self, y: &[f64]) -> Result<(), Unphysical> {
        let n = self.geometry.owned_len();
        self.y_ext[..2 * n].copy_from_slice(&y[..2 * n]);
        self.exchange_state();
        let local = self.local.thermo_pass(&self.y_ext, &mut self.scratch);
        if self.world.any(local.is_err()) {
            return Err(self.first_unphysical());
        }
        if self.local.terms().surface_tension {
            self.exchange_mu_hat();
        }
        Ok(())
    }

    /// Fills the ghosts of `y_ext` from their owners, swap by swap.
    fn exchange_state(&mut self) {
        for s in &self.swaps {
            let (send, recv) = (&mut self.send[..2 * s.send.len()], &mut self.recv);
            for (o, &e) in send.chunks_exact_mut(2).zip(&s.send) {
                o.copy_from_slice(&self.y_ext[2 * e as usize..2 * e as usize + 2]);
            }
            let got = &mut recv[..2 * s.recv.len()];
            self.world.send_receive(send, s.to, got, s.from);
            self.y_ext[2 * s.recv.start..2 * s.recv.end].copy_from_slice(got);
        }
    }

    /// Fills the ghosts' `mu_hat` from their owners, as [`Self::exchange_state`].
    fn exchange_mu_hat(&mut self) {
        let pts = &mut self.scratch.points;
        for s in &self.swaps {
            let send = &mut self.send[..s.send.len()];
            for (o, &e) in send.iter_mut().zip(&s.send) {
                *o = pts[e as usize].mu_hat;
            }
            let got = &mut self.recv[..s.recv.len()];
            self.world.send_receive(send, s.to, got, s.from);
            for (p, &v) in pts[s.recv.clone()].iter_mut().zip(got.iter()) {
                p.mu_hat = v;
            }
        }
    }

    /// The heat rows of the baths: every member's `bath_i` gathered, folded in member order
    /// as the serial model sums them (a rank's own share is not the serial sum's prefix).
    fn fold_bath_heats(&self, dy: &mut [f64]) {
        let n2 = self.local.state_len();
        for (b, bath) in self.local.baths().iter().enumerate() {
            if bath.fixed {
                continue;
            }
            let mut mine = Vec::with_capacity(2 * bath.members.len());
            for (&i, &pos) in bath.members.iter().zip(&self.bath_positions[b]) {
                let t = self.scratch.points[i as usize].t;
                mine.extend([pos, bath.rate * (bath.target - t)]);
            }
            let mut all = vec![0.0; self.bath_sizes[b]];
            for part in self.world.all_gather_varcount(&mine) {
                for pv in part.chunks_exact(2) {
                    all[pv[0] as usize] = pv[1];
                }
            }
            let mut heat = 0.0;
            for p in all {
                heat += p;
            }
            dy[n2 + b] = heat;
        }
    }

    /// The lowest unphysical particle (global index) of the state last exchanged, agreed by
    /// every rank: each scans its owned particles. Collective.
    fn first_unphysical(&self) -> Unphysical {
        let g = &self.geometry;
        let (fl, tr) = (self.local.fluid(), self.local.transport());
        let y = &self.y_ext[..2 * g.owned_len()];
        // The lowest global index this rank owns (not its first in local order).
        let mine = (0..g.owned_len())
            .filter_map(|i| {
                let (x, u) = (y[2 * i], y[2 * i + 1]);
                Point::new(fl, tr, x, u)
                    .is_none()
                    .then(|| [g.global(i) as f64, x, fl.temperature(x, u)])
            })
            .min_by(|a, b| a[0].total_cmp(&b[0]));
        let all = self
            .world
            .all_gather(&mine.unwrap_or([f64::INFINITY, 0.0, 0.0]));
        let first = all
            .chunks_exact(3)
            .min_by(|a, b| a[0].total_cmp(&b[0]))
            .expect("one rank at least");
        Unphysical {
            particle: first[0] as usize,
            x: first[1],
            temperature: first[2],
        }
    }
}

/// The halo swaps of rank `rank`'s block `g`: along the middle axis first (pencils only),
/// each of its first and last `row_halo` rows of every owned layer to the neighbour before
/// and after; then along the last axis, its first and last `halo` layers, their ghost
/// rows included, so that the neighbours' corners are filled. Each swap sends what the
/// receiver's ghost piece holds, in its order (the receiver's block spans the same rows,
/// or the same layers, as this one).
fn swaps(blocks: &Blocks, rank: usize, g: &BlockGeometry) -> Vec<Swap> {
    let (nb, nc) = (g.rows.len() as i64, g.layers.len() as i64);
    let (rh, h) = (g.row_halo as i64, g.halo as i64);
    let [rows_before, rows_after, layers_before, layers_after] = g.pieces();
    let mut out = Vec::new();
    if rh > 0 {
        let (prev, next) = blocks.row_neighbours(rank);
        out.push(Swap {
            to: prev,
            send: g.points_of(0..rh, 0..nc),
            from: next,
            recv: rows_after,
        });
        out.push(Swap {
            to: next,
            send: g.points_of(nb - rh..nb, 0..nc),
            from: prev,
            recv: rows_before,
        });
    }
    if h > 0 {
        let (prev, next) = blocks.layer_neighbours(rank);
        out.push(Swap {
            to: prev,
            send: g.points_of(-rh..nb + rh, 0..h),
            from: next,
            recv: layers_after,
        });
        out.push(Swap {
            to: next,
            send: g.points_of(-rh..nb + rh, nc - h..nc),
            from: prev,
            recv: layers_before,
        });
    }
    out
}
