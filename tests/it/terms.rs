//! The specialised right-hand sides equal the general form with the missing coefficient
//! set to zero.

use crate::common::scene;
use demix::physics::model::{Model, Terms};

fn rhs(model: &Model, y: &[f64]) -> Vec<f64> {
    let mut dy = vec![0.0; y.len()];
    model.rhs(y, &mut dy, &mut model.scratch()).unwrap();
    dy
}

fn assert_close(a: &[f64], b: &[f64]) {
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 0.0);
    for (k, (u, v)) in a.iter().zip(b).enumerate() {
        assert!((u - v).abs() <= 1e-13 * scale, "component {k}: {u} vs {v}");
    }
}

const GENERAL: Terms = Terms {
    surface_tension: true,
    soret: true,
};

#[test]
fn plain_form_equals_general_form_at_zero_coefficients() {
    let sc = scene(&["initial.noise=0.3"]);
    let plain = sc.model();
    assert_eq!(
        plain.terms(),
        Terms {
            surface_tension: false,
            soret: false
        }
    );
    let y = sc.initial_state();
    assert_close(
        &rhs(&plain, &y),
        &rhs(&Model::with_terms(&sc.physics(), GENERAL), &y),
    );
}

#[test]
fn surface_form_equals_general_form_at_zero_soret() {
    let sc = scene(&["initial.noise=0.3", "surface_tension=0.7"]);
    let m = sc.model();
    assert!(m.terms().surface_tension && !m.terms().soret);
    let y = sc.initial_state();
    assert_close(
        &rhs(&m, &y),
        &rhs(&Model::with_terms(&sc.physics(), GENERAL), &y),
    );
}

#[test]
fn soret_form_equals_general_form_at_zero_surface_tension() {
    let sc = scene(&["initial.noise=0.3", "transport.soret=0.05"]);
    let m = sc.model();
    assert!(!m.terms().surface_tension && m.terms().soret);
    let y = sc.initial_state();
    assert_close(
        &rhs(&m, &y),
        &rhs(&Model::with_terms(&sc.physics(), GENERAL), &y),
    );
}

#[test]
fn each_term_changes_the_right_hand_side() {
    // The terms are not silently dropped: switching a coefficient on changes dy/dt.
    let y = scene(&["initial.noise=0.3"]).initial_state();
    let base = rhs(&scene(&["initial.noise=0.3"]).model(), &y);
    for extra in ["surface_tension=0.7", "transport.soret=0.05"] {
        let m = scene(&["initial.noise=0.3", extra]).model();
        let d = rhs(&m, &y);
        let diff = base
            .iter()
            .zip(&d)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff > 1e-8, "{extra} left dy/dt unchanged");
    }
}
