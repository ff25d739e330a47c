//! Waiting for the engine without the GIL, and the library's errors as Python exceptions.
//!
//! The engine's work runs on a worker thread. The calling thread waits for its answer with
//! the GIL released, waking every [`POLL`] to take the GIL and run Python's signal
//! handlers ([`Python::check_signals`]). A handler that raises (SIGINT's
//! `KeyboardInterrupt`) sets the run's interrupt flag, the same flag that SIGINT sets in
//! `demix run`: the driver pauses at its next step, checkpoints, and answers; the pending
//! exception is then raised in Python.

use demix::error::Error;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError};
use pyo3::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How often a waiting caller looks at Python's signals.
const POLL: Duration = Duration::from_millis(20);

/// The exception class `name` of the pure-Python module `demix._errors`, raised with
/// `message` (and the library's exit status as its `exit_code`).
pub(crate) fn demix_exception(py: Python<'_>, name: &str, message: String, code: i32) -> PyErr {
    let made = py
        .import("demix._errors")
        .and_then(|m| m.getattr(name))
        .and_then(|cls| cls.call1((message.clone(),)))
        .and_then(|e| e.setattr("exit_code", code).map(|_| e));
    match made {
        Ok(e) => PyErr::from_value(e),
        Err(_) => PyRuntimeError::new_err(message),
    }
}

/// A library error as a Python exception: invalid input as `demix.SceneError` (a
/// `ValueError`), an interrupt as `KeyboardInterrupt`, anything else as
/// `demix.DemixError`; each with the message the command line prints after `demix: error:`.
pub(crate) fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let code = e.exit_code();
    match e {
        Error::Scene(_) => demix_exception(py, "SceneError", e.to_string(), code),
        Error::Interrupted { .. } | Error::StudyInterrupted { .. } => {
            PyKeyboardInterrupt::new_err(e.to_string())
        }
        _ => demix_exception(py, "DemixError", e.to_string(), code),
    }
}

/// The answer of a worker that ended without one (it panicked): an error, not a crash.
pub(crate) fn lost(py: Python<'_>) -> PyErr {
    demix_exception(
        py,
        "DemixError",
        "the engine's thread ended without an answer (a bug: please report it)".into(),
        1,
    )
}

/// Waits for the answer on `rx` with the GIL released, checking signals every [`POLL`]
/// and once more at the end. A signal handler's exception sets `flag` (the engine pauses
/// at its next step) and is returned once the answer is in, in place of it: the engine's
/// state is then where the answer left it.
pub(crate) fn wait<T: Send>(
    py: Python<'_>,
    rx: &Mutex<Receiver<T>>,
    flag: &Arc<AtomicBool>,
) -> PyResult<T> {
    let mut raised: Option<PyErr> = None;
    let answer = loop {
        // Locked within each wait: a guard may not cross to the thread without the GIL.
        let got = py.detach(|| match rx.lock() {
            Ok(r) => r.recv_timeout(POLL),
            Err(_) => Err(RecvTimeoutError::Disconnected),
        });
        match got {
            Ok(a) => break a,
            Err(RecvTimeoutError::Timeout) => {
                if raised.is_none() {
                    if let Err(e) = py.check_signals() {
                        flag.store(true, Ordering::Relaxed);
                        raised = Some(e);
                    }
                }
            }
            Err(RecvTimeoutError::Disconnected) => return Err(raised.unwrap_or_else(|| lost(py))),
        }
    };
    flag.store(false, Ordering::Relaxed);
    if let Some(e) = raised {
        return Err(e);
    }
    py.check_signals()?;
    Ok(answer)
}

/// Runs `job` on a thread of its own with the GIL released (see [`wait`]), giving it the
/// interrupt flag that a Ctrl-C sets.
pub(crate) fn detached<T: Send + 'static>(
    py: Python<'_>,
    job: impl FnOnce(Arc<AtomicBool>) -> T + Send + 'static,
) -> PyResult<T> {
    let flag = Arc::new(AtomicBool::new(false));
    let (tx, rx) = std::sync::mpsc::channel();
    let f = Arc::clone(&flag);
    std::thread::Builder::new()
        .name("demix".into())
        .spawn(move || {
            let _ = tx.send(job(f));
        })
        .map_err(|e| PyRuntimeError::new_err(format!("starting the engine's thread: {e}")))?;
    wait(py, &Mutex::new(rx), &flag)
}
