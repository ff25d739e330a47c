//! Snapshot formats end to end (`run.snapshot_format` = csv, npy, vti, auto): short RK4
//! runs on small 2D and 3D lattices, with and without surface tension, in each format.
//!
//! Each snapshot is checked against numbers made here: the state RK4 reaches in the test
//! from the scene's initial state (x and U, bit for bit), and the CSV snapshot of the same
//! run (T, mu, mu_hat, and the positions that fix where each particle belongs in a grid).
//! The npy files are decoded here and by NumPy, the vti files by an XML parser and a decoder
//! of the appended data written here. Then: the pvd time index (also across a killed and
//! resumed run), `--init` from each format, `demix analyze` on each, `auto` by lattice
//! size, and bad files refused by name.

use demix::integrate::rk4::Rk4;
use demix::io::snapshot::{read_snapshot, read_x};
use demix::scene::{self, SnapshotFormat, AUTO_CSV_MAX_PARTICLES};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use tempfile::TempDir;

/// A lattice and a surface tension to run every format on.
#[derive(Clone, Copy, Debug)]
struct Case {
    dim: usize,
    n: usize,
    side: f64,
    q: f64,
}

const PLAIN_2D: Case = Case {
    dim: 2,
    n: 12,
    side: 67.5,
    q: 0.0,
};
const SURFACE_2D: Case = Case { q: 1.0, ..PLAIN_2D };
const PLAIN_3D: Case = Case {
    dim: 3,
    n: 8,
    side: 40.0,
    q: 0.0,
};
const SURFACE_3D: Case = Case { q: 0.5, ..PLAIN_3D };

/// Output indices that write snapshots (`run.snapshots = 3` of 4 outputs): 0, 2 and 4.
const SNAPSHOTS: [usize; 3] = [0, 2, 4];

impl Case {
    fn particles(&self) -> usize {
        self.n.pow(self.dim as u32)
    }

    fn channels(&self) -> Vec<&'static str> {
        let mut c = vec!["x", "U", "T", "mu"];
        if self.q > 0.0 {
            c.push("mu_hat");
        }
        c
    }

    /// An RK4 quench to T = 0.6 with a noisy start (every digit of x varies), t_end 200.
    fn scene(&self, format: &str) -> String {
        format!(
            r#"{{
                "name": "formats",
                "lattice": {{ "dim": {}, "particles_per_side": {}, "box": {} }},
                "surface_tension": {},
                "initial": {{ "mass_fraction": 0.5, "temperature": 0.6, "noise": 0.2 }},
                "run": {{ "t_end": 200, "outputs": 4, "spacing": "linear", "snapshots": 3,
                          "snapshot_format": "{format}" }},
                "solver": {{ "method": "rk4" }}
            }}"#,
            self.dim, self.n, self.side, self.q
        )
    }
}

fn demix<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> std::process::Output {
    let o = Command::new(env!("CARGO_BIN_EXE_demix"))
        .args(args)
        .output()
        .expect("demix runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "demix panicked:\n{err}");
    o
}

#[track_caller]
fn assert_ok(o: &std::process::Output) {
    assert!(
        o.status.success(),
        "demix failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Asserts exit status 2 and a stderr that holds every one of `needles`.
#[track_caller]
fn assert_exit2(o: &std::process::Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "expected exit status 2:\n{err}");
    assert!(err.contains("demix: error:"), "no error line:\n{err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}:\n{err}");
    }
}

/// Runs `scene_text` into `dir/out_name` (the scene file beside it); returns the run dir.
fn run_scene(dir: &Path, out_name: &str, scene_text: &str, init: Option<&Path>) -> PathBuf {
    let scene_path = dir.join(format!("{out_name}.json"));
    std::fs::write(&scene_path, scene_text).unwrap();
    let out = dir.join(out_name);
    let mut args = vec![
        "run".into(),
        scene_path.into_os_string(),
        "--out".into(),
        out.clone().into_os_string(),
        "--quiet".into(),
    ];
    if let Some(p) = init {
        args.extend(["--init".into(), p.as_os_str().to_owned()]);
    }
    assert_ok(&demix(&args));
    out
}

/// The case run once in each format, in `dir`: `(csv, npy, vti)` run directories.
fn runs(dir: &Path, c: &Case) -> [PathBuf; 3] {
    ["csv", "npy", "vti"].map(|f| run_scene(dir, &format!("run_{f}"), &c.scene(f), None))
}

/// The header and rows of a CSV file, as numbers.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let head = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|rec| rec.unwrap().iter().map(|v| v.parse().unwrap()).collect())
        .collect();
    (head, rows)
}

/// The states of the run in `run` at its snapshot outputs, by RK4 here from the initial
/// state of its resolved `scene.json` (which also names the format it wrote).
fn states(run: &Path, format: SnapshotFormat) -> BTreeMap<usize, Vec<f64>> {
    let text = std::fs::read_to_string(run.join("scene.json")).unwrap();
    let sc = scene::parse(&text, &[]).unwrap().validate().unwrap();
    assert_eq!(
        sc.scene().run.snapshot_format,
        format,
        "scene.json names it"
    );
    assert!(text.contains(&format!("\"snapshot_format\": \"{}\"", format.name())));
    let model = sc.model();
    let mut y = sc.initial_state();
    let mut rk = Rk4::new(&model, sc.scene().solver.dt.expect("resolved dt"));
    let mut out = BTreeMap::from([(0, y.clone())]);
    let mut t0 = 0.0;
    for (k, &t1) in sc.output_times().iter().enumerate() {
        rk.advance(&model, &mut y, t0, t1).unwrap();
        t0 = t1;
        if SNAPSHOTS.contains(&(k + 1)) {
            out.insert(k + 1, y.clone());
        }
    }
    out
}

/// The CSV snapshot as a map from lattice coordinates `(ix, iy, iz)` (from its positions)
/// to the channel values of that particle, after checking its x and U against `state`.
fn csv_by_place(path: &Path, c: &Case, state: &[f64]) -> BTreeMap<[usize; 3], Vec<f64>> {
    let (head, rows) = read_csv(path);
    let ch = c.channels();
    let first = head.iter().position(|h| h == "x").unwrap();
    assert_eq!(head[first..], ch, "channels of {}", path.display());
    let dl = c.side / c.n as f64;
    let mut m = BTreeMap::new();
    for (row, r) in rows.iter().enumerate() {
        let i = r[0] as usize;
        assert_eq!(i, row);
        assert_eq!(r[first].to_bits(), state[2 * i].to_bits(), "x of {i}");
        assert_eq!(
            r[first + 1].to_bits(),
            state[2 * i + 1].to_bits(),
            "U of {i}"
        );
        let mut place = [0; 3];
        for d in 0..c.dim {
            place[d] = (r[1 + d] / dl).round() as usize;
        }
        m.insert(place, r[first..].to_vec());
    }
    assert_eq!(m.len(), c.particles());
    m
}

/// The lattice coordinates of every place, in C order of `(iz, iy, ix)` (x fastest).
fn places(c: &Case) -> Vec<[usize; 3]> {
    let nz = if c.dim == 3 { c.n } else { 1 };
    let mut v = Vec::new();
    for iz in 0..nz {
        for iy in 0..c.n {
            for ix in 0..c.n {
                v.push([ix, iy, iz]);
            }
        }
    }
    v
}

/// An npy file decoded here by NumPy's documented format 1.0: its header text and data.
fn decode_npy(bytes: &[u8]) -> (String, Vec<f64>) {
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00", "magic and version 1.0");
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + len) % 64, 0, "the data is aligned to 64 bytes");
    let header = std::str::from_utf8(&bytes[10..10 + len])
        .unwrap()
        .to_string();
    assert!(header.ends_with('\n'));
    let data = bytes[10 + len..]
        .chunks(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
        .collect();
    (header, data)
}

fn shape_text(c: &Case) -> String {
    let mut dims = vec![c.n.to_string(); c.dim];
    dims.push(c.channels().len().to_string());
    format!("({})", dims.join(", "))
}

#[test]
fn every_format_reads_back_as_the_state_bit_for_bit() {
    for c in [PLAIN_2D, SURFACE_2D, PLAIN_3D, SURFACE_3D] {
        let dir = TempDir::new().unwrap();
        let [csv_run, npy_run, vti_run] = runs(dir.path(), &c);
        let sc = scene::parse(&c.scene("csv"), &[])
            .unwrap()
            .validate()
            .unwrap();
        let (lattice, fluid) = (sc.lattice(), sc.fluid());
        let width = c.channels().len();
        let expected = states(&csv_run, SnapshotFormat::Csv);
        assert_eq!(states(&npy_run, SnapshotFormat::Npy), expected);
        assert_eq!(states(&vti_run, SnapshotFormat::Vti), expected);
        for (&k, y) in &expected {
            let name = format!("snapshots/{k:04}");
            let by_place = csv_by_place(&csv_run.join(format!("{name}.csv")), &c, y);
            for (ext, run) in [("csv", &csv_run), ("npy", &npy_run), ("vti", &vti_run)] {
                let path = run.join(format!("{name}.{ext}"));
                let back = read_snapshot(&path, &lattice, &fluid).unwrap();
                assert_eq!(&back, y, "{c:?}: {} is the state", path.display());
                // Without a scene (`demix reproduce`'s reader): the mass fractions.
                let x: Vec<f64> = y.iter().step_by(2).copied().collect();
                assert_eq!(read_x(&path).unwrap(), x, "{}", path.display());
            }
            // npy: a C-order <f8 array, the lattice's axes slowest first, channels last.
            let (header, data) =
                decode_npy(&std::fs::read(npy_run.join(format!("{name}.npy"))).unwrap());
            assert_eq!(
                header.trim_end(),
                format!(
                    "{{'descr': '<f8', 'fortran_order': False, 'shape': {}, }}",
                    shape_text(&c)
                )
            );
            assert_eq!(data.len(), c.particles() * width);
            for (flat, place) in places(&c).iter().enumerate() {
                let want = &by_place[place];
                for ch in 0..width {
                    assert_eq!(
                        data[flat * width + ch].to_bits(),
                        want[ch].to_bits(),
                        "{c:?} npy {place:?} {ch}"
                    );
                }
            }
            let vti = decode_vti(&vti_run.join(format!("{name}.vti")), &c);
            for (ch, name) in c.channels().iter().enumerate() {
                let values = &vti.arrays[*name];
                for (p, place) in places(&c).iter().enumerate() {
                    assert_eq!(
                        values[p].to_bits(),
                        by_place[place][ch].to_bits(),
                        "{c:?} vti {name} {place:?}"
                    );
                }
            }
        }
        for (ext, run) in [("csv", &csv_run), ("npy", &npy_run), ("vti", &vti_run)] {
            let files: Vec<String> = std::fs::read_dir(run.join("snapshots"))
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .filter(|f| [".csv", ".npy", ".vti"].iter().any(|e| f.ends_with(e)))
                .collect();
            assert_eq!(
                files.len(),
                3,
                "{c:?} {ext}: one file per snapshot: {files:?}"
            );
        }
        let layout: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(npy_run.join("snapshots/fields.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(layout["channels"], serde_json::json!(c.channels()));
        let axes: &[&str] = if c.dim == 3 {
            &["iz", "iy", "ix", "channel"]
        } else {
            &["iy", "ix", "channel"]
        };
        assert_eq!(layout["axes"], serde_json::json!(axes));
        assert_eq!(layout["spacing"], serde_json::json!(c.side / c.n as f64));
    }
}

/// A vti file parsed here: its arrays by name, and its `TimeValue`.
struct Vti {
    arrays: BTreeMap<String, Vec<f64>>,
    time: f64,
}

/// Parses the XML of a vti file with roxmltree (the raw appended data cut off and the
/// elements closed), checks its grid against the case, and decodes each appended array.
fn decode_vti(path: &Path, c: &Case) -> Vti {
    let bytes = std::fs::read(path).unwrap();
    let tag = b"<AppendedData encoding=\"raw\">";
    let at = bytes
        .windows(tag.len())
        .position(|w| w == tag)
        .expect("raw appended data");
    let underscore = at
        + tag.len()
        + bytes[at + tag.len()..]
            .iter()
            .position(|&b| b == b'_')
            .unwrap();
    assert!(bytes[at + tag.len()..underscore]
        .iter()
        .all(|b| b.is_ascii_whitespace()));
    let xml = format!(
        "{}</AppendedData></VTKFile>",
        std::str::from_utf8(&bytes[..underscore]).unwrap()
    );
    let doc = roxmltree::Document::parse(&xml).expect("well-formed XML");
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "VTKFile");
    for (k, v) in [
        ("type", "ImageData"),
        ("byte_order", "LittleEndian"),
        ("header_type", "UInt64"),
        ("version", "1.0"),
    ] {
        assert_eq!(root.attribute(k), Some(v), "VTKFile {k}");
    }
    let el = |name: &str| {
        doc.descendants()
            .find(|n| n.has_tag_name(name))
            .unwrap_or_else(|| panic!("no <{name}>"))
    };
    let m = c.n - 1;
    let extent = format!("0 {m} 0 {m} 0 {}", if c.dim == 3 { m } else { 0 });
    let grid = el("ImageData");
    assert_eq!(grid.attribute("WholeExtent"), Some(extent.as_str()));
    assert_eq!(el("Piece").attribute("Extent"), Some(extent.as_str()));
    let spacing: Vec<f64> = grid
        .attribute("Spacing")
        .unwrap()
        .split(' ')
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(spacing, vec![c.side / c.n as f64; 3]);
    let origin: Vec<f64> = grid
        .attribute("Origin")
        .unwrap()
        .split(' ')
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(origin, vec![0.0; 3]);
    let time_array = el("FieldData")
        .children()
        .find(|n| n.has_tag_name("DataArray"))
        .unwrap();
    assert_eq!(time_array.attribute("Name"), Some("TimeValue"));
    let time = time_array.text().unwrap().trim().parse().unwrap();
    let payload = &bytes[underscore + 1..];
    let points = c.particles();
    let mut arrays = BTreeMap::new();
    let mut end = 0;
    let point_arrays: Vec<_> = el("PointData")
        .children()
        .filter(|n| n.has_tag_name("DataArray"))
        .collect();
    let names: Vec<&str> = point_arrays
        .iter()
        .map(|a| a.attribute("Name").unwrap())
        .collect();
    assert_eq!(names, c.channels());
    for a in point_arrays {
        assert_eq!(a.attribute("type"), Some("Float64"));
        assert_eq!(a.attribute("format"), Some("appended"));
        let offset: usize = a.attribute("offset").unwrap().parse().unwrap();
        let count = u64::from_le_bytes(payload[offset..offset + 8].try_into().unwrap());
        assert_eq!(
            count,
            8 * points as u64,
            "UInt64 byte count of {:?}",
            a.attribute("Name")
        );
        let values = payload[offset + 8..offset + 8 + 8 * points]
            .chunks(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect();
        end = end.max(offset + 8 + 8 * points);
        arrays.insert(a.attribute("Name").unwrap().to_string(), values);
    }
    assert_eq!(&payload[end..], b"\n  </AppendedData>\n</VTKFile>\n");
    Vti { arrays, time }
}

/// The `t` column of a run's trace: the time of each output index.
fn trace_times(run: &Path) -> Vec<f64> {
    let (head, rows) = read_csv(&run.join("trace.csv"));
    let k = head.iter().position(|h| h == "t").unwrap();
    rows.iter().map(|r| r[k]).collect()
}

/// `snapshots.pvd` parsed: `(timestep, file)` of each data set, in order.
fn pvd_entries(run: &Path) -> Vec<(f64, String)> {
    let text = std::fs::read_to_string(run.join("snapshots/snapshots.pvd")).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let root = doc.root_element();
    assert_eq!(root.attribute("type"), Some("Collection"));
    doc.descendants()
        .filter(|n| n.has_tag_name("DataSet"))
        .map(|d| {
            (
                d.attribute("timestep").unwrap().parse().unwrap(),
                d.attribute("file").unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn the_pvd_lists_every_vti_snapshot_at_its_time() {
    for c in [SURFACE_2D, PLAIN_3D] {
        let dir = TempDir::new().unwrap();
        let run = run_scene(dir.path(), "vti", &c.scene("vti"), None);
        let times = trace_times(&run);
        assert_eq!(times, vec![0.0, 50.0, 100.0, 150.0, 200.0]);
        let want: Vec<(f64, String)> = SNAPSHOTS
            .iter()
            .map(|&k| (times[k], format!("{k:04}.vti")))
            .collect();
        assert_eq!(pvd_entries(&run), want);
        for k in SNAPSHOTS {
            let v = decode_vti(&run.join(format!("snapshots/{k:04}.vti")), &c);
            assert_eq!(v.time, times[k], "TimeValue of {k}");
        }
    }
}

/// A python3 that imports NumPy: the first on PATH, or the system's (where `make deps`
/// installs python3-numpy). Missing, the test fails: it must not pass unchecked.
fn python_with_numpy() -> &'static str {
    for py in ["python3", "/usr/bin/python3"] {
        let ok = Command::new(py)
            .args(["-c", "import numpy"])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return py;
        }
    }
    panic!(
        "no python3 with NumPy, which this test needs to load npy snapshots as NumPy users \
         do: run `make deps` (it installs python3-numpy)"
    );
}

/// Loads an npy snapshot with `numpy.load` and its `fields.json`, printing the dtype,
/// shape, channel names, and every element as `index... repr(value)`.
const NUMPY_DUMP: &str = r#"
import json, sys
import numpy
a = numpy.load(sys.argv[1])
fields = json.load(open(sys.argv[2]))
print("dtype", a.dtype.str, "fortran", numpy.isfortran(a))
print("shape", *a.shape)
print("channels", *fields["channels"])
for idx in numpy.ndindex(a.shape):
    print(*idx, repr(float(a[idx])))
"#;

#[test]
fn numpy_loads_npy_snapshots_with_the_documented_shape_and_values() {
    let py = python_with_numpy();
    for c in [SURFACE_2D, PLAIN_3D] {
        let dir = TempDir::new().unwrap();
        let [csv_run, npy_run, _] = runs(dir.path(), &c);
        let y = &states(&npy_run, SnapshotFormat::Npy)[&4];
        let by_place = csv_by_place(&csv_run.join("snapshots/0004.csv"), &c, y);
        let out = Command::new(py)
            .args(["-c", NUMPY_DUMP])
            .arg(npy_run.join("snapshots/0004.npy"))
            .arg(npy_run.join("snapshots/fields.json"))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("dtype <f8 fortran False"));
        let mut shape = vec![c.n.to_string(); c.dim];
        shape.push(c.channels().len().to_string());
        assert_eq!(
            lines.next(),
            Some(format!("shape {}", shape.join(" ")).as_str())
        );
        assert_eq!(
            lines.next(),
            Some(format!("channels {}", c.channels().join(" ")).as_str())
        );
        let mut seen = 0;
        for line in lines {
            let f: Vec<&str> = line.split(' ').collect();
            let idx: Vec<usize> = f[..f.len() - 1]
                .iter()
                .map(|v| v.parse().unwrap())
                .collect();
            // a[iy, ix, c] in 2D, a[iz, iy, ix, c] in 3D.
            let (place, ch) = match idx[..] {
                [iy, ix, ch] => ([ix, iy, 0], ch),
                [iz, iy, ix, ch] => ([ix, iy, iz], ch),
                _ => panic!("index {idx:?}"),
            };
            let value: f64 = f[f.len() - 1].parse().unwrap();
            assert_eq!(
                value.to_bits(),
                by_place[&place][ch].to_bits(),
                "{c:?} a{idx:?}"
            );
            seen += 1;
        }
        assert_eq!(seen, c.particles() * c.channels().len());
    }
}

/// A run's trace without its timing columns, and its CSV snapshots, byte for byte.
fn outputs_without_timing(run: &Path) -> (Vec<String>, BTreeMap<String, Vec<u8>>) {
    let text = std::fs::read_to_string(run.join("trace.csv")).unwrap();
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..head.len())
        .filter(|&k| head[k] != "cpu_s" && head[k] != "wall_s")
        .collect();
    let trace = text
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&k| f[k]).collect::<Vec<_>>().join(",")
        })
        .collect();
    let snaps = std::fs::read_dir(run.join("snapshots"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    (trace, snaps)
}

#[test]
fn init_from_an_npy_or_vti_snapshot_reproduces_the_run_from_the_csv_one() {
    let c = SURFACE_2D;
    let dir = TempDir::new().unwrap();
    let [csv_run, npy_run, vti_run] = runs(dir.path(), &c);
    let next = c.scene("csv");
    let from = |name: &str, run: &Path, ext: &str| {
        let snap = run.join(format!("snapshots/0004.{ext}"));
        outputs_without_timing(&run_scene(dir.path(), name, &next, Some(&snap)))
    };
    let reference = from("from_csv", &csv_run, "csv");
    assert_eq!(reference.1.len(), 3);
    assert_eq!(from("from_npy", &npy_run, "npy"), reference);
    assert_eq!(from("from_vti", &vti_run, "vti"), reference);
    // Not the scene's own start: the runs did continue from the snapshot.
    assert_ne!(reference, outputs_without_timing(&csv_run));
}

#[test]
fn analyze_reads_every_format_alike_and_refuses_two_binaries_for_one_output() {
    let c = SURFACE_2D;
    let dir = TempDir::new().unwrap();
    let runs = runs(dir.path(), &c);
    let mut results = Vec::new();
    for run in &runs {
        assert_ok(&demix(&[Path::new("analyze"), run]));
        results.push(
            ["structure.csv", "domains.csv"]
                .map(|f| std::fs::read(run.join("analysis").join(f)).unwrap()),
        );
    }
    assert_eq!(results[1], results[0], "npy as csv");
    assert_eq!(results[2], results[0], "vti as csv");
    let npy_run = &runs[1];
    // A CSV beside an npy snapshot of the same output: the binary is read.
    std::fs::write(npy_run.join("snapshots/0002.csv"), "not a snapshot\n").unwrap();
    assert_ok(&demix(&[
        Path::new("analyze"),
        npy_run,
        Path::new("--force"),
    ]));
    assert_eq!(
        std::fs::read(npy_run.join("analysis/domains.csv")).unwrap(),
        results[0][1]
    );
    // An npy and a vti of one output: which is the run's cannot be told.
    std::fs::copy(
        runs[2].join("snapshots/0002.vti"),
        npy_run.join("snapshots/0002.vti"),
    )
    .unwrap();
    let o = demix(&[Path::new("analyze"), npy_run, Path::new("--force")]);
    assert_exit2(
        &o,
        &["output 2 has two binary snapshots", "0002.npy", "0002.vti"],
    );
}

/// The resume test's RK4 run (48 x 48 to t = 40000 in 40 outputs, snapshots every 10),
/// writing vti, with a checkpoint every 7 outputs: a kill can leave a snapshot written
/// after the last checkpoint, which the resumed run writes again.
const LONG_VTI: &[&str] = &[
    "e3",
    "--set",
    "solver.method=rk4",
    "--set",
    "solver.dt=10",
    "--set",
    "run.t_end=40000",
    "--set",
    "run.outputs=40",
    "--set",
    "run.spacing=linear",
    "--set",
    "run.snapshots=5",
    "--set",
    "run.checkpoint_outputs=7",
    "--set",
    "run.snapshot_format=vti",
    "--set",
    "lattice.particles_per_side=48",
    "--set",
    "lattice.box=270",
    "--quiet",
];

fn trace_rows(out: &Path) -> usize {
    std::fs::read_to_string(out.join("trace.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

#[test]
fn a_killed_and_resumed_vti_run_keeps_every_pvd_entry() {
    let dir = TempDir::new().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let run = |out: &Path| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_demix"));
        cmd.arg("run").args(LONG_VTI).arg("--out").arg(out);
        cmd
    };
    assert_ok(&run(&a).output().unwrap());
    let mut child = run(&b).stderr(std::process::Stdio::null()).spawn().unwrap();
    let t0 = std::time::Instant::now();
    while trace_rows(&b) < 13 {
        assert!(
            t0.elapsed().as_secs() < 120,
            "the run did not reach 13 outputs"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child.kill().unwrap(); // SIGKILL: no checkpoint on the way out
    child.wait().unwrap();
    assert!(trace_rows(&b) < 41, "killed before the end");
    assert_ok(&demix(&[Path::new("resume"), &b, Path::new("--quiet")]));
    let times = trace_times(&a);
    let want: Vec<(f64, String)> = [0, 10, 20, 30, 40]
        .iter()
        .map(|&k| (times[k], format!("{k:04}.vti")))
        .collect();
    assert_eq!(pvd_entries(&a), want);
    assert_eq!(pvd_entries(&b), want, "the resumed run's index");
    for k in [0, 10, 20, 30, 40] {
        let name = format!("snapshots/{k:04}.vti");
        assert_eq!(
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(b.join(&name)).unwrap(),
            "{name}"
        );
    }
}

#[test]
fn auto_writes_csv_up_to_128_squared_and_npy_beyond() {
    let resolved = |dim: usize, n: usize, format: Option<&str>| {
        let mut sets = vec![
            format!("lattice.dim={dim}"),
            format!("lattice.particles_per_side={n}"),
        ];
        if let Some(f) = format {
            sets.push(format!("run.snapshot_format={f}"));
        }
        // A scene file from before the field: no `run.snapshot_format`.
        let text = r#"{ "name": "old", "initial": { "temperature": 0.6 } }"#;
        scene::parse(text, &sets)
            .unwrap()
            .validate()
            .unwrap()
            .scene()
            .run
            .snapshot_format
    };
    assert_eq!(AUTO_CSV_MAX_PARTICLES, 128 * 128);
    assert_eq!(resolved(2, 128, None), SnapshotFormat::Csv);
    assert_eq!(resolved(2, 129, None), SnapshotFormat::Npy);
    assert_eq!(resolved(3, 25, None), SnapshotFormat::Csv);
    assert_eq!(resolved(3, 26, None), SnapshotFormat::Npy);
    assert_eq!(resolved(2, 128, Some("auto")), SnapshotFormat::Csv);
    assert_eq!(resolved(2, 256, Some("csv")), SnapshotFormat::Csv);
    assert_eq!(resolved(2, 16, Some("vti")), SnapshotFormat::Vti);
    assert_eq!(resolved(2, 16, Some("npy")), SnapshotFormat::Npy);
    for (name, text) in scene::BUILTIN_SCENES {
        let sc = scene::parse(text, &[]).unwrap().validate().unwrap();
        let l = &sc.scene().lattice;
        let want = if l.particles_per_side.pow(l.dim as u32) <= 16_384 {
            SnapshotFormat::Csv
        } else {
            SnapshotFormat::Npy
        };
        assert_eq!(sc.scene().run.snapshot_format, want, "{name}");
    }
}

#[test]
fn an_unknown_snapshot_format_is_refused_by_name() {
    let o = demix(&["check", "quickstart", "--set", "run.snapshot_format=hdf5"]);
    assert_exit2(
        &o,
        &[
            "`run.snapshot_format`",
            "hdf5",
            "`csv`",
            "`npy`",
            "`vti`",
            "`auto`",
        ],
    );
}

/// A copy of `src` named `name` in `dir` with `edit` applied to its bytes.
fn spoiled(dir: &Path, src: &Path, name: &str, edit: impl Fn(&mut Vec<u8>)) -> PathBuf {
    let mut bytes = std::fs::read(src).unwrap();
    edit(&mut bytes);
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn replace(bytes: &mut [u8], from: &str, to: &str) {
    assert_eq!(from.len(), to.len(), "same length keeps the offsets");
    let at = bytes
        .windows(from.len())
        .position(|w| w == from.as_bytes())
        .unwrap();
    bytes[at..at + from.len()].copy_from_slice(to.as_bytes());
}

#[test]
fn bad_binary_snapshots_are_refused_with_the_file_and_the_fault() {
    let c = SURFACE_2D;
    let dir = TempDir::new().unwrap();
    let [_, npy_run, vti_run] = runs(dir.path(), &c);
    let npy = npy_run.join("snapshots/0004.npy");
    let vti = vti_run.join("snapshots/0004.vti");
    let scene_path = dir.path().join("next.json");
    std::fs::write(&scene_path, c.scene("csv")).unwrap();
    let init = |bad: &Path| {
        let out = dir.path().join(format!(
            "out_{}",
            bad.file_name().unwrap().to_string_lossy()
        ));
        let o = demix(&[
            Path::new("run"),
            &scene_path,
            Path::new("--quiet"),
            Path::new("--out"),
            &out,
            Path::new("--init"),
            bad,
        ]);
        assert!(!out.exists(), "a refused run created its output dir");
        o
    };
    let data = 8 * c.particles() * c.channels().len();
    let truncated = spoiled(dir.path(), &npy, "truncated.npy", |b| {
        b.truncate(b.len() - 100)
    });
    assert_exit2(
        &init(&truncated),
        &[
            "reading snapshot",
            "truncated.npy",
            &format!(
                "truncated: {} bytes of data where its header declares {data}",
                data - 100
            ),
        ],
    );
    let padded = spoiled(dir.path(), &npy, "padded.npy", |b| b.extend([0; 8]));
    assert_exit2(
        &init(&padded),
        &[
            "padded.npy",
            &format!("8 bytes after the {data} bytes of data"),
        ],
    );
    let f4 = spoiled(dir.path(), &npy, "f4.npy", |b| replace(b, "'<f8'", "'<f4'"));
    assert_exit2(
        &init(&f4),
        &["f4.npy", "bad npy header: 'descr' is '<f4'; allowed: '<f8'"],
    );
    let fortran = spoiled(dir.path(), &npy, "fortran.npy", |b| {
        replace(b, "False", "True ")
    });
    assert_exit2(&init(&fortran), &["fortran.npy", "'fortran_order' is True"]);
    let not_npy = spoiled(dir.path(), &npy, "text.npy", |b| {
        *b = b"x,U\n0.5,1\n".to_vec()
    });
    assert_exit2(
        &init(&not_npy),
        &["text.npy", "does not start with \\x93NUMPY"],
    );
    let other = spoiled(dir.path(), &npy, "shape.npy", |b| {
        replace(b, "(12, 12, 5)", "(12, 10, 6)")
    });
    assert_exit2(
        &init(&other),
        &[
            "shape.npy",
            "its shape is (12, 10, 6), but this scene's lattice needs (12, 12, C)",
        ],
    );
    let cut = spoiled(dir.path(), &vti, "cut.vti", |b| b.truncate(b.len() - 1000));
    assert_exit2(&init(&cut), &["cut.vti", "truncated:"]);
    let spacing = spoiled(dir.path(), &vti, "spacing.vti", |b| {
        replace(b, "Spacing=\"5.625 5.625", "Spacing=\"5.626 5.626")
    });
    assert_exit2(
        &init(&spacing),
        &[
            "spacing.vti",
            "its Spacing is 5.626 5.626 5.625, but this scene's lattice has 5.625",
        ],
    );
    let renamed = spoiled(dir.path(), &vti, "renamed.vti", |b| {
        replace(b, "Name=\"T\"", "Name=\"t\"")
    });
    assert_exit2(&init(&renamed), &["renamed.vti", "no point-data array `T`"]);
    let hot = spoiled(dir.path(), &npy, "hot.npy", |b| {
        // Particle 5's T (channel 2) doubled: no longer T(x, U).
        let at = b.len() - 8 * c.particles() * 5 + 8 * (5 * 5 + 2);
        let t = f64::from_le_bytes(b[at..at + 8].try_into().unwrap());
        b[at..at + 8].copy_from_slice(&(2.0 * t).to_le_bytes());
    });
    assert_exit2(
        &init(&hot),
        &["hot.npy", "particle 5 has T = ", "with this scene's fluid"],
    );
    let txt = spoiled(dir.path(), &npy, "snapshot.txt", |_| {});
    assert_exit2(
        &init(&txt),
        &[
            "snapshot.txt",
            "allowed: a name ending in .csv, .npy or .vti",
        ],
    );
}
