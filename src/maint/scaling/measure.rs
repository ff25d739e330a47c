//! Reading what the bench left in criterion's output directory, and the machine.

use demix::bench::{Lat, KERNELS, STREAM_BYTES};
use demix::error::{Error, ReportProblem};
use serde::Deserialize;
use std::path::Path;
use std::time::SystemTime;

/// criterion's `new/estimates.json`, the part read here.
#[derive(Deserialize)]
struct Estimates {
    mean: Statistic,
}

#[derive(Deserialize)]
struct Statistic {
    point_estimate: f64,
    confidence_interval: Interval,
}

#[derive(Deserialize)]
struct Interval {
    lower_bound: f64,
    upper_bound: f64,
}

/// criterion's `new/sample.json`: iterations and total time, ns, of each sample.
#[derive(Deserialize)]
struct Sample {
    iters: Vec<f64>,
    times: Vec<f64>,
}

/// criterion's mean time per call, ns, and its 95% interval.
#[derive(Clone, Copy, Debug)]
pub(super) struct Estimate {
    pub mean_ns: f64,
    pub lo_ns: f64,
    pub hi_ns: f64,
}

/// One measured benchmark.
#[derive(Clone, Debug)]
pub(super) struct Row {
    pub kernel: &'static str,
    pub lat: Lat,
    pub e: Estimate,
    /// Samples criterion took.
    pub samples: usize,
    /// When criterion wrote the estimate.
    pub written: SystemTime,
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Option<T>, Error> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(format!("reading {}", path.display()), e)),
    };
    serde_json::from_str(&text).map(Some).map_err(|e| {
        Error::Report(ReportProblem::Format {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    })
}

/// Every benchmark of `lats` that has an estimate under `dir`, in kernel order.
pub(super) fn read_estimates(dir: &Path, lats: &[Lat]) -> Result<Vec<Row>, Error> {
    let mut rows = Vec::new();
    for (kernel, _) in KERNELS {
        for &lat in lats {
            let base = dir.join(lat.id(kernel)).join("new");
            let path = base.join("estimates.json");
            let Some(est) = read_json::<Estimates>(&path)? else {
                continue;
            };
            let samples =
                read_json::<Sample>(&base.join("sample.json"))?.map_or(0, |s| s.iters.len());
            let written = std::fs::metadata(&path)
                .and_then(|m| m.modified())
                .map_err(|e| Error::io(format!("reading {}", path.display()), e))?;
            let m = est.mean;
            rows.push(Row {
                kernel,
                lat,
                e: Estimate {
                    mean_ns: m.point_estimate,
                    lo_ns: m.confidence_interval.lower_bound,
                    hi_ns: m.confidence_interval.upper_bound,
                },
                samples,
                written,
            });
        }
    }
    Ok(rows)
}

/// The fastest sample's time per iteration of benchmark `id` (best of the samples), ns.
fn best_sample(dir: &Path, id: &str) -> Option<f64> {
    let s: Sample = read_json(&dir.join(id).join("new/sample.json")).ok()??;
    s.iters
        .iter()
        .zip(&s.times)
        .map(|(i, t)| t / i)
        .min_by(f64::total_cmp)
}

/// The machine the report runs on and the bench's bandwidth measurements.
pub(super) struct Machine {
    /// CPU model and logical CPUs.
    pub cpu: String,
    /// Read bandwidth (parallel sum), bytes/s.
    pub sum_bw: Option<f64>,
    /// Copy bandwidth (read + write counted), bytes/s.
    pub copy_bw: Option<f64>,
}

impl Machine {
    /// `/proc/cpuinfo` and the bandwidth benchmarks under `dir`.
    pub fn read(dir: &Path) -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|m| m.trim().to_string())
            })
            .unwrap_or_else(|| "unknown CPU".into());
        let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
        let bw = |id: &str, bytes: f64| {
            best_sample(dir, &format!("bandwidth/{id}/{STREAM_BYTES}"))
                .map(|ns| bytes / (ns * 1e-9))
        };
        Machine {
            cpu: format!("{cpu}, {cpus} logical CPUs"),
            sum_bw: bw("sum", STREAM_BYTES as f64),
            copy_bw: bw("copy", 2.0 * STREAM_BYTES as f64),
        }
    }
}
