//! Interfaces and domains of the mass-fraction field (issue 13, coarsening observables).
//!
//! Below the critical temperature the coexisting mass fractions at `T` are
//! `x_d = 1 - x_l < 1/2 < x_l` for every `alpha` and `delta` (see
//! [`Fluid::coexistence`]), so the field splits at `x = 1/2` into A-rich and B-rich
//! particles whatever the fluid:
//!
//! - **Interface density**: the fraction of particles whose `x` lies in the middle half of
//!   the miscibility gap at the mean temperature, `|x - 1/2| < (x_l - x_d) / 4`. A margin
//!   is needed: a bulk phase sits at its coexistence value only up to its noise and the
//!   Gibbs-Thomson shift of a curved domain, so "strictly between `x_d` and `x_l`" would
//!   count about half of every bulk phase as interface. With the middle half, a particle
//!   counts once it is a quarter of the gap away from both bulk values. The density
//!   times the volume is the interface area times a width of order the kernel radius, so
//!   for domains of size `L` it falls as `1 / L`.
//! - **Domains**: the number of connected A-rich clusters (`x > 1/2`), nearest lattice
//!   neighbours connected (4 in 2D, 6 in 3D) across the periodic boundaries: a stripe
//!   that wraps around the box is one domain, and so is a disk cut by the boundary.
//!
//! Both are `None` at or above the critical temperature (no gap, no phases).

use crate::physics::lattice::Lattice;
use crate::physics::structure::{structure_factor, Moments, StructureFactor};
use crate::physics::thermo::Fluid;

/// The coarsening observables of one state, as the trace writes them.
#[derive(Clone, Debug, PartialEq)]
pub struct Coarsening {
    /// The radially averaged structure factor and its moments (`None` for a uniform
    /// field).
    pub structure: StructureFactor,
    /// [`interface_density`] at the mean temperature.
    pub interface_density: Option<f64>,
    /// [`count_domains`], when the mean temperature is below the critical one.
    pub domains: Option<usize>,
}

impl Coarsening {
    /// The observables of the field `x` (one mass fraction per particle of `lattice`) at
    /// the mean temperature `t_mean`.
    pub fn of(lattice: &Lattice, fluid: &Fluid, x: &[f64], t_mean: f64) -> Coarsening {
        let gap = fluid.coexistence(t_mean);
        Coarsening {
            structure: structure_factor(lattice, x),
            interface_density: gap.and_then(|g| in_gap(g, x)),
            domains: gap.map(|_| count_domains(lattice, x)),
        }
    }

    /// The moments `k1`, `k2` of `S(k)`.
    pub fn moments(&self) -> Option<Moments> {
        self.structure.moments
    }
}

/// The fraction of the particles whose `x` lies in the middle half of the miscibility gap
/// at temperature `t` (`|x - 1/2| < (x_l - x_d) / 4`); `None` at or above `T_c`, or for
/// no particles.
pub fn interface_density(fluid: &Fluid, x: &[f64], t: f64) -> Option<f64> {
    in_gap(fluid.coexistence(t)?, x)
}

/// The fraction of `x` in the middle half of the gap `(x_d, x_l)`; `None` for no `x`.
fn in_gap((xd, xl): (f64, f64), x: &[f64]) -> Option<f64> {
    if x.is_empty() {
        return None;
    }
    let half_width = 0.25 * (xl - xd);
    let inside = x.iter().filter(|&&v| (v - 0.5).abs() < half_width).count();
    Some(inside as f64 / x.len() as f64)
}

/// The number of connected A-rich clusters (`x > 1/2`) of the field `x` on the periodic
/// `lattice`, nearest neighbours along each axis connected. `x.len()` must be
/// `lattice.len()`.
pub fn count_domains(lattice: &Lattice, x: &[f64]) -> usize {
    let len = lattice.len();
    assert_eq!(x.len(), len, "one mass fraction per particle");
    let rich: Vec<bool> = x.iter().map(|&v| v > 0.5).collect();
    let mut parent: Vec<usize> = (0..len).collect();
    let n = lattice.n;
    for j in 0..len {
        if !rich[j] {
            continue;
        }
        // The neighbour one step up each axis, wrapped: every bond once.
        for d in 0..lattice.dim {
            let stride = n.pow(d as u32);
            let c = (j / stride) % n;
            let up = if c + 1 == n {
                j - c * stride
            } else {
                j + stride
            };
            if rich[up] {
                union(&mut parent, j, up);
            }
        }
    }
    (0..len)
        .filter(|&j| rich[j] && find(&mut parent, j) == j)
        .count()
}

fn find(parent: &mut [usize], mut j: usize) -> usize {
    while parent[j] != j {
        parent[j] = parent[parent[j]]; // path halving
        j = parent[j];
    }
    j
}

fn union(parent: &mut [usize], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // The smaller index is the root: the labels do not depend on the visiting order.
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi] = lo;
    }
}
