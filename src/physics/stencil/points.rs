//! The stencil's points: each padded row's [`Point`] fields made from the state
//! ([`fill_row`]: the thermodynamics in lanes, then `mu_hat` from the padded mass fractions
//! of [`padded_x`]), which the sums of the parent module read.

use super::{Context, Stencil, BLOCK, FIELDS, MU_HAT_F};
use crate::physics::pair::Point;
use crate::physics::thermo::Fluid;
use crate::physics::Transport;
use rayon::prelude::*;

/// Padded row `p`'s points into `row` ([`FIELDS`] fields of a padded row): those of the
/// interior row whose values it holds ([`ThermoRow`]; under `ST` their `mu_hat` too, by
/// the stencil on the padded mass fractions `xs`), then its ghost columns.
/// False if a particle is unphysical.
#[allow(clippy::too_many_arguments)]
pub(super) fn fill_row<const ST: bool, const SR: bool>(
    st: &Stencil,
    cx: &Context,
    y: &[f64],
    xs: &[f64],
    arch: pulp::Arch,
    p: usize,
    row: &mut [f64],
) -> bool {
    let (n, r, w) = (st.n, st.reach, st.width);
    let ir = st.source[p];
    let filled = arch.dispatch(ThermoRow::<SR> {
        fluid: cx.fluid,
        tr: cx.transport,
        y: &y[2 * n * ir..2 * n * (ir + 1)],
        row: &mut *row,
        w,
        r,
    });
    if !filled {
        return false;
    }
    if ST {
        arch.dispatch(MuHatRow {
            xs,
            own: st.padded(ir) * w + r,
            deltas: &st.x_deltas,
            f: cx.graph.f(),
            coef: cx.mu_hat_coef,
            out: &mut row[MU_HAT_F * w + r..MU_HAT_F * w + r + n],
        });
    }
    // Ghost columns: the row's own far end, periodically.
    for f in 0..FIELDS {
        let s = f * w;
        row.copy_within(s + n..s + n + r, s);
        row.copy_within(s + r..s + 2 * r, s + r + n);
    }
    true
}

/// One row's [`Point`]s into its fields, [`BLOCK`] particles at a time: the temperatures
/// and the check of every particle, then the logarithms (scalar, the library's `ln`),
/// then [`Point::with_log`] in lanes. `S T^2` is written under `SR` only: the fields nobody
/// reads are not written (the baths compute `T` from the state). False if a particle is
/// unphysical.
struct ThermoRow<'a, const SR: bool> {
    fluid: &'a Fluid,
    tr: &'a Transport,
    y: &'a [f64],
    row: &'a mut [f64],
    w: usize,
    r: usize,
}

impl<const SR: bool> pulp::WithSimd for ThermoRow<'_, SR> {
    type Output = bool;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> bool {
        let ThermoRow {
            fluid,
            tr,
            y,
            row,
            w,
            r,
        } = self;
        thermo_row::<SR>(fluid, tr, y, row, w, r)
    }
}

#[inline(always)]
fn thermo_row<const SR: bool>(
    fluid: &Fluid,
    tr: &Transport,
    y: &[f64],
    row: &mut [f64],
    w: usize,
    r: usize,
) -> bool {
    let n = y.len() / 2;
    let mut fields = row.chunks_exact_mut(w);
    let [inv_t, mu_t, eps, a, b, c, _mu_hat]: [&mut [f64]; FIELDS] =
        std::array::from_fn(|_| fields.next().unwrap_or_default());
    let mut x0 = 0;
    while x0 < n {
        let len = BLOCK.min(n - x0);
        let (mut xs, mut ts, mut logs) = ([0.0f64; BLOCK], [0.0f64; BLOCK], [0.0f64; BLOCK]);
        let yb = &y[2 * x0..2 * (x0 + len)];
        let mut physical = true;
        for l in 0..len {
            let (x, u) = (yb[2 * l], yb[2 * l + 1]);
            let t = fluid.temperature(x, u);
            // Point::new's test, without short circuits so that it vectorises.
            physical &= (x > 0.0) & (x < 1.0) & (t > 0.0) & t.is_finite();
            xs[l] = x;
            ts[l] = t;
            logs[l] = (1.0 - x) / x;
        }
        if !physical {
            return false;
        }
        for v in &mut logs[..len] {
            *v = v.ln();
        }
        let o = r + x0;
        for l in 0..len {
            let q = Point::with_log(fluid, tr, xs[l], ts[l], logs[l]);
            inv_t[o + l] = q.inv_t;
            mu_t[o + l] = q.mu_t;
            eps[o + l] = q.eps;
            a[o + l] = q.a;
            if SR {
                b[o + l] = q.b;
            }
            c[o + l] = q.c;
        }
        x0 += len;
    }
    true
}

/// The mass fractions of `y` on the padded grid `xs` (one field), ghosts included.
pub(super) fn padded_x(st: &Stencil, y: &[f64], xs: &mut [f64]) {
    let (n, r, w) = (st.n, st.reach, st.width);
    xs.par_chunks_mut(w).enumerate().for_each(|(p, row)| {
        if let Some(ir) = st.interior(p) {
            for (ix, v) in row[r..r + n].iter_mut().enumerate() {
                *v = y[2 * (ix + n * ir)];
            }
            row.copy_within(n..n + r, 0);
            row.copy_within(r..2 * r, r + n);
        }
    });
    for &(g, src) in &st.ghost_rows {
        xs.copy_within(src * w..(src + 1) * w, g * w);
    }
}

/// `mu_hat` of one row's particles, from `own` on the padded mass fractions: exactly
/// [`crate::physics::surface::mu_hat`]'s sum, `coef * sum_m F_m (x_i - x_j)` in offset
/// order, [`BLOCK`] particles at a time. A [`pulp::WithSimd`], so that the loop is
/// compiled for the instruction set [`pulp::Arch`] found.
struct MuHatRow<'a> {
    xs: &'a [f64],
    own: usize,
    deltas: &'a [isize],
    f: &'a [f64],
    coef: f64,
    out: &'a mut [f64],
}

impl pulp::WithSimd for MuHatRow<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let MuHatRow {
            xs,
            own,
            deltas,
            f,
            coef,
            out,
        } = self;
        mu_hat_row(xs, own, deltas, f, coef, out);
    }
}

#[inline(always)]
fn mu_hat_row(xs: &[f64], own: usize, deltas: &[isize], f: &[f64], coef: f64, out: &mut [f64]) {
    let n = out.len();
    let mut x0 = 0;
    while x0 < n {
        let len = BLOCK.min(n - x0);
        let at = own + x0;
        let xi = &xs[at..at + len];
        let mut acc = [0.0f64; BLOCK];
        let acc = &mut acc[..len];
        for (&d, &fm) in deltas.iter().zip(f) {
            let far = (at as isize + d) as usize;
            let xj = &xs[far..far + len];
            for l in 0..len {
                acc[l] += fm * (xi[l] - xj[l]);
            }
        }
        for (o, a) in out[x0..x0 + len].iter_mut().zip(acc.iter()) {
            *o = coef * a;
        }
        x0 += len;
    }
}
