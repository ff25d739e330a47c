//! `demix-maint versus-report`: this build against a reference binary on the 1024x1024
//! coarsening run (issue 27's targets), the two run alternately on one machine, so that
//! what is compared is a ratio measured in one session: machines here differ by 3-4x and
//! are shared.
//!
//! Each pair runs the reference, then this build, on `coarsening_256` scaled to `side`^2
//! particles at its spacing, CVODE to `t_end`, and reads their `summary.json`: steps,
//! right-hand sides, the integrator's wall time, the time in the right-hand side and in
//! vector operations, and this build's vector passes per step. Their traces (less the
//! timing columns) are compared entry by entry: identical traces mean the same run.

use crate::child::run_measured;
use demix::error::{Error, ReportProblem};
use demix::io::atomic::write_atomic;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// What `versus-report` runs.
pub struct VersusOptions {
    /// This build's demix.
    pub demix: PathBuf,
    /// The reference demix.
    pub reference: PathBuf,
    /// Particles per side.
    pub side: usize,
    /// The horizon.
    pub t_end: f64,
    /// Pairs of runs (reference, then this build).
    pub pairs: usize,
    /// Output directory.
    pub out: PathBuf,
}

/// What one run's summary and trace say.
struct Run {
    steps: f64,
    rhs_evals: f64,
    rhs_s: f64,
    vector_s: f64,
    integrator_s: f64,
    passes_per_step: Option<f64>,
    /// The trace less its timing columns.
    trace: Vec<Vec<String>>,
}

/// The number at `path` in `v`, or an error naming it in `what`'s summary.
fn number(v: &Value, path: &[&str], what: &str) -> Result<f64, Error> {
    path.iter()
        .try_fold(v, |v, k| v.get(k))
        .and_then(Value::as_f64)
        .ok_or_else(|| {
            Error::Report(ReportProblem::Missing {
                what: format!("{} in the summary of {what}", path.join(".")),
            })
        })
}

/// The trace of the run in `dir` without its `cpu_s` and `wall_s` columns.
fn trace_of(dir: &Path) -> Result<Vec<Vec<String>>, Error> {
    let path = dir.join("trace.csv");
    let text =
        std::fs::read_to_string(&path).map_err(|e| Error::io(path.display().to_string(), e))?;
    let mut rows = text
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect::<Vec<_>>());
    let head = rows.next().unwrap_or_default();
    let keep: Vec<usize> = (0..head.len())
        .filter(|&i| head[i] != "cpu_s" && head[i] != "wall_s")
        .collect();
    let pick = |r: Vec<String>| keep.iter().filter_map(|&i| r.get(i).cloned()).collect();
    Ok(std::iter::once(head.clone())
        .chain(rows)
        .map(pick)
        .collect())
}

/// Runs `bin` on the scaled scene into `dir` and reads what it measured.
fn run(bin: &Path, o: &VersusOptions, dir: &Path, what: &str) -> Result<Run, Error> {
    let l = o.side as f64 * 5.625;
    let mut cmd = Command::new(bin);
    cmd.args(["run", "coarsening_256", "--quiet", "--out"])
        .arg(dir)
        .args(["--set", &format!("lattice.particles_per_side={}", o.side)])
        .args(["--set", &format!("lattice.box={l}")])
        .args(["--set", &format!("run.t_end={}", o.t_end)])
        .args(["--set", "run.snapshots=0"]);
    run_measured(cmd, what)?;
    let path = dir.join("summary.json");
    let text =
        std::fs::read_to_string(&path).map_err(|e| Error::io(path.display().to_string(), e))?;
    let s: Value = serde_json::from_str(&text).map_err(|e| {
        Error::Report(ReportProblem::Missing {
            what: format!("a JSON summary in {} ({e})", path.display()),
        })
    })?;
    let solver = &s["solver"];
    let steps = number(solver, &["statistics", "steps"], what)?;
    Ok(Run {
        steps,
        rhs_evals: number(solver, &["statistics", "rhs_evals"], what)?,
        rhs_s: number(solver, &["timing", "rhs_s"], what)?,
        vector_s: number(solver, &["timing", "vector_s"], what)?,
        integrator_s: number(solver, &["integrator_wall_s"], what)?,
        passes_per_step: solver["vector_passes_per_step"].as_f64(),
        trace: trace_of(dir)?,
    })
}

/// The median of `v` (not empty).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Runs the pairs and writes `versus.md` and `versus.csv`; the report's text.
pub fn report(o: &VersusOptions) -> Result<String, Error> {
    if o.pairs == 0 || o.side < 8 || !(o.t_end > 0.0) {
        return Err(Error::Report(ReportProblem::Missing {
            what: format!(
                "a comparison to make: `--pairs` = {}, `--side` = {}, `--t-end` = {} \
                 (allowed: at least 1 pair, a side of at least 8, a positive horizon)",
                o.pairs, o.side, o.t_end
            ),
        }));
    }
    std::fs::create_dir_all(&o.out).map_err(|e| Error::io(o.out.display().to_string(), e))?;
    let scratch = o.out.join("runs");
    let t0 = Instant::now();
    let mut csv = String::from(
        "pair,binary,steps,rhs_evals,rhs_s,vector_s,integrator_s,wall_per_step_s,vector_passes_per_step\n",
    );
    let (mut rhs, mut step, mut vec_r, mut same) = (Vec::new(), Vec::new(), Vec::new(), true);
    let mut passes = Vec::new();
    for p in 1..=o.pairs {
        let mut pair = Vec::new();
        for (name, bin) in [("reference", &o.reference), ("this", &o.demix)] {
            let dir = scratch.join(format!("{name}-{p}"));
            if dir.exists() {
                std::fs::remove_dir_all(&dir)
                    .map_err(|e| Error::io(dir.display().to_string(), e))?;
            }
            let r = run(
                bin,
                o,
                &dir,
                &format!("pair {p}, {name} ({})", bin.display()),
            )?;
            let _ = writeln!(
                csv,
                "{p},{name},{},{},{},{},{},{},{}",
                r.steps,
                r.rhs_evals,
                r.rhs_s,
                r.vector_s,
                r.integrator_s,
                r.integrator_s / r.steps,
                r.passes_per_step.map_or(String::new(), |v| v.to_string())
            );
            pair.push(r);
        }
        let (a, b) = (&pair[0], &pair[1]);
        same &= a.trace == b.trace && a.steps == b.steps && a.rhs_evals == b.rhs_evals;
        rhs.push((b.rhs_s / b.rhs_evals) / (a.rhs_s / a.rhs_evals));
        step.push((b.integrator_s / b.steps) / (a.integrator_s / a.steps));
        vec_r.push((b.vector_s / b.steps) / (a.vector_s / a.steps));
        passes.extend(b.passes_per_step);
    }
    let _ = std::fs::remove_dir_all(&scratch);
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut md = format!(
        "# This build against a reference binary: {side}x{side} coarsening, CVODE to t = {t:e}\n\n\
         Command: `make versus-report REF=<reference demix>` (`demix-maint versus-report \
         --reference <bin> --side {side} --t-end {t:e} --pairs {pairs}`), {cost:.0} s of wall time \
         on {machine}, with load average {load} at the end. The reference was `{reference}`; \
         each pair ran it, then this build, on `coarsening_256` at {side}^2 particles (its \
         spacing, L = {l}), so each ratio below is measured in one pair on one machine.\n\n",
        side = o.side,
        t = o.t_end,
        pairs = o.pairs,
        cost = t0.elapsed().as_secs_f64(),
        machine = crate::fluctuations::machine(),
        load = std::fs::read_to_string("/proc/loadavg")
            .ok()
            .and_then(|s| s.split_whitespace().next().map(str::to_string))
            .unwrap_or_else(|| "unknown".into()),
        reference = o.reference.display(),
        l = o.side as f64 * 5.625,
    );
    let _ = writeln!(md, "| ratio, this build / reference | per pair | median |");
    let _ = writeln!(md, "|---|---|---|");
    for (what, v) in [
        ("one right-hand side", &rhs),
        ("wall time per CVODE step", &step),
        ("vector-operation time per step", &vec_r),
    ] {
        let _ = writeln!(md, "| {what} | {} | {:.2} |", list(v), median(v.clone()));
    }
    let _ = writeln!(
        md,
        "\nVector passes per step, this build: {}.\n\nThe traces (less their timing columns), \
         steps and right-hand sides of the two binaries are {}.\n\nEvery run: `versus.csv`.",
        if passes.is_empty() {
            "not counted".to_string()
        } else {
            list(&passes)
        },
        if same {
            "identical in every pair"
        } else {
            "NOT identical"
        }
    );
    write_atomic(&o.out.join("versus.csv"), csv.as_bytes())?;
    write_atomic(&o.out.join("versus.md"), md.as_bytes())?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_and_the_trace_without_its_timing() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        let dir = std::env::temp_dir().join(format!("demix-versus-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("trace.csv"), "t,cpu_s,E,wall_s\n1,0.5,2,9\n").unwrap();
        let t = trace_of(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(t, vec![vec!["t", "E"], vec!["1", "2"]]);
    }

    #[test]
    fn nothing_to_compare_is_refused_by_name() {
        let o = VersusOptions {
            demix: "demix".into(),
            reference: "demix".into(),
            side: 1024,
            t_end: 1e5,
            pairs: 0,
            out: std::env::temp_dir().join("demix-versus-none"),
        };
        let e = report(&o).expect_err("refused").to_string();
        assert!(e.contains("`--pairs` = 0"), "{e}");
        assert!(!o.out.exists());
    }
}
