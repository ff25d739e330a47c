//! CSV snapshots: `i,px,py[,pz],x,U,T,mu[,mu_hat]`, one row per particle, every number in
//! shortest round-trip form (so a snapshot read back is the state bit for bit).

use super::{physical, temperature_agrees, Fields};
use crate::error::{Error, SnapshotProblem};
use crate::io::atomic::write_atomic_with;
use crate::number::fmt_f64;
use crate::physics::lattice::Lattice;
use crate::physics::thermo::Fluid;
use std::path::Path;

/// Writes `fields` as `i,px,py[,pz],x,U,T,mu` (and `mu_hat` with surface tension), a row
/// at a time.
pub fn write(path: &Path, fields: &Fields) -> Result<(), Error> {
    let lat = &fields.lattice;
    let mut head = String::from(if lat.dim == 3 {
        "i,px,py,pz"
    } else {
        "i,px,py"
    });
    for c in fields.channels() {
        head.push(',');
        head.push_str(c);
    }
    head.push('\n');
    write_atomic_with(path, |w| {
        w.write_all(head.as_bytes())?;
        let mut row = String::new();
        for i in 0..lat.len() {
            row.clear();
            row.push_str(&i.to_string());
            let pos = lat.position(i);
            for v in pos.iter().take(lat.dim).chain(fields.particle(i)) {
                row.push(',');
                row.push_str(&fmt_f64(*v));
            }
            row.push('\n');
            w.write_all(row.as_bytes())?;
        }
        Ok(())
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

/// Reads a CSV snapshot back into an interleaved state `[x_0, U_0, ...]`, checking its
/// particle count, positions and state against `lattice` and `fluid` (see
/// [`super::read_snapshot`]).
pub fn read(path: &Path, lattice: &Lattice, fluid: &Fluid) -> Result<Vec<f64>, SnapshotProblem> {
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
        physical(i, x, u)?;
        let t = number(cols.t, "T")?;
        temperature_agrees(i, x, u, t, fluid)?;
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

/// The `x` column of the CSV snapshot `path`, each a finite number.
pub fn read_x(path: &Path) -> Result<Vec<f64>, SnapshotProblem> {
    let csv_problem = |e: csv::Error| SnapshotProblem::Csv(e.to_string());
    let mut rdr = csv::Reader::from_path(path).map_err(csv_problem)?;
    let cx = rdr
        .headers()
        .map_err(csv_problem)?
        .iter()
        .position(|h| h == "x")
        .ok_or(SnapshotProblem::NoColumn("x"))?;
    rdr.records()
        .enumerate()
        .map(|(row, rec)| {
            let rec = rec.map_err(csv_problem)?;
            rec.get(cx)
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|x| x.is_finite())
                .ok_or(SnapshotProblem::Bad {
                    line: row + 2,
                    column: "x",
                })
        })
        .collect()
}
