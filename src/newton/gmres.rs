//! Restarted GMRES with right preconditioning, for the Newton systems of the implicit
//! stochastic scheme (its own Newton iteration, outside SUNDIALS).
//!
//! Saad & Schultz's GMRES(m) with modified Gram-Schmidt and Givens rotations: the
//! iterate minimises the residual `|b - A x|` over the Krylov space of `A P^-1`, and the
//! solution is `x = P^-1 u`. Every inner product is summed over fixed chunks in parallel
//! and the chunks' sums added in order, so the iterates are the same bits for any thread
//! count.

use crate::physics::reduce::CHUNK;
use rayon::prelude::*;

/// Entries per chunk of an inner product (a particle's two unknowns per entry pair).
const SPAN: usize = 2 * CHUNK;

/// `a . b`, the same bits for any thread count.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let parts: Vec<f64> = a
        .par_chunks(SPAN)
        .zip(b.par_chunks(SPAN))
        .map(|(a, b)| a.iter().zip(b).map(|(x, y)| x * y).sum())
        .collect();
    parts.into_iter().sum()
}

/// `y += alpha x`, in parallel.
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    y.par_chunks_mut(SPAN)
        .zip(x.par_chunks(SPAN))
        .for_each(|(y, x)| y.iter_mut().zip(x).for_each(|(y, x)| *y += alpha * x));
}

/// A linear operator on vectors: `out = A v` (or `out = P^-1 v`), or the caller's error.
pub type Operator<'a, E> = dyn FnMut(&[f64], &mut [f64]) -> Result<(), E> + 'a;

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solved {
    /// Krylov iterations (products with `A`).
    pub iterations: usize,
    /// The last residual norm relative to `|b|`.
    pub relative_residual: f64,
    /// Whether it reached the tolerance.
    pub converged: bool,
}

/// Solves `A x = b` from `x = 0` to `|b - A x| <= tol |b|`, restarting every `restart`
/// iterations and stopping after `max_iter`: `apply(v, out)` sets `out = A v`,
/// `precondition(r, out)` sets `out = P^-1 r`. Either closure's `Err` stops the solve
/// with it.
pub fn gmres<E>(
    b: &[f64],
    x: &mut [f64],
    tol: f64,
    restart: usize,
    max_iter: usize,
    apply: &mut Operator<E>,
    precondition: &mut Operator<E>,
) -> Result<Solved, E> {
    let n = b.len();
    x.iter_mut().for_each(|v| *v = 0.0);
    let b_norm = dot(b, b).sqrt();
    if b_norm == 0.0 {
        return Ok(Solved {
            iterations: 0,
            relative_residual: 0.0,
            converged: true,
        });
    }
    let m = restart.max(1);
    let mut basis: Vec<Vec<f64>> = vec![vec![0.0; n]; m + 1];
    let mut h = vec![vec![0.0; m]; m + 1];
    let (mut cs, mut sn, mut g) = (vec![0.0; m], vec![0.0; m], vec![0.0; m + 1]);
    let (mut r, mut w, mut z) = (b.to_vec(), vec![0.0; n], vec![0.0; n]);
    let mut iterations = 0;
    loop {
        // The residual b - A x (b itself at the start).
        if iterations > 0 {
            apply(x, &mut w)?;
            r.par_iter_mut()
                .zip(b.par_iter().zip(w.par_iter()))
                .for_each(|(r, (b, w))| *r = b - w);
        }
        let beta = dot(&r, &r).sqrt();
        let rel = beta / b_norm;
        if rel <= tol || iterations >= max_iter {
            return Ok(Solved {
                iterations,
                relative_residual: rel,
                converged: rel <= tol,
            });
        }
        let inv = 1.0 / beta;
        basis[0]
            .par_iter_mut()
            .zip(r.par_iter())
            .for_each(|(v, r)| *v = r * inv);
        g.iter_mut().for_each(|v| *v = 0.0);
        g[0] = beta;
        let mut done = 0;
        let mut rel = rel;
        for k in 0..m {
            precondition(&basis[k], &mut z)?;
            apply(&z, &mut w)?;
            iterations += 1;
            // Modified Gram-Schmidt against the basis so far.
            for i in 0..=k {
                h[i][k] = dot(&w, &basis[i]);
                axpy(-h[i][k], &basis[i], &mut w);
            }
            let norm = dot(&w, &w).sqrt();
            h[k + 1][k] = norm;
            // The earlier rotations on the new column, then its own.
            for i in 0..k {
                let t = cs[i] * h[i][k] + sn[i] * h[i + 1][k];
                h[i + 1][k] = -sn[i] * h[i][k] + cs[i] * h[i + 1][k];
                h[i][k] = t;
            }
            let d = h[k][k].hypot(h[k + 1][k]);
            (cs[k], sn[k]) = if d == 0.0 {
                (1.0, 0.0)
            } else {
                (h[k][k] / d, h[k + 1][k] / d)
            };
            h[k][k] = d;
            h[k + 1][k] = 0.0;
            g[k + 1] = -sn[k] * g[k];
            g[k] *= cs[k];
            done = k + 1;
            rel = g[k + 1].abs() / b_norm;
            // Converged, out of iterations, or an invariant subspace (exact there).
            if rel <= tol || iterations >= max_iter || norm == 0.0 {
                break;
            }
            let inv = 1.0 / norm;
            basis[k + 1]
                .par_iter_mut()
                .zip(w.par_iter())
                .for_each(|(v, w)| *v = w * inv);
        }
        // The least-squares coefficients, then x += P^-1 (V y).
        let mut y = vec![0.0; done];
        for i in (0..done).rev() {
            let mut s = g[i];
            for j in i + 1..done {
                s -= h[i][j] * y[j];
            }
            y[i] = if h[i][i] != 0.0 { s / h[i][i] } else { 0.0 };
        }
        w.iter_mut().for_each(|v| *v = 0.0);
        for (i, yi) in y.iter().enumerate() {
            axpy(*yi, &basis[i], &mut w);
        }
        precondition(&w, &mut z)?;
        axpy(1.0, &z, x);
        if rel <= tol || iterations >= max_iter {
            // The rotations' residual is the true one up to round-off.
            return Ok(Solved {
                iterations,
                relative_residual: rel,
                converged: rel <= tol,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A non-symmetric tridiagonal system, solved with and without a (Jacobi)
    /// preconditioner, with restarts, to its tolerance.
    #[test]
    fn solves_a_nonsymmetric_system() {
        let n = 300;
        let a = |v: &[f64], out: &mut [f64]| -> Result<(), ()> {
            for i in 0..v.len() {
                let l = if i > 0 { v[i - 1] } else { 0.0 };
                let r = if i + 1 < v.len() { v[i + 1] } else { 0.0 };
                out[i] = (3.0 + (i % 7) as f64) * v[i] - 1.3 * l - 0.4 * r;
            }
            Ok(())
        };
        let b: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
        for (restart, jacobi) in [(30, false), (10, true), (300, false)] {
            let mut x = vec![0.0; n];
            let mut p = |r: &[f64], out: &mut [f64]| -> Result<(), ()> {
                for i in 0..r.len() {
                    out[i] = if jacobi {
                        r[i] / (3.0 + (i % 7) as f64)
                    } else {
                        r[i]
                    };
                }
                Ok(())
            };
            let s = gmres(&b, &mut x, 1e-10, restart, 2000, &mut { a }, &mut p).unwrap();
            assert!(s.converged, "{restart} {jacobi}: {s:?}");
            let mut ax = vec![0.0; n];
            a(&x, &mut ax).unwrap();
            let res: f64 = ax
                .iter()
                .zip(&b)
                .map(|(p, q)| (p - q).powi(2))
                .sum::<f64>()
                .sqrt();
            let bn = dot(&b, &b).sqrt();
            assert!(res <= 1e-9 * bn, "{restart} {jacobi}: residual {res}");
        }
    }
}
