//! The `demix` command line.

// `!(v > 0.0)` is deliberate: unlike `v <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod args;

use args::{
    AnalyzeArgs, Cli, ClustersArg, Command, CriticalArgs, EnsembleArg, EnsembleArgs, FssArgs,
    MethodArg, RelaxationArgs, ReproduceArgs, RunArgs, SampleArgs, SceneArgs, StudyArgs,
    StudyDirArgs, ThermoArgs, ToleranceArgs,
};
use clap::Parser;
use demix::app::memory::MemoryEstimate;
use demix::app::sample::{self, semigrand};
use demix::app::studies::batch::BatchOptions;
use demix::app::studies::{critical, ensemble, fss, relaxation, slowing, study, tolerance};
use demix::app::summary::Derived;
use demix::app::{analyze, reproduce, run};
use demix::error::{DistributedProblem, Error, OutputOf, Refusal, SceneError};
use demix::io::atomic::{writable_dir, write_atomic};
use demix::number::fmt_f64;
use demix::parallel::comm::World;
use demix::physics::thermo::Fluid;
use demix::scene::{self};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Writes `text` to standard output. A reader that closed the pipe early (`demix scenes |
/// head`) ends the program quietly with status 0 instead of a panic; any other failure to
/// write is an error on standard error and status 1.
fn emit(text: &str) {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("demix: error: writing to standard output: {e}");
        std::process::exit(1);
    }
}

/// `println!` through [`emit`].
macro_rules! say {
    ($($t:tt)*) => { emit(&format!("{}\n", format_args!($($t)*))) };
}

/// `print!` through [`emit`].
macro_rules! say_raw {
    ($($t:tt)*) => { emit(&format!($($t)*)) };
}

/// A flag that SIGINT and SIGTERM set: the run writes a checkpoint and stops.
fn interrupt_flag() -> Result<Arc<AtomicBool>, Error> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag))
            .map_err(|e| Error::io("installing the signal handler", e))?;
    }
    Ok(flag)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        if n == 0 {
            eprintln!("demix: error: `--threads` = 0; allowed: a whole number >= 1");
            return ExitCode::from(2);
        }
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
        {
            eprintln!("demix: error: starting {n} threads: {e}");
            return ExitCode::from(1);
        }
    }
    match execute(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Rank 0 of a distributed run speaks for all.
            if !NOT_ROOT.load(Ordering::Relaxed) {
                eprintln!("demix: error: {e}");
            }
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

fn execute(cmd: Command) -> Result<(), Error> {
    match cmd {
        Command::Run(a) => run_command(a),
        Command::Sample(a) => sample_command(a),
        Command::Resume { dir, quiet } => resume_command(&dir, quiet),
        Command::Check(a) => check_command(&a),
        Command::Study(a) => study_command(a),
        Command::Reproduce(a) => reproduce_command(a),
        Command::Analyze(a) => analyze_command(&a),
        Command::Critical(a) => critical_command(a),
        Command::Fss(a) => fss_command(a),
        Command::Ensemble(a) => ensemble_command(a),
        Command::Relaxation(a) => relaxation_command(a),
        Command::Tolerance(a) => tolerance_command(a),
        Command::Scenes => {
            scenes_command();
            Ok(())
        }
        Command::Thermo(a) => thermo_command(&a),
    }
}

/// A number as JSON prints it (`null` when not finite).
fn json_number(v: f64) -> String {
    serde_json::Value::from(v).to_string()
}

/// Set on the ranks other than 0 of a distributed run: they print nothing.
static NOT_ROOT: AtomicBool = AtomicBool::new(false);

/// The world of a run: MPI's under an MPI launcher, else this process alone.
fn world() -> Result<World, Error> {
    let w = World::from_environment()
        .map_err(|e| Refusal::Distributed(DistributedProblem::NoWorld(e.to_string())))?;
    NOT_ROOT.store(!w.is_root(), Ordering::Relaxed);
    Ok(w)
}

fn run_command(a: RunArgs) -> Result<(), Error> {
    let world = world()?;
    let sc = a.output.scene.load()?;
    let out = a
        .output
        .out
        .unwrap_or_else(|| PathBuf::from("runs").join(&sc.scene().name));
    let opts = run::RunOptions {
        out: out.clone(),
        force: a.output.force,
        init: a.init,
        quiet: a.quiet,
        interrupt: Some(interrupt_flag()?),
    };
    let summary = run::run_on(&world, sc, &opts)?;
    if let (false, true, Some(inv)) = (a.quiet, world.is_root(), &summary.invariants) {
        eprintln!(
            "demix: done: {} (energy drift {}, entropy {} -> {})",
            out.display(),
            json_number(inv.energy_drift_relative),
            json_number(inv.entropy_initial),
            json_number(inv.entropy_final)
        );
    }
    Ok(())
}

fn sample_command(mut a: SampleArgs) -> Result<(), Error> {
    // The sampler integrates nothing: any stochastic method lets the scene's fluctuations
    // validate (a --set of the user's comes after, and wins).
    a.output
        .scene
        .set
        .insert(0, "solver.method=euler_maruyama".into());
    let sc = a.output.scene.load()?;
    let settings = sample::SampleSettings::new(a.sweeps, a.burn_in, a.every)?;
    let out = a
        .output
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-sample", sc.scene().name)));
    if a.ensemble == EnsembleArg::Semigrand {
        return semigrand_command(sc, &a, settings, out);
    }
    for (flag, given) in [
        ("--temperature", a.temperature.is_some()),
        ("--field", a.field != 0.0),
        ("--clusters", a.clusters != ClustersArg::Auto),
    ] {
        if given {
            return Err(SceneError::new(flag, "given", "only with --ensemble semigrand").into());
        }
    }
    let opts = sample::SampleOptions {
        out: out.clone(),
        force: a.output.force,
        quiet: a.quiet,
        settings,
        interrupt: Some(interrupt_flag()?),
    };
    let s = sample::sample(sc, &opts)?;
    if !a.quiet {
        eprintln!(
            "demix: done: {} (acceptance {:.2} mass, {:.2} energy; Var x {})",
            out.display(),
            s.acceptance[0],
            s.acceptance[1],
            s.variance_x.map_or("-".into(), |(v, e)| format!(
                "{} +- {}",
                fmt_f64(v),
                fmt_f64(e)
            ))
        );
    }
    Ok(())
}

fn semigrand_command(
    sc: demix::scene::ValidScene,
    a: &SampleArgs,
    settings: sample::SampleSettings,
    out: PathBuf,
) -> Result<(), Error> {
    let opts = semigrand::SemigrandOptions {
        out: out.clone(),
        force: a.output.force,
        quiet: a.quiet,
        settings,
        temperature: a.temperature,
        field: a.field,
        clusters: match a.clusters {
            ClustersArg::Auto => semigrand::Clusters::Auto,
            ClustersArg::On => semigrand::Clusters::On,
            ClustersArg::Off => semigrand::Clusters::Off,
        },
        interrupt: Some(interrupt_flag()?),
    };
    let s = semigrand::sample(sc, &opts)?;
    if !a.quiet {
        eprintln!(
            "demix: done: {} (U_L {} +- {}, xi/L {} +- {}, tau(m^2) {} sweeps, {:.3e} updates/s)",
            out.display(),
            fmt_f64(s.binder.value),
            fmt_f64(s.binder.error),
            fmt_f64(s.xi_over_l.value),
            fmt_f64(s.xi_over_l.error),
            s.tau_m2.map_or("-".into(), |t| format!("{:.2}", t.0)),
            s.updates_per_second
        );
    }
    Ok(())
}

fn resume_command(dir: &Path, quiet: bool) -> Result<(), Error> {
    if semigrand::is_semigrand_dir(dir) {
        semigrand::resume_dir(dir, quiet, Some(interrupt_flag()?))?;
        if !quiet {
            eprintln!("demix: done: {}", dir.display());
        }
        return Ok(());
    }
    if sample::is_sampler_dir(dir) {
        sample::resume_dir(dir, quiet, Some(interrupt_flag()?))?;
        if !quiet {
            eprintln!("demix: done: {}", dir.display());
        }
        return Ok(());
    }
    let world = world()?;
    let summary = run::resume_on(&world, dir, quiet, Some(interrupt_flag()?))?;
    if let (false, true, Some(inv)) = (quiet, world.is_root(), &summary.invariants) {
        eprintln!(
            "demix: done: {} (energy drift {})",
            dir.display(),
            json_number(inv.energy_drift_relative)
        );
    }
    Ok(())
}

fn check_command(a: &SceneArgs) -> Result<(), Error> {
    let sc = a.load()?;
    MemoryEstimate::of(&sc).refuse_if_too_big()?;
    // Without building the model when the initial state is uniform up to its noise.
    let info = Derived::new(&sc, &run::scene_spectrum(&sc)?);
    say!("{}", serde_json::to_string_pretty(&info).expect("json"));
    Ok(())
}

/// The sweep options of `demix study`, each value checked.
fn study_options(a: &StudyArgs) -> Result<study::StudyOptions, Error> {
    for (k, r) in a.rtols.iter().enumerate() {
        if !(*r > 0.0 && *r < 1.0) {
            return Err(SceneError::new(&format!("--rtols[{k}]"), fmt_f64(*r), "in (0, 1)").into());
        }
    }
    for (k, d) in a.dts.iter().enumerate() {
        if !(*d > 0.0 && d.is_finite()) {
            return Err(SceneError::new(&format!("--dts[{k}]"), fmt_f64(*d), "> 0").into());
        }
    }
    if a.repeat == 0 {
        return Err(SceneError::new("--repeat", "0", ">= 1").into());
    }
    let linears = a
        .linear
        .iter()
        .map(|l| {
            serde_json::from_value(serde_json::Value::String(l.clone())).map_err(|_| {
                Error::from(SceneError::new(
                    "--linear",
                    l.clone(),
                    "faer, dense or gmres",
                ))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut opts = study::StudyOptions {
        dts: a.dts.clone(),
        linears,
        repeat: a.repeat,
        ..Default::default()
    };
    if !a.rtols.is_empty() {
        opts.rtols = a.rtols.clone();
    }
    Ok(opts)
}

fn study_command(a: StudyArgs) -> Result<(), Error> {
    let sc = a.output.scene.load()?;
    study::refuse_unsupported(&sc)?;
    MemoryEstimate::of(&sc).refuse_if_too_big()?;
    let out = a
        .output
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-study", sc.scene().name)));
    let opts = study_options(&a)?;
    let non_empty = std::fs::read_dir(&out)
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    if out.exists() && non_empty && !a.output.force {
        return Err(Refusal::OutputExists {
            dir: out,
            of: OutputOf::Study,
        }
        .into());
    }
    // Before the study: a directory that cannot be written is refused, not found out
    // after the work is done.
    writable_dir(&out)?;
    let quiet = a.quiet;
    let result = study::study(&sc, &opts, |what| {
        if !quiet {
            eprintln!("demix study: {what}");
        }
    })?;
    write_atomic(&out.join("study.csv"), study::csv_text(&result).as_bytes())?;
    let title = format!(
        "{}: error at t = {} against CPU time",
        sc.scene().name,
        fmt_f64(*sc.output_times().last().unwrap())
    );
    study::plot(&result, &out.join("study.png"), &title)?;
    write_atomic(
        &out.join("study.md"),
        study::markdown(&result, &command_line()).as_bytes(),
    )?;
    let table = study::table(&result);
    say!(
        "reference: CVODE rtol 1e-12, {:.2} CPU s; agrees with RK4 at dt_max/4 to {:.1e} in x, {:.1e} in T; rk4_dt_max = {}\n",
        result.reference_cpu_s,
        result.reference_agreement[0],
        result.reference_agreement[1],
        fmt_f64(result.rk4_dt_max)
    );
    say_raw!("{table}");
    Ok(())
}

fn reproduce_command(a: ReproduceArgs) -> Result<(), Error> {
    let default = if a.quick {
        "reproduce-quick"
    } else {
        "reproduce"
    };
    let opts = reproduce::Options {
        out: a.out.unwrap_or_else(|| PathBuf::from("runs").join(default)),
        quick: a.quick,
        scan: a.scan,
        quiet: a.quiet,
        interrupt: Some(interrupt_flag()?),
    };
    let path = reproduce::reproduce(&opts, &a.figures)?;
    say!("{}", path.display());
    Ok(())
}

fn analyze_command(a: &AnalyzeArgs) -> Result<(), Error> {
    let result = analyze::analyze(&a.dir, a.force)?;
    say_raw!("{}", analyze::domains_csv(&result.snapshots));
    let written: Vec<&str> = analyze::ANALYSIS_OUTPUTS
        .iter()
        .copied()
        .filter(|n| match *n {
            "domains.png" => result.picture,
            "coarsening.png" | "collapse.png" | "relaxation.png" => result.pictures.contains(n),
            _ => true,
        })
        .collect();
    eprintln!(
        "demix: {} snapshots analysed: {} in {}{}",
        result.snapshots.len(),
        written.join(", "),
        a.dir.join(analyze::ANALYSIS_DIR).display(),
        if result.picture {
            ""
        } else {
            " (no domains.png: no snapshot at t > 0 has a domain size)"
        }
    );
    Ok(())
}

/// The command line as typed, for a report's first line.
fn command_line() -> String {
    std::iter::once("demix".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The options every study of child runs shares, from its flags and `jobs` runs at a time.
fn batch_options(dir: &StudyDirArgs, jobs: usize) -> Result<BatchOptions, Error> {
    // Every study's --jobs (critical, ensemble, fss, relaxation) is refused at 0 here, as
    // --seeds 0 and --threads 0 are: no study runs without a run at a time.
    if jobs == 0 {
        return Err(SceneError::new("--jobs", "0", "a whole number >= 1 (runs at a time)").into());
    }
    Ok(BatchOptions {
        demix: std::env::current_exe().map_err(|e| Error::io("finding demix itself", e))?,
        out: dir.out.clone(),
        jobs,
        force: dir.force,
        quiet: dir.quiet,
        ranks: dir.ranks,
        command: command_line(),
        interrupt: Some(interrupt_flag()?),
    })
}

fn critical_command(a: CriticalArgs) -> Result<(), Error> {
    let sc = a.scene.load()?;
    let settings = demix::physics::sampler::SampleSettings::new(a.sweeps, a.burn_in, a.every)?;
    let fit = match a.fit.as_deref() {
        None => None,
        Some(&[lo, hi]) => Some([lo, hi]),
        Some(v) => {
            let given = v.iter().map(|&x| fmt_f64(x)).collect::<Vec<_>>().join(",");
            return Err(SceneError::new("--fit", given, "two numbers LO,HI").into());
        }
    };
    let opts = critical::CriticalOptions {
        batch: batch_options(&a.dir, a.jobs)?,
        temperatures: a.temperatures,
        method: match a.method {
            MethodArg::Sample => critical::CriticalMethod::Sample,
            MethodArg::Dynamics => critical::CriticalMethod::Dynamics,
        },
        sample_flags: vec![
            format!("--sweeps={}", settings.sweeps),
            format!("--burn-in={}", settings.burn_in),
            format!("--every={}", settings.every),
        ],
        fit,
        tc: a
            .tc
            .as_deref()
            .map(|t| fss::measured_tc(t, &sc))
            .transpose()?,
    };
    let study = critical::study(&sc, &opts)?;
    say_raw!("{}", critical::csv_text(&study));
    let tc = study.tc.map_or("no cumulant crossing".into(), |t| {
        format!("T_c = {:.4} ± {:.4}", t.value, t.error)
    });
    eprintln!(
        "demix: block analysis of {} temperatures in {}: {tc}; {}",
        study.rows.len(),
        a.dir.out.display(),
        study.files.join(", ")
    );
    Ok(())
}

fn fss_command(a: FssArgs) -> Result<(), Error> {
    let sc = a.scene.load()?;
    let settings = demix::physics::sampler::SampleSettings::new(a.sweeps, a.burn_in, None)?;
    let opts = fss::FssOptions {
        batch: batch_options(&a.dir, a.jobs)?,
        sizes: a.sizes,
        temperatures: a.temperatures,
        sample_flags: vec![
            format!("--sweeps={}", settings.sweeps),
            format!("--burn-in={}", settings.burn_in),
        ],
    };
    let study = fss::study(&sc, &opts)?;
    let tc = study.tc.map_or("no T_c extrapolation".into(), |t| {
        format!("T_c = {} ± {}", fmt_f64(t.value), fmt_f64(t.error))
    });
    eprintln!(
        "demix: finite-size scaling of {} sizes in {}: {tc}; {}",
        study.sizes.len(),
        a.dir.out.display(),
        study.files.join(", ")
    );
    Ok(())
}

fn ensemble_command(a: EnsembleArgs) -> Result<(), Error> {
    let sc = a.scene.load()?;
    let window = a.window.window()?;
    let opts = ensemble::EnsembleOptions {
        batch: batch_options(&a.dir, a.jobs)?,
        seeds: a.seeds,
        first_seed: a.first_seed,
        window,
    };
    let result = ensemble::ensemble(&sc, &opts)?;
    eprintln!("demix: {}", result.summary(&a.dir.out));
    match result.fit {
        Ok(fit) => say!("{}", fit.summary()),
        // The default window holds no fit: a finding on this box, said in ensemble.md too.
        Err(no) if !no.given() => eprintln!("demix: {}", no.note()),
        Err(no) => return Err(no.error().into()),
    }
    Ok(())
}

fn tolerance_command(a: ToleranceArgs) -> Result<(), Error> {
    let sc = a.scene.load()?;
    let window = a.window.window()?;
    let opts = tolerance::ToleranceOptions {
        batch: batch_options(&a.dir, 1)?,
        rtols: a.rtols,
        window,
    };
    let study = tolerance::study(&sc, &opts)?;
    say_raw!("{}", tolerance::csv_text(&study));
    eprintln!(
        "demix: tolerance study of {} runs in {}: {}",
        study.points.len(),
        a.dir.out.display(),
        study.files.join(", ")
    );
    Ok(())
}

fn relaxation_command(a: RelaxationArgs) -> Result<(), Error> {
    let sc = a.scene.load()?;
    if !a.sizes.is_empty() {
        return slowing_command(a, &sc);
    }
    let opts = relaxation::RelaxationOptions {
        batch: batch_options(&a.dir, a.jobs)?,
        temperatures: a.temperatures,
        fraction: a.fraction,
        tc: a
            .tc
            .as_deref()
            .map(|t| fss::measured_tc(t, &sc))
            .transpose()?,
    };
    let study = relaxation::study(&sc, &opts)?;
    say_raw!("{}", relaxation::csv_text(&study.points));
    eprintln!(
        "demix: relaxation at {} temperatures in {}: {}",
        study.points.len(),
        a.dir.out.display(),
        study.files.join(", ")
    );
    Ok(())
}

/// `demix relaxation --sizes`: critical slowing down with fluctuations.
fn slowing_command(a: RelaxationArgs, sc: &demix::scene::ValidScene) -> Result<(), Error> {
    if let Some(tc) = &a.tc {
        return Err(SceneError::new(
            "--tc",
            tc,
            "not with --sizes: the slowing study runs every size at its one --temperatures \
             (--tc sets the T_c of the relaxation against T_c - T)",
        )
        .into());
    }
    if a.temperatures.len() != 1 {
        let list: Vec<String> = a.temperatures.iter().map(|t| fmt_f64(*t)).collect();
        return Err(SceneError::new(
            "--temperatures",
            list.join(","),
            "one temperature with --sizes (every size runs at it)",
        )
        .into());
    }
    let opts = slowing::SlowingOptions {
        batch: batch_options(&a.dir, a.jobs)?,
        sizes: a.sizes,
        temperature: a.temperatures[0],
    };
    let study = slowing::study(sc, &opts)?;
    say_raw!("{}", slowing::csv_text(&study.points));
    let z = study.z.map_or("no z".into(), |f| {
        let e = f.line.slope_stderr.unwrap_or(f64::NAN);
        format!("z = {:.3} ± {:.3}", f.line.slope, e)
    });
    eprintln!(
        "demix: slowing down at {} sizes in {}: {z}; {}",
        study.points.len(),
        a.dir.out.display(),
        study.files.join(", ")
    );
    Ok(())
}

fn scenes_command() {
    for (name, text) in scene::BUILTIN_SCENES {
        let desc = scene::parse(text, &[])
            .map(|s| s.description)
            .unwrap_or_else(|e| format!("(invalid: {e})"));
        say!("{name:<24} {desc}");
    }
}

fn thermo_command(a: &ThermoArgs) -> Result<(), Error> {
    let &ThermoArgs {
        alpha,
        delta,
        t_min,
        points,
    } = a;
    if !(alpha > 0.0 && alpha < 2.0) {
        return Err(SceneError::new("--alpha", fmt_f64(alpha), "in (0, 2)").into());
    }
    if !(delta > -1.0 && delta < 1.0) {
        return Err(SceneError::new("--delta", fmt_f64(delta), "in (-1, 1)").into());
    }
    if !(t_min > 0.0 && t_min < 1.0) {
        return Err(SceneError::new("--t-min", fmt_f64(t_min), "in (0, 1)").into());
    }
    if points < 2 {
        return Err(SceneError::new("--points", points.to_string(), ">= 2").into());
    }
    // The curves do not depend on n0 or N0 in these units; any valid values do.
    let fl = Fluid::new(2, 0.3, alpha, delta, 1.0, 0.06);
    let tc = fl.critical_temperature();
    say!("T,x_coex_low,x_coex_high,x_spin_low,x_spin_high");
    for k in 0..points {
        let t = t_min + (tc - t_min) * k as f64 / (points - 1) as f64;
        let (cl, ch) = fl.coexistence(t).unwrap_or((0.5, 0.5));
        let (sl, sh) = fl.spinodal(t).unwrap_or((0.5, 0.5));
        say!(
            "{},{},{},{},{}",
            fmt_f64(t),
            fmt_f64(cl),
            fmt_f64(ch),
            fmt_f64(sl),
            fmt_f64(sh)
        );
    }
    Ok(())
}
