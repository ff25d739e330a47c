//! `demix-maint`: the maintainers' tool. It measures the project itself and writes the
//! reports under `docs/` that README.md and docs/ quote (`make *-report`); a user of
//! demix runs `demix`.
//!
//! The reports that measure whole runs run the `demix` binary built beside this one (or
//! `--demix PATH`) as child processes, so what they measure is what a user runs.

// `!(v > 0.0)` is deliberate: unlike `v <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod agreement;
mod child;
mod cluster;
mod crossover;
mod fluctuations;
mod projection;
mod scaling;
mod targets;
mod versus;

use clap::{Args, Parser, Subcommand};
use demix::error::Error;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The maintainers' reports of demix (each writes a directory under docs/).
#[derive(Parser)]
#[command(
    name = "demix-maint",
    version,
    about = "The maintainers' reports of demix: each runs the demix binary as child processes and writes a directory under docs/"
)]
struct Cli {
    /// The `demix` binary the reports run as child processes (default: the one beside
    /// demix-maint).
    #[arg(long, global = true)]
    demix: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

// The subcommands are named `*-report` like the Makefile targets that run them.
#[allow(clippy::enum_variant_names)]
#[derive(Subcommand)]
enum Command {
    /// The fluctuations report (docs/fluctuations/): two particles against quadrature, the
    /// sampler against the Gaussian theory, the dynamics against the sampler, the time
    /// step's error and its order, the energy error with surface tension,
    /// fluctuation-dissipation, the boundary x = 0, and the cost of the noise.
    FluctuationsReport {
        /// Output directory.
        #[arg(long, default_value = "docs/fluctuations")]
        out: PathBuf,
        /// Fewer samples and shorter runs (a smoke run: its numbers are not the report's).
        #[arg(long)]
        quick: bool,
    },
    /// The crossover report (crossover.md, .csv, .png): the pair estimates of `demix fss`
    /// studies of one 2D fluid at several k_B against L / xi_G ~ L k_B^(1/2).
    CrossoverReport {
        /// Output directory.
        #[arg(long, default_value = "docs/fss-2d/crossover")]
        out: PathBuf,
        /// The `demix fss` directories (each with its fss.json).
        #[arg(required = true, num_args = 2..)]
        studies: Vec<PathBuf>,
    },
    /// The kernel-scaling report (scaling.md, scaling.csv, scaling.png) from the estimates
    /// `cargo bench --bench kernels` left; memory per particle from child runs.
    ScalingReport(ScalingReportArgs),
    /// The headline targets (the 256x256 and 64^3 coarsening runs against RK4, the
    /// thermal-pattern scenes with fixed and penalty baths), each a child run measured
    /// from outside; writes targets.md and targets.csv.
    TargetsReport(TargetsReportArgs),
    /// Strong scaling from one to two MPI ranks, the exchange volumes per step measured on
    /// two, and the projected time per step of 256^3 and 512^3 runs on 64 and 512 ranks of
    /// a cluster; writes cluster.md and cluster.json.
    ClusterReport(ClusterReportArgs),
    /// The block analysis of the fluctuating dynamics against the sampler's (16x16 with
    /// surface tension above T_c, two temperatures): two `demix critical` studies and
    /// agreement.md (a few minutes).
    AgreementReport {
        /// Output directory.
        #[arg(long, default_value = "docs/critical-2d/agreement")]
        out: PathBuf,
    },
    /// This build against a reference demix binary on the large coarsening run, the two
    /// alternately on one machine: the ratios of one right-hand side, of the wall time per
    /// CVODE step and of the vector work, this build's vector passes per step, and whether
    /// the two runs are the same; writes versus.md and versus.csv.
    VersusReport(VersusReportArgs),
}

/// The options of `demix-maint versus-report`.
#[derive(Args)]
struct VersusReportArgs {
    /// The reference demix binary (built from the commit to compare against).
    #[arg(long)]
    reference: PathBuf,
    /// Particles per side of the coarsening run.
    #[arg(long, default_value_t = 1024)]
    side: usize,
    /// Its horizon.
    #[arg(long, default_value_t = 1e5)]
    t_end: f64,
    /// Pairs of runs, each the reference then this build.
    #[arg(long, default_value_t = 2)]
    pairs: usize,
    /// Output directory.
    #[arg(long, default_value = "docs/versus-d02597e")]
    out: PathBuf,
}

/// The options of `demix-maint scaling-report`.
#[derive(Args)]
struct ScalingReportArgs {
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
}

/// The options of `demix-maint targets-report`.
#[derive(Args)]
struct TargetsReportArgs {
    /// Output directory.
    #[arg(long, default_value = "docs/targets")]
    out: PathBuf,
    /// Small lattices and short horizons: a smoke run of the report.
    #[arg(long)]
    quick: bool,
    /// The throughput targets instead: a 1024x1024 coarsening run to t = 1e7 and a 128^3
    /// run to t = 1e6 (about two hours on 2 cores; default output docs/targets-large).
    #[arg(long)]
    large: bool,
}

/// The options of `demix-maint cluster-report`.
#[derive(Args)]
struct ClusterReportArgs {
    /// Output directory.
    #[arg(long, default_value = "docs/cluster")]
    out: PathBuf,
    /// The MPI launcher (default: `DEMIX_MPIEXEC`, else `mpiexec.mpich` if on PATH, else
    /// `mpiexec`).
    #[arg(long)]
    launcher: Option<String>,
    /// A small lattice and a short horizon: a smoke run of the report.
    #[arg(long)]
    quick: bool,
}

/// The `demix` binary the reports run: `--demix`, else `demix` beside this executable.
fn demix_binary(given: Option<PathBuf>) -> Result<PathBuf, Error> {
    binary("--demix", given)
}

/// The binary given by the option `flag`, else `demix` beside this executable; an error
/// naming `flag` when it is not a file.
fn binary(flag: &str, given: Option<PathBuf>) -> Result<PathBuf, Error> {
    let exe = match given {
        Some(p) => p,
        None => std::env::current_exe()
            .map_err(|e| Error::io("finding demix-maint itself", e))?
            .with_file_name("demix"),
    };
    if !exe.is_file() {
        return Err(Error::io(
            format!(
                "`{flag}` = {}: no such file; allowed: a demix binary (`cargo build` \
                 builds one beside demix-maint)",
                exe.display()
            ),
            std::io::Error::from(std::io::ErrorKind::NotFound),
        ));
    }
    Ok(exe)
}

fn execute(cli: Cli) -> Result<(), Error> {
    let demix = cli.demix;
    match cli.command {
        Command::FluctuationsReport { out, quick } => fluctuations::report(&out, quick),
        Command::CrossoverReport { out, studies } => {
            println!("{}", crossover::report(&studies, &out)?);
            Ok(())
        }
        Command::ScalingReport(a) => {
            let opts = scaling::ReportOptions {
                criterion_dir: a.criterion_dir,
                out: a.out,
                demix: match a.no_memory {
                    true => None,
                    false => Some(demix_binary(demix)?),
                },
                quick: a.quick,
            };
            println!("{}", scaling::report(&opts)?);
            Ok(())
        }
        Command::TargetsReport(a) => {
            let out = match a.large && a.out == Path::new("docs/targets") {
                true => PathBuf::from("docs/targets-large"),
                false => a.out,
            };
            let opts = targets::TargetOptions {
                demix: demix_binary(demix)?,
                out,
                quick: a.quick,
                large: a.large,
            };
            println!("{}", targets::report(&opts)?);
            Ok(())
        }
        Command::AgreementReport { out } => {
            println!("{}", agreement::report(&demix_binary(demix)?, &out)?);
            Ok(())
        }
        Command::VersusReport(a) => {
            let opts = versus::VersusOptions {
                demix: demix_binary(demix)?,
                reference: binary("--reference", Some(a.reference))?,
                side: a.side,
                t_end: a.t_end,
                pairs: a.pairs,
                out: a.out,
            };
            println!("{}", versus::report(&opts)?);
            Ok(())
        }
        Command::ClusterReport(a) => {
            let opts = cluster::ClusterOptions {
                demix: demix_binary(demix)?,
                launcher: a.launcher.unwrap_or_else(demix::parallel::comm::launcher),
                out: a.out,
                quick: a.quick,
            };
            println!("{}", cluster::report(&opts)?);
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match execute(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("demix-maint: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
