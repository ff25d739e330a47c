//! Snapshots: the state and its temperature and chemical potential per particle, as CSV
//! (written in round-trip form, so a snapshot read back is the state bit for bit).

use crate::error::{Error, Refusal, SnapshotProblem};
use crate::io::atomic::write_atomic;
use crate::number::fmt_f64;
use crate::physics::lattice::Lattice;
use crate::physics::model::Model;
use crate::physics::thermo::Fluid;
use std::path::Path;

/// Writes `snapshots/NNNN.csv`: `i,px,py[,pz],x,U,T,mu` (and `mu_hat` with surface tension).
pub fn write_snapshot_csv(path: &Path, model: &Model, y: &[f64]) -> Result<(), Error> {
    let lat = model.lattice();
    let fl = model.fluid();
    let mut s = model.scratch();
    model.thermo_pass(y, &mut s).map_err(Error::SnapshotState)?;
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
pub fn read_snapshot(path: &Path, lattice: &Lattice, fluid: &Fluid) -> Result<Vec<f64>, Error> {
    read(path, lattice, fluid).map_err(|problem| {
        Error::Refused(Refusal::Snapshot {
            path: path.to_path_buf(),
            problem,
        })
    })
}

const AXES: [&str; 3] = ["px", "py", "pz"];

/// Where the columns of a snapshot are.
struct Columns {
    i: usize,
    x: usize,
    u: usize,
    t: usize,
    position: Vec<usize>,
}

impl Columns {
    fn find(headers: &csv::StringRecord, dim: usize) -> Result<Self, SnapshotProblem> {
        let col = |name: &'static str| {
            headers
                .iter()
                .position(|h| h == name)
                .ok_or(SnapshotProblem::NoColumn(name))
        };
        Ok(Columns {
            i: col("i")?,
            x: col("x")?,
            u: col("U")?,
            t: col("T")?,
            position: AXES[..dim]
                .iter()
                .map(|a| col(a))
                .collect::<Result<_, _>>()?,
        })
    }
}

fn read(path: &Path, lattice: &Lattice, fluid: &Fluid) -> Result<Vec<f64>, SnapshotProblem> {
    let particles = lattice.len();
    let csv_problem = |e: csv::Error| SnapshotProblem::Csv(e.to_string());
    let mut rdr = csv::Reader::from_path(path).map_err(csv_problem)?;
    let cols = Columns::find(rdr.headers().map_err(csv_problem)?, lattice.dim)?;
    let records: Vec<csv::StringRecord> = rdr
        .records()
        .collect::<Result<_, _>>()
        .map_err(csv_problem)?;
    if records.len() != particles {
        return Err(SnapshotProblem::Count {
            found: records.len(),
            expected: particles,
        });
    }
    let mut y = vec![f64::NAN; 2 * particles];
    let mut seen = vec![false; particles];
    for (row, rec) in records.iter().enumerate() {
        let line = row + 2;
        let number = |c: usize, column: &'static str| {
            rec.get(c)
                .and_then(|v| v.parse::<f64>().ok())
                .ok_or(SnapshotProblem::Bad { line, column })
        };
        let i: usize = rec
            .get(cols.i)
            .and_then(|v| v.parse().ok())
            .ok_or(SnapshotProblem::Bad { line, column: "i" })?;
        let x = number(cols.x, "x")?;
        let u = number(cols.u, "U")?;
        if i >= particles || seen[i] {
            return Err(SnapshotProblem::Index {
                line,
                index: i,
                particles,
            });
        }
        let pos = lattice.position(i);
        for (d, &c) in cols.position.iter().enumerate() {
            let p = number(c, AXES[d])?;
            if (p - pos[d]).abs() > 1e-9 * lattice.side {
                return Err(SnapshotProblem::Position {
                    particle: i,
                    axis: AXES[d],
                    found: p,
                    expected: pos[d],
                });
            }
        }
        let x_ok = x > 0.0 && x < 1.0;
        if !(x_ok && u.is_finite()) {
            let (column, value) = if x_ok { ("U", u) } else { ("x", x) };
            return Err(SnapshotProblem::State {
                particle: i,
                column,
                value,
            });
        }
        let t = number(cols.t, "T")?;
        let t_here = fluid.temperature(x, u);
        if !((t_here - t).abs() <= 1e-9 * t.abs().max(1e-300)) {
            return Err(SnapshotProblem::Temperature {
                particle: i,
                found: t,
                expected: t_here,
            });
        }
        seen[i] = true;
        y[2 * i] = x;
        y[2 * i + 1] = u;
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(SnapshotProblem::Missing {
            particle: missing,
            particles,
        });
    }
    Ok(y)
}
