//! The kernel-scaling report, `demix-maint scaling-report`: reads the timings that
//! `cargo bench --bench kernels` left in criterion's output directory
//! (`<criterion-dir>/<kernel>/<pattern>/<particles>/new/estimates.json`, criterion's
//! documented output), measures the peak memory of child `demix run`s itself, and writes
//! `scaling.md` (tables, fitted exponents `time ~ N^p`, the faer / FFT-GMRES crossover,
//! memory per particle, the RHS memory-bandwidth ratio), `scaling.csv` and `scaling.png`.
//!
//! The lattices, their scenes and the kernel names are the bench's (`demix::bench`).

mod measure;
mod memory;
mod plot;
mod tables;

use demix::bench::lattices;
use demix::error::{Error, ReportProblem};
use std::path::PathBuf;

/// What `demix-maint scaling-report` reads and writes.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    /// Criterion's output directory (`target/criterion`).
    pub criterion_dir: PathBuf,
    /// Where scaling.md, scaling.csv and scaling.png go.
    pub out: PathBuf,
    /// The `demix` executable run as a child to measure peak memory; `None` skips it.
    pub demix: Option<PathBuf>,
    /// Report the quick lattices only (after `DEMIX_BENCH_QUICK=1 cargo bench`).
    pub quick: bool,
}

/// Writes the report into `opts.out` and returns its markdown.
pub fn report(opts: &ReportOptions) -> Result<String, Error> {
    let lats = lattices(opts.quick);
    let facts: Vec<tables::Facts> = lats
        .iter()
        .map(|&lat| tables::Facts::of(lat))
        .collect::<Result<_, _>>()?;
    let rows = measure::read_estimates(&opts.criterion_dir, &lats)?;
    if rows.is_empty() {
        return Err(Error::Report(ReportProblem::NoEstimates(
            opts.criterion_dir.clone(),
        )));
    }
    let machine = measure::Machine::read(&opts.criterion_dir);
    let mem = match &opts.demix {
        Some(exe) => memory::measure(exe, opts.quick)?,
        None => Vec::new(),
    };
    let md = tables::markdown(&rows, &facts, &machine, &mem);
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| Error::io(format!("creating {}", opts.out.display()), e))?;
    let path = |f: &str| opts.out.join(f);
    plot::write_csv(&path("scaling.csv"), &rows, &facts)?;
    plot::plot(&path("scaling.png"), &rows).map_err(|e| Error::Picture {
        path: path("scaling.png"),
        message: e.to_string(),
        encoding: false,
    })?;
    demix::io::atomic::write_atomic(&path("scaling.md"), md.as_bytes())?;
    Ok(md)
}
