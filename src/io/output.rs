//! Output files: atomic writes, the trace, snapshots and pictures.
//!
//! Every number is written in its shortest round-trip form, so it reads back bit-identical.
//! Every file is written to a temporary name beside its target, synced, and renamed.

use crate::error::Error;
use crate::number::fmt_f64;
use crate::physics::model::{Model, Observables};
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically: temporary file, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let tmp = path.with_extension(match path.extension() {
        Some(e) => format!("{}.tmp", e.to_string_lossy()),
        None => "tmp".into(),
    });
    let what = || format!("writing {}", path.display());
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(what(), e))?;
    f.write_all(bytes).map_err(|e| Error::io(what(), e))?;
    f.sync_all().map_err(|e| Error::io(what(), e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| Error::io(what(), e))
}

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

/// The trace, kept in memory and rewritten atomically at every output so that the file on
/// disk is always a whole CSV of the outputs so far.
#[derive(Debug)]
pub struct Trace {
    text: String,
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
            text: trace_header(baths) + "\n",
        }
    }

    /// Appends the row of time `t`; `heats` are the baths' heat so far.
    pub fn push(&mut self, t: f64, o: &Observables, c: &Counters, heats: &[f64]) {
        let f = fmt_f64;
        let row = [
            f(t),
            f(o.entropy),
            f(o.energy),
            f(o.mass_a),
            f(o.t_mean),
            f(o.t_min),
            f(o.t_max),
            f(o.x_min),
            f(o.x_max),
            f(o.mu_min),
            f(o.mu_max),
            f(o.entropy_production),
            c.steps.to_string(),
            c.rhs_evals.to_string(),
            f(c.cpu_s),
            f(o.surface_energy),
            f(o.mu_total_min),
            f(o.mu_total_max),
            f(c.wall_s),
            c.jac_evals.to_string(),
            c.lin_setups.to_string(),
            c.newton_iters.to_string(),
            c.newton_conv_fails.to_string(),
            c.err_test_fails.to_string(),
            c.lin_iters.to_string(),
            f(c.last_step),
            c.last_order.to_string(),
        ];
        self.text.push_str(&row.join(","));
        for q in heats {
            self.text.push(',');
            self.text.push_str(&f(*q));
        }
        self.text.push('\n');
    }

    /// Data rows so far.
    pub fn rows(&self) -> usize {
        self.text.lines().count() - 1
    }

    /// The header and the first `rows` data rows of the trace at `path` (rows written after
    /// the checkpoint are dropped, so a resumed trace has no duplicate).
    pub fn read(path: &Path, rows: usize, baths: &[String]) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::Refused(format!("cannot resume: {} ({e})", path.display())))?;
        let mut lines = text.lines();
        let header = lines.next().unwrap_or_default();
        if header != trace_header(baths) {
            return Err(Error::Refused(format!(
                "cannot resume: {} does not start with demix's header",
                path.display()
            )));
        }
        let kept: Vec<&str> = lines.take(rows).collect();
        if kept.len() != rows {
            return Err(Error::Refused(format!(
                "cannot resume: {} holds {} rows, the checkpoint expects {rows}",
                path.display(),
                kept.len()
            )));
        }
        let mut t = Trace::new(baths);
        for l in kept {
            t.text.push_str(l);
            t.text.push('\n');
        }
        Ok(t)
    }

    /// Writes the whole trace to `path`.
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        write_atomic(path, self.text.as_bytes())
    }
}

/// Writes `snapshots/NNNN.csv`: `i,px,py[,pz],x,U,T,mu` (and `mu_hat` with surface tension).
pub fn write_snapshot_csv(path: &Path, model: &Model, y: &[f64]) -> Result<(), Error> {
    let lat = model.lattice();
    let fl = model.fluid();
    let mut s = model.scratch();
    model
        .thermo_pass(y, &mut s)
        .map_err(|e| Error::Run(format!("snapshot of an unphysical state: {e}")))?;
    let st = model.terms().surface_tension;
    let mut text = String::from(if lat.dim == 3 {
        "i,px,py,pz,x,U,T,mu"
    } else {
        "i,px,py,x,U,T,mu"
    });
    text.push_str(if st { ",mu_hat\n" } else { "\n" });
    for (i, p) in s.points.iter().enumerate() {
        let pos = lat.position(i);
        let x = y[2 * i];
        text.push_str(&i.to_string());
        for c in pos.iter().take(lat.dim) {
            text.push(',');
            text.push_str(&fmt_f64(*c));
        }
        for v in [x, y[2 * i + 1], p.t, fl.mu(x, p.t)] {
            text.push(',');
            text.push_str(&fmt_f64(v));
        }
        if st {
            text.push(',');
            text.push_str(&fmt_f64(p.mu_hat));
        }
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())
}

/// Reads a snapshot CSV back into an interleaved state `[x_0, U_0, ...]`, checking that it
/// was written on the same lattice (particle count and positions).
///
/// The snapshot's `T` column must agree with `T(x, U)` of `fluid`, so a snapshot written
/// with other fluid parameters (density, box, alpha, delta) is refused, not reinterpreted.
pub fn read_snapshot(
    path: &Path,
    lattice: &crate::physics::lattice::Lattice,
    fluid: &crate::physics::thermo::Fluid,
) -> Result<Vec<f64>, Error> {
    let particles = lattice.len();
    let what = format!("reading snapshot {}", path.display());
    let mut rdr =
        csv::Reader::from_path(path).map_err(|e| Error::Refused(format!("{what}: {e}")))?;
    let headers = rdr
        .headers()
        .map_err(|e| Error::Refused(format!("{what}: {e}")))?
        .clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::Refused(format!("{what}: no column `{name}`")))
    };
    let (ci, cx, cu, ct) = (col("i")?, col("x")?, col("U")?, col("T")?);
    let axes = ["px", "py", "pz"];
    let cp: Vec<usize> = axes[..lattice.dim]
        .iter()
        .map(|a| col(a))
        .collect::<Result<_, _>>()?;
    let mut y = vec![f64::NAN; 2 * particles];
    let mut seen = vec![false; particles];
    let records: Vec<csv::StringRecord> = rdr
        .records()
        .collect::<Result<_, _>>()
        .map_err(|e| Error::Refused(format!("{what}: {e}")))?;
    if records.len() != particles {
        return Err(Error::Refused(format!(
            "{what}: it holds {} particles, but the scene has {particles} particles (particle {} \
             is {})",
            records.len(),
            records.len().min(particles),
            if records.len() < particles {
                "missing"
            } else {
                "out of range"
            }
        )));
    }
    for (line, rec) in records.iter().enumerate() {
        let bad = |c: &str| Error::Refused(format!("{what}: row {}: bad `{c}`", line + 2));
        let i: usize = rec
            .get(ci)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| bad("i"))?;
        let x: f64 = rec
            .get(cx)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| bad("x"))?;
        let u: f64 = rec
            .get(cu)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| bad("U"))?;
        if i >= particles || seen[i] {
            return Err(Error::Refused(format!(
                "{what}: row {}: particle index {i} is out of range or repeated (the scene has {particles} particles)",
                line + 2
            )));
        }
        let pos = lattice.position(i);
        for (d, &c) in cp.iter().enumerate() {
            let p: f64 = rec
                .get(c)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| bad(axes[d]))?;
            if (p - pos[d]).abs() > 1e-9 * lattice.side {
                return Err(Error::Refused(format!(
                    "{what}: particle {i} is at {} = {p}, but this scene puts it at {}; the \
                     snapshot was written on another lattice (box or particles_per_side)",
                    axes[d],
                    fmt_f64(pos[d])
                )));
            }
        }
        let t: f64 = rec
            .get(ct)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| bad("T"))?;
        let t_here = fluid.temperature(x, u);
        if !((t_here - t).abs() <= 1e-9 * t.abs().max(1e-300)) {
            return Err(Error::Refused(format!(
                "{what}: particle {i} has T = {t} in the snapshot but T(x, U) = {} with this \
                 scene's fluid; the snapshot was written with other fluid parameters",
                fmt_f64(t_here)
            )));
        }
        seen[i] = true;
        y[2 * i] = x;
        y[2 * i + 1] = u;
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(Error::Refused(format!(
            "{what}: particle {missing} is missing (the scene has {particles} particles)"
        )));
    }
    Ok(y)
}

/// Writes a grey-scale PNG of a field on the lattice (the mid-plane slice in 3D), mapping
/// `lo` to black and `hi` to white, `y` pointing up, enlarged to at least 256 pixels.
pub fn write_field_png(
    path: &Path,
    model: &Model,
    field: &[f64],
    lo: f64,
    hi: f64,
) -> Result<(), Error> {
    let lat = model.lattice();
    let n = lat.n;
    let zoom = 256_usize.div_ceil(n).max(1);
    let side = n * zoom;
    let z = if lat.dim == 3 { n / 2 } else { 0 };
    let mut pixels = vec![0u8; side * side];
    let span = if hi > lo { hi - lo } else { 1.0 };
    for row in 0..side {
        let iy = n - 1 - row / zoom;
        for colp in 0..side {
            let ix = colp / zoom;
            let i = lat.index([ix as i64, iy as i64, z as i64]);
            let v = ((field[i] - lo) / span).clamp(0.0, 1.0);
            pixels[row * side + colp] = (v * 255.0).round() as u8;
        }
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, side as u32, side as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc
            .write_header()
            .map_err(|e| Error::Run(format!("encoding {}: {e}", path.display())))?;
        w.write_image_data(&pixels)
            .map_err(|e| Error::Run(format!("encoding {}: {e}", path.display())))?;
    }
    write_atomic(path, &bytes)
}
