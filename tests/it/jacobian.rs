//! The analytic Jacobian against central finite differences, for every term set.
#![allow(clippy::needless_range_loop)]

use crate::common::scene;
use demix::newton::jacobian::JacScratch;
use demix::newton::pattern::Pattern;
use demix::physics::initial::SplitMix64;
use demix::physics::model::Model;

/// A random physical state: x in (0.05, 0.95), T in (0.4, 1.4).
fn random_state(model: &Model, seed: u64) -> Vec<f64> {
    let mut rng = SplitMix64::new(seed);
    let f = model.fluid();
    let mut y = Vec::with_capacity(model.len());
    for _ in 0..model.particles() {
        let x = 0.5 + 0.45 * rng.symmetric();
        let t = 0.9 + 0.5 * rng.symmetric();
        y.push(x);
        y.push(f.energy(x, t));
    }
    y.resize(model.len(), 0.0); // the baths' heat variables
    y
}

fn dense(p: &Pattern, v: &[f64]) -> Vec<Vec<f64>> {
    let n = p.dim();
    let mut a = vec![vec![0.0; n]; n];
    for c in 0..n {
        for k in p.col_ptr()[c]..p.col_ptr()[c + 1] {
            a[p.row_idx()[k]][c] = v[k];
        }
    }
    a
}

/// Which entries of the `n x n` matrix the pattern holds.
fn present(p: &Pattern) -> Vec<Vec<bool>> {
    let n = p.dim();
    let mut m = vec![vec![false; n]; n];
    for c in 0..n {
        for k in p.col_ptr()[c]..p.col_ptr()[c + 1] {
            m[p.row_idx()[k]][c] = true;
        }
    }
    m
}

/// The difference step of unknown `c`: x is O(1), U is O(N0).
fn step(model: &Model, c: usize) -> f64 {
    if c.is_multiple_of(2) {
        1e-6
    } else {
        1e-6 * model.fluid().n_mol()
    }
}

/// Column `c` of the analytic matrix `an` against its central differences `fd`: every
/// entry within 1e-6 of the column's largest difference, nothing outside the pattern.
#[track_caller]
fn assert_column(an: &[Vec<f64>], inside: &[Vec<bool>], c: usize, fd: &[f64], what: &str) {
    let scale = fd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 0.0, "{what}: column {c} is empty");
    for r in 0..fd.len() {
        let err = (an[r][c] - fd[r]).abs() / scale;
        assert!(
            err < 1e-6,
            "{what}: [{r}][{c}] = {} against {} (rel. {err:e})",
            an[r][c],
            fd[r]
        );
        if !inside[r][c] {
            assert!(
                fd[r].abs() < 1e-9 * scale,
                "{what}: entry ({r}, {c}) outside the pattern"
            );
        }
    }
}

fn check(overrides: &[&str], expect_2h: bool) {
    let sc = scene(overrides);
    let model = sc.model();
    let pat = Pattern::new(&model);
    assert_eq!(pat.reaches_2h(), expect_2h);
    let mut s = JacScratch::new(&model, &pat);
    let mut vals = vec![0.0; pat.nnz()];
    let inside = present(&pat);
    for seed in 1..=3 {
        let y = random_state(&model, seed);
        model.jacobian(&y, &pat, &mut vals, &mut s).unwrap();
        let an = dense(&pat, &vals);
        let n = model.len();
        let mut sc = model.scratch();
        let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
        for c in 0..n {
            let h = step(&model, c);
            let (mut yp, mut ym) = (y.clone(), y.clone());
            yp[c] += h;
            ym[c] -= h;
            model.rhs(&yp, &mut fp, &mut sc).unwrap();
            model.rhs(&ym, &mut fm, &mut sc).unwrap();
            let fd: Vec<f64> = (0..n).map(|r| (fp[r] - fm[r]) / (2.0 * h)).collect();
            if c >= model.state_len() {
                // Nothing depends on a bath's heat: its column is empty, analytic and FD.
                assert!(fd.iter().all(|v| *v == 0.0) && (0..n).all(|r| an[r][c] == 0.0));
                continue;
            }
            assert_column(
                &an,
                &inside,
                c,
                &fd,
                &format!("{overrides:?} seed {seed}: J"),
            );
        }
    }
}

#[test]
fn jacobian_plain() {
    check(&["lattice.particles_per_side=8", "lattice.box=45"], false);
}

#[test]
fn jacobian_with_soret() {
    check(
        &[
            "lattice.particles_per_side=8",
            "lattice.box=45",
            "transport.soret=0.05",
        ],
        false,
    );
}

#[test]
fn jacobian_with_surface_tension_small_lattice() {
    // On 8x8 the 2h reach wraps around the periodic box: offsets alias.
    check(
        &[
            "lattice.particles_per_side=8",
            "lattice.box=45",
            "surface_tension=1",
        ],
        true,
    );
}

#[test]
fn jacobian_with_surface_tension_and_soret() {
    check(
        &[
            "lattice.particles_per_side=12",
            "lattice.box=67.5",
            "surface_tension=0.6",
            "transport.soret=0.05",
        ],
        true,
    );
}

#[test]
fn jacobian_of_an_asymmetric_fluid_with_every_term() {
    // alpha != 1, delta != 0 off x = 1/2: eps and its derivative, and the x-U coupling of
    // every block, are non-zero.
    check(
        &[
            "lattice.particles_per_side=12",
            "lattice.box=67.5",
            "fluid.alpha=1.3",
            "fluid.delta=0.2",
            "initial.mass_fraction=0.35",
            "initial.temperature=0.9",
            "surface_tension=0.6",
            "transport.soret=0.03",
        ],
        true,
    );
}

#[test]
fn jacobian_in_3d() {
    // 6^3: the 80-neighbour stencil, and with surface tension a 2h reach that wraps.
    for (q, reach_2h) in [("0", false), ("0.5", true)] {
        check(
            &[
                "lattice.dim=3",
                "lattice.particles_per_side=6",
                "lattice.box=33.75",
                "fluid.alpha=0.8",
                "fluid.delta=-0.3",
                "initial.mass_fraction=0.6",
                &format!("surface_tension={q}"),
                "transport.soret=0.02",
            ],
            reach_2h,
        );
    }
}

#[test]
fn pattern_sizes() {
    let m0 = scene(&[]).model();
    let p0 = Pattern::new(&m0);
    // Within h: the particle and its 20 neighbours, 2x2 blocks.
    assert_eq!(p0.slots(), 21);
    assert_eq!(p0.nnz(), 256 * 21 * 4);
    let m1 = scene(&["surface_tension=1"]).model();
    let p1 = Pattern::new(&m1);
    assert!(p1.slots() > 21);
    assert_eq!(p1.full_slots(), 21);
    assert_eq!(p1.nnz(), 256 * (21 * 4 + (p1.slots() - 21) * 2));
}

#[test]
fn sparse_lu_solves_the_newton_matrix() {
    // The residual of (I - gamma J) x = b, for gamma across the stiff range.
    for set in [&["surface_tension=0"][..], &["surface_tension=1"]] {
        let sc = scene(set);
        let model = sc.model();
        let pat = Pattern::new(&model);
        let mut s = JacScratch::new(&model, &pat);
        let mut jac = vec![0.0; pat.nnz()];
        let y = random_state(&model, 9);
        model.jacobian(&y, &pat, &mut jac, &mut s).unwrap();
        let mut lu = demix::newton::linsolve::SparseLu::new(&pat).unwrap();
        let mut rng = SplitMix64::new(4);
        for gamma in [1e-2, 10.0, 1e4] {
            let mut m: Vec<f64> = jac.iter().map(|v| -gamma * v).collect();
            for c in 0..pat.dim() {
                m[pat.diagonal(c)] += 1.0;
            }
            lu.factor(&m).unwrap();
            let b: Vec<f64> = (0..pat.dim()).map(|_| rng.symmetric()).collect();
            let mut x = b.clone();
            lu.solve_in_place(&mut x).unwrap();
            let mut ax = vec![0.0; pat.dim()];
            pat.mul_vec(&m, &x, &mut ax);
            let res = ax
                .iter()
                .zip(&b)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let xmax = x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            assert!(
                res < 1e-10 * xmax.max(1.0),
                "{set:?} gamma {gamma}: residual {res:e}"
            );
        }
    }
}

#[test]
fn jacobian_with_penalty_baths() {
    // A held row and a held particle: their d(bath)/d(x, U) in the U rows and the heat rows.
    check(
        &[
            "lattice.particles_per_side=8",
            "lattice.box=45",
            r#"baths=[{"shape": {"line": {"orientation": "horizontal", "at": 22.5}}, "temperature": 0.5, "rate": 3}, {"shape": {"point": {"position": [0, 0]}}, "temperature": 1.3}]"#,
        ],
        false,
    );
    check(
        &[
            "lattice.particles_per_side=8",
            "lattice.box=45",
            "surface_tension=1",
            r#"baths=[{"shape": {"disk": {"center": [20, 20], "radius": 8}}, "temperature": 0.7}]"#,
        ],
        true,
    );
}

/// IDA's iteration matrix `dF/dy + c_j dF/dy'` of the residual form with fixed baths (the
/// held particles' energy rows are `T(x_i, U_i) - T*`, each bath's heat row books what the
/// constraint puts in) against central differences of the residual in `y` and in `y'`, on
/// an asymmetric fluid with surface tension and Soret terms.
#[test]
fn ida_iteration_matrix_against_finite_differences() {
    use demix::integrate::implicit::DaeModel;
    use demix::sundials::DaeProblem;
    let bath = r#"baths=[{"name": "cold", "shape": {"line": {"orientation": "horizontal", "at": 0}}, "temperature": 0.5, "mode": "fixed"}, {"name": "spot", "shape": {"disk": {"center": [33.75, 33.75], "radius": 6}}, "temperature": 1.2, "mode": "fixed"}]"#;
    let sc = scene(&[
        "lattice.particles_per_side=12",
        "lattice.box=67.5",
        "fluid.alpha=1.3",
        "fluid.delta=0.2",
        "surface_tension=0.6",
        "transport.soret=0.03",
        bath,
    ]);
    let model = sc.model();
    assert_eq!(model.baths().iter().filter(|b| b.fixed).count(), 2);
    let mut dae = DaeModel::new(model.clone()).expect("the residual form");
    let pat = dae.pattern().clone();
    let inside = present(&pat);
    let n = model.len();
    let y = random_state(&model, 7);
    let mut rng = SplitMix64::new(11);
    let yp: Vec<f64> = (0..n)
        .map(|k| 1e-3 * rng.symmetric() * if k % 2 == 0 { 1.0 } else { 10.0 })
        .collect();
    for cj in [0.5, 40.0] {
        let mut vals = vec![0.0; pat.nnz()];
        let flow = dae.iteration_matrix(0.0, cj, &y, &yp, &mut vals);
        assert_eq!(format!("{flow:?}"), "Ok");
        let an = dense(&pat, &vals);
        let mut res = |y: &[f64], yp: &[f64]| {
            let mut r = vec![0.0; n];
            let flow = dae.residual(0.0, y, yp, &mut r);
            assert_eq!(format!("{flow:?}"), "Ok");
            r
        };
        for c in 0..n {
            let h = step(&model, c);
            let (mut a, mut b) = (y.clone(), y.clone());
            a[c] += h;
            b[c] -= h;
            let (ra, rb) = (res(&a, &yp), res(&b, &yp));
            let (mut pa, mut pb) = (yp.clone(), yp.clone());
            pa[c] += h;
            pb[c] -= h;
            let (qa, qb) = (res(&y, &pa), res(&y, &pb));
            let fd: Vec<f64> = (0..n)
                .map(|r| (ra[r] - rb[r]) / (2.0 * h) + cj * (qa[r] - qb[r]) / (2.0 * h))
                .collect();
            assert_column(&an, &inside, c, &fd, &format!("cj {cj}: M"));
        }
    }
}

/// Past one parallel chunk (576 particles, more than `CHUNK` = 512): `J v` from the
/// assembled blocks (`Pattern::mul_blocks`, the `gmres` solver's product) and from the
/// compressed columns both against the central difference of the RHS along `v`, on an
/// asymmetric fluid with surface tension, Soret terms and a penalty bath. The small lattices
/// of the column-by-column checks above fit in one chunk, where a wrong chunk offset or a
/// wrong product cannot show.
#[test]
fn jacobian_products_past_one_chunk_against_directional_differences() {
    let sc = scene(&[
        "lattice.particles_per_side=24",
        "lattice.box=135",
        "fluid.alpha=1.3",
        "fluid.delta=0.2",
        "surface_tension=1",
        "transport.soret=0.002",
        r#"baths=[{"shape": {"line": {"orientation": "horizontal", "at": 60}}, "temperature": 0.6, "rate": 2}]"#,
    ]);
    let model = sc.model();
    assert!(model.particles() > demix::physics::reduce::CHUNK);
    let pat = Pattern::new(&model);
    let mut s = JacScratch::new(&model, &pat);
    let mut vals = vec![0.0; pat.nnz()];
    let y = random_state(&model, 11);
    model.jacobian(&y, &pat, &mut vals, &mut s).unwrap();
    let n = model.len();
    let mut rng = SplitMix64::new(5);
    let v: Vec<f64> = (0..n)
        .map(|c| {
            if c >= model.state_len() {
                0.0
            } else {
                rng.symmetric() * step(&model, c) / 1e-6
            }
        })
        .collect();
    let eps = 1e-6;
    let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
    let mut scr = model.scratch();
    let yp: Vec<f64> = y.iter().zip(&v).map(|(a, b)| a + eps * b).collect();
    let ym: Vec<f64> = y.iter().zip(&v).map(|(a, b)| a - eps * b).collect();
    model.rhs(&yp, &mut fp, &mut scr).unwrap();
    model.rhs(&ym, &mut fm, &mut scr).unwrap();
    let fd: Vec<f64> = fp
        .iter()
        .zip(&fm)
        .map(|(a, b)| (a - b) / (2.0 * eps))
        .collect();
    let mut blocks = vec![0.0; n];
    pat.mul_blocks(&model, &s, &v, &mut blocks);
    let mut csc = vec![0.0; n];
    for c in 0..n {
        for k in pat.col_ptr()[c]..pat.col_ptr()[c + 1] {
            csc[pat.row_idx()[k]] += vals[k] * v[c];
        }
    }
    // Rows of x and of U differ in scale by N0: compare each kind against its own largest.
    for (what, jv) in [("blocks", &blocks), ("columns", &csc)] {
        for parity in 0..2 {
            let rows = (parity..model.state_len()).step_by(2);
            let scale = rows.clone().fold(0.0f64, |m, r| m.max(fd[r].abs()));
            assert!(scale > 0.0);
            for r in rows {
                let err = (jv[r] - fd[r]).abs() / scale;
                assert!(
                    err < 1e-6,
                    "{what}: row {r}: {} against {} (rel. {err:e})",
                    jv[r],
                    fd[r]
                );
            }
        }
        let heat = model.state_len();
        let err = (jv[heat] - fd[heat]).abs() / fd[heat].abs().max(1e-300);
        assert!(
            err < 1e-6,
            "{what}: bath heat row: {} against {}",
            jv[heat],
            fd[heat]
        );
    }
}
