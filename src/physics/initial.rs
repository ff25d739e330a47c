//! The initial state of MODEL.md section 6.

use crate::physics::lattice::Lattice;
use crate::physics::reduce::Sum;
use crate::physics::thermo::Fluid;

/// SplitMix64: a small, fixed, well-mixed generator, so a seed gives the same state on
/// every platform and every version of every dependency.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [-1, 1).
    pub fn symmetric(&mut self) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        2.0 * u - 1.0
    }
}

/// How the initial energy is given (MODEL.md section 6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Energy {
    /// A uniform temperature `T_init`: `U_i = U(x_i, T_init)`.
    Temperature(f64),
    /// A uniform energy per molecule `e`: `U_i = N0 e`.
    PerMolecule(f64),
}

/// The initial state's parameters (MODEL.md section 6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Initial {
    /// Mean mass fraction of A (ignored with `stripes`).
    pub mass_fraction: f64,
    /// The initial energy.
    pub energy: Energy,
    /// Relative amplitude of the perturbation of `x_i`.
    pub noise: f64,
    /// Seed of the perturbation.
    pub seed: u64,
    /// `[low, high]`: the lower half of the lattice (`i_y < n/2`) starts at `low`, the upper
    /// half at `high`, each perturbed by `noise`.
    pub stripes: Option<[f64; 2]>,
}

/// `x_i = x (1 + noise u_i)`, shifted so the mean is exactly `x`; `U_i = U(x_i, T_init)`, or
/// `U_i = N0 e` for a state given by its energy per molecule. Interleaved `[x_0, U_0, ...]`,
/// followed by one zero per bath (the heat it has put in so far).
pub fn initial_state(lat: &Lattice, fluid: &Fluid, init: &Initial, baths: usize) -> Vec<f64> {
    let n_t = lat.len();
    let x = init.mass_fraction;
    let mut rng = SplitMix64::new(init.seed);
    let xs: Vec<f64> = match init.stripes {
        // Stripes: each half keeps its own value, perturbed multiplicatively (no mean shift,
        // which could push a value near 0 or 1 out of range).
        Some([lo, hi]) => (0..n_t)
            .map(|i| {
                let base = if lat.coords(i)[1] < lat.n / 2 { lo } else { hi };
                base * (1.0 + init.noise * rng.symmetric())
            })
            .collect(),
        None => {
            let mut xs: Vec<f64> = (0..n_t)
                .map(|_| x * (1.0 + init.noise * rng.symmetric()))
                .collect();
            let mut mean = Sum::default();
            xs.iter().for_each(|&v| mean.add(v));
            let shift = mean.value() / n_t as f64 - x;
            xs.iter_mut().for_each(|v| *v -= shift);
            xs
        }
    };
    let mut y = Vec::with_capacity(2 * n_t + baths);
    for &xi in &xs {
        let u = match init.energy {
            Energy::Temperature(t) => fluid.energy(xi, t),
            Energy::PerMolecule(e) => fluid.n_mol() * e,
        };
        y.push(xi);
        y.push(u);
    }
    // The baths' heat so far: none.
    y.extend(std::iter::repeat_n(0.0, baths));
    y
}
