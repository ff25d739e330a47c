//! `demix-maint`: the maintainers' tool. It measures the project itself and writes the
//! reports under `docs/` that README.md and docs/ quote (`make *-report`); a user of
//! demix runs `demix`.

// `!(v > 0.0)` is deliberate: unlike `v <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod fluctuations;

use clap::{Parser, Subcommand};
use demix::error::Error;
use std::path::PathBuf;
use std::process::ExitCode;

/// The maintainers' reports of demix (each writes a directory under docs/).
#[derive(Parser)]
#[command(name = "demix-maint", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r: Result<(), Error> = match cli.command {
        Command::FluctuationsReport { out, quick } => fluctuations::report(&out, quick),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("demix-maint: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
