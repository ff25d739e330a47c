//! The `demix` command line.

// `!(v > 0.0)` is deliberate: unlike `v <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use clap::{Parser, Subcommand};
use demix::app::{run, study};
use demix::error::{Error, SceneError};
use demix::integrate::stability;
use demix::number::fmt_f64;
use demix::physics::thermo::Fluid;
use demix::scene::{self, ValidScene};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Demixing of a van der Waals binary mixture by diffusion, in a thermodynamically
/// consistent fluid-particle (SPH) model.
#[derive(Parser)]
#[command(name = "demix", version, about)]
struct Cli {
    /// Worker threads of the parallel kernels (default: one per core, or RAYON_NUM_THREADS).
    /// Results are bit-identical for any number.
    #[arg(long, global = true, value_name = "N")]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene: trace.csv, snapshots/, summary.json in the output dir.
    Run {
        /// A scene file or a built-in scene name (default: quickstart).
        scene: Option<String>,
        /// Output directory (default: runs/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the outputs of an earlier run, and allow an RK4 step above its limit.
        #[arg(long)]
        force: bool,
        /// Override a scene key by its dotted path, e.g. --set initial.temperature=0.95.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Start from a snapshot CSV instead of the scene's initial state.
        #[arg(long, value_name = "SNAPSHOT.csv")]
        init: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Continue a run from its last checkpoint.
    Resume {
        /// The run's output directory.
        dir: PathBuf,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Validate a scene and print its derived parameters as JSON.
    Check {
        /// A scene file or a built-in scene name (default: quickstart).
        scene: Option<String>,
        /// Override a scene key by its dotted path.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Error against run time: a reference, then a sweep of CVODE tolerances and RK4 steps;
    /// writes study.csv and study.png and prints a markdown table.
    Study {
        /// A scene file or a built-in scene name (default: quickstart).
        scene: Option<String>,
        /// Output directory (default: runs/<scene name>-study).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an earlier study's outputs.
        #[arg(long)]
        force: bool,
        /// Override a scene key by its dotted path.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// CVODE relative tolerances, comma-separated (default 1e-2 ... 1e-10).
        #[arg(long, value_delimiter = ',')]
        rtols: Vec<f64>,
        /// RK4 steps, comma-separated (default: the stability limit, halved four times).
        #[arg(long, value_delimiter = ',')]
        dts: Vec<f64>,
        /// Linear solvers, comma-separated: faer, dense, gmres (default: those that suit).
        #[arg(long, value_delimiter = ',')]
        linear: Vec<String>,
        /// Runs per point; the median CPU time is kept.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// No progress lines.
        #[arg(long)]
        quiet: bool,
    },
    /// Reproduce the paper's figures: runs, PNG plots, CSV data and REPRODUCTION.md.
    Reproduce {
        /// Reduced versions (16x16 lattices, fewer sweep points): a few minutes.
        #[arg(long)]
        quick: bool,
        /// Output directory (default: runs/reproduce or runs/reproduce-quick); an
        /// interrupted reproduction resumes from it.
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress lines.
        #[arg(long)]
        quiet: bool,
        /// Figures to make (default all): fig3 fig4 fig6 fig7 fig8-10 fig11-12.
        figures: Vec<String>,
    },
    /// Write the kernel-scaling report (scaling.md, scaling.csv, scaling.png) from the
    /// estimates `cargo bench --bench kernels` left; memory per particle from child runs.
    ScalingReport {
        /// Where criterion wrote the bench's estimates.
        #[arg(long, default_value = "target/criterion")]
        criterion_dir: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "docs/scaling")]
        out: PathBuf,
        /// Only the quick lattices (after DEMIX_BENCH_QUICK=1 cargo bench --bench kernels).
        #[arg(long)]
        quick: bool,
        /// No memory measurement (it runs demix on several lattices, a few minutes).
        #[arg(long)]
        no_memory: bool,
    },
    /// List the built-in scenes.
    Scenes,
    /// Coexistence and spinodal curves as CSV on stdout.
    Thermo {
        /// alpha = 1 - a_AB / a, in (0, 2).
        #[arg(long, default_value_t = 1.0)]
        alpha: f64,
        /// delta = (a_BB - a_AA)/(a_AA + a_BB), in (-1, 1).
        #[arg(long, default_value_t = 0.0)]
        delta: f64,
        /// Lowest temperature.
        #[arg(long, default_value_t = 0.3)]
        t_min: f64,
        /// Number of temperatures, equally spaced from t_min to T_c = 1.
        #[arg(long, default_value_t = 71)]
        points: usize,
    },
}

fn load(name: Option<&str>, set: &[String]) -> Result<ValidScene, Error> {
    let text = scene::load_text(name.unwrap_or("quickstart"))?;
    Ok(scene::parse(&text, set)?.validate()?)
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
            eprintln!("demix: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

fn execute(cmd: Command) -> Result<(), Error> {
    match cmd {
        Command::Run {
            scene,
            out,
            force,
            set,
            init,
            quiet,
        } => {
            let sc = load(scene.as_deref(), &set)?;
            let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&sc.scene().name));
            let opts = run::RunOptions {
                out: out.clone(),
                force,
                init,
                quiet,
                interrupt: Some(interrupt_flag()?),
            };
            let summary = run::run(sc, &opts)?;
            if !quiet {
                let inv = &summary["invariants"];
                eprintln!(
                    "demix: done: {} (energy drift {}, entropy {} -> {})",
                    out.display(),
                    inv["energy_drift_relative"],
                    inv["entropy_initial"],
                    inv["entropy_final"]
                );
            }
            Ok(())
        }
        Command::Resume { dir, quiet } => {
            let summary = run::resume(&dir, quiet, Some(interrupt_flag()?))?;
            if !quiet {
                eprintln!(
                    "demix: done: {} (energy drift {})",
                    dir.display(),
                    summary["invariants"]["energy_drift_relative"]
                );
            }
            Ok(())
        }
        Command::Check { scene, set } => {
            let sc = load(scene.as_deref(), &set)?;
            let model = sc.model();
            let y = run::start_state(&sc, &model, None)?;
            let sp = stability::spectral_radius(&model, &y, run::POWER_ITERATIONS)
                .map_err(|e| Error::Run(format!("stability estimate failed: {e}")))?;
            let info = run::derived(&sc, &model, &sp);
            println!("{}", serde_json::to_string_pretty(&info).expect("json"));
            Ok(())
        }
        Command::Study {
            scene,
            out,
            force,
            set,
            rtols,
            dts,
            linear,
            repeat,
            quiet,
        } => {
            let sc = load(scene.as_deref(), &set)?;
            let out = out.unwrap_or_else(|| {
                PathBuf::from("runs").join(format!("{}-study", sc.scene().name))
            });
            for (k, r) in rtols.iter().enumerate() {
                if !(*r > 0.0 && *r < 1.0) {
                    return Err(SceneError::new(
                        &format!("--rtols[{k}]"),
                        fmt_f64(*r),
                        "in (0, 1)",
                    )
                    .into());
                }
            }
            for (k, d) in dts.iter().enumerate() {
                if !(*d > 0.0 && d.is_finite()) {
                    return Err(SceneError::new(&format!("--dts[{k}]"), fmt_f64(*d), "> 0").into());
                }
            }
            if repeat == 0 {
                return Err(SceneError::new("--repeat", "0", ">= 1").into());
            }
            let linears = linear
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
                dts,
                linears,
                repeat,
                ..Default::default()
            };
            if !rtols.is_empty() {
                opts.rtols = rtols;
            }
            if out.exists()
                && std::fs::read_dir(&out)
                    .map(|mut d| d.next().is_some())
                    .unwrap_or(false)
                && !force
            {
                return Err(Error::Refused(format!(
                    "output directory {} exists and is not empty; choose another with --out, or pass --force",
                    out.display()
                )));
            }
            let result = study::study(&sc, &opts, |what| {
                if !quiet {
                    eprintln!("demix study: {what}");
                }
            })?;
            std::fs::create_dir_all(&out)
                .map_err(|e| Error::io(format!("creating {}", out.display()), e))?;
            demix::io::output::write_atomic(
                &out.join("study.csv"),
                study::csv_text(&result).as_bytes(),
            )?;
            let title = format!(
                "{}: error at t = {} against CPU time",
                sc.scene().name,
                fmt_f64(*sc.output_times().last().unwrap())
            );
            study::plot(&result, &out.join("study.png"), &title)?;
            let table = study::markdown(&result);
            demix::io::output::write_atomic(&out.join("study.md"), table.as_bytes())?;
            println!(
                "reference: CVODE rtol 1e-12, {:.2} CPU s; agrees with RK4 at dt_max/4 to {:.1e} in x, {:.1e} in T; rk4_dt_max = {}\n",
                result.reference_cpu_s,
                result.reference_agreement[0],
                result.reference_agreement[1],
                fmt_f64(result.rk4_dt_max)
            );
            print!("{table}");
            Ok(())
        }
        Command::Reproduce {
            quick,
            out,
            quiet,
            figures,
        } => {
            let out = out.unwrap_or_else(|| {
                PathBuf::from("runs").join(if quick {
                    "reproduce-quick"
                } else {
                    "reproduce"
                })
            });
            let opts = demix::app::reproduce::Options {
                out,
                quick,
                quiet,
                interrupt: Some(interrupt_flag()?),
            };
            let path = demix::app::reproduce::reproduce(&opts, &figures)?;
            println!("{}", path.display());
            Ok(())
        }
        Command::ScalingReport {
            criterion_dir,
            out,
            quick,
            no_memory,
        } => {
            let exe = std::env::current_exe().map_err(|e| Error::io("finding demix itself", e))?;
            let opts = demix::app::scaling::ReportOptions {
                criterion_dir,
                out,
                demix: (!no_memory).then_some(exe),
                quick,
            };
            println!("{}", demix::app::scaling::report(&opts)?);
            Ok(())
        }
        Command::Scenes => {
            for (name, text) in scene::BUILTIN_SCENES {
                let desc = scene::parse(text, &[])
                    .map(|s| s.description)
                    .unwrap_or_else(|e| format!("(invalid: {e})"));
                println!("{name:<24} {desc}");
            }
            Ok(())
        }
        Command::Thermo {
            alpha,
            delta,
            t_min,
            points,
        } => {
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
            println!("T,x_coex_low,x_coex_high,x_spin_low,x_spin_high");
            for k in 0..points {
                let t = t_min + (tc - t_min) * k as f64 / (points - 1) as f64;
                let (cl, ch) = fl.coexistence(t).unwrap_or((0.5, 0.5));
                let (sl, sh) = fl.spinodal(t).unwrap_or((0.5, 0.5));
                println!(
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
    }
}
