//! `demix sample --ensemble semigrand`: the semigrand-canonical sampler of MODEL.md section
//! 11 ([`crate::physics::semigrand`]) at a bath temperature and field, written as a
//! series for reweighting:
//!
//! - `series.csv`: one line per sweep after the burn-in,
//!   `sweep, m, abs_m, m2, m4, E, H, S_kmin` (`H` the `x` field's energy that
//!   reweighting in `T` uses; `S_kmin` the structure factor at the smallest wavevector,
//!   the mean over the axes);
//! - `summary.json`: the ensemble, the moves' acceptance, the clusters, `U_L`, `chi`,
//!   `xi / L` with jackknife errors, and the integrated autocorrelation time of `m^2`;
//! - checkpoints, so that `demix resume` continues the same chain.

use crate::error::{Error, OutputOf, Refusal, SceneError};
use crate::io::append::AppendCsv;
use crate::io::atomic::{refuse_non_directory, write_atomic, write_json};
use crate::io::checkpoint::Checkpoint;
use crate::io::lock::DirLock;
use crate::number::fmt_f64;
use crate::physics::blocks::{jackknife, WithError};
use crate::physics::model::Model;
use crate::physics::sampler::SampleSettings;
use crate::physics::semigrand::{Ensemble, Semigrand, SemigrandChain, SemigrandState};
use crate::scene::ValidScene;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The header of `series.csv`.
pub const SERIES_HEADER: &str = "sweep,m,abs_m,m2,m4,E,H,S_kmin";

/// Groups of consecutive samples of the jackknife errors.
pub const GROUPS: usize = 20;

/// Demix writes these into a semigrand sampler's directory; `--force` removes only these.
const OUTPUTS: &[&str] = &[
    "scene.json",
    "series.csv",
    "summary.json",
    "checkpoint.bin",
    "checkpoint.json",
];

/// Whether the chain builds clusters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Clusters {
    /// Where they are exact (`delta = 0`, no field, surface tension).
    Auto,
    /// Never.
    Off,
    /// Always: refused where they are not exact.
    On,
}

/// Options of the semigrand sampler that are not part of the scene.
#[derive(Clone, Debug)]
pub struct SemigrandOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Replace the outputs of an earlier sampler in `out`.
    pub force: bool,
    /// No progress bar.
    pub quiet: bool,
    /// The chain's length and rows.
    pub settings: SampleSettings,
    /// The bath temperature (default: the scene's initial temperature).
    pub temperature: Option<f64>,
    /// The field `dmu`.
    pub field: f64,
    /// The cluster moves.
    pub clusters: Clusters,
    /// Set by SIGINT or SIGTERM: checkpoint and stop.
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// `summary.json` of a semigrand sampler (a value that is not finite is `null`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SemigrandSummary {
    /// Always `semigrand`.
    pub kind: String,
    /// The scene's name.
    pub scene: String,
    /// Particles a side.
    pub side: usize,
    /// The space dimension.
    pub dim: usize,
    /// The settings.
    pub settings: SampleSettings,
    /// The ensemble.
    pub ensemble: Ensemble,
    /// The seed.
    pub seed: u64,
    /// Slabs of the parallel sweeps.
    pub slabs: usize,
    /// The local moves' acceptance after the burn-in, and their half-width in `x`.
    pub acceptance: f64,
    /// See `acceptance`.
    pub width: f64,
    /// Clusters a sweep (0: none), and the mean cluster as a fraction of the lattice.
    pub clusters_per_sweep: u32,
    /// See `clusters_per_sweep`.
    pub cluster_fraction: f64,
    /// Samples (sweeps after the burn-in).
    pub samples: u64,
    /// `<|m|>`, `<m^2>`, `U_L = 1 - <m^4> / (3 <m^2>^2)`, `chi = n <m^2> / (k_B T)`,
    /// `xi / L` (MODEL.md section 11), each with its jackknife error over groups of
    /// consecutive samples.
    pub abs_m: WithError,
    /// See `abs_m`.
    pub m2: WithError,
    /// See `abs_m`.
    pub binder: WithError,
    /// See `abs_m`.
    pub chi: WithError,
    /// See `abs_m`.
    pub xi_over_l: WithError,
    /// The integrated autocorrelation time of `m^2`, in sweeps, and its error (absent
    /// when the series is too short for Sokal's window).
    pub tau_m2: Option<(f64, f64)>,
    /// The mean `T_i` over the last sample (its law's mean is `T (1 + 2 k_B / (N0 D))`).
    pub mean_t: f64,
    /// Wall seconds of the sweeps (every segment).
    pub wall_s: f64,
    /// Local moves a wall second.
    pub updates_per_second: f64,
}

/// Samples the scene's fluid in the semigrand ensemble into `opts.out`.
pub fn sample(scene: ValidScene, opts: &SemigrandOptions) -> Result<SemigrandSummary, Error> {
    let th = scene.thermal();
    if !(th.k_b > 0.0) {
        return Err(SceneError::new(
            "fluctuations.k_B",
            fmt_f64(th.k_b),
            "> 0 for the semigrand sampler (it samples exp([S - (E - dmu N_A) / T] / k_B))",
        )
        .into());
    }
    if !scene.scene().baths.is_empty() {
        return Err(SceneError::new("baths", "a bath", "none for demix sample").into());
    }
    let t = match (opts.temperature, scene.scene().initial.temperature) {
        (Some(t), _) | (None, Some(t)) => t,
        (None, None) => {
            return Err(SceneError::new(
                "--temperature",
                "none",
                "a bath temperature > 0 (the scene gives its initial state by energy)",
            )
            .into())
        }
    };
    if !(t > 0.0 && t.is_finite()) {
        return Err(SceneError::new("--temperature", fmt_f64(t), "> 0 and finite").into());
    }
    if !opts.field.is_finite() {
        return Err(SceneError::new("--field", fmt_f64(opts.field), "finite").into());
    }
    crate::app::memory::MemoryEstimate::sampler(&scene, true).admit(1, opts.quiet)?;
    let model = scene.model();
    let ensemble = Ensemble {
        temperature: t,
        field: opts.field,
        k_b: th.k_b,
    };
    let sampler = Semigrand::of(&model);
    let exact = sampler.clusters_exact(&ensemble);
    let clusters = match opts.clusters {
        Clusters::Auto => exact,
        Clusters::Off => false,
        Clusters::On if exact => true,
        Clusters::On => {
            return Err(SceneError::new(
                "--clusters",
                "on",
                "auto or off here: the cluster move is exact only with fluid.delta = 0, \
                 --field 0 and surface_tension > 0",
            )
            .into())
        }
    };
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
    let at = Checkpoint {
        semigrand: Some(SemigrandState {
            settings: opts.settings,
            chain: SemigrandChain::new(ensemble, th.seed, clusters),
        }),
        ..Checkpoint::start(&scene_json, scene.initial_state())
    };
    let series = AppendCsv::new(SERIES_HEADER);
    let summary = Chain::new(&scene, &model, at, series, opts).run();
    drop(lock);
    summary
}

/// Whether `dir` holds a semigrand sampler.
pub fn is_semigrand_dir(dir: &Path) -> bool {
    Checkpoint::load(dir).is_ok_and(|(_, c)| c.semigrand.is_some())
}

/// Continues the semigrand sampler in `dir` from its checkpoint.
pub fn resume_dir(
    dir: &Path,
    quiet: bool,
    interrupt: Option<Arc<AtomicBool>>,
) -> Result<SemigrandSummary, Error> {
    let (scene, lock, cp) = crate::app::sample::open_to_resume(dir)?;
    crate::app::memory::MemoryEstimate::sampler(&scene, true).admit(1, quiet)?;
    let state = cp.semigrand.expect("a semigrand checkpoint");
    if state.chain.sweeps >= state.settings.sweeps && dir.join("summary.json").exists() {
        return Err(
            Refusal::Resume(crate::error::ResumeProblem::Complete(dir.to_path_buf())).into(),
        );
    }
    let lines = AppendCsv::read_lines(&dir.join("series.csv"), SERIES_HEADER)?;
    let kept = &lines[..cp.trace_rows.min(lines.len())];
    let series = AppendCsv::resumed(SERIES_HEADER, kept);
    let opts = SemigrandOptions {
        out: dir.to_path_buf(),
        force: true,
        quiet,
        settings: state.settings,
        temperature: Some(state.chain.ensemble.temperature),
        field: state.chain.ensemble.field,
        clusters: Clusters::Auto,
        interrupt,
    };
    let model = scene.model();
    let summary = Chain::new(&scene, &model, cp, series, &opts).run();
    drop(lock);
    summary
}

/// Refuses a non-empty `out` unless `force`, which removes demix's own files there.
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
    }
    crate::io::atomic::writable_dir(out)
}

/// The sweep loop from a checkpoint to the last sweep.
struct Chain<'a> {
    scene: &'a ValidScene,
    model: &'a Model,
    at: Checkpoint,
    series: AppendCsv,
    /// Lines of `series.csv` so far.
    lines: usize,
    opts: &'a SemigrandOptions,
}

impl<'a> Chain<'a> {
    fn new(
        scene: &'a ValidScene,
        model: &'a Model,
        at: Checkpoint,
        series: AppendCsv,
        opts: &'a SemigrandOptions,
    ) -> Self {
        let lines = at.trace_rows;
        Chain {
            scene,
            model,
            at,
            series,
            lines,
            opts,
        }
    }

    fn run(mut self) -> Result<SemigrandSummary, Error> {
        let sampler = Semigrand::of(self.model);
        let fluid = *self.model.fluid();
        let mut st = self.at.semigrand.expect("a semigrand checkpoint");
        let settings = st.settings;
        let mut field = sampler.field(&st.chain.ensemble, &self.at.y);
        let bar = crate::app::run::progress_bar(self.opts.quiet);
        let every_s = self.scene.scene().run.checkpoint_seconds;
        let every_rows = self.scene.scene().run.checkpoint_outputs.max(1) as u64;
        let mut last_checkpoint = Instant::now();
        if st.chain.sweeps == 0 {
            // A chain killed before its first row resumes from its start.
            self.save(st, &field, &fluid)?;
        }
        let n = sampler.len();
        while st.chain.sweeps < settings.sweeps {
            let t0 = Instant::now();
            let burn_in = st.chain.sweeps < settings.burn_in;
            sampler.sweep(&mut st.chain, &mut field, burn_in);
            if st.chain.sweeps <= settings.burn_in {
                st.chain.tune(n);
            } else {
                let o = sampler.observe(&st.chain.ensemble, &field);
                let m2 = o.m * o.m;
                self.series.line(&format!(
                    "{},{},{},{},{},{},{},{}",
                    st.chain.sweeps,
                    fmt_f64(o.m),
                    fmt_f64(o.m.abs()),
                    fmt_f64(m2),
                    fmt_f64(m2 * m2),
                    fmt_f64(o.energy),
                    fmt_f64(o.h),
                    fmt_f64(o.s_kmin)
                ));
                self.lines += 1;
            }
            self.at.work.wall_s += t0.elapsed().as_secs_f64();
            let done = st.chain.sweeps == settings.sweeps;
            let row = st.chain.sweeps.is_multiple_of(settings.every) || done;
            let stop = (self.opts.interrupt.as_ref()).is_some_and(|f| f.load(Ordering::Relaxed));
            if row || stop {
                self.series.write(&self.opts.out.join("series.csv"))?;
                let at = st.chain.sweeps as f64 / settings.sweeps as f64;
                bar.set_position((at * 1000.0) as u64);
            }
            let rows_due = row && (st.chain.sweeps / settings.every).is_multiple_of(every_rows);
            let late = row && last_checkpoint.elapsed().as_secs_f64() > every_s;
            if stop || done || rows_due || late {
                self.save(st, &field, &fluid)?;
                last_checkpoint = Instant::now();
            }
            if stop {
                return Err(Error::Interrupted {
                    t: st.chain.sweeps as f64,
                    dir: self.opts.out.clone(),
                });
            }
        }
        bar.finish_and_clear();
        let summary = self.summary(&st, &sampler, &field)?;
        write_json(&self.opts.out.join("summary.json"), &summary)?;
        Ok(summary)
    }

    fn save(
        &mut self,
        st: SemigrandState,
        field: &crate::physics::semigrand::Field,
        fluid: &crate::physics::thermo::Fluid,
    ) -> Result<(), Error> {
        self.at.y = field.state(fluid);
        self.at.semigrand = Some(st);
        self.at.t = st.chain.sweeps as f64;
        self.at.work.steps = st.chain.sweeps;
        Checkpoint {
            trace_rows: self.lines,
            ..self.at.clone()
        }
        .seal_and_write(&self.opts.out)
    }

    fn summary(
        &self,
        st: &SemigrandState,
        sampler: &Semigrand,
        field: &crate::physics::semigrand::Field,
    ) -> Result<SemigrandSummary, Error> {
        let rows = read_series(&self.opts.out.join("series.csv"))?;
        let e = st.chain.ensemble;
        let lat = *self.model.lattice();
        let n = sampler.len() as f64;
        let est = Moments::from_rows(&rows);
        let chi = |m: &[f64; 5]| n * m[1] / (e.k_b * e.temperature);
        let xi = |m: &[f64; 5]| xi_over_l(n * m[1], m[4], lat.n);
        let t = field.state(self.model.fluid());
        let mean_t = (0..sampler.len())
            .map(|i| self.model.fluid().temperature(t[2 * i], t[2 * i + 1]))
            .sum::<f64>()
            / n;
        let m2: Vec<f64> = rows.iter().map(|r| r[3]).collect();
        Ok(SemigrandSummary {
            kind: "semigrand".into(),
            scene: self.scene.scene().name.clone(),
            side: lat.n,
            dim: lat.dim,
            settings: st.settings,
            ensemble: e,
            seed: st.chain.seed,
            slabs: sampler.slabs(),
            acceptance: st.chain.acceptance(),
            width: st.chain.width,
            clusters_per_sweep: st.chain.clusters,
            cluster_fraction: st.chain.cluster_fraction(sampler.len()),
            samples: rows.len() as u64,
            abs_m: est.of(&|m| m[0]),
            m2: est.of(&|m| m[1]),
            binder: est.of(&|m| 1.0 - m[2] / (3.0 * m[1] * m[1])),
            chi: est.of(&chi),
            xi_over_l: est.of(&xi),
            tau_m2: tau_int(&m2),
            mean_t,
            wall_s: self.at.work.wall_s,
            updates_per_second: st.chain.sweeps as f64 * n / self.at.work.wall_s.max(1e-9),
        })
    }
}

/// `xi / L` from `S(0) = n <m^2>` and `S(k_min)` on a lattice of `l` a side (MODEL.md
/// section 11; NaN where `S(0) <= S(k_min)`).
pub fn xi_over_l(s0: f64, s_kmin: f64, l: usize) -> f64 {
    let r = s0 / s_kmin - 1.0;
    if !(r > 0.0) {
        return f64::NAN;
    }
    r.sqrt() / (2.0 * (std::f64::consts::PI / l as f64).sin()) / l as f64
}

/// The integrated autocorrelation time of a series (in samples) and its error.
pub fn tau_int(v: &[f64]) -> Option<(f64, f64)> {
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let s: Vec<Vec<[f64; 2]>> = v.iter().map(|x| vec![[x - mean, 0.0]]).collect();
    crate::stats::integrated_time(&s, 1.0, GROUPS).map(|t| (t.tau, t.error))
}

/// `series.csv`'s rows after its header, as numbers.
pub fn read_series(path: &Path) -> Result<Vec<[f64; 8]>, Error> {
    let lines = AppendCsv::read_lines(path, SERIES_HEADER)?;
    let mut rows = Vec::with_capacity(lines.len());
    for (k, line) in lines.iter().enumerate() {
        let mut r = [0.0; 8];
        let mut fields = line.split(',');
        for v in r.iter_mut() {
            *v = fields.next().and_then(|f| f.parse().ok()).ok_or_else(|| {
                Error::Refused(Refusal::Resume(
                    crate::error::ResumeProblem::TraceUnreadable {
                        path: path.to_path_buf(),
                        error: std::io::Error::new(
                            std::io::ErrorKind::InvalidData,
                            format!("line {} is not {} numbers", k + 2, 8),
                        ),
                    },
                ))
            })?;
        }
        rows.push(r);
    }
    Ok(rows)
}

/// The series' group sums of `|m|, m^2, m^4, S(k_min)` (and a spare), for jackknife
/// estimates of functions of their means.
struct Moments {
    groups: Vec<([f64; 5], usize)>,
}

impl Moments {
    fn from_rows(rows: &[[f64; 8]]) -> Self {
        let g = GROUPS.min(rows.len()).max(1);
        let mut groups = vec![([0.0; 5], 0); g];
        for (k, r) in rows.iter().enumerate() {
            let s = &mut groups[k * g / rows.len()];
            for (a, v) in s.0.iter_mut().zip([r[2], r[3], r[4], r[5], r[7]]) {
                *a += v;
            }
            s.1 += 1;
        }
        Moments { groups }
    }

    /// `f` of the means `<|m|>, <m^2>, <m^4>, <E>, <S(k_min)>` with its jackknife error.
    fn of_means(&self, out: Option<usize>) -> [f64; 5] {
        let mut s = [0.0; 5];
        let mut c = 0;
        for (g, (v, k)) in self.groups.iter().enumerate() {
            if Some(g) != out {
                for (a, b) in s.iter_mut().zip(v) {
                    *a += b;
                }
                c += k;
            }
        }
        s.map(|v| v / c.max(1) as f64)
    }

    fn of(&self, f: &dyn Fn(&[f64; 5]) -> f64) -> WithError {
        let groups: Vec<usize> = (0..self.groups.len()).collect();
        jackknife(&groups, &|out| f(&self.of_means(out)))
    }
}
