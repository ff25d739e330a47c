//! The crossover report (`docs/fss-2d/crossover/`): the pair estimates of several
//! `demix fss` studies of one fluid at different `k_B`, against `L / xi_G`. In 2D the
//! Ginzburg temperature is proportional to `k_B` (MODEL.md section 11), so the Ginzburg
//! length `xi_G ~ t_G^(-1/2)` (mean field's `nu = 1/2`) goes as `k_B^(-1/2)` and
//! `L / xi_G` as `L k_B^(1/2)`, up to a constant factor the report does not fix. Where the
//! estimates of different `k_B` fall on one curve against it, the sizes are in the
//! crossover from mean field (small `L k_B^(1/2)`) to Ising (large). Written:
//! `crossover.md`, `crossover.csv`, `crossover.png` (`U*`), `crossover_exponents.png`
//! (`gamma/nu`, `beta/nu`).

use demix::app::studies::fss::pm;
use demix::error::Error;
use demix::io::atomic::write_atomic;
use demix::io::plot::{plot, Axis, Frame, Series};
use demix::reweight::Estimate;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One pair of sizes of one study.
struct Point {
    k_b: f64,
    small: usize,
    large: usize,
    /// `[U*, xi/L*, gamma/nu, beta/nu, 1/nu]`, each `(value, error)`.
    values: [(f64, f64); 5],
}

impl Point {
    /// `L k_B^(1/2)`, `L` the pair's smaller side: `L / xi_G` up to a constant.
    fn scaled(&self) -> f64 {
        self.small as f64 * self.k_b.sqrt()
    }
}

const NAMES: [&str; 5] = ["u_star", "xi_star", "gamma_nu", "beta_nu", "inv_nu"];

/// The pairs of the study in `dir` (its `fss.json`).
fn read(dir: &Path) -> Result<(Vec<Point>, f64, usize), Error> {
    let file = dir.join("fss.json");
    let bad = |why: String| {
        let e = std::io::Error::new(std::io::ErrorKind::InvalidData, why);
        Error::io(format!("reading {}", file.display()), e)
    };
    let text = std::fs::read_to_string(&file)
        .map_err(|e| Error::io(format!("reading {}", file.display()), e))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let k_b = v["k_b"].as_f64().ok_or_else(|| bad("no k_b".into()))?;
    let dim = v["dim"].as_u64().ok_or_else(|| bad("no dim".into()))? as usize;
    let num = |x: &serde_json::Value| x.as_f64().unwrap_or(f64::NAN);
    let pairs = v["pairs"]
        .as_array()
        .ok_or_else(|| bad("no pairs".into()))?;
    let points = pairs
        .iter()
        .map(|p| Point {
            k_b,
            small: p["small"].as_u64().unwrap_or(0) as usize,
            large: p["large"].as_u64().unwrap_or(0) as usize,
            values: NAMES.map(|n| (num(&p[n]["value"]), num(&p[n]["error"]))),
        })
        .collect();
    Ok((points, k_b, dim))
}

/// Reads the studies in `dirs`, writes the report into `out` and returns its summary line.
pub fn report(dirs: &[PathBuf], out: &Path) -> Result<String, Error> {
    let mut points = Vec::new();
    for d in dirs {
        let (p, _, dim) = read(d)?;
        if dim != 2 {
            let e = std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "{} is a {dim}D study; the crossover report's L k_B^(1/2) is 2D's",
                    d.display()
                ),
            );
            return Err(Error::io("the crossover report", e));
        }
        points.extend(p);
    }
    points.sort_by(|a, b| a.scaled().total_cmp(&b.scaled()));
    std::fs::create_dir_all(out)
        .map_err(|e| Error::io(format!("creating {}", out.display()), e))?;
    let mut csv = String::from("k_B,L,L2,L_sqrt_kB");
    for n in NAMES {
        write!(csv, ",{n},{n}_err").unwrap();
    }
    csv.push('\n');
    for p in &points {
        write!(csv, "{},{},{},{}", p.k_b, p.small, p.large, p.scaled()).unwrap();
        for (v, e) in p.values {
            write!(csv, ",{v},{e}").unwrap();
        }
        csv.push('\n');
    }
    write_atomic(&out.join("crossover.csv"), csv.as_bytes())?;
    let mut md =
        String::from("# From mean field to Ising: the pair estimates against L / xi_G\n\n");
    let list: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    writeln!(
        md,
        "Written by `demix-maint crossover-report --out {} {}` from the `fss.json` of each \
         study (`make fss-report` runs them).\n\n\
         In 2D the Ginzburg temperature is proportional to k_B (MODEL.md section 11), so \
         L / xi_G goes as L k_B^(1/2) (mean field's nu = 1/2), up to a constant factor not \
         fixed here; L is the pair's smaller side. Mean field: U* = 0.2705, gamma/nu = 1, \
         beta/nu = 0.5; 2D Ising: U* = 0.61069, xi/L* = 0.905, gamma/nu = 1.75, \
         beta/nu = 0.125, 1/nu = 1.\n",
        out.display(),
        list.join(" ")
    )
    .unwrap();
    md.push_str(
        "| k_B | L, L' | L k_B^(1/2) | U* | xi/L* | gamma/nu | beta/nu | 1/nu |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for p in &points {
        write!(
            md,
            "| {} | {}, {} | {:.2} |",
            p.k_b,
            p.small,
            p.large,
            p.scaled()
        )
        .unwrap();
        for (v, e) in p.values {
            write!(md, " {} |", pm(&Estimate { value: v, error: e })).unwrap();
        }
        md.push('\n');
    }
    md.push_str(
        "\nPictures: `crossover.png` (U* against L k_B^(1/2)), `crossover_exponents.png` \
         (gamma/nu and beta/nu against it), each k_B its own markers.\n",
    );
    write_atomic(&out.join("crossover.md"), md.as_bytes())?;
    draw(&points, out)?;
    Ok(format!(
        "demix-maint: crossover of {} pairs from {} studies in {}",
        points.len(),
        dirs.len(),
        out.display()
    ))
}

/// The two pictures: per `k_B` a series of markers, and the universal values as lines.
fn draw(points: &[Point], out: &Path) -> Result<(), Error> {
    let mut kbs: Vec<f64> = points.iter().map(|p| p.k_b).collect();
    kbs.sort_by(f64::total_cmp);
    kbs.dedup();
    let span = points.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), p| {
        (a.min(p.scaled()), b.max(p.scaled()))
    });
    let flat = |label: &str, y: f64| Series::line(label, vec![(span.0, y), (span.1, y)]);
    let of = |q: usize, label: &str| -> Vec<Series> {
        kbs.iter()
            .map(|&k| {
                let pts = (points.iter().filter(|p| p.k_b == k))
                    .filter(|p| p.values[q].0.is_finite())
                    .map(|p| (p.scaled(), p.values[q].0))
                    .collect();
                Series::markers(format!("{label}, k_B = {k}"), pts)
            })
            .collect()
    };
    let mut u = of(0, "U*");
    u.push(flat("2D Ising 0.61069", 0.61069));
    u.push(flat("mean field 0.2705", 0.2705));
    let x_axis = || Axis {
        range: Some((span.0 / 1.5, span.1 * 1.5)),
        ..Axis::log("L k_B^(1/2)")
    };
    let frame = Frame::new(
        "U* of pairs (L, 2L) against L / xi_G",
        x_axis(),
        Axis::linear("U*"),
    );
    plot(&out.join("crossover.png"), &frame, &u)?;
    let mut e = of(2, "gamma/nu");
    e.extend(of(3, "beta/nu"));
    e.push(flat("Ising gamma/nu 1.75", 1.75));
    e.push(flat("Ising beta/nu 0.125", 0.125));
    let frame = Frame::new(
        "exponent quotients of pairs (L, 2L) against L / xi_G",
        x_axis(),
        Axis::linear("gamma/nu, beta/nu"),
    );
    plot(&out.join("crossover_exponents.png"), &frame, &e)
}
