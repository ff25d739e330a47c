//! `demix ensemble`: independent seeds of one coarsening scene, their observables
//! averaged output by output, and the coarsening exponent with its standard error.
//!
//! Seed `s` of `S..S+N-1` is the run `DIR/seed-NNNN/` (`NNNN` = `s`, at least four
//! digits) with `initial.seed = s`, made by a child `demix run` ([`batch`]). Every seed of
//! a scene has the same output times, so the means are taken at each output over all
//! seeds: a quantity undefined in some seed at some output (a uniform field has no domain
//! size) is left empty there rather than averaged over the others. The standard error is
//! the sample standard deviation over `sqrt(N)`. Written into `DIR`:
//!
//! - `ensemble.csv`: `t,seeds,` then `<q>_mean,<q>_stderr` for `q` = `L1`, `L2`,
//!   `interface_density`, `domains`, `entropy`;
//! - `ensemble_structure.csv`: `t,k,S_mean,S_stderr,count`;
//! - `coarsening.png`, `collapse.png` and, for an equilibrated run, `relaxation.png`
//!   ([`figures`]), from the means;
//! - `ensemble.md`: the report (see [`crate::app::studies::ensemble_report`]).
//!
//! [`batch`]: crate::app::studies::batch
//! [`figures`]: crate::app::report::figures

use crate::app::analyze;
use crate::app::report::curves::{Curves, Estimate, ShellPoint, Spectrum};
use crate::app::report::figures;
use crate::app::studies::batch::{cell, write_texts, Batch, BatchOptions, Done, Job};
use crate::app::studies::ensemble_report::{self as report, Fit, NoFit, Window};
use crate::error::{Error, Refusal, SceneError, StudyProblem};
use crate::number::fmt_f64;
use crate::scene::ValidScene;
use crate::stats::{mean_stderr, relaxation, RelaxationRule};
use std::path::PathBuf;

/// What `demix ensemble` is asked.
pub struct EnsembleOptions {
    /// How many seeds.
    pub seeds: usize,
    /// The first seed.
    pub first_seed: u64,
    /// The fit window.
    pub window: Window,
    /// The study directory and how its runs are run.
    pub batch: BatchOptions,
}

/// What [`ensemble`] found.
pub struct Ensemble {
    /// The seeds, in order.
    pub seeds: Vec<u64>,
    /// How each seed's run was brought to completion.
    pub done: Vec<Done>,
    /// Each seed's curves.
    pub runs: Vec<Curves>,
    /// Their means.
    pub mean: Curves,
    /// The exponent fit, or why there is none (too few outputs in the window).
    pub fit: Result<Fit, NoFit>,
    /// The files written (or found up to date), by name.
    pub files: Vec<String>,
}

impl Ensemble {
    /// One line: the seeds, how many ran now, the files, in the directory `out`.
    pub fn summary(&self, out: &std::path::Path) -> String {
        let ran = self.done.iter().filter(|d| **d != Done::Earlier).count();
        format!(
            "ensemble of {} seeds in {} ({ran} run now, {} complete earlier): {}",
            self.seeds.len(),
            out.display(),
            self.seeds.len() - ran,
            self.files.join(", ")
        )
    }
}

/// The run directory name of seed `s`.
pub fn seed_dir(s: u64) -> String {
    format!("seed-{s:04}")
}

/// Checks the counts of `opts` and the window against the scene's output times (a time
/// window must hold at least 3 of them).
pub fn check_options(scene: &ValidScene, opts: &EnsembleOptions) -> Result<(), SceneError> {
    if opts.seeds == 0 {
        return Err(SceneError::new("--seeds", "0", "a whole number >= 1"));
    }
    if opts.batch.jobs == 0 {
        return Err(SceneError::new("--jobs", "0", "a whole number >= 1"));
    }
    if opts.first_seed.checked_add(opts.seeds as u64 - 1).is_none() {
        return Err(SceneError::new(
            "--first-seed",
            opts.first_seed.to_string(),
            format!(
                "at most {} with {} seeds",
                u64::MAX - (opts.seeds as u64 - 1),
                opts.seeds
            ),
        ));
    }
    report::check_window(&opts.window, scene.output_times())
}

/// The jobs of the seeds.
fn jobs(opts: &EnsembleOptions) -> Vec<Job> {
    (0..opts.seeds as u64)
        .map(|k| opts.first_seed + k)
        .map(|s| Job {
            name: seed_dir(s),
            sets: vec![format!("initial.seed={s}")],
        })
        .collect()
}

/// The mean and standard error of each output's values across `runs`, or `None` where
/// some run has none.
fn column_mean(runs: &[&[Option<Estimate>]], i: usize) -> Option<Estimate> {
    let v: Option<Vec<f64>> = runs
        .iter()
        .map(|c| c.get(i).copied().flatten().map(|e| e.value))
        .collect();
    mean_stderr(&v?).map(|m| Estimate {
        value: m.mean,
        stderr: m.stderr,
    })
}

/// The means of `runs` (named by `names` in errors) at every output: every run must have
/// the same output times and the same shells.
pub fn average(runs: &[Curves], names: &[String]) -> Result<Curves, Error> {
    let first = runs.first().expect("an ensemble has a seed");
    let mismatch = |k: usize, what: &'static str| {
        Error::Refused(Refusal::Study(StudyProblem::Inconsistent {
            dir: PathBuf::from(&names[k]),
            what,
        }))
    };
    for (k, r) in runs.iter().enumerate() {
        if r.t != first.t {
            return Err(mismatch(k, "its output times differ from the first seed's"));
        }
        let same = r.structure.len() == first.structure.len()
            && r.structure.iter().zip(&first.structure).all(|(a, b)| {
                a.t == b.t
                    && a.shells.len() == b.shells.len()
                    && a.shells
                        .iter()
                        .zip(&b.shells)
                        .all(|(p, q)| p.k == q.k && p.count == q.count)
            });
        if !same {
            return Err(mismatch(k, "its S(k) shells differ from the first seed's"));
        }
    }
    let n = first.t.len();
    let mean_of = |pick: fn(&Curves) -> &Vec<Option<Estimate>>| -> Vec<Option<Estimate>> {
        let cols: Vec<&[Option<Estimate>]> = runs.iter().map(|r| pick(r).as_slice()).collect();
        (0..n).map(|i| column_mean(&cols, i)).collect()
    };
    let structure = first
        .structure
        .iter()
        .enumerate()
        .map(|(j, at)| Spectrum {
            t: at.t,
            shells: at
                .shells
                .iter()
                .enumerate()
                .map(|(q, sh)| {
                    let v: Vec<f64> = runs
                        .iter()
                        .map(|r| r.structure[j].shells[q].s.value)
                        .collect();
                    let m = mean_stderr(&v);
                    ShellPoint {
                        k: sh.k,
                        s: Estimate {
                            value: m.map_or(f64::NAN, |m| m.mean),
                            stderr: m.and_then(|m| m.stderr),
                        },
                        count: sh.count,
                    }
                })
                .filter(|p| p.s.value.is_finite())
                .collect(),
        })
        .collect();
    Ok(Curves {
        dim: first.dim,
        t: first.t.clone(),
        entropy: mean_of(|c| &c.entropy),
        l1: mean_of(|c| &c.l1),
        l2: mean_of(|c| &c.l2),
        interface_density: mean_of(|c| &c.interface_density),
        domains: mean_of(|c| &c.domains),
        structure,
        source: first.source,
    })
}

/// `ensemble.csv` of the means of `seeds` runs.
pub fn ensemble_csv(mean: &Curves, seeds: usize) -> String {
    let mut text = String::from("t,seeds");
    let cols = [
        ("L1", &mean.l1),
        ("L2", &mean.l2),
        ("interface_density", &mean.interface_density),
        ("domains", &mean.domains),
        ("entropy", &mean.entropy),
    ];
    for (name, _) in &cols {
        text.push_str(&format!(",{name}_mean,{name}_stderr"));
    }
    text.push('\n');
    for (i, t) in mean.t.iter().enumerate() {
        text.push_str(&format!("{},{seeds}", fmt_f64(*t)));
        for (_, col) in &cols {
            let e = col[i];
            text.push_str(&format!(
                ",{},{}",
                cell(e.map(|e| e.value)),
                cell(e.and_then(|e| e.stderr))
            ));
        }
        text.push('\n');
    }
    text
}

/// `ensemble_structure.csv` of the mean `S(k)`.
pub fn structure_csv(mean: &Curves) -> String {
    let mut text = String::from("t,k,S_mean,S_stderr,count\n");
    for at in &mean.structure {
        for sh in &at.shells {
            text.push_str(&format!(
                "{},{},{},{},{}\n",
                fmt_f64(at.t),
                fmt_f64(sh.k),
                cell(Some(sh.s.value)),
                cell(sh.s.stderr),
                sh.count
            ));
        }
    }
    text
}

/// Runs (or completes) the ensemble, then averages it and writes its outputs. Without an
/// exponent (a window with fewer than 3 outputs) the averages and pictures are written
/// all the same; `ensemble.md` is too, saying why, when the window is the default (a
/// window the user gave is their input's error: see [`NoFit::given`]).
pub fn ensemble(scene: &ValidScene, opts: &EnsembleOptions) -> Result<Ensemble, Error> {
    check_options(scene, opts)?;
    let batch = Batch::of(&opts.batch, "ensemble", scene, &["initial.seed"]);
    let jobs = jobs(opts);
    let _lock = batch.prepare(&jobs)?;
    let done = batch.run(&jobs)?;
    let names: Vec<String> = jobs
        .iter()
        .map(|j| batch.run_dir(j).display().to_string())
        .collect();
    let runs: Vec<Curves> = jobs
        .iter()
        .map(|j| analyze::run_curves(&batch.run_dir(j), None))
        .collect::<Result<_, _>>()?;
    let mean = average(&runs, &names)?;
    let seeds: Vec<u64> = (0..opts.seeds as u64)
        .map(|k| opts.first_seed + k)
        .collect();
    let fit = report::fit(scene, &opts.window, &mean, &runs);
    let entropy: Vec<f64> = mean
        .entropy
        .iter()
        .map(|e| e.map_or(f64::NAN, |e| e.value))
        .collect();
    let relax = relaxation(&mean.t, &entropy, &RelaxationRule::default());
    let mut texts = vec![
        ("ensemble.csv", ensemble_csv(&mean, runs.len())),
        ("ensemble_structure.csv", structure_csv(&mean)),
    ];
    if fit.as_ref().map_or_else(|no| !no.given(), |_| true) {
        let md = report::markdown(&report::Report {
            command: &opts.batch.command,
            scene,
            seeds: &seeds,
            runs: &runs,
            mean: &mean,
            fit: fit.as_ref(),
            relaxation: &relax,
        });
        texts.push(("ensemble.md", md));
    }
    let wrote = write_texts(&opts.batch.out, &texts, opts.batch.force)?;
    let name = &scene.scene().name;
    let mut files: Vec<String> = texts.iter().map(|t| t.0.to_string()).collect();
    if wrote
        || figures::PICTURES[..2]
            .iter()
            .any(|p| !opts.batch.out.join(p).exists())
    {
        let power = fit.as_ref().ok().map(|f| f.power_law());
        let span = fit.as_ref().ok().map(|f| f.span);
        let title = format!("{name}: mean of {} seeds", runs.len());
        figures::draw_all(&opts.batch.out, &title, &mean, power.as_ref(), span)?;
    }
    files.extend(
        figures::PICTURES
            .iter()
            .filter(|p| opts.batch.out.join(p).exists())
            .map(|p| p.to_string()),
    );
    Ok(Ensemble {
        seeds,
        done,
        runs,
        mean,
        fit,
        files,
    })
}
