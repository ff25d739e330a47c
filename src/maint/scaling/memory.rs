//! Memory per particle, measured from production runs: a child `demix run` of a bench
//! lattice, its peak resident set (measured by `child`),
//! at two sizes; the difference over the difference in particles is the memory per
//! particle, free of the executable's fixed overhead.

use crate::child::run_measured;
use demix::bench::Lat;
use demix::error::Error;
use demix::scene::LinearSpec;
use std::path::Path;
use std::process::Command;

/// One measured pair of runs.
#[derive(Clone, Debug)]
pub(super) struct MemPoint {
    /// The linear solver of the runs.
    pub linear: LinearSpec,
    /// The smaller and the larger lattice.
    pub small: Lat,
    pub large: Lat,
    /// Their peak resident sets, bytes.
    pub peak_small: f64,
    pub peak_large: f64,
}

impl MemPoint {
    /// Bytes per particle: the peak's growth over the growth in particles.
    pub fn per_particle(&self) -> f64 {
        (self.peak_large - self.peak_small)
            / (self.large.particles() as f64 - self.small.particles() as f64)
    }
}

/// The pairs of lattices measured: the matrix-free solver at sizes where the fixed
/// overhead is small against the lattice, faer at sizes its LU reaches in seconds.
fn cases(quick: bool) -> Vec<(LinearSpec, Lat, Lat)> {
    let lat = |dim, q, n| Lat { dim, q, n };
    let mf = LinearSpec::GmresFft;
    if quick {
        return vec![
            (mf, lat(2, true, 32), lat(2, true, 64)),
            (LinearSpec::Faer, lat(2, true, 16), lat(2, true, 32)),
        ];
    }
    let mut v = Vec::new();
    for q in [false, true] {
        v.push((mf, lat(2, q, 128), lat(2, q, 256)));
        v.push((mf, lat(3, q, 16), lat(3, q, 32)));
        v.push((LinearSpec::Faer, lat(2, q, 32), lat(2, q, 64)));
    }
    v
}

/// Runs `demix run` on `lat` with `linear` into `scratch`; its peak resident set, bytes.
fn peak_rss(demix: &Path, lat: Lat, linear: LinearSpec, scratch: &Path) -> Result<f64, Error> {
    let dir = scratch.join(format!("{}-{}-{}", lat.pattern(), lat.n, linear.name()));
    let mut cmd = Command::new(demix);
    cmd.args([
        "run",
        demix::bench::BASE_SCENE,
        "--quiet",
        "--force",
        "--out",
    ])
    .arg(&dir);
    for o in lat.overrides(linear, 10.0) {
        cmd.args(["--set", &o]);
    }
    let what = format!("running {} for {}", demix.display(), lat.id(linear.name()));
    Ok(run_measured(cmd, &what)?.peak_bytes)
}

/// Measures every case; the child runs' outputs go to a temporary directory, removed after.
pub(super) fn measure(demix: &Path, quick: bool) -> Result<Vec<MemPoint>, Error> {
    let scratch = std::env::temp_dir().join(format!("demix-scaling-{}", std::process::id()));
    let mut v = Vec::new();
    for (linear, small, large) in cases(quick) {
        eprintln!(
            "scaling-report: peak memory of demix run, {} n = {} and {} ({})",
            small.pattern(),
            small.n,
            large.n,
            linear.name()
        );
        let peak_small = peak_rss(demix, small, linear, &scratch)?;
        let peak_large = peak_rss(demix, large, linear, &scratch)?;
        v.push(MemPoint {
            linear,
            small,
            large,
            peak_small,
            peak_large,
        });
    }
    std::fs::remove_dir_all(&scratch)
        .map_err(|e| Error::io(format!("removing {}", scratch.display()), e))?;
    Ok(v)
}
