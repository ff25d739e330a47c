//! Snapshot formats: the size of one snapshot in CSV, npy and vti, and the wall time to
//! write it (fields computed, encoded, synced and renamed) and to read it back with its
//! checks, on the initial states of shipped scenes from 64 x 64 to 64^3. What
//! `run.snapshot_format = auto`'s switch from CSV to npy rests on.
//!
//! `cargo bench --bench snapshots -- [--out DIR] [SCENE...]`. Prints a markdown table and,
//! with `--out`, writes it with the command that made it to `DIR/formats.md` (the committed
//! report under docs/snapshots). A benchmark, not a test: sizes are exact, times are this
//! machine's, the shortest of a few repeats.

use demix::io::snapshot::{read_snapshot, write_snapshot, Format};
use demix::scene;
use std::fmt::Write as _;
use std::time::Instant;

/// Repeats of each measurement; the shortest is reported.
const REPEATS: usize = 3;

/// The scenes measured by default: 64 x 64 and 128 x 128 (the largest of Table I, where
/// `auto` still writes CSV), 256 x 256 and 64^3 (the scaling targets, where it writes npy).
const SCENES: [&str; 4] = ["quickstart", "e4", "coarsening_256", "coarsening_64cube"];

/// The shortest wall time of `f` over [`REPEATS`] calls, in seconds.
fn shortest(mut f: impl FnMut()) -> f64 {
    (0..REPEATS)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// One format's snapshot of a scene.
struct Row {
    format: Format,
    bytes: u64,
    write_s: f64,
    read_s: f64,
}

/// One scene's snapshot in every format.
struct Measured {
    lattice: String,
    particles: usize,
    channels: usize,
    rows: Vec<Row>,
}

/// Writes and reads one scene's initial state in every format.
fn measure(name: &str) -> Measured {
    let sc = scene::parse(&scene::load_text(name).expect("scene"), &[])
        .expect("scene parses")
        .validate()
        .expect("scene valid");
    let model = sc.model();
    let y = sc.initial_state();
    let l = sc.lattice();
    let lattice = if l.dim == 3 {
        format!("{0}x{0}x{0}", l.n)
    } else {
        format!("{0}x{0}", l.n)
    };
    let channels = if model.terms().surface_tension { 5 } else { 4 };
    let dir = tempfile::TempDir::new().expect("temporary directory");
    let mut rows = Vec::new();
    for format in Format::ALL {
        let mut path = None;
        let write = shortest(|| {
            let p = write_snapshot(dir.path(), 0, format, &model, &y, sc.output_times())
                .expect("writing a snapshot");
            path = Some(p);
        });
        let path = path.expect("written");
        let bytes = std::fs::metadata(&path).expect("the snapshot").len();
        let read = shortest(|| {
            let back = read_snapshot(&path, &l, &sc.fluid()).expect("reading it back");
            assert_eq!(back[..], y[..model.state_len()], "read back exactly");
        });
        eprintln!("{name} {}: {bytes} bytes", format.extension());
        rows.push(Row {
            format,
            bytes,
            write_s: write,
            read_s: read,
        });
    }
    Measured {
        lattice,
        particles: model.particles(),
        channels,
        rows,
    }
}

fn main() {
    let mut args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let command = format!("cargo bench --bench snapshots -- {}", args.join(" "));
    let out = args.iter().position(|a| a == "--out").map(|k| {
        let dir = args.get(k + 1).cloned().expect("--out DIR");
        args.drain(k..k + 2);
        dir
    });
    let names: Vec<String> = if args.is_empty() {
        SCENES.iter().map(|s| s.to_string()).collect()
    } else {
        args
    };
    let load = demix::bench::load_average();
    let mut md = format!(
        "# Snapshot formats\n\nWritten by `{}`: one snapshot of each scene's initial state in each format. Bytes are the file's size; write is the wall time of `write_snapshot` (the fields computed, encoded, written, synced and renamed), read that of `read_snapshot` with its checks, each the shortest of {REPEATS}. One-minute load average at the start: {} (2 cores).\n\n",
        command.trim_end(),
        load.map_or("unknown".into(), |l| format!("{l:.1}"))
    );
    md.push_str("| scene | lattice | particles | channels | format | bytes | bytes per particle | write ms | read ms |\n|---|---|---|---|---|---|---|---|---|\n");
    let mut summary = String::new();
    for name in &names {
        let Measured {
            lattice,
            particles,
            channels,
            rows,
        } = measure(name);
        for Row {
            format,
            bytes,
            write_s: write,
            read_s: read,
        } in &rows
        {
            writeln!(
                md,
                "| {name} | {lattice} | {particles} | {channels} | {} | {bytes} | {:.1} | {:.1} | {:.1} |",
                format.extension(),
                *bytes as f64 / particles as f64,
                write * 1e3,
                read * 1e3
            )
            .expect("a String");
        }
        let of = |f: Format| rows.iter().find(|r| r.format == f).expect("every format");
        let (csv, npy) = (of(Format::Csv), of(Format::Npy));
        writeln!(
            summary,
            "- {name} ({lattice}, {particles} particles): CSV {:.2} MB, npy {:.2} MB ({:.1} times smaller); CSV written in {:.1} times npy's time and read in {:.1} times npy's.",
            csv.bytes as f64 / 1e6,
            npy.bytes as f64 / 1e6,
            csv.bytes as f64 / npy.bytes as f64,
            csv.write_s / npy.write_s,
            csv.read_s / npy.read_s
        )
        .expect("a String");
    }
    md.push('\n');
    md.push_str(&summary);
    print!("{md}");
    if let Some(dir) = out {
        let path = std::path::Path::new(&dir).join("formats.md");
        std::fs::create_dir_all(&dir).expect("creating the report's directory");
        demix::io::atomic::write_atomic(&path, md.as_bytes()).expect("writing the report");
        eprintln!("wrote {}", path.display());
    }
}
