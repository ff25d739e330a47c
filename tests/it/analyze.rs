//! `demix analyze` end to end: a small real run, its analysis files against the library's
//! structure factor of the same snapshots, and every bad run directory refused by name.

use demix::io::snapshot::read_snapshot;
use demix::physics::structure::structure_factor;
use demix::scene;
use std::path::Path;
use std::process::{Command, Output};

fn demix<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_demix"))
        .args(args)
        .output()
        .expect("demix runs")
}

/// The quickstart on 16 x 16 to t = 2000 with 3 snapshots, into `dir`.
fn small_run(dir: &Path, snapshots: usize) {
    let out = demix(&[
        "run",
        "quickstart",
        "--set",
        "lattice.particles_per_side=16",
        "--set",
        "lattice.box=90",
        "--set",
        "run.t_end=2000",
        "--set",
        &format!("run.snapshots={snapshots}"),
        "--quiet",
        "--out",
        dir.to_str().expect("utf-8 temp path"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn rows(path: &Path) -> Vec<Vec<String>> {
    let mut rdr = csv::Reader::from_path(path).expect("csv");
    rdr.records()
        .map(|r| r.expect("row").iter().map(String::from).collect())
        .collect()
}

fn num(s: &str) -> f64 {
    s.parse().expect("a number")
}

#[test]
fn analysis_files_match_the_library_on_the_same_snapshots() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let run = tmp.path().join("run");
    small_run(&run, 3);
    let out = demix(&[Path::new("analyze"), &run]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let analysis = run.join("analysis");
    for f in ["structure.csv", "domains.csv", "domains.png"] {
        assert!(analysis.join(f).is_file(), "{f} written");
    }
    // stdout is domains.csv.
    let domains_text = std::fs::read_to_string(analysis.join("domains.csv")).expect("domains");
    assert_eq!(String::from_utf8_lossy(&out.stdout), domains_text);

    let sc = scene::parse(
        &std::fs::read_to_string(run.join("scene.json")).expect("scene"),
        &[],
    )
    .expect("parses")
    .validate()
    .expect("valid");
    let (lat, fl) = (sc.lattice(), sc.fluid());
    // Outputs 0, 25, 50 at t = 0, 1000, 2000 (50 linear outputs to 2000).
    let snaps = sc.snapshot_indices();
    assert_eq!(snaps, vec![0, 25, 50]);
    let domains = rows(&analysis.join("domains.csv"));
    let structure = rows(&analysis.join("structure.csv"));
    assert_eq!(domains.len(), 3);
    let mut used = 0;
    for (row, &k) in domains.iter().zip(&snaps) {
        let t = if k == 0 {
            0.0
        } else {
            sc.output_times()[k - 1]
        };
        assert_eq!(num(&row[0]), t, "time of output {k}");
        let y = read_snapshot(
            &run.join("snapshots").join(format!("{k:04}.csv")),
            &lat,
            &fl,
        )
        .expect("snapshot");
        let x: Vec<f64> = y.iter().step_by(2).copied().collect();
        let sf = structure_factor(&lat, &x);
        let m = sf.moments.expect("a noisy field has moments");
        // Round-trip numbers: equal to the bit.
        assert_eq!(num(&row[1]), m.k1);
        assert_eq!(num(&row[2]), m.k2);
        assert_eq!(num(&row[3]), m.l1());
        assert_eq!(num(&row[4]), m.l2());
        assert!(m.l1() > 0.0 && m.l1() < 90.0);
        for sh in &sf.shells {
            let r = &structure[used];
            used += 1;
            assert_eq!(num(&r[0]), t);
            assert_eq!(num(&r[1]), sh.k);
            assert_eq!(num(&r[2]), sh.s);
            assert_eq!(r[3].parse::<usize>().expect("count"), sh.count);
        }
    }
    assert_eq!(used, structure.len(), "no extra rows");

    // The run wrote the same observables as it went: at each snapshot time its own
    // structure.csv block and the trace's coarsening columns equal the analysis of the
    // snapshot, bit for bit; and it wrote a block for every output, not only snapshots.
    let own = rows(&run.join("structure.csv"));
    let trace = csv::Reader::from_path(run.join("trace.csv"))
        .expect("trace")
        .headers()
        .expect("header")
        .clone();
    let col = |name: &str| trace.iter().position(|h| h == name).expect(name);
    let trace_rows = rows(&run.join("trace.csv"));
    assert_eq!(trace_rows.len(), sc.output_times().len() + 1);
    let mut own_times: Vec<f64> = own.iter().map(|r| num(&r[0])).collect();
    own_times.dedup();
    let trace_times: Vec<f64> = trace_rows.iter().map(|r| num(&r[0])).collect();
    assert_eq!(own_times, trace_times, "one block per output");
    for (row, &k) in domains.iter().zip(&snaps) {
        let t = num(&row[0]);
        let block: Vec<&Vec<String>> = own.iter().filter(|r| num(&r[0]) == t).collect();
        let mine: Vec<&Vec<String>> = structure.iter().filter(|r| num(&r[0]) == t).collect();
        assert_eq!(block, mine, "structure at output {k}");
        let tr = &trace_rows[k];
        for (c, name) in ["k1", "k2", "L1", "L2", "interface_density", "domains"]
            .iter()
            .enumerate()
        {
            assert_eq!(tr[col(name)], row[c + 1], "{name} at output {k}");
        }
    }
    // Demixing grows the domains.
    assert!(num(&domains[2][3]) > num(&domains[0][3]), "{domains:?}");

    // A second analysis is refused, naming the file; --force replaces it.
    let again = demix(&[Path::new("analyze"), &run]);
    assert_eq!(again.status.code(), Some(2));
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("structure.csv") && err.contains("--force"),
        "{err}"
    );
    std::fs::write(analysis.join("domains.csv"), "stale").expect("write");
    let forced = demix(&[Path::new("analyze"), &run, Path::new("--force")]);
    assert!(forced.status.success());
    assert_eq!(
        std::fs::read_to_string(analysis.join("domains.csv")).expect("domains"),
        domains_text
    );
}

fn assert_refused(dir: &Path, says: &str) {
    let out = demix(&[Path::new("analyze"), dir]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "exit status for {}",
        dir.display()
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&dir.display().to_string()),
        "names the path: {err}"
    );
    assert!(err.contains(says), "says {says:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_run_directories_are_refused_by_name() {
    let tmp = tempfile::tempdir().expect("tempdir");
    assert_refused(&tmp.path().join("missing"), "not a run directory");
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).expect("mkdir");
    assert_refused(&empty, "no readable scene.json");
    let file = tmp.path().join("a-file");
    std::fs::write(&file, "x").expect("write");
    assert_refused(&file, "not a run directory");

    // A run without snapshots.
    let bare = tmp.path().join("bare");
    small_run(&bare, 0);
    assert_refused(&bare, "holds no snapshot");

    // A snapshot the trace has no row for.
    let run = tmp.path().join("run");
    small_run(&run, 2);
    std::fs::copy(
        run.join("snapshots").join("0050.csv"),
        run.join("snapshots").join("0099.csv"),
    )
    .expect("copy");
    assert_refused(&run, "no time for it");
    std::fs::remove_file(run.join("snapshots").join("0099.csv")).expect("rm");

    // A scene.json that is not a scene.
    std::fs::write(run.join("scene.json"), "{\"lattice\": 3}").expect("write");
    assert_refused(&run, "not a valid scene");
    assert!(!run.join("analysis").exists(), "nothing written");
}
