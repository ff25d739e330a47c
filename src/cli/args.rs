//! The command line's arguments, as clap parses them: one struct per command.

use clap::{Args, Parser, Subcommand};
use demix::error::Error;
use demix::scene::{self, ValidScene};
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "demix", version, about)]
pub(crate) struct Cli {
    /// Worker threads of the parallel kernels (default: one per core, or RAYON_NUM_THREADS).
    /// Results are bit-identical for any number.
    #[arg(long, global = true, value_name = "N")]
    pub(crate) threads: Option<usize>,
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// The scene a command works on.
#[derive(Args)]
pub(crate) struct SceneArgs {
    /// A scene file or a built-in scene name (default: quickstart).
    pub(crate) scene: Option<String>,
    /// Override a scene key by its dotted path, e.g. --set initial.temperature=0.95.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
}

impl SceneArgs {
    /// The scene, with its overrides, validated.
    pub(crate) fn load(&self) -> Result<ValidScene, Error> {
        let text = scene::load_text(self.scene.as_deref().unwrap_or("quickstart"))?;
        Ok(scene::parse(&text, &self.set)?.validate()?)
    }
}

/// The scene and output directory of `demix run` (and `demix study`, which words the help
/// of `--out` and `--force` its own way).
#[derive(Args)]
pub(crate) struct OutputArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Output directory (default: runs/<scene name>).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Replace the outputs of an earlier run, and allow an RK4 step above its limit.
    #[arg(long)]
    pub(crate) force: bool,
}

/// `demix run`.
#[derive(Args)]
pub(crate) struct RunArgs {
    #[command(flatten)]
    pub(crate) output: OutputArgs,
    /// Start from a snapshot CSV instead of the scene's initial state.
    #[arg(long, value_name = "SNAPSHOT.csv")]
    pub(crate) init: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub(crate) quiet: bool,
}

/// `demix sample`.
#[derive(Args)]
pub(crate) struct SampleArgs {
    #[command(flatten)]
    pub(crate) output: OutputArgs,
    /// Sweeps in all, the burn-in included (a sweep: every particle in one pair move of
    /// each kind).
    #[arg(long, default_value_t = 10_000)]
    pub(crate) sweeps: u64,
    /// Sweeps of the burn-in, whose widths are tuned and which is not averaged (default: a
    /// tenth of --sweeps).
    #[arg(long = "burn-in", value_name = "N")]
    pub(crate) burn_in: Option<u64>,
    /// A row of trace.csv, structure.csv and acceptance.csv every N sweeps (default: a
    /// hundredth of --sweeps).
    #[arg(long, value_name = "N")]
    pub(crate) every: Option<u64>,
    /// The ensemble: `isolated` (fixed A-mass and energy, pair exchanges) or `semigrand`
    /// (each particle's N_i and U_i free at a bath temperature and field, MODEL.md section
    /// 11; every sweep after the burn-in a line of series.csv).
    #[arg(long, value_enum, default_value_t = EnsembleArg::Isolated)]
    pub(crate) ensemble: EnsembleArg,
    /// The semigrand bath temperature (default: the scene's initial temperature).
    #[arg(long)]
    pub(crate) temperature: Option<f64>,
    /// The semigrand field dmu (per unit A-mass); 0 is coexistence for delta = 0.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub(crate) field: f64,
    /// The semigrand cluster moves: auto (where exact: delta = 0, no field, surface
    /// tension), on, off.
    #[arg(long, value_enum, default_value_t = ClustersArg::Auto)]
    pub(crate) clusters: ClustersArg,
    /// No progress bar.
    #[arg(long)]
    pub(crate) quiet: bool,
}

/// `demix sample --ensemble`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum EnsembleArg {
    /// Fixed total A-mass and energy.
    Isolated,
    /// A bath temperature and a field.
    Semigrand,
}

/// `demix sample --clusters`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ClustersArg {
    /// Where they are exact.
    Auto,
    /// Always (refused where not exact).
    On,
    /// Never.
    Off,
}

/// `demix study`.
#[derive(Args)]
#[command(mut_arg("out", |a| a.help("Output directory (default: runs/<scene name>-study)")))]
#[command(mut_arg("force", |a| a.help("Replace an earlier study's outputs")))]
pub(crate) struct StudyArgs {
    #[command(flatten)]
    pub(crate) output: OutputArgs,
    /// CVODE relative tolerances, comma-separated (default 1e-2 ... 1e-10).
    #[arg(long, value_delimiter = ',')]
    pub(crate) rtols: Vec<f64>,
    /// RK4 steps, comma-separated (default: the stability limit, halved four times).
    #[arg(long, value_delimiter = ',')]
    pub(crate) dts: Vec<f64>,
    /// Linear solvers, comma-separated: faer, dense, gmres (default: those that suit).
    #[arg(long, value_delimiter = ',')]
    pub(crate) linear: Vec<String>,
    /// Runs per point; the median CPU time is kept.
    #[arg(long, default_value_t = 1)]
    pub(crate) repeat: usize,
    /// No progress lines.
    #[arg(long)]
    pub(crate) quiet: bool,
}

/// `demix reproduce`.
#[derive(Args)]
pub(crate) struct ReproduceArgs {
    /// Reduced versions (16x16 lattices, fewer sweep points): a few minutes.
    #[arg(long)]
    pub(crate) quick: bool,
    /// With fig8-10, also scan the box and D0 of Figs. 9-10 (32 runs to t = 300).
    #[arg(long)]
    pub(crate) scan: bool,
    /// Output directory (default: runs/reproduce or runs/reproduce-quick); an
    /// interrupted reproduction resumes from it.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// No progress lines.
    #[arg(long)]
    pub(crate) quiet: bool,
    /// Figures to make (default all): fig3 fig4 fig5 fig6 fig7 fig8-10 fig11-12.
    pub(crate) figures: Vec<String>,
}

/// `demix analyze`.
#[derive(Args)]
pub(crate) struct AnalyzeArgs {
    /// The run's output directory (with scene.json, trace.csv and snapshots/).
    pub(crate) dir: PathBuf,
    /// Replace the files of an earlier analysis.
    #[arg(long)]
    pub(crate) force: bool,
}

/// `demix ensemble`.
#[derive(Args)]
pub(crate) struct EnsembleArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Independent seeds: initial.seed = S .. S+N-1, each a run in DIR/seed-NNNN.
    #[arg(long, value_name = "N")]
    pub(crate) seeds: usize,
    /// The first seed S.
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub(crate) first_seed: u64,
    /// Runs at a time; each gets RAYON_NUM_THREADS = cores / J (at least 1).
    #[arg(long, value_name = "J", default_value_t = 1)]
    pub(crate) jobs: usize,
    #[command(flatten)]
    pub(crate) window: WindowArgs,
    #[command(flatten)]
    pub(crate) dir: StudyDirArgs,
}

/// The directory of a study of child runs (`demix ensemble`, `relaxation`, `tolerance`).
#[derive(Args)]
pub(crate) struct StudyDirArgs {
    /// The study directory (each run a subdirectory); the same command again completes an
    /// interrupted study.
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    /// Replace study outputs that would change (the runs are kept).
    #[arg(long)]
    pub(crate) force: bool,
    /// No progress lines.
    #[arg(long)]
    pub(crate) quiet: bool,
    /// MPI ranks of each child run (`demix run` under DEMIX_MPIEXEC, else mpiexec.mpich,
    /// else mpiexec, `-n R`); 1: each child one process.
    #[arg(long, value_name = "R", default_value_t = 1)]
    pub(crate) ranks: usize,
}

/// The fit window of `demix ensemble` and `demix tolerance`.
#[derive(Args)]
pub(crate) struct WindowArgs {
    /// Fit window: the outputs where L1 (the ensemble's mean; the reference run's) lies in
    /// [LO, HI] (default: between 3 kernel radii and a tenth of the box).
    #[arg(
        long,
        value_name = "LO,HI",
        value_delimiter = ',',
        conflicts_with = "window_t"
    )]
    pub(crate) window_l: Option<Vec<f64>>,
    /// Fit window: the outputs with t in [T0, T1].
    #[arg(long, value_name = "T0,T1", value_delimiter = ',')]
    pub(crate) window_t: Option<Vec<f64>>,
}

impl WindowArgs {
    /// The window the flags ask for (refused by name when malformed).
    pub(crate) fn window(&self) -> Result<demix::app::studies::ensemble_report::Window, Error> {
        Ok(demix::app::studies::ensemble_report::Window::from_flags(
            self.window_l.as_deref(),
            self.window_t.as_deref(),
        )?)
    }
}

/// `demix relaxation`.
#[derive(Args)]
pub(crate) struct RelaxationArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Initial temperatures below T_c, comma-separated; each a run in DIR/T-<T>. With
    /// --sizes: the one temperature of every size.
    #[arg(long, value_delimiter = ',', required = true)]
    pub(crate) temperatures: Vec<f64>,
    /// Critical slowing down with fluctuations: box sides in particles (three or more),
    /// each a fluctuating run in DIR/n-<n> at the scene's spacing, its times scaled by
    /// (n / n_scene)^4; the slowest modes' autocorrelation time tau against L, z fitted
    /// (slowing.csv, slowing.md, slowing.png).
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub(crate) sizes: Vec<usize>,
    /// t_F is the first time the entropy deficit falls below this fraction of its change.
    #[arg(long, value_name = "F", default_value_t = demix::stats::DEFAULT_FRACTION)]
    pub(crate) fraction: f64,
    /// The critical temperature (particles' temperature): a number, or a `demix fss`
    /// directory whose fss.json gives the isolated system's T_c for the same k_B, dimension
    /// and N0 (default: the fluid's mean-field T_c).
    #[arg(long, value_name = "T|DIR", allow_hyphen_values = true)]
    pub(crate) tc: Option<String>,
    /// Runs at a time; each gets RAYON_NUM_THREADS = cores / J (at least 1).
    #[arg(long, value_name = "J", default_value_t = 1)]
    pub(crate) jobs: usize,
    #[command(flatten)]
    pub(crate) dir: StudyDirArgs,
}

/// How `demix critical` reaches each equilibrium.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum MethodArg {
    /// `demix sample`: Metropolis pair exchange of exp(S / k_B).
    Sample,
    /// `demix run`: the fluctuating dynamics, averaged from the scene's run.average_from.
    Dynamics,
}

/// `demix critical`.
#[derive(Args)]
pub(crate) struct CriticalArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Temperatures, comma-separated, at least two; each a child in DIR/T-<T>.
    #[arg(long, value_delimiter = ',', required = true)]
    pub(crate) temperatures: Vec<f64>,
    /// How each temperature's equilibrium is reached.
    #[arg(long, value_enum, default_value_t = MethodArg::Sample)]
    pub(crate) method: MethodArg,
    /// The sampler's sweeps per temperature, the burn-in included (--method sample).
    #[arg(long, default_value_t = 20_000)]
    pub(crate) sweeps: u64,
    /// The sampler's burn-in sweeps (default: a tenth of --sweeps).
    #[arg(long = "burn-in", value_name = "N")]
    pub(crate) burn_in: Option<u64>,
    /// The sampler's rows (and time blocks) every N sweeps (default: a hundredth of --sweeps).
    #[arg(long, value_name = "N")]
    pub(crate) every: Option<u64>,
    /// Fit beta over T_c - T in [LO, HI] (default: every temperature below T_c).
    #[arg(long, value_name = "LO,HI", value_delimiter = ',')]
    pub(crate) fit: Option<Vec<f64>>,
    /// The critical temperature (particles' temperature): a number, or a `demix fss`
    /// directory whose fss.json gives the isolated system's T_c for the same k_B, dimension
    /// and N0 for the fit of beta (default: the block cumulants' crossings).
    #[arg(long, value_name = "T|DIR", allow_hyphen_values = true)]
    pub(crate) tc: Option<String>,
    /// Runs at a time; each gets RAYON_NUM_THREADS = cores / J (at least 1).
    #[arg(long, value_name = "J", default_value_t = 1)]
    pub(crate) jobs: usize,
    #[command(flatten)]
    pub(crate) dir: StudyDirArgs,
}

/// `demix fss`.
#[derive(Args)]
pub(crate) struct FssArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Particles a side, comma-separated, at least two (the scene's spacing kept).
    #[arg(long, value_delimiter = ',', required = true)]
    pub(crate) sizes: Vec<usize>,
    /// Bath temperatures, comma-separated, at least two; every size at each.
    #[arg(long, value_delimiter = ',', required = true)]
    pub(crate) temperatures: Vec<f64>,
    /// Sweeps per child, the burn-in included.
    #[arg(long, default_value_t = 20_000)]
    pub(crate) sweeps: u64,
    /// Burn-in sweeps per child (default: a tenth of --sweeps).
    #[arg(long = "burn-in", value_name = "N")]
    pub(crate) burn_in: Option<u64>,
    /// Children at a time; each gets RAYON_NUM_THREADS = cores / J (at least 1).
    #[arg(long, value_name = "J", default_value_t = 1)]
    pub(crate) jobs: usize,
    #[command(flatten)]
    pub(crate) dir: StudyDirArgs,
}

/// `demix tolerance`.
#[derive(Args)]
pub(crate) struct ToleranceArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Relative tolerances, comma-separated, at least two; each a run in DIR/rtol-<rtol>,
    /// the tightest the reference.
    #[arg(long, value_delimiter = ',', required = true)]
    pub(crate) rtols: Vec<f64>,
    #[command(flatten)]
    pub(crate) window: WindowArgs,
    #[command(flatten)]
    pub(crate) dir: StudyDirArgs,
}

/// `demix thermo`.
#[derive(Args)]
pub(crate) struct ThermoArgs {
    /// alpha = 1 - a_AB / a, in (0, 2).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) alpha: f64,
    /// delta = (a_BB - a_AA)/(a_AA + a_BB), in (-1, 1).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) delta: f64,
    /// Lowest temperature.
    #[arg(long, default_value_t = 0.3)]
    pub(crate) t_min: f64,
    /// Number of temperatures, equally spaced from t_min to T_c = 1.
    #[arg(long, default_value_t = 71)]
    pub(crate) points: usize,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Run a scene: trace.csv, snapshots/, summary.json in the output dir.
    Run(RunArgs),
    /// Metropolis pair-exchange Monte Carlo of exp(S / k_B) at fixed A-mass and energy
    /// (the scene's fluctuations.k_B > 0): trace.csv, structure.csv, snapshots/ and
    /// acceptance.csv every --every sweeps, and after the burn-in the equilibrium files
    /// (structure_mean.csv, histograms.csv, modes.csv, autocorrelation.csv); resumable.
    Sample(SampleArgs),
    /// Continue a run (or a sampler) from its last checkpoint.
    Resume {
        /// The run's output directory.
        dir: PathBuf,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Validate a scene and print its derived parameters as JSON.
    Check(SceneArgs),
    /// Error against run time: a reference, then a sweep of CVODE tolerances and RK4 steps;
    /// writes study.csv and study.png and prints a markdown table.
    Study(StudyArgs),
    /// Reproduce the paper's figures: runs, PNG plots, CSV data and REPRODUCTION.md.
    Reproduce(ReproduceArgs),
    /// Coarsening observables of a run recomputed from its snapshots: structure.csv (S(k)
    /// in shells), domains.csv (k1, k2, L1, L2, interface density, domains per snapshot)
    /// and domains.png in RUN_DIR/analysis/, with coarsening.png, collapse.png and (for a
    /// run that equilibrated) relaxation.png from every output; prints domains.csv.
    Analyze(AnalyzeArgs),
    /// Independent seeds of a coarsening scene, each a child run, averaged output by output:
    /// ensemble.csv, ensemble_structure.csv, coarsening.png, collapse.png and ensemble.md
    /// (the exponent of L1 ~ t^a with its standard error); resumable.
    Ensemble(EnsembleArgs),
    /// Critical slowing down: the scene at several initial temperatures below T_c, each a
    /// child run; the relaxation time of each run's entropy in relaxation.csv,
    /// relaxation.md (with tau ~ (T_c - T)^(-z nu)) and relaxation.png; resumable.
    Relaxation(RelaxationArgs),
    /// What the tolerance costs a coarsening study and what it changes: the scene at
    /// several rtols, one child run at a time, each held against the tightest (steps, wall
    /// and CPU time, energy drift, the deviation of L1(t), the exponent of L1 ~ t^a);
    /// tolerance.csv and tolerance.md; resumable.
    Tolerance(ToleranceArgs),
    /// The fluctuating model's critical region by block analysis: the scene at several
    /// temperatures, each a child (demix sample, or demix run with --method dynamics);
    /// critical.csv (per T the peaks x_d, x_l of P_l(x), the width and the Binder cumulants
    /// U_l), critical.md (T_c from the cumulant crossings, beta fitted, beta_eff) and
    /// pictures; resumable.
    Critical(CriticalArgs),
    /// Finite-size scaling (MODEL.md section 11): a semigrand sampler per size and bath
    /// temperature, each a child in DIR/L<L>-T-<T>; fss.csv (per size U_L, xi/L, chi,
    /// <|m|>, dU/dT against T by multiple-histogram reweighting), fss.md (per pair of sizes
    /// the crossings, U*, xi/L*, gamma/nu, beta/nu, 1/nu; T_c) and pictures; resumable.
    Fss(FssArgs),
    /// List the built-in scenes.
    Scenes,
    /// Coexistence and spinodal curves as CSV on stdout.
    Thermo(ThermoArgs),
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// Every command's flags and argument ids are its own once (a flattened group adds no
    /// second `--force`), and clap's own consistency checks pass (they run in debug
    /// builds only: `make test` builds in release, hence the explicit checks).
    #[test]
    fn every_flag_of_every_command_is_defined_once() {
        let cli = Cli::command();
        cli.clone().debug_assert();
        let mut commands = 0;
        for cmd in cli.get_subcommands() {
            commands += 1;
            let mut longs: Vec<&str> = cmd.get_arguments().filter_map(|a| a.get_long()).collect();
            let mut ids: Vec<&str> = cmd.get_arguments().map(|a| a.get_id().as_str()).collect();
            let (n_longs, n_ids) = (longs.len(), ids.len());
            longs.sort_unstable();
            longs.dedup();
            ids.sort_unstable();
            ids.dedup();
            assert_eq!(
                longs.len(),
                n_longs,
                "`demix {}`: a flag twice",
                cmd.get_name()
            );
            assert_eq!(
                ids.len(),
                n_ids,
                "`demix {}`: an argument twice",
                cmd.get_name()
            );
        }
        assert!(commands >= 10, "{commands} commands");
    }
}
