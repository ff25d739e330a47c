//! `demix-maint agreement-report` (docs/critical-2d/agreement/): the block analysis of the
//! fluctuating dynamics against the sampler's on one small lattice with surface tension,
//! above `T_c`, at two temperatures. Both are `demix critical` studies run as child
//! processes (`sample/` and `dynamics/`, resumable); `agreement.md` sets their `U_l` and
//! widths side by side with the difference in units of the two errors combined.

use demix::error::{Error, ReportProblem};
use demix::io::atomic::write_atomic;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};

/// The scene's overrides: 16x16 with the quickstart's fluid, spacing and surface tension,
/// faster diffusion, `k_B = 0.1`, Euler-Maruyama at its default step, a linear window.
const SETS: [&str; 11] = [
    "lattice.particles_per_side=16",
    "lattice.box=90",
    "transport.diffusion=0.3",
    "solver.method=euler_maruyama",
    "run.snapshots=0",
    "fluctuations.k_B=0.1",
    "run.spacing=linear",
    "run.t_end=200000",
    "run.average_from=5000",
    "run.outputs=400",
    "run.checkpoint_outputs=100",
];

/// The temperatures (above `T_c`).
const TEMPERATURES: &str = "1.2,1.4";

/// The rows of a `critical.csv` as maps from column to value.
fn rows(path: &Path) -> Result<Vec<BTreeMap<String, f64>>, Error> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::io(format!("reading {}", path.display()), e))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    Ok(lines
        .map(|l| {
            (head.iter().zip(l.split(',')))
                .filter_map(|(h, v)| Some((h.to_string(), v.parse::<f64>().ok()?)))
                .collect()
        })
        .collect())
}

/// Runs `demix critical` with `method` into `out/<method>`.
fn study(demix: &Path, out: &Path, method: &str) -> Result<(), Error> {
    let mut cmd = Command::new(demix);
    cmd.args(["critical", "quickstart"]);
    for s in SETS {
        cmd.args(["--set", s]);
    }
    cmd.args([
        "--temperatures",
        TEMPERATURES,
        "--method",
        method,
        "--sweeps",
        "40000",
    ]);
    cmd.arg("--out")
        .arg(out.join(method))
        .args(["--force", "--quiet"]);
    let what = format!("demix critical --method {method}");
    let status = (cmd.stdout(Stdio::null()).status()).map_err(|e| Error::io(what.clone(), e))?;
    if !status.success() {
        return Err(Error::Report(ReportProblem::Child {
            what,
            status: status.to_string(),
        }));
    }
    Ok(())
}

/// Runs both studies and writes `agreement.md`; returns its text.
pub fn report(demix: &Path, out: &Path) -> Result<String, Error> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(format!("making {}", out.display()), e))?;
    for method in ["sample", "dynamics"] {
        study(demix, out, method)?;
    }
    let s = rows(&out.join("sample").join("critical.csv"))?;
    let d = rows(&out.join("dynamics").join("critical.csv"))?;
    let mut md = String::from("# The dynamics against the sampler: block analysis\n\n");
    writeln!(
        md,
        "Written by `demix-maint agreement-report` (`make agreement-report`): `demix critical \
         quickstart` with `--set` {} at T = {TEMPERATURES}, once `--method sample` (40000 \
         sweeps) and once `--method dynamics` (the window from t = 5000 to 200000, 400 \
         outputs): `sample/critical.md`, `dynamics/critical.md`. Each difference is in units \
         of the two jackknife errors combined; above T_c the width of P_l is a bin or two \
         (0.005 each) of its single peak.\n",
        SETS.join(", ")
    )
    .unwrap();
    md.push_str(
        "| T start | quantity | dynamics | sampler | difference / error |\n|---|---|---|---|---|\n",
    );
    let cols: Vec<String> = s.first().map_or(Vec::new(), |r| {
        let mut c: Vec<String> = r
            .keys()
            .filter(|k| k.starts_with("binder_") && !k.ends_with("_err"))
            .cloned()
            .collect();
        c.sort_by_key(|k| k[7..].parse::<usize>().unwrap_or(0));
        c.push("width".into());
        c
    });
    for (a, b) in d.iter().zip(&s) {
        for c in &cols {
            let e = format!("{c}_err");
            let (Some(va), Some(vb)) = (a.get(c), b.get(c)) else {
                continue;
            };
            let (ea, eb) = (
                a.get(&e).copied().unwrap_or(f64::NAN),
                b.get(&e).copied().unwrap_or(f64::NAN),
            );
            let name = c.replace("binder_", "U_");
            writeln!(
                md,
                "| {} | {name} | {va:.4} ± {ea:.4} | {vb:.4} ± {eb:.4} | {:.2} |",
                a.get("T_start").copied().unwrap_or(f64::NAN),
                (va - vb) / ea.hypot(eb)
            )
            .unwrap();
        }
    }
    write_atomic(&out.join("agreement.md"), md.as_bytes())?;
    Ok(md)
}
