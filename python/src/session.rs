//! `demix._demix.Session`: a run held in process, one pass of its output loop at a time.
//!
//! The library's [`demix::app::run::Session`] lives on a worker thread of its own for its
//! whole life (SUNDIALS' handles stay on the thread that made them). Each method sends that
//! thread a job and waits for its answer without the GIL ([`crate::wait::wait`]).

use crate::scenes::valid;
use crate::wait::{lost, to_py, wait};
use demix::app::run::{Passed, RunOptions, Session as Run};
use demix::error::Error;
use demix::io::snapshot::Fields;
use demix::parallel::comm::World;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::any::Any;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};

/// What the worker answers: a job's result.
type Answer = Box<dyn Any + Send>;

/// A job for the worker: a function of the run.
type Job = Box<dyn for<'w> FnOnce(&mut Run<'w>) -> Answer + Send>;

/// How a worker's run is made: started from a scene, or resumed from a directory.
type Make = Box<dyn for<'w> FnOnce(&'w World, Arc<AtomicBool>) -> Result<Run<'w>, Error> + Send>;

/// A run in process (the Python class `demix._demix.Session`; `demix.Simulation` wraps it).
#[pyclass(module = "demix._demix")]
pub(crate) struct Session {
    jobs: Mutex<Option<Sender<Job>>>,
    answers: Mutex<Receiver<Answer>>,
    flag: Arc<AtomicBool>,
}

/// The fields of the state: the channels' names, their values particle-major, the
/// lattice's dimension and side `n`.
struct State {
    channels: Vec<&'static str>,
    fields: Vec<f64>,
    dim: usize,
    n: usize,
}

impl Session {
    /// Starts the worker thread, which makes its run with `make` and then serves jobs.
    fn spawn(py: Python<'_>, make: Make) -> PyResult<Session> {
        let flag = Arc::new(AtomicBool::new(false));
        let (job_tx, job_rx) = channel::<Job>();
        let (ans_tx, ans_rx) = channel::<Answer>();
        let f = Arc::clone(&flag);
        std::thread::Builder::new()
            .name("demix-session".into())
            .spawn(move || {
                let world = World::alone();
                let mut run = match make(&world, f) {
                    Ok(r) => {
                        let _ = ans_tx.send(Box::new(Ok::<(), Error>(())));
                        r
                    }
                    Err(e) => {
                        let _ = ans_tx.send(Box::new(Err::<(), Error>(e)));
                        return;
                    }
                };
                while let Ok(job) = job_rx.recv() {
                    if ans_tx.send(job(&mut run)).is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| {
                pyo3::exceptions::PyRuntimeError::new_err(format!("starting the engine: {e}"))
            })?;
        let ans_rx = Mutex::new(ans_rx);
        let made = wait(py, &ans_rx, &flag)?;
        let made = *made.downcast::<Result<(), Error>>().map_err(|_| lost(py))?;
        made.map_err(|e| to_py(py, e))?;
        Ok(Session {
            jobs: Mutex::new(Some(job_tx)),
            answers: ans_rx,
            flag,
        })
    }

    /// Runs `job` on the worker and waits for its answer (a Ctrl-C meanwhile sets the
    /// run's interrupt flag and is raised once the answer is in).
    fn call<T: Send + 'static>(
        &self,
        py: Python<'_>,
        job: impl for<'w> FnOnce(&mut Run<'w>) -> T + Send + 'static,
    ) -> PyResult<T> {
        let jobs = self.jobs.lock().map_err(|_| lost(py))?;
        let tx = jobs.as_ref().ok_or_else(|| {
            crate::wait::demix_exception(py, "DemixError", "the simulation is closed".into(), 2)
        })?;
        tx.send(Box::new(move |r: &mut Run<'_>| Box::new(job(r)) as Answer))
            .map_err(|_| lost(py))?;
        drop(jobs);
        let answer = wait(py, &self.answers, &self.flag)?;
        answer.downcast::<T>().map(|b| *b).map_err(|_| lost(py))
    }

    /// As [`Session::call`] for a job that can fail with a library error.
    fn try_call<T: Send + 'static>(
        &self,
        py: Python<'_>,
        job: impl for<'w> FnOnce(&mut Run<'w>) -> Result<T, Error> + Send + 'static,
    ) -> PyResult<T> {
        self.call(py, job)?.map_err(|e| to_py(py, e))
    }
}

#[pymethods]
impl Session {
    /// Sets up the run of the scene `text` with the overrides `sets` into `out`, as `demix
    /// run SCENE --set ... --out OUT [--force] [--init INIT]` does before integrating.
    #[staticmethod]
    #[pyo3(signature = (text, sets, out, force=false, init=None))]
    fn start(
        py: Python<'_>,
        text: String,
        sets: Vec<String>,
        out: PathBuf,
        force: bool,
        init: Option<PathBuf>,
    ) -> PyResult<Session> {
        Session::spawn(
            py,
            Box::new(move |world, flag| {
                let opts = RunOptions {
                    out,
                    force,
                    init,
                    quiet: true,
                    interrupt: Some(flag),
                };
                Run::start(world, valid(&text, &sets)?, &opts)
            }),
        )
    }

    /// Sets up the continuation of the run in `dir`, as `demix resume DIR` does.
    #[staticmethod]
    fn resume(py: Python<'_>, dir: PathBuf) -> PyResult<Session> {
        Session::spawn(
            py,
            Box::new(move |world, flag| Run::resume(world, &dir, true, Some(flag))),
        )
    }

    /// One pass of the output loop: `("output", k, t)` after writing output `k`,
    /// `("paused", -1, t)` after a timed checkpoint, `None` when every output is written.
    /// The pass that writes the last output also writes `summary.json`.
    fn step(&self, py: Python<'_>) -> PyResult<Option<(String, i64, f64)>> {
        self.try_call(py, |r| {
            let passed = r.pass()?;
            if passed.is_some() && r.done() {
                r.summary()?;
            }
            Ok(passed.map(|p| match p {
                Passed::Output { k, t } => ("output".to_string(), k as i64, t),
                Passed::Paused { t } => ("paused".to_string(), -1, t),
            }))
        })
    }

    /// The time of the state.
    fn t(&self, py: Python<'_>) -> PyResult<f64> {
        self.call(py, |r| r.t())
    }

    /// The scene's output times.
    fn output_times(&self, py: Python<'_>) -> PyResult<Vec<f64>> {
        self.call(py, |r| r.output_times().to_vec())
    }

    /// The number of outputs written.
    fn next_output(&self, py: Python<'_>) -> PyResult<usize> {
        self.call(py, |r| r.next_output())
    }

    /// The run's scene as `scene.json` holds it.
    fn scene_json(&self, py: Python<'_>) -> PyResult<String> {
        self.call(py, |r| {
            serde_json::to_string_pretty(r.scene().scene()).expect("a scene serialises")
        })
    }

    /// The run's directory.
    fn dir(&self, py: Python<'_>) -> PyResult<PathBuf> {
        self.call(py, |r| r.dir().to_path_buf())
    }

    /// Writes a checkpoint of the state now.
    fn checkpoint(&self, py: Python<'_>) -> PyResult<()> {
        self.try_call(py, |r| r.checkpoint())
    }

    /// The trace row of the state now: `trace.csv`'s header line and the row.
    fn trace_row(&self, py: Python<'_>) -> PyResult<String> {
        self.try_call(py, |r| r.trace_row())
    }

    /// `S(k)` of the state now: `(k, S, count)` per shell.
    fn structure_factor(&self, py: Python<'_>) -> PyResult<(Vec<f64>, Vec<f64>, Vec<u64>)> {
        self.try_call(py, |r| {
            let (_, co, _) = r.observe()?;
            let shells = &co.structure.shells;
            Ok((
                shells.iter().map(|s| s.k).collect(),
                shells.iter().map(|s| s.s).collect(),
                shells.iter().map(|s| s.count as u64).collect(),
            ))
        })
    }

    /// The fields of the state now, each a new float64 array shaped like the lattice
    /// (`a[iy, ix]`, `a[iz, iy, ix]`, as the npy snapshots): `x`, `U`, `T`, `mu` and, with
    /// surface tension, `mu_hat`.
    fn fields<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let st = self.try_call(py, |r| {
            let model = r.model().expect("a run in process is serial");
            let f = Fields::of(model, r.state())?;
            Ok(State {
                channels: f.channels().to_vec(),
                fields: f.values,
                dim: f.lattice.dim,
                n: f.lattice.n,
            })
        })?;
        let shape = vec![st.n; st.dim];
        let width = st.channels.len();
        let out = PyDict::new(py);
        for (c, name) in st.channels.iter().enumerate() {
            let v: Vec<f64> = st.fields.iter().skip(c).step_by(width).copied().collect();
            let a = PyArray1::from_vec(py, v).reshape(shape.clone())?;
            out.set_item(*name, a)?;
        }
        Ok(out)
    }

    /// Ends the worker (the run's directory lock is released). Later calls raise.
    fn close(&self) {
        if let Ok(mut jobs) = self.jobs.lock() {
            jobs.take();
        }
    }
}
