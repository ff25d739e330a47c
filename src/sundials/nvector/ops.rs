//! The vector operations: element-wise ones queued (see the `queue` module) and run over
//! the fixed chunks in parallel, reductions by per-chunk partials combined in chunk order
//! (in the sweep that also runs the queued work), then across the ranks in rank order for
//! a slab of a global vector (see the parent module for the arithmetic they keep). Every
//! operation reads and writes entry `i` of each vector only while computing entry `i`,
//! through raw pointers, so vectors may be the same one (as SUNDIALS allows: `z = x` and
//! so on) without a Rust reference to aliased memory.

use super::chunks::Chunks;
use super::{boolean, content, defer, no_unwind, sweep, Counted};
use std::ffi::c_int;
use sundials_sys as sys;

/// A vector's values, shared between the threads that run its chunks: each entry is
/// written only by the one that runs its chunk, and read only while computing that entry.
#[derive(Clone, Copy)]
struct Raw(*mut f64);

// SAFETY: see the type's doc: chunks are disjoint, so no entry is accessed by two threads.
unsafe impl Send for Raw {}
// SAFETY: as for `Send`.
unsafe impl Sync for Raw {}

impl Raw {
    /// Entry `i`.
    ///
    /// # Safety
    /// `i` must be within the vector, and no other thread may write it meanwhile.
    #[inline(always)]
    unsafe fn get(self, i: usize) -> f64 {
        // SAFETY: the caller's promise.
        unsafe { *self.0.add(i) }
    }

    /// Sets entry `i`.
    ///
    /// # Safety
    /// As for [`Raw::get`], and no other thread may read it meanwhile.
    #[inline(always)]
    unsafe fn set(self, i: usize, v: f64) {
        // SAFETY: the caller's promise.
        unsafe { *self.0.add(i) = v }
    }
}

/// The values and chunks of `v`.
///
/// # Safety
/// `v` must be a live vector made by this module's parent, with values.
unsafe fn view(v: sys::N_Vector) -> (Raw, Chunks) {
    // SAFETY: the caller's promise.
    let c = unsafe { content(v) };
    (Raw(c.data), c.chunks)
}

/// The values of `v`.
///
/// # Safety
/// As for [`view`].
unsafe fn data(v: sys::N_Vector) -> Raw {
    // SAFETY: the caller's promise.
    unsafe { view(v).0 }
}

/// The C array `vs` of `n` vectors (none if `n < 1`).
///
/// # Safety
/// `vs` must point to `n` live vectors made here if `n >= 1`.
unsafe fn list(n: c_int, vs: *mut sys::N_Vector) -> Vec<sys::N_Vector> {
    if n < 1 || vs.is_null() {
        return Vec::new();
    }
    // SAFETY: the caller's promise.
    unsafe { std::slice::from_raw_parts(vs, n as usize).to_vec() }
}

/// Queues `z_i = f(x_i)`.
///
/// # Safety
/// `z` and `x` must be live vectors made here with values, of one length and chunks.
unsafe fn map1(z: sys::N_Vector, x: sys::N_Vector, f: impl Fn(f64) -> f64 + Sync + Send + 'static) {
    // SAFETY: the caller's promise; the queue runs the operation over the chunks, each
    // entry by the one thread that runs its chunk.
    unsafe {
        let (xr, ch) = view(x);
        let zr = data(z);
        defer(&[x], &[z], ch, move |r| {
            for i in r {
                zr.set(i, f(xr.get(i)));
            }
        });
    }
}

/// Queues `z_i = f(x_i, y_i)`.
///
/// # Safety
/// As for [`map1`], for `z`, `x` and `y`.
unsafe fn map2(
    z: sys::N_Vector,
    x: sys::N_Vector,
    y: sys::N_Vector,
    f: impl Fn(f64, f64) -> f64 + Sync + Send + 'static,
) {
    // SAFETY: as in `map1`.
    unsafe {
        let (xr, ch) = view(x);
        let (yr, zr) = (data(y), data(z));
        defer(&[x, y], &[z], ch, move |r| {
            for i in r {
                zr.set(i, f(xr.get(i), yr.get(i)));
            }
        });
    }
}

/// The sum of `term(i)` over the entries of `x`, in entry order per chunk, then over the
/// chunks, after the queued work (`term` reads the vectors `reads`, the first `x`).
///
/// # Safety
/// As for [`map1`], for `reads`.
unsafe fn sum(reads: &[sys::N_Vector], term: impl Fn(usize) -> f64 + Sync + Send) -> f64 {
    // SAFETY: the caller's promise.
    let ch = unsafe { view(reads[0]).1 };
    // SAFETY: as above.
    unsafe {
        sweep(reads, &[], ch, |_, r| {
            let mut s = 0.0;
            for i in r {
                s += term(i);
            }
            s
        })
    }
    .fold(|a, b| a + b)
    .unwrap_or(0.0)
}

/// Fills `ops` with the operations of this file.
pub(super) fn install(ops: &mut sys::_generic_N_Vector_Ops) {
    ops.nvlinearsum = Some(linear_sum);
    ops.nvconst = Some(constant);
    ops.nvprod = Some(prod);
    ops.nvdiv = Some(div);
    ops.nvscale = Some(scale);
    ops.nvabs = Some(abs);
    ops.nvinv = Some(inv);
    ops.nvaddconst = Some(add_const);
    ops.nvdotprod = Some(dot_prod);
    ops.nvmaxnorm = Some(max_norm);
    ops.nvwrmsnorm = Some(wrms_norm);
    ops.nvwrmsnormmask = Some(wrms_norm_mask);
    ops.nvmin = Some(min);
    ops.nvwl2norm = Some(wl2_norm);
    ops.nvl1norm = Some(l1_norm);
    ops.nvcompare = Some(compare);
    ops.nvinvtest = Some(inv_test);
    ops.nvconstrmask = Some(constr_mask);
    ops.nvminquotient = Some(min_quotient);
    ops.nvlinearcombination = Some(linear_combination);
    ops.nvscaleaddmulti = Some(scale_add_multi);
    ops.nvdotprodmulti = Some(dot_prod_multi);
}

// Every operation below is called by SUNDIALS with live vectors made here, of one length,
// chunk size and slab, whose slab's world is live (the promise of `new`): that is what
// each `SAFETY` comment relies on. Every rank calls the same reductions in the same order
// (SUNDIALS' control flow depends only on their results, the same on every rank), so the
// collectives inside them match.

unsafe extern "C" fn linear_sum(
    a: f64,
    x: sys::N_Vector,
    b: f64,
    y: sys::N_Vector,
    z: sys::N_Vector,
) {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    no_unwind(|| {
        // SAFETY: see above; entries are read and written through `Raw` only.
        unsafe {
            // The serial vector's cases, in its order, with its arithmetic.
            if b == 1.0 && z == y {
                map2(z, x, y, move |x, y| y + a * x);
            } else if a == 1.0 && z == x {
                map2(z, x, y, move |x, y| x + b * y);
            } else if a == 1.0 && b == 1.0 {
                map2(z, x, y, |x, y| x + y);
            } else if a == 1.0 && b == -1.0 {
                map2(z, x, y, |x, y| x - y);
            } else if a == -1.0 && b == 1.0 {
                map2(z, x, y, |x, y| y - x);
            } else if a == 1.0 {
                map2(z, x, y, move |x, y| b * y + x);
            } else if b == 1.0 {
                map2(z, x, y, move |x, y| a * x + y);
            } else if a == -1.0 {
                map2(z, x, y, move |x, y| b * y - x);
            } else if b == -1.0 {
                map2(z, x, y, move |x, y| a * x - y);
            } else if a == b {
                map2(z, x, y, move |x, y| a * (x + y));
            } else if a == -b {
                map2(z, x, y, move |x, y| a * (x - y));
            } else {
                map2(z, x, y, move |x, y| a * x + b * y);
            }
        }
    })
}

unsafe extern "C" fn constant(c: f64, z: sys::N_Vector) {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(z) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        let (zr, ch) = view(z);
        defer(&[], &[z], ch, move |r| {
            for i in r {
                zr.set(i, c);
            }
        });
    })
}

unsafe extern "C" fn prod(x: sys::N_Vector, y: sys::N_Vector, z: sys::N_Vector) {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        map2(z, x, y, |x, y| x * y);
    })
}

unsafe extern "C" fn div(x: sys::N_Vector, y: sys::N_Vector, z: sys::N_Vector) {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        map2(z, x, y, |x, y| x / y);
    })
}

/// `z = c x` with the serial vector's cases: in place `x c`, a copy for 1, a negation for -1.
///
/// # Safety
/// As for the operations: live vectors made here.
unsafe fn scale_into(c: f64, x: sys::N_Vector, z: sys::N_Vector) {
    // SAFETY: the caller's promise.
    unsafe {
        if z == x {
            map1(z, x, move |x| x * c);
        } else if c == 1.0 {
            map1(z, x, |x| x);
        } else if c == -1.0 {
            map1(z, x, |x| -x);
        } else {
            map1(z, x, move |x| c * x);
        }
    }
}

unsafe extern "C" fn scale(c: f64, x: sys::N_Vector, z: sys::N_Vector) {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe { scale_into(c, x, z) })
}

unsafe extern "C" fn abs(x: sys::N_Vector, z: sys::N_Vector) {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        map1(z, x, f64::abs);
    })
}

unsafe extern "C" fn inv(x: sys::N_Vector, z: sys::N_Vector) {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        map1(z, x, |x| 1.0 / x);
    })
}

unsafe extern "C" fn add_const(x: sys::N_Vector, b: f64, z: sys::N_Vector) {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        map1(z, x, move |x| x + b);
    })
}

unsafe extern "C" fn compare(c: f64, x: sys::N_Vector, z: sys::N_Vector) {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        map1(z, x, move |x| if x.abs() >= c { 1.0 } else { 0.0 });
    })
}

unsafe extern "C" fn dot_prod(x: sys::N_Vector, y: sys::N_Vector) -> f64 {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above; the vectors are only read.
    no_unwind(|| unsafe {
        let (xr, yr) = (data(x), data(y));
        let s = sum(&[x, y], |i| xr.get(i) * yr.get(i));
        content(x).across1(s, |a, b| a + b)
    })
}

unsafe extern "C" fn max_norm(x: sys::N_Vector) -> f64 {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above; the vector is only read.
    no_unwind(|| unsafe {
        let (xr, ch) = view(x);
        let p = sweep(&[x], &[], ch, |_, r| {
            let mut m = 0.0;
            for i in r {
                let a = xr.get(i).abs();
                if a > m {
                    m = a;
                }
            }
            m
        });
        let larger = |a: f64, b: f64| if b > a { b } else { a };
        let m = p.fold(larger).unwrap_or(0.0);
        content(x).across1(m, larger)
    })
}

/// The sum of `(x_i w_i)^2` over the entries where `keep(i)`, over every rank, and the
/// global length.
///
/// # Safety
/// As for the operations; `keep` must be sound to call for every entry, and read only
/// `x`, `w` and `more`.
unsafe fn weighted_squares(
    x: sys::N_Vector,
    w: sys::N_Vector,
    more: Option<sys::N_Vector>,
    keep: impl Fn(usize) -> bool + Sync + Send,
) -> (f64, usize) {
    // SAFETY: the caller's promise; the vectors are only read.
    unsafe {
        let (xr, wr) = (data(x), data(w));
        let reads: Vec<sys::N_Vector> = [x, w].into_iter().chain(more).collect();
        let s = sum(&reads, |i| {
            if keep(i) {
                let p = xr.get(i) * wr.get(i);
                p * p
            } else {
                0.0
            }
        });
        let c = content(x);
        (c.across1(s, |a, b| a + b), c.global_len())
    }
}

unsafe extern "C" fn wrms_norm(x: sys::N_Vector, w: sys::N_Vector) -> f64 {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        let (s, n) = weighted_squares(x, w, None, |_| true);
        (s / n as f64).sqrt()
    })
}

unsafe extern "C" fn wrms_norm_mask(x: sys::N_Vector, w: sys::N_Vector, id: sys::N_Vector) -> f64 {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        let idr = data(id);
        let (s, n) = weighted_squares(x, w, Some(id), |i| idr.get(i) > 0.0);
        (s / n as f64).sqrt()
    })
}

unsafe extern "C" fn wl2_norm(x: sys::N_Vector, w: sys::N_Vector) -> f64 {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe { weighted_squares(x, w, None, |_| true).0.sqrt() })
}

unsafe extern "C" fn l1_norm(x: sys::N_Vector) -> f64 {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above; the vector is only read.
    no_unwind(|| unsafe {
        let xr = data(x);
        let s = sum(&[x], |i| xr.get(i).abs());
        content(x).across1(s, |a, b| a + b)
    })
}

unsafe extern "C" fn min(x: sys::N_Vector) -> f64 {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above; the vector is only read.
    no_unwind(|| unsafe {
        let (xr, ch) = view(x);
        // The serial vector starts from the first entry and keeps the first of equal
        // minima: so does chunk 0 of the rank holding the global first entry, and every
        // other chunk starts above every entry.
        let first = content(x).holds_first();
        let p = sweep(&[x], &[], ch, |c, r| {
            let mut m = if c == 0 && first {
                xr.get(0)
            } else {
                f64::INFINITY
            };
            for i in r {
                let v = xr.get(i);
                if v < m {
                    m = v;
                }
            }
            m
        });
        let smaller = |a: f64, b: f64| if b < a { b } else { a };
        let m = p.fold(smaller).unwrap_or(f64::INFINITY);
        content(x).across1(m, smaller)
    })
}

unsafe extern "C" fn inv_test(x: sys::N_Vector, z: sys::N_Vector) -> c_int {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        let (xr, ch) = view(x);
        let zr = data(z);
        let p = sweep(&[x], &[z], ch, |_, r| {
            let mut no_zero = true;
            for i in r {
                let v = xr.get(i);
                if v == 0.0 {
                    no_zero = false;
                } else {
                    zr.set(i, 1.0 / v);
                }
            }
            no_zero
        });
        let local = p.fold(|a, b| a && b).unwrap_or(true);
        let all = content(x).across1(f64::from(u8::from(local)), f64::min);
        boolean(all == 1.0)
    })
}

unsafe extern "C" fn constr_mask(c: sys::N_Vector, x: sys::N_Vector, m: sys::N_Vector) -> c_int {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(c) };
    // SAFETY: see above.
    no_unwind(|| unsafe {
        let (xr, ch) = view(x);
        let (cr, mr) = (data(c), data(m));
        let p = sweep(&[c, x], &[m], ch, |_, r| {
            let mut violated = false;
            for i in r {
                let (ci, xi) = (cr.get(i), xr.get(i));
                mr.set(i, 0.0);
                if ci == 0.0 {
                    continue;
                }
                let a = ci.abs();
                if (a > 1.5 && xi * ci <= 0.0) || (a > 0.5 && xi * ci < 0.0) {
                    mr.set(i, 1.0);
                    violated = true;
                }
            }
            violated
        });
        let local = p.fold(|a, b| a || b).unwrap_or(false);
        let any = content(x).across1(f64::from(u8::from(local)), f64::max);
        boolean(any == 0.0)
    })
}

/// `SUNMIN(a, b)`: `a` if `a < b`, else `b`.
fn sun_min(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

unsafe extern "C" fn min_quotient(num: sys::N_Vector, denom: sys::N_Vector) -> f64 {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(num) };
    // SAFETY: see above; the vectors are only read.
    no_unwind(|| unsafe {
        let (nr, ch) = view(num);
        let dr = data(denom);
        let p = sweep(&[num, denom], &[], ch, |_, r| {
            let mut m: Option<f64> = None;
            for i in r {
                let d = dr.get(i);
                if d != 0.0 {
                    let q = nr.get(i) / d;
                    m = Some(m.map_or(q, |m| sun_min(m, q)));
                }
            }
            m
        });
        let folded = p.fold(|a, b| match (a, b) {
            (Some(a), Some(b)) => Some(sun_min(a, b)),
            (a, b) => a.or(b),
        });
        let local = folded.flatten();
        // Across the ranks as `(has a quotient, its value)`, folded as the chunks are.
        let mine = [f64::from(u8::from(local.is_some())), local.unwrap_or(0.0)];
        let c = content(num);
        let Some(all) = c.gathered(&mine) else {
            return local.unwrap_or(f64::MAX);
        };
        all.chunks_exact(2)
            .map(|p| (p[0] == 1.0).then_some(p[1]))
            .fold(None, |a: Option<f64>, b| match (a, b) {
                (Some(a), Some(b)) => Some(sun_min(a, b)),
                (a, b) => a.or(b),
            })
            .unwrap_or(f64::MAX)
    })
}

unsafe extern "C" fn linear_combination(
    nvec: c_int,
    c: *mut f64,
    xs: *mut sys::N_Vector,
    z: sys::N_Vector,
) -> sys::SUNErrCode {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(z) };
    // SAFETY: see above; `c` and `xs` hold `nvec` entries.
    no_unwind(|| unsafe {
        let xs = list(nvec, xs);
        if xs.is_empty() {
            return sys::SUN_ERR_ARG_OUTOFRANGE;
        }
        let c = std::slice::from_raw_parts(c, xs.len()).to_vec();
        // SUNDIALS' own sequence without this operation: `z = c_0 x_0`, then
        // `z = z + c_k x_k` for each next k (reading `z` itself where `x_k` is `z`). Chunk
        // by chunk, vector by vector, each entry sees the same operations in that order.
        if xs[1..].contains(&z) {
            scale_into(c[0], xs[0], z);
            for (k, &x) in xs.iter().enumerate().skip(1) {
                linear_sum(c[k], x, 1.0, z, z);
            }
            return sys::SUN_SUCCESS;
        }
        let (zr, ch) = view(z);
        let first = (data(xs[0]), xs[0] == z, c[0]);
        let rest: Vec<(Raw, f64)> = xs[1..]
            .iter()
            .zip(&c[1..])
            .map(|(&x, &c)| (data(x), c))
            .collect();
        defer(&xs, &[z], ch, move |r| {
            let (x0, in_place, c0) = first;
            for i in r.clone() {
                let v = x0.get(i);
                let s = if in_place || (c0 != 1.0 && c0 != -1.0) {
                    v * c0
                } else if c0 == 1.0 {
                    v
                } else {
                    -v
                };
                zr.set(i, s);
            }
            for &(x, ck) in &rest {
                for i in r.clone() {
                    zr.set(i, zr.get(i) + ck * x.get(i));
                }
            }
        });
        sys::SUN_SUCCESS
    })
}

unsafe extern "C" fn scale_add_multi(
    nvec: c_int,
    a: *mut f64,
    x: sys::N_Vector,
    ys: *mut sys::N_Vector,
    zs: *mut sys::N_Vector,
) -> sys::SUNErrCode {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above; `a`, `ys` and `zs` hold `nvec` entries.
    no_unwind(|| unsafe {
        let (ys, zs) = (list(nvec, ys), list(nvec, zs));
        if ys.is_empty() {
            return sys::SUN_ERR_ARG_OUTOFRANGE;
        }
        let a = std::slice::from_raw_parts(a, ys.len());
        // SUNDIALS' own sequence: `z_k = a_k x + y_k` for each k in turn (the serial
        // vector's linear sum with b = 1 computes exactly that in every one of its cases).
        let (xr, ch) = view(x);
        let terms: Vec<(f64, Raw, Raw)> = (0..ys.len())
            .map(|k| (a[k], data(ys[k]), data(zs[k])))
            .collect();
        let reads: Vec<sys::N_Vector> = std::iter::once(x).chain(ys.iter().copied()).collect();
        defer(&reads, &zs, ch, move |r| {
            for &(ak, y, z) in &terms {
                for i in r.clone() {
                    z.set(i, ak * xr.get(i) + y.get(i));
                }
            }
        });
        sys::SUN_SUCCESS
    })
}

unsafe extern "C" fn dot_prod_multi(
    nvec: c_int,
    x: sys::N_Vector,
    ys: *mut sys::N_Vector,
    dots: *mut f64,
) -> sys::SUNErrCode {
    // SAFETY: see above; the vector outlives the call.
    let _counted = unsafe { Counted::start(x) };
    // SAFETY: see above; `ys` and `dots` hold `nvec` entries; the vectors are only read.
    no_unwind(|| unsafe {
        let ys = list(nvec, ys);
        if ys.is_empty() {
            return sys::SUN_ERR_ARG_OUTOFRANGE;
        }
        let (xr, ch) = view(x);
        let yr: Vec<Raw> = ys.iter().map(|&y| data(y)).collect();
        // Each dot product is `N_VDotProd`'s: per chunk in entry order, then in chunk order.
        let reads: Vec<sys::N_Vector> = std::iter::once(x).chain(ys.iter().copied()).collect();
        let p = sweep(&reads, &[], ch, |_, r| {
            yr.iter()
                .map(|y| {
                    let mut s = 0.0;
                    for i in r.clone() {
                        s += xr.get(i) * y.get(i);
                    }
                    s
                })
                .collect::<Vec<f64>>()
        });
        let mut d = p.fold_each(ys.len(), |a, b| a + b);
        content(x).across(&mut d, |a, b| a + b);
        std::slice::from_raw_parts_mut(dots, ys.len()).copy_from_slice(&d);
        sys::SUN_SUCCESS
    })
}
