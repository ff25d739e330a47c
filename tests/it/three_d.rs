//! 3D end to end: the 80-neighbour Lucy lattice, CVODE (GMRES/FFT by `auto`) against RK4,
//! the invariants, 3D snapshots as CSV and the mid-plane picture, and `--init` from a 3D
//! snapshot.

use crate::common::{integrate, linspace, scene};
use demix::app::run::{run, RunOptions, Stepper};
use demix::io::snapshot::read_snapshot;
use demix::scene::LinearSpec;

/// 10^3 particles, spacing 5.625 as in the paper's lattices, q = 0.5, quenched to T = 0.6.
const THREE_D: [&str; 5] = [
    "lattice.dim=3",
    "lattice.particles_per_side=10",
    "lattice.box=56.25",
    "surface_tension=0.5",
    "run.t_end=3000",
];

#[test]
fn cvode_with_the_fft_preconditioner_agrees_with_rk4_in_3d() {
    let mut o = THREE_D.to_vec();
    o.extend(["solver.rtol=1e-9", "solver.atol=1e-12"]);
    let sc = scene(&o);
    assert_eq!(sc.scene().solver.linear, LinearSpec::GmresFft);
    let model = sc.model();
    assert_eq!(model.graph().per(), 80);
    let y0 = sc.initial_state();
    let mut y_cv = y0.clone();
    let mut st = Stepper::new(&sc, &model, &y_cv, 0.0).unwrap();
    st.advance(&model, &mut y_cv, 0.0, 3000.0).unwrap();
    let dt = 0.5 * demix::app::studies::study::rk4_dt_max(&sc).unwrap();
    let mut y_rk = y0.clone();
    let obs = integrate(&model, &mut y_rk, dt, &linspace(3000.0, 10));
    let dx = y_cv
        .iter()
        .zip(&y_rk)
        .step_by(2)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(dx < 1e-6, "max |x_cvode - x_rk4| = {dx}");
    // RK4's own record of the laws in 3D: E (with E_st) to its dt^4 error, mass exactly
    // up to round-off, entropy rising.
    let (e0, m0) = (obs[0].energy, obs[0].mass_a);
    for w in obs.windows(2) {
        assert!(w[1].entropy >= w[0].entropy - 1e-12 * w[0].entropy.abs());
    }
    let last = obs.last().unwrap();
    assert!(
        (last.energy - e0).abs() < 1e-9 * e0.abs(),
        "energy {e0} -> {}",
        last.energy
    );
    assert!(
        (last.mass_a - m0).abs() < 1e-12 * m0,
        "mass {m0} -> {}",
        last.mass_a
    );
}

#[test]
fn a_3d_run_writes_snapshots_and_mid_plane_pictures_and_restarts_from_them() {
    let mut o = THREE_D.to_vec();
    o.extend(["run.outputs=4", "run.snapshots=2"]);
    let sc = scene(&o);
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("run");
    let opts = RunOptions {
        out: out.clone(),
        quiet: true,
        ..Default::default()
    };
    let model = sc.model();
    run(sc.clone(), &opts).unwrap();
    let snaps = out.join("snapshots");
    let last = std::fs::read_dir(&snaps)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .max()
        .expect("a snapshot CSV");
    // One row per particle, with the three coordinates spanning the box.
    let mut r = csv::Reader::from_path(&last).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    for c in ["px", "py", "pz", "x", "U", "T"] {
        assert!(h.iter().any(|k| k == c), "column {c} in {h:?}");
    }
    let pz = h.iter().position(|k| k == "pz").unwrap();
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    assert_eq!(rows.len(), 1000);
    let zmax = rows
        .iter()
        .map(|r| r[pz].parse::<f64>().unwrap())
        .fold(0.0, f64::max);
    assert!((zmax - 9.0 * 5.625).abs() < 1e-12, "z reaches {zmax}");
    // The picture is the mid-plane slice, enlarged to at least 256 pixels.
    let png_path = last.with_extension("png");
    let dec = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&png_path).unwrap(),
    ));
    let reader = dec.read_info().unwrap();
    let info = reader.info();
    // With its caption above and its colour scale right of it.
    assert_eq!((info.width, info.height), (260 + 84, 260 + 30));
    // The snapshot reads back on the same lattice (what `--init` does) and restarts a run.
    let y = read_snapshot(&last, model.lattice(), model.fluid()).unwrap();
    assert_eq!(y.len(), 2000);
    assert!(y.iter().step_by(2).all(|&x| x > 0.0 && x < 1.0));
    let again = dir.path().join("again");
    let opts = RunOptions {
        out: again.clone(),
        quiet: true,
        init: Some(last.clone()),
        ..Default::default()
    };
    run(sc, &opts).unwrap();
    assert!(again.join("summary.json").is_file());
}
