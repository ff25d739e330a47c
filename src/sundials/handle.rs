//! What CVODE and IDA share: one integrator handle owning the SUNDIALS objects, the
//! options both take, one step, interpolation and the failure report. The entry points
//! that differ by name only are an [`Api`] table, one per [`Engine`].

use super::callbacks::Shared;
use super::context::{Context, LinSolver, Matrix, Vector};
use super::flags::{check, created, Failure, Integrator, SetupError};
use super::nvector::VectorCounts;
use super::nvector::{Slab, VectorWork};
use super::{Linear, OneStep, Options, Stats};
use crate::parallel::comm::World;
use std::ffi::{c_int, c_long, c_void};
use std::marker::PhantomData;
use std::sync::Arc;
use sundials_sys as sys;

/// A SUNDIALS entry point and its name (for the set-up error).
#[doc(hidden)]
pub struct Call<F> {
    pub(super) name: &'static str,
    pub(super) f: F,
}

type Mem = *mut c_void;

/// The entry points of one SUNDIALS integrator that CVODE and IDA both have.
#[doc(hidden)]
pub struct Api {
    pub(super) integrator: Integrator,
    pub(super) create: Call<unsafe fn(sys::SUNContext) -> Mem>,
    pub(super) free: unsafe extern "C" fn(*mut Mem),
    /// One internal step: `(mem, tout, tret, y, yp)`; CVODE has no `yp` (null).
    pub(super) one_step: unsafe fn(Mem, f64, &mut f64, sys::N_Vector, sys::N_Vector) -> c_int,
    pub(super) user_data: Call<unsafe extern "C" fn(Mem, *mut c_void) -> c_int>,
    pub(super) tolerances: Call<unsafe extern "C" fn(Mem, f64, sys::N_Vector) -> c_int>,
    pub(super) max_order: Call<unsafe extern "C" fn(Mem, c_int) -> c_int>,
    pub(super) max_steps: Call<unsafe extern "C" fn(Mem, c_long) -> c_int>,
    pub(super) stop_time: Call<unsafe extern "C" fn(Mem, f64) -> c_int>,
    pub(super) initial_step: Call<unsafe extern "C" fn(Mem, f64) -> c_int>,
    pub(super) linear_solver:
        Call<unsafe extern "C" fn(Mem, sys::SUNLinearSolver, sys::SUNMatrix) -> c_int>,
    pub(super) get_dky: unsafe extern "C" fn(Mem, f64, c_int, sys::N_Vector) -> c_int,
    pub(super) last_step: unsafe extern "C" fn(Mem, *mut f64) -> c_int,
    pub(super) last_order: unsafe extern "C" fn(Mem, *mut c_int) -> c_int,
    pub(super) flag_name: fn(c_int) -> &'static str,
    /// The integrator's flag for a failed allocation (of the interpolation's vector).
    pub(super) mem_fail: c_int,
}

/// A SUNDIALS integrator kind ([`CvodeEngine`](super::CvodeEngine) or
/// [`IdaEngine`](super::IdaEngine)): the parameter that makes a [`Handle`] a CVODE or an IDA.
pub trait Engine {
    /// Its entry points.
    #[doc(hidden)]
    const API: &'static Api;
}

/// The integrator memory, freed by the integrator's own `free`.
struct Memory {
    raw: Mem,
    free: unsafe extern "C" fn(*mut Mem),
}

impl Drop for Memory {
    fn drop(&mut self) {
        // SAFETY: `raw` is the live memory made by the matching `create`, owned only here.
        unsafe { (self.free)(&mut self.raw) };
    }
}

/// A SUNDIALS integrator ([`Cvode`](super::Cvode) or [`Ida`](super::Ida)) on the problem
/// `P`, with its context, vectors, matrix and linear solver, all freed on drop.
///
/// Its state is either the whole vector (`'w` is then `'static`), or this rank's slab of a
/// global vector distributed over a [`World`] borrowed for `'w`
/// ([`DistributedCvode`](super::DistributedCvode)): the problem's callbacks then see the
/// local slab only, and the vectors' reductions combine across the world's ranks.
pub struct Handle<'w, E: Engine, P> {
    // The fields drop in this order: the integrator memory first (it refers to the solver,
    // the matrix and the vectors), the context after every object made in it, and the
    // callbacks' state last (the context's error handler and the solver point into it).
    mem: Memory,
    solver: Option<LinSolver>,
    matrix: Option<Matrix>,
    y: Vector,
    /// IDA's `y'`.
    yp: Option<Vector>,
    /// Vectors SUNDIALS was given at set-up: the tolerances, IDA's differential id.
    kept: Vec<Vector>,
    /// Entries per chunk of the vector operations.
    chunk: usize,
    /// The global vector the state is a slab of, if distributed.
    slab: Option<Slab>,
    /// The work of every vector of the handle and of the integrator's clones of them.
    work: Arc<VectorWork>,
    /// Wall seconds spent in the integrator's calls.
    wall_s: f64,
    ctx: Context,
    shared: Box<Shared<P>>,
    t: f64,
    engine: PhantomData<E>,
    /// The world the vectors' slab refers to outlives the handle.
    world: PhantomData<&'w World>,
}

impl<'w, E: Engine, P> Handle<'w, E, P> {
    /// A new integrator memory for `problem` from `(t0, y0)`, with the pattern and linear
    /// solver kind the callbacks need, before any SUNDIALS call but `create`. `yp0` is
    /// IDA's `y'`; `kept` the values of the set-up vectors, the tolerances first; `chunk`
    /// the entries per chunk of the vector operations; `world` the world whose ranks hold
    /// the slabs of a distributed state (every rank then calls this at once, with its own
    /// slab), if any.
    pub(super) fn create(
        problem: P,
        (col_ptr, row_idx): (&[usize], &[usize]),
        linear: Linear,
        (t0, y0, yp0): (f64, &[f64], Option<&[f64]>),
        kept: &[&[f64]],
        chunk: usize,
        world: Option<&'w World>,
    ) -> Result<Self, SetupError> {
        let api = E::API;
        let n = y0.len();
        let slab = world.map(|w| Slab::new(w, n));
        let mut shared = Box::new(Shared::new(problem, col_ptr, row_idx, linear, n));
        // SAFETY: the `Shared` lives in a heap allocation that does not move and is
        // dropped after the context (field order of `Handle`).
        let ctx = unsafe { Context::new::<P>(shared.as_user_data())? };
        // SAFETY: the slab's world is borrowed for the handle's life, which owns the
        // vectors and (through the integrator and solver) every clone of them; the slab
        // was made for `n` local entries, the length of every vector here.
        let work = Arc::new(VectorWork::default());
        let vector = |v: &[f64]| unsafe { Vector::from_slice(&ctx, v, chunk, slab, &work) };
        let y = vector(y0)?;
        let yp = yp0.map(vector).transpose()?;
        let kept = kept
            .iter()
            .map(|v| vector(v))
            .collect::<Result<Vec<_>, _>>()?;
        let c = &api.create;
        // SAFETY: `ctx` is live; a non-null result is a fresh memory, owned at once.
        let raw = created(unsafe { (c.f)(ctx.raw()) }, c.name)?;
        Ok(Handle {
            mem: Memory {
                raw,
                free: api.free,
            },
            solver: None,
            matrix: None,
            y,
            yp,
            kept,
            chunk,
            slab,
            work,
            wall_s: 0.0,
            ctx,
            shared,
            t: t0,
            engine: PhantomData,
            world: PhantomData,
        })
    }

    /// The raw memory, state `y` and IDA's `y'` (or null), for the engine's own calls.
    pub(super) fn raw(&self) -> (Mem, sys::N_Vector, sys::N_Vector) {
        let yp = self.yp.as_ref().map_or(std::ptr::null_mut(), Vector::raw);
        (self.mem.raw, self.y.raw(), yp)
    }

    /// The raw `k`-th kept vector, for the engine's own set-up calls.
    pub(super) fn kept(&self, k: usize) -> sys::N_Vector {
        self.kept[k].raw()
    }

    /// The options both integrators take, after their `Init`: the callbacks' state as user
    /// data, the tolerances (`atol` is the first kept vector), the order and step limits.
    pub(super) fn configure(&mut self, opts: &Options) -> Result<(), SetupError> {
        let api = E::API;
        let mem = self.mem.raw;
        let data = self.shared.as_user_data();
        let atol = self.kept[0].raw();
        // SAFETY: `mem` is live and initialised; `data` is the `Shared` that outlives it;
        // `atol` is a live vector of the state's length.
        unsafe {
            let c = &api.user_data;
            check((c.f)(mem, data), c.name)?;
            let c = &api.tolerances;
            check((c.f)(mem, opts.rtol, atol), c.name)?;
            let c = &api.max_order;
            check((c.f)(mem, opts.max_order as c_int), c.name)?;
            let c = &api.max_steps;
            check((c.f)(mem, opts.max_steps as c_long), c.name)?;
            let c = &api.stop_time;
            check((c.f)(mem, opts.stop_time), c.name)?;
            if let Some(h0) = opts.initial_step {
                let c = &api.initial_step;
                check((c.f)(mem, h0), c.name)?;
            }
        }
        Ok(())
    }

    /// Attaches `solver` (and its `matrix`, if matrix-based), owned from now on.
    pub(super) fn attach(
        &mut self,
        matrix: Option<Matrix>,
        solver: LinSolver,
    ) -> Result<(), SetupError> {
        let c = &E::API.linear_solver;
        let m = matrix.as_ref().map_or(std::ptr::null_mut(), Matrix::raw);
        let ls = solver.raw();
        (self.matrix, self.solver) = (matrix, Some(solver));
        // SAFETY: `mem`, `ls` and `m` (or null) are live and now owned by `self`, so they
        // outlive the memory's use of them.
        check(unsafe { (c.f)(self.mem.raw, ls, m) }, c.name)
    }

    /// The context, for the engine's linear solver.
    pub(super) fn context(&self) -> &Context {
        &self.ctx
    }

    /// The state vector, for the engine's linear solver.
    pub(super) fn state_vector(&self) -> &Vector {
        &self.y
    }

    /// The callbacks' state as user data.
    pub(super) fn user_data(&mut self) -> *mut c_void {
        self.shared.as_user_data()
    }

    /// Runs the integrator call `solve(mem, tret)` from the current time and records the
    /// time it returns. A negative flag becomes the [`Failure`].
    ///
    /// # Safety
    /// `solve` must be a call on `mem` of this engine with live vectors of this handle.
    pub(super) unsafe fn solve(
        &mut self,
        solve: impl FnOnce(Mem, &mut f64) -> c_int,
    ) -> Result<f64, Failure> {
        self.shared.clear();
        let mut tret = self.t;
        let start = std::time::Instant::now();
        // No Rust reference to `shared` is held across the call, so the callbacks may take one.
        let flag = solve(self.mem.raw, &mut tret);
        self.wall_s += start.elapsed().as_secs_f64();
        self.t = tret;
        if flag >= 0 {
            Ok(tret)
        } else {
            Err(self.failure(flag, tret))
        }
    }

    /// The failure for `flag` at `t`.
    pub(super) fn failure(&mut self, flag: c_int, t: f64) -> Failure {
        let api = E::API;
        self.shared
            .failure(api.integrator, flag, (api.flag_name)(flag), t)
    }

    /// Takes one internal step towards `tout` (never past the stop time) and returns the
    /// time reached; the state is then the integrator's at that time.
    pub fn step(&mut self, tout: f64) -> Result<f64, Failure> {
        let api = E::API;
        let (_, y, yp) = self.raw();
        // SAFETY: `one_step` is this engine's, on its live memory and vectors.
        unsafe { self.solve(|mem, tret| (api.one_step)(mem, tout, tret, y, yp)) }
    }

    /// The interpolated state at `t` (within the last step) into `out`.
    pub fn interpolate(&mut self, t: f64, out: &mut [f64]) -> Result<(), Failure> {
        assert_eq!(
            out.len(),
            self.shared.n,
            "interpolation into a vector of another length"
        );
        let api = E::API;
        let fail = |code, flag, detail| Failure {
            integrator: api.integrator,
            code,
            flag,
            t,
            detail,
        };
        // Its own counter: the integrator's vector work is that of its calls (an
        // interpolation is not one of them; see `wall_seconds`).
        let uncounted = Arc::new(VectorWork::default());
        // SAFETY: the slab is the state's, whose world outlives the handle and so `tmp`.
        let tmp = unsafe { Vector::from_slice(&self.ctx, out, self.chunk, self.slab, &uncounted) };
        let mut tmp = tmp.map_err(|_| {
            fail(
                api.mem_fail,
                "MEM_FAIL",
                "no memory for the interpolated state".into(),
            )
        })?;
        // SAFETY: `mem` is live; `tmp` is a live vector of the state's length.
        let flag = unsafe { (api.get_dky)(self.mem.raw, t, 0, tmp.raw()) };
        if flag < 0 {
            let detail = format!("interpolation at t = {t} outside the last step");
            return Err(fail(flag, "BAD_T", detail));
        }
        out.copy_from_slice(tmp.as_mut_slice());
        Ok(())
    }

    /// Wall seconds spent in the integrator's calls so far (stepping, callbacks included;
    /// not interpolation).
    pub fn wall_seconds(&self) -> f64 {
        self.wall_s
    }

    /// The vector operations the integrator ran so far (on its state and its clones of it;
    /// not the interpolations'): how many, their passes over memory and the wall seconds
    /// inside them.
    pub fn vector_work(&self) -> VectorCounts {
        VectorCounts {
            calls: self.work.calls(),
            passes: self.work.passes(),
            seconds: self.work.seconds(),
        }
    }

    /// The current time.
    pub fn t(&self) -> f64 {
        self.t
    }

    /// The global length of the state: the sum of every rank's slab, or the state's length
    /// if not distributed.
    pub fn global_len(&self) -> usize {
        self.slab.map_or(self.shared.n, |s| s.global_len())
    }

    /// The current state (this rank's slab of it, if distributed).
    pub fn y(&self) -> &[f64] {
        self.y.as_slice()
    }

    /// The problem.
    pub fn problem(&self) -> &P {
        &self.shared.problem
    }

    /// The problem, mutably.
    pub fn problem_mut(&mut self) -> &mut P {
        &mut self.shared.problem
    }

    /// The linear solver kind.
    pub(super) fn linear(&self) -> Linear {
        self.shared.linear
    }

    /// The counter that `get` reads, 0 if it fails.
    pub(super) fn count(&self, get: unsafe extern "C" fn(Mem, *mut c_long) -> c_int) -> u64 {
        let mut v: c_long = 0;
        // SAFETY: `mem` is live; the getter writes one long.
        if unsafe { get(self.mem.raw, &mut v) } < 0 {
            0
        } else {
            v as u64
        }
    }

    /// Statistics with the last step size and order filled in, the counters 0.
    pub(super) fn last_step(&self) -> Stats {
        let api = E::API;
        let mut h = 0.0;
        let mut q: c_int = 0;
        // SAFETY: `mem` is live; each getter writes one value.
        unsafe {
            (api.last_step)(self.mem.raw, &mut h);
            (api.last_order)(self.mem.raw, &mut q);
        }
        Stats {
            last_step: h,
            last_order: q.max(0) as u64,
            ..Default::default()
        }
    }
}

impl<E: Engine, P> OneStep for Handle<'_, E, P> {
    fn time(&self) -> f64 {
        self.t()
    }
    fn one_step(&mut self, tout: f64) -> Result<f64, Failure> {
        self.step(tout)
    }
    fn state(&self) -> &[f64] {
        self.y()
    }
    fn state_at(&mut self, t: f64, out: &mut [f64]) -> Result<(), Failure> {
        self.interpolate(t, out)
    }
}
