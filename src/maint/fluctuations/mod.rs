//! `demix-maint fluctuations-report`: what MODEL.md section 9's fluctuations do, measured
//! against independent references, into `docs/fluctuations/` (`fluctuations.md`, a CSV per
//! table, three pictures). Every number of the markdown is one of its CSVs'.

mod cost;
mod fdt;
mod lattice;
mod pair;
mod sections;

use demix::error::Error;
use demix::integrate::stochastic::PAIR_DEFAULT_MULTIPLE;
use demix::io::atomic::{writable_dir, write_atomic};
use std::path::Path;

/// One section of the report.
pub struct Section {
    /// Its heading.
    pub title: &'static str,
    /// Its sentences (numbers from its tables).
    pub text: String,
    /// Its tables.
    pub tables: Vec<Table>,
    /// Its pictures: file and caption.
    pub pictures: Vec<(String, String)>,
}

/// The lattice scale's default step of the pair scheme, as the run takes it.
fn pair_default(limit: f64) -> f64 {
    PAIR_DEFAULT_MULTIPLE * limit
}

/// A table: written as CSV (unrounded) and as markdown (rounded for reading).
pub struct Table {
    /// File stem of the CSV.
    pub name: &'static str,
    /// Column names.
    pub header: Vec<&'static str>,
    /// Rows: each cell's CSV text and its markdown text.
    pub rows: Vec<Vec<(String, String)>>,
}

impl Table {
    /// An empty table.
    pub fn new(name: &'static str, header: &[&'static str]) -> Self {
        Table {
            name,
            header: header.to_vec(),
            rows: Vec::new(),
        }
    }

    /// Adds a row.
    pub fn row(&mut self, cells: Vec<(String, String)>) {
        self.rows.push(cells);
    }

    fn csv(&self) -> String {
        let mut s = self.header.join(",") + "\n";
        for r in &self.rows {
            let cells: Vec<&str> = r.iter().map(|c| c.0.as_str()).collect();
            s += &(cells.join(",") + "\n");
        }
        s
    }

    fn markdown(&self) -> String {
        let mut s = format!("| {} |\n|", self.header.join(" | "));
        s += &"---|".repeat(self.header.len());
        s += "\n";
        for r in &self.rows {
            let cells: Vec<&str> = r.iter().map(|c| c.1.as_str()).collect();
            s += &format!("| {} |\n", cells.join(" | "));
        }
        s
    }
}

/// A text cell.
pub fn text(s: impl Into<String>) -> (String, String) {
    let s = s.into();
    (s.clone(), s)
}

/// A number: shortest round-trip in the CSV, `digits` significant in the markdown.
pub fn num(v: f64, digits: usize) -> (String, String) {
    let csv = if v.is_finite() {
        demix::number::fmt_f64(v)
    } else {
        String::new()
    };
    let md = if !v.is_finite() {
        "-".into()
    } else if v == 0.0 || (v.abs() >= 1e-3 && v.abs() < 1e5) {
        let mag = if v == 0.0 {
            0
        } else {
            v.abs().log10().floor() as i32
        };
        let dec = (digits as i32 - 1 - mag).max(0) as usize;
        format!("{v:.dec$}")
    } else {
        format!("{v:.prec$e}", prec = digits.saturating_sub(1))
    };
    (csv, md)
}

/// A relative deviation in per cent with its standard error: `+1.23 +- 0.45 %`.
pub fn deviation(v: f64, se: f64, want: f64) -> (String, String) {
    let (d, e) = (100.0 * (v / want - 1.0), 100.0 * se / want.abs());
    (
        demix::number::fmt_f64(d).to_string(),
        format!("{d:+.2} ± {e:.2} %"),
    )
}

/// Runs every section into `out` and writes the report.
pub fn report(out: &Path, quick: bool) -> Result<(), Error> {
    writable_dir(out)?;
    let work = out.join("work");
    writable_dir(&work)?;
    let t0 = std::time::Instant::now();
    let mut md = String::new();
    let sections = sections::all(&work, out, quick)?;
    for s in &sections {
        md += &format!("## {}\n\n{}\n\n", s.title, s.text);
        for t in &s.tables {
            md += &t.markdown();
            md += &format!("\n*([{0}.csv]({0}.csv))*\n\n", t.name);
            write_atomic(&out.join(format!("{}.csv", t.name)), t.csv().as_bytes())?;
        }
        for (pic, caption) in &s.pictures {
            md += &format!("![{caption}]({pic})\n\n*{caption}*\n\n");
        }
    }
    let head = format!(
        "# Thermal fluctuations, measured\n\nWritten by `demix-maint fluctuations-report{}` \
         (`make fluctuations-report`) in {:.0} s on {}. MODEL.md section 9's fluctuating \
         equations, each claim against an independent reference: quadrature of \
         `exp(S / k_B)`, the Gaussian theory, `demix sample`'s Monte Carlo, the deterministic \
         linear theory. Statistical errors are standard errors (of independent blocks, or \
         of outputs spaced half a relaxation time apart); the runs' directories are in \
         `work/` (not committed).\n\n",
        if quick { " --quick" } else { "" },
        t0.elapsed().as_secs_f64(),
        machine()
    );
    write_atomic(&out.join("fluctuations.md"), (head + &md).as_bytes())
}

/// The processor and its cores, as Linux names them.
pub(crate) fn machine() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = info
        .lines()
        .find_map(|l| {
            l.strip_prefix("model name")
                .map(|r| r.trim_start_matches([' ', '\t', ':']))
        })
        .unwrap_or("an unknown processor")
        .to_string();
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{model} ({cores} cores)")
}
