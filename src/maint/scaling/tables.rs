//! The markdown of the report, one function per section.

use super::measure::{Machine, Row};
use super::memory::MemPoint;
use demix::bench::{assembled_bytes, mem_budget, pair_kernel, stencil_slots, Lat, KERNELS};
use demix::error::Error;
use demix::physics::model::Point;
use demix::scene::LinearSpec;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::mem::size_of;

/// What the report needs to know of one lattice besides its timings.
#[derive(Clone, Debug)]
pub(super) struct Facts {
    pub lat: Lat,
    /// Neighbours per particle and pairs of the graph.
    pub per: usize,
    pub pairs: usize,
    /// Stencil slots and slots within h.
    pub slots: usize,
    pub full_slots: usize,
    /// Estimated bytes of the assembled case: steady and peak.
    pub assembled: (f64, f64),
}

impl Facts {
    /// Builds the lattice's model (as the bench does) and reads its sizes.
    pub fn of(lat: Lat) -> Result<Self, Error> {
        let model = lat.scene(LinearSpec::GmresFft, 10.0)?.model();
        let (slots, full_slots) = stencil_slots(&model);
        Ok(Facts {
            lat,
            per: model.graph().per(),
            pairs: model.graph().pairs(),
            slots,
            full_slots,
            assembled: assembled_bytes(lat.particles(), slots, full_slots),
        })
    }

    /// Stored Jacobian entries per particle: 2 rows per x column of every slot, 2 per U
    /// column of every slot within h.
    pub fn nnz_per_particle(&self) -> usize {
        2 * self.slots + 2 * self.full_slots
    }
}

/// A time in ns with its unit, three significant digits.
pub(super) fn fmt_time(ns: f64) -> String {
    if !ns.is_finite() {
        return "-".into();
    }
    let (v, u) = match ns {
        t if t < 1e3 => (t, "ns"),
        t if t < 1e6 => (t / 1e3, "µs"),
        t if t < 1e9 => (t / 1e6, "ms"),
        t => (t / 1e9, "s"),
    };
    match v {
        v if v < 10.0 => format!("{v:.2} {u}"),
        v if v < 100.0 => format!("{v:.1} {u}"),
        v => format!("{v:.0} {u}"),
    }
}

/// Series `(kernel, pattern)` -> `(particles, mean ns)` sorted by particles.
pub(super) type Series = BTreeMap<(&'static str, String), Vec<(f64, f64)>>;

pub(super) fn series(rows: &[Row]) -> Series {
    let mut s: Series = BTreeMap::new();
    for r in rows {
        s.entry((r.kernel, r.lat.pattern()))
            .or_default()
            .push((r.lat.particles() as f64, r.e.mean_ns));
    }
    for v in s.values_mut() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    s
}

/// Position of `kernel` in the report order.
pub(super) fn kernel_rank(kernel: &str) -> usize {
    KERNELS
        .iter()
        .position(|q| q.0 == kernel)
        .unwrap_or(KERNELS.len())
}

/// Least squares of `ln t = ln a + p ln N`: `(p, ln a, standard error of p)`.
fn fit(points: &[(f64, f64)]) -> Option<(f64, f64, Option<f64>)> {
    if points.len() < 2 {
        return None;
    }
    let k = points.len() as f64;
    let xs: Vec<f64> = points.iter().map(|p| p.0.ln()).collect();
    let ys: Vec<f64> = points.iter().map(|p| p.1.ln()).collect();
    let (mx, my) = (xs.iter().sum::<f64>() / k, ys.iter().sum::<f64>() / k);
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    if sxx == 0.0 {
        return None;
    }
    let p = sxy / sxx;
    let a = my - p * mx;
    let se = (points.len() > 2).then(|| {
        let rss: f64 = xs
            .iter()
            .zip(&ys)
            .map(|(x, y)| (y - a - p * x).powi(2))
            .sum();
        (rss / (k - 2.0) / sxx).sqrt()
    });
    Some((p, a, se))
}

/// The whole report.
pub(super) fn markdown(rows: &[Row], facts: &[Facts], m: &Machine, mem: &[MemPoint]) -> String {
    let s = series(rows);
    let mut md = header(rows, m);
    for dim in [2, 3] {
        md += &time_table(&s, facts, dim);
    }
    md += &fits_table(&s, facts);
    md += &crossover_section(&s, facts);
    md += &memory_section(facts, mem);
    md += &bandwidth_section(&s, facts, m);
    md += &skipped_section(rows, facts);
    md
}

fn header(rows: &[Row], m: &Machine) -> String {
    let samples: Vec<usize> = rows.iter().map(|r| r.samples).collect();
    let (lo, hi) = (
        samples.iter().min().copied().unwrap_or(0),
        samples.iter().max().copied().unwrap_or(0),
    );
    let times: Vec<_> = rows.iter().map(|r| r.written).collect();
    let span_min = match (times.iter().min(), times.iter().max()) {
        (Some(a), Some(b)) => b.duration_since(*a).map_or(0.0, |d| d.as_secs_f64() / 60.0),
        _ => 0.0,
    };
    let mut md = String::from("# Kernel scaling\n\n");
    let _ = writeln!(
        md,
        "Measured by `cargo bench --bench kernels` (benches/kernels.rs), written by \
         `demix-maint scaling-report` (src/maint/scaling/) from criterion's estimates. Machine: {}, \
         shared, so other load inflates times. criterion: flat sampling, {} samples per \
         benchmark, estimates written over {span_min:.0} min; a time is criterion's mean per \
         call (its 95% interval in `scaling.csv`). Lattices: the `quickstart` scene (x = 0.5 \
         ± 0.2%, T = 0.6, box 5.625 n, overlap 2.5) at each size; gamma = {}. Ids \
         `kernel/pattern/particles`, pattern `2d_q1` = 2D with surface tension (q = 1; 3D: \
         q = 0.5).\n",
        m.cpu,
        if lo == hi {
            lo.to_string()
        } else {
            format!("{lo}-{hi}")
        },
        demix::bench::GAMMA
    );
    md += "| kernel | one call |\n|---|---|\n";
    for (k, what) in KERNELS {
        let _ = writeln!(md, "| `{k}` | {what} |");
    }
    let _ = write!(
        md,
        "\nThe RHS, J v, Jacobian, averaging and FFT kernels run on rayon's pool; faer's LU \
           runs sequentially (`Par::Seq`, as in the solver). A CVODE step is one step of a \
           run from the initial state, set up as `demix run` sets it up (`Stepper::new`): \
           criterion times steps {} to {} (the run restarts, untimed, as often as criterion \
           needs steps), so every lattice is timed over the same stretch of its run and a \
           step's mean includes its share of CVODE's linear-solver set-ups (the Jacobian \
           and LU, or the FFT preconditioner, redone every few steps) besides its Newton \
           and Krylov iterations; the bench prints, per lattice, the span of t its steps covered and their Newton and linear \
           iterations and set-ups per step.\n\n",
        demix::bench::WARM_STEPS,
        demix::bench::WARM_STEPS + demix::bench::WINDOW_STEPS
    );
    md
}

fn time_table(s: &Series, facts: &[Facts], dim: usize) -> String {
    let lats: Vec<&Facts> = facts
        .iter()
        .filter(|f| f.lat.dim == dim && !f.lat.q)
        .collect();
    if lats.is_empty() {
        return String::new();
    }
    let mut md = format!("## Time per call, {dim}D\n\n| kernel | q |");
    for f in &lats {
        let _ = write!(md, " {}^{dim} = {} |", f.lat.n, f.lat.particles());
    }
    md += &format!("\n|---|---|{}\n", "---|".repeat(lats.len()));
    for (k, _) in KERNELS {
        for q in [false, true] {
            let pattern = Lat { dim, q, n: 0 }.pattern();
            let Some(pts) = s.get(&(k, pattern)) else {
                continue;
            };
            let _ = write!(md, "| `{k}` | {} |", q as u8);
            for f in &lats {
                let n = f.lat.particles() as f64;
                let t = pts.iter().find(|p| p.0 == n).map_or(f64::NAN, |p| p.1);
                let _ = write!(md, " {} |", fmt_time(t));
            }
            md.push('\n');
        }
    }
    md.push('\n');
    md
}

fn fits_table(s: &Series, facts: &[Facts]) -> String {
    let mut md = String::from(
        "## Fitted exponents `time ~ N^p`\n\nLeast squares on log time against log N over the \
         sizes measured (± its standard error with 3 or more sizes). Rate: pair interactions \
         per second for the pair kernels, particles per second for the others.\n\n\
         | kernel | pattern | sizes | N range | p | time at largest N | ns per particle | rate at largest N |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    let mut keys: Vec<_> = s.keys().collect();
    keys.sort_by_key(|(k, p)| (kernel_rank(k), p.clone()));
    for key in keys {
        let pts = &s[key];
        let (kernel, pattern) = key;
        let &(n, t) = pts.last().expect("a series has a point");
        let p = match fit(pts) {
            Some((p, _, Some(se))) => format!("{p:.2} ± {se:.2}"),
            Some((p, _, None)) => format!("{p:.2}"),
            None => "-".into(),
        };
        let rate = match facts
            .iter()
            .find(|f| f.lat.pattern() == *pattern && f.lat.particles() as f64 == n)
        {
            Some(f) if pair_kernel(kernel) => {
                format!("{:.3e} pairs/s", f.pairs as f64 / (t * 1e-9))
            }
            _ => format!("{:.3e} particles/s", n / (t * 1e-9)),
        };
        let _ = writeln!(
            md,
            "| `{kernel}` | {pattern} | {} | {}..{n} | {p} | {} | {:.1} | {rate} |",
            pts.len(),
            pts[0].0,
            fmt_time(t),
            t / n
        );
    }
    md.push('\n');
    md
}

/// Where `faer` (cheaper at small N, if ever) is overtaken by `gm`: measured bracket, or
/// extrapolated by the power-law fits.
fn crossover(faer: &[(f64, f64)], gm: &[(f64, f64)]) -> String {
    let both: Vec<(f64, f64, f64)> = faer
        .iter()
        .filter_map(|&(n, t)| gm.iter().find(|q| q.0 == n).map(|q| (n, t, q.1)))
        .collect();
    let Some(first) = both.first() else {
        return "no size with both measured".into();
    };
    if first.1 > first.2 {
        return format!(
            "faer already slower at the smallest size measured (N = {}: {} vs {})",
            first.0,
            fmt_time(first.1),
            fmt_time(first.2)
        );
    }
    if let Some(w) = both.windows(2).find(|w| w[1].1 > w[1].2) {
        let (a, b) = (w[0], w[1]);
        // ln(faer/gmres) is linear in ln N between the two sizes.
        let (ra, rb) = ((a.1 / a.2).ln(), (b.1 / b.2).ln());
        let n = (a.0.ln() + (b.0.ln() - a.0.ln()) * (-ra) / (rb - ra)).exp();
        return format!(
            "**N ≈ {n:.0}**, measured between N = {} and {} (log-log interpolation)",
            a.0, b.0
        );
    }
    match (fit(faer), fit(gm)) {
        (Some((p, a, _)), Some((r, b, _))) if p > r => format!(
            "**N ≈ {:.0}**, extrapolated by the fits (faer ~ N^{p:.2}, GMRES ~ N^{r:.2})",
            ((b - a) / (p - r)).exp()
        ),
        _ => "faer faster at every size measured; the fits predict no crossover".into(),
    }
}

fn crossover_section(s: &Series, facts: &[Facts]) -> String {
    let mut md = String::from(
        "## faer LU against FFT-preconditioned GMRES\n\nOne CVODE step of each solver \
         (`cvode_faer`, `cvode_gmres_fft`), and the kernels of one Newton matrix: faer = \
         `jac_assemble` + `lu_factor` + `lu_solve`; FFT = `avg_blocks` + `fft_setup` + \
         `fft_solve` (one preconditioner application; SPGMR applies it once per Krylov \
         iteration).\n\n",
    );
    let get = |k: &'static str, p: &str| s.get(&(k, p.to_string())).cloned().unwrap_or_default();
    let sum = |ks: &[&'static str], p: &str, n: f64| -> f64 {
        ks.iter()
            .map(|k| {
                get(k, p)
                    .iter()
                    .find(|q| q.0 == n)
                    .map_or(f64::NAN, |q| q.1)
            })
            .sum()
    };
    let mut patterns: Vec<String> = facts.iter().map(|f| f.lat.pattern()).collect();
    patterns.dedup();
    for p in patterns {
        let (faer, gm) = (get("cvode_faer", &p), get("cvode_gmres_fft", &p));
        if faer.is_empty() {
            continue;
        }
        let _ = write!(
            md,
            "### {p}\n\n| N | CVODE step, faer | CVODE step, gmres_fft | faer / gmres_fft | \
             faer kernels | FFT kernels |\n|---|---|---|---|---|---|\n"
        );
        for &(n, t) in &faer {
            let g = gm.iter().find(|q| q.0 == n).map_or(f64::NAN, |q| q.1);
            let lu = sum(&["jac_assemble", "lu_factor", "lu_solve"], &p, n);
            let fft = sum(&["avg_blocks", "fft_setup", "fft_solve"], &p, n);
            let _ = writeln!(
                md,
                "| {n} | {} | {} | {:.2} | {} | {} |",
                fmt_time(t),
                fmt_time(g),
                t / g,
                fmt_time(lu),
                fmt_time(fft)
            );
        }
        let _ = writeln!(md, "\n- crossover (CVODE step): {}", crossover(&faer, &gm));
        let lu: Vec<(f64, f64)> = get("lu_factor", &p)
            .iter()
            .map(|&(n, t)| (n, t + sum(&["lu_solve"], &p, n)))
            .collect();
        let measured = lu.last().map_or(0.0, |l| l.0);
        let top = largest(facts, &p);
        if let Some((e, a, _)) = fit(&lu).filter(|_| top > measured) {
            let gm_top = gm.iter().find(|q| q.0 == top).map_or(f64::NAN, |q| q.1);
            let _ = writeln!(
                md,
                "- faer factor + solve (measured up to N = {measured:.0}) extrapolated by its \
                 fit (N^{e:.2}) to N = {top:.0}: {}; one CVODE step with gmres_fft there: {}",
                fmt_time((a + e * top.ln()).exp()),
                fmt_time(gm_top)
            );
        }
        md.push('\n');
    }
    md
}

/// The largest particle count of `pattern`'s lattices.
fn largest(facts: &[Facts], pattern: &str) -> f64 {
    facts
        .iter()
        .filter(|f| f.lat.pattern() == pattern)
        .map(|f| f.lat.particles() as f64)
        .fold(1.0, f64::max)
}

/// One cell of a per-pattern table.
type Cell = dyn Fn(&Facts) -> String;

fn memory_section(facts: &[Facts], mem: &[MemPoint]) -> String {
    let mut top: Vec<&Facts> = Vec::new();
    for f in facts {
        match top.iter_mut().find(|t| t.lat.pattern() == f.lat.pattern()) {
            Some(t) if t.lat.n < f.lat.n => *t = f,
            Some(_) => {}
            None => top.push(f),
        }
    }
    top.sort_by_key(|f| f.lat.pattern());
    let mut md = String::from(
        "## Memory per particle\n\nComputed (size_of and lengths, from the element types in \
         the source) at each pattern's largest lattice:\n\n| bytes per particle |",
    );
    for f in &top {
        let _ = write!(md, " {} (n = {}) |", f.lat.pattern(), f.lat.n);
    }
    md += &format!("\n|---|{}\n", "---|".repeat(top.len()));
    const POINT: usize = size_of::<Point>();
    let rows: [(&str, &Cell); 7] = [
        ("neighbours per particle / stencil slots (within h)", &|f| {
            format!("{} / {} ({})", f.per, f.slots, f.full_slots)
        }),
        ("state y and RHS output dy (2 + 2 f64)", &|_| "32".into()),
        ("graph neighbour indices (u32 x per)", &|f| {
            (4 * f.per).to_string()
        }),
        ("`Point` scratch", &|_| POINT.to_string()),
        ("**RHS total**", &|f| (32 + 4 * f.per + POINT).to_string()),
        ("Jacobian entries (nnz / N)", &|f| {
            f.nnz_per_particle().to_string()
        }),
        (
            "**assembled Jacobian** (estimate; peak while building the pattern)",
            &|f| {
                let n = f.lat.particles() as f64;
                format!("{:.0} ({:.0})", f.assembled.0 / n, f.assembled.1 / n)
            },
        ),
    ];
    for (label, value) in rows {
        let _ = write!(md, "| {label} |");
        for f in &top {
            let _ = write!(md, " {} |", value(f));
        }
        md.push('\n');
    }
    if mem.is_empty() {
        md += "\nMeasured: not this time (`demix-maint scaling-report --no-memory`).\n\n";
        return md;
    }
    md += "\nMeasured by `demix-maint scaling-report`: the peak resident set (VmHWM) of a child \
           `demix run` of the lattice's scene (to t = 10, one output) at two sizes; bytes per \
           particle = the growth of the peak over the growth in particles (the executable's \
           fixed part cancels). The run holds the model, CVODE and its linear solver, the \
           stability estimate and the outputs.\n\n\
           | solver.linear | pattern | n | peak RSS | bytes per particle |\n|---|---|---|---|---|\n";
    for m in mem {
        let _ = writeln!(
            md,
            "| {} | {} | {} -> {} | {:.1} MB -> {:.1} MB | {:.0} |",
            m.linear.name(),
            m.small.pattern(),
            m.small.n,
            m.large.n,
            m.peak_small / 1e6,
            m.peak_large / 1e6,
            m.per_particle()
        );
    }
    md.push('\n');
    md
}

/// Bytes the RHS must move per particle (neighbour `Point` and `y` reads assumed to hit
/// cache): read y, write and read `Point`, neighbour indices, write dy; with surface
/// tension the thermo pass reads the neighbour indices too (for `mu_hat`).
fn rhs_bytes(f: &Facts) -> usize {
    let base = 16 + 2 * size_of::<Point>() + 4 * f.per + 16;
    if f.lat.q {
        base + 4 * f.per
    } else {
        base
    }
}

fn bandwidth_section(s: &Series, facts: &[Facts], m: &Machine) -> String {
    let (Some(sum), Some(copy)) = (m.sum_bw, m.copy_bw) else {
        return "## RHS memory bandwidth\n\nNot measured (no `bandwidth/*` estimates).\n\n".into();
    };
    let bw = sum.max(copy);
    let mut md = format!(
        "## RHS memory bandwidth\n\nMeasured (criterion, best sample, 512 MiB f64 arrays): \
         read (sum) {:.1} GB/s; copy {:.1} GB/s (read + write counted, write-allocate not). \
         Bytes the RHS must move per call are computed (neighbour `Point` and `y` reads \
         assumed to hit cache; surface tension adds a second read of the neighbour indices, for `mu_hat`); the ratio is against \
         the larger bandwidth.\n\n\
         | pattern | N | bytes/particle | RHS time | achieved GB/s | ratio to bandwidth |\n\
         |---|---|---|---|---|---|\n",
        sum / 1e9,
        copy / 1e9
    );
    for ((kernel, pattern), pts) in s {
        if *kernel != "rhs" {
            continue;
        }
        let &(n, t) = pts.last().expect("a series has a point");
        let Some(f) = facts
            .iter()
            .find(|f| f.lat.pattern() == *pattern && f.lat.particles() as f64 == n)
        else {
            continue;
        };
        let gbs = rhs_bytes(f) as f64 * n / (t * 1e-9);
        let _ = writeln!(
            md,
            "| {pattern} | {n} | {} | {} | {:.2} | {:.3} |",
            rhs_bytes(f),
            fmt_time(t),
            gbs / 1e9,
            gbs / bw
        );
    }
    md.push('\n');
    md
}

fn skipped_section(rows: &[Row], facts: &[Facts]) -> String {
    let mut md = String::from(
        "## Skipped\n\n- faer LU (`lu_factor`, `lu_solve`) is measured only for 2D q = 0 up \
         to 128^2, 2D q = 1 up to 64^2 and 3D q = 0 at 16^3, and a CVODE step with faer only \
         in 2D up to 64^2: the LU's fill (and time) grows much faster than N (the fits \
         above).\n",
    );
    let budget = mem_budget();
    let mut missing = Vec::new();
    for f in facts {
        let has = |k: &str| rows.iter().any(|r| r.kernel == k && r.lat == f.lat);
        if f.assembled.1 > budget {
            let n = f.lat.particles() as f64;
            let _ = writeln!(
                md,
                "- `jac_assemble, jv_assembled {}`: assembled Jacobian ({} slots/particle, {} \
                 entries/particle): estimated {:.1} GB ({:.1} GB peak while building the \
                 pattern; {:.0} B/particle) > the {:.1} GB budget (DEMIX_BENCH_MEM_GB)",
                f.lat.id("*"),
                f.slots,
                f.nnz_per_particle(),
                f.assembled.0 / 1e9,
                f.assembled.1 / 1e9,
                f.assembled.1 / n,
                budget / 1e9
            );
        }
        for (k, _) in KERNELS {
            let planned = match k {
                "jac_assemble" | "jv_assembled" => f.assembled.1 <= budget,
                "lu_factor" | "lu_solve" => f.assembled.1 <= budget && f.lat.lu_measured(),
                "cvode_faer" => f.lat.cvode_faer_measured(),
                _ => true,
            };
            if planned && !has(k) {
                missing.push(format!("`{}`", f.lat.id(k)));
            }
        }
    }
    if !missing.is_empty() {
        let _ = writeln!(
            md,
            "- no estimate found (not run, or filtered out): {}",
            missing.join(", ")
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_recovers_a_power_law() {
        let pts: Vec<(f64, f64)> = [1e3, 4e3, 1.6e4]
            .iter()
            .map(|&n| (n, 3.0 * n * n))
            .collect();
        let (p, a, se) = fit(&pts).unwrap();
        assert!((p - 2.0).abs() < 1e-12 && (a - 3f64.ln()).abs() < 1e-9);
        assert!(se.unwrap() < 1e-9);
        assert!(fit(&pts[..1]).is_none());
    }

    #[test]
    fn crossover_is_interpolated_between_the_bracketing_sizes() {
        // faer ~ N^2 / 1e3, gmres ~ N: equal at N = 1000.
        let faer: Vec<(f64, f64)> = [100.0, 10000.0].iter().map(|&n| (n, n * n / 1e3)).collect();
        let gm: Vec<(f64, f64)> = [100.0, 10000.0].iter().map(|&n| (n, n)).collect();
        assert!(crossover(&faer, &gm).starts_with("**N ≈ 1000**"));
        assert!(crossover(&faer[1..], &gm[1..]).starts_with("faer already slower"));
    }

    #[test]
    fn fmt_time_keeps_three_digits() {
        assert_eq!(fmt_time(61200.6), "61.2 µs");
        assert_eq!(fmt_time(4.01e9), "4.01 s");
        assert_eq!(fmt_time(f64::NAN), "-");
    }
}
