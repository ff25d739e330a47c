//! The `demix` command line.

// `!(v > 0.0)` is deliberate: unlike `v <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use clap::{Parser, Subcommand};
use demix::error::{Error, SceneError};
use demix::output::fmt_f64;
use demix::scene::{self, ValidScene};
use demix::{model::Model, run, stability, thermo::Fluid};
use std::path::PathBuf;
use std::process::ExitCode;

/// Demixing of a van der Waals binary mixture by diffusion, in a thermodynamically
/// consistent fluid-particle (SPH) model.
#[derive(Parser)]
#[command(name = "demix", version, about)]
struct Cli {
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
    /// Validate a scene and print its derived parameters as JSON.
    Check {
        /// A scene file or a built-in scene name (default: quickstart).
        scene: Option<String>,
        /// Override a scene key by its dotted path.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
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

fn main() -> ExitCode {
    let cli = Cli::parse();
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
        Command::Check { scene, set } => {
            let sc = load(scene.as_deref(), &set)?;
            let model = Model::new(&sc);
            let y = run::start_state(&sc, &model, None)?;
            let sp = stability::spectral_radius(&model, &y, run::POWER_ITERATIONS)
                .map_err(|e| Error::Run(format!("stability estimate failed: {e}")))?;
            let info = run::derived(&sc, &model, &sp);
            println!("{}", serde_json::to_string_pretty(&info).expect("json"));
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
