//! `demix run` with CVODE and `gmres_fft` under `mpiexec -n N`: on 1, 2 and 3 ranks (2D
//! slabs), and on 4 ranks in 3D (2 x 2 pencils, the preconditioner's two transposes each
//! within a group of ranks), the run follows the serial run within its tolerance (state within 1e-8 relative at rtol
//! 1e-10, the same steps, GMRES iterations per step within one), its observables (reduced
//! over the ranks) and snapshot (gathered on rank 0) follow the serial ones, and its
//! summary reports what each rank sent.

use crate::common::mpi::mpiexec;
use std::path::Path;
use std::process::Command;

/// 17 x 17 (3 does not divide it) with surface tension, CVODE `gmres_fft` at rtol 1e-10.
const SCENE: &[&str] = &[
    "e3",
    "--set",
    "lattice.particles_per_side=17",
    "--set",
    "lattice.box=95.625",
    "--set",
    "surface_tension=1",
    "--set",
    "solver.linear=gmres_fft",
    "--set",
    "solver.rtol=1e-10",
    "--set",
    "run.t_end=20000",
    "--set",
    "run.outputs=4",
    "--set",
    "run.snapshots=1",
];

/// 7^3 with surface tension, CVODE `gmres_fft` at rtol 1e-10: 2 x 2 pencils on 4 ranks.
const PENCILS: &[&str] = &[
    "coarsening_64cube",
    "--set",
    "lattice.particles_per_side=7",
    "--set",
    "lattice.box=39.375",
    "--set",
    "solver.method=cvode",
    "--set",
    "solver.linear=gmres_fft",
    "--set",
    "solver.rtol=1e-10",
    "--set",
    "run.t_end=2000",
    "--set",
    "run.outputs=4",
    "--set",
    "run.spacing=linear",
    "--set",
    "run.snapshots=1",
];

fn demix() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_demix"))
}

/// The run of `scene` into `out`: serial (`ranks` = 0) or on `ranks` ranks of one thread
/// each.
fn run(scene: &[&str], ranks: usize, out: &Path) {
    let mut c = if ranks == 0 {
        Command::new(demix())
    } else {
        let mut c = mpiexec(ranks, demix());
        c.env("RAYON_NUM_THREADS", "1");
        c
    };
    let o = c
        .arg("run")
        .args(scene)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{ranks} ranks: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The largest difference of the checkpoints' states, relative to the largest magnitude
/// of the same kind of unknown (x or U).
fn state_difference(a: &Path, b: &Path) -> f64 {
    let y = |p: &Path| -> Vec<f64> {
        crate::resume::checkpoint_json(p)["y"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (ya, yb) = (y(a), y(b));
    assert_eq!(ya.len(), yb.len());
    let mut worst = 0.0f64;
    for parity in 0..2 {
        let scale = ya
            .iter()
            .skip(parity)
            .step_by(2)
            .fold(0.0f64, |m, v| m.max(v.abs()));
        for k in (parity..ya.len()).step_by(2) {
            worst = worst.max((ya[k] - yb[k]).abs() / scale);
        }
    }
    worst
}

/// Column `name` of `trace.csv` in `out`, per output.
fn trace_column(out: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = head
        .iter()
        .position(|h| *h == name)
        .expect("a trace column");
    lines
        .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
        .collect()
}

/// The snapshot `snapshots/0004.csv` of `out`: its rows of numbers.
fn snapshot_rows(out: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(out.join("snapshots/0004.csv")).unwrap();
    text.lines()
        .filter_map(|l| l.split(',').map(|v| v.trim().parse().ok()).collect())
        .collect()
}

#[test]
fn gmres_fft_on_1_2_and_3_ranks_follows_the_serial_run() {
    follows_the_serial_run(SCENE, 17 * 17, &[1, 2, 3], [1, 0]);
}

#[test]
fn gmres_fft_on_2_by_2_pencils_follows_the_serial_run() {
    follows_the_serial_run(PENCILS, 7 * 7 * 7, &[4], [2, 2]);
}

/// `scene` of `particles` on each of `counts` ranks against its serial run; the cut of
/// `grid[0] x grid[1]` ranks (`[1, 0]`: slabs of every count).
fn follows_the_serial_run(scene: &[&str], particles: usize, counts: &[usize], grid: [usize; 2]) {
    let dir = tempfile::TempDir::new().unwrap();
    let serial = dir.path().join("serial");
    run(scene, 0, &serial);
    let s = json(&serial.join("summary.json"));
    assert!(
        s.get("distributed").is_none(),
        "a serial run has no ranks' report"
    );
    let stat = |v: &serde_json::Value, k: &str| v["solver"]["statistics"][k].as_f64().unwrap();
    let per_step = |v: &serde_json::Value| stat(v, "lin_iters") / stat(v, "steps");
    for &ranks in counts {
        let out = dir.path().join(format!("ranks-{ranks}"));
        run(scene, ranks, &out);
        let d = json(&out.join("summary.json"));
        assert_eq!(d["ranks"], ranks);
        let want = if grid[1] == 0 { [1, ranks] } else { grid };
        assert_eq!(d["distributed"]["grid"], serde_json::json!(want));
        let diff = state_difference(&serial, &out);
        assert!(diff < 1e-8, "{ranks} ranks: state differs by {diff:e}");
        // The observables at every output, from the slabs, and the last snapshot's
        // fields (mu_hat with surface tension), gathered from the slabs.
        for name in [
            "entropy",
            "energy",
            "mass_a",
            "T_max",
            "x_max",
            "surface_energy",
        ] {
            let (a, b) = (trace_column(&serial, name), trace_column(&out, name));
            assert_eq!(a.len(), 5, "{name}");
            assert_eq!(a.len(), b.len(), "{name}");
            for (x, y) in a.iter().zip(&b) {
                assert!(
                    (x - y).abs() <= 1e-8 * x.abs().max(1e-12),
                    "{name}: {x} {y}"
                );
            }
        }
        let (sa, sb) = (snapshot_rows(&serial), snapshot_rows(&out));
        assert_eq!(sa.len(), particles);
        assert_eq!(sa.len(), sb.len());
        // Per column, relative to its largest magnitude (mu_hat has zeros).
        for c in 0..sa[0].len() {
            let scale = sa.iter().fold(0.0f64, |m, r| m.max(r[c].abs()));
            for (ra, rb) in sa.iter().zip(&sb) {
                assert_eq!(ra.len(), rb.len());
                let (x, y) = (ra[c], rb[c]);
                assert!((x - y).abs() <= 1e-7 * scale, "column {c}: {ra:?} {rb:?}");
            }
        }
        let (ns, nd) = (stat(&s, "steps"), stat(&d, "steps"));
        assert!(
            (ns - nd).abs() <= 1.0 + 0.01 * ns,
            "steps {ns} serial, {nd} on {ranks}"
        );
        let (gs, gd) = (per_step(&s), per_step(&d));
        assert!(
            (gs - gd).abs() <= 1.0,
            "GMRES iterations per step {gs} serial, {gd} on {ranks}"
        );
        // Every rank reports; halos always move (to itself on one rank), transposes
        // only between ranks.
        let per_rank = d["distributed"]["per_rank"].as_array().unwrap();
        assert_eq!(per_rank.len(), ranks);
        for r in per_rank {
            let t = &r["traffic"];
            assert!(t["halo_values"].as_u64().unwrap() > 0);
            assert_eq!(t["transpose_values"].as_u64().unwrap() > 0, ranks > 1);
            assert!(r["peak_bytes"].as_f64().unwrap() > 0.0);
        }
        assert!(d["distributed"]["halo_layers"].as_u64().unwrap() >= 2);
    }
}
