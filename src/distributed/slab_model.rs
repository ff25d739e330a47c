//! The model of one rank's slab, its halo exchanges, and the agreement of all ranks on
//! whether a state is physical.

use crate::error::{DistributedProblem, Unphysical};
use crate::io::snapshot::Fields;
use crate::newton::jacobian::{JacScratch, Stencil};
use crate::parallel::comm::World;
use crate::parallel::slabs::Slabs;
use crate::physics::lattice::{OffsetWeights, SlabGeometry};
use crate::physics::model::{Model, Point, Scratch};
use crate::physics::observe::{LayerSum, Observables};
use crate::physics::Params;

/// Values one evaluation of `dy/dt` sends to each neighbouring rank.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct HaloVolume {
    /// `x, U` values of the state's halo.
    pub state: usize,
    /// `mu_hat` values of the second exchange (0 without surface tension).
    pub mu_hat: usize,
}

/// One rank's part of the discrete system: its slab's model between ghost layers, the
/// halo buffers, and the world it exchanges them over.
#[derive(Debug)]
pub struct SlabModel<'w> {
    world: &'w World,
    slabs: Slabs,
    geometry: SlabGeometry,
    local: Model,
    scratch: Scratch,
    /// The extended state `[ghosts | owned | ghosts]`, interleaved.
    y_ext: Vec<f64>,
    /// `mu_hat` of `halo` layers, sent and received.
    mu_send: Vec<f64>,
    mu_recv: Vec<f64>,
    /// Per bath: the position in its global member list of each owned member.
    bath_positions: Vec<Vec<f64>>,
    /// Per bath: its global member count.
    bath_sizes: Vec<usize>,
}

impl<'w> SlabModel<'w> {
    /// This rank's part of the physics `p` split over the ranks of `world`; refused when a
    /// rank would own fewer layers than the kernel's halo.
    pub fn new(world: &'w World, p: &Params) -> Result<Self, DistributedProblem> {
        let (ranks, lat) = (world.size(), p.lattice);
        let halo = OffsetWeights::new(&lat, &p.kernel).halo(lat.dim);
        let slabs = Slabs::of_lattice(lat.n, lat.dim, ranks);
        if ranks > lat.n || slabs.thinnest() < halo {
            return Err(DistributedProblem::ThinSlab {
                ranks,
                side: lat.n,
                halo,
                max_ranks: lat.n / halo.max(1),
            });
        }
        let geometry = SlabGeometry::of(&slabs, world.rank(), halo);
        let local = Model::slab(p, geometry.clone());
        let owned = &geometry.owned;
        let bath_positions = p
            .baths
            .iter()
            .map(|b| {
                (b.members.iter().enumerate())
                    .filter(|(_, &i)| owned.contains(&(i as usize)))
                    .map(|(m, _)| m as f64)
                    .collect()
            })
            .collect();
        let halo_len = halo * geometry.layer_len;
        Ok(SlabModel {
            world,
            slabs,
            scratch: local.scratch(),
            y_ext: vec![0.0; 2 * geometry.extended_len()],
            mu_send: vec![0.0; halo_len],
            mu_recv: vec![0.0; halo_len],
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

    /// The split of the lattice among the ranks.
    pub fn slabs(&self) -> &Slabs {
        &self.slabs
    }

    /// This rank's owned particles and ghost layers.
    pub fn geometry(&self) -> &SlabGeometry {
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

    /// What each evaluation sends to each of the two neighbouring ranks.
    pub fn halo_volume(&self) -> HaloVolume {
        let layer = self.geometry.halo * self.geometry.layer_len;
        HaloVolume {
            state: 2 * layer,
            mu_hat: if self.local.terms().surface_tension {
                layer
            } else {
                0
            },
        }
    }

    /// This rank's part of the global state `y` (the serial layout): its particles' values
    /// and every bath's heat.
    pub fn slab_of(&self, y: &[f64]) -> Vec<f64> {
        let o = &self.geometry.owned;
        let mut v = y[2 * o.start..2 * o.end].to_vec();
        v.extend_from_slice(&y[2 * self.local.lattice().len()..]);
        v
    }

    /// The global state (the serial layout) on rank 0, from every rank's `y`; `None` on
    /// the others. Collective.
    pub fn gather(&self, y: &[f64]) -> Option<Vec<f64>> {
        let n2 = self.local.state_len();
        let mut all = self.world.gather(&y[..n2], 0)?;
        all.extend_from_slice(&y[n2..]);
        Some(all)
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
        let all = self.world.gather(&mine, 0);
        let st = self.local.terms().surface_tension;
        Ok(all.map(|v| Fields::new(*self.local.lattice(), st, v)))
    }

    /// This rank's share of [`SlabModel::fields`]: the global index of its first particle
    /// and its particles' channels, particle-major (for a snapshot each rank writes at its
    /// offset). Collective; every rank returns the same result.
    pub fn own_fields(&mut self, y: &[f64]) -> Result<(usize, Vec<f64>), Unphysical> {
        self.points(y)?;
        let (off, n) = (self.geometry.offset(), self.geometry.owned.len());
        let st = self.local.terms().surface_tension;
        let pts = &self.scratch.points[off..off + n];
        let mine = Fields::values(self.local.fluid(), st, &y[..2 * n], pts);
        Ok((self.geometry.owned.start, mine))
    }

    /// The [`Observables`] of the global state whose part on this rank is `y`: every
    /// rank's per-layer sums folded in layer order, as the serial model folds them (the
    /// same bits for any number of ranks). Collective; every rank returns the same result.
    pub fn observe(&mut self, y: &[f64]) -> Result<Observables, Unphysical> {
        self.points(y)?;
        let sums = self.local.layer_sums(&self.y_ext, &self.scratch);
        let flat: Vec<f64> = sums.layers.iter().flatten().copied().collect();
        let all: Vec<f64> = self.world.all_gather_varcount(&flat).concat();
        let layers: Vec<LayerSum> = all
            .chunks_exact(7)
            .map(|c| c.try_into().expect("7 sums per layer"))
            .collect();
        let every = self.world.all_gather(&sums.lows);
        let mut lows = [f64::INFINITY; 8];
        for rank in every.chunks_exact(8) {
            for (lo, &v) in lows.iter_mut().zip(rank) {
                *lo = lo.min(v);
            }
        }
        Ok(Observables::fold(&self.local, &layers, &lows))
    }

    /// The points of `y` and its ghosts in the scratch, their `mu_hat` too: the halo
    /// exchange, the thermodynamics agreed physical by every rank, `mu_hat` and its
    /// exchange. Collective.
    fn points(&mut self, y: &[f64]) -> Result<(), Unphysical> {
        let off = self.geometry.offset();
        let n = self.geometry.owned.len();
        self.y_ext[2 * off..2 * (off + n)].copy_from_slice(&y[..2 * n]);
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

    /// Fills the ghost layers of `y_ext` from the neighbouring ranks: my first `halo`
    /// layers to the previous rank (its upper ghosts), my last to the next (its lower).
    fn exchange_state(&mut self) {
        let g = &self.geometry;
        let (prev, next) = self.slabs.neighbours(self.world.rank());
        let len = 2 * g.halo * g.layer_len;
        if len == 0 {
            return;
        }
        let (off, n) = (2 * g.offset(), 2 * g.owned.len());
        // Lower ghosts | owned | upper ghosts.
        let (lower, rest) = self.y_ext.split_at_mut(off);
        let (owned, upper) = rest.split_at_mut(n);
        self.world.send_receive(&owned[..len], prev, upper, next);
        self.world
            .send_receive(&owned[n - len..], next, lower, prev);
    }

    /// Fills the ghosts' `mu_hat` from the neighbouring ranks, as [`Self::exchange_state`].
    fn exchange_mu_hat(&mut self) {
        let g = &self.geometry;
        let (prev, next) = self.slabs.neighbours(self.world.rank());
        let len = g.halo * g.layer_len;
        if len == 0 {
            return;
        }
        let (off, n) = (g.offset(), g.owned.len());
        let pts = &mut self.scratch.points;
        pack(&pts[off..off + len], &mut self.mu_send);
        self.world
            .send_receive(&self.mu_send, prev, &mut self.mu_recv, next);
        unpack(&self.mu_recv, &mut pts[off + n..off + n + len]);
        pack(&pts[off + n - len..off + n], &mut self.mu_send);
        self.world
            .send_receive(&self.mu_send, next, &mut self.mu_recv, prev);
        unpack(&self.mu_recv, &mut pts[..len]);
    }

    /// The heat rows of the baths: every member's `bath_i` gathered, folded in member order
    /// as the serial model sums them (a rank's own share is not the serial sum's prefix).
    fn fold_bath_heats(&self, dy: &mut [f64]) {
        let n2 = self.local.state_len();
        let off = self.geometry.offset();
        for (b, bath) in self.local.baths().iter().enumerate() {
            if bath.fixed {
                continue;
            }
            let mut mine = Vec::with_capacity(2 * bath.members.len());
            for (&i, &pos) in bath.members.iter().zip(&self.bath_positions[b]) {
                let t = self.scratch.points[off + i as usize].t;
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
        let y = &self.y_ext[2 * g.offset()..2 * (g.offset() + g.owned.len())];
        let mine = (0..g.owned.len()).find_map(|i| {
            let (x, u) = (y[2 * i], y[2 * i + 1]);
            Point::new(fl, tr, x, u)
                .is_none()
                .then(|| [(g.owned.start + i) as f64, x, fl.temperature(x, u)])
        });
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

fn pack(points: &[Point], out: &mut [f64]) {
    for (o, p) in out.iter_mut().zip(points) {
        *o = p.mu_hat;
    }
}

fn unpack(values: &[f64], points: &mut [Point]) {
    for (p, &v) in points.iter_mut().zip(values) {
        p.mu_hat = v;
    }
}
