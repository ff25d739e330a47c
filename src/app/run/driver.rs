//! The output loop of a run: from a checkpoint's state to the last output, writing the
//! trace, snapshots, pictures and checkpoints; the same on one process and on MPI ranks.

use super::engine::{Engine, Snap};
use super::{agree, RunOptions};
use crate::app::run::stepper::Interval;
use crate::app::summary::{Derived, DistributedReport, RankReport, Summary};
use crate::error::{DistributedProblem, Error, Refusal};
use crate::io::atomic::write_json;
use crate::io::checkpoint::Checkpoint;
use crate::io::equilibrium::EquilibriumLog;
use crate::io::picture::{short, write_field_picture};
use crate::io::snapshot::{self, npy, Fields, Format};
use crate::io::structure::StructureLog;
use crate::io::trace::{Counters, Trace};
use crate::number::fmt_f64;
use crate::parallel::comm::World;
use crate::physics::domains::Coarsening;
use crate::physics::lattice::Lattice;
use crate::physics::model::Model;
use crate::physics::observe::Observables;
use crate::physics::Params;
use crate::scene::{SnapshotFormat, ValidScene};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The files a run appends to at every output: `trace.csv` and `structure.csv`, each with
/// one row (block) per output.
pub(super) struct Logs {
    pub(super) trace: Trace,
    pub(super) structure: StructureLog,
    /// The equilibrium window (`run.average_from`), once it has begun.
    pub(super) equilibrium: Option<EquilibriumLog>,
}

/// Where the output loop of a pass ended.
pub(super) enum Pass {
    /// At an output; go on to the next.
    Output,
    /// Paused between outputs for a timed checkpoint; go on integrating.
    Paused,
}

/// The output loop shared by [`run`] and [`resume`]: from the state of a checkpoint to
/// `t_end`, writing the trace, snapshots and checkpoints.
pub(super) struct Driver<'a> {
    world: &'a World,
    pub(super) scene: ValidScene,
    /// The serial model (`None` for a distributed run: each rank holds its slab's).
    pub(super) model: Option<Model>,
    /// The scene's physics.
    pub(super) p: Params,
    pub(super) opts: RunOptions,
    engine: Engine<'a>,
    /// Where the run is; its `work` is that of the earlier segments of a resumed run.
    pub(super) at: Checkpoint,
    pub(super) logs: Logs,
    scratch: Option<crate::physics::model::Scratch>,
    pub(super) times: Vec<f64>,
    cpu0: cpu_time::ProcessTime,
    wall0: Instant,
    last_checkpoint: Instant,
    bar: indicatif::ProgressBar,
}

impl<'a> Driver<'a> {
    pub(super) fn new(
        world: &'a World,
        scene: ValidScene,
        model: Option<Model>,
        engine: Engine<'a>,
        at: Checkpoint,
        logs: Logs,
        opts: RunOptions,
    ) -> Self {
        Driver {
            world,
            p: scene.physics(),
            scratch: model.as_ref().map(Model::scratch),
            times: scene.output_times().to_vec(),
            bar: progress_bar(opts.quiet || !world.is_root()),
            scene,
            model,
            opts,
            engine,
            at,
            logs,
            cpu0: cpu_time::ProcessTime::now(),
            wall0: Instant::now(),
            last_checkpoint: Instant::now(),
        }
    }

    /// Integrates to the last output (or a failure, or an interrupt), then writes
    /// `summary.json` (not when interrupted: the run is to be resumed).
    pub(super) fn run(mut self, info: Option<Derived>) -> Result<Summary, Error> {
        let failure = self.outputs()?;
        self.bar.finish_and_clear();
        let summary = self.summarize(info, failure.as_ref())?;
        match failure {
            Some(e) => Err(e),
            None => Ok(summary),
        }
    }

    /// The summary of the run where it is, stopped by `failure` if any, written to
    /// `summary.json` (not when interrupted: the run is to be resumed). Collective.
    pub(super) fn summarize(
        &mut self,
        info: Option<Derived>,
        failure: Option<&Error>,
    ) -> Result<Summary, Error> {
        let mut summary = Summary::new(
            info,
            &self.p,
            &self.at.y,
            &self.at.history,
            self.engine.report(&self.scene),
            self.at.t,
            failure,
        );
        summary.ranks = self.world.size();
        summary.window = (self.at.equilibrium.as_ref())
            .map(|a| crate::app::summary::WindowReport::of(a, self.p.lattice.len()));
        // Collective: every rank's exchanges, memory and time to rank 0.
        if let Some((halo_layers, blocks)) =
            (self.engine.slab_model()).map(|m| (m.geometry().halo, *m.blocks()))
        {
            let mine = RankReport {
                traffic: self.world.traffic(),
                peak_bytes: crate::app::memory::peak_resident_bytes().unwrap_or(0.0),
                cpu_s: self.cpu0.elapsed().as_secs_f64(),
            };
            if let Some(all) = self.world.gather(&mine.to_values(), 0) {
                summary.distributed = Some(DistributedReport {
                    ranks: self.world.size(),
                    halo_layers,
                    grid: [blocks.rows, blocks.layers],
                    per_rank: all
                        .chunks_exact(RankReport::VALUES)
                        .map(RankReport::from_values)
                        .collect(),
                });
            }
        }
        if self.world.is_root() && !matches!(failure, Some(Error::Interrupted { .. })) {
            write_json(&self.opts.out.join("summary.json"), &summary)?;
        }
        Ok(summary)
    }

    /// The outputs from the checkpoint's next one to the last. `Ok(Some(e))`: the run
    /// stopped with `e` and its summary is still to be written; `Err`: it could not be.
    fn outputs(&mut self) -> Result<Option<Error>, Error> {
        while self.at.next_output <= self.times.len() {
            if let Err(e) = self.pass()? {
                return Ok(Some(e));
            }
        }
        Ok(None)
    }

    /// One pass of the output loop: to the next output (written), or to a pause between
    /// outputs (checkpointed). `Ok(Err(e))`: the run stopped with `e` (an interrupt, an
    /// unphysical state, a solver failure) and its summary is still to be written;
    /// `Err`: it could not be. Call it while [`Driver::done`] is false.
    pub(super) fn pass(&mut self) -> Result<Result<Pass, Error>, Error> {
        if self.at.next_output > 0 {
            match self.advance() {
                Err(e) => return Ok(Err(e)),
                Ok(Pass::Paused) => {
                    let saved = if self.world.is_root() {
                        self.save(&self.counters())
                    } else {
                        Ok(())
                    };
                    agree(self.world, saved)?;
                    if self.interrupted() {
                        return Ok(Err(self.interruption()));
                    }
                    return Ok(Ok(Pass::Paused));
                }
                Ok(Pass::Output) => {}
            }
        }
        if let Err(what) = self.output()? {
            return Ok(Err(Error::Unphysical { what, t: self.at.t }));
        }
        if self.interrupted() && !self.done() {
            return Ok(Err(self.interruption()));
        }
        Ok(Ok(Pass::Output))
    }

    /// Whether every output is written.
    pub(super) fn done(&self) -> bool {
        self.at.next_output > self.times.len()
    }

    /// Integrates to the next output time, pausing for an interrupt or a timed checkpoint.
    fn advance(&mut self) -> Result<Pass, Error> {
        let span = Interval {
            t0: self.at.interval_start,
            t1: self.times[self.at.next_output - 1],
            first: self.at.step_in_interval,
        };
        let every_s = self.scene.scene().run.checkpoint_seconds;
        let (flag, since) = (self.opts.interrupt.clone(), self.last_checkpoint);
        let world = self.world;
        // Every rank pauses when any would: the same steps on each.
        // Rank 0 times the checkpoints (it writes them).
        let timed = || world.is_root() && since.elapsed().as_secs_f64() > every_s;
        let mut pause = || world.any(is_set(&flag) || timed());
        let paused =
            (self.engine).advance(self.model.as_ref(), &mut self.at.y, span, &mut pause)?;
        self.at.noise_step = self.engine.next_noise_step();
        Ok(match paused {
            Some((t, step)) => {
                self.at.t = t;
                self.at.step_in_interval = step;
                Pass::Paused
            }
            None => {
                self.at.t = span.t1;
                self.at.interval_start = span.t1;
                self.at.step_in_interval = 0;
                Pass::Output
            }
        })
    }

    /// Writes the output at the current time on rank 0 (the state is gathered there): its
    /// trace row, its snapshot if one is due, and a checkpoint if one is due. The inner
    /// error: the state is unphysical. Collective: every rank returns rank 0's outcome.
    fn output(&mut self) -> Result<Result<(), crate::error::Unphysical>, Error> {
        let k = self.at.next_output;
        // On the slabs, the observables are reduced over the ranks, and a snapshot's
        // fields gathered on rank 0 (no rank holds the whole model).
        // An npy snapshot of a distributed run is written by every rank at its offset.
        let snapshot = self.scene.snapshot_indices().contains(&k);
        let parallel = snapshot_format(&self.scene) == Format::Npy;
        let observed = self.engine.observe(snapshot, parallel);
        let (obs, snap) = match observed {
            Ok(of) => of,
            Err(what) => return Ok(Err(what)),
        };
        let fields = match snap {
            Snap::None => None,
            Snap::Whole(f) => f.map(Taken::Fields),
            Snap::Own((runs, mine)) => {
                let snaps = self.opts.out.join("snapshots");
                let path = snapshot::snapshot_path(&snaps, k, Format::Npy);
                let lat = &self.p.lattice;
                let width = if self.p.surface_tension > 0.0 { 5 } else { 4 };
                npy::write_parallel(self.world, &path, lat, width, &runs, &mine)?;
                let blocks = *(self.engine.slab_model())
                    .expect("a distributed engine")
                    .blocks();
                // The pictures' x and T, on rank 0.
                let xt: Vec<f64> = mine
                    .chunks_exact(width)
                    .flat_map(|c| [c[0], c[2]])
                    .collect();
                drop(mine);
                let xt = self.world.gather(&xt, 0).map(|xt| blocks.to_global(&xt, 2));
                xt.map(|xt| Taken::Written {
                    x: xt.iter().step_by(2).copied().collect(),
                    t: xt.iter().skip(1).step_by(2).copied().collect(),
                    width,
                })
            }
        };
        let r = if self.world.is_root() {
            self.write_output(obs, fields)
        } else {
            self.at.next_output = k + 1;
            Ok(Ok(()))
        };
        agree_output(self.world, r)
    }

    /// Rank 0's part of [`Driver::output`]: the observables `obs` and the snapshot's
    /// `fields` of a distributed run, computed here from the serial model otherwise.
    fn write_output(
        &mut self,
        obs: Option<Observables>,
        fields: Option<Taken>,
    ) -> Result<Result<(), crate::error::Unphysical>, Error> {
        let k = self.at.next_output;
        let obs = match obs {
            Some(o) => o,
            None => {
                let model = self.model.as_ref().expect("a serial run holds its model");
                let scratch = self.scratch.as_mut().expect("with its scratch");
                match model.observe(&self.at.y, scratch) {
                    Ok(o) => o,
                    Err(what) => return Ok(Err(what)),
                }
            }
        };
        let c = self.counters();
        let t = self.at.t;
        let n2 = 2 * self.p.lattice.len();
        let x: Vec<f64> = self.at.y[..n2].iter().step_by(2).copied().collect();
        let co = Coarsening::of(&self.p.lattice, &self.p.fluid, &x, obs.t_mean);
        let out = &self.opts.out;
        self.logs.structure.push(t, &co.structure);
        self.logs.structure.write(&out.join("structure.csv"))?;
        if self
            .scene
            .scene()
            .run
            .average_from
            .is_some_and(|t0| t >= t0)
        {
            let (lat, fl) = (&self.p.lattice, &self.p.fluid);
            let log = self
                .logs
                .equilibrium
                .get_or_insert_with(|| EquilibriumLog::new(lat));
            log.sample(fl, &self.at.y[..n2], &co.structure);
            log.output(t, lat, &self.at.y[..n2]);
            log.write_modes(out)?;
            self.at.equilibrium = Some(log.acc.clone());
        }
        let heats = &self.at.y[n2..];
        self.logs.trace.push(t, &obs, &co, &c, heats);
        self.logs.trace.write(&out.join("trace.csv"))?;
        self.at.history.push(&obs);
        if self.scene.snapshot_indices().contains(&k) {
            let lat = &self.p.lattice;
            match fields {
                Some(Taken::Fields(f)) => {
                    write_snapshot(&self.opts.out, k, &self.scene, &f, &obs, self.at.t)?
                }
                Some(Taken::Written { x, t, width }) => {
                    let snaps = self.opts.out.join("snapshots");
                    let layout = snapshot::Layout::of_lattice(lat, width);
                    write_json(&snaps.join(npy::FIELDS_FILE), &layout)?;
                    let when = format!("t = {}", short(self.at.t));
                    write_pictures(&self.opts.out, (k, &when), lat, (&x, &t), &obs)?;
                }
                None => {
                    let f = Fields::of(self.model.as_ref().expect("a serial model"), &self.at.y)?;
                    write_snapshot(&self.opts.out, k, &self.scene, &f, &obs, self.at.t)?;
                }
            }
        }
        self.at.next_output = k + 1;
        let every = self.scene.scene().run.checkpoint_outputs;
        let every_s = self.scene.scene().run.checkpoint_seconds;
        let k = k + 1;
        if k.is_multiple_of(every)
            || k > self.times.len()
            || self.last_checkpoint.elapsed().as_secs_f64() > every_s
        {
            self.at.interval_start = t;
            self.at.step_in_interval = 0;
            if let Some(log) = self.logs.equilibrium.as_mut() {
                log.write(out)?;
            }
            self.save(&c)?;
        }
        let t_end = *self.times.last().expect("a valid scene has outputs");
        self.bar.set_position((t / t_end * 1000.0).round() as u64);
        self.bar
            .set_message(format!("t = {} / {}", fmt_f64(t), fmt_f64(t_end)));
        Ok(Ok(()))
    }

    /// The cumulative counters now (the earlier segments' work added).
    pub(super) fn counters(&self) -> Counters {
        Counters {
            cpu_s: self.cpu0.elapsed().as_secs_f64(),
            wall_s: self.wall0.elapsed().as_secs_f64(),
            ..self.engine.counters()
        }
        .after(&self.at.work)
    }

    /// Writes the checkpoint of the current state, with counters `c`.
    pub(super) fn save(&mut self, c: &Counters) -> Result<(), Error> {
        Checkpoint {
            work: *c,
            trace_rows: self.logs.trace.rows(),
            ..self.at.clone()
        }
        .seal_and_write(&self.opts.out)?;
        self.last_checkpoint = Instant::now();
        Ok(())
    }

    /// Whether any rank was interrupted (collective).
    fn interrupted(&self) -> bool {
        self.world.any(is_set(&self.opts.interrupt))
    }

    fn interruption(&self) -> Error {
        Error::Interrupted {
            t: self.at.t,
            dir: self.opts.out.clone(),
        }
    }
}

/// Rank 0's outcome of an output on every rank (on other ranks, `r` is ignored): the same
/// unphysical particle, or [`DistributedProblem::OtherRank`] for rank 0's failure.
/// Collective (nothing on one process outside MPI).
fn agree_output(
    world: &World,
    r: Result<Result<(), crate::error::Unphysical>, Error>,
) -> Result<Result<(), crate::error::Unphysical>, Error> {
    if !world.is_mpi() {
        return r;
    }
    let mut code = match &r {
        Ok(Ok(())) => [0.0; 4],
        Ok(Err(u)) => [1.0, u.particle as f64, u.x, u.temperature],
        Err(_) => [2.0, 0.0, 0.0, 0.0],
    };
    world.broadcast(&mut code, 0);
    if world.is_root() {
        return r;
    }
    match code[0] as u8 {
        0 => Ok(Ok(())),
        1 => Ok(Err(crate::error::Unphysical {
            particle: code[1] as usize,
            x: code[2],
            temperature: code[3],
        })),
        _ => Err(Refusal::Distributed(DistributedProblem::OtherRank).into()),
    }
}

fn is_set(flag: &Option<Arc<AtomicBool>>) -> bool {
    flag.as_ref().is_some_and(|f| f.load(Ordering::Relaxed))
}

/// The progress bar of a run (hidden when `quiet`).
pub(crate) fn progress_bar(quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {msg}  [{elapsed_precise}, ETA {eta}]")
            .expect("valid progress template"),
    );
    bar
}

/// Writes snapshot `k` of `fields` in the scene's format, and its pictures.
fn write_snapshot(
    dir: &Path,
    k: usize,
    scene: &ValidScene,
    fields: &Fields,
    obs: &Observables,
    time: f64,
) -> Result<(), Error> {
    let snaps = dir.join("snapshots");
    let format = snapshot_format(scene);
    snapshot::write_fields(&snaps, k, format, fields, scene.output_times())?;
    let x: Vec<f64> = fields.channel(0).collect();
    let t: Vec<f64> = fields.channel(2).collect();
    let when = format!("t = {}", short(time));
    write_pictures(dir, (k, &when), &fields.lattice, (&x, &t), obs)
}

/// The pictures of snapshot `k` taken `when` (`t = ...`, `sweep ...`): `x` on its full
/// range, and `T` between its extremes when it is not uniform to the eye, each captioned
/// with what it shows and when, with its colour scale (the mid-plane `z` in 3D).
pub(crate) fn write_pictures(
    dir: &Path,
    (k, when): (usize, &str),
    lat: &Lattice,
    (x, t): (&[f64], &[f64]),
    obs: &Observables,
) -> Result<(), Error> {
    let snaps = dir.join("snapshots");
    let base = snaps.join(format!("{k:04}"));
    let slice = if lat.dim == 3 {
        format!(", slice z = {}", lat.n / 2)
    } else {
        String::new()
    };
    let caption = format!("mass fraction x at {when}{slice}");
    write_field_picture(&base.with_extension("png"), lat, x, (0.0, 1.0), &caption)?;
    if obs.t_max - obs.t_min > 1e-3 * obs.t_mean {
        let path = snaps.join(format!("{k:04}_T.png"));
        let caption = format!("temperature T at {when}{slice}");
        write_field_picture(&path, lat, t, (obs.t_min, obs.t_max), &caption)?;
    }
    Ok(())
}

/// The format of a scene's snapshots (`auto` is resolved at validation).
fn snapshot_format(scene: &ValidScene) -> Format {
    match scene.scene().run.snapshot_format {
        SnapshotFormat::Npy => Format::Npy,
        SnapshotFormat::Vti => Format::Vti,
        SnapshotFormat::Csv | SnapshotFormat::Auto => Format::Csv,
    }
}

/// What rank 0's writer gets of a due snapshot of a distributed run.
enum Taken {
    /// The whole fields, for rank 0 to write.
    Fields(Fields),
    /// The npy the ranks wrote at their offsets, with `width` channels: `x` and `T` of
    /// every particle, for the pictures.
    Written {
        x: Vec<f64>,
        t: Vec<f64>,
        width: usize,
    },
}
