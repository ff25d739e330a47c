//! `demix._demix`: the native half of the `demix` Python package.
//!
//! It holds no physics and no output logic of its own: scenes are parsed, overridden and
//! validated by the library's `scene` module, a run is the library's
//! [`demix::app::run::Session`] (the same driver as `demix run`), a sampler the library's
//! samplers (as `demix sample`, see [`sampler`]), and errors carry the library's messages. The engine runs on a thread of its own with the GIL released; the
//! calling thread waits, checking Python's signals, so that Ctrl-C interrupts a run at its
//! next step (see [`wait`]).

// The errors' conversion into Python exceptions, the scenes' functions and `run`, the
// samplers and `resume`.
mod sampler;
mod scenes;
mod session;
mod wait;

use pyo3::prelude::*;

/// The module `demix._demix`.
#[pymodule]
fn _demix(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(scenes::builtin_scenes, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::load_text, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::validate, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::check, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::run, m)?)?;
    m.add_function(wrap_pyfunction!(sampler::sample, m)?)?;
    m.add_function(wrap_pyfunction!(sampler::resume, m)?)?;
    m.add_class::<session::Session>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
