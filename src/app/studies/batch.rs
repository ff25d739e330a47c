//! A study of many runs of one scene (`demix ensemble`, `relaxation`, `tolerance`,
//! `critical`): each run a child `demix run` (or `demix sample`, [`ChildKind`]) into its
//! own directory under the study directory, `jobs` at a time, and the whole resumable.
//!
//! The study directory holds the scene as validated (`<kind>-scene.json`), from which
//! every child runs with its own `--set` overrides (the seed, the temperature). Running
//! the same study again skips the complete runs (`summary.json` with status complete; a
//! sampler's, which it writes only when complete),
//! resumes the interrupted ones (`demix resume`, from their checkpoint) and starts the
//! rest; a study directory made for another scene is refused, compared without the keys
//! the study varies. Each child's rayon pool gets `RAYON_NUM_THREADS` = cores / jobs (at
//! least 1), so the children share the machine instead of each taking all of it.

use crate::app::summary::{Status, Summary};
use crate::error::{Error, Refusal, SceneError, StudyProblem};
use crate::io::atomic::{writable_dir, write_atomic};
use crate::io::lock::DirLock;
use crate::number::fmt_f64;
use crate::scene::ValidScene;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One run of a study.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// Its directory's name under the study directory.
    pub name: String,
    /// Its `--set` overrides of the study's scene.
    pub sets: Vec<String>,
}

impl Job {
    /// This job's scene: `base` with its overrides, validated.
    pub fn scene(&self, base: &ValidScene) -> Result<ValidScene, SceneError> {
        let text = serde_json::to_string(base.scene()).expect("scene serialises");
        crate::scene::parse(&text, &self.sets)?.validate()
    }

    /// The job at initial temperature `t`, in `T-<t>`.
    pub fn at_temperature(t: f64) -> Self {
        Job {
            name: format!("T-{}", fmt_f64(t)),
            sets: vec![format!("initial.temperature={}", fmt_f64(t))],
        }
    }
}

/// How a run of the study was brought to completion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Done {
    /// It was complete already.
    Earlier,
    /// It was started now.
    Ran,
    /// It was interrupted earlier and resumed now.
    Resumed,
}

/// What every study of child runs (`ensemble`, `relaxation`, `tolerance`) is given.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    /// The demix executable the runs use.
    pub demix: PathBuf,
    /// The study directory.
    pub out: PathBuf,
    /// Runs at a time.
    pub jobs: usize,
    /// Replace study outputs that would change (the runs are kept).
    pub force: bool,
    /// No progress lines.
    pub quiet: bool,
    /// MPI ranks of each child (1: no launcher).
    pub ranks: usize,
    /// The command line, for the report's first line.
    pub command: String,
    /// Set by SIGINT or SIGTERM.
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// A study of many runs: where, of what, and how many at a time.
pub struct Batch<'a> {
    /// The demix executable the children run.
    pub demix: &'a Path,
    /// The study directory.
    pub dir: &'a Path,
    /// The study's kind, naming its scene file `<kind>-scene.json`.
    pub kind: &'static str,
    /// The scene, with every override but the ones the jobs set.
    pub scene: &'a ValidScene,
    /// Dotted keys the jobs vary, left out when scenes are compared.
    pub varied: &'a [&'a str],
    /// Children at a time.
    pub jobs: usize,
    /// MPI ranks of each child (1: no launcher).
    pub ranks: usize,
    /// No progress lines.
    pub quiet: bool,
    /// Set by SIGINT or SIGTERM: no new child starts, the running ones are told to stop
    /// (they checkpoint).
    pub interrupt: Option<Arc<AtomicBool>>,
    /// What each child is: `demix run`, or `demix sample` with these flags.
    pub child: ChildKind,
}

/// The command a study's children run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ChildKind {
    /// `demix run`.
    Run,
    /// `demix sample` with these flags (its sweeps, burn-in, rows).
    Sample(Vec<String>),
}

impl<'a> Batch<'a> {
    /// The batch of a study of `kind` (its options `o`) of `scene`, whose jobs set the
    /// dotted keys `varied`.
    pub fn of(
        o: &'a BatchOptions,
        kind: &'static str,
        scene: &'a ValidScene,
        varied: &'a [&'a str],
    ) -> Self {
        Batch {
            demix: &o.demix,
            dir: &o.out,
            kind,
            scene,
            varied,
            jobs: o.jobs,
            ranks: o.ranks,
            quiet: o.quiet,
            interrupt: o.interrupt.clone(),
            child: ChildKind::Run,
        }
    }
}

/// The wall seconds the children of `jobs` in `dir` spent, summed, as their summaries
/// record them (a sampler's `wall_s`, a run's `solver.integrator_wall_s`: from the last
/// start or resume on; a resumed child's earlier parts are not in it): a study's cost.
pub fn children_wall_s(dir: &Path, jobs: &[Job]) -> f64 {
    jobs.iter()
        .filter_map(|j| read_value(&dir.join(&j.name).join("summary.json")))
        .filter_map(|v| {
            (v.get("wall_s"))
                .or_else(|| v.pointer("/solver/integrator_wall_s"))
                .and_then(Value::as_f64)
        })
        .sum()
}

/// A report's sentence on the ranks its children ran on ([`Batch::ranks_used`]).
pub fn ranks_text(ranks: usize) -> String {
    match ranks {
        0 | 1 => "Each child ran on one process (no MPI ranks; threads: cores / jobs).".into(),
        r => format!("Each child ran on {r} MPI ranks (--ranks)."),
    }
}

/// The scene as JSON, as a run's `scene.json` holds it.
fn scene_value(scene: &ValidScene) -> Value {
    serde_json::to_value(scene.scene()).expect("a scene serialises")
}

/// `value` without the dotted `keys`.
fn without(mut value: Value, keys: &[&str]) -> Value {
    for key in keys {
        let (parent, last) = key.rsplit_once('.').unwrap_or(("", key));
        let pointer = if parent.is_empty() {
            String::new()
        } else {
            format!("/{}", parent.replace('.', "/"))
        };
        if let Some(Value::Object(map)) = value.pointer_mut(&pointer) {
            map.remove(last);
        }
    }
    value
}

/// The JSON in the file at `path`, `None` when it cannot be read or parsed.
fn read_value(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

impl Batch<'_> {
    /// The study's scene file.
    pub fn scene_file(&self) -> PathBuf {
        self.dir.join(format!("{}-scene.json", self.kind))
    }

    /// Makes the study directory of `jobs`, or checks that it is this study's: an
    /// existing one must hold this scene (up to the varied keys) or be empty. A new study
    /// whose children would not fit this machine `jobs` at a time is refused first, so
    /// that it writes nothing (an existing one is refused by [`Batch::run`], for the
    /// children it has left). The study's lock (one study writes a directory at a time;
    /// each child run locks its own) is held until the returned guard drops.
    pub fn prepare(&self, jobs: &[Job]) -> Result<DirLock, Error> {
        self.check_ranks()?;
        if !self.scene_file().exists() {
            self.refuse_if_too_big(jobs, &(0..jobs.len()).collect::<Vec<_>>())?;
        }
        let lock = match self.dir.is_dir() {
            true => Some(DirLock::acquire(self.dir)?),
            false => None,
        };
        let file = self.scene_file();
        let refuse = |p| Error::Refused(Refusal::Study(p));
        if file.exists() {
            let ours = without(scene_value(self.scene), self.varied);
            let theirs = read_value(&file).map(|v| without(v, self.varied));
            if theirs.as_ref() != Some(&ours) {
                return Err(refuse(StudyProblem::OtherScene {
                    dir: self.dir.to_path_buf(),
                    file,
                }));
            }
            return lock.map_or_else(|| DirLock::acquire(self.dir), Ok);
        }
        if self.dir.exists() && crate::io::lock::holds_anything(self.dir)? {
            return Err(refuse(StudyProblem::NotAStudy {
                dir: self.dir.to_path_buf(),
                file: format!("{}-scene.json", self.kind),
            }));
        }
        writable_dir(self.dir)?;
        let lock = lock.map_or_else(|| DirLock::acquire(self.dir), Ok)?;
        let text = serde_json::to_string_pretty(self.scene.scene()).expect("scene serialises");
        write_atomic(&file, (text + "\n").as_bytes())?;
        Ok(lock)
    }

    /// Checks `ranks`: at least 1, and 1 for a sampler's children (one process).
    pub fn check_ranks(&self) -> Result<(), SceneError> {
        let r = self.ranks;
        if r == 0 {
            return Err(SceneError::new("--ranks", "0", "a whole number >= 1"));
        }
        if r > 1 && self.child != ChildKind::Run {
            return Err(SceneError::new(
                "--ranks",
                r.to_string(),
                "1 with the sampler (`demix sample` runs on one process; --method dynamics \
                 runs each child on ranks)",
            ));
        }
        Ok(())
    }

    /// The largest `ranks` the summaries of the children of `jobs` record (what the study
    /// used; 0 when none has a summary).
    pub fn ranks_used(&self, jobs: &[Job]) -> usize {
        jobs.iter()
            .filter_map(|j| read_value(&self.run_dir(j).join("summary.json")))
            .filter_map(|v| v.get("ranks").and_then(Value::as_u64))
            .max()
            .unwrap_or(0) as usize
    }

    /// The run directory of `job`.
    pub fn run_dir(&self, job: &Job) -> PathBuf {
        self.dir.join(&job.name)
    }

    /// What is left to do for `job`: `Some(true)` resume, `Some(false)` start, `None`
    /// nothing (complete). A failed run, or one of another scene, is an error.
    fn todo(&self, job: &Job) -> Result<Option<bool>, Error> {
        let dir = self.run_dir(job);
        let scene_json = dir.join("scene.json");
        if scene_json.exists() {
            let expected = job.scene(self.scene)?;
            let mut theirs = read_value(&scene_json);
            let mut expected = scene_value(&expected);
            // A sampler integrates nothing: `demix sample` names a stochastic method of its
            // own so that the scene's fluctuations validate.
            if self.child != ChildKind::Run {
                expected = without(expected, &["solver.method"]);
                theirs = theirs.map(|t| without(t, &["solver.method"]));
            }
            // RK4 runs record the step they chose.
            if let Some(t) = theirs.as_mut() {
                if expected.pointer("/solver/dt").is_none_or(Value::is_null) {
                    *t = without(t.take(), &["solver.dt"]);
                }
            }
            if theirs.as_ref() != Some(&expected) {
                return Err(Error::Refused(Refusal::Study(StudyProblem::OtherRun {
                    dir,
                })));
            }
        }
        let summary = dir.join("summary.json");
        if summary.exists() && self.child != ChildKind::Run {
            // A sampler writes its summary once, when complete.
            return Ok(None);
        }
        if summary.exists() {
            let s = Summary::read(&summary)?;
            return match s.status {
                Status::Complete => Ok(None),
                Status::Failed => Err(Error::RunFailed {
                    dir,
                    message: s.error.unwrap_or_else(|| "no error recorded".into()),
                }),
            };
        }
        Ok(Some(crate::io::checkpoint::exists(&dir)))
    }

    /// The command of `job`: a fresh run, or a resume.
    fn command(&self, job: &Job, resume: bool) -> Command {
        let dir = self.run_dir(job);
        let mut cmd = if self.ranks > 1 {
            let mut c = Command::new(crate::parallel::comm::launcher());
            c.arg("-n").arg(self.ranks.to_string()).arg(self.demix);
            c
        } else {
            Command::new(self.demix)
        };
        if resume {
            cmd.arg("resume").arg(&dir).arg("--quiet");
        } else {
            match &self.child {
                ChildKind::Run => cmd.arg("run"),
                ChildKind::Sample(flags) => cmd.arg("sample").args(flags),
            };
            cmd.arg(self.scene_file());
            for s in &job.sets {
                cmd.args(["--set", s]);
            }
            cmd.arg("--out").arg(&dir).arg("--quiet");
            // A directory left by a child stopped before its first checkpoint (its scene,
            // if written, is this one: see `todo`) is replaced. Only then: `--force` also
            // lets an RK4 step above its limit through, which that child had passed
            // without it.
            let left = std::fs::read_dir(&dir).is_ok_and(|mut d| d.next().is_some());
            if left {
                cmd.arg("--force");
            }
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let per = (cores / (self.jobs * self.ranks.max(1))).max(1);
        cmd.env("RAYON_NUM_THREADS", per.to_string());
        cmd.stdout(Stdio::null()).stderr(Stdio::inherit());
        cmd
    }

    fn interrupted(&self) -> bool {
        self.interrupt
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
    }

    /// Waits for `child`, telling it to stop (SIGTERM: it checkpoints) if the study is
    /// interrupted meanwhile. Its exit code.
    fn wait(&self, mut child: Child, what: &str) -> Result<Option<i32>, Error> {
        let mut told = false;
        loop {
            if let Some(status) = child
                .try_wait()
                .map_err(|e| Error::io(what.to_string(), e))?
            {
                return Ok(status.code());
            }
            if self.interrupted() && !told {
                told = true;
                let term = Command::new("kill")
                    .args(["-TERM", &child.id().to_string()])
                    .stderr(Stdio::null())
                    .status();
                if !term.is_ok_and(|s| s.success()) {
                    let _ = child.kill();
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Refuses the batch when its largest pending child, `jobs` of them side by side (each
    /// on its ranks), would need more memory than this machine has: each child checks its
    /// own estimate too, but not what its siblings will take.
    fn refuse_if_too_big(&self, jobs: &[Job], pending: &[usize]) -> Result<(), Error> {
        let mut largest: Option<crate::app::memory::MemoryEstimate> = None;
        for &k in pending {
            let sc = jobs[k].scene(self.scene)?;
            let e = match &self.child {
                ChildKind::Run => {
                    crate::app::memory::MemoryEstimate::for_run(&sc, self.ranks > 1, self.ranks)
                }
                ChildKind::Sample(flags) => crate::app::memory::MemoryEstimate::sampler(
                    &sc,
                    flags.iter().any(|f| f.contains("semigrand")),
                ),
            };
            if largest
                .as_ref()
                .is_none_or(|l| e.on_machine(self.ranks) > l.on_machine(self.ranks))
            {
                largest = Some(e);
            }
        }
        match largest {
            Some(e) => e.refuse_if_too_big_at_once(self.ranks, self.jobs.min(pending.len())),
            None => Ok(()),
        }
    }

    /// Brings every job to completion, `jobs` at a time; how each was done, in order.
    pub fn run(&self, jobs: &[Job]) -> Result<Vec<Done>, Error> {
        let todo: Vec<Option<bool>> = jobs
            .iter()
            .map(|j| self.todo(j))
            .collect::<Result<_, _>>()?;
        let done: Mutex<Vec<Option<Done>>> = Mutex::new(
            todo.iter()
                .map(|t| t.is_none().then_some(Done::Earlier))
                .collect(),
        );
        let failure: Mutex<Option<Error>> = Mutex::new(None);
        let next = AtomicUsize::new(0);
        let pending: Vec<usize> = (0..jobs.len()).filter(|&k| todo[k].is_some()).collect();
        self.refuse_if_too_big(jobs, &pending)?;
        let total = jobs.len();
        let worker = || loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(&k) = pending.get(i) else { break };
            if self.interrupted() || failure.lock().expect("lock").is_some() {
                break;
            }
            let (job, resume) = (&jobs[k], todo[k] == Some(true));
            let dir = self.run_dir(job);
            let what = format!("running {} for {}", self.demix.display(), dir.display());
            let start = Instant::now();
            let code = self
                .command(job, resume)
                .spawn()
                .map_err(|e| Error::io(what.clone(), e))
                .and_then(|child| self.wait(child, &what));
            let outcome = match code {
                Ok(Some(0)) => Ok(if resume { Done::Resumed } else { Done::Ran }),
                // Interrupted (it checkpointed): the study is incomplete, to be resumed.
                Ok(Some(130)) => continue,
                Ok(None) if self.interrupted() => continue,
                Ok(code) => Err(Error::RunFailed {
                    dir: dir.clone(),
                    message: match code {
                        Some(c) => format!("demix exited with status {c}"),
                        None => "demix was killed by a signal (the same command again \
                                 resumes it from its checkpoint)"
                            .into(),
                    },
                }),
                Err(e) => Err(e),
            };
            match outcome {
                Ok(d) => {
                    let mut done = done.lock().expect("lock");
                    done[k] = Some(d);
                    let complete = done.iter().filter(|d| d.is_some()).count();
                    if !self.quiet {
                        eprintln!(
                            "demix {}: {} {} in {:.1} s ({complete} of {total} complete)",
                            self.kind,
                            job.name,
                            if resume {
                                "resumed and finished"
                            } else {
                                "finished"
                            },
                            start.elapsed().as_secs_f64()
                        );
                    }
                }
                Err(e) => {
                    failure.lock().expect("lock").get_or_insert(e);
                }
            }
        };
        std::thread::scope(|s| {
            for _ in 0..self.jobs.min(pending.len()) {
                s.spawn(worker);
            }
        });
        if let Some(e) = failure.into_inner().expect("lock") {
            return Err(e);
        }
        let done = done.into_inner().expect("lock");
        if done.iter().any(Option::is_none) {
            return Err(Error::StudyInterrupted {
                dir: self.dir.to_path_buf(),
                finished: done.iter().filter(|d| d.is_some()).count(),
                total,
            });
        }
        Ok(done.into_iter().map(|d| d.expect("all done")).collect())
    }
}

pub use crate::number::cell;

/// `text` without its "Written by" line (the command that wrote it).
fn without_command(text: &str) -> Vec<&str> {
    text.lines()
        .filter(|l| !l.starts_with("Written by `"))
        .collect()
}

/// Text outputs to write: each is written when missing or different (a report that
/// differs only in the command that wrote it is not), which without `force` is refused
/// for an existing file. Returns whether any was (re)written.
pub fn write_texts(dir: &Path, texts: &[(&str, String)], force: bool) -> Result<bool, Error> {
    let mut changed = Vec::new();
    for (name, text) in texts {
        let path = dir.join(name);
        match std::fs::read_to_string(&path) {
            Ok(old) if without_command(&old) == without_command(text) => {}
            Ok(_) if !force => {
                return Err(Error::Refused(Refusal::Study(StudyProblem::Exists(path))));
            }
            _ => changed.push((path, text)),
        }
    }
    for (path, text) in &changed {
        write_atomic(path, text.as_bytes())?;
    }
    Ok(!changed.is_empty())
}
