//! The time per step of a distributed run on a cluster, projected from what a run on this
//! machine measured and a stated network model.
//!
//! A measured run gives, per CVODE step and per rank, the counts and volumes of every kind
//! of exchange (`demix::parallel::comm::Traffic` divided by the steps) and the compute
//! time per particle. Each is scaled to a lattice of side `n` on `P` ranks by the geometry
//! of the decomposition:
//!
//! - **halos**: a slab has two faces of `w` layers whatever `P`, so the values per rank
//!   scale as `n^(D-1)` and the messages per step stay as measured; pencils (a
//!   `p1 x p2` grid of ranks over the last two axes) have four faces of `n^(D-1) / p`
//!   each;
//! - **transposes** (the distributed FFT): each sends `(P - 1) / P` of the rank's share,
//!   so the volume per rank scales as `(N / P) (P - 1) / P`; a slab needs one
//!   all-to-all among all `P` ranks per transpose, pencils two, among `p1` and `p2` ranks;
//! - **reductions** (an all-gather of a few values each): latency-bound, `ceil(log2 P)`
//!   message latencies each;
//! - **gathered state**: what the all-gathers carry beyond a few values (per-layer
//!   observables at outputs; runs before the set-up was distributed gathered the whole
//!   state on every rank) is received by every rank from all the others: per step `g N`
//!   values, `g` from the measured run;
//! - **compute**: the one-rank time per particle per step times `N / P` (the work is
//!   per particle).
//!
//! The parts are added, not overlapped: the projection is the time of a step in which no
//! exchange hides behind computation. A slab decomposition needs at least `w` layers per
//! rank (the halo must come from one neighbour), so it stops at `P = n / w`; past that the
//! projection is of the pencils a run then takes (up to `P = (n / w)^2`).

use demix::parallel::blocks::Blocks;

/// A network: the latency of one message and the bandwidth of one rank's link.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Network {
    /// Seconds from send to receive of an empty message.
    pub latency_s: f64,
    /// Bytes per second one rank can send.
    pub bandwidth: f64,
    /// What the numbers stand for.
    pub name: &'static str,
}

impl Network {
    /// A 100 Gb/s InfiniBand-class fabric (HDR): 1.5 microseconds, 12.5 GB/s per rank.
    pub const HDR_100: Network = Network {
        latency_s: 1.5e-6,
        bandwidth: 12.5e9,
        name: "100 Gb/s InfiniBand-class: 1.5 us latency, 12.5 GB/s per rank (one rank per node, computing at one core of this machine)",
    };

    /// Seconds to send `messages` messages carrying `values` f64 values in all.
    fn time(&self, messages: f64, values: f64) -> f64 {
        messages * self.latency_s + 8.0 * values / self.bandwidth
    }
}

/// Per step and per rank, what a measured distributed run did.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct PerStep {
    /// Dimension of the lattice.
    pub dim: usize,
    /// Its side.
    pub side: usize,
    /// Ranks of the measured run (at least 2, so that transposes were measured).
    pub ranks: usize,
    /// Halo layers `w`.
    pub halo_layers: usize,
    /// Halo messages per step per rank.
    pub halo_messages: f64,
    /// Halo values per step per rank.
    pub halo_values: f64,
    /// Transposes per step.
    pub transposes: f64,
    /// Values sent to other ranks in transposes, per step per rank.
    pub transpose_values: f64,
    /// Reductions (all-gathers) per step.
    pub reductions: f64,
    /// Values a rank contributed to all-gathers, per step.
    pub all_gather_values: f64,
    /// Compute seconds per particle per step, from the one-rank run.
    pub compute_s_per_particle: f64,
}

/// How the lattice is cut.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cut {
    /// Slabs of layers along the last axis (implemented).
    Slabs,
    /// A `p1 x p2` grid over the last two axes (projected only).
    Pencils {
        /// Ranks along the second-to-last axis.
        p1: usize,
        /// Ranks along the last axis.
        p2: usize,
    },
}

/// The projected time of one step of a run of side `side` on `ranks` ranks.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Projection {
    /// Lattice side.
    pub side: usize,
    /// Ranks.
    pub ranks: usize,
    /// The decomposition projected.
    pub cut: Cut,
    /// Compute seconds.
    pub compute_s: f64,
    /// Halo seconds.
    pub halo_s: f64,
    /// Transpose seconds.
    pub transpose_s: f64,
    /// Reduction seconds (latency).
    pub reduction_s: f64,
    /// Seconds receiving the gathered state.
    pub gather_s: f64,
}

impl Projection {
    /// Seconds per step: the parts added.
    pub fn total_s(&self) -> f64 {
        self.compute_s + self.halo_s + self.transpose_s + self.reduction_s + self.gather_s
    }

    /// The part that costs most after compute, by name.
    pub fn limit(&self) -> &'static str {
        let parts = [
            (self.halo_s, "halo exchanges"),
            (self.transpose_s, "the transposes' all-to-all"),
            (self.reduction_s, "the reductions' latency"),
            (self.gather_s, "the preconditioner set-up's gathered state"),
        ];
        parts
            .iter()
            .fold(
                (f64::NEG_INFINITY, ""),
                |a, &(t, n)| if t > a.0 { (t, n) } else { a },
            )
            .1
    }

    /// Communication over the total.
    pub fn communication_fraction(&self) -> f64 {
        1.0 - self.compute_s / self.total_s()
    }
}

/// The most ranks a slab cut of side `side` with `halo_layers` allows.
pub fn slab_limit(side: usize, halo_layers: usize) -> usize {
    side / halo_layers.max(1)
}

/// The pencil grid of `ranks` ranks closest to square (`p1 <= p2`, `p1 p2 = ranks`).
pub fn pencil_grid(ranks: usize) -> (usize, usize) {
    let mut p1 = (ranks as f64).sqrt() as usize;
    while p1 > 1 && !ranks.is_multiple_of(p1) {
        p1 -= 1;
    }
    (p1.max(1), ranks / p1.max(1))
}

/// The time of a step of side `side` on `ranks` ranks over `net`, from `m`: on the cut a
/// run takes ([`Blocks::choose`]: slabs while they fit, pencils past that), or for a rank
/// count no cut allows, the pencil grid nearest to square ([`pencil_grid`]).
pub fn project(m: &PerStep, net: &Network, side: usize, ranks: usize) -> Projection {
    let d = m.dim as i32;
    let particles = (side as f64).powi(d);
    let measured_particles = (m.side as f64).powi(d);
    let p = ranks as f64;
    // Transpose values per step per rank: c (N / P) (P - 1) / P, c from the measured run.
    let pm = m.ranks as f64;
    let c = m.transpose_values / ((measured_particles / pm) * (pm - 1.0) / pm);
    let share = particles / p;
    let face = (side as f64 / m.side as f64).powi(d - 1);
    let cut = match Blocks::choose(side, m.dim, ranks, m.halo_layers) {
        Some(b) if !b.is_pencils() => Cut::Slabs,
        Some(b) => Cut::Pencils {
            p1: b.rows,
            p2: b.layers,
        },
        None => {
            let (p1, p2) = pencil_grid(ranks);
            Cut::Pencils { p1, p2 }
        }
    };
    let (halo_s, transpose_s) = match cut {
        Cut::Slabs => (
            net.time(m.halo_messages, m.halo_values * face),
            net.time(m.transposes * (p - 1.0), c * share * (p - 1.0) / p),
        ),
        Cut::Pencils { p1, p2 } => {
            let (a, b) = (p1 as f64, p2 as f64);
            // Four faces, each 1/p2 (the ghost rows of every layer) or 1/p1 (the ghost
            // layers) of a slab's, the ghost layers wider by the ghost rows (the corners:
            // 2 w / n of a slab's face); twice the messages.
            let corners = 2.0 * m.halo_layers as f64 / side as f64;
            let values = m.halo_values * face * (1.0 / a + 1.0 / b + corners);
            let halo = net.time(2.0 * m.halo_messages, values);
            // Two all-to-alls per transpose, among p1 and among p2 ranks.
            let vol = c * share * ((a - 1.0) / a + (b - 1.0) / b);
            (halo, net.time(m.transposes * (a + b - 2.0), vol))
        }
    };
    Projection {
        side,
        ranks,
        cut,
        compute_s: m.compute_s_per_particle * share,
        halo_s,
        transpose_s,
        reduction_s: m.reductions * net.latency_s * p.log2().ceil(),
        // Every rank receives every rank's part: g N values, g = values sent per rank per
        // particle of its share in the measured run.
        gather_s: net.time(
            0.0,
            m.all_gather_values * pm / measured_particles * particles,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measured() -> PerStep {
        PerStep {
            dim: 3,
            side: 32,
            ranks: 2,
            halo_layers: 2,
            halo_messages: 12.0,
            halo_values: 12.0 * 2.0 * 32.0 * 32.0 * 2.0,
            transposes: 6.0,
            // Each transpose sends half of a rank's 32^3 / 2 complex values (2 each).
            transpose_values: 6.0 * 0.5 * 16384.0 * 2.0,
            reductions: 40.0,
            all_gather_values: 0.0,
            compute_s_per_particle: 1e-6,
        }
    }

    #[test]
    fn the_measured_run_projects_onto_itself() {
        let m = measured();
        let net = Network::HDR_100;
        let p = project(&m, &net, 32, 2);
        assert_eq!(p.cut, Cut::Slabs);
        assert!((p.compute_s - 1e-6 * 16384.0).abs() < 1e-15);
        let halo = 12.0 * 1.5e-6 + 8.0 * m.halo_values / 12.5e9;
        assert!((p.halo_s - halo).abs() < 1e-15 * halo.max(1.0));
        let tr = 6.0 * 1.5e-6 + 8.0 * m.transpose_values / 12.5e9;
        assert!((p.transpose_s - tr).abs() < 1e-12 * tr);
        assert!((p.reduction_s - 40.0 * 1.5e-6).abs() < 1e-18);
    }

    /// No latency and one f64 value per second: a projected time is a value count.
    fn unit_network() -> Network {
        Network {
            latency_s: 0.0,
            bandwidth: 8.0,
            name: "one value per second",
        }
    }

    #[test]
    fn volumes_scale_with_the_geometry() {
        let m = measured();
        let net = unit_network();
        // Twice the side on 8 ranks: faces 4x, transpose share (N/P)(P-1)/P.
        let p = project(&m, &net, 64, 8);
        assert_eq!(p.cut, Cut::Slabs);
        assert!((p.halo_s - 4.0 * m.halo_values).abs() < 1e-9);
        let c = m.transpose_values / (16384.0 * 0.5);
        let want = c * (262144.0 / 8.0) * (7.0 / 8.0);
        assert!((p.transpose_s - want).abs() < 1e-6 * want);
    }

    #[test]
    fn a_gathered_state_is_received_whole_by_every_rank() {
        let mut m = measured();
        // One value per particle of a rank's share per step: N values received per step.
        m.all_gather_values = 16384.0;
        let net = unit_network();
        for (side, ranks) in [(32, 2), (64, 8), (64, 64)] {
            let p = project(&m, &net, side, ranks);
            assert!((p.gather_s - (side as f64).powi(3)).abs() < 1e-6);
        }
    }

    #[test]
    fn the_pencil_halo_is_what_the_blocks_swap() {
        use demix::physics::lattice::BlockGeometry;
        let m = measured();
        let net = unit_network();
        // The measured run's swaps: two faces of 2 x 32^2 points per evaluation.
        let slab = BlockGeometry::of(&Blocks::slabs(32, 3, 2), 0, 2);
        let slab_points: usize = slab.pieces().iter().map(|r| r.len()).sum();
        assert_eq!(slab_points, 2 * 2 * 32 * 32);
        for (side, ranks, grid) in [(256, 512, (16, 32)), (64, 64, (8, 8))] {
            let p = project(&m, &net, side, ranks);
            assert_eq!(
                p.cut,
                Cut::Pencils {
                    p1: grid.0,
                    p2: grid.1
                }
            );
            let b = Blocks::choose(side, 3, ranks, 2).expect("a cut");
            let g = BlockGeometry::of(&b, 0, 2);
            let points: usize = g.pieces().iter().map(|r| r.len()).sum();
            let want = m.halo_values * points as f64 / slab_points as f64;
            assert!((p.halo_s - want).abs() < 1e-9 * want, "{side} on {ranks}");
        }
    }

    #[test]
    fn past_the_slab_limit_the_projection_is_of_pencils() {
        assert_eq!(slab_limit(256, 2), 128);
        assert_eq!(pencil_grid(512), (16, 32));
        assert_eq!(pencil_grid(64), (8, 8));
        assert_eq!(pencil_grid(7), (1, 7));
        let p = project(&measured(), &Network::HDR_100, 256, 512);
        assert_eq!(p.cut, Cut::Pencils { p1: 16, p2: 32 });
        assert!(p.total_s() > p.compute_s);
        assert!(p.communication_fraction() > 0.0 && p.communication_fraction() < 1.0);
        assert!(!p.limit().is_empty());
    }
}
