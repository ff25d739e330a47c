//! The initial state of MODEL.md section 6.

use crate::model::Sum;
use crate::scene::ValidScene;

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

/// `x_i = x (1 + noise u_i)`, shifted so the mean is exactly `x`; `U_i = U(x_i, T_init)`, or
/// `U_i = N0 e` for a scene given by its energy per molecule. Interleaved `[x_0, U_0, ...]`.
pub fn initial_state(scene: &ValidScene) -> Vec<f64> {
    let s = scene.scene();
    let fluid = scene.fluid();
    let n_t = scene.lattice().len();
    let x = s.initial.mass_fraction;
    let mut rng = SplitMix64::new(s.initial.seed);
    let lat = scene.lattice();
    let xs: Vec<f64> = match s.initial.stripes {
        // Stripes: each half keeps its own value, perturbed multiplicatively (no mean shift,
        // which could push a value near 0 or 1 out of range).
        Some([lo, hi]) => (0..n_t)
            .map(|i| {
                let base = if lat.coords(i)[1] < lat.n / 2 { lo } else { hi };
                base * (1.0 + s.initial.noise * rng.symmetric())
            })
            .collect(),
        None => {
            let mut xs: Vec<f64> = (0..n_t)
                .map(|_| x * (1.0 + s.initial.noise * rng.symmetric()))
                .collect();
            let mut mean = Sum::default();
            xs.iter().for_each(|&v| mean.add(v));
            let shift = mean.value() / n_t as f64 - x;
            xs.iter_mut().for_each(|v| *v -= shift);
            xs
        }
    };
    let mut y = Vec::with_capacity(2 * n_t);
    for &xi in &xs {
        let u = match (s.initial.temperature, s.initial.energy_per_molecule) {
            (Some(t), _) => fluid.energy(xi, t),
            (None, Some(e)) => fluid.n_mol * e,
            (None, None) => unreachable!("a valid scene gives one of temperature or energy"),
        };
        y.push(xi);
        y.push(u);
    }
    // The baths' heat so far: none.
    y.extend(std::iter::repeat_n(0.0, s.baths.len()));
    y
}
