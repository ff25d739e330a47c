//! Baths: particles held at a temperature (MODEL.md section 5, paper eq. 34).
//!
//! A penalty bath adds `bath_i = lambda_g (T_i* - T_i)` to `dU_i/dt` for its members and
//! carries one auxiliary unknown, the heat it has put in, `dq/dt = sum_i bath_i`. A fixed
//! bath holds `T_i = T*` exactly (an algebraic constraint, solved by IDA).

use crate::physics::thermo::Fluid;

/// A region held at a temperature.
#[derive(Clone, Debug, PartialEq)]
pub struct HeldBath {
    /// Label of its trace column.
    pub name: String,
    /// Held particles.
    pub members: Vec<u32>,
    /// `T*`.
    pub target: f64,
    /// `lambda_g` (penalty baths).
    pub rate: f64,
    /// Held exactly (`T_i = T*`, an algebraic constraint for IDA) instead of by a penalty.
    pub fixed: bool,
}

impl HeldBath {
    /// `d bath_i / d(x_i, U_i) = -lambda_g (dT/dx, dT/dU)` at mass fraction `x`.
    #[inline]
    pub fn derivatives(&self, fluid: &Fluid, x: f64) -> [f64; 2] {
        [-self.rate * fluid.dt_dx(x), -self.rate * fluid.dt_du()]
    }
}

/// Adds the bath terms to `dy` (the interleaved `dy/dt` of a state of `n` particles, with
/// the baths' heat unknowns from `2 n` on; `t(i)` is particle `i`'s temperature):
/// `bath_i` in the members' energy rows, their sum in the heat row; a fixed bath's heat
/// row is 0 (its DAE residual books the heat).
pub fn add_bath_terms(baths: &[HeldBath], n: usize, t: impl Fn(usize) -> f64, dy: &mut [f64]) {
    let n2 = 2 * n;
    for (b, bath) in baths.iter().enumerate() {
        if bath.fixed {
            dy[n2 + b] = 0.0;
            continue;
        }
        let mut heat = 0.0;
        for &i in &bath.members {
            let p = bath.rate * (bath.target - t(i as usize));
            dy[2 * i as usize + 1] += p;
            heat += p;
        }
        dy[n2 + b] = heat;
    }
}
