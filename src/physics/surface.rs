//! Surface tension, MODEL.md section 4 (only when `q > 0`).
//!
//! The long-range potential `phi_ij^(ab) = c_ab F(r_ij)`, `c_ab = -q a_ab / integral(F)`,
//! gives, with `c = c_AA - 2 c_AB + c_BB` (negative):
//!
//! ```text
//! mu_hat_i = -(N0 / m0) c * sum_k F(r_ik) (x_i - x_k)
//! E_st     = -(N0^2 c / 4) * sum_i sum_j F(r_ij) (x_i - x_j)^2
//! ```
//!
//! so that `E_st >= 0` and `dE_st/dx_i = m mu_hat_i`.

use crate::physics::kernel::Lucy;
use crate::physics::lattice::Graph;
use crate::physics::reduce::Sum;
use crate::physics::thermo::Fluid;

/// `-(N0 / m0) c` for intensity `q`: the factor of `sum_k F_ik (x_i - x_k)` in `mu_hat_i`.
pub fn mu_hat_coefficient(fluid: &Fluid, kernel: &Lucy, q: f64) -> f64 {
    // c_ab = -q a_ab / integral(F), c = c_AA - 2 c_AB + c_BB.
    let a = fluid.a();
    let (a_aa, a_bb, a_ab) = (
        a * (1.0 - fluid.delta()),
        a * (1.0 + fluid.delta()),
        a * (1.0 - fluid.alpha()),
    );
    let c = -q * (a_aa - 2.0 * a_ab + a_bb) / kernel.integral_f();
    -fluid.n_mol() * c
}

/// `mu_hat_i = coef * sum_k F_ik (x_i - x_k)` for row `i` of `graph`, from the interleaved
/// state `y` (of every point the graph's neighbours index; the graph's own particles come
/// first), summed in neighbour order.
#[inline(always)]
pub fn mu_hat(graph: &Graph, coef: f64, y: &[f64], i: usize) -> f64 {
    let xi = y[2 * i];
    let mut acc = 0.0;
    for (&j, &f) in graph.neighbours(i).iter().zip(graph.f()) {
        acc += f * (xi - y[2 * j as usize]);
    }
    coef * acc
}

/// `E_st = -(N0^2 c / 4) sum_i sum_j F_ij (x_i - x_j)^2 = (N0 coef / 4) sum ...` at `y`,
/// `i` over the graph's rows, which are the first points of `y`.
pub fn surface_energy(graph: &Graph, n_mol: f64, coef: f64, y: &[f64]) -> f64 {
    let mut sum = Sum::default();
    for i in 0..graph.len() {
        let xi = y[2 * i];
        let mut row = 0.0;
        for (&j, &f) in graph.neighbours(i).iter().zip(graph.f()) {
            let d = xi - y[2 * j as usize];
            row += f * d * d;
        }
        sum.add(row);
    }
    // -(N0^2 c / 4) = N0 * mu_hat_coef / 4.
    0.25 * n_mol * coef * sum.value()
}
