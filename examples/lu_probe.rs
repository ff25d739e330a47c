use demix::initial::initial_state;
use demix::jacobian::{JacScratch, Pattern};
use demix::model::Model;
use demix::scene;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuSymbolicParams, NumericLu};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::Par;
use std::time::Instant;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(64);
    let q: f64 = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(0.0);
    let text = scene::load_text("e3").unwrap();
    let sc = scene::parse(
        &text,
        &[
            format!("lattice.particles_per_side={n}"),
            format!("lattice.box={}", 360.0 * n as f64 / 64.0),
            format!("surface_tension={q}"),
        ],
    )
    .unwrap()
    .validate()
    .unwrap();
    let model = Model::new(&sc);
    let pat = Pattern::new(&model);
    let y = initial_state(&sc);
    let mut s = JacScratch::new(&model, &pat);
    let mut v = vec![0.0; pat.nnz()];
    model.jacobian(&y, &pat, &mut v, &mut s).unwrap();
    let gamma = 1000.0;
    for x in v.iter_mut() {
        *x *= -gamma;
    }
    for c in 0..pat.dim() {
        v[pat.diagonal(c)] += 1.0;
    }
    let nn = pat.dim();
    let sym = SymbolicSparseColMatRef::new_checked(nn, nn, pat.col_ptr(), None, pat.row_idx());
    let a = SparseColMatRef::new(sym, &v);
    println!("n = {n}, q = {q}, unknowns {nn}, nnz {}", pat.nnz());
    for (label, thr, par) in [
        ("auto seq", SupernodalThreshold::AUTO, Par::Seq),
        ("auto rayon2", SupernodalThreshold::AUTO, Par::rayon(2)),
        (
            "supernodal seq",
            SupernodalThreshold::FORCE_SUPERNODAL,
            Par::Seq,
        ),
        (
            "simplicial",
            SupernodalThreshold::FORCE_SIMPLICIAL,
            Par::Seq,
        ),
    ] {
        let t0 = Instant::now();
        let params = LuSymbolicParams {
            supernodal_flop_ratio_threshold: thr,
            ..Default::default()
        };
        let symb = factorize_symbolic_lu(sym, params).unwrap();
        let t_sym = t0.elapsed().as_secs_f64();
        let mut mem =
            MemBuffer::new(symb.factorize_numeric_lu_scratch::<f64>(par, Default::default()));
        let mut num = NumericLu::new();
        let t1 = Instant::now();
        for _ in 0..3 {
            symb.factorize_numeric_lu(
                &mut num,
                a,
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .unwrap();
        }
        println!(
            "{label:>16}: symbolic {t_sym:.3} s, numeric {:.3} s",
            t1.elapsed().as_secs_f64() / 3.0
        );
    }
}
