//! A run as a value: set up as `demix run` or `demix resume` sets it up, then driven one
//! pass of the output loop at a time (the command line runs it to the end; the Python
//! package steps it, observes it between passes and checkpoints it on demand). Both go
//! through the same [`Driver`], so their outputs are the same bits.

use super::driver::{Driver, Logs, Pass};
use super::engine::Engine;
use super::*;
use crate::io::trace::Counters;
use crate::physics::domains::Coarsening;
use crate::physics::observe::Observables;

/// Where a [`Session::pass`] ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Passed {
    /// At output `k` (its trace row, snapshot and due checkpoint written), time `t`.
    Output {
        /// The output's index in the scene's output times.
        k: usize,
        /// Its time.
        t: f64,
    },
    /// Between outputs at time `t`, for an interrupt or a timed checkpoint (written).
    Paused {
        /// Where the run paused.
        t: f64,
    },
}

/// A run between two passes of its output loop, holding its directory's lock.
pub struct Session<'w> {
    driver: Driver<'w>,
    info: Option<Derived>,
    lock: Option<DirLock>,
}

impl<'w> Session<'w> {
    /// Sets up the run of `scene` into `opts.out` as [`run_on`] does (refusals, the step,
    /// the integrator, `scene.json` and `derived.json`), without integrating. Collective.
    pub fn start(
        world: &'w World,
        mut scene: ValidScene,
        opts: &RunOptions,
    ) -> Result<Self, Error> {
        let dist = distributed(world, &scene)?;
        let root = world.is_root();
        // One writer: an existing directory is locked before anything looks at its files (so
        // `--force` cannot remove a live run's); a new one once it is made.
        let mut lock = agree(
            world,
            match root && opts.out.is_dir() {
                true => DirLock::acquire(&opts.out).map(Some),
                false => Ok(None),
            },
        )?;
        agree(
            world,
            if root {
                // Before the work, without creating it: an `--out` that cannot be written.
                refuse_existing(&opts.out, opts.force).and_then(|_| refuse_unwritable(&opts.out))
            } else {
                Ok(())
            },
        )?;
        agree(
            world,
            MemoryEstimate::for_run(&scene, dist, world.size())
                .admit(world.ranks_here(), opts.quiet || !root),
        )?;
        let p = scene.physics();
        let (model, mut slab) = held(world, dist, &scene, &p)?;
        let y = agree(world, start_state_of(&scene, &p, opts.init.as_deref()))?;
        // The step from rank 0's estimate (power iteration where needed: on the slabs when
        // distributed).
        let found = start_step(&scene, model.as_ref(), slab.as_mut(), &y, opts, root);
        let found = agree(world, found)?;
        let mut dt = [found.as_ref().map_or(0.0, |f| f.1)];
        world.broadcast(&mut dt, 0);
        let dt = dt[0];
        if scene.scene().solver.method.is_fixed_step() {
            scene = scene.with_dt(dt)?;
        }
        let info = found.map(|(spectrum, _)| {
            let mut d = Derived::new(&scene, &spectrum);
            if dist {
                // One rank's share (rank 0's whole state counted in `root_bytes`).
                d.memory_estimate = Some(MemoryEstimate::for_run(&scene, true, world.size()));
            }
            d
        });
        // Set up the integrator before touching the directory: a failure leaves it as it was.
        let engine = agree(
            world,
            Engine::new(slab, &scene, model.as_ref(), (0.0, 0), &y, dt),
        )?;
        // Rank 0 alone keeps the whole state (it writes the outputs).
        let y = if dist && !root { Vec::new() } else { y };
        let scene_json =
            serde_json::to_string_pretty(scene.scene()).expect("scene serialises") + "\n";
        agree(
            world,
            match &info {
                Some(info) => prepare_dir(&opts.out, opts.force)
                    .and_then(|_| {
                        if lock.is_none() {
                            lock = Some(DirLock::acquire(&opts.out)?);
                        }
                        Ok(())
                    })
                    .and_then(|_| {
                        crate::io::atomic::write_atomic(
                            &opts.out.join("scene.json"),
                            scene_json.as_bytes(),
                        )
                    })
                    .and_then(|_| write_json(&opts.out.join("derived.json"), info)),
                None => Ok(()),
            },
        )?;
        let start = Checkpoint::start(&scene_json, y);
        let logs = Logs {
            trace: Trace::new(&bath_names(&p), moves_traced(&scene)),
            structure: StructureLog::default(),
            equilibrium: None,
        };
        let driver = Driver::new(world, scene, model, engine, start, logs, opts.clone());
        Ok(Session { driver, info, lock })
    }

    /// Sets up the continuation of the run in `dir` from its checkpoint, as [`resume_on`]
    /// does. Collective.
    pub fn resume(
        world: &'w World,
        dir: &Path,
        quiet: bool,
        interrupt: Option<Arc<AtomicBool>>,
    ) -> Result<Self, Error> {
        // One writer: rank 0 holds a run directory's lock for the whole resumed run (a
        // directory without a scene is refused below, and not locked).
        let lock = agree(
            world,
            match world.is_root() && dir.join("scene.json").is_file() {
                true => DirLock::acquire(dir).map(Some),
                false => Ok(None),
            },
        )?;
        let read = read_resume(dir);
        let (scene, mut cp, logs, info) = agree(world, read)?;
        let dist = distributed(world, &scene)?;
        let estimate = MemoryEstimate::for_run(&scene, dist, world.size());
        agree(
            world,
            estimate.admit(world.ranks_here(), quiet || !world.is_root()),
        )?;
        let p = scene.physics();
        let (model, slab) = held(world, dist, &scene, &p)?;
        // Everything is checked: from here on the directory may change.
        let dt = scene.scene().solver.dt.unwrap_or(0.0);
        let engine = agree(
            world,
            Engine::new(
                slab,
                &scene,
                model.as_ref(),
                (cp.t, cp.noise_step),
                &cp.y,
                dt,
            ),
        )?;
        if dist && !world.is_root() {
            cp.y = Vec::new();
        }
        let opts = RunOptions {
            out: dir.to_path_buf(),
            force: true,
            init: None,
            quiet,
            interrupt,
        };
        let driver = Driver::new(world, scene, model, engine, cp, logs, opts);
        Ok(Session { driver, info, lock })
    }

    /// Runs to the last output (or a failure, or an interrupt), then writes
    /// `summary.json` (not when interrupted), as `demix run` does. Collective.
    pub fn run(self) -> Result<Summary, Error> {
        let Session { driver, info, lock } = self;
        let summary = driver.run(info);
        drop(lock);
        summary
    }

    /// One pass of the output loop: integrates to the next output and writes it, or
    /// pauses between outputs (an interrupt or `run.checkpoint_seconds`) and writes a
    /// checkpoint. `Ok(None)` once every output is written. An `Err` of an interrupt
    /// ([`Error::Interrupted`]) leaves the session able to go on from where it paused;
    /// any other stops the run, and its `summary.json` (with the failure) is written
    /// first. Collective.
    pub fn pass(&mut self) -> Result<Option<Passed>, Error> {
        if self.driver.done() {
            return Ok(None);
        }
        let k = self.driver.at.next_output;
        match self.driver.pass()? {
            Ok(Pass::Output) => Ok(Some(Passed::Output {
                k,
                t: self.driver.at.t,
            })),
            Ok(Pass::Paused) => Ok(Some(Passed::Paused {
                t: self.driver.at.t,
            })),
            Err(e @ Error::Interrupted { .. }) => Err(e),
            Err(e) => {
                self.driver.summarize(self.info.clone(), Some(&e))?;
                Err(e)
            }
        }
    }

    /// Writes `summary.json` of the run as it stands (the run's last step once
    /// [`Session::done`]) and returns it. Collective.
    pub fn summary(&mut self) -> Result<Summary, Error> {
        self.driver.summarize(self.info.clone(), None)
    }

    /// Whether every output is written.
    pub fn done(&self) -> bool {
        self.driver.done()
    }

    /// The time of the state.
    pub fn t(&self) -> f64 {
        self.driver.at.t
    }

    /// The scene's output times (`run.t_end`, `run.outputs`, `run.spacing`).
    pub fn output_times(&self) -> &[f64] {
        &self.driver.times
    }

    /// The index of the next output to write (the number written so far).
    pub fn next_output(&self) -> usize {
        self.driver.at.next_output
    }

    /// The interleaved state `[x_0, U_0, x_1, U_1, ..., baths' heat]` (rank 0's, whole).
    pub fn state(&self) -> &[f64] {
        &self.driver.at.y
    }

    /// The validated scene (its fixed step resolved).
    pub fn scene(&self) -> &ValidScene {
        &self.driver.scene
    }

    /// The serial model (`None` for a distributed run).
    pub fn model(&self) -> Option<&Model> {
        self.driver.model.as_ref()
    }

    /// The run's directory.
    pub fn dir(&self) -> &Path {
        &self.driver.opts.out
    }

    /// The derived parameters (`derived.json`).
    pub fn derived(&self) -> Option<&Derived> {
        self.info.as_ref()
    }

    /// Writes a checkpoint of the state now, which `demix resume` continues from.
    pub fn checkpoint(&mut self) -> Result<(), Error> {
        let c = self.driver.counters();
        self.driver.save(&c)
    }

    /// The trace row of the state now, as `trace.csv` holds it (its header line, then the
    /// row), computed without writing anything. Serial runs only.
    pub fn trace_row(&self) -> Result<String, Error> {
        let (obs, co, c) = self.observe()?;
        let p = &self.driver.p;
        let mut trace = Trace::new(&bath_names(p), moves_traced(&self.driver.scene));
        let heats = &self.driver.at.y[2 * p.lattice.len()..];
        trace.push(self.driver.at.t, &obs, &co, &c, heats);
        Ok(trace.text().to_string())
    }

    /// The observables, coarsening measures (with `S(k)`) and counters of the state now.
    /// Serial runs only.
    pub fn observe(&self) -> Result<(Observables, Coarsening, Counters), Error> {
        let model = self.model().ok_or(Error::Refused(Refusal::Distributed(
            DistributedProblem::OtherRank,
        )))?;
        let y = &self.driver.at.y;
        let obs = model
            .observe(y, &mut model.scratch())
            .map_err(|what| Error::Unphysical {
                what,
                t: self.driver.at.t,
            })?;
        let p = &self.driver.p;
        let x: Vec<f64> = y[..2 * p.lattice.len()]
            .iter()
            .step_by(2)
            .copied()
            .collect();
        let co = Coarsening::of(&p.lattice, &p.fluid, &x, obs.t_mean);
        Ok((obs, co, self.driver.counters()))
    }
}
