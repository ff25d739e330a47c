//! The trace: one CSV row of observables and solver counters per output time.
//!
//! Every number is written in its shortest round-trip form, so it reads back bit-identical.

use crate::error::{Error, Refusal, ResumeProblem};
use crate::io::atomic::write_atomic;
use crate::number::fmt_f64;
use crate::physics::observe::Observables;
use std::io::Write;
use std::path::Path;

/// Columns of `trace.csv`, in order.
pub const TRACE_COLUMNS: &[&str] = &[
    "t",
    "entropy",
    "energy",
    "mass_a",
    "T_mean",
    "T_min",
    "T_max",
    "x_min",
    "x_max",
    "mu_min",
    "mu_max",
    "entropy_production",
    "steps",
    "rhs_evals",
    "cpu_s",
    "surface_energy",
    "mu_total_min",
    "mu_total_max",
    "wall_s",
    "jac_evals",
    "lin_setups",
    "newton_iters",
    "newton_conv_fails",
    "err_test_fails",
    "lin_iters",
    "last_step",
    "last_order",
];

/// The trace. Its first write puts the whole CSV (header and any rows kept from a resumed
/// run) in place atomically; every later write appends the new rows and syncs them, so an
/// output costs the same however many came before. A row cut short by a crash lies after
/// the rows the last checkpoint counts, and a resume drops it.
#[derive(Debug)]
pub struct Trace {
    /// Text not yet in the file: the whole trace before the first write, then new rows.
    pending: String,
    /// Data rows so far, in the file and pending.
    rows: usize,
    /// Whether the file holds the trace up to `pending`.
    started: bool,
}

impl Default for Trace {
    fn default() -> Self {
        Trace::new(&[])
    }
}

/// The trace header: [`TRACE_COLUMNS`], then `heat_<name>` for each bath.
pub fn trace_header(baths: &[String]) -> String {
    let mut h = TRACE_COLUMNS.join(",");
    for b in baths {
        h.push_str(",heat_");
        h.push_str(b);
    }
    h
}

/// Work and time counters of one trace row (the CVODE ones are 0 for RK4, whose
/// `last_step` is its fixed step and `last_order` 4).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Counters {
    /// Steps so far.
    pub steps: u64,
    /// RHS evaluations so far.
    pub rhs_evals: u64,
    /// Jacobian evaluations so far.
    pub jac_evals: u64,
    /// Linear-solver setups so far.
    pub lin_setups: u64,
    /// Newton iterations so far.
    pub newton_iters: u64,
    /// Newton convergence failures so far.
    pub newton_conv_fails: u64,
    /// Error-test failures so far.
    pub err_test_fails: u64,
    /// Krylov iterations so far.
    pub lin_iters: u64,
    /// Last step size.
    pub last_step: f64,
    /// Last method order.
    pub last_order: u64,
    /// Process CPU seconds since the run started.
    pub cpu_s: f64,
    /// Wall seconds since the run started.
    pub wall_s: f64,
}

impl Counters {
    /// These counters continued after `base` (a resumed run's earlier segments): the
    /// cumulative counts and times add up, the last step and order are these.
    pub fn after(&self, base: &Counters) -> Counters {
        Counters {
            steps: base.steps + self.steps,
            rhs_evals: base.rhs_evals + self.rhs_evals,
            jac_evals: base.jac_evals + self.jac_evals,
            lin_setups: base.lin_setups + self.lin_setups,
            newton_iters: base.newton_iters + self.newton_iters,
            newton_conv_fails: base.newton_conv_fails + self.newton_conv_fails,
            err_test_fails: base.err_test_fails + self.err_test_fails,
            lin_iters: base.lin_iters + self.lin_iters,
            cpu_s: base.cpu_s + self.cpu_s,
            wall_s: base.wall_s + self.wall_s,
            last_step: self.last_step,
            last_order: self.last_order,
        }
    }
}

impl Trace {
    /// An empty trace with a heat column for each bath.
    pub fn new(baths: &[String]) -> Self {
        Trace {
            pending: trace_header(baths) + "\n",
            rows: 0,
            started: false,
        }
    }

    /// Appends the row of time `t`; `heats` are the baths' heat so far.
    pub fn push(&mut self, t: f64, o: &Observables, c: &Counters, heats: &[f64]) {
        let mut row = Row(&mut self.pending);
        // In the order of TRACE_COLUMNS.
        row.reals(&[t, o.entropy, o.energy, o.mass_a, o.t_mean, o.t_min, o.t_max]);
        row.reals(&[o.x_min, o.x_max, o.mu_min, o.mu_max, o.entropy_production]);
        row.counts(&[c.steps, c.rhs_evals]);
        row.reals(&[
            c.cpu_s,
            o.surface_energy,
            o.mu_total_min,
            o.mu_total_max,
            c.wall_s,
        ]);
        row.counts(&[
            c.jac_evals,
            c.lin_setups,
            c.newton_iters,
            c.newton_conv_fails,
        ]);
        row.counts(&[c.err_test_fails, c.lin_iters]);
        row.reals(&[c.last_step]);
        row.counts(&[c.last_order]);
        row.reals(heats);
        self.pending.pop(); // the last separator
        self.pending.push('\n');
        self.rows += 1;
    }

    /// Data rows so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The header and the first `rows` data rows of the trace at `path` (rows written after
    /// the checkpoint are dropped, so a resumed trace has no duplicate).
    pub fn read(path: &Path, rows: usize, baths: &[String]) -> Result<Self, Error> {
        let refuse = |problem| Error::Refused(Refusal::Resume(problem));
        let text = std::fs::read_to_string(path).map_err(|error| {
            refuse(ResumeProblem::TraceUnreadable {
                path: path.to_path_buf(),
                error,
            })
        })?;
        let mut lines = text.lines();
        let header = lines.next().unwrap_or_default();
        if header != trace_header(baths) {
            return Err(refuse(ResumeProblem::TraceHeader(path.to_path_buf())));
        }
        let kept: Vec<&str> = lines.take(rows).collect();
        if kept.len() != rows {
            return Err(refuse(ResumeProblem::TraceRows {
                path: path.to_path_buf(),
                found: kept.len(),
                expected: rows,
            }));
        }
        let mut t = Trace::new(baths);
        for l in kept {
            t.pending.push_str(l);
            t.pending.push('\n');
        }
        t.rows = rows;
        Ok(t)
    }

    /// Brings the file at `path` up to date: the whole trace atomically the first time, then
    /// the rows pushed since, appended and synced.
    pub fn write(&mut self, path: &Path) -> Result<(), Error> {
        if self.started {
            let what = || format!("appending to {}", path.display());
            let mut f = std::fs::OpenOptions::new()
                .append(true)
                .open(path)
                .map_err(|e| Error::io(what(), e))?;
            f.write_all(self.pending.as_bytes())
                .map_err(|e| Error::io(what(), e))?;
            f.sync_data().map_err(|e| Error::io(what(), e))?;
        } else {
            write_atomic(path, self.pending.as_bytes())?;
            self.started = true;
        }
        self.pending.clear();
        Ok(())
    }
}

/// A trace row being written: each value followed by a comma.
struct Row<'a>(&'a mut String);

impl Row<'_> {
    fn reals(&mut self, v: &[f64]) {
        for x in v {
            self.0.push_str(&fmt_f64(*x));
            self.0.push(',');
        }
    }

    fn counts(&mut self, v: &[u64]) {
        for n in v {
            self.0.push_str(&n.to_string());
            self.0.push(',');
        }
    }
}
