//! `demix relaxation --sizes`: the slowest modes' autocorrelation time of the fluctuating
//! dynamics against the box side, held against the linear theory, and its refusals.

use crate::common::cli::{ok, refused, run};
use demix::integrate::stability::mode_symbol;
use demix::physics::gaussian::Gaussian;
use demix::physics::lattice::OffsetWeights;
use demix::scene;
use std::collections::BTreeMap;
use std::path::Path;

/// The quickstart's fluid and spacing on 8x8, faster diffusion (D = 0.3), weak noise.
const SETS: [&str; 10] = [
    "lattice.particles_per_side=8",
    "lattice.box=45",
    "transport.diffusion=0.3",
    "solver.method=euler_maruyama",
    "run.snapshots=0",
    "fluctuations.k_B=0.01",
    "run.t_end=12000",
    "run.average_from=200",
    "run.outputs=3000",
    "run.checkpoint_outputs=1000",
];

fn args<'a>(out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["relaxation", "quickstart", "--set", "run.spacing=linear"];
    for s in SETS {
        a.extend(["--set", s]);
    }
    a.extend_from_slice(extra);
    a.extend(["--out", out, "--quiet"]);
    a
}

/// The rows of `slowing.csv` as maps from column to value (empty cells absent).
fn rows(path: &Path) -> Vec<BTreeMap<String, f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            head.iter()
                .zip(l.split(','))
                .filter_map(|(h, v)| Some((h.to_string(), v.parse::<f64>().ok()?)))
                .collect()
        })
        .collect()
}

/// The linear theory's integrated autocorrelation time of the slowest mode's `x` on
/// `n x n` at the uniform state `(1/2, t)`: for `d(x, U)/dt = L (x, U) + noise` at
/// stationarity `C(s) = exp(s L) C0`, so `int_0^inf C_xx(s) ds / C0_xx = [(-L)^-1 C0]_xx /
/// C0_xx` with `C0` the Gaussian theory's covariance of the mode.
fn tau_theory(n: usize, t: f64) -> f64 {
    let mut o: Vec<String> = SETS.iter().map(|s| s.to_string()).collect();
    o.push(format!("lattice.particles_per_side={n}"));
    o.push(format!("lattice.box={}", 5.625 * n as f64));
    let text = scene::load_text("quickstart").unwrap();
    let sc = scene::parse(&text, &o).unwrap().validate().unwrap();
    let p = sc.physics();
    let u = p.fluid.energy(0.5, t);
    let l = mode_symbol(&p, 0.5, u, [1, 0, 0]).unwrap();
    let w = OffsetWeights::new(&p.lattice, &p.kernel);
    let coef = sc.model().mu_hat_coefficient();
    let c0 = Gaussian::new(p.lattice, w, p.fluid, coef, 0.5, t, 0.01).covariance([1, 0, 0]);
    let det = l[0][0] * l[1][1] - l[0][1] * l[1][0];
    // (-L)^-1 = -adj(L) / det.
    let inv = [
        [-l[1][1] / det, l[0][1] / det],
        [l[1][0] / det, -l[0][0] / det],
    ];
    (inv[0][0] * c0[0][0] + inv[0][1] * c0[1][0]) / c0[0][0]
}

/// Above `T_c`, at small `k_B`, the slowest modes relax as the linear theory says: on
/// 8x8, 10x10 and 12x12 (their times scaled by `(n / 8)^4`), the integrated
/// autocorrelation time of each is the theory's at the run's mean temperature within three
/// of its errors (measured 0.76 +- 0.13, 1.10 +- 0.20, 1.14 +- 0.19 of it), pooled within
/// three errors and 20 %; `z` from the three is the theory's (diffusive above `T_c`, not
/// 4) within three errors. The same command again runs nothing and writes the same table.
#[test]
fn the_slowest_modes_relax_as_the_linear_theory_says() {
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("slowing");
    let o = out.to_str().unwrap();
    let a = args(o, &["--sizes", "8,10,12", "--temperatures", "1.3"]);
    let err = ok(&run(&a));
    assert!(err.contains("slowing down at 3 sizes"), "{err}");
    for f in ["slowing.csv", "slowing.md", "slowing.png"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let rows = rows(&out.join("slowing.csv"));
    assert_eq!(rows.len(), 3);
    let (mut lx, mut ly, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for (r, n) in rows.iter().zip([8, 10, 12]) {
        assert_eq!(r["n"], n as f64);
        let want = tau_theory(n, r["T"]);
        let (tau, e) = (r["tau"], r["tau_err"]);
        eprintln!("n = {n}: tau = {tau} +- {e}, theory {want}");
        assert!(
            (tau - want).abs() < 3.0 * e,
            "n = {n}: tau = {tau} +- {e}, theory {want}"
        );
        ratios.push((tau / want, e / want));
        lx.push(r["L"].ln());
        ly.push(want.ln());
    }
    // Pooled over the sizes (weighted by their errors), the ratio to the theory.
    let w: f64 = ratios.iter().map(|r| 1.0 / (r.1 * r.1)).sum();
    let mean = ratios.iter().map(|r| r.0 / (r.1 * r.1)).sum::<f64>() / w;
    let err = 1.0 / w.sqrt();
    assert!(
        (mean - 1.0).abs() < 3.0 * err && (mean - 1.0).abs() < 0.2,
        "tau / theory = {mean} +- {err}"
    );
    let slope = |k: usize| (ly[k] - ly[0]) / (lx[k] - lx[0]);
    let md = std::fs::read_to_string(out.join("slowing.md")).unwrap();
    let z: Vec<f64> = md
        .split("**z = ")
        .nth(1)
        .unwrap()
        .split(['*', ' '])
        .filter_map(|v| v.parse().ok())
        .take(2)
        .collect();
    assert!(
        (z[0] - slope(2)).abs() < 3.0 * z[1],
        "z = {z:?}, theory {}",
        slope(2)
    );
    let csv = std::fs::read_to_string(out.join("slowing.csv")).unwrap();
    ok(&run(&a));
    assert_eq!(
        std::fs::read_to_string(out.join("slowing.csv")).unwrap(),
        csv
    );
}

/// What the study cannot use is refused by name with exit status 2, before any run.
#[test]
fn bad_sizes_and_scenes_are_refused_by_name() {
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("never");
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec!["--sizes", "8,10"], vec!["--sizes", "8,10"]),
        (vec!["--sizes", "8,4,10"], vec!["--sizes[1]", "4"]),
        (vec!["--sizes", "8,9,10"], vec!["--sizes[1]", "9"]),
        (vec!["--sizes", "8,10,8"], vec!["--sizes[2]", "8"]),
        (
            vec!["--sizes", "8,10,12", "--temperatures", "1.3,1.4"],
            vec!["--temperatures", "1.3,1.4"],
        ),
        (
            vec!["--sizes", "8,10,12", "--set", "fluctuations.k_B=0"],
            vec!["fluctuations.k_B", "0"],
        ),
        (
            vec!["--sizes", "8,10,12", "--set", "run.spacing=log"],
            vec!["run.spacing", "log"],
        ),
    ];
    for (extra, names) in cases {
        let mut extra = extra;
        if !extra.contains(&"--temperatures") {
            extra.extend(["--temperatures", "1.3"]);
        }
        let a = args(o, &extra);
        let r = refused(&a, &names);
        assert_eq!(r.status.code(), Some(2), "{a:?}");
        assert!(!out.exists(), "{a:?} made the study directory");
    }
}

/// `--ranks 2` runs each child on two MPI ranks: the same table, every `tau` in it, to the
/// bit as on one process (the fluctuating runs are rank-count independent), and the
/// report says what it used.
#[test]
fn children_on_two_ranks_give_the_same_table() {
    let dir = tempfile::TempDir::new().unwrap();
    let short = [
        "--sizes",
        "8,10,12",
        "--temperatures",
        "3",
        "--set",
        "run.t_end=1600",
        "--set",
        "run.outputs=400",
        "--set",
        "run.checkpoint_outputs=400",
    ];
    let mut csv = Vec::new();
    for ranks in ["1", "2"] {
        let out = dir.path().join(format!("ranks-{ranks}"));
        let o = out.to_str().unwrap();
        let mut extra = short.to_vec();
        extra.extend(["--ranks", ranks]);
        ok(&run(&args(o, &extra)));
        let md = std::fs::read_to_string(out.join("slowing.md")).unwrap();
        let said = match ranks {
            "1" => "Each child ran on one process",
            _ => "Each child ran on 2 MPI ranks",
        };
        assert!(md.contains(said), "{md}");
        csv.push(std::fs::read_to_string(out.join("slowing.csv")).unwrap());
    }
    assert_eq!(csv[0], csv[1]);
    // Every size has its tau (at T = 3 the modes relax fast enough for the window).
    let tau = rows(&dir.path().join("ranks-2").join("slowing.csv"));
    assert!(tau.iter().all(|r| r.contains_key("tau")), "{}", csv[1]);
}
