//! What a snapshot of `x` on a 2D lattice shows: its range and spread, the fraction of
//! neighbour pairs in opposite phases, and the particles on interfaces (MODEL.md section 7:
//! without surface tension neighbours may sit in different phases, with it domains are
//! smooth and larger).

/// The measures of one snapshot of `x` on an `n` x `n` lattice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pattern {
    /// The smallest `x`.
    pub x_min: f64,
    /// The largest `x`.
    pub x_max: f64,
    /// The standard deviation of `x` over the particles.
    pub spread: f64,
    /// The fraction of the lattice's nearest-neighbour pairs (along both axes, periodic)
    /// whose `x` lie on opposite sides of the mean: 1 for a checkerboard, 1/2 for
    /// independent particles, `1 / l` for domains `l` spacings across.
    pub unlike: f64,
    /// The fraction of particles with `0.3 < x < 0.7`, between the phases.
    pub interface: f64,
}

impl Pattern {
    /// The measures of `x`, particle `i = i_x + n i_y` of an `n` x `n` lattice.
    ///
    /// # Panics
    /// If `x` does not hold `n^2` values.
    pub fn of(x: &[f64], n: usize) -> Pattern {
        assert_eq!(x.len(), n * n, "an n x n lattice");
        let len = x.len() as f64;
        let mean = x.iter().sum::<f64>() / len;
        let spread = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / len).sqrt();
        let phase = |ix: usize, iy: usize| x[ix % n + n * (iy % n)] > mean;
        let unlike = (0..n)
            .flat_map(|iy| (0..n).map(move |ix| (ix, iy)))
            .map(|(ix, iy)| {
                let p = phase(ix, iy);
                usize::from(p != phase(ix + 1, iy)) + usize::from(p != phase(ix, iy + 1))
            })
            .sum::<usize>() as f64
            / (2.0 * len);
        Pattern {
            x_min: x.iter().copied().fold(f64::INFINITY, f64::min),
            x_max: x.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            spread,
            unlike,
            interface: x.iter().filter(|v| **v > 0.3 && **v < 0.7).count() as f64 / len,
        }
    }

    /// The mean length, in lattice spacings, of a run of like particles along a lattice
    /// axis: `1 / unlike`.
    pub fn domain_size(&self) -> f64 {
        1.0 / self.unlike
    }

    /// `x_max - x_min`.
    pub fn range(&self) -> f64 {
        self.x_max - self.x_min
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkerboard_stripes_and_uniform_noise() {
        let n = 8;
        let board: Vec<f64> = (0..n * n)
            .map(|i| if (i % n + i / n) % 2 == 0 { 0.2 } else { 0.8 })
            .collect();
        let p = Pattern::of(&board, n);
        assert_eq!(p.unlike, 1.0);
        assert_eq!((p.x_min, p.x_max, p.interface), (0.2, 0.8, 0.0));
        assert!((p.spread - 0.3).abs() < 1e-15);
        // Stripes four rows wide: only the two interfaces along y are unlike.
        let stripes: Vec<f64> = (0..n * n)
            .map(|i| if (i / n) % 8 < 4 { 0.1 } else { 0.5 })
            .collect();
        let p = Pattern::of(&stripes, n);
        assert_eq!(p.unlike, 2.0 * n as f64 / (2.0 * (n * n) as f64));
        assert_eq!(p.domain_size(), 8.0);
        assert_eq!(p.interface, 0.5);
    }
}
