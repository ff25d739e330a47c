//! The quick coexistence check of the reproduction (paper Fig. 7): three E12 temperatures on
//! a 16x16 lattice, each final width x_l - x_d within 1 % of the theoretical width at its
//! final T (MODEL.md section 7: the sets need not be equal in number, the width is robust).

use crate::common::scene;
use demix::app::reproduce::Pattern;
use demix::app::run::{start_state, Stepper};

#[test]
fn e12_widths_on_16x16_match_the_coexistence_curve() {
    for t_init in [0.45, 0.65, 0.85] {
        let sc = scene(&[
            &format!("initial.temperature={t_init}"),
            "run.t_end=1e6",
            "solver.rtol=1e-8",
            "solver.atol=1e-11",
        ]);
        let model = sc.model();
        let mut y = start_state(&sc, &model, None).unwrap();
        let mut st = Stepper::new(&sc, &model, &y, 0.0).unwrap();
        st.advance(&model, &mut y, 0.0, 1e6).unwrap();
        let f = model.fluid();
        let n = model.particles();
        let t_final = (0..n)
            .map(|i| f.temperature(y[2 * i], y[2 * i + 1]))
            .sum::<f64>()
            / n as f64;
        assert!(t_final > t_init, "separation heats the mixture");
        let x: Vec<f64> = (0..n).map(|i| y[2 * i]).collect();
        let (hi, lo): (Vec<f64>, Vec<f64>) = x.iter().partition(|&&v| v > 0.5);
        assert!(
            !hi.is_empty() && !lo.is_empty(),
            "T_init {t_init}: not separated"
        );
        let width =
            hi.iter().sum::<f64>() / hi.len() as f64 - lo.iter().sum::<f64>() / lo.len() as f64;
        // Theory, independently: the root in (1/2, 1) of T = 2 (2x - 1) / ln(x / (1 - x)).
        let (mut a, mut b) = (0.5 + 1e-9, 1.0 - 1e-15);
        let g = |x: f64| 2.0 * (2.0 * x - 1.0) / (x / (1.0 - x)).ln() - t_final;
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if g(m) > 0.0 {
                a = m
            } else {
                b = m
            }
        }
        let xl = 0.5 * (a + b);
        let theory = 2.0 * xl - 1.0;
        let err = width / theory - 1.0;
        eprintln!("T_init {t_init}: final T {t_final:.5}, width {width:.6}, theory {theory:.6}, error {err:.1e} ({} A-rich, {} B-rich)", hi.len(), lo.len());
        assert!(
            err.abs() < 1e-2,
            "T_init {t_init}: width {width} against {theory}"
        );
    }
}

/// Paper Fig. 5 and MODEL.md section 7: separated without surface tension, neighbouring
/// particles sit in different phases more often than independent particles would (1/2);
/// the same quench with q = 1 makes smooth domains several spacings across.
#[test]
fn without_surface_tension_neighbours_alternate() {
    for q in [0.0, 1.0] {
        let sc = scene(&[&format!("surface_tension={q}"), "run.t_end=1e6"]);
        let model = sc.model();
        let mut y = start_state(&sc, &model, None).unwrap();
        let mut st = Stepper::new(&sc, &model, &y, 0.0).unwrap();
        st.advance(&model, &mut y, 0.0, 1e6).unwrap();
        let x: Vec<f64> = (0..model.particles()).map(|i| y[2 * i]).collect();
        let p = Pattern::of(&x, 16);
        eprintln!(
            "q {q}: x in [{:.4}, {:.4}], unlike pairs {:.3}",
            p.x_min, p.x_max, p.unlike
        );
        assert!(p.x_min < 0.2 && p.x_max > 0.8, "q {q}: separated");
        if q == 0.0 {
            assert!(p.unlike > 0.55, "q = 0 alternates: {}", p.unlike);
        } else {
            assert!(p.domain_size() > 4.0, "q = 1 domains: {}", p.domain_size());
        }
    }
}
