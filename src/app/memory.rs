//! The memory a run will need, estimated from the scene alone before anything is
//! allocated, and the refusal of a scene that cannot fit in this machine.
//!
//! The estimate adds up the large arrays a run holds for its solver choice, per particle:
//! the state and right-hand side, the per-particle scratch, the neighbour graph, the
//! integrator's vectors, and the Newton systems' storage. It leaves out what is small or
//! hard to predict (fill of an LU beyond the matrix itself, allocator slack), so it is a
//! lower bound: a scene refused by it cannot run here, whatever else happens.

use crate::error::{Error, Refusal};
use crate::scene::{LinearSpec, Method, ValidScene};

/// Bytes of one unknown pair `(x_i, U_i)` in one vector.
const PAIR: u64 = 16;

/// What a scene needs, by part.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryEstimate {
    /// Particles.
    pub particles: u64,
    /// Neighbours per particle within `h`.
    pub neighbours: u64,
    /// The model: state, right-hand side, per-particle scratch, neighbour graph.
    pub model_bytes: u64,
    /// The integrator's vectors (RK4 stages; CVODE or IDA history and work vectors; GMRES's
    /// Krylov basis; the stability estimate's power iteration).
    pub integrator_bytes: u64,
    /// The Newton systems: the assembled Jacobian and (at least) as much again for its LU,
    /// the FFT preconditioner's transforms, or a dense matrix.
    pub newton_bytes: u64,
    /// The sum: a lower bound of the run's peak memory.
    pub total_bytes: u64,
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

impl MemoryEstimate {
    /// The estimate for `scene` with its solver settings.
    pub fn of(scene: &ValidScene) -> Self {
        let s = scene.scene();
        let (dim, n) = (s.lattice.dim, s.lattice.particles_per_side as u64);
        let particles = n.pow(dim as u32);
        let neighbours = offsets_within(dim, n, s.lattice.overlap);
        // y, dy, one 64-byte Point each, a u32 per neighbour.
        let model = 2 * PAIR + 64 + 4 * neighbours;
        // The power iteration of the stability estimate holds four vectors.
        let power = 4 * PAIR;
        let sv = &s.solver;
        let cvode = (sv.max_order as u64 + 1 + 8) * PAIR;
        let slots = 1 + if s.surface_tension > 0.0 {
            offsets_within(dim, n, 2.0 * s.lattice.overlap)
        } else {
            neighbours
        };
        // A 2x2 block per slot: 4 values (f64) and 4 row indices (u32); the LU at least as
        // large again.
        let assembled = 2 * 4 * slots * 12;
        let (integrator, newton) = match sv.method {
            Method::Rk4 => (5 * PAIR, 0),
            Method::Ida => (cvode, assembled),
            Method::Cvode => match sv.linear {
                LinearSpec::GmresFft | LinearSpec::Auto => {
                    // Krylov basis; the transform's complex buffer and its work copy.
                    (cvode + (sv.krylov_dim as u64 + 1) * PAIR, 2 * PAIR)
                }
                LinearSpec::Gmres => (cvode + (sv.krylov_dim as u64 + 1) * PAIR, assembled),
                LinearSpec::Faer => (cvode, assembled),
                // The dense Newton matrix: (2N)^2 reals, per particle 4 N f64.
                LinearSpec::Dense => (cvode, 4 * particles * 8),
            },
        };
        let per = model + power + integrator + newton;
        MemoryEstimate {
            particles,
            neighbours,
            model_bytes: model * particles,
            integrator_bytes: (power + integrator) * particles,
            newton_bytes: newton * particles,
            total_bytes: per.saturating_mul(particles),
        }
    }

    /// Refuses the scene when even this lower bound exceeds the memory the machine has
    /// available (`MemAvailable` of `/proc/meminfo`; nothing is refused where it cannot be
    /// read).
    pub fn refuse_if_too_big(&self) -> Result<(), Error> {
        self.refuse_if_too_big_for(1)
    }

    /// As [`MemoryEstimate::refuse_if_too_big`] for `ranks_here` ranks of a distributed run
    /// on this machine, each of which holds the whole model and state today.
    pub fn refuse_if_too_big_for(&self, ranks_here: usize) -> Result<(), Error> {
        let needs = self.total_bytes.saturating_mul(ranks_here.max(1) as u64);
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
}
