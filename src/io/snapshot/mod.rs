//! Snapshots: the state of every particle with its temperature and chemical potential, in
//! one of three formats. Each is exact: a snapshot read back is the state bit for bit.
//!
//! Every format holds the same fields per particle, the channels [`CHANNELS`]: `x`, `U`,
//! `T`, `mu` and, with surface tension, `mu_hat`. Particle `i = i_x + n i_y (+ n^2 i_z)`
//! sits at `(i_x, i_y[, i_z]) * L / n` (MODEL.md section 2).
//!
//! - **CSV** (`NNNN.csv`, [`csv`]): `i,px,py[,pz],x,U,T,mu[,mu_hat]`, one row per particle,
//!   numbers in shortest round-trip form.
//! - **npy** (`NNNN.npy`, [`npy`]): NumPy format 1.0, one C-order little-endian float64
//!   (`<f8`) array of shape `(n, n, C)` in 2D and `(n, n, n, C)` in 3D, the channel axis
//!   last: `a[iy, ix, c]` (`a[iz, iy, ix, c]`), so `a.reshape(-1, C)[i]` is particle `i`.
//!   Positions are not stored (they are the indices). The channel names, the lattice and
//!   the layout are in `fields.json` beside the snapshots.
//! - **vti** (`NNNN.vti`, [`vti`]): VTK XML ImageData, `WholeExtent` `0 n-1` per axis,
//!   `Origin` 0, `Spacing` `L / n`; one Float64 point-data array per channel, appended as
//!   raw little-endian binary after a UInt64 byte count; the time as field data
//!   `TimeValue`. `snapshots.pvd` lists every vti snapshot with its time, for ParaView.
//!
//! [`read_snapshot`] reads any of them, chosen by the file's extension, with the same
//! checks: the lattice (particle count, and positions or grid where the format stores
//! them), a physical state, and `T` agreeing with `T(x, U)` of the scene's fluid.

pub mod csv;
pub mod npy;
pub mod vti;

use crate::error::{Error, Refusal, SnapshotProblem};
use crate::io::atomic::write_json;
use crate::physics::lattice::Lattice;
use crate::physics::model::{Model, Point};
use crate::physics::thermo::Fluid;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The fields of a snapshot, in this order; `mu_hat` only with surface tension.
pub const CHANNELS: [&str; 5] = ["x", "U", "T", "mu", "mu_hat"];

/// A snapshot file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Format {
    /// Text, one row per particle.
    Csv,
    /// A NumPy `.npy` array.
    Npy,
    /// A VTK XML ImageData file.
    Vti,
}

impl Format {
    /// Every format.
    pub const ALL: [Format; 3] = [Format::Csv, Format::Npy, Format::Vti];

    /// The file extension (and the name a scene gives it).
    pub fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Npy => "npy",
            Format::Vti => "vti",
        }
    }

    /// The format a file name's extension names, if any.
    pub fn of_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?;
        Format::ALL.into_iter().find(|f| f.extension() == ext)
    }
}

/// The fields a snapshot holds, computed once from a state: [`CHANNELS`]`[..width]` per
/// particle, particle-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Fields {
    /// The lattice the particles sit on.
    pub lattice: Lattice,
    /// Channels per particle: 4, or 5 with `mu_hat`.
    pub width: usize,
    /// `values[i * width + c]`: channel `c` of particle `i`.
    pub values: Vec<f64>,
}

impl Fields {
    /// `x`, `U`, `T`, `mu` (and `mu_hat` with surface tension) of every particle of `y`.
    pub fn of(model: &Model, y: &[f64]) -> Result<Fields, Error> {
        let mut s = model.scratch();
        model.thermo_pass(y, &mut s).map_err(Error::SnapshotState)?;
        let st = model.terms().surface_tension;
        let values = Self::values(model.fluid(), st, y, &s.points);
        Ok(Self::new(*model.lattice(), st, values))
    }

    /// The fields of `lattice` from their `values` ([`Fields::values`] of every particle,
    /// in particle order), with `mu_hat` if `surface_tension`.
    pub fn new(lattice: Lattice, surface_tension: bool, values: Vec<f64>) -> Fields {
        Fields {
            lattice,
            width: Self::width_of(surface_tension),
            values,
        }
    }

    /// Channels per particle: 4, or 5 with `mu_hat` if `surface_tension`.
    pub fn width_of(surface_tension: bool) -> usize {
        if surface_tension {
            5
        } else {
            4
        }
    }

    /// The channels, particle-major, of the particles whose state is `y` (interleaved `x,
    /// U`) and whose thermodynamics are `points` (with `mu_hat` if `surface_tension`): a
    /// block's share of [`Fields::of`].
    pub fn values(fl: &Fluid, surface_tension: bool, y: &[f64], points: &[Point]) -> Vec<f64> {
        let width = Self::width_of(surface_tension);
        let mut values = Vec::with_capacity(width * points.len());
        for (i, p) in points.iter().enumerate() {
            let x = y[2 * i];
            values.extend([x, y[2 * i + 1], p.t, fl.mu(x, p.t)]);
            if surface_tension {
                values.push(p.mu_hat);
            }
        }
        values
    }

    /// The channel names.
    pub fn channels(&self) -> &'static [&'static str] {
        &CHANNELS[..self.width]
    }

    /// The channels of particle `i`.
    pub fn particle(&self, i: usize) -> &[f64] {
        &self.values[i * self.width..(i + 1) * self.width]
    }

    /// Channel `c` of every particle, in particle order.
    pub fn channel(&self, c: usize) -> impl Iterator<Item = f64> + '_ {
        self.values.iter().skip(c).step_by(self.width).copied()
    }
}

/// The time of output `k` (0: the initial state) of a run whose output times after
/// `t = 0` are `outputs`.
pub fn output_time(k: usize, outputs: &[f64]) -> Option<f64> {
    match k {
        0 => Some(0.0),
        _ => outputs.get(k - 1).copied(),
    }
}

/// The file of snapshot `k` in `format` in the directory `snapshots`: `NNNN.ext`.
pub fn snapshot_path(snapshots: &Path, k: usize, format: Format) -> PathBuf {
    snapshots.join(format!("{k:04}.{}", format.extension()))
}

/// The output index and format of a snapshot file name `NNNN.csv`, `NNNN.npy` or
/// `NNNN.vti` (digits only before the extension); `None` for any other name.
pub fn index_of(name: &str) -> Option<(usize, Format)> {
    let (stem, ext) = name.rsplit_once('.')?;
    let format = Format::ALL.into_iter().find(|f| f.extension() == ext)?;
    if stem.is_empty() || !stem.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((stem.parse().ok()?, format))
}

/// Writes snapshot `k` of the state `y` into the directory `snapshots` in `format`, as
/// `NNNN.csv`, `NNNN.npy` (and `fields.json`) or `NNNN.vti` (and `snapshots.pvd`, rebuilt
/// from the vti files there up to `k`, each at its time in `outputs`). Every file is
/// written atomically. Returns the snapshot's path.
pub fn write_snapshot(
    snapshots: &Path,
    k: usize,
    format: Format,
    model: &Model,
    y: &[f64],
    outputs: &[f64],
) -> Result<PathBuf, Error> {
    write_fields(snapshots, k, format, &Fields::of(model, y)?, outputs)
}

/// Writes `fields` as snapshot `k` of a run whose output times are `outputs` in `format`
/// into `snapshots` (and the format's side files); returns its path.
pub fn write_fields(
    snapshots: &Path,
    k: usize,
    format: Format,
    fields: &Fields,
    outputs: &[f64],
) -> Result<PathBuf, Error> {
    let path = snapshot_path(snapshots, k, format);
    match format {
        Format::Csv => csv::write(&path, fields)?,
        Format::Npy => {
            npy::write(&path, fields)?;
            write_json(&snapshots.join(npy::FIELDS_FILE), &Layout::of(fields))?;
        }
        Format::Vti => {
            vti::write(&path, fields, output_time(k, outputs))?;
            vti::write_pvd(snapshots, k, outputs)?;
        }
    }
    Ok(path)
}

/// `fields.json`: what an npy snapshot's array holds, for the tools that load it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layout {
    /// The array's axes, slowest first.
    pub axes: Vec<String>,
    /// The names of the last axis's entries.
    pub channels: Vec<String>,
    /// The array's shape.
    pub shape: Vec<usize>,
    /// The element type (NumPy `descr`).
    pub dtype: String,
    /// Box side `L`.
    #[serde(rename = "box")]
    pub side: f64,
    /// Lattice spacing `L / n`: particle `(ix, iy[, iz])` sits at `(ix, iy[, iz]) * spacing`.
    pub spacing: f64,
    /// How a particle's index follows from its place in the array.
    pub particle_index: String,
}

impl Layout {
    /// The layout of `fields` as an npy array.
    pub fn of(fields: &Fields) -> Layout {
        Layout::of_lattice(&fields.lattice, fields.width)
    }

    /// The layout of an npy snapshot of `lattice` with `width` channels.
    pub fn of_lattice(lat: &Lattice, width: usize) -> Layout {
        let (axes, index): (&[&str], &str) = if lat.dim == 3 {
            (&["iz", "iy", "ix", "channel"], "ix + n iy + n^2 iz")
        } else {
            (&["iy", "ix", "channel"], "ix + n iy")
        };
        Layout {
            axes: axes.iter().map(|a| a.to_string()).collect(),
            channels: CHANNELS[..width].iter().map(|c| c.to_string()).collect(),
            shape: npy::shape(lat, width),
            dtype: npy::DESCR.into(),
            side: lat.side,
            spacing: lat.spacing(),
            particle_index: index.into(),
        }
    }
}

/// Reads a snapshot (`.csv`, `.npy` or `.vti`, by its extension) back into an interleaved
/// state `[x_0, U_0, ...]`, checking that it was written on the same lattice (particle
/// count, and the positions or grid the format stores) and with the same fluid.
///
/// The snapshot's `T` must agree with `T(x, U)` of `fluid`, so a snapshot written with
/// other fluid parameters (density, box, alpha, delta) is refused, not reinterpreted.
pub fn read_snapshot(path: &Path, lattice: &Lattice, fluid: &Fluid) -> Result<Vec<f64>, Error> {
    let read = match Format::of_path(path) {
        Some(Format::Csv) => csv::read(path, lattice, fluid),
        Some(Format::Npy) => npy::read(path, lattice, fluid),
        Some(Format::Vti) => vti::read(path, lattice, fluid),
        None => Err(SnapshotProblem::Extension),
    };
    read.map_err(|problem| {
        Error::Refused(Refusal::Snapshot {
            path: path.to_path_buf(),
            problem,
        })
    })
}

/// The mass fraction of every particle of a snapshot in any format, in particle order,
/// without a scene to check it against (only that each is finite).
pub fn read_x(path: &Path) -> Result<Vec<f64>, SnapshotProblem> {
    let x = match Format::of_path(path) {
        Some(Format::Csv) => return csv::read_x(path),
        Some(Format::Npy) => npy::read_x(path)?,
        Some(Format::Vti) => vti::read_x(path)?,
        None => return Err(SnapshotProblem::Extension),
    };
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(SnapshotProblem::State {
            particle: i,
            column: "x",
            value: x[i],
        });
    }
    Ok(x)
}

/// A particle's `x` and `U` if they are a physical state: `x` in (0, 1), `U` finite.
fn physical(particle: usize, x: f64, u: f64) -> Result<(), SnapshotProblem> {
    let x_ok = x > 0.0 && x < 1.0;
    if x_ok && u.is_finite() {
        return Ok(());
    }
    let (column, value) = if x_ok { ("U", u) } else { ("x", x) };
    Err(SnapshotProblem::State {
        particle,
        column,
        value,
    })
}

/// A particle's stored `T` if it agrees with `T(x, U)` of `fluid` (to 1e-9 relative).
fn temperature_agrees(
    particle: usize,
    x: f64,
    u: f64,
    t: f64,
    fluid: &Fluid,
) -> Result<(), SnapshotProblem> {
    let t_here = fluid.temperature(x, u);
    if (t_here - t).abs() <= 1e-9 * t.abs().max(1e-300) {
        return Ok(());
    }
    Err(SnapshotProblem::Temperature {
        particle,
        found: t,
        expected: t_here,
    })
}

/// The interleaved state of `particles` particles whose `(x, U, T)` are `at(i)`, each
/// checked ([`physical`], [`temperature_agrees`]): the binary formats' common reader.
fn state_of(
    particles: usize,
    fluid: &Fluid,
    at: impl Fn(usize) -> [f64; 3],
) -> Result<Vec<f64>, SnapshotProblem> {
    let mut y = Vec::with_capacity(2 * particles);
    for i in 0..particles {
        let [x, u, t] = at(i);
        physical(i, x, u)?;
        temperature_agrees(i, x, u, t, fluid)?;
        y.extend([x, u]);
    }
    Ok(y)
}

/// Writes `values` as little-endian f64s, a block at a time.
fn write_f64s_le(
    w: &mut dyn std::io::Write,
    values: impl Iterator<Item = f64>,
) -> std::io::Result<()> {
    let mut block = Vec::with_capacity(1 << 16);
    for v in values {
        block.extend(v.to_le_bytes());
        if block.len() == block.capacity() {
            w.write_all(&block)?;
            block.clear();
        }
    }
    w.write_all(&block)
}

/// Little-endian f64s of `bytes` (a multiple of 8 long).
fn f64s_le(bytes: &[u8]) -> Vec<f64> {
    bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("chunks of 8")))
        .collect()
}

/// The whole file at `path`.
fn read_bytes(path: &Path) -> Result<Vec<u8>, SnapshotProblem> {
    std::fs::read(path).map_err(SnapshotProblem::Unreadable)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_by_extension() {
        for f in Format::ALL {
            let p = PathBuf::from(format!("a/0003.{}", f.extension()));
            assert_eq!(Format::of_path(&p), Some(f));
        }
        assert_eq!(Format::of_path(Path::new("0003.png")), None);
        assert_eq!(Format::of_path(Path::new("0003")), None);
        assert_eq!(index_of("0012.npy"), Some((12, Format::Npy)));
        assert_eq!(index_of("0012_T.png"), None);
        assert_eq!(index_of("0012.vti.tmp"), None);
        assert_eq!(index_of("fields.json"), None);
        assert_eq!(index_of(".csv"), None);
        assert_eq!(index_of("-1.csv"), None);
    }

    #[test]
    fn output_times_count_from_the_initial_state() {
        let outputs = [10.0, 20.0];
        assert_eq!(output_time(0, &outputs), Some(0.0));
        assert_eq!(output_time(2, &outputs), Some(20.0));
        assert_eq!(output_time(3, &outputs), None);
    }
}
