//! `demix sample`: Metropolis pair-exchange Monte Carlo of `exp(S / k_B)` at fixed totals
//! ([`crate::physics::sampler`]), written as a run is: `trace.csv`, `structure.csv` and
//! `snapshots/` at every `every` sweeps (the sweep in the `t` column), the acceptance
//! rates in `acceptance.csv`, the equilibrium window's files after the burn-in
//! ([`crate::io::equilibrium`]), checkpoints, and `summary.json`. `demix resume` continues
//! it. The semigrand ensemble's sampler (`--ensemble semigrand`) is [`semigrand`].

pub mod semigrand;

use crate::error::{Error, OutputOf, Refusal, SceneError};
use crate::io::atomic::{refuse_non_directory, write_atomic, write_json};
use crate::io::checkpoint::Checkpoint;
use crate::io::equilibrium::{EquilibriumLog, WINDOW_FILES};
use crate::io::lock::DirLock;
use crate::io::snapshot::{self, Fields, Format};
use crate::io::structure::StructureLog;
use crate::io::trace::{Counters, Trace};
use crate::number::fmt_f64;
use crate::physics::domains::Coarsening;
use crate::physics::model::Model;
pub use crate::physics::sampler::SampleSettings;
use crate::physics::sampler::{sweep, Chain, SamplerState};
use crate::scene::{SnapshotFormat, ValidScene};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Options of `demix sample` that are not part of the scene.
#[derive(Clone, Debug)]
pub struct SampleOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Replace the outputs of an earlier run in `out`.
    pub force: bool,
    /// No progress bar.
    pub quiet: bool,
    /// The chain's length and rows.
    pub settings: SampleSettings,
    /// Set by SIGINT or SIGTERM: checkpoint and stop.
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// `summary.json` of a sampler.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleSummary {
    /// Always `sample`.
    pub kind: String,
    /// The scene's name.
    pub scene: String,
    /// The settings.
    pub settings: SampleSettings,
    /// `k_B`.
    #[serde(rename = "k_B")]
    pub k_b: f64,
    /// The seed.
    pub seed: u64,
    /// The acceptance of the mass and the energy moves after the burn-in.
    pub acceptance: [f64; 2],
    /// The widths of the mass and the energy moves after the burn-in.
    pub widths: [f64; 2],
    /// Rows averaged (after the burn-in).
    pub samples: u64,
    /// The per-particle variances of `x` and `T` over the averaged rows, each with its
    /// standard error across rows.
    pub variance_x: Option<(f64, f64)>,
    /// See `variance_x`.
    pub variance_t: Option<(f64, f64)>,
    /// The mean `T` over the averaged rows.
    pub mean_t: Option<f64>,
    /// Relative change of the A-mass and of the energy `sum U + E_st` over the chain
    /// (every move keeps both; round-off).
    pub mass_drift_relative: f64,
    /// See `mass_drift_relative`.
    pub energy_drift_relative: f64,
    /// Wall seconds of the sweeps (this segment and earlier ones).
    pub wall_s: f64,
}

/// Demix writes these into a sampler's directory, with the equilibrium window's
/// ([`WINDOW_FILES`], after the burn-in); `--force` removes only these.
const OUTPUTS: &[&str] = &[
    "scene.json",
    "trace.csv",
    "structure.csv",
    "acceptance.csv",
    "summary.json",
    "checkpoint.bin",
    "checkpoint.json",
    "snapshots",
];

/// The header of `acceptance.csv`.
const ACCEPTANCE_HEADER: &str = "sweep,mass_acceptance,energy_acceptance,width_N,width_U";

/// Samples the scene into `opts.out`.
pub fn sample(scene: ValidScene, opts: &SampleOptions) -> Result<SampleSummary, Error> {
    let th = scene.thermal();
    if !(th.k_b > 0.0) {
        return Err(SceneError::new(
            "fluctuations.k_B",
            fmt_f64(th.k_b),
            "> 0 for demix sample (it samples exp(S / k_B))",
        )
        .into());
    }
    if !scene.scene().baths.is_empty() {
        return Err(SceneError::new(
            "baths",
            "a bath",
            "none for demix sample (it samples the isolated system's exp(S / k_B))",
        )
        .into());
    }
    crate::app::memory::MemoryEstimate::sampler(&scene, false).admit(1, opts.quiet)?;
    // One writer, as for a run: an existing directory locked before its files are looked
    // at, a new one once made.
    let mut lock = match opts.out.is_dir() {
        true => Some(DirLock::acquire(&opts.out)?),
        false => None,
    };
    prepare(&opts.out, opts.force)?;
    if lock.is_none() {
        lock = Some(DirLock::acquire(&opts.out)?);
    }
    let scene_json = serde_json::to_string_pretty(scene.scene()).expect("scene serialises") + "\n";
    write_atomic(&opts.out.join("scene.json"), scene_json.as_bytes())?;
    let model = scene.model();
    let y = scene.initial_state();
    let init = scene.initial();
    let fl = model.fluid();
    let t0 = fl.temperature(init.mass_fraction, y[1]);
    let chain = Chain::new(fl, th.k_b, th.seed, init.mass_fraction, t0);
    let at = Checkpoint {
        sampler: Some(SamplerState {
            settings: opts.settings,
            chain,
        }),
        ..Checkpoint::start(&scene_json, y)
    };
    let logs = SampleLogs {
        trace: Trace::sampler(),
        structure: StructureLog::default(),
        acceptance: crate::io::append::AppendCsv::new(ACCEPTANCE_HEADER),
        equilibrium: None,
    };
    let summary = Sampler::new(&scene, &model, at, logs, opts).run();
    drop(lock);
    summary
}

/// Continues the sampler in `dir` from its checkpoint `cp` (of the scene `scene`).
pub fn resume(
    dir: &Path,
    scene: &ValidScene,
    cp: Checkpoint,
    quiet: bool,
    interrupt: Option<Arc<AtomicBool>>,
) -> Result<SampleSummary, Error> {
    let state = cp.sampler.expect("a sampler's checkpoint");
    let model = scene.model();
    let lat = model.lattice();
    let acceptance =
        crate::io::append::AppendCsv::read_lines(&dir.join("acceptance.csv"), ACCEPTANCE_HEADER)?;
    let rows = cp.trace_rows.min(acceptance.len());
    let logs = SampleLogs {
        trace: Trace::read_sampler(&dir.join("trace.csv"), cp.trace_rows)?,
        structure: StructureLog::read(&dir.join("structure.csv"), cp.trace_rows)?,
        acceptance: crate::io::append::AppendCsv::resumed(ACCEPTANCE_HEADER, &acceptance[..rows]),
        equilibrium: match &cp.equilibrium {
            Some(acc) => Some(EquilibriumLog::read(dir, lat, acc.clone())?),
            None => None,
        },
    };
    let opts = SampleOptions {
        out: dir.to_path_buf(),
        force: true,
        quiet,
        settings: state.settings,
        interrupt,
    };
    Sampler::new(scene, &model, cp, logs, &opts).run()
}

/// Whether `dir` holds a sampler (its checkpoint has a chain): what `demix resume`
/// continues with [`resume_dir`] rather than as a run.
pub fn is_sampler_dir(dir: &Path) -> bool {
    Checkpoint::load(dir).is_ok_and(|(_, c)| c.sampler.is_some())
}

/// Continues the sampler in `dir`: its scene and checkpoint read and checked as a run's.
pub fn resume_dir(
    dir: &Path,
    quiet: bool,
    interrupt: Option<Arc<AtomicBool>>,
) -> Result<SampleSummary, Error> {
    let (scene, lock, cp) = open_to_resume(dir)?;
    crate::app::memory::MemoryEstimate::sampler(&scene, false).admit(1, quiet)?;
    let rows = cp.sampler.map_or(0, |s| s.settings.rows() as usize);
    if cp.next_output > rows {
        return Err(
            Refusal::Resume(crate::error::ResumeProblem::Complete(dir.to_path_buf())).into(),
        );
    }
    let summary = resume(dir, &scene, cp, quiet, interrupt);
    drop(lock);
    summary
}

/// A sampler's directory opened to resume: its scene (read and validated as a run's), its
/// lock, and its checkpoint (checked against the scene).
pub(crate) fn open_to_resume(dir: &Path) -> Result<(ValidScene, DirLock, Checkpoint), Error> {
    let text = std::fs::read_to_string(dir.join("scene.json")).map_err(|error| {
        Refusal::Resume(crate::error::ResumeProblem::NoScene {
            dir: dir.to_path_buf(),
            error,
        })
    })?;
    let scene = crate::scene::parse(&text, &[])?.validate()?;
    let lock = DirLock::acquire(dir)?;
    let cp = Checkpoint::read(dir, &text, &scene.physics())?;
    Ok((scene, lock, cp))
}

/// Refuses a non-empty `out` unless `force`, which removes demix's own files there; then
/// makes it and its `snapshots/`.
fn prepare(out: &Path, force: bool) -> Result<(), Error> {
    refuse_non_directory(out)?;
    if out.exists() {
        if crate::io::lock::holds_anything(out)? && !force {
            return Err(Refusal::OutputExists {
                dir: out.to_path_buf(),
                of: OutputOf::Run,
            }
            .into());
        }
        crate::app::run::remove_outputs(out, OUTPUTS)?;
        crate::app::run::remove_outputs(out, WINDOW_FILES)?;
    }
    crate::io::atomic::writable_dir(out)?;
    crate::io::atomic::writable_dir(&out.join("snapshots"))
}

/// The files a sampler appends to at every row.
struct SampleLogs {
    trace: Trace,
    structure: StructureLog,
    acceptance: crate::io::append::AppendCsv,
    equilibrium: Option<EquilibriumLog>,
}

/// The sweep loop, from a checkpoint to the last sweep.
struct Sampler<'a> {
    scene: &'a ValidScene,
    model: &'a Model,
    at: Checkpoint,
    logs: SampleLogs,
    opts: &'a SampleOptions,
    last_checkpoint: Instant,
}

impl<'a> Sampler<'a> {
    fn new(
        scene: &'a ValidScene,
        model: &'a Model,
        at: Checkpoint,
        logs: SampleLogs,
        opts: &'a SampleOptions,
    ) -> Self {
        Sampler {
            scene,
            model,
            at,
            logs,
            opts,
            last_checkpoint: Instant::now(),
        }
    }

    fn state(&self) -> SamplerState {
        self.at.sampler.expect("a sampler's checkpoint")
    }

    fn run(mut self) -> Result<SampleSummary, Error> {
        let settings = self.state().settings;
        let bar = crate::app::run::progress_bar(self.opts.quiet);
        let coef = self.model.mu_hat_coefficient();
        while self.at.next_output <= settings.rows() as usize {
            if self.at.next_output > 0 {
                let target = settings.sweep_of(self.at.next_output as u64);
                let mut st = self.state();
                while st.chain.sweeps < target {
                    let t0 = Instant::now();
                    let (fl, g) = (*self.model.fluid(), self.model.graph());
                    sweep(&fl, g, coef, &mut st.chain, &mut self.at.y);
                    if st.chain.sweeps <= settings.burn_in {
                        st.chain.tune();
                    } else {
                        // Every sweep after the burn-in is a sample; a row closes a block.
                        let lat = *self.model.lattice();
                        let n2 = 2 * lat.len();
                        let x: Vec<f64> = self.at.y[..n2].iter().step_by(2).copied().collect();
                        let sf = crate::physics::structure::structure_factor(&lat, &x);
                        let log = self
                            .logs
                            .equilibrium
                            .get_or_insert_with(|| EquilibriumLog::new(&lat));
                        log.sample(&fl, &self.at.y[..n2], &sf);
                    }
                    self.at.work.wall_s += t0.elapsed().as_secs_f64();
                    self.at.work.steps = st.chain.sweeps;
                    self.at.sampler = Some(st);
                    if is_set(&self.opts.interrupt) {
                        // The window's sums to this sweep, as the chain's state is: the
                        // checkpoint a row wrote held them to that row, and a chain resumed
                        // with those would lose the samples of the sweeps since.
                        let window = self.logs.equilibrium.as_ref();
                        self.at.equilibrium = window.map(|l| l.acc.clone());
                        self.save()?;
                        return Err(Error::Interrupted {
                            t: st.chain.sweeps as f64,
                            dir: self.opts.out.clone(),
                        });
                    }
                }
            }
            self.row()?;
            bar.set_position(
                (self.state().chain.sweeps as f64 / settings.sweeps as f64 * 1000.0) as u64,
            );
        }
        bar.finish_and_clear();
        let summary = self.summary();
        write_json(&self.opts.out.join("summary.json"), &summary)?;
        Ok(summary)
    }

    /// The row of the current sweep: trace, structure, acceptance, snapshot, window,
    /// checkpoint.
    fn row(&mut self) -> Result<(), Error> {
        let k = self.at.next_output;
        let st = self.state();
        let sweep_now = st.chain.sweeps as f64;
        let (lat, fl) = (*self.model.lattice(), *self.model.fluid());
        let mut scratch = self.model.scratch();
        let obs = self
            .model
            .observe(&self.at.y, &mut scratch)
            .map_err(|what| Error::Unphysical { what, t: sweep_now })?;
        let n2 = 2 * lat.len();
        let x: Vec<f64> = self.at.y[..n2].iter().step_by(2).copied().collect();
        let co = Coarsening::of(&lat, &fl, &x, obs.t_mean);
        let out = self.opts.out.clone();
        self.logs.structure.push(sweep_now, &co.structure);
        self.logs.structure.write(&out.join("structure.csv"))?;
        let counters = Counters {
            steps: st.chain.sweeps,
            ..self.at.work
        };
        (self.logs.trace).push_sweep(st.chain.sweeps, &obs, &co, &counters);
        self.logs.trace.write(&out.join("trace.csv"))?;
        let [am, ae] = st.chain.acceptance();
        self.logs.acceptance.line(&format!(
            "{},{},{},{},{}",
            st.chain.sweeps,
            fmt_f64(am),
            fmt_f64(ae),
            fmt_f64(st.chain.width_n),
            fmt_f64(st.chain.width_u)
        ));
        self.logs.acceptance.write(&out.join("acceptance.csv"))?;
        self.at.history.push(&obs);
        let rows = st.settings.rows() as usize;
        if snapshot_rows(self.scene.scene().run.snapshots, rows).contains(&k) {
            let fields = Fields::of(self.model, &self.at.y)?;
            let format = match self.scene.scene().run.snapshot_format {
                SnapshotFormat::Npy => Format::Npy,
                SnapshotFormat::Vti => Format::Vti,
                _ => Format::Csv,
            };
            let times: Vec<f64> = (1..=rows as u64)
                .map(|r| st.settings.sweep_of(r) as f64)
                .collect();
            snapshot::write_fields(&out.join("snapshots"), k, format, &fields, &times)?;
            let t: Vec<f64> = fields.channel(2).collect();
            let when = format!("sweep {sweep_now}");
            crate::app::run::write_pictures(&out, (k, &when), &lat, (&x, &t), &obs)?;
        }
        if let Some(log) = self.logs.equilibrium.as_mut() {
            log.output(sweep_now, &lat, &self.at.y[..n2]);
            log.write_modes(&out)?;
            self.at.equilibrium = Some(log.acc.clone());
        }
        self.at.next_output = k + 1;
        self.at.t = sweep_now;
        let every = self.scene.scene().run.checkpoint_outputs;
        let every_s = self.scene.scene().run.checkpoint_seconds;
        if (k + 1).is_multiple_of(every)
            || k + 1 > rows
            || self.last_checkpoint.elapsed().as_secs_f64() > every_s
        {
            self.save()?;
        }
        Ok(())
    }

    fn save(&mut self) -> Result<(), Error> {
        if let Some(log) = self.logs.equilibrium.as_mut() {
            log.write(&self.opts.out)?;
        }
        Checkpoint {
            trace_rows: self.logs.trace.rows(),
            ..self.at.clone()
        }
        .seal_and_write(&self.opts.out)?;
        self.last_checkpoint = Instant::now();
        Ok(())
    }

    fn summary(&self) -> SampleSummary {
        let st = self.state();
        let acc = self.at.equilibrium.as_ref();
        let vars = acc.and_then(|a| a.variances());
        let h = &self.at.history;
        let drift = |a: f64, b: f64, scale: f64| (b - a) / scale;
        let (first, last) = (h.first.expect("a first row"), h.last.expect("a last row"));
        SampleSummary {
            kind: "sample".into(),
            scene: self.scene.scene().name.clone(),
            settings: st.settings,
            k_b: st.chain.k_b,
            seed: st.chain.seed,
            acceptance: st.chain.acceptance(),
            widths: [st.chain.width_n, st.chain.width_u],
            samples: acc.map_or(0, |a| a.samples),
            variance_x: vars.map(|v| v[0]),
            variance_t: vars.map(|v| v[1]),
            mean_t: acc.map(|a| a.moments[2] / (a.samples as f64 * self.model.particles() as f64)),
            mass_drift_relative: drift(first.mass_a, last.mass_a, first.mass_a),
            energy_drift_relative: drift(first.energy, last.energy, first.energy_scale),
            wall_s: self.at.work.wall_s,
        }
    }
}

/// The rows (0 the start, `rows` the last) that write snapshots when `snapshots` are asked
/// for: spread evenly, the first and last among them, as a run's.
fn snapshot_rows(snapshots: usize, rows: usize) -> Vec<usize> {
    match snapshots {
        0 => vec![],
        1 => vec![rows],
        s => {
            let mut v: Vec<usize> = (0..s)
                .map(|j| ((j as f64) * rows as f64 / (s - 1) as f64).round() as usize)
                .collect();
            v.dedup();
            v
        }
    }
}

fn is_set(flag: &Option<Arc<AtomicBool>>) -> bool {
    flag.as_ref().is_some_and(|f| f.load(Ordering::Relaxed))
}
