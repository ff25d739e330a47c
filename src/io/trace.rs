//! The trace: one CSV row of observables and solver counters per output time.
//!
//! Every number is written in its shortest round-trip form, so it reads back bit-identical.
//! A coarsening observable that does not exist (no moments of a uniform field, no phases
//! at or above `T_c`) is an empty cell.

use crate::error::{Error, Refusal, ResumeProblem};
use crate::io::append::AppendCsv;
use crate::number::fmt_f64;
use crate::physics::domains::Coarsening;
use crate::physics::observe::Observables;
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
    "k1",
    "k2",
    "L1",
    "L2",
    "interface_density",
    "domains",
];

/// Columns of a sampler's `trace.csv` (`demix sample`), in order: the observables of
/// [`TRACE_COLUMNS`] at a sweep, without an integrator's counters or the deterministic
/// entropy production, which mean nothing for a Markov chain.
pub const SAMPLER_COLUMNS: &[&str] = &[
    "sweep",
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
    "surface_energy",
    "mu_total_min",
    "mu_total_max",
    "cpu_s",
    "wall_s",
    "k1",
    "k2",
    "L1",
    "L2",
    "interface_density",
    "domains",
];

/// The trace, an [`AppendCsv`]: written whole the first time, then appended to.
#[derive(Debug)]
pub struct Trace {
    file: AppendCsv,
    /// Whether the rows carry [`MOVE_COLUMNS`].
    moves: bool,
    /// A sampler's trace ([`SAMPLER_COLUMNS`]).
    sampler: bool,
    /// Data rows so far, in the file and pending.
    rows: usize,
}

impl Default for Trace {
    fn default() -> Self {
        Trace::new(&[], false)
    }
}

/// The columns a run of the Metropolis-adjusted pair scheme adds after
/// [`TRACE_COLUMNS`]: its pair moves so far, proposed, accepted, and refused at the edge of
/// the physical domain for mass (an `x` outside `(0, 1)`) and for heat (a `T <= 0`).
pub const MOVE_COLUMNS: &[&str] = &[
    "moves_proposed",
    "moves_accepted",
    "refused_mass_edge",
    "refused_heat_edge",
];

/// The trace header: [`TRACE_COLUMNS`], [`MOVE_COLUMNS`] for a run of pair moves, then
/// `heat_<name>` for each bath.
pub fn trace_header(baths: &[String], moves: bool) -> String {
    let mut h = TRACE_COLUMNS.join(",");
    if moves {
        h.push(',');
        h.push_str(&MOVE_COLUMNS.join(","));
    }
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
    /// The pair moves so far ([`MOVE_COLUMNS`]; zeros for the other methods).
    #[serde(default)]
    pub moves: [u64; 4],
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
            moves: std::array::from_fn(|k| base.moves[k] + self.moves[k]),
            last_step: self.last_step,
            last_order: self.last_order,
        }
    }
}

impl Trace {
    /// An empty trace with a heat column for each bath, and the pair moves' columns when
    /// `moves`.
    pub fn new(baths: &[String], moves: bool) -> Self {
        Trace {
            file: AppendCsv::new(&trace_header(baths, moves)),
            moves,
            sampler: false,
            rows: 0,
        }
    }

    /// An empty sampler's trace ([`SAMPLER_COLUMNS`]; rows by [`Trace::push_sweep`]).
    pub fn sampler() -> Self {
        Trace {
            file: AppendCsv::new(&SAMPLER_COLUMNS.join(",")),
            moves: false,
            sampler: true,
            rows: 0,
        }
    }

    /// Appends a sampler's row after sweep `sweep` (`c`: its CPU and wall seconds).
    pub fn push_sweep(&mut self, sweep: u64, o: &Observables, co: &Coarsening, c: &Counters) {
        debug_assert!(self.sampler, "a sampler's row in a run's trace");
        let mut row = Row(self.file.pending_mut());
        row.counts(&[sweep]);
        row.reals(&[o.entropy, o.energy, o.mass_a, o.t_mean, o.t_min, o.t_max]);
        row.reals(&[o.x_min, o.x_max, o.mu_min, o.mu_max]);
        row.reals(&[o.surface_energy, o.mu_total_min, o.mu_total_max]);
        row.reals(&[c.cpu_s, c.wall_s]);
        row.coarsening(co);
        self.end_row();
    }

    /// Ends the pending row.
    fn end_row(&mut self) {
        let pending = self.file.pending_mut();
        pending.pop(); // the last separator
        pending.push('\n');
        self.rows += 1;
    }

    /// Appends the row of time `t`; `co` its coarsening observables (empty cells where
    /// they are `None`), `heats` the baths' heat so far.
    pub fn push(&mut self, t: f64, o: &Observables, co: &Coarsening, c: &Counters, heats: &[f64]) {
        let mut row = Row(self.file.pending_mut());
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
        row.coarsening(co);
        if self.moves {
            row.counts(&c.moves);
        }
        row.reals(heats);
        self.end_row();
    }

    /// The text not yet in the file: for a trace never written, the whole file (its
    /// header and rows).
    pub fn text(&self) -> &str {
        self.file.pending()
    }

    /// Data rows so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The header and the first `rows` data rows of the trace at `path` (rows written after
    /// the checkpoint are dropped, so a resumed trace has no duplicate).
    pub fn read(path: &Path, rows: usize, baths: &[String], moves: bool) -> Result<Self, Error> {
        Self::resumed(path, rows, &trace_header(baths, moves), moves, false)
    }

    /// [`Trace::read`] of a sampler's trace ([`SAMPLER_COLUMNS`]).
    pub fn read_sampler(path: &Path, rows: usize) -> Result<Self, Error> {
        Self::resumed(path, rows, &SAMPLER_COLUMNS.join(","), false, true)
    }

    /// The first `rows` data rows under `header` of the trace at `path`, refused when it
    /// holds fewer.
    fn resumed(
        path: &Path,
        rows: usize,
        header: &str,
        moves: bool,
        sampler: bool,
    ) -> Result<Self, Error> {
        let lines = AppendCsv::read_lines(path, header)?;
        if lines.len() < rows {
            return Err(Error::Refused(Refusal::Resume(ResumeProblem::TraceRows {
                path: path.to_path_buf(),
                found: lines.len(),
                expected: rows,
            })));
        }
        Ok(Trace {
            file: AppendCsv::resumed(header, &lines[..rows]),
            moves,
            sampler,
            rows,
        })
    }

    /// Brings the file at `path` up to date (see [`AppendCsv::write`]).
    pub fn write(&mut self, path: &Path) -> Result<(), Error> {
        self.file.write(path)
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

    fn empty(&mut self, cells: usize) {
        for _ in 0..cells {
            self.0.push(',');
        }
    }

    /// The coarsening observables: `k1, k2, L1, L2` (empty for a uniform field),
    /// `interface_density`, `domains` (empty at or above `T_c`).
    fn coarsening(&mut self, co: &Coarsening) {
        match co.moments() {
            Some(m) => self.reals(&[m.k1, m.k2, m.l1(), m.l2()]),
            None => self.empty(4),
        }
        match co.interface_density {
            Some(v) => self.reals(&[v]),
            None => self.empty(1),
        }
        match co.domains {
            Some(n) => self.counts(&[n as u64]),
            None => self.empty(1),
        }
    }

    fn counts(&mut self, v: &[u64]) {
        for n in v {
            self.0.push_str(&n.to_string());
            self.0.push(',');
        }
    }
}
