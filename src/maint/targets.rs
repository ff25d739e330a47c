//! `demix-maint targets-report`: the project's headline runs, each a child `demix run` measured
//! from outside (wall and CPU time and peak resident set by `child`; steps,
//! iterations and drifts from the run's `summary.json`), written with the ratios the
//! documentation quotes to `targets.md` and `targets.csv`. The RK4 rows run a short horizon
//! and extrapolate: the run's own wall time plus its integration rate between its first and
//! last output times the rest of the horizon.

use crate::child::{run_measured, Measured};
use demix::app::summary::{SolverReport, Summary};
use demix::bench::load_average;
use demix::error::{Error, SnapshotProblem};
use demix::io::atomic::write_atomic;
use demix::scene::{self, BathMode};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What `demix-maint targets-report` is asked.
pub struct TargetOptions {
    /// The demix executable to run.
    pub demix: PathBuf,
    /// Where `targets.md` and `targets.csv` go.
    pub out: PathBuf,
    /// Small lattices and short horizons (a smoke run of the report itself).
    pub quick: bool,
    /// The throughput targets (1024x1024 to t = 1e7, 128^3 to t = 1e6) instead of the
    /// headline runs and the crossover.
    pub large: bool,
}

/// One headline run.
struct Target {
    /// Short label, also the run directory's name.
    id: &'static str,
    /// What the run is, for the table.
    what: String,
    /// The shipped scene.
    scene: &'static str,
    /// Its overrides.
    sets: Vec<String>,
    /// For a short RK4 run: the horizon its time is extrapolated to.
    extrapolate_to: Option<f64>,
}

/// `(t, wall_s)` of one trace row.
type TraceRow = (f64, f64);

/// A measured run.
struct Row {
    target: Target,
    outside: Measured,
    summary: Summary,
    /// `(t, wall_s)` of the trace's first and last rows.
    first: TraceRow,
    last: TraceRow,
}

impl Row {
    /// Wall seconds of the whole run, extrapolated to the horizon for a short RK4 run.
    fn wall_s(&self) -> f64 {
        match self.target.extrapolate_to {
            None => self.outside.wall_s,
            Some(t) => self.outside.wall_s + self.rate() * (t - self.last.0),
        }
    }

    /// Wall seconds per time unit between the first and last outputs.
    fn rate(&self) -> f64 {
        (self.last.1 - self.first.1) / (self.last.0 - self.first.0)
    }

    /// CVODE's wall time per step in right-hand-side evaluations.
    fn rhs_equivalents(&self) -> Option<f64> {
        match self.summary.solver.as_ref() {
            Some(SolverReport::Cvode {
                rhs_equivalents_per_step,
                ..
            }) => *rhs_equivalents_per_step,
            _ => None,
        }
    }

    /// The solver's label and its step count.
    fn solver(&self) -> (String, u64, Option<f64>) {
        match self.summary.solver.as_ref() {
            Some(SolverReport::Rk4 { dt, steps, .. }) => (format!("RK4, dt {dt:.3}"), *steps, None),
            Some(SolverReport::Cvode {
                linear,
                rtol,
                statistics,
                gmres_iterations_per_newton,
                ..
            }) => (
                format!("CVODE {}, rtol {rtol:e}", linear.name()),
                statistics.steps,
                *gmres_iterations_per_newton,
            ),
            Some(SolverReport::Ida {
                rtol, statistics, ..
            }) => (format!("IDA faer, rtol {rtol:e}"), statistics.steps, None),
            Some(SolverReport::EulerMaruyama(r)) => (
                format!("Euler-Maruyama, dt {:.3}", r.dt),
                r.statistics.steps,
                None,
            ),
            Some(SolverReport::Trapezoidal(r)) => (
                format!("trapezoidal, dt {:.3}", r.dt),
                r.statistics.steps,
                None,
            ),
            Some(SolverReport::MetropolisPairs(r)) => (
                format!("Metropolis pair steps, dt {:.3}", r.dt),
                r.steps,
                None,
            ),
            None => ("-".into(), 0, None),
        }
    }
}

/// The lattice overrides of quick mode (`n`x`n` or `n^3` in box `l`), none in full mode.
fn lattice(quick: bool, n: usize, l: f64) -> Vec<String> {
    if quick {
        vec![
            format!("lattice.particles_per_side={n}"),
            format!("lattice.box={l}"),
        ]
    } else {
        vec![]
    }
}

/// The override that puts the shipped scene's baths where they lie in a box `factor`
/// times its own, in `mode` (at rate 10 when a penalty).
fn baths(scene_name: &str, factor: f64, mode: BathMode) -> Result<String, Error> {
    let mut sc = scene::parse(&scene::load_text(scene_name)?, &[])?;
    for b in &mut sc.baths {
        b.shape.scale(factor);
        b.mode = mode;
        if mode == BathMode::Penalty {
            b.rate = 10.0;
        }
    }
    Ok(format!(
        "baths={}",
        serde_json::to_string(&sc.baths).expect("baths serialise")
    ))
}

/// The runs of the report.
fn targets(quick: bool) -> Result<Vec<Target>, Error> {
    let (n2, l2, t2, t2_rk4) = if quick {
        (32, 180.0, 1e4, 2000.0)
    } else {
        (256, 1440.0, 1e6, 8000.0)
    };
    let (n3, l3, t3, t3_rk4) = if quick {
        (8, 45.0, 1000.0, 300.0)
    } else {
        (64, 360.0, 1e4, 1000.0)
    };
    let rk4 = |t_rk4: f64| {
        vec![
            "solver.method=rk4".to_string(),
            format!("run.t_end={t_rk4}"),
            format!("run.outputs=[100,{t_rk4}]"),
            "run.snapshots=1".to_string(),
        ]
    };
    let mut v = vec![
        Target {
            id: "coarsening_256",
            what: format!(
                "`coarsening_256`: {n2}x{n2}, L = {l2}, T_init 0.6, q = 1, to t = {t2:e}"
            ),
            scene: "coarsening_256",
            sets: with(lattice(quick, n2, l2), vec![format!("run.t_end={t2}")]),
            extrapolate_to: None,
        },
        Target {
            id: "coarsening_256_rk4",
            what: format!("same, RK4 at 0.8 of its limit, measured to t = {t2_rk4:e}"),
            scene: "coarsening_256",
            sets: with(lattice(quick, n2, l2), rk4(t2_rk4)),
            extrapolate_to: Some(t2),
        },
        Target {
            id: "coarsening_64cube",
            what: format!(
                "`coarsening_64cube`: {n3}^3, L = {l3}, T_init 0.6, q = 0.5, to t = {t3:e}"
            ),
            scene: "coarsening_64cube",
            sets: with(lattice(quick, n3, l3), vec![format!("run.t_end={t3}")]),
            extrapolate_to: None,
        },
        Target {
            id: "coarsening_64cube_rk4",
            what: format!("same, RK4 at 0.8 of its limit, measured to t = {t3_rk4:e}"),
            scene: "coarsening_64cube",
            sets: with(lattice(quick, n3, l3), rk4(t3_rk4)),
            extrapolate_to: Some(t3),
        },
    ];
    for (fig, t_end) in [("fig11", 75000.0), ("fig12", 300000.0)] {
        let (factor, t) = if quick { (0.25, 2000.0) } else { (1.0, t_end) };
        let mut base = lattice(quick, 16, 90.0);
        if quick {
            base.push(format!("run.t_end={t}"));
            base.push(format!("run.outputs=[{},{t}]", t / 2.0));
            base.push("run.snapshots=1".into());
        }
        for (mode, id) in [
            (
                BathMode::Fixed,
                if fig == "fig11" {
                    "fig11_fixed"
                } else {
                    "fig12_fixed"
                },
            ),
            (
                BathMode::Penalty,
                if fig == "fig11" {
                    "fig11_penalty"
                } else {
                    "fig12_penalty"
                },
            ),
        ] {
            let mut sets = base.clone();
            sets.push(baths(fig, factor, mode)?);
            let how = match mode {
                BathMode::Fixed => "fixed baths (IDA)",
                BathMode::Penalty => {
                    sets.push("solver.method=cvode".into());
                    "penalty baths at rate 10 (CVODE)"
                }
            };
            v.push(Target {
                id,
                what: format!("`{fig}`, {how}, to t = {t:e}"),
                scene: fig,
                sets,
                extrapolate_to: None,
            });
        }
    }
    Ok(v)
}

/// The throughput targets: the coarsening scenes on lattices 16 and 8 times as large
/// (same spacing, so the same physics per particle), to long horizons.
fn large_targets(quick: bool) -> Vec<Target> {
    let (n2, t2, n3, t3) = if quick {
        (64, 1e5, 16, 1e4)
    } else {
        (1024, 1e7, 128, 1e6)
    };
    let (l2, l3) = (n2 as f64 * 5.625, n3 as f64 * 5.625);
    vec![
        Target {
            id: "coarsening_1024",
            what: format!(
                "`coarsening_256` on {n2}x{n2}, L = {l2}, T_init 0.6, q = 1, to t = {t2:e}"
            ),
            scene: "coarsening_256",
            sets: with(lattice(true, n2, l2), vec![format!("run.t_end={t2}")]),
            extrapolate_to: None,
        },
        Target {
            id: "coarsening_128cube",
            what: format!(
                "`coarsening_64cube` on {n3}^3, L = {l3}, T_init 0.6, q = 0.5, to t = {t3:e}"
            ),
            scene: "coarsening_64cube",
            sets: with(lattice(true, n3, l3), vec![format!("run.t_end={t3}")]),
            extrapolate_to: None,
        },
    ]
}

/// `a` then `b`.
fn with(mut a: Vec<String>, b: Vec<String>) -> Vec<String> {
    a.extend(b);
    a
}

/// The lattice sides of the `auto` crossover runs.
const CROSSOVER_SIDES: [usize; 4] = [8, 10, 12, 14];

/// Runs of each crossover point; the shortest is kept.
const CROSSOVER_REPEATS: usize = 3;

/// One crossover run: side, surface tension, solver, wall seconds.
struct Crossover {
    n: usize,
    q: f64,
    faer_s: f64,
    fft_s: f64,
}

/// The `auto` crossover: E3 (T_init 0.6, its spacing) on `n`x`n` lattices to t = 2 10^5,
/// with faer's LU and with `gmres_fft`, without and with surface tension.
fn crossover(demix: &Path, scratch: &Path) -> Result<Vec<Crossover>, Error> {
    let mut v = Vec::new();
    for q in [0.0, 1.0] {
        for n in CROSSOVER_SIDES {
            let mut wall = [0.0; 2];
            for (k, linear) in ["faer", "gmres_fft"].into_iter().enumerate() {
                let id = format!("crossover_q{q}_n{n}_{linear}");
                let dir = scratch.join(&id);
                let sets = [
                    format!("lattice.particles_per_side={n}"),
                    format!("lattice.box={}", n as f64 * 5.625),
                    format!("surface_tension={q}"),
                    format!("solver.linear={linear}"),
                    "run.t_end=200000".into(),
                    "run.outputs=2".into(),
                    "run.snapshots=1".into(),
                ];
                // The shortest of three: these runs take a fraction of a second, where a
                // shared machine's noise is of their size. `--force` replaces the last one.
                let mut best = f64::INFINITY;
                for _ in 0..CROSSOVER_REPEATS {
                    let mut cmd = run_command(demix, "e3", &dir, &sets);
                    cmd.arg("--force");
                    run_measured(cmd, &format!("running {} for {id}", demix.display()))?;
                    // The run's own wall time at its last output: the integration, without
                    // the process start and the set-up both solvers share.
                    best = best.min(trace_ends(&dir)?.1 .1);
                }
                wall[k] = best;
            }
            v.push(Crossover {
                n,
                q,
                faer_s: wall[0],
                fft_s: wall[1],
            });
        }
    }
    Ok(v)
}

/// The crossover table and its sentence: the largest side at which faer was faster.
fn crossover_markdown(rows: &[Crossover]) -> String {
    let mut md = String::from("## The `auto` crossover\n\nE3 (T_init 0.6, spacing 5.625) on n x n lattices to t = 2 10^5 (two outputs, so that file syncs do not weigh), the run's own wall seconds at its last output (the shortest of three; process start and set-up excluded) with the direct and the matrix-free solver:\n\n| q | n | faer s | gmres_fft s |\n|---|---|---|---|\n");
    for r in rows {
        writeln!(
            md,
            "| {} | {} | {:.3} | {:.3} |",
            r.q, r.n, r.faer_s, r.fft_s
        )
        .unwrap();
    }
    md.push('\n');
    for q in [0.0, 1.0] {
        let faster: Vec<usize> = rows
            .iter()
            .filter(|r| r.q == q && r.faer_s < r.fft_s)
            .map(|r| r.n)
            .collect();
        let what = if q == 0.0 { "without" } else { "with" };
        match faster.iter().max() {
            Some(n) => writeln!(md, "- {what} surface tension faer was faster up to {n}x{n} ({} of the sides measured).", faster.len()).unwrap(),
            None => writeln!(md, "- {what} surface tension faer was faster at none of the sides measured.").unwrap(),
        }
    }
    md
}

/// `(t, wall_s)` of the first and last rows of the trace in `dir`.
fn trace_ends(dir: &Path) -> Result<(TraceRow, TraceRow), Error> {
    let path = dir.join("trace.csv");
    let cols = demix::app::report::curves::trace_numbers(&path, &["t", "wall_s"])?;
    let (t, w) = (&cols[0], &cols[1]);
    if t.len() < 2 {
        return Err(Error::ReadBack {
            path,
            problem: SnapshotProblem::Csv("fewer than two rows".to_string()),
        });
    }
    Ok(((t[0], w[0]), (t[t.len() - 1], w[w.len() - 1])))
}

/// `demix run SCENE --quiet --out DIR --set S...`.
fn run_command(demix: &Path, scene: &str, dir: &Path, sets: &[String]) -> Command {
    let mut cmd = Command::new(demix);
    cmd.args(["run", scene, "--quiet", "--out"]).arg(dir);
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd
}

/// Runs `t` with `demix` into `scratch/<id>` and measures it.
fn measure(demix: &Path, t: Target, scratch: &Path) -> Result<Row, Error> {
    let dir = scratch.join(t.id);
    let cmd = run_command(demix, t.scene, &dir, &t.sets);
    eprintln!("targets-report: {} ({})", t.id, t.sets.join(" "));
    let outside = run_measured(cmd, &format!("running {} for {}", demix.display(), t.id))?;
    let summary = Summary::read(&dir.join("summary.json"))?;
    let (first, last) = trace_ends(&dir)?;
    Ok(Row {
        target: t,
        outside,
        summary,
        first,
        last,
    })
}

/// The ratio sentences: CVODE against RK4 for each scene, penalty against fixed baths.
fn sentences(rows: &[Row]) -> String {
    let by = |id: &str| rows.iter().find(|r| r.target.id == id);
    let mut s = String::new();
    for (a, b) in [
        ("coarsening_256", "coarsening_256_rk4"),
        ("coarsening_64cube", "coarsening_64cube_rk4"),
    ] {
        if let (Some(a), Some(b)) = (by(a), by(b)) {
            writeln!(
                s,
                "- `{}`: CVODE takes {:.1} s wall against RK4's {:.1} s extrapolated: **{:.1} times faster**. CVODE's last step is {:.0} time units, RK4's {:.2}.",
                a.target.id,
                a.wall_s(),
                b.wall_s(),
                b.wall_s() / a.wall_s(),
                last_step(a),
                last_step(b),
            )
            .unwrap();
        }
    }
    for id in ["coarsening_1024", "coarsening_128cube"] {
        if let Some(r) = by(id) {
            let (_, steps, _) = r.solver();
            writeln!(
                s,
                "- `{id}`: {:.0} s wall ({:.1} min), CPU / wall {:.2}, {steps} steps, {} RHS-equivalents per step, peak {:.2} GB.",
                r.wall_s(),
                r.wall_s() / 60.0,
                r.outside.cpu_s / r.outside.wall_s,
                r.rhs_equivalents().map_or("-".into(), |e| format!("{e:.2}")),
                r.outside.peak_bytes / 1e9,
            )
            .unwrap();
        }
    }
    for fig in ["fig11", "fig12"] {
        let (f, p) = (by(&format!("{fig}_fixed")), by(&format!("{fig}_penalty")));
        if let (Some(f), Some(p)) = (f, p) {
            writeln!(
                s,
                "- `{fig}`: penalty baths (CVODE) {:.1} s against fixed baths (IDA) {:.1} s: {:.1} times faster, at {:.0} % of the peak memory.",
                p.wall_s(),
                f.wall_s(),
                f.wall_s() / p.wall_s(),
                100.0 * p.outside.peak_bytes / f.outside.peak_bytes,
            )
            .unwrap();
        }
    }
    s
}

/// The solver's last step (RK4: its fixed step).
fn last_step(r: &Row) -> f64 {
    match r.summary.solver.as_ref() {
        Some(SolverReport::Rk4 { dt, .. }) => *dt,
        Some(SolverReport::Cvode { statistics, .. } | SolverReport::Ida { statistics, .. }) => {
            statistics.last_step
        }
        Some(SolverReport::EulerMaruyama(r) | SolverReport::Trapezoidal(r)) => r.dt,
        Some(SolverReport::MetropolisPairs(r)) => r.dt,
        None => f64::NAN,
    }
}

/// `targets.md`: the command, the table and the sentences.
fn markdown(rows: &[Row], opts: &TargetOptions, load: [Option<f64>; 2]) -> String {
    let mut md = format!(
        "# The {}targets, measured\n\nWritten by `demix-maint targets-report{}{}` (`make targets-{}report`): each run is a child `demix run` of a shipped scene, measured from outside on this machine, one run each. Wall: spawn to exit (RK4 rows: extrapolated, the short run's wall time plus its rate between its first and last output times the rest of the horizon). CPU: user and system time of the child (all threads), sampled every 20 ms; for the RK4 rows, of the short run. Peak: the child's peak resident set (`VmHWM`). The machine's one-minute load average was {} at the start and {} at the end (2 cores; above 2, other work shared them).\n\n",
        if opts.large { "throughput " } else { "" },
        if opts.large { " --large" } else { "" },
        if opts.quick { " --quick" } else { "" },
        if opts.large { "large-" } else { "" },
        fmt_load(load[0]),
        fmt_load(load[1]),
    );
    md.push_str("| run | integrator | wall s | CPU s | CPU / wall | peak MB | steps | GMRES iterations per Newton | RHS-equivalents per step | mass drift | energy drift |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let (solver, steps, gmres) = r.solver();
        let inv = r.summary.invariants.as_ref();
        let ext = r.target.extrapolate_to.is_some();
        writeln!(
            md,
            "| {} | {solver} | {}{:.1} | {:.1} | {:.2} | {:.0} | {steps}{} | {} | {} | {} | {} |",
            r.target.what,
            if ext { "~" } else { "" },
            r.wall_s(),
            r.outside.cpu_s,
            r.outside.cpu_s / r.outside.wall_s,
            r.outside.peak_bytes / 1e6,
            if ext { " (measured)" } else { "" },
            gmres.map_or("-".into(), |g| format!("{g:.2}")),
            r.rhs_equivalents()
                .map_or("-".into(), |e| format!("{e:.2}")),
            inv.map_or("-".into(), |i| format!("{:.1e}", i.mass_a_drift_relative)),
            inv.map_or("-".into(), |i| format!("{:.1e}", i.energy_drift_relative)),
        )
        .unwrap();
    }
    md.push('\n');
    md.push_str(&sentences(rows));
    let split = step_split(rows);
    if !split.is_empty() {
        md.push_str("\n## Where a step goes\n\nIn RHS-equivalents per step (a part's wall seconds per step over the run's mean time of one RHS; the parts are timed inside the integrator's calls, the rest is the integrator's own bookkeeping):\n\n");
        md.push_str(&split);
    }
    md
}

/// Where the implicit runs' steps go, in RHS-equivalents per step: the RHS evaluations,
/// the preconditioner or factorisation work, the integrator's vector operations, and the
/// rest (CVODE's and IDA's own bookkeeping), from each run's reported timing.
fn step_split(rows: &[Row]) -> String {
    let mut md = String::from("| run | RHS | preconditioner or LU | vector operations | vector operations per step | rest | total |\n|---|---|---|---|---|---|---|\n");
    let mut any = false;
    for r in rows {
        let Some(solver) = r.summary.solver.as_ref() else {
            continue;
        };
        let (Some(t), Some(total)) = (solver.timing(), r.rhs_equivalents()) else {
            continue;
        };
        let (_, steps, _) = r.solver();
        if t.vector_ops == 0 || steps == 0 {
            continue;
        }
        // A part's share: its seconds over the integrator's, times the whole step's cost.
        let rhs = total * t.rhs_s;
        let prec = total * (t.jacobian_s + t.factor_s + t.solve_s + t.jtimes_s);
        let vec = total * t.vector_s;
        let Some(wall) = integrator_wall(solver) else {
            continue;
        };
        let (rhs, prec, vec) = (rhs / wall, prec / wall, vec / wall);
        any = true;
        writeln!(
            md,
            "| {} | {rhs:.2} | {prec:.2} | {vec:.2} | {:.0} | {:.2} | {total:.2} |",
            r.target.id,
            t.vector_ops as f64 / steps as f64,
            total - rhs - prec - vec,
        )
        .unwrap();
    }
    if any {
        md
    } else {
        String::new()
    }
}

/// The wall seconds inside an implicit integrator's calls.
fn integrator_wall(s: &SolverReport) -> Option<f64> {
    match s {
        SolverReport::Cvode {
            integrator_wall_s, ..
        }
        | SolverReport::Ida {
            integrator_wall_s, ..
        } => *integrator_wall_s,
        SolverReport::EulerMaruyama(r) | SolverReport::Trapezoidal(r) => Some(r.integrator_wall_s),
        SolverReport::MetropolisPairs(r) => Some(r.integrator_wall_s),
        SolverReport::Rk4 { .. } => None,
    }
}

/// A load average, or `unknown`.
fn fmt_load(l: Option<f64>) -> String {
    l.map_or("unknown".into(), |l| format!("{l:.1}"))
}

/// `targets.csv`: one row per run, the numbers of the table unrounded.
fn csv_text(rows: &[Row]) -> String {
    let mut s = String::from(
        "id,wall_s,extrapolated,cpu_s,peak_bytes,steps,gmres_per_newton,rhs_equivalents_per_step,mass_drift,energy_drift\n",
    );
    for r in rows {
        let (_, steps, gmres) = r.solver();
        let inv = r.summary.invariants.as_ref();
        writeln!(
            s,
            "{},{},{},{},{},{steps},{},{},{},{}",
            r.target.id,
            r.wall_s(),
            r.target.extrapolate_to.is_some(),
            r.outside.cpu_s,
            r.outside.peak_bytes,
            gmres.map_or(String::new(), |g| g.to_string()),
            r.rhs_equivalents().map_or(String::new(), |e| e.to_string()),
            inv.map_or(String::new(), |i| i.mass_a_drift_relative.to_string()),
            inv.map_or(String::new(), |i| i.energy_drift_relative.to_string()),
        )
        .unwrap();
    }
    s
}

/// Writes `targets.md` and `targets.csv` into `opts.out`, made again if it went missing
/// since the report began.
fn write_report(opts: &TargetOptions, md: &str, rows: &[Row]) -> Result<(), Error> {
    demix::io::atomic::writable_dir(&opts.out)?;
    write_atomic(&opts.out.join("targets.md"), md.as_bytes())?;
    write_atomic(&opts.out.join("targets.csv"), csv_text(rows).as_bytes())
}

/// Runs every target and writes the report; returns its markdown.
pub fn report(opts: &TargetOptions) -> Result<String, Error> {
    demix::io::atomic::writable_dir(&opts.out)?;
    let scratch = std::env::temp_dir().join(format!("demix-targets-{}", std::process::id()));
    let load_start = load_average();
    let mut rows = Vec::new();
    let list = if opts.large {
        large_targets(opts.quick)
    } else {
        targets(opts.quick)?
    };
    let total = list.len();
    for t in list {
        rows.push(measure(&opts.demix, t, &scratch)?);
        // Each row is on disk as soon as it is measured, so a report of hours that fails
        // or is stopped later keeps what it measured.
        if rows.len() < total {
            let mut md = markdown(&rows, opts, [load_start, load_average()]);
            md.push_str(&format!(
                "\n**Partial**: {} of {total} runs measured so far; the report is complete when \
                 this line is gone.\n",
                rows.len()
            ));
            write_report(opts, &md, &rows)?;
        }
    }
    let cross = if opts.large {
        None
    } else {
        Some(crossover(&opts.demix, &scratch)?)
    };
    let mut md = markdown(&rows, opts, [load_start, load_average()]);
    if let Some(cross) = cross {
        md.push('\n');
        md.push_str(&crossover_markdown(&cross));
    }
    write_report(opts, &md, &rows)?;
    // The runs' directories go only once the report is written.
    std::fs::remove_dir_all(&scratch)
        .map_err(|e| Error::io(format!("removing {}", scratch.display()), e))?;
    Ok(md)
}
