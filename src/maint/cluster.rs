//! `demix-maint cluster-report`: strong scaling from one to two MPI ranks on this machine, the
//! exchange volumes per step measured in the two-rank run, and from them the projected
//! time per step of large 3D runs on a cluster ([`crate::projection`]).
//!
//! Three child runs of the same scene: without a launcher on every core (the threaded
//! reference), and under `mpiexec -n 1` and `-n 2` with one thread per rank, so that the
//! ranks share the machine's cores as the threads did. Wall times are the runs' own
//! integrator seconds (`summary.json`), so process start and output writing weigh in
//! neither; the volumes are each rank's own counts (`summary.json`'s `distributed`
//! block), divided by the steps.

use crate::projection::{project, slab_limit, Cut, Network, PerStep, Projection};
use demix::bench::load_average;
use demix::error::{Error, ReportProblem};
use demix::io::atomic::write_atomic;
use demix::parallel::blocks::Blocks;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// What `demix-maint cluster-report` is asked.
pub struct ClusterOptions {
    /// The demix executable.
    pub demix: PathBuf,
    /// The MPI launcher (`mpiexec.mpich`, say).
    pub launcher: String,
    /// Where `cluster.md` and `cluster.json` go.
    pub out: PathBuf,
    /// A small lattice and a short horizon (a smoke run of the report itself).
    pub quick: bool,
}

/// The projected runs: lattice sides and rank counts.
pub const PROJECTED_SIDES: [usize; 2] = [256, 512];
/// The projected rank counts.
pub const PROJECTED_RANKS: [usize; 2] = [64, 512];

/// One measured child run.
struct Run {
    label: &'static str,
    summary: Value,
}

impl Run {
    fn number(&self, path: &[&str]) -> Result<f64, Error> {
        let mut v = &self.summary;
        for k in path {
            v = &v[*k];
        }
        v.as_f64().ok_or_else(|| {
            Error::Report(ReportProblem::Missing {
                what: format!(
                    "`{}` in the summary of the {} run",
                    path.join("."),
                    self.label
                ),
            })
        })
    }

    fn steps(&self) -> Result<f64, Error> {
        self.number(&["solver", "statistics", "steps"])
    }

    fn wall(&self) -> Result<f64, Error> {
        self.number(&["solver", "integrator_wall_s"])
    }
}

/// The scene and its overrides.
fn scene(quick: bool) -> (&'static str, Vec<String>) {
    let (n, l, t) = if quick {
        (12, 67.5, 200.0)
    } else {
        (48, 270.0, 10000.0)
    };
    (
        "coarsening_64cube",
        vec![
            format!("lattice.particles_per_side={n}"),
            format!("lattice.box={l}"),
            format!("run.t_end={t}"),
            "run.outputs=2".into(),
            "run.snapshots=1".into(),
            "solver.linear=gmres_fft".into(),
        ],
    )
}

/// Runs `cmd` to completion; `what` names it in the error.
fn run(mut cmd: Command, what: &str) -> Result<(), Error> {
    let status = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .status()
        .map_err(|e| Error::io(what.to_string(), e))?;
    if status.success() {
        Ok(())
    } else {
        Err(Error::Report(ReportProblem::Child {
            what: what.to_string(),
            status: status.to_string(),
        }))
    }
}

/// One child run of the scene into `dir`: `ranks` under the launcher, or none.
fn child(
    o: &ClusterOptions,
    label: &'static str,
    ranks: Option<usize>,
    dir: &Path,
) -> Result<Run, Error> {
    let (name, sets) = scene(o.quick);
    let mut cmd = match ranks {
        Some(n) => {
            let mut c = Command::new(&o.launcher);
            c.arg("-n").arg(n.to_string()).arg(&o.demix);
            c.env("RAYON_NUM_THREADS", "1");
            c
        }
        None => Command::new(&o.demix),
    };
    cmd.args(["run", name, "--quiet", "--force", "--out"])
        .arg(dir);
    for s in &sets {
        cmd.arg("--set").arg(s);
    }
    run(cmd, &format!("the {label} run"))?;
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| Error::io(format!("reading {}", path.display()), e))?;
    let summary = serde_json::from_str(&text).map_err(|e| {
        Error::Report(ReportProblem::Missing {
            what: format!("a summary in {}: {e}", path.display()),
        })
    })?;
    Ok(Run { label, summary })
}

/// The largest over ranks of one traffic counter of the two-rank run.
fn per_rank_max(r: &Run, key: &str) -> Result<f64, Error> {
    let ranks = r.summary["distributed"]["per_rank"]
        .as_array()
        .ok_or_else(|| {
            Error::Report(ReportProblem::Missing {
                what: format!(
                    "`distributed.per_rank` in the summary of the {} run",
                    r.label
                ),
            })
        })?;
    Ok(ranks
        .iter()
        .filter_map(|p| p["traffic"][key].as_f64())
        .fold(0.0, f64::max))
}

/// Runs the three children and writes the report; returns its text.
pub fn report(o: &ClusterOptions) -> Result<String, Error> {
    demix::io::atomic::writable_dir(&o.out)?;
    let scratch = std::env::temp_dir().join(format!("demix-cluster-{}", std::process::id()));
    let load_start = load_average();
    let threads = child(o, "threaded", None, &scratch.join("threads"))?;
    let one = child(o, "1-rank", Some(1), &scratch.join("ranks-1"))?;
    let two = child(o, "2-rank", Some(2), &scratch.join("ranks-2"))?;
    let load_end = load_average();
    std::fs::remove_dir_all(&scratch)
        .map_err(|e| Error::io(format!("removing {}", scratch.display()), e))?;

    let dim = two.number(&["derived", "dim"])? as usize;
    let particles = two.number(&["derived", "particles"])?;
    let side = particles.powf(1.0 / dim as f64).round() as usize;
    let steps = two.steps()?;
    let halo_layers = two.number(&["distributed", "halo_layers"])? as usize;
    let m = PerStep {
        dim,
        side,
        ranks: 2,
        halo_layers,
        halo_messages: per_rank_max(&two, "halo_messages")? / steps,
        halo_values: per_rank_max(&two, "halo_values")? / steps,
        transposes: per_rank_max(&two, "transposes")? / steps,
        transpose_values: per_rank_max(&two, "transpose_values")? / steps,
        reductions: per_rank_max(&two, "all_gathers")? / steps,
        all_gather_values: per_rank_max(&two, "all_gather_values")? / steps,
        compute_s_per_particle: one.wall()? / one.steps()? / particles,
    };
    let net = Network::HDR_100;
    let projections: Vec<Projection> = PROJECTED_SIDES
        .iter()
        .flat_map(|&n| PROJECTED_RANKS.iter().map(move |&p| (n, p)))
        .map(|(n, p)| project(&m, &net, n, p))
        .collect();

    let (name, sets) = scene(o.quick);
    let mut md = String::from("# Distributed runs: strong scaling and a cluster projection\n\n");
    writeln!(
        md,
        "Written by `demix-maint cluster-report{}` (`make cluster-report`).",
        if o.quick { " --quick" } else { "" }
    )
    .unwrap();
    writeln!(
        md,
        "Scene `{name}` with `{}`; load average {} at start, {} at end (2 cores, shared).\n",
        sets.join(" "),
        fmt_load(load_start),
        fmt_load(load_end)
    )
    .unwrap();
    md.push_str("## Strong scaling on this machine\n\n| run | steps | integrator wall s | s per step |\n|---|---|---|---|\n");
    for r in [&threads, &one, &two] {
        let (w, s) = (r.wall()?, r.steps()?);
        writeln!(md, "| {} | {} | {:.2} | {:.4} |", r.label, s, w, w / s).unwrap();
    }
    let per_step = |r: &Run| -> Result<f64, Error> { Ok(r.wall()? / r.steps()?) };
    let speedup = per_step(&one)? / per_step(&two)?;
    let vs_threads = per_step(&two)? / per_step(&threads)?;
    writeln!(md, "\n- Per step, two ranks of one thread each took {:.2} times the time of one rank of one thread: a speedup of {speedup:.2} (strong-scaling efficiency {:.0} %).", 1.0 / speedup, 50.0 * speedup).unwrap();
    writeln!(
        md,
        "- Two ranks took {vs_threads:.2} times the time per step of one process on two threads."
    )
    .unwrap();
    writeln!(md, "- Steps: {} on one rank, {} on two (CVODE's reductions are folded per rank, so the runs agree within the tolerance, not to the bit).", one.steps()?, two.steps()?).unwrap();

    let peak = |r: &Run| -> f64 {
        r.summary["distributed"]["per_rank"]
            .as_array()
            .map(|v| {
                v.iter()
                    .filter_map(|p| p["peak_bytes"].as_f64())
                    .fold(0.0, f64::max)
            })
            .unwrap_or(0.0)
    };
    let (p1, p2) = (peak(&one), peak(&two));
    writeln!(md, "- Peak memory per rank: {:.0} MB on one rank, at most {:.0} MB on each of two ({:.2} of the one-rank peak).", p1 / 1e6, p2 / 1e6, p2 / p1).unwrap();
    if p2 > 0.75 * p1 {
        md.push_str("- Each rank holds the model of its slab only, but not everything shrinks with the ranks: a process's fixed part (the program, MPI's buffers), the ghost layers, and rank 0's whole state and snapshot fields at outputs; at this size two ranks do not halve the memory per rank.\n");
    }
    md.push('\n');
    md.push_str("## Measured exchanges per step and per rank (two ranks)\n\n");
    writeln!(md, "| halo messages | halo values | transposes | transpose values | reductions | all-gathered values |\n|---|---|---|---|---|---|\n| {:.1} | {:.0} | {:.1} | {:.0} | {:.1} | {:.0} |\n", m.halo_messages, m.halo_values, m.transposes, m.transpose_values, m.reductions, m.all_gather_values).unwrap();
    writeln!(md, "Halo width {} layers; one value is 8 bytes. Compute per particle per step (one rank, one thread): {:.3e} s.\n", halo_layers, m.compute_s_per_particle).unwrap();
    let (halo_s, transpose_s) = (
        per_rank_max(&two, "halo_s")? / steps,
        per_rank_max(&two, "transpose_s")? / steps,
    );
    let step_s = per_step(&two)?;
    writeln!(md, "Measured wall time per step inside the exchanges (the slowest rank; waiting for the other rank included): halo swaps {:.2e} s ({:.1} % of the step), transposes {:.2e} s ({:.1} %). Overlapping the halo swap with the interior's work could hide at most the halo's share here.\n", halo_s, 100.0 * halo_s / step_s, transpose_s, 100.0 * transpose_s / step_s).unwrap();

    write_projections(&mut md, &net, halo_layers, &projections);
    let json =
        serde_json::json!({ "measured_per_step": m, "network": net, "projections": projections });
    write_atomic(&o.out.join("cluster.md"), md.as_bytes())?;
    write_atomic(
        &o.out.join("cluster.json"),
        serde_json::to_string_pretty(&json)
            .expect("serialises")
            .as_bytes(),
    )?;
    Ok(md)
}

/// The report's projection section: the network model, then one row per projected run.
fn write_projections(
    md: &mut String,
    net: &Network,
    halo_layers: usize,
    projections: &[Projection],
) {
    md.push_str("## Projected time per step on a cluster\n\n");
    writeln!(md, "Network model: {}. Parts added without overlap (see `src/maint/projection.rs`). Slabs allow at most n / {h} ranks (the halo comes from the nearest neighbour only); past that a run takes pencils, a grid p1 x p2 of the last two axes, each part at least {h} thick.\n", net.name, h = halo_layers).unwrap();
    md.push_str("| lattice | ranks | cut | compute s | halo s | transpose s | reduction s | gathered state s | total s | communication | limit |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for p in projections {
        let cut = match p.cut {
            Cut::Slabs => "slabs".to_string(),
            Cut::Pencils { p1, p2 } => format!("pencils {p1}x{p2}"),
        };
        writeln!(
            md,
            "| {}^3 | {} | {} | {:.3} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} | {:.1} % | {} |",
            p.side,
            p.ranks,
            cut,
            p.compute_s,
            p.halo_s,
            p.transpose_s,
            p.reduction_s,
            p.gather_s,
            p.total_s(),
            100.0 * p.communication_fraction(),
            p.limit()
        )
        .unwrap();
    }
    md.push('\n');
    for &n in &PROJECTED_SIDES {
        writeln!(
            md,
            "- {n}^3: slabs reach at most {} ranks, pencils {}.",
            slab_limit(n, halo_layers),
            Blocks::max_ranks(n, 3, halo_layers)
        )
        .unwrap();
    }
}

fn fmt_load(l: Option<f64>) -> String {
    l.map(|v| format!("{v:.1}"))
        .unwrap_or_else(|| "unknown".into())
}
