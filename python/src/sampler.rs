//! `demix sample` and `demix resume` in process: the flags read as the command line's
//! parser reads them, then the library's samplers (pair exchanges, or `--ensemble
//! semigrand`) or a run's continuation, on a thread of their own with the GIL released
//! ([`crate::wait::detached`]), so that Ctrl-C sets their interrupt flag: they checkpoint
//! and stop, and `KeyboardInterrupt` is raised.

use crate::scenes::valid;
use crate::wait::{demix_exception, detached, to_py};
use demix::app::run;
use demix::app::sample::{self as pairs, semigrand, SampleSettings};
use demix::error::{Error, SceneError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// The flags of `demix sample` that take a value: their names, the value's name in the
/// command line's messages, and whether a value may start with `-` (a negative number).
const VALUED: &[(&str, &str, bool)] = &[
    ("sweeps", "SWEEPS", false),
    ("burn-in", "N", false),
    ("every", "N", false),
    ("ensemble", "ENSEMBLE", false),
    ("temperature", "TEMPERATURE", false),
    ("field", "FIELD", true),
    ("clusters", "CLUSTERS", false),
    ("set", "KEY=VALUE", false),
];

/// The flags of `demix sample` without a value (`--quiet` changes nothing in process).
const BARE: &[&str] = &["force", "quiet"];

/// `demix sample`'s flags, with the command line's defaults.
#[derive(Debug)]
struct Flags {
    sweeps: u64,
    burn_in: Option<u64>,
    every: Option<u64>,
    semigrand: bool,
    temperature: Option<f64>,
    field: f64,
    clusters: semigrand::Clusters,
    force: bool,
    sets: Vec<String>,
}

/// The command line's message for a flag given a value it cannot parse.
fn invalid(flag: &str, meta: &str, value: &str, why: &str) -> String {
    format!("invalid value '{value}' for '--{flag} <{meta}>'{why}")
}

/// `value` of `--flag` as a `T`, refused as the command line's parser refuses it.
fn number<T: std::str::FromStr>(flag: &str, meta: &str, value: &str) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    value
        .parse()
        .map_err(|e: T::Err| invalid(flag, meta, value, &format!(": {e}")))
}

/// One of `choices`, or the command line's message listing them.
fn choice<'c>(flag: &str, value: &str, choices: &[&'c str]) -> Result<&'c str, String> {
    choices
        .iter()
        .copied()
        .find(|c| *c == value)
        .ok_or_else(|| {
            let meta = flag.to_uppercase();
            let all = choices.join(", ");
            invalid(flag, &meta, value, &format!("\n  [possible values: {all}]"))
        })
}

impl Flags {
    /// The flags from `(name, value)` pairs: `--name value`, or `--name` alone where the
    /// value is `None`. Each refusal is the command line's message (its parser's first
    /// lines, without `error: `), which says these with exit status 2.
    fn parse(given: &[(String, Option<String>)]) -> Result<Flags, String> {
        let mut f = Flags {
            sweeps: 10_000,
            burn_in: None,
            every: None,
            semigrand: false,
            temperature: None,
            field: 0.0,
            clusters: semigrand::Clusters::Auto,
            force: false,
            sets: Vec::new(),
        };
        for (name, value) in given {
            if BARE.contains(&name.as_str()) {
                if let Some(v) = value {
                    return Err(format!("unexpected argument '{v}' found"));
                }
                f.force |= name == "force";
                continue;
            }
            let Some(&(flag, meta, negative)) = VALUED.iter().find(|v| v.0 == name) else {
                return Err(format!("unexpected argument '--{name}' found"));
            };
            let Some(v) = value.as_deref() else {
                return Err(format!(
                    "a value is required for '--{flag} <{meta}>' but none was supplied"
                ));
            };
            if v.len() > 1 && v.starts_with('-') && !negative {
                // The parser reads it as a flag: `--x` whole, `-x...` by its first letter.
                let shown = if v.starts_with("--") { v } else { &v[..2] };
                return Err(format!("unexpected argument '{shown}' found"));
            }
            match flag {
                "sweeps" => f.sweeps = number(flag, meta, v)?,
                "burn-in" => f.burn_in = Some(number(flag, meta, v)?),
                "every" => f.every = Some(number(flag, meta, v)?),
                "temperature" => f.temperature = Some(number(flag, meta, v)?),
                "field" => f.field = number(flag, meta, v)?,
                "ensemble" => {
                    f.semigrand = choice(flag, v, &["isolated", "semigrand"])? != "isolated"
                }
                "clusters" => {
                    f.clusters = match choice(flag, v, &["auto", "on", "off"])? {
                        "on" => semigrand::Clusters::On,
                        "off" => semigrand::Clusters::Off,
                        _ => semigrand::Clusters::Auto,
                    }
                }
                _ => f.sets.push(v.to_string()),
            }
        }
        Ok(f)
    }

    /// `demix sample` of the scene `text` with the overrides `sets` into `out`, as
    /// `sample_command` of the command line runs it; `summary.json`'s text.
    fn sample(
        self,
        text: &str,
        sets: Vec<String>,
        out: PathBuf,
        flag: Arc<AtomicBool>,
    ) -> Result<String, Error> {
        // As the command line: any stochastic method lets the scene's fluctuations
        // validate (the user's overrides come after, and win).
        let all: Vec<String> = std::iter::once("solver.method=euler_maruyama".to_string())
            .chain(sets)
            .chain(self.sets)
            .collect();
        let sc = valid(text, &all)?;
        let settings = SampleSettings::new(self.sweeps, self.burn_in, self.every)?;
        if self.semigrand {
            let opts = semigrand::SemigrandOptions {
                out,
                force: self.force,
                quiet: true,
                settings,
                temperature: self.temperature,
                field: self.field,
                clusters: self.clusters,
                interrupt: Some(flag),
            };
            let s = semigrand::sample(sc, &opts)?;
            return Ok(serde_json::to_string_pretty(&s).expect("json"));
        }
        for (name, given) in [
            ("--temperature", self.temperature.is_some()),
            ("--field", self.field != 0.0),
            ("--clusters", self.clusters != semigrand::Clusters::Auto),
        ] {
            if given {
                return Err(
                    SceneError::new(name, "given", "only with --ensemble semigrand").into(),
                );
            }
        }
        let opts = pairs::SampleOptions {
            out,
            force: self.force,
            quiet: true,
            settings,
            interrupt: Some(flag),
        };
        let s = pairs::sample(sc, &opts)?;
        Ok(serde_json::to_string_pretty(&s).expect("json"))
    }
}

/// `demix sample SCENE --set ... --out OUT` with `flags`, each `(name, value)` as
/// `--name value` (`None`: the bare flag `--name`); returns `summary.json`'s text. Flags
/// the command line refuses raise `demix.SceneError` with its message; Ctrl-C
/// checkpoints the chain (`resume` or `demix resume` continue it) and raises
/// `KeyboardInterrupt`.
#[pyfunction]
pub(crate) fn sample(
    py: Python<'_>,
    text: String,
    sets: Vec<String>,
    out: PathBuf,
    flags: Vec<(String, Option<String>)>,
) -> PyResult<String> {
    let f = Flags::parse(&flags).map_err(|m| demix_exception(py, "SceneError", m, 2))?;
    let summary = detached(py, move |flag| f.sample(&text, sets, out, flag))?;
    summary.map_err(|e| to_py(py, e))
}

/// `demix resume DIR`: continues the semigrand sampler, the pair-exchange sampler or the
/// run in `dir` from its checkpoint; returns which (`semigrand`, `sample` or `run`).
/// Ctrl-C checkpoints it again and raises `KeyboardInterrupt`.
#[pyfunction]
pub(crate) fn resume(py: Python<'_>, dir: PathBuf) -> PyResult<&'static str> {
    let done = detached(py, move |flag| -> Result<&'static str, Error> {
        if semigrand::is_semigrand_dir(&dir) {
            semigrand::resume_dir(&dir, true, Some(flag))?;
            Ok("semigrand")
        } else if pairs::is_sampler_dir(&dir) {
            pairs::resume_dir(&dir, true, Some(flag))?;
            Ok("sample")
        } else {
            run::resume(&dir, true, Some(flag))?;
            Ok("run")
        }
    })?;
    done.map_err(|e| to_py(py, e))
}

#[cfg(test)]
mod tests {
    use super::Flags;

    fn parse(given: &[(&str, Option<&str>)]) -> Result<Flags, String> {
        let v: Vec<(String, Option<String>)> = given
            .iter()
            .map(|(k, v)| (k.to_string(), v.map(str::to_string)))
            .collect();
        Flags::parse(&v)
    }

    #[test]
    fn flags_as_the_command_line_reads_them() {
        let f = parse(&[
            ("sweeps", Some("+400")),
            ("burn-in", Some("7")),
            ("field", Some("-1e-05")),
            ("ensemble", Some("semigrand")),
            ("force", None),
            ("set", Some("a=1")),
            ("set", Some("b=2")),
        ])
        .unwrap();
        assert_eq!((f.sweeps, f.burn_in, f.every), (400, Some(7), None));
        assert!(f.semigrand && f.force && f.field == -1e-5);
        assert_eq!(f.sets, ["a=1", "b=2"]);
        let no = |p: &[(&str, Option<&str>)]| parse(p).unwrap_err();
        assert_eq!(
            no(&[("foo", Some("3"))]),
            "unexpected argument '--foo' found"
        );
        assert_eq!(
            no(&[("sweeps", Some("400.0"))]),
            "invalid value '400.0' for '--sweeps <SWEEPS>': invalid digit found in string"
        );
        assert_eq!(
            no(&[("every", Some("-3"))]),
            "unexpected argument '-3' found"
        );
        assert_eq!(
            no(&[("force", Some("yes"))]),
            "unexpected argument 'yes' found"
        );
        assert!(no(&[("clusters", Some("On"))]).ends_with("[possible values: auto, on, off]"));
        assert!(no(&[("temperature", None)]).starts_with("a value is required for"));
    }
}
