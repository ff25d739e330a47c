//! The spectrum of a distributed run's start state when it is not uniform (a snapshot, a
//! striped start): power iteration on the slab model's `dy/dt` for RK4's step limit, and
//! the lattice-averaged blocks from each rank's block sums for the rates. No rank holds
//! more than its block (rank 0 gathers one vector for the norm, as for its outputs).

use crate::distributed::slab_model::SlabModel;
use crate::error::Unphysical;
use crate::integrate::stability::{
    symbol_spectrum, Estimate, LatticeSpectrum, Spectral, StartSpectrum, POWER_TOLERANCE,
};
use crate::newton::jacobian::{JacScratch, Stencil};
use crate::physics::initial::SplitMix64;

/// [`StartSpectrum::measured`] of the global state whose part on this rank is `y` (its
/// particles' `x, U`, then every bath's heat), with at most `max_iter` power iterations.
/// Collective; every rank returns the same result.
pub fn measured(
    slab: &mut SlabModel,
    y: &[f64],
    max_iter: usize,
) -> Result<StartSpectrum, Unphysical> {
    Ok(StartSpectrum {
        spectral: spectral_radius(slab, y, max_iter)?,
        lattice: lattice_spectrum(slab, y).ok(),
    })
}

/// The power iteration of [`crate::integrate::stability::power_iteration`] on the slabs:
/// the same start vector (the serial one's entries of this rank's unknowns), finite
/// differences of the slab `dy/dt` (the serial rows bit for bit), and the serial norm: the
/// serial estimate bit for bit, for any number of ranks.
fn spectral_radius(
    slab: &mut SlabModel,
    y: &[f64],
    max_iter: usize,
) -> Result<Spectral, Unphysical> {
    let n = slab.len();
    let (world, blocks) = (slab.world(), *slab.blocks());
    let g = slab.geometry().clone();
    let n2 = 2 * g.owned_len();
    let all2 = 2 * slab.local().lattice().len();
    let heats = n - n2;
    let n_mol = slab.local().fluid().n_mol();
    let scale: Vec<f64> = (0..n)
        .map(|k| if k % 2 == 0 && k < n2 { 1.0 } else { n_mol })
        .collect();
    // The serial start vector's entries of this rank's unknowns, in its local order.
    let mut rng = SplitMix64::new(0x5eed);
    let mut v = vec![0.0; n];
    for k in 0..all2 + heats {
        let r = rng.symmetric();
        if k >= all2 {
            v[n2 + k - all2] = r;
        } else if let Some(l) = g.local(k / 2) {
            v[2 * l + k % 2] = r;
        }
    }
    // The norm is the serial one bit for bit (so that a run's step is the serial run's):
    // the vector gathered on rank 0 in global order and summed there as the serial
    // iteration sums it, then broadcast. O(N) on rank 0, as its outputs.
    let normalise = |v: &mut [f64]| -> f64 {
        let mut norm = [0.0];
        if let Some(mut all) = world.gather(&v[..n2], 0).map(|a| blocks.to_global(&a, 2)) {
            all.extend_from_slice(&v[n2..]);
            norm[0] = all.iter().map(|a| a * a).sum::<f64>().sqrt();
        }
        world.broadcast(&mut norm, 0);
        let norm = norm[0];
        if norm > 0.0 {
            v.iter_mut().for_each(|a| *a /= norm);
        }
        norm
    };
    normalise(&mut v);
    let (mut yp, mut ym) = (vec![0.0; n], vec![0.0; n]);
    let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
    let margin = (0..n2 / 2)
        .map(|i| y[2 * i].min(1.0 - y[2 * i]))
        .fold(f64::INFINITY, f64::min);
    let x_margin = -world.all_max(-margin);
    let eps = 1e-7_f64.min(0.25 * x_margin);
    let (mut rho, mut change, mut it) = (0.0, f64::INFINITY, 0);
    while it < max_iter {
        it += 1;
        for k in 0..n {
            yp[k] = y[k] + eps * scale[k] * v[k];
            ym[k] = y[k] - eps * scale[k] * v[k];
        }
        slab.rhs(&yp, &mut fp)?;
        slab.rhs(&ym, &mut fm)?;
        for k in 0..n {
            v[k] = (fp[k] - fm[k]) / (2.0 * eps * scale[k]);
        }
        let norm = normalise(&mut v);
        change = ((norm - rho) / norm).abs();
        rho = norm;
        if change < POWER_TOLERANCE && it > 20 {
            break;
        }
        if !(norm > 0.0) {
            break;
        }
    }
    Ok(Spectral::of(rho, it, change, Estimate::PowerIteration))
}

/// The lattice-averaged spectrum ([`crate::integrate::stability::lattice_spectrum`]):
/// each rank's block sums ([`SlabModel::block_sums`]) added in rank order.
fn lattice_spectrum(slab: &mut SlabModel, y: &[f64]) -> Result<LatticeSpectrum, Unphysical> {
    let st = Stencil::new(slab.local());
    let mut s = JacScratch::averaging_of_points(slab.local(), &st);
    let mut sums = vec![[0.0f64; 4]; st.slots()];
    slab.block_sums(y, &st, &mut s, &mut sums)?;
    let every = slab.world().all_gather(sums.as_flattened());
    let mut blocks = vec![[0.0f64; 4]; st.slots()];
    for rank in every.chunks_exact(4 * st.slots()) {
        for (b, r) in blocks.iter_mut().zip(rank.chunks_exact(4)) {
            for q in 0..4 {
                b[q] += r[q];
            }
        }
    }
    slab.local().scale_block_sums(&mut blocks);
    Ok(symbol_spectrum(slab.local().lattice(), st.offsets(), &blocks).lattice)
}
