//! The invariants and extremes of a state: total energy `E = sum_i U_i + E_st`, total
//! entropy `S = sum_i S(x_i, U_i)`, mass `sum_i x_i`, and the entropy production
//! `dS/dt = (1/2) sum over ordered pairs (J XJ + Q XQ)` (MODEL.md sections 3-5), summed
//! with compensation so that they are reported to better than their drift.
//!
//! Each sum is taken per lattice row (the `n` particles along the first axis, which no
//! distributed run cuts), each row's particles in index order, then the rows' partial
//! sums are folded in global row order ([`RowSums`], [`Observables::fold`]): a rank
//! computes its block's rows, and the fold of every rank's rows gives the same bits
//! whatever the number of ranks and the cut, the serial model's included.

use crate::error::Unphysical;
use crate::physics::lattice::Graph;
use crate::physics::model::{by_terms, Model, Scratch};
use crate::physics::pair::{pair_flux, Point};
use crate::physics::reduce::Sum;
use rayon::prelude::*;

/// The invariants and extremes of one state (MODEL.md sections 3-5).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Observables {
    /// Total entropy `sum_i S(x_i, U_i)`.
    pub entropy: f64,
    /// Total energy `sum_i U_i + E_st`.
    pub energy: f64,
    /// `sum_i U_i`.
    pub internal_energy: f64,
    /// `E_st`.
    pub surface_energy: f64,
    /// `sum_i |U_i| + E_st`: the scale relative to which energy drift is measured.
    pub energy_scale: f64,
    /// `sum_i x_i`.
    pub mass_a: f64,
    /// Mean temperature.
    pub t_mean: f64,
    /// Lowest temperature.
    pub t_min: f64,
    /// Highest temperature.
    pub t_max: f64,
    /// Lowest mass fraction.
    pub x_min: f64,
    /// Highest mass fraction.
    pub x_max: f64,
    /// Lowest `mu`.
    pub mu_min: f64,
    /// Highest `mu`.
    pub mu_max: f64,
    /// Lowest `mu + mu_hat`.
    pub mu_total_min: f64,
    /// Highest `mu + mu_hat`.
    pub mu_total_max: f64,
    /// `dS/dt`.
    pub entropy_production: f64,
}

/// The sums of [`Observables`] over one row of particles, in [`RowSums::NAMES`] order.
pub type RowSum = [f64; 7];

/// The per-row partial sums and the extremes of a model's particles: what a rank
/// contributes to the [`Observables`] of the whole lattice.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RowSums {
    /// One entry per owned row, in the model's local order.
    pub rows: Vec<RowSum>,
    /// `[T_min, -T_max, x_min, -x_max, mu_min, -mu_max, (mu + mu_hat)_min,
    /// -(mu + mu_hat)_max]`: each the smallest over the particles.
    pub lows: [f64; 8],
}

impl RowSums {
    /// What each row entry holds: `sum U`, `sum |U|`, `sum S`, `sum x`, `sum T`,
    /// `sum_i sum_j F_ij (x_i - x_j)^2` (each row in graph order), and
    /// `sum over ordered pairs (J XJ + Q XQ)`.
    pub const NAMES: [&'static str; 7] = ["U", "|U|", "S", "x", "T", "F dx^2", "J XJ + Q XQ"];
}

/// `dS/dt = (1/2) sum over ordered pairs (J XJ + Q XQ)` of the points, each row summed in
/// graph order and the rows with compensation.
fn production<const ST: bool, const SR: bool>(g: &Graph, points: &[Point]) -> f64 {
    let mut sum = Sum::default();
    for i in 0..g.len() {
        let pi = &points[i];
        let mut row = 0.0;
        for (&j, &k) in g.neighbours(i).iter().zip(g.k()) {
            let pj = &points[j as usize];
            let pf = pair_flux::<ST, SR>(pi, pj, k);
            row += pf.j * pf.xj + pf.q * pf.xq;
        }
        sum.add(row);
    }
    0.5 * sum.value()
}

/// The [`RowSums`] of the model's particles (`y` and `pts` hold every point it reads).
fn row_sums<const ST: bool, const SR: bool>(m: &Model, y: &[f64], pts: &[Point]) -> RowSums {
    let (g, f) = (m.graph(), m.fluid());
    let geo = m.geometry();
    // Each row by the same sequential code on whichever thread (the same bits for any
    // number of threads); the lowest values are minima, exact in any order.
    let per_row: Vec<(RowSum, [f64; 8])> = (0..geo.owned_rows())
        .into_par_iter()
        .map(|l| {
            let mut lows = [f64::INFINITY; 8];
            let mut sums = [Sum::default(); 7];
            for i in l * geo.n..(l + 1) * geo.n {
                let p = &pts[i];
                let (x, u) = (y[2 * i], y[2 * i + 1]);
                sums[0].add(u);
                sums[1].add(u.abs());
                sums[2].add(f.entropy_xt(x, p.t));
                sums[3].add(x);
                sums[4].add(p.t);
                let mu = p.mu_t * p.t;
                let at = [p.t, -p.t, x, -x, mu, -mu, mu + p.mu_hat, -(mu + p.mu_hat)];
                for (lo, v) in lows.iter_mut().zip(at) {
                    *lo = lo.min(v);
                }
                let (mut st, mut prod) = (0.0, 0.0);
                for ((&j, &k), &fm) in g.neighbours(i).iter().zip(g.k()).zip(g.f()) {
                    let j = j as usize;
                    if ST {
                        let d = x - y[2 * j];
                        st += fm * d * d;
                    }
                    let pf = pair_flux::<ST, SR>(p, &pts[j], k);
                    prod += pf.j * pf.xj + pf.q * pf.xq;
                }
                sums[5].add(st);
                sums[6].add(prod);
            }
            (sums.map(|s| s.value()), lows)
        })
        .collect();
    let mut lows = [f64::INFINITY; 8];
    let mut rows = Vec::with_capacity(per_row.len());
    for (row, low) in per_row {
        for (lo, v) in lows.iter_mut().zip(low) {
            *lo = lo.min(v);
        }
        rows.push(row);
    }
    RowSums { rows, lows }
}

impl Observables {
    /// The observables of the whole lattice from the rows' sums (every row once, in
    /// global row order) and the lowest `lows` of [`RowSums`], for a model `m` of any part
    /// of it (its constants are the whole lattice's).
    pub fn fold<'a>(
        m: &Model,
        rows: impl IntoIterator<Item = &'a RowSum>,
        lows: &[f64; 8],
    ) -> Self {
        let mut tot = [Sum::default(); 7];
        for l in rows {
            for (t, &v) in tot.iter_mut().zip(l) {
                t.add(v);
            }
        }
        let [u, u_abs, ent, mass, tsum, st, prod] = tot.map(|t| t.value());
        // -(N0^2 c / 4) = N0 * mu_hat_coef / 4.
        let surface_energy = if m.terms().surface_tension {
            0.25 * m.fluid().n_mol() * m.mu_hat_coefficient() * st
        } else {
            0.0
        };
        Observables {
            entropy: ent,
            energy: u + surface_energy,
            internal_energy: u,
            surface_energy,
            energy_scale: u_abs + surface_energy,
            mass_a: mass,
            t_mean: tsum / m.lattice().len() as f64,
            t_min: lows[0],
            t_max: -lows[1],
            x_min: lows[2],
            x_max: -lows[3],
            mu_min: lows[4],
            mu_max: -lows[5],
            mu_total_min: lows[6],
            mu_total_max: -lows[7],
            entropy_production: 0.5 * prod,
        }
    }
}

impl Model {
    /// The per-row sums and extremes of the model's particles at the state `y` last
    /// passed to [`Model::thermo_pass`] (with a slab's ghosts' `mu_hat` filled).
    pub fn row_sums(&self, y: &[f64], s: &Scratch) -> RowSums {
        let f: fn(&Model, &[f64], &[Point]) -> RowSums = by_terms!(self.terms(), row_sums);
        f(self, y, &s.points)
    }

    /// Per owned row, `[sum U, sum_i sum_j F_ij (x_i - x_j)^2]` of the state `y` (its points
    /// the model reads, ghosts' `x` included), each row summed in index and graph order:
    /// what [`Model::energy_of_rows`] folds into `E = sum U + E_st` (surface tension only).
    pub fn energy_rows(&self, y: &[f64]) -> Vec<[f64; 2]> {
        let (g, geo) = (self.graph(), self.geometry());
        (0..geo.owned_rows())
            .into_par_iter()
            .map(|l| {
                let mut sums = [Sum::default(); 2];
                for i in l * geo.n..(l + 1) * geo.n {
                    let x = y[2 * i];
                    sums[0].add(y[2 * i + 1]);
                    let mut st = 0.0;
                    for (&j, &fm) in g.neighbours(i).iter().zip(g.f()) {
                        let d = x - y[2 * j as usize];
                        st += fm * d * d;
                    }
                    sums[1].add(st);
                }
                sums.map(|s| s.value())
            })
            .collect()
    }

    /// `E = sum U + E_st` from the rows of [`Model::energy_rows`] (every row once, in global
    /// row order), folded as [`Observables::fold`] folds its rows.
    pub fn energy_of_rows<'a>(&self, rows: impl IntoIterator<Item = &'a [f64; 2]>) -> f64 {
        let mut tot = [Sum::default(); 2];
        for r in rows {
            tot[0].add(r[0]);
            tot[1].add(r[1]);
        }
        let st = 0.25 * self.fluid().n_mol() * self.mu_hat_coefficient() * tot[1].value();
        tot[0].value() + st
    }

    /// Total entropy production `dS/dt = (1/2) sum over ordered pairs (J XJ + Q XQ)`
    /// at the state last passed to [`Model::thermo_pass`] (MODEL.md section 5), the pairs
    /// of the model's own particles (a slab's share of it).
    pub fn entropy_production(&self, s: &Scratch) -> f64 {
        let f: fn(&Graph, &[Point]) -> f64 = by_terms!(self.terms(), production);
        f(self.graph(), &s.points)
    }

    /// Everything the trace reports about state `y`, summed per row and folded in row
    /// order (the scheme of a distributed run, so both give the same bits).
    pub fn observe(&self, y: &[f64], s: &mut Scratch) -> Result<Observables, Unphysical> {
        self.thermo_pass(y, s)?;
        let sums = self.row_sums(y, s);
        Ok(Observables::fold(self, &sums.rows, &sums.lows))
    }
}
