//! Equilibria against the thermodynamics (MODEL.md section 7).

use crate::common::{integrate, scene};
use demix::integrate::stability::spectral_radius;

#[test]
fn subcritical_quench_ends_on_the_coexistence_curve() {
    let sc = scene(&["initial.temperature=0.6"]);
    let model = sc.model();
    let mut y = sc.initial_state();
    let dt = 0.8 * spectral_radius(&model, &y, 2000).unwrap().rk4_dt_max;
    let obs = integrate(&model, &mut y, dt, &[1.0e5, 1.0e6]);
    let last = obs[2];
    let t = last.t_mean;
    assert!(t > 0.6, "separation heats the mixture: T = {t}");
    assert!(
        last.t_max - last.t_min < 1e-8,
        "T spread {}",
        last.t_max - last.t_min
    );
    assert!(
        last.mu_max - last.mu_min < 1e-8,
        "mu spread {}",
        last.mu_max - last.mu_min
    );
    let f = model.fluid();
    let (xd, xl) = f.coexistence(t).unwrap();
    let x: Vec<f64> = y.iter().step_by(2).copied().collect();
    let rich: Vec<f64> = x.iter().copied().filter(|&v| v > 0.5).collect();
    let poor: Vec<f64> = x.iter().copied().filter(|&v| v <= 0.5).collect();
    assert!(!rich.is_empty() && !poor.is_empty());
    let ml = rich.iter().sum::<f64>() / rich.len() as f64;
    let md = poor.iter().sum::<f64>() / poor.len() as f64;
    // Every particle of a set sits at the same root of mu(x, T) = mu*.
    for v in &rich {
        assert!(
            (v - ml).abs() < 1e-7,
            "A-rich particle at {v}, set mean {ml}"
        );
    }
    for v in &poor {
        assert!(
            (v - md).abs() < 1e-7,
            "B-rich particle at {v}, set mean {md}"
        );
    }
    assert!((f.mu(ml, t) - f.mu(md, t)).abs() < 1e-8);
    let width = ml - md;
    assert!(
        (width / (xl - xd) - 1.0).abs() < 1e-2,
        "width {width} against the coexistence width {} at T = {t}",
        xl - xd
    );
}

#[test]
fn supercritical_mixture_stays_mixed() {
    // E1's temperature. Near T_c diffusion is slow (the Fickian coefficient goes as
    // T - 4 x (1 - x)), so the box-scale mode needs about 6e4 time units per e-fold.
    let sc = scene(&["initial.temperature=1.1", "initial.noise=0.05"]);
    let model = sc.model();
    let mut y = sc.initial_state();
    let dt = 0.8 * spectral_radius(&model, &y, 2000).unwrap().rk4_dt_max;
    let obs = integrate(&model, &mut y, dt, &[1.0e6]);
    let (first, last) = (obs[0], obs[1]);
    assert!(last.x_max - last.x_min < 1e-3 * (first.x_max - first.x_min));
    assert!((last.t_mean - 1.1).abs() < 1e-3);
    assert!(last.t_max - last.t_min < 1e-8);
    assert!(last.entropy > first.entropy);
}

#[test]
fn surface_tension_equilibrium_has_uniform_mu_plus_mu_hat() {
    // Two flat stripes, A-rich below i_y = 8 and B-rich above: the interfaces relax in 1D,
    // without the slow coarsening a random start would go through first.
    let sc = scene(&["initial.temperature=0.7", "surface_tension=1"]);
    let model = sc.model();
    let lat = *model.lattice();
    let f = *model.fluid();
    let mut y = sc.initial_state();
    for i in 0..lat.len() {
        let x = if lat.coords(i)[1] < 8 { 0.8 } else { 0.2 };
        y[2 * i] = x;
        y[2 * i + 1] = f.energy(x, 0.7);
    }
    let dt = 0.8 * spectral_radius(&model, &y, 2000).unwrap().rk4_dt_max;
    let obs = integrate(&model, &mut y, dt, &[1.0e5, 4.0e5]);
    let last = obs[2];
    assert!(last.x_max - last.x_min > 0.5, "still separated");
    assert!(
        last.t_max - last.t_min < 1e-8,
        "T spread {}",
        last.t_max - last.t_min
    );
    let spread = last.mu_total_max - last.mu_total_min;
    assert!(spread < 1e-8, "mu + mu_hat spread {spread}");
    // mu alone is not uniform across a smooth interface: mu_hat balances it.
    assert!(
        last.mu_max - last.mu_min > 1e-3,
        "mu spread {}",
        last.mu_max - last.mu_min
    );
    assert!(last.surface_energy > 0.0);
    let de = (last.energy - obs[0].energy).abs() / obs[0].energy_scale;
    assert!(de < 1e-10, "energy drift {de:e}");
    assert!(last.entropy > obs[0].entropy);
}
