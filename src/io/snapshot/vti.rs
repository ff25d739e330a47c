//! vti snapshots: VTK XML ImageData (`.vti`), which ParaView and VisIt open as a grid, and
//! the time index `snapshots.pvd` (a VTK collection) that makes the run a time series.
//!
//! The grid is the lattice: `WholeExtent` `0 n-1` on each lattice axis (`0 0` on z in 2D),
//! `Origin` `0 0 0`, `Spacing` `L / n` on every axis, so point `i = ix + n iy (+ n^2 iz)`
//! (VTK's order, x fastest) is particle `i`. Each channel ([`super::CHANNELS`]) is one
//! Float64 point-data array in `format="appended"`: after `<AppendedData encoding="raw">`
//! and its `_`, each array is a UInt64 byte count (`header_type="UInt64"`) and its values,
//! little-endian, at the `offset` its `DataArray` names. The snapshot's time is field data
//! `TimeValue`.

use super::{f64s_le, output_time, read_bytes, state_of, write_f64s_le, Fields, Format};
use crate::error::{Error, SnapshotProblem};
use crate::io::atomic::{write_atomic, write_atomic_with};
use crate::number::fmt_f64;
use crate::physics::lattice::Lattice;
use crate::physics::thermo::Fluid;
use std::fmt::Write as _;
use std::path::Path;

/// The time index of the vti snapshots, beside them.
pub const PVD_FILE: &str = "snapshots.pvd";

/// The grid's `WholeExtent` for `lattice`: `0 n-1` per lattice axis, `0 0` beyond.
pub fn whole_extent(lattice: &Lattice) -> [usize; 6] {
    let m = lattice.n - 1;
    let z = if lattice.dim == 3 { m } else { 0 };
    [0, m, 0, m, 0, z]
}

fn words<T: ToString>(v: &[T]) -> String {
    v.iter().map(T::to_string).collect::<Vec<_>>().join(" ")
}

/// Writes `fields` as a vti grid, with its time `t` (if known) as field data `TimeValue`.
pub fn write(path: &Path, fields: &Fields, t: Option<f64>) -> Result<(), Error> {
    let lat = &fields.lattice;
    let extent = words(&whole_extent(lat));
    let dl = fmt_f64(lat.spacing());
    let points = lat.len();
    let block = 8 + 8 * points;
    let mut xml = String::new();
    let w = &mut xml;
    // Writing into a String cannot fail.
    let _ = writeln!(w, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        w,
        "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" \
         header_type=\"UInt64\">"
    );
    let _ = writeln!(
        w,
        "  <ImageData WholeExtent=\"{extent}\" Origin=\"0 0 0\" Spacing=\"{dl} {dl} {dl}\">"
    );
    if let Some(t) = t {
        let _ = writeln!(w, "    <FieldData>");
        let _ = writeln!(
            w,
            "      <DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" \
             format=\"ascii\">{}</DataArray>",
            fmt_f64(t)
        );
        let _ = writeln!(w, "    </FieldData>");
    }
    let _ = writeln!(w, "    <Piece Extent=\"{extent}\">");
    let _ = writeln!(w, "      <PointData Scalars=\"x\">");
    for (c, name) in fields.channels().iter().enumerate() {
        let _ = writeln!(
            w,
            "        <DataArray type=\"Float64\" Name=\"{name}\" format=\"appended\" \
             offset=\"{}\"/>",
            c * block
        );
    }
    let _ = writeln!(w, "      </PointData>");
    let _ = writeln!(w, "    </Piece>");
    let _ = writeln!(w, "  </ImageData>");
    let _ = write!(w, "  <AppendedData encoding=\"raw\">\n   _");
    write_atomic_with(path, |w| {
        w.write_all(xml.as_bytes())?;
        for c in 0..fields.width {
            w.write_all(&(8 * points as u64).to_le_bytes())?;
            write_f64s_le(w, fields.channel(c))?;
        }
        w.write_all(b"\n  </AppendedData>\n</VTKFile>\n")
    })
}

/// `snapshots.pvd` listing `entries` (output index, time) as `NNNN.vti` at `timestep` =
/// the time.
pub fn pvd_text(entries: &[(usize, f64)]) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" \
         byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (k, t) in entries {
        let _ = writeln!(
            s,
            "    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"{k:04}.vti\"/>",
            fmt_f64(*t)
        );
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    s
}

/// Rewrites `snapshots/snapshots.pvd` (atomically) from the vti snapshots there with an
/// output index up to `k`, each at its time in `outputs`. A resumed run thus keeps the
/// entries of the snapshots written before it, and a snapshot written after the last
/// checkpoint is listed again only once it has been written again.
pub fn write_pvd(snapshots: &Path, k: usize, outputs: &[f64]) -> Result<(), Error> {
    let what = || format!("reading {}", snapshots.display());
    let mut entries = Vec::new();
    for entry in std::fs::read_dir(snapshots).map_err(|e| Error::io(what(), e))? {
        let entry = entry.map_err(|e| Error::io(what(), e))?;
        let name = entry.file_name();
        let Some((index, Format::Vti)) = super::index_of(&name.to_string_lossy()) else {
            continue;
        };
        if let Some(t) = output_time(index, outputs).filter(|_| index <= k) {
            entries.push((index, t));
        }
    }
    entries.sort_by_key(|e| e.0);
    write_atomic(&snapshots.join(PVD_FILE), pvd_text(&entries).as_bytes())
}

fn bad(what: impl Into<String>) -> SnapshotProblem {
    SnapshotProblem::Header {
        format: "vti",
        what: what.into(),
    }
}

/// One XML start tag: its name and attributes.
struct Tag<'a> {
    name: &'a str,
    attrs: Vec<(&'a str, &'a str)>,
}

impl<'a> Tag<'a> {
    fn get(&self, key: &str) -> Option<&'a str> {
        self.attrs.iter().find(|(k, _)| *k == key).map(|(_, v)| *v)
    }

    fn need(&self, key: &str) -> Result<&'a str, SnapshotProblem> {
        self.get(key)
            .ok_or_else(|| bad(format!("<{}> has no {key}", self.name)))
    }
}

/// The start (and empty-element) tags of `text`, in order; comments, declarations and end
/// tags are skipped.
fn tags(text: &str) -> Result<Vec<Tag<'_>>, SnapshotProblem> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(open) = rest.find('<') {
        rest = &rest[open + 1..];
        let close = rest.find('>').ok_or_else(|| bad("a tag does not end"))?;
        let body = rest[..close].trim_end_matches('/').trim();
        rest = &rest[close + 1..];
        if body.starts_with(['?', '!', '/']) {
            continue;
        }
        let (name, mut attrs_text) = body.split_once(char::is_whitespace).unwrap_or((body, ""));
        let mut attrs = Vec::new();
        loop {
            attrs_text = attrs_text.trim_start();
            if attrs_text.is_empty() {
                break;
            }
            let (key, after) = attrs_text
                .split_once('=')
                .ok_or_else(|| bad(format!("<{name}>: an attribute without a value")))?;
            let after = after.trim_start();
            let quote = after
                .chars()
                .next()
                .filter(|q| matches!(q, '"' | '\''))
                .ok_or_else(|| bad(format!("<{name}>: an unquoted attribute")))?;
            let end = after[1..]
                .find(quote)
                .ok_or_else(|| bad(format!("<{name}>: an attribute does not end")))?;
            attrs.push((key.trim(), &after[1..1 + end]));
            attrs_text = &after[end + 2..];
        }
        out.push(Tag { name, attrs });
    }
    Ok(out)
}

/// A parsed vti file: its grid and its appended arrays, undecoded.
struct Vti {
    extent: Vec<i64>,
    origin: Vec<f64>,
    spacing: Vec<f64>,
    /// `(Name, offset)` of each Float64 appended point-data array.
    arrays: Vec<(String, usize)>,
    /// Bytes of the appended-data block's byte counts: 4 (UInt32) or 8 (UInt64).
    count_bytes: usize,
    /// The bytes after the `_` that starts the appended data.
    payload: Vec<u8>,
}

fn numbers<T: std::str::FromStr>(
    tag: &Tag,
    key: &str,
    len: usize,
) -> Result<Vec<T>, SnapshotProblem> {
    let text = tag.need(key)?;
    let v: Vec<T> = text
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|_| bad(format!("{key} is \"{text}\"; allowed: {len} numbers")))?;
    if v.len() != len {
        return Err(bad(format!("{key} is \"{text}\"; allowed: {len} numbers")));
    }
    Ok(v)
}

/// Reads and parses the vti file at `path`: raw appended data, uncompressed, little-endian.
fn open(path: &Path) -> Result<Vti, SnapshotProblem> {
    let bytes = read_bytes(path)?;
    let marker = b"<AppendedData";
    let at = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .ok_or_else(|| bad("no <AppendedData> (allowed: format=\"appended\" arrays)"))?;
    let tag_end = at
        + bytes[at..]
            .iter()
            .position(|&b| b == b'>')
            .ok_or_else(|| bad("<AppendedData> does not end"))?;
    let underscore = tag_end
        + bytes[tag_end..]
            .iter()
            .position(|&b| b == b'_')
            .ok_or_else(|| bad("no `_` before the appended data"))?;
    let text = std::str::from_utf8(&bytes[..=tag_end]).map_err(|_| bad("the XML is not UTF-8"))?;
    let tags = tags(text)?;
    let find = |name: &str| {
        tags.iter()
            .find(|t| t.name == name)
            .ok_or_else(|| bad(format!("no <{name}>")))
    };
    let file = find("VTKFile")?;
    let expect = |tag: &Tag, key: &str, allowed: &str| -> Result<(), SnapshotProblem> {
        match tag.get(key) {
            Some(v) if v == allowed => Ok(()),
            v => Err(bad(format!(
                "<{}> {key} is {}; allowed: {allowed}",
                tag.name,
                v.map_or("missing".into(), |v| format!("\"{v}\""))
            ))),
        }
    };
    expect(file, "type", "ImageData")?;
    expect(file, "byte_order", "LittleEndian")?;
    if let Some(c) = file.get("compressor") {
        return Err(bad(format!(
            "compressed data (compressor \"{c}\"); allowed: uncompressed raw appended data"
        )));
    }
    let count_bytes = match file.get("header_type").unwrap_or("UInt32") {
        "UInt64" => 8,
        "UInt32" => 4,
        h => {
            return Err(bad(format!(
                "header_type is \"{h}\"; allowed: UInt64 or UInt32"
            )))
        }
    };
    expect(find("AppendedData")?, "encoding", "raw")?;
    let grid = find("ImageData")?;
    let mut arrays = Vec::new();
    let mut in_points = false;
    for t in &tags {
        match t.name {
            "PointData" => in_points = true,
            "CellData" | "FieldData" => in_points = false,
            "DataArray" if in_points => {
                let name = t.need("Name")?;
                expect(t, "type", "Float64")?;
                expect(t, "format", "appended")?;
                if t.get("NumberOfComponents").is_some_and(|c| c != "1") {
                    return Err(bad(format!(
                        "array `{name}` has several components; allowed: 1"
                    )));
                }
                let offset = t.need("offset")?;
                let offset = offset
                    .parse()
                    .map_err(|_| bad(format!("array `{name}` has offset \"{offset}\"")))?;
                arrays.push((name.to_string(), offset));
            }
            _ => {}
        }
    }
    Ok(Vti {
        extent: numbers(grid, "WholeExtent", 6)?,
        origin: numbers(grid, "Origin", 3)?,
        spacing: numbers(grid, "Spacing", 3)?,
        arrays,
        count_bytes,
        payload: bytes[underscore + 1..].to_vec(),
    })
}

impl Vti {
    /// The points of the grid.
    fn points(&self) -> usize {
        self.extent
            .chunks(2)
            .map(|e| (e[1] - e[0] + 1).max(0) as usize)
            .product()
    }

    /// The bytes the header declares for the appended data: the end of its last array.
    fn declared(&self) -> Result<u64, SnapshotProblem> {
        let mut end = 0;
        for (_, offset) in &self.arrays {
            let count = self.count_at(*offset)?;
            end = end.max(*offset as u64 + self.count_bytes as u64 + count);
        }
        Ok(end)
    }

    /// The byte count of the array at `offset`.
    fn count_at(&self, offset: usize) -> Result<u64, SnapshotProblem> {
        let raw =
            self.payload
                .get(offset..offset + self.count_bytes)
                .ok_or(SnapshotProblem::Length {
                    expected: (offset + self.count_bytes) as u64,
                    found: self.payload.len() as u64,
                })?;
        Ok(match self.count_bytes {
            8 => u64::from_le_bytes(raw.try_into().expect("8 bytes")),
            _ => u32::from_le_bytes(raw.try_into().expect("4 bytes")) as u64,
        })
    }

    /// Checks that every array's data lies in the file, followed by `</AppendedData>`.
    fn check_length(&self) -> Result<(), SnapshotProblem> {
        let declared = self.declared()?;
        let found = self.payload.len() as u64;
        if found < declared {
            return Err(SnapshotProblem::Length {
                expected: declared,
                found,
            });
        }
        let tail = String::from_utf8_lossy(&self.payload[declared as usize..]);
        if !tail.trim_start().starts_with("</AppendedData>") {
            return Err(bad(
                "no </AppendedData> right after the data its header declares (truncated or padded)",
            ));
        }
        Ok(())
    }

    /// The values of the point-data array `name`, one per grid point.
    fn array(&self, name: &'static str) -> Result<Vec<f64>, SnapshotProblem> {
        let (_, offset) = self
            .arrays
            .iter()
            .find(|(n, _)| n == name)
            .ok_or(SnapshotProblem::NoArray(name))?;
        let count = self.count_at(*offset)?;
        let need = 8 * self.points() as u64;
        if count != need {
            return Err(bad(format!(
                "array `{name}` holds {count} bytes; allowed: {need} (8 per grid point)"
            )));
        }
        let start = offset + self.count_bytes;
        Ok(f64s_le(&self.payload[start..start + count as usize]))
    }
}

/// Reads a vti snapshot into an interleaved state, checking its grid against `lattice`
/// (extent, origin, spacing) and each particle's state and `T` against `fluid` (see
/// [`super::read_snapshot`]).
pub fn read(path: &Path, lattice: &Lattice, fluid: &Fluid) -> Result<Vec<f64>, SnapshotProblem> {
    let v = open(path)?;
    let expected = whole_extent(lattice);
    if v.extent.iter().zip(expected).any(|(&a, b)| a != b as i64) {
        return Err(SnapshotProblem::Shape {
            what: "WholeExtent",
            found: words(&v.extent),
            expected: words(&expected),
        });
    }
    let dl = lattice.spacing();
    let tol = 1e-9 * lattice.side;
    if v.origin.iter().any(|o| o.abs() > tol) {
        return Err(SnapshotProblem::Grid {
            what: "Origin",
            found: words(&v.origin.iter().map(|o| fmt_f64(*o)).collect::<Vec<_>>()),
            expected: "0 0 0".into(),
        });
    }
    if v.spacing[..lattice.dim]
        .iter()
        .any(|s| (s - dl).abs() > tol)
    {
        return Err(SnapshotProblem::Grid {
            what: "Spacing",
            found: words(&v.spacing.iter().map(|s| fmt_f64(*s)).collect::<Vec<_>>()),
            expected: format!("{} (box / particles_per_side)", fmt_f64(dl)),
        });
    }
    v.check_length()?;
    let (x, u, t) = (v.array("x")?, v.array("U")?, v.array("T")?);
    state_of(lattice.len(), fluid, |i| [x[i], u[i], t[i]])
}

/// The array `x` of a vti snapshot on any grid.
pub fn read_x(path: &Path) -> Result<Vec<f64>, SnapshotProblem> {
    let v = open(path)?;
    v.check_length()?;
    v.array("x")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tags_and_attributes() {
        let t = tags("<?xml version=\"1.0\"?>\n<A b=\"1 2\" c='x'>\n<!-- c -->\n<D e=\"\"/></A>")
            .unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(
            (t[0].name, t[0].get("b"), t[0].get("c")),
            ("A", Some("1 2"), Some("x"))
        );
        assert_eq!((t[1].name, t[1].get("e")), ("D", Some("")));
        assert!(tags("<A b=1>").is_err());
    }

    #[test]
    fn the_pvd_lists_each_snapshot_at_its_time() {
        let text = pvd_text(&[(0, 0.0), (3, 1500.0)]);
        assert!(text.contains("<DataSet timestep=\"0\" group=\"\" part=\"0\" file=\"0000.vti\"/>"));
        assert!(text.contains("timestep=\"1500\" group=\"\" part=\"0\" file=\"0003.vti\""));
        assert_eq!(tags(&text).unwrap().len(), 4);
    }

    #[test]
    fn the_pvd_is_rebuilt_from_the_files_up_to_the_current_snapshot() {
        let dir = tempfile::tempdir().unwrap();
        for name in [
            "0000.vti",
            "0002.vti",
            "0004.vti",
            "0003.csv",
            "0005.vti.tmp",
            "x.vti",
        ] {
            std::fs::write(dir.path().join(name), b"").unwrap();
        }
        write_pvd(dir.path(), 2, &[10.0, 20.0, 30.0, 40.0]).unwrap();
        let text = std::fs::read_to_string(dir.path().join(PVD_FILE)).unwrap();
        assert_eq!(
            text,
            pvd_text(&[(0, 0.0), (2, 20.0)]),
            "0004 is later than the run"
        );
    }
}
