//! npy snapshots: NumPy format 1.0 (the `.npy` file `numpy.save` writes), one C-order
//! little-endian float64 array of shape `(n, n, C)` in 2D and `(n, n, n, C)` in 3D, the
//! channels ([`super::CHANNELS`]) last, so that `a.reshape(-1, C)[i]` is particle
//! `i = ix + n iy (+ n^2 iz)`.
//!
//! The file: the magic `\x93NUMPY`, the version bytes 1 and 0, the header's length as a
//! little-endian u16, the header (a Python dict literal `{'descr': '<f8', 'fortran_order':
//! False, 'shape': (...), }` padded with spaces and ended by `\n` so that the data starts
//! at a multiple of 64 bytes), then the data. Version 2.0 and 3.0 headers (a u32 length)
//! are read too.

use super::{f64s_le, read_bytes, state_of, write_f64s_le, Fields};
use crate::error::{Error, SnapshotProblem};
use crate::io::atomic::write_atomic_with;
use crate::parallel::comm::World;
use crate::physics::lattice::Lattice;
use crate::physics::thermo::Fluid;
use std::path::Path;

/// The file beside the npy snapshots that names their channels and layout.
pub const FIELDS_FILE: &str = "fields.json";

/// The element type: little-endian float64.
pub const DESCR: &str = "<f8";

const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// The data starts at a multiple of this many bytes (NumPy's `ARRAY_ALIGN`).
const ALIGN: usize = 64;

/// The array's shape for a lattice with `width` channels: `[n, n(, n), width]`.
pub fn shape(lattice: &Lattice, width: usize) -> Vec<usize> {
    let mut s = vec![lattice.n; lattice.dim];
    s.push(width);
    s
}

/// The version 1.0 header (magic to the final `\n`) of a `<f8` C-order array of `shape`.
pub fn header(shape: &[usize]) -> Vec<u8> {
    let dict = format!(
        "{{'descr': '{DESCR}', 'fortran_order': False, 'shape': {}, }}",
        python_tuple(shape)
    );
    let unpadded = MAGIC.len() + 2 + 2 + dict.len() + 1;
    let len = dict.len() + 1 + (ALIGN - unpadded % ALIGN) % ALIGN;
    let mut h = Vec::with_capacity(MAGIC.len() + 4 + len);
    h.extend_from_slice(MAGIC);
    h.extend([1, 0]);
    h.extend(u16::try_from(len).expect("a short header").to_le_bytes());
    h.extend(dict.bytes());
    h.resize(MAGIC.len() + 4 + len - 1, b' ');
    h.push(b'\n');
    h
}

/// Writes `fields` as an npy array of shape [`shape`].
pub fn write(path: &Path, fields: &Fields) -> Result<(), Error> {
    write_atomic_with(path, |w| {
        w.write_all(&header(&shape(&fields.lattice, fields.width)))?;
        write_f64s_le(w, fields.values.iter().copied())
    })
}

/// Writes the npy snapshot of a lattice whose particles are split over the ranks of
/// `world`: rank `r`'s `values` are the channels (`width` each, particle-major) of its
/// particles, the runs of global indices `runs` one after the other (one run for a slab,
/// one per row for a pencil), the ranks' particles together every particle once.
/// The file is the one [`write()`] writes of the whole `Fields`, byte for byte, and is as
/// atomic: rank 0 makes it under a temporary name beside `path` (the header, and the full
/// length), every rank writes its values at their offset and syncs them, and once every
/// rank has, rank 0 syncs and renames it into place. Collective: every rank returns the
/// same result (an error on any rank is an error on every rank, and leaves no file at
/// `path`).
pub fn write_parallel(
    world: &World,
    path: &Path,
    lattice: &Lattice,
    width: usize,
    runs: &[std::ops::Range<usize>],
    values: &[f64],
) -> Result<(), Error> {
    use std::os::unix::fs::FileExt;
    let header = header(&shape(lattice, width));
    let tmp = path.with_extension("npy.part");
    let what = || format!("writing {}", path.display());
    let agree = |r: std::io::Result<()>| -> Result<(), Error> {
        let failed = world.any(r.is_err());
        match r {
            Err(e) => Err(Error::io(what(), e)),
            Ok(()) if failed => Err(Error::io(
                what(),
                std::io::Error::other("another rank could not write its part"),
            )),
            Ok(()) => Ok(()),
        }
    };
    let total = (header.len() + 8 * width * lattice.len()) as u64;
    agree(if world.is_root() {
        std::fs::File::create(&tmp).and_then(|f| {
            f.write_all_at(&header, 0)?;
            f.set_len(total)
        })
    } else {
        Ok(())
    })?;
    let mine = std::fs::OpenOptions::new()
        .write(true)
        .open(&tmp)
        .and_then(|f| {
            let mut at = 0;
            for run in runs {
                let len = width * run.len();
                let mut bytes = Vec::with_capacity(8 * len);
                for v in &values[at..at + len] {
                    bytes.extend(v.to_le_bytes());
                }
                let offset = (header.len() + 8 * width * run.start) as u64;
                f.write_all_at(&bytes, offset)?;
                at += len;
            }
            f.sync_data()
        });
    let wrote = agree(mine);
    let placed = agree(if world.is_root() {
        wrote
            .as_ref()
            .map_err(|_| std::io::Error::other("not written"))
            .and(
                std::fs::File::open(&tmp)
                    .and_then(|f| f.sync_all())
                    .and_then(|_| std::fs::rename(&tmp, path)),
            )
    } else {
        Ok(())
    });
    if (wrote.is_err() || placed.is_err()) && world.is_root() {
        let _ = std::fs::remove_file(&tmp);
    }
    wrote.and(placed)
}

/// What an npy header declares.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// The element type, e.g. `<f8`.
    pub descr: String,
    /// Whether the array is in Fortran (column-major) order.
    pub fortran_order: bool,
    /// The array's shape.
    pub shape: Vec<usize>,
    /// Where the data starts in the file.
    pub data_start: usize,
}

fn bad(what: impl Into<String>) -> SnapshotProblem {
    SnapshotProblem::Header {
        format: "npy",
        what: what.into(),
    }
}

/// Parses the header at the start of `bytes`.
pub fn parse_header(bytes: &[u8]) -> Result<Header, SnapshotProblem> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(bad("the file does not start with \\x93NUMPY"));
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes")) as usize,
            12,
        ),
        v => {
            return Err(bad(format!(
                "version {v}.{}; allowed: 1.0, 2.0 or 3.0",
                bytes[7]
            )))
        }
    };
    let Some(text) = bytes.get(start..start + len) else {
        return Err(bad(format!(
            "truncated: the header declares {len} bytes, the file holds {}",
            bytes.len() - start
        )));
    };
    let text = std::str::from_utf8(text).map_err(|_| bad("the header is not text"))?;
    let descr = dict_value(text, "descr")?;
    let descr = descr
        .strip_prefix(['\'', '"'])
        .and_then(|d| d.strip_suffix(['\'', '"']))
        .ok_or_else(|| bad(format!("'descr' is {descr}; allowed: '{DESCR}'")))?;
    let fortran_order = match dict_value(text, "fortran_order")? {
        "False" => false,
        "True" => true,
        v => return Err(bad(format!("'fortran_order' is {v}; allowed: False"))),
    };
    let tuple = dict_value(text, "shape")?;
    let inner = tuple
        .strip_prefix('(')
        .and_then(|t| t.strip_suffix(')'))
        .ok_or_else(|| bad(format!("'shape' is {tuple}; allowed: a tuple of integers")))?;
    let shape = inner
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.parse::<usize>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| bad(format!("'shape' is {tuple}; allowed: a tuple of integers")))?;
    Ok(Header {
        descr: descr.to_string(),
        fortran_order,
        shape,
        data_start: start + len,
    })
}

/// The value text of `key` in the header's dict literal: a quoted string, a word, or a
/// tuple in parentheses.
fn dict_value<'a>(text: &'a str, key: &str) -> Result<&'a str, SnapshotProblem> {
    let missing = || bad(format!("no key '{key}'"));
    let at = [format!("'{key}'"), format!("\"{key}\"")]
        .iter()
        .find_map(|k| text.find(k.as_str()).map(|p| p + k.len()))
        .ok_or_else(missing)?;
    let rest = text[at..]
        .trim_start()
        .strip_prefix(':')
        .ok_or_else(missing)?;
    let rest = rest.trim_start();
    let end = match rest.chars().next() {
        Some(q @ ('\'' | '"')) => rest[1..].find(q).map(|e| e + 2),
        Some('(') => rest.find(')').map(|e| e + 1),
        _ => rest.find([',', '}']),
    }
    .ok_or_else(|| bad(format!("the value of '{key}' does not end")))?;
    Ok(rest[..end].trim())
}

/// The header and data of an npy snapshot: a C-order `<f8` array, its data exactly as long
/// as its shape says.
fn open(path: &Path) -> Result<(Header, Vec<f64>), SnapshotProblem> {
    let bytes = read_bytes(path)?;
    let h = parse_header(&bytes)?;
    if h.descr != DESCR {
        return Err(bad(format!("'descr' is '{}'; allowed: '{DESCR}'", h.descr)));
    }
    if h.fortran_order {
        return Err(bad("'fortran_order' is True; allowed: False (C order)"));
    }
    let expected = h
        .shape
        .iter()
        .try_fold(8u64, |acc, &d| acc.checked_mul(d as u64))
        .ok_or_else(|| bad("the shape's size overflows"))?;
    let found = (bytes.len() - h.data_start) as u64;
    if found != expected {
        return Err(SnapshotProblem::Length { expected, found });
    }
    let data = f64s_le(&bytes[h.data_start..]);
    Ok((h, data))
}

/// `shape` as Python writes a tuple: `(7,)`, `(16, 16, 5)`.
fn python_tuple(shape: &[usize]) -> String {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    }
}

/// Reads an npy snapshot into an interleaved state, checking its shape against `lattice`
/// and each particle's state and `T` against `fluid` (see [`super::read_snapshot`]).
pub fn read(path: &Path, lattice: &Lattice, fluid: &Fluid) -> Result<Vec<f64>, SnapshotProblem> {
    let (h, data) = open(path)?;
    let dims = &h.shape;
    let width = dims.last().copied().unwrap_or(0);
    let lattice_ok =
        dims.len() == lattice.dim + 1 && dims[..lattice.dim].iter().all(|&d| d == lattice.n);
    if !(lattice_ok && (width == 4 || width == 5)) {
        let n = lattice.n;
        let lattice_axes = if lattice.dim == 3 {
            format!("{n}, {n}, {n}")
        } else {
            format!("{n}, {n}")
        };
        return Err(SnapshotProblem::Shape {
            what: "shape",
            found: python_tuple(dims),
            expected: format!(
                "({lattice_axes}, C) with C = 4 or 5 channels (x, U, T, mu[, mu_hat])"
            ),
        });
    }
    let at = |i: usize| [data[i * width], data[i * width + 1], data[i * width + 2]];
    state_of(lattice.len(), fluid, at)
}

/// Channel 0 (`x`) of every particle of an npy snapshot of any lattice.
pub fn read_x(path: &Path) -> Result<Vec<f64>, SnapshotProblem> {
    let (h, data) = open(path)?;
    match h.shape.last() {
        Some(&w) if h.shape.len() >= 2 && w >= 1 => Ok(data.iter().step_by(w).copied().collect()),
        _ => Err(SnapshotProblem::Shape {
            what: "shape",
            found: python_tuple(&h.shape),
            expected: "a lattice's axes and a channel axis".into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// NumPy's `numpy.lib.format`: magic, version 1.0, a u16 length, the dict literal with
    /// its keys sorted, spaces, `\n`, the data at a multiple of 64.
    #[test]
    fn the_header_is_the_documented_one() {
        let h = header(&[16, 16, 5]);
        assert_eq!(h.len() % 64, 0);
        assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([h[8], h[9]]) as usize;
        assert_eq!(len + 10, h.len());
        let text = std::str::from_utf8(&h[10..]).unwrap();
        let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (16, 16, 5), }";
        assert_eq!(
            text,
            format!("{dict}{}\n", " ".repeat(len - dict.len() - 1))
        );
        assert_eq!(python_tuple(&[7]), "(7,)");
        // Every lattice a scene allows has a 128-byte header (the size docs state).
        for shape in [[6, 6, 4].as_slice(), &[4096, 4096, 5], &[256, 256, 256, 5]] {
            assert_eq!(header(shape).len(), 128, "{shape:?}");
        }
    }

    #[test]
    fn a_header_parses_back() {
        for shape in [vec![7usize], vec![16, 16, 4], vec![10, 10, 10, 5]] {
            let h = header(&shape);
            let p = parse_header(&h).unwrap();
            assert_eq!(p.shape, shape);
            assert_eq!(p.descr, "<f8");
            assert!(!p.fortran_order);
            assert_eq!(p.data_start, h.len());
        }
        // NumPy's own spelling of a 2D shape, without the trailing comma, and extra spaces.
        let mut text = b"\x93NUMPY\x01\x00".to_vec();
        let dict = "{'descr':'<f8','fortran_order':False,'shape':(3, 4)}   \n";
        text.extend((dict.len() as u16).to_le_bytes());
        text.extend(dict.bytes());
        assert_eq!(parse_header(&text).unwrap().shape, vec![3, 4]);
    }

    #[test]
    fn bad_headers_are_named() {
        let e = parse_header(b"PK\x03\x04 not an npy").unwrap_err();
        assert!(e.to_string().contains("\\x93NUMPY"), "{e}");
        let mut h = header(&[4, 4, 4]);
        h.truncate(30);
        let e = parse_header(&h).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
    }
}
