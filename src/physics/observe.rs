//! The invariants and extremes of a state: total energy `E = sum_i U_i + E_st`, total
//! entropy `S = sum_i S(x_i, U_i)`, mass `sum_i x_i`, and the entropy production
//! `dS/dt = (1/2) sum over ordered pairs (J XJ + Q XQ)` (MODEL.md sections 3-5), summed
//! with compensation so that they are reported to better than their drift.

use crate::error::Unphysical;
use crate::physics::lattice::Graph;
use crate::physics::model::{by_terms, Model, Scratch};
use crate::physics::pair::{pair_flux, Point};
use crate::physics::reduce::Sum;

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

impl Model {
    /// Total entropy production `dS/dt = (1/2) sum over ordered pairs (J XJ + Q XQ)`
    /// at the state last passed to [`Model::thermo_pass`] (MODEL.md section 5).
    pub fn entropy_production(&self, s: &Scratch) -> f64 {
        let f: fn(&Graph, &[Point]) -> f64 = by_terms!(self.terms(), production);
        f(self.graph(), &s.points)
    }

    /// Everything the trace reports about state `y`.
    pub fn observe(&self, y: &[f64], s: &mut Scratch) -> Result<Observables, Unphysical> {
        self.thermo_pass(y, s)?;
        let f = self.fluid();
        let mut u = Sum::default();
        let mut u_abs = Sum::default();
        let mut ent = Sum::default();
        let mut mass = Sum::default();
        let mut tsum = Sum::default();
        let mut o = Observables {
            t_min: f64::INFINITY,
            t_max: f64::NEG_INFINITY,
            x_min: f64::INFINITY,
            x_max: f64::NEG_INFINITY,
            mu_min: f64::INFINITY,
            mu_max: f64::NEG_INFINITY,
            mu_total_min: f64::INFINITY,
            mu_total_max: f64::NEG_INFINITY,
            ..Default::default()
        };
        for (i, p) in s.points.iter().enumerate() {
            let x = y[2 * i];
            let ui = y[2 * i + 1];
            u.add(ui);
            u_abs.add(ui.abs());
            ent.add(f.entropy_xt(x, p.t));
            mass.add(x);
            tsum.add(p.t);
            let mu = p.mu_t * p.t;
            o.t_min = o.t_min.min(p.t);
            o.t_max = o.t_max.max(p.t);
            o.x_min = o.x_min.min(x);
            o.x_max = o.x_max.max(x);
            o.mu_min = o.mu_min.min(mu);
            o.mu_max = o.mu_max.max(mu);
            o.mu_total_min = o.mu_total_min.min(mu + p.mu_hat);
            o.mu_total_max = o.mu_total_max.max(mu + p.mu_hat);
        }
        o.surface_energy = self.surface_energy(y);
        o.internal_energy = u.value();
        o.energy_scale = u_abs.value() + o.surface_energy;
        o.energy = o.internal_energy + o.surface_energy;
        o.entropy = ent.value();
        o.mass_a = mass.value();
        o.t_mean = tsum.value() / self.particles() as f64;
        o.entropy_production = self.entropy_production(s);
        Ok(o)
    }
}
