//! Scenes (the built-in catalogue, a file's text, `--set` overrides, validation, `demix
//! check`) and `demix run`, as functions of a scene's text and its overrides.

use crate::wait::{detached, to_py};
use demix::app::memory::MemoryEstimate;
use demix::app::run::{self as runs, RunOptions};
use demix::app::summary::Derived;
use demix::error::Error;
use demix::scene::{self, ValidScene};
use pyo3::prelude::*;
use std::path::PathBuf;

/// The scene of `text` with the `KEY=VALUE` overrides `sets`, validated (as `demix`'s
/// `SCENE --set KEY=VALUE ...`).
pub(crate) fn valid(text: &str, sets: &[String]) -> Result<ValidScene, Error> {
    Ok(scene::parse(text, sets)?.validate()?)
}

/// The built-in scenes: `(name, description)` of each, as `demix scenes` lists them.
#[pyfunction]
pub(crate) fn builtin_scenes() -> Vec<(String, String)> {
    scene::BUILTIN_SCENES
        .iter()
        .map(|(name, text)| {
            let desc = scene::parse(text, &[])
                .map(|s| s.description)
                .unwrap_or_else(|e| format!("(invalid: {e})"));
            (name.to_string(), desc)
        })
        .collect()
}

/// The text of a scene file or of a built-in scene, by path or name.
#[pyfunction]
pub(crate) fn load_text(py: Python<'_>, name_or_path: &str) -> PyResult<String> {
    scene::load_text(name_or_path).map_err(|e| to_py(py, e.into()))
}

/// The scene of `text` with `sets` applied, validated, as JSON (every key, defaults
/// filled in: what a run writes as `scene.json`). Raises `demix.SceneError`.
#[pyfunction]
pub(crate) fn validate(py: Python<'_>, text: &str, sets: Vec<String>) -> PyResult<String> {
    let sc = valid(text, &sets).map_err(|e| to_py(py, e))?;
    Ok(serde_json::to_string_pretty(sc.scene()).expect("a scene serialises"))
}

/// `demix check`: the derived parameters and the memory estimate, as JSON.
#[pyfunction]
pub(crate) fn check(py: Python<'_>, text: String, sets: Vec<String>) -> PyResult<String> {
    let derived = detached(py, move |_| -> Result<String, Error> {
        let sc = valid(&text, &sets)?;
        MemoryEstimate::of(&sc).refuse_if_too_big()?;
        let info = Derived::new(&sc, &runs::scene_spectrum(&sc)?);
        Ok(serde_json::to_string_pretty(&info).expect("json"))
    })?;
    derived.map_err(|e| to_py(py, e))
}

/// `demix run` into `out` (`force`: replace an earlier run's outputs; `init`: start from
/// a snapshot); returns `summary.json`'s text. Ctrl-C checkpoints the run (as SIGINT does
/// to `demix run`) and raises `KeyboardInterrupt`; `demix resume` continues it.
#[pyfunction]
#[pyo3(signature = (text, sets, out, force=false, init=None))]
pub(crate) fn run(
    py: Python<'_>,
    text: String,
    sets: Vec<String>,
    out: PathBuf,
    force: bool,
    init: Option<PathBuf>,
) -> PyResult<String> {
    let summary = detached(py, move |flag| -> Result<String, Error> {
        let sc = valid(&text, &sets)?;
        let opts = RunOptions {
            out,
            force,
            init,
            quiet: true,
            interrupt: Some(flag),
        };
        let s = runs::run(sc, &opts)?;
        Ok(serde_json::to_string_pretty(&s).expect("json"))
    })?;
    summary.map_err(|e| to_py(py, e))
}
