//! `Scene::validate`: every parameter checked against MODEL.md's ranges, one function per
//! section, before any work is done. The sections are checked in a fixed order (name,
//! lattice, fluid, transport, surface tension, initial state, the entropy bound on `soret`,
//! run, solver, baths, fluctuations), so the first error an input meets does not depend on
//! anything else.

use super::bath::bath_members;
use super::spec::{
    BathMode, FluctuationsSpec, FluidSpec, InitialSpec, LatticeSpec, LinearSpec, Method, Outputs,
    RunSpec, Scene, SolverSpec, Spacing, TransportSpec, ATOL_PER_RTOL,
};
use super::valid::ValidScene;
use crate::error::SceneError;
use crate::number::fmt_f64;
use crate::physics::thermo::Fluid;

/// `value` if it is finite and `ok`, else the error `key = value; allowed: allowed`.
fn check(ok: bool, key: &str, value: f64, allowed: &str) -> Result<(), SceneError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(SceneError::new(key, fmt_f64(value), allowed))
    }
}

impl Scene {
    /// Checks every parameter against MODEL.md, before any work is done.
    pub fn validate(self) -> Result<ValidScene, SceneError> {
        let s = &self;
        name(&s.name)?;
        lattice(&s.lattice)?;
        fluid(&s.fluid)?;
        transport(&s.transport)?;
        check(
            s.surface_tension >= 0.0,
            "surface_tension",
            s.surface_tension,
            ">= 0",
        )?;
        let t_max = initial(&s.lattice, &s.fluid, &s.initial)?;
        soret_bound(&s.transport, t_max)?;
        let output_times = run(&s.run)?;
        let has_fixed = s.baths.iter().any(|b| b.mode == BathMode::Fixed);
        solver(&s.solver, &s.lattice, has_fixed)?;
        baths(s)?;
        fluctuations(&s.fluctuations, &s.solver, !s.baths.is_empty())?;
        pair_mobility(s)?;
        let mut scene = self;
        if scene.fluctuations.k_b > 0.0 && scene.fluctuations.seed.is_none() {
            scene.fluctuations.seed = Some(scene.initial.seed);
        }
        if has_fixed {
            // A fixed temperature makes the system a DAE: IDA, whatever method was asked.
            scene.solver.method = Method::Ida;
            scene.solver.linear = LinearSpec::Faer;
        }
        scene.solver.linear = scene.solver.linear.resolved(&scene);
        scene.run.snapshot_format = scene.run.snapshot_format.resolved(&scene);
        let atol_given = scene.solver.atol.is_some();
        scene.solver.atol = Some(scene.solver.absolute_tolerance());
        Ok(ValidScene {
            scene,
            output_times,
            atol_given,
        })
    }
}

/// The name becomes a directory: not empty, no path separator, not hidden.
fn name(name: &str) -> Result<(), SceneError> {
    if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
        return Err(SceneError::new(
            "name",
            name,
            "a non-empty name without path separators",
        ));
    }
    Ok(())
}

/// Dimension, lattice size, box, and a kernel that reaches its neighbours but not its own
/// periodic image.
fn lattice(l: &LatticeSpec) -> Result<(), SceneError> {
    if l.dim != 2 && l.dim != 3 {
        return Err(SceneError::new("lattice.dim", l.dim.to_string(), "2 or 3"));
    }
    let max_n = if l.dim == 2 { 4096 } else { 256 };
    if l.particles_per_side == 0 || l.particles_per_side > max_n {
        return Err(SceneError::new(
            "lattice.particles_per_side",
            l.particles_per_side.to_string(),
            format!("an integer in 1..={max_n} for dim {}", l.dim),
        ));
    }
    check(l.side > 0.0, "lattice.box", l.side, "> 0")?;
    check(
        l.overlap > 1.0,
        "lattice.overlap",
        l.overlap,
        "> 1 (h = overlap * spacing must reach the nearest neighbours)",
    )?;
    let n = l.particles_per_side as f64;
    if !(2.0 * l.overlap < n) {
        return Err(SceneError::new(
            "lattice.particles_per_side",
            l.particles_per_side.to_string(),
            format!(
                "> 2 * overlap = {}: the kernel range h = overlap * box / n must stay below \
                 half the periodic box, or a particle would meet its own periodic image \
                 among its neighbours",
                fmt_f64(2.0 * l.overlap)
            ),
        ));
    }
    Ok(())
}

/// The van der Waals fluid's constants in their ranges.
fn fluid(f: &FluidSpec) -> Result<(), SceneError> {
    check(
        f.density > 0.0 && f.density < 1.0,
        "fluid.density",
        f.density,
        "in (0, 1)",
    )?;
    check(
        f.alpha > 0.0 && f.alpha < 2.0,
        "fluid.alpha",
        f.alpha,
        "in (0, 2)",
    )?;
    check(
        f.delta > -1.0 && f.delta < 1.0,
        "fluid.delta",
        f.delta,
        "in (-1, 1)",
    )?;
    check(
        f.thermal_wavelength > 0.0,
        "fluid.thermal_wavelength",
        f.thermal_wavelength,
        "> 0",
    )
}

/// Transport constants, each on its own; [`soret_bound`] checks them together.
fn transport(t: &TransportSpec) -> Result<(), SceneError> {
    check(
        t.diffusion >= 0.0,
        "transport.diffusion",
        t.diffusion,
        ">= 0",
    )?;
    check(
        t.conductivity >= 0.0,
        "transport.conductivity",
        t.conductivity,
        ">= 0",
    )?;
    check(
        t.soret.is_finite(),
        "transport.soret",
        t.soret,
        "a finite number",
    )
}

/// The initial state: mass fractions that stay in (0, 1) once perturbed, and one of
/// temperature or energy giving every particle `T > 0`. Returns the highest initial `T`.
fn initial(l: &LatticeSpec, f: &FluidSpec, i: &InitialSpec) -> Result<f64, SceneError> {
    let (x_lo, x_hi) = initial_range(i)?;
    match (i.temperature, i.energy_per_molecule) {
        (Some(t0), None) => {
            check(t0 > 0.0, "initial.temperature", t0, "> 0")?;
            Ok(t0)
        }
        (None, Some(e)) => initial_energy(l, f, e, x_lo, x_hi),
        (Some(_), Some(_)) => Err(SceneError::new(
            "initial",
            "both temperature and energy_per_molecule",
            "exactly one of `temperature` or `energy_per_molecule`",
        )),
        (None, None) => Err(SceneError::new(
            "initial",
            "neither temperature nor energy_per_molecule",
            "exactly one of `temperature` or `energy_per_molecule`",
        )),
    }
}

/// The range `[x_lo, x_hi]` the perturbed initial mass fractions lie in, inside (0, 1).
fn initial_range(i: &InitialSpec) -> Result<(f64, f64), SceneError> {
    let x = i.mass_fraction;
    check(x > 0.0 && x < 1.0, "initial.mass_fraction", x, "in (0, 1)")?;
    check(
        i.noise >= 0.0 && i.noise < 1.0,
        "initial.noise",
        i.noise,
        "in [0, 1)",
    )?;
    // The perturbed x_i = x (1 + noise u), shifted to mean x, stays within x (1 +- 2 noise).
    let (x_lo, x_hi) = (x * (1.0 - 2.0 * i.noise), x * (1.0 + 2.0 * i.noise));
    let Some([lo, hi]) = i.stripes else {
        if !(x_lo > 0.0 && x_hi < 1.0) {
            return Err(SceneError::new(
                "initial.noise",
                fmt_f64(i.noise),
                format!(
                    "small enough that x (1 +- 2 noise) stays in (0, 1) for mass_fraction {}",
                    fmt_f64(x)
                ),
            ));
        }
        return Ok((x_lo, x_hi));
    };
    for (k, v) in [lo, hi].iter().enumerate() {
        check(
            *v > 0.0 && *v < 1.0,
            &format!("initial.stripes[{k}]"),
            *v,
            "in (0, 1)",
        )?;
    }
    let (a, b) = (lo.min(hi) * (1.0 - i.noise), lo.max(hi) * (1.0 + i.noise));
    if !(a > 0.0 && b < 1.0) {
        return Err(SceneError::new(
            "initial.noise",
            fmt_f64(i.noise),
            format!(
                "small enough that the stripes [{}, {}] stay in (0, 1) when perturbed by \
                 x (1 +- noise)",
                fmt_f64(lo),
                fmt_f64(hi)
            ),
        ));
    }
    Ok((a, b))
}

/// An initial energy per molecule `e` that gives every mass fraction in `[x_lo, x_hi]`
/// `T > 0`. Returns the highest initial `T`.
fn initial_energy(
    l: &LatticeSpec,
    f: &FluidSpec,
    e: f64,
    x_lo: f64,
    x_hi: f64,
) -> Result<f64, SceneError> {
    check(
        e.is_finite(),
        "initial.energy_per_molecule",
        e,
        "a finite number",
    )?;
    let fluid = Fluid::new(
        l.dim,
        f.density,
        f.alpha,
        f.delta,
        1.0,
        f.thermal_wavelength,
    );
    // T = (2/D)(e + n0 a g(x)); g is a convex quadratic, so its extremes over
    // [x_lo, x_hi] are at the ends or at its vertex.
    let vertex = (f.alpha + f.delta) / (2.0 * f.alpha);
    let g_min = fluid.g(vertex.clamp(x_lo, x_hi));
    // With N0 = 1 the particle fluid reads U as the energy per molecule.
    let t_min = fluid.temperature(vertex.clamp(x_lo, x_hi), e);
    if !(t_min > 0.0) {
        return Err(SceneError::new(
            "initial.energy_per_molecule",
            fmt_f64(e),
            format!(
                "large enough that every particle starts with T > 0 (here the coldest would \
                 start at T = {}); need e > {}",
                fmt_f64(t_min),
                fmt_f64(-f.density * fluid.a() * g_min)
            ),
        ));
    }
    Ok(fluid.temperature(x_lo, e).max(fluid.temperature(x_hi, e)))
}

/// A Soret coefficient small enough that entropy cannot decrease at the initial `t_max`.
fn soret_bound(t: &TransportSpec, t_max: f64) -> Result<(), SceneError> {
    if t.soret != 0.0 && !(t.soret * t.soret * t_max <= 4.0 * t.diffusion * t.conductivity) {
        return Err(SceneError::new(
            "transport.soret",
            fmt_f64(t.soret),
            format!(
                "|soret| <= sqrt(4 diffusion conductivity / T_max) = {} so that entropy \
                 cannot decrease (MODEL.md section 5, S0^2 T <= 4 D0 kappa at the initial \
                 T_max = {})",
                fmt_f64((4.0 * t.diffusion * t.conductivity / t_max).sqrt()),
                fmt_f64(t_max)
            ),
        ));
    }
    Ok(())
}

/// Horizon, outputs, snapshots and checkpoints. Returns the output times.
fn run(r: &RunSpec) -> Result<Vec<f64>, SceneError> {
    check(r.t_end > 0.0, "run.t_end", r.t_end, "> 0")?;
    let output_times = match &r.outputs {
        Outputs::Count(k) => counted_outputs(r, *k)?,
        Outputs::Times(ts) => listed_outputs(r, ts)?,
    };
    if r.snapshots > output_times.len() + 1 {
        return Err(SceneError::new(
            "run.snapshots",
            r.snapshots.to_string(),
            format!(
                "at most the number of outputs plus the initial one ({})",
                output_times.len() + 1
            ),
        ));
    }
    if r.checkpoint_outputs == 0 {
        return Err(SceneError::new("run.checkpoint_outputs", "0", ">= 1"));
    }
    check(
        r.checkpoint_seconds > 0.0,
        "run.checkpoint_seconds",
        r.checkpoint_seconds,
        "> 0",
    )?;
    if let Some(t0) = r.average_from {
        let last = *output_times.last().expect("at least one output");
        check(
            t0 >= 0.0 && t0 <= last,
            "run.average_from",
            t0,
            &format!("in [0, {}] (the window must hold an output)", fmt_f64(last)),
        )?;
    }
    Ok(output_times)
}

/// `k` output times spaced by `run.spacing`, the last at `t_end`.
fn counted_outputs(r: &RunSpec, k: usize) -> Result<Vec<f64>, SceneError> {
    if k == 0 || k > 1_000_000 {
        return Err(SceneError::new(
            "run.outputs",
            k.to_string(),
            "a count in 1..=1000000 or a list of times",
        ));
    }
    match r.spacing {
        Spacing::Linear => Ok((1..=k).map(|j| r.t_end * j as f64 / k as f64).collect()),
        Spacing::Log => {
            let t1 = r.first_output.unwrap_or(r.t_end / 1000.0);
            check(
                t1 > 0.0 && t1 <= r.t_end,
                "run.first_output",
                t1,
                "in (0, t_end]",
            )?;
            if k == 1 {
                return Ok(vec![r.t_end]);
            }
            let ratio = (r.t_end / t1).ln();
            let mut v: Vec<f64> = (0..k)
                .map(|j| t1 * (ratio * j as f64 / (k - 1) as f64).exp())
                .collect();
            *v.last_mut().unwrap() = r.t_end;
            Ok(v)
        }
    }
}

/// Output times as listed: not empty, strictly increasing, in `(0, t_end]`.
fn listed_outputs(r: &RunSpec, ts: &[f64]) -> Result<Vec<f64>, SceneError> {
    if ts.is_empty() {
        return Err(SceneError::new(
            "run.outputs",
            "[]",
            "a non-empty list of times",
        ));
    }
    let mut prev = 0.0;
    for (k, &tk) in ts.iter().enumerate() {
        if !(tk > prev && tk <= r.t_end && tk.is_finite()) {
            return Err(SceneError::new(
                &format!("run.outputs[{k}]"),
                fmt_f64(tk),
                "strictly increasing times in (0, t_end]",
            ));
        }
        prev = tk;
    }
    Ok(ts.to_vec())
}

/// Solver settings in their ranges; IDA only with a fixed bath; dense LU only on small
/// lattices.
fn solver(sv: &SolverSpec, l: &LatticeSpec, has_fixed: bool) -> Result<(), SceneError> {
    if let Some(dt) = sv.dt {
        check(dt > 0.0, "solver.dt", dt, "> 0")?;
    }
    check(
        sv.rtol > 0.0 && sv.rtol < 1.0,
        "solver.rtol",
        sv.rtol,
        "in (0, 1)",
    )?;
    if let Some(atol) = sv.atol {
        tolerance_pair(sv.rtol, atol)?;
    }
    if sv.method == Method::Ida && !has_fixed {
        return Err(SceneError::new(
            "solver.method",
            "ida",
            "rk4, cvode, euler_maruyama or trapezoidal (IDA is for scenes with a \
             fixed-temperature bath)",
        ));
    }
    if sv.method == Method::Trapezoidal
        && matches!(sv.linear, LinearSpec::Dense | LinearSpec::Gmres)
    {
        return Err(SceneError::new(
            "solver.linear",
            sv.linear.name(),
            "faer, gmres_fft or auto with solver.method = trapezoidal (its Newton systems \
             are solved by faer's sparse LU or by GMRES with the FFT preconditioner)",
        ));
    }
    if !(1..=5).contains(&sv.max_order) {
        return Err(SceneError::new(
            "solver.max_order",
            sv.max_order.to_string(),
            "1 to 5",
        ));
    }
    if sv.max_steps == 0 {
        return Err(SceneError::new("solver.max_steps", "0", ">= 1"));
    }
    if let Some(h0) = sv.initial_step {
        check(h0 > 0.0, "solver.initial_step", h0, "> 0")?;
    }
    if !(1..=500).contains(&sv.krylov_dim) {
        return Err(SceneError::new(
            "solver.krylov_dim",
            sv.krylov_dim.to_string(),
            "1 to 500",
        ));
    }
    check(
        sv.max_gamma_change > 0.0,
        "solver.max_gamma_change",
        sv.max_gamma_change,
        "> 0",
    )?;
    check(
        sv.eps_lin > 0.0 && sv.eps_lin <= 1.0,
        "solver.eps_lin",
        sv.eps_lin,
        "> 0 and <= 1",
    )?;
    check(
        sv.prec_gamma_ratio >= 1.0,
        "solver.prec_gamma_ratio",
        sv.prec_gamma_ratio,
        ">= 1",
    )?;
    let unknowns = 2 * l.particles_per_side.pow(l.dim as u32);
    if sv.method == Method::Cvode && sv.linear == LinearSpec::Dense && unknowns > 8192 {
        return Err(SceneError::new(
            "solver.linear",
            "dense",
            format!(
                "faer or gmres for {unknowns} unknowns (dense LU is for cross-checks up to 8192 \
                 unknowns, i.e. 4096 particles)"
            ),
        ));
    }
    Ok(())
}

/// A given `atol` that lets `rtol` decide: positive and at most `rtol`. Beyond, the absolute
/// tolerance on x (which is O(1)) would dominate the error test, and the run would be no
/// more accurate than at `rtol = atol`.
fn tolerance_pair(rtol: f64, atol: f64) -> Result<(), SceneError> {
    check(atol > 0.0, "solver.atol", atol, "> 0")?;
    check(
        atol <= rtol,
        "solver.atol",
        atol,
        &format!(
            "<= solver.rtol = {}: a larger absolute tolerance decides the error test on x \
             (which is O(1)) and the run is no more accurate than at rtol = atol; leave \
             solver.atol out to get {} * rtol",
            fmt_f64(rtol),
            fmt_f64(ATOL_PER_RTOL)
        ),
    )
}

/// Each bath: a positive target and rate, a mode its method can hold, and a region of at
/// least one particle that no other bath holds.
fn baths(s: &Scene) -> Result<(), SceneError> {
    if s.baths.is_empty() {
        return Ok(());
    }
    let lat = s.lattice.lattice();
    let mut owner = vec![usize::MAX; lat.len()];
    for (b, bath) in s.baths.iter().enumerate() {
        let key = |k: &str| format!("baths[{b}].{k}");
        check(
            bath.temperature > 0.0,
            &key("temperature"),
            bath.temperature,
            "> 0",
        )?;
        if bath.mode == BathMode::Fixed && s.solver.method.is_fixed_step() {
            return Err(SceneError::new(
                &key("mode"),
                "fixed",
                format!(
                    "penalty with solver.method = {} (a fixed temperature is an algebraic \
                     constraint: it needs IDA, chosen automatically with method cvode or ida)",
                    s.solver.method.name()
                ),
            ));
        }
        check(bath.rate > 0.0, &key("rate"), bath.rate, "> 0")?;
        let members = bath_members(&lat, &bath.shape).map_err(|e| e.in_bath(b))?;
        if members.is_empty() {
            return Err(SceneError::new(
                &key("shape"),
                format!("{:?}", bath.shape),
                "a region that holds at least one particle",
            ));
        }
        for i in members {
            if owner[i] != usize::MAX {
                return Err(SceneError::new(
                    &key("shape"),
                    format!("{:?}", bath.shape),
                    format!(
                        "a region that does not overlap baths[{}] (particle {i} is in both)",
                        owner[i]
                    ),
                ));
            }
            owner[i] = b;
        }
    }
    Ok(())
}

/// The pair scheme needs each pair's mobility `L_p` positive definite: a pair's proposal
/// is a Gaussian of covariance `2 k_B h K P L_p P^T`, and the reverse proposal's density
/// must exist. `D0 = 0` or `kappa = 0` makes it singular.
fn pair_mobility(s: &Scene) -> Result<(), SceneError> {
    if s.solver.method != Method::MetropolisPairs {
        return Ok(());
    }
    let t = &s.transport;
    for (key, v) in [
        ("transport.diffusion", t.diffusion),
        ("transport.conductivity", t.conductivity),
    ] {
        if v <= 0.0 {
            return Err(SceneError::new(
                key,
                fmt_f64(v),
                "> 0 with solver.method = metropolis_pairs (a pair's proposal is a Gaussian \
                 whose covariance, the pair's mobility, must be positive definite); or use \
                 solver.method = euler_maruyama",
            ));
        }
    }
    Ok(())
}

/// `k_B >= 0`; with fluctuations, a stochastic method and no bath.
fn fluctuations(f: &FluctuationsSpec, sv: &SolverSpec, has_baths: bool) -> Result<(), SceneError> {
    check(
        f.k_b >= 0.0,
        "fluctuations.k_B",
        f.k_b,
        ">= 0 (0: no fluctuations; 1: the physical value, particles of N0 molecules)",
    )?;
    if f.k_b == 0.0 {
        return Ok(());
    }
    if !sv.method.is_stochastic() {
        return Err(SceneError::new(
            "solver.method",
            sv.method.name(),
            format!(
                "metropolis_pairs (the default with fluctuations), euler_maruyama or \
                 trapezoidal with fluctuations.k_B = {} > 0 ({} integrates ordinary \
                 differential equations only; the fluctuating equations are stochastic)",
                fmt_f64(f.k_b),
                sv.method.name()
            ),
        ));
    }
    if has_baths {
        return Err(SceneError::new(
            "baths",
            "a bath",
            format!(
                "no baths with fluctuations.k_B = {} > 0 (a bath's heat exchange has no \
                 noise of its own yet, so a fluctuating bath scene would not be \
                 thermodynamically consistent); remove the baths or set fluctuations.k_B = 0",
                fmt_f64(f.k_b)
            ),
        ));
    }
    Ok(())
}
