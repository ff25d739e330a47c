//! The Rust vector against SUNDIALS' serial vector, op by op through SUNDIALS' generic
//! `N_V*` entry points, on random data: element-wise results and fused operations with the
//! serial vector's bits (the serial vector runs SUNDIALS' unfused sequences); reductions
//! with its bits on one chunk, within round-off on many; all bit-identical on 1, 2 and 3
//! threads. Then slabs of a global vector on 1, 2 and 3 MPI ranks against the serial
//! vector of the whole: element-wise results with its bits, reductions within round-off
//! and bit-identical on 1, 2 and 3 threads at a fixed rank count.

use super::{new, Slab, VectorWork};
use crate::parallel::comm::World;
use std::ffi::c_int;
use std::ptr;
use std::sync::Arc;
use sundials_sys as sys;

/// A SUNDIALS context for the test's vectors (its default error handler prints).
struct Ctx(sys::SUNContext);

impl Ctx {
    fn new() -> Self {
        let mut raw: sys::SUNContext = ptr::null_mut();
        // SAFETY: `raw` is a valid place for the new context.
        let flag = unsafe { sys::SUNContext_Create(sys::SUN_COMM_NULL, &mut raw) };
        assert_eq!(flag, 0);
        Ctx(raw)
    }
}

impl Drop for Ctx {
    fn drop(&mut self) {
        // SAFETY: the context is live; every vector made in it is dropped first (`Vecs`
        // borrows it).
        unsafe { sys::SUNContext_Free(&mut self.0) };
    }
}

/// A vector owned by a test, of either kind.
struct V {
    raw: sys::N_Vector,
    len: usize,
}

impl V {
    /// Ours, with `chunk` entries per chunk, holding `values`.
    fn ours(ctx: &Ctx, values: &[f64], chunk: usize) -> Self {
        Self::part(ctx, values, chunk, None)
    }

    /// Ours, holding `values`, this rank's part of `slab` if given, a family of its own
    /// (so every operation with another vector runs at once).
    fn part(ctx: &Ctx, values: &[f64], chunk: usize, slab: Option<Slab>) -> Self {
        let work = Arc::new(VectorWork::default());
        Self::kin(ctx, values, chunk, slab, &work)
    }

    /// Ours, as [`V::part`], of the family of `work` (whose element-wise operations wait
    /// in its queue).
    fn kin(
        ctx: &Ctx,
        values: &[f64],
        chunk: usize,
        slab: Option<Slab>,
        work: &Arc<VectorWork>,
    ) -> Self {
        // SAFETY: the context is live; the slab's world (a worker's) outlives its vectors.
        let raw = unsafe { new(ctx.0, values.len(), chunk, slab, work) };
        assert!(!raw.is_null());
        let mut v = V {
            raw,
            len: values.len(),
        };
        v.set(values);
        v
    }

    /// SUNDIALS' serial vector holding `values`.
    fn serial(ctx: &Ctx, values: &[f64]) -> Self {
        // SAFETY: the context is live.
        let raw = unsafe { sys::N_VNew_Serial(values.len() as sys::sunindextype, ctx.0) };
        assert!(!raw.is_null());
        let mut v = V {
            raw,
            len: values.len(),
        };
        v.set(values);
        v
    }

    fn set(&mut self, values: &[f64]) {
        // SAFETY: a live vector of `len` contiguous values, borrowed mutably.
        unsafe {
            std::slice::from_raw_parts_mut(sys::N_VGetArrayPointer(self.raw), self.len)
                .copy_from_slice(values)
        }
    }

    fn bits(&self) -> Vec<u64> {
        // SAFETY: as in `set`, read only.
        let s = unsafe { std::slice::from_raw_parts(sys::N_VGetArrayPointer(self.raw), self.len) };
        s.iter().map(|x| x.to_bits()).collect()
    }
}

impl Drop for V {
    fn drop(&mut self) {
        // SAFETY: the vector is live and owned only here.
        unsafe { sys::N_VDestroy(self.raw) };
    }
}

/// `n` pseudo-random numbers in [-1, 1) from `seed` (a 64-bit LCG's top bits), with
/// exact zeros and ones sprinkled in so that the special cases of the ops are met.
fn random(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|i| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            match i % 97 {
                13 => 0.0,
                41 => 1.0,
                _ => ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0,
            }
        })
        .collect()
}

const N: usize = 5000;

/// A closure over raw SUNDIALS pointers, moved to a pool thread while its caller waits.
struct Moved<F>(F);

// SAFETY: the caller blocks in `install` until the closure has run, so the vectors and
// context it points to are used by one thread at a time.
unsafe impl<F> Send for Moved<F> {}

impl<F: FnOnce() -> T, T> Moved<F> {
    fn call(self) -> T {
        (self.0)()
    }
}

/// Runs `f` on a pool of `threads` threads.
fn on<T: Send>(threads: usize, f: impl FnOnce() -> T) -> T {
    let f = Moved(f);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
        .install(move || f.call())
}

/// The inputs of one comparison: three random vectors and a positive weight vector.
fn inputs() -> [Vec<f64>; 4] {
    let w: Vec<f64> = random(N, 4).iter().map(|v| 0.5 + v.abs()).collect();
    [random(N, 1), random(N, 2), random(N, 3), w]
}

/// N_VLinearSum's cases: every pair of special and ordinary coefficients.
const AB: [(f64, f64); 10] = [
    (1.0, 1.0),
    (1.0, -1.0),
    (-1.0, 1.0),
    (1.0, 0.3),
    (0.3, 1.0),
    (-1.0, 0.3),
    (0.3, -1.0),
    (0.3, 0.3),
    (0.3, -0.3),
    (0.3, 0.7),
];

/// The element-wise operations by number: the simple ones, then N_VLinearSum for each of
/// [`AB`] into z, in place into x and in place into y.
const ELEMENT_OPS: usize = 12 + 3 * AB.len();

/// Runs element-wise operation `k` on `[x, y, z]`; its name.
fn element_op(k: usize, v: [sys::N_Vector; 3]) -> &'static str {
    let [x, y, z] = v;
    // SAFETY: the vectors are live, of one length and kind.
    unsafe {
        match k {
            0 => sys::N_VConst(0.25, z),
            1 => sys::N_VProd(x, y, z),
            2 => sys::N_VDiv(x, y, z),
            3 => sys::N_VAbs(x, z),
            4 => sys::N_VInv(x, z),
            5 => sys::N_VAddConst(x, 0.3, z),
            6 => sys::N_VCompare(0.5, x, z),
            7 => sys::N_VScale(0.7, x, z),
            8 => sys::N_VScale(1.0, x, z),
            9 => sys::N_VScale(-1.0, x, z),
            10 => sys::N_VScale(-1.0, x, x),
            11 => sys::N_VProd(x, y, x),
            _ => {
                let (a, b) = AB[(k - 12) / 3];
                let out = [z, x, y][(k - 12) % 3];
                sys::N_VLinearSum(a, x, b, y, out);
                return "linearsum";
            }
        }
    }
    [
        "const",
        "prod",
        "div",
        "abs",
        "inv",
        "addconst",
        "compare",
        "scale",
        "scale 1",
        "scale -1",
        "scale in place",
        "prod in place",
    ][k]
}

/// SUNDIALS' serial vectors of `x, y, z` after element-wise op `k`: the bits to match.
fn serial_after(ctx: &Ctx, k: usize, [x, y, z]: [&[f64]; 3]) -> [V; 3] {
    let serial = [V::serial(ctx, x), V::serial(ctx, y), V::serial(ctx, z)];
    element_op(k, [serial[0].raw, serial[1].raw, serial[2].raw]);
    serial
}

#[test]
fn element_wise_ops_give_the_serial_vectors_bits_on_any_thread_count() {
    let ctx = Ctx::new();
    let [x, y, z, _] = inputs();
    for k in 0..ELEMENT_OPS {
        let serial = serial_after(&ctx, k, [&x, &y, &z]);
        let want: Vec<Vec<u64>> = serial.iter().map(V::bits).collect();
        for threads in [1, 2, 3] {
            let ours = [
                V::ours(&ctx, &x, 256),
                V::ours(&ctx, &y, 256),
                V::ours(&ctx, &z, 256),
            ];
            let name = on(threads, || {
                element_op(k, [ours[0].raw, ours[1].raw, ours[2].raw])
            });
            let got: Vec<Vec<u64>> = ours.iter().map(V::bits).collect();
            assert!(got == want, "{name} (op {k}) on {threads} threads");
            let work = Arc::new(VectorWork::default());
            let kin = [&x, &y, &z].map(|v| V::kin(&ctx, v, 256, None, &work));
            on(threads, || {
                element_op(k, [kin[0].raw, kin[1].raw, kin[2].raw])
            });
            let got: Vec<Vec<u64>> = kin.iter().map(V::bits).collect();
            assert!(got == want, "{name} (op {k}) queued on {threads} threads");
        }
    }
}

/// Every reduction of the vectors `[x, y, w]` (and the boolean ones' output vector).
fn reductions(v: &[sys::N_Vector; 4]) -> Vec<f64> {
    let [x, y, w, out] = *v;
    // SAFETY: the vectors are live, of one length and kind.
    unsafe {
        vec![
            sys::N_VDotProd(x, y),
            sys::N_VMaxNorm(x),
            sys::N_VWrmsNorm(x, w),
            sys::N_VWrmsNormMask(x, w, y),
            sys::N_VMin(x),
            sys::N_VWL2Norm(x, w),
            sys::N_VL1Norm(x),
            sys::N_VMinQuotient(x, y),
            f64::from(sys::N_VInvTest(x, out)),
            f64::from(sys::N_VInvTest(w, out)),
            f64::from(sys::N_VConstrMask(y, x, out)),
        ]
    }
}

/// The reductions of `inputs()` on our vectors of `chunk` entries per chunk, on `threads`.
fn ours_reduced(ctx: &Ctx, chunk: usize, threads: usize) -> (Vec<f64>, Vec<u64>) {
    reduced(&|v| V::ours(ctx, v, chunk), threads)
}

/// The reductions of `inputs()` on the vectors `make` makes of the whole inputs, on
/// `threads`, and the bits of the boolean reductions' output.
fn reduced(make: &dyn Fn(&[f64]) -> V, threads: usize) -> (Vec<f64>, Vec<u64>) {
    let [x, y, _, w] = inputs();
    let cmask: Vec<f64> = y.iter().map(|v| (v * 2.5).round()).collect();
    let v = [make(&x), make(&cmask), make(&w)];
    let out = make(&vec![0.0; N]);
    let r = on(threads, || {
        reductions(&[v[0].raw, v[1].raw, v[2].raw, out.raw])
    });
    (r, out.bits())
}

#[test]
fn reductions_match_the_serial_vector_and_are_bit_identical_on_any_thread_count() {
    let ctx = Ctx::new();
    let [x, y, _, w] = inputs();
    // A constraint vector: entries in {-2, -1, 0, 1, 2}, so the mask has work to do.
    let cmask: Vec<f64> = y.iter().map(|v| (v * 2.5).round()).collect();
    let serial = [
        V::serial(&ctx, &x),
        V::serial(&ctx, &cmask),
        V::serial(&ctx, &w),
    ];
    let out = V::serial(&ctx, &vec![0.0; N]);
    let want = reductions(&[serial[0].raw, serial[1].raw, serial[2].raw, out.raw]);
    assert_eq!(want[8], 0.0, "x has zeros: the inverse test fails");
    assert_eq!(want[9], 1.0, "w has none");
    assert_eq!(want[10], 0.0, "some constraints are violated");
    // One chunk: the serial vector's bits, on any thread count.
    for threads in [1, 2, 3] {
        let (got, mask) = ours_reduced(&ctx, N, threads);
        let same = got
            .iter()
            .zip(&want)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "one chunk, {threads} threads: {got:?} vs {want:?}");
        assert_eq!(mask, out.bits());
    }
    // Many chunks (20, in parallel): equal within round-off, and the same bits on 1, 2, 3.
    let (one, mask) = ours_reduced(&ctx, 250, 1);
    for (k, (a, b)) in one.iter().zip(&want).enumerate() {
        assert!(
            (a - b).abs() <= 1e-12 * b.abs().max(1.0),
            "reduction {k}: {a} vs {b}"
        );
    }
    assert_eq!(mask, out.bits());
    for threads in [2, 3] {
        let (got, _) = ours_reduced(&ctx, 250, threads);
        let same = got
            .iter()
            .zip(&one)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "{threads} threads: {got:?} vs {one:?}");
    }
}

#[test]
fn the_minimum_keeps_the_serial_semantics_across_chunks() {
    let ctx = Ctx::new();
    // The minimum in a later chunk, and a NaN that is not the first entry (skipped, as
    // the serial vector's `<` skips it); then a NaN first entry (kept, as there).
    let mut x = random(1000, 9);
    x[700] = -3.0;
    x[300] = f64::NAN;
    let min = |v: &V| -> f64 {
        // SAFETY: a live vector.
        unsafe { sys::N_VMin(v.raw) }
    };
    assert_eq!(min(&V::serial(&ctx, &x)), -3.0);
    assert_eq!(min(&V::ours(&ctx, &x, 100)), -3.0);
    x[0] = f64::NAN;
    assert!(min(&V::serial(&ctx, &x)).is_nan());
    assert!(min(&V::ours(&ctx, &x, 100)).is_nan());
}

/// The fused operations on our vectors or the serial ones (which run SUNDIALS' unfused
/// sequences), into fresh outputs; the outputs' bits and the dot products.
fn fused(make: &dyn Fn(&[f64]) -> V) -> (Vec<Vec<u64>>, Vec<f64>) {
    let xs: Vec<V> = (0..5).map(|k| make(&random(N, 10 + k))).collect();
    let zs: Vec<V> = (0..3).map(|k| make(&random(N, 20 + k))).collect();
    let mut raw: Vec<sys::N_Vector> = xs.iter().map(|v| v.raw).collect();
    let mut c = [0.7, 1.0, -1.0, 0.3, -2.5];
    let mut dots = [0.0; 4];
    let (mut y3, mut z3): (Vec<_>, Vec<_>) =
        (raw[1..4].to_vec(), zs.iter().map(|v| v.raw).collect());
    // SAFETY: live vectors of one length and kind; the arrays hold `nvec` entries.
    unsafe {
        let n = |k: usize| k as c_int;
        sys::N_VLinearCombination(n(5), c.as_mut_ptr(), raw.as_mut_ptr(), zs[0].raw);
        // In place: z = x_0 is also the output, with c_0 = 1 and c_0 != 1.
        sys::N_VLinearCombination(n(3), c[1..].as_mut_ptr(), raw.as_mut_ptr(), xs[0].raw);
        sys::N_VLinearCombination(n(3), c.as_mut_ptr(), raw[1..].as_mut_ptr(), xs[1].raw);
        // The output is also a later term: SUNDIALS' sequence reads it as updated.
        let mut with_z = vec![raw[2], raw[3], raw[4]];
        sys::N_VLinearCombination(n(3), c.as_mut_ptr(), with_z.as_mut_ptr(), xs[3].raw);
        sys::N_VScaleAddMulti(
            n(3),
            c.as_mut_ptr(),
            raw[4],
            y3.as_mut_ptr(),
            z3.as_mut_ptr(),
        );
        sys::N_VScaleAddMulti(
            n(3),
            c[2..].as_mut_ptr(),
            raw[0],
            y3.as_mut_ptr(),
            y3.as_mut_ptr(),
        );
        sys::N_VDotProdMulti(n(4), raw[0], raw[1..].as_mut_ptr(), dots.as_mut_ptr());
    }
    let bits = xs.iter().chain(&zs).map(V::bits).collect();
    (bits, dots.to_vec())
}

#[test]
fn fused_ops_give_the_bits_of_sundials_unfused_sequences() {
    let ctx = Ctx::new();
    let (want, want_dots) = fused(&|v| V::serial(&ctx, v));
    for threads in [1, 2, 3] {
        let (got, dots) = on(threads, || fused(&|v| V::ours(&ctx, v, N)));
        assert!(got == want, "{threads} threads");
        assert_eq!(dots, want_dots);
        let (got, dots) = on(threads, || fused(&|v| V::ours(&ctx, v, 300)));
        assert!(got == want, "{threads} threads, many chunks");
        for (a, b) in dots.iter().zip(&want_dots) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{a} vs {b}");
        }
        let work = Arc::new(VectorWork::default());
        let (kin, kin_dots) = on(threads, || fused(&|v| V::kin(&ctx, v, 300, None, &work)));
        assert!(kin == got, "{threads} threads, queued");
        assert_eq!(kin_dots, dots, "{threads} threads, queued");
    }
}

/// A long random sequence of element-wise operations, fused ones and reductions, on
/// vectors of one family (whose element-wise work waits in its queue and runs chunk by
/// chunk with the next reduction) gives the bits of the same sequence run an operation at
/// a time (each vector its own family), on 1, 2 and 3 threads: every reduction's result
/// and every final value. It makes fewer passes over memory.
#[test]
fn queued_work_gives_the_bits_of_each_operation_run_at_once() {
    let ctx = Ctx::new();
    let [x, y, z, w] = inputs();
    let run = |queued: bool, threads: usize| {
        let work = Arc::new(VectorWork::default());
        let make = |v: &Vec<f64>| {
            if queued {
                V::kin(&ctx, v, 256, None, &work)
            } else {
                V::ours(&ctx, v, 256)
            }
        };
        let vs = [make(&x), make(&y), make(&z), make(&w), make(&x)];
        let raw: Vec<sys::N_Vector> = vs.iter().map(|v| v.raw).collect();
        let seen = on(threads, || {
            let mut seen = Vec::new();
            let mut s = 0x2545_f491_4f6c_dd1d_u64;
            for step in 0..400 {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let k = (s >> 33) as usize % ELEMENT_OPS;
                let p = step % 3;
                element_op(k, [raw[p], raw[(p + 1) % 3], raw[(p + 2) % 3]]);
                let mut c = [0.5, -0.25, 1.0];
                let mut two = [raw[p], raw[3]];
                // SAFETY: live vectors of one length and kind; the arrays hold 2 entries.
                unsafe {
                    match (s >> 20) % 9 {
                        0 => seen.extend(reductions(&[raw[0], raw[1], raw[3], raw[4]])),
                        1 => {
                            let mut three = [raw[0], raw[1], raw[2]];
                            sys::N_VLinearCombination(
                                3,
                                c.as_mut_ptr(),
                                three.as_mut_ptr(),
                                raw[4],
                            );
                        }
                        2 => {
                            let mut outs = [raw[4], raw[(p + 1) % 3]];
                            sys::N_VScaleAddMulti(
                                2,
                                c.as_mut_ptr(),
                                raw[2],
                                two.as_mut_ptr(),
                                outs.as_mut_ptr(),
                            );
                        }
                        3 => {
                            let mut d = [0.0; 2];
                            sys::N_VDotProdMulti(2, raw[4], two.as_mut_ptr(), d.as_mut_ptr());
                            seen.extend(d);
                        }
                        // Keep the values finite and away from zero.
                        4 => {
                            sys::N_VAbs(raw[p], raw[p]);
                            sys::N_VAddConst(raw[p], 0.5, raw[p]);
                        }
                        _ => {}
                    }
                }
            }
            seen
        });
        let bits: Vec<Vec<u64>> = vs.iter().map(V::bits).collect();
        let seen: Vec<u64> = seen.iter().map(|v| v.to_bits()).collect();
        let passes = vs.iter().map(|v| {
            // SAFETY: a live vector made here.
            unsafe { super::content(v.raw) }.work.passes()
        });
        let passes: u64 = if queued {
            passes.take(1).sum()
        } else {
            passes.sum()
        };
        (seen, bits, passes)
    };
    let (want_seen, want_bits, at_once) = run(false, 1);
    assert!(want_seen.len() > 50);
    for threads in [1, 2, 3] {
        let (seen, bits, passes) = run(true, threads);
        assert!(seen == want_seen, "reductions on {threads} threads");
        assert!(bits == want_bits, "values on {threads} threads");
        assert!(passes < at_once, "{passes} passes queued against {at_once}");
    }
}

#[test]
fn clones_keep_length_and_chunks_and_array_pointers_can_be_replaced() {
    let ctx = Ctx::new();
    let x = random(1000, 5);
    let v = V::ours(&ctx, &x, 100);
    // SAFETY: live vectors; the replaced array outlives the vector's use of it, and is
    // unset before the vector is destroyed.
    unsafe {
        let c = V {
            raw: sys::N_VClone(v.raw),
            len: 1000,
        };
        assert_eq!(sys::N_VGetLength(c.raw), 1000);
        assert_eq!(
            sys::N_VGetVectorID(c.raw),
            sys::N_Vector_ID_SUNDIALS_NVEC_CUSTOM
        );
        sys::N_VScale(2.0, v.raw, c.raw);
        assert_eq!(sys::N_VL1Norm(c.raw), 2.0 * sys::N_VL1Norm(v.raw));
        let (mut lrw, mut liw) = (0, 0);
        sys::N_VSpace(c.raw, &mut lrw, &mut liw);
        assert_eq!(lrw, 1000);
        let e = sys::N_VCloneEmpty(v.raw);
        assert!(sys::N_VGetArrayPointer(e).is_null());
        let mut other = vec![1.0; 1000];
        sys::N_VSetArrayPointer(other.as_mut_ptr(), e);
        sys::N_VConst(3.0, e);
        sys::N_VSetArrayPointer(ptr::null_mut(), e);
        sys::N_VDestroy(e);
        assert!(other.iter().all(|&v| v == 3.0));
    }
}

/// The launcher of MPI workers that the integration tests use, shared with them.
#[path = "../../../tests/it/common/mpi.rs"]
#[allow(dead_code)]
mod mpi;

#[test]
fn slabs_of_a_global_vector_on_1_2_and_3_ranks() {
    for ranks in 1..=3 {
        mpi::on_ranks(ranks, module_path!(), "worker_slabs");
    }
}

#[test]
#[ignore = "an MPI worker: run by slabs_of_a_global_vector_on_1_2_and_3_ranks under mpiexec"]
fn worker_slabs() {
    let world = World::from_environment().expect("an MPI world");
    let (r, p) = (world.rank(), world.size());
    assert_eq!(p, mpi::asked_ranks(), "a different MPI than the build's");
    // Unequal parts that end mid-chunk.
    let part = N * r / p..N * (r + 1) / p;
    let ctx = Ctx::new();
    let slab = Slab::new(&world, part.len());
    let local = |v: &[f64], chunk: usize| V::part(&ctx, &v[part.clone()], chunk, Some(slab));
    let mine = |bits: &[u64]| bits[part.clone()].to_vec();

    // Lengths: global and local, kept by a clone.
    let x = random(N, 5);
    let v = local(&x, 100);
    // SAFETY: live vectors of this test.
    unsafe {
        assert_eq!(sys::N_VGetLength(v.raw), N as sys::sunindextype);
        assert_eq!(
            sys::N_VGetLocalLength(v.raw),
            part.len() as sys::sunindextype
        );
        let c = V {
            raw: sys::N_VClone(v.raw),
            len: part.len(),
        };
        assert_eq!(sys::N_VGetLength(c.raw), N as sys::sunindextype);
        sys::N_VAbs(v.raw, c.raw);
        let l1 = x.iter().map(|v| v.abs()).sum::<f64>();
        assert!((sys::N_VL1Norm(c.raw) - l1).abs() < 1e-12 * l1);
    }

    // Element-wise: the serial vector's bits on this rank's entries, on any thread count.
    let [x, y, z, _] = inputs();
    for k in 0..ELEMENT_OPS {
        let serial = serial_after(&ctx, k, [&x, &y, &z]);
        let want: Vec<Vec<u64>> = serial.iter().map(|v| mine(&v.bits())).collect();
        for threads in [1, 2, 3] {
            let ours = [local(&x, 256), local(&y, 256), local(&z, 256)];
            let name = on(threads, || {
                element_op(k, [ours[0].raw, ours[1].raw, ours[2].raw])
            });
            let got: Vec<Vec<u64>> = ours.iter().map(V::bits).collect();
            assert!(
                got == want,
                "{name} (op {k}) on rank {r} of {p}, {threads} threads"
            );
        }
    }

    // Reductions: the serial vector's within round-off, the same on every rank, and the
    // same bits on 1, 2 and 3 threads.
    let (want, want_mask) = reduced(&|v| V::serial(&ctx, v), 1);
    let (one, mask) = reduced(&|v| local(v, 250), 1);
    for (k, (a, b)) in one.iter().zip(&want).enumerate() {
        assert!(
            (a - b).abs() <= 1e-12 * b.abs().max(1.0),
            "reduction {k} on {p} ranks: {a} vs {b}"
        );
    }
    assert_eq!(mask, mine(&want_mask));
    let everywhere = world.all_gather(&one);
    for rank in everywhere.chunks_exact(one.len()) {
        assert!(rank
            .iter()
            .zip(&one)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }
    for threads in [2, 3] {
        let (got, _) = reduced(&|v| local(v, 250), threads);
        let same = got
            .iter()
            .zip(&one)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "{threads} threads: {got:?} vs {one:?}");
    }

    // The minimum's serial semantics across ranks: a NaN first entry (on rank 0) is the
    // result; a NaN first entry of a later rank is skipped; the minimum on the last rank.
    let mut x = random(N, 9);
    x[N - 3] = -3.0;
    for q in 1..p {
        x[N * q / p] = f64::NAN;
    }
    let min = |v: &V| -> f64 {
        // SAFETY: a live vector.
        unsafe { sys::N_VMin(v.raw) }
    };
    assert_eq!(min(&local(&x, 100)), -3.0);
    x[0] = f64::NAN;
    assert!(min(&local(&x, 100)).is_nan());

    // The fused operations: the serial bits on this rank's entries, dot products within
    // round-off.
    let (want, want_dots) = fused(&|v| V::serial(&ctx, v));
    let want: Vec<Vec<u64>> = want.iter().map(|b| mine(b)).collect();
    for threads in [1, 2, 3] {
        let (got, dots) = on(threads, || fused(&|v| local(v, 300)));
        assert!(got == want, "{threads} threads");
        for (a, b) in dots.iter().zip(&want_dots) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{a} vs {b}");
        }
    }
    world.barrier();
}

/// Passes over memory are counted per sweep: element-wise operations wait in the queue and
/// count nothing; the sweep that runs them with a reduction (or before a raw access)
/// counts each vector read once and each written once more, the reduction's own vectors
/// included; a reduction with nothing queued counts its own vectors. A linear combination
/// whose output is a later term runs SUNDIALS' unfused sequence (a scaling and two sums:
/// three calls).
#[test]
fn operations_count_their_passes_over_memory() {
    let ctx = Ctx::new();
    let work = std::sync::Arc::new(super::VectorWork::default());
    let make = |seed: u64| {
        // SAFETY: the context is live; no slab.
        let raw = unsafe { new(ctx.0, N, 300, None, &work) };
        assert!(!raw.is_null());
        let mut v = V { raw, len: N };
        v.set(&random(N, seed));
        v
    };
    let vs: Vec<V> = (0..4).map(make).collect();
    let mut raw: Vec<sys::N_Vector> = vs.iter().map(|v| v.raw).collect();
    let mut c = [0.5, -1.5, 2.0];
    let mut dots = [0.0; 3];
    let mut counts = Vec::new();
    let count = || (work.calls(), work.passes());
    counts.push(count());
    // SAFETY: live vectors of one length and kind; the arrays hold `nvec` entries.
    unsafe {
        let (x, y, z) = (raw[0], raw[1], raw[2]);
        sys::N_VLinearSum(0.5, x, 2.0, y, z);
        counts.push(count());
        sys::N_VLinearSum(0.5, x, 1.0, y, y);
        counts.push(count());
        sys::N_VDotProd(x, y);
        counts.push(count());
        sys::N_VWrmsNorm(x, y);
        counts.push(count());
        sys::N_VDotProdMulti(3, z, raw[..3].as_mut_ptr(), dots.as_mut_ptr());
        counts.push(count());
        sys::N_VLinearCombination(3, c.as_mut_ptr(), raw.as_mut_ptr(), raw[3]);
        counts.push(count());
        let (mut ys, mut zs) = (vec![raw[1], raw[2]], vec![raw[1], raw[3]]);
        sys::N_VScaleAddMulti(2, c.as_mut_ptr(), x, ys.as_mut_ptr(), zs.as_mut_ptr());
        counts.push(count());
        let mut with_z = vec![raw[0], raw[3], raw[1]];
        sys::N_VLinearCombination(3, c.as_mut_ptr(), with_z.as_mut_ptr(), raw[3]);
        counts.push(count());
        sys::N_VGetArrayPointer(raw[0]);
        counts.push(count());
        sys::N_VGetArrayPointer(raw[0]);
        counts.push(count());
    }
    let steps: Vec<(u64, u64)> = counts
        .windows(2)
        .map(|w| (w[1].0 - w[0].0, w[1].1 - w[0].1))
        .collect();
    // x, y, z, w are raw[0..4].
    let want = [
        (1, 0),
        (1, 0),
        // Both sums and the dot product: reads x, y; writes z, y.
        (1, 2 + 2),
        (1, 2),
        // Reads z, x, y.
        (1, 3),
        (1, 0),
        (1, 0),
        (3, 0),
        // The three queued calls: read x, y, z, w; write w, y.
        (0, 4 + 2),
        (0, 0),
    ];
    assert_eq!(steps, want);
}
