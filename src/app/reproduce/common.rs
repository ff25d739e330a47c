//! What the figures share: a case run (or reused, or resumed) from a shipped scene, the quick
//! mode's reductions as overrides, the Table I runs, and a figure's CSV and PNG.

use super::summary_read::{self, Summary};
use super::Options;
use crate::app::run::{self, RunOptions};
use crate::error::{Error, SnapshotProblem};
use crate::io::atomic::write_atomic;
use crate::io::plot::{plot, Axis, Frame, Series};
use crate::io::snapshot::{read_x, snapshot_path, Format};
use crate::number::fmt_f64;
use crate::scene::{self, Scene};
use std::path::{Path, PathBuf};

/// The lattice side of the quick mode's reduced runs.
pub const QUICK_SIDE: usize = 16;
/// The box of the quick mode's reduced runs (the paper's `N0 = 9.49` on a 16x16 lattice).
pub const QUICK_BOX: f64 = 90.0;

/// The shipped scenes of the paper's Table I, E1 to E9.
const TABLE_I: [&str; 9] = ["e1", "e2", "e3", "e4", "e5", "e6", "e7", "e8", "e9"];

/// How the quick mode runs a Table I scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QuickTableRun {
    /// On the scene's own lattice (it takes a few seconds).
    Own,
    /// On the reduced `QUICK_SIDE` lattice, with this seed.
    Reduced {
        /// The seed of the initial perturbation.
        seed: u64,
    },
}

/// The quick mode's choice for each Table I scene. E2, E3 and E4 share `T_init` and `x`
/// and differ in the paper only in size (1024, 4096 and 16384 particles at the same `N0`),
/// so one reduced lattice and seed would run one case three times: E2 and E3 keep their own
/// lattices (a few seconds each), E4's 128x128 is left to the full mode and its reduced run
/// takes its own seed. The others differ in `T_init` or `x` and all run reduced.
pub fn quick_table_run(name: &str) -> QuickTableRun {
    match name {
        "e2" | "e3" => QuickTableRun::Own,
        "e4" => QuickTableRun::Reduced { seed: 4 },
        _ => QuickTableRun::Reduced { seed: 1 },
    }
}

/// A finished run: its summary and trace.
pub struct Case {
    /// The run's directory.
    pub dir: PathBuf,
    /// What the reproduction reads of its `summary.json`.
    pub summary: Summary,
    trace: Vec<Vec<f64>>,
    header: Vec<String>,
}

impl Case {
    /// Reads the finished run in `dir`.
    fn read(dir: PathBuf) -> Result<Case, Error> {
        let summary = summary_read::read(&dir)?;
        let path = dir.join("trace.csv");
        let (header, trace) =
            read_csv(&path).map_err(|problem| Error::ReadBack { path, problem })?;
        Ok(Case {
            dir,
            summary,
            trace,
            header,
        })
    }

    /// The trace column `name`, one value per output.
    pub fn col(&self, name: &str) -> Vec<f64> {
        let k = self
            .header
            .iter()
            .position(|h| h == name)
            .expect("trace column");
        self.trace.iter().map(|r| r[k]).collect()
    }

    /// The number of outputs in the trace.
    pub fn outputs(&self) -> usize {
        self.trace.len()
    }

    /// The `x` of every particle in snapshot `k`, in whichever format the run wrote it
    /// (a binary one first, as `demix analyze` reads them).
    pub fn snapshot_x(&self, k: usize) -> Result<Vec<f64>, Error> {
        let snaps = self.dir.join("snapshots");
        let path = [Format::Npy, Format::Vti, Format::Csv]
            .into_iter()
            .map(|f| snapshot_path(&snaps, k, f))
            .find(|p| p.is_file())
            .unwrap_or_else(|| snapshot_path(&snaps, k, Format::Csv));
        read_x(&path).map_err(|problem| Error::ReadBack { path, problem })
    }
}

/// The header and rows of the CSV file `path` (a field that is not a number reads as NaN).
fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), SnapshotProblem> {
    let csv_problem = |e: csv::Error| SnapshotProblem::Csv(e.to_string());
    let mut r = csv::Reader::from_path(path).map_err(csv_problem)?;
    let header = r
        .headers()
        .map_err(csv_problem)?
        .iter()
        .map(String::from)
        .collect();
    let rows = r
        .records()
        .map(|rec| {
            rec.map(|rec| rec.iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect())
                .map_err(csv_problem)
        })
        .collect::<Result<_, _>>()?;
    Ok((header, rows))
}

/// The reproduction's options, and the cases run under them.
pub struct Ctx<'a> {
    /// The options of `demix reproduce`.
    pub opts: &'a Options,
}

impl Ctx<'_> {
    /// A progress line, unless quiet.
    pub fn say(&self, m: &str) {
        if !self.opts.quiet {
            eprintln!("demix reproduce: {m}");
        }
    }

    /// Runs (or reuses, or resumes) the shipped scene `base` with `sets` as case `name`.
    pub fn case(&self, name: &str, base: &str, sets: &[String]) -> Result<Case, Error> {
        let dir = self.opts.out.join("runs").join(name);
        if !summary_read::is_complete(&dir) {
            if crate::io::checkpoint::exists(&dir) {
                self.say(&format!("{name}: resuming"));
                run::resume(&dir, true, self.opts.interrupt.clone())?;
            } else {
                self.say(&format!("{name}: running"));
                let sc = scene::parse(&scene::load_text(base)?, sets)?.validate()?;
                let o = RunOptions {
                    out: dir.clone(),
                    force: true,
                    init: None,
                    quiet: true,
                    interrupt: self.opts.interrupt.clone(),
                };
                run::run(sc, &o)?;
            }
        }
        Case::read(dir)
    }

    /// The quick mode's reduction of a shipped scene's lattice to `QUICK_SIDE` and
    /// `QUICK_BOX`; none in full mode.
    pub fn reduced_lattice(&self) -> Vec<String> {
        self.quick_lattice(QUICK_SIDE, QUICK_BOX)
    }

    /// Overrides to an `n`x`n` lattice in box `l` in quick mode; none in full mode.
    pub fn quick_lattice(&self, n: usize, l: f64) -> Vec<String> {
        if self.opts.quick {
            lattice(n, l)
        } else {
            vec![]
        }
    }

    /// The horizon of the long runs: 10^6 in quick mode, 2 10^6 in full.
    pub fn t_end(&self) -> f64 {
        if self.opts.quick {
            1e6
        } else {
            2e6
        }
    }
}

/// Overrides to an `n`x`n` lattice in box `l`.
pub fn lattice(n: usize, l: f64) -> Vec<String> {
    vec![
        format!("lattice.particles_per_side={n}"),
        format!("lattice.box={l}"),
    ]
}

/// The shipped scene `name`, as its file says.
pub fn shipped(name: &str) -> Result<Scene, Error> {
    Ok(scene::parse(&scene::load_text(name)?, &[])?)
}

/// The override that puts the baths of `sc` where they lie in a box `factor` times its own.
pub fn scaled_baths(sc: &Scene, factor: f64) -> String {
    let mut baths = sc.baths.clone();
    for b in &mut baths {
        b.shape.scale(factor);
    }
    format!(
        "baths={}",
        serde_json::to_string(&baths).expect("baths serialise")
    )
}

/// One run of Table I.
pub struct TableRun {
    /// The scene's name, `e1` to `e9`.
    pub name: String,
    /// The scene as run (the shipped one with the reproduction's overrides).
    pub scene: Scene,
    /// The finished run.
    pub case: Case,
}

impl TableRun {
    /// Its initial temperature.
    pub fn t_init(&self) -> f64 {
        self.scene.initial.temperature.unwrap_or(f64::NAN)
    }

    /// Its mean mass fraction.
    pub fn x(&self) -> f64 {
        self.scene.initial.mass_fraction
    }

    /// Its lattice and seed, for the report.
    pub fn lattice_label(&self) -> String {
        lattice_label(&self.scene)
    }
}

/// The lattice and seed of `sc` as `n x n, box L, seed s`, for the report.
pub fn lattice_label(sc: &Scene) -> String {
    let l = &sc.lattice;
    format!(
        "{n}x{n}, box {}, seed {}",
        l.side,
        sc.initial.seed,
        n = l.particles_per_side
    )
}

/// The overrides of the Table I scene `name`: tight tolerances (so that the plateau's
/// entropy is not lost in the integration error), horizon `t_end`, and in quick mode the
/// lattice and seed [`quick_table_run`] gives.
pub fn table1_overrides(name: &str, quick: bool, t_end: f64) -> Vec<String> {
    let mut sets = match (quick, quick_table_run(name)) {
        (false, _) | (true, QuickTableRun::Own) => vec![],
        (true, QuickTableRun::Reduced { seed }) => {
            let mut s = lattice(QUICK_SIDE, QUICK_BOX);
            s.push(format!("initial.seed={seed}"));
            s
        }
    };
    sets.push(format!("run.t_end={t_end}"));
    sets.push("run.outputs=50".into());
    sets.push("run.first_output=10".into());
    sets.push("run.snapshots=2".into());
    sets.push("solver.rtol=1e-9".into());
    sets.push("solver.atol=1e-12".into());
    sets
}

/// Runs E1-E9 from their shipped scenes with [`table1_overrides`].
pub fn table1(cx: &Ctx) -> Result<Vec<TableRun>, Error> {
    let mut runs = Vec::new();
    for name in TABLE_I {
        let sets = table1_overrides(name, cx.opts.quick, cx.t_end());
        runs.push(TableRun {
            name: name.to_string(),
            scene: scene::parse(&scene::load_text(name)?, &sets)?,
            case: cx.case(name, name, &sets)?,
        });
    }
    Ok(runs)
}

/// Creates the figure directory `OUT/name`.
pub fn figure_dir(out: &Path, name: &str) -> Result<PathBuf, Error> {
    let dir = out.join(name);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(format!("creating {name}"), e))?;
    Ok(dir)
}

/// Writes a figure's data as `dir/stem.csv` (`header`, then `rows`) and its plot as
/// `dir/stem.png`.
pub fn write_figure(
    dir: &Path,
    stem: &str,
    header: &str,
    rows: &[Vec<f64>],
    frame: &Frame,
    series: &[Series],
) -> Result<(), Error> {
    write_csv(dir, stem, header, rows)?;
    plot(&dir.join(format!("{stem}.png")), frame, series)
}

/// Writes `dir/stem.csv`: `header`, then `rows`.
pub fn write_csv(dir: &Path, stem: &str, header: &str, rows: &[Vec<f64>]) -> Result<(), Error> {
    let mut s = String::from(header);
    s.push('\n');
    for r in rows {
        s.push_str(&r.iter().map(|v| fmt_f64(*v)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    write_atomic(&dir.join(format!("{stem}.csv")), s.as_bytes())
}

/// The frame of a histogram plot titled `title`.
pub fn histogram_frame(title: &str) -> Frame<'_> {
    Frame::new(
        title,
        Axis::linear("x"),
        Axis::linear("fraction of particles"),
    )
}

/// Histograms of `x` (50 bins on [0, 1]), as CSV rows `key, x, fraction` and plot series.
#[derive(Default)]
pub struct Histograms {
    /// `key, bin centre, fraction of particles`.
    pub rows: Vec<Vec<f64>>,
    /// One line per histogram.
    pub series: Vec<Series>,
}

impl Histograms {
    /// Adds the histogram of `x` under `key` (the first CSV column) and `label`.
    pub fn add(&mut self, key: f64, label: String, x: &[f64]) {
        let h = histogram(x, 50);
        for (b, v) in &h {
            self.rows.push(vec![key, *b, *v]);
        }
        self.series.push(Series::line(label, h));
    }
}

/// The fraction of `x` in each of `bins` equal bins on [0, 1], at the bin centres.
fn histogram(x: &[f64], bins: usize) -> Vec<(f64, f64)> {
    let mut h = vec![0.0; bins];
    for &v in x {
        let k = ((v * bins as f64) as usize).min(bins - 1);
        h[k] += 1.0;
    }
    h.iter()
        .enumerate()
        .map(|(k, c)| ((k as f64 + 0.5) / bins as f64, c / x.len() as f64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::BathShape;

    #[test]
    fn table_i_scenes_give_temperature_and_mass_fraction() {
        for name in TABLE_I {
            let sc = shipped(name).unwrap();
            assert!(sc.description.starts_with("Paper Table I"), "{name}");
            assert!(sc.initial.temperature.is_some(), "{name}");
        }
    }

    /// The scene a Table I case runs, without its name and description.
    fn physics(name: &str, quick: bool) -> Scene {
        let sets = table1_overrides(name, quick, 1e6);
        let mut sc = scene::parse(&scene::load_text(name).unwrap(), &sets).unwrap();
        sc.name.clear();
        sc.description.clear();
        sc
    }

    #[test]
    fn table_i_cases_are_distinct_runs_in_both_modes() {
        for quick in [true, false] {
            for (k, a) in TABLE_I.iter().enumerate() {
                for b in &TABLE_I[k + 1..] {
                    assert_ne!(physics(a, quick), physics(b, quick), "{a} and {b}");
                }
            }
        }
        // E2-E4 differ from each other in the lattice or the seed alone.
        let e3 = physics("e3", true);
        assert_eq!(e3.lattice.particles_per_side, 64, "E3 on its own lattice");
        assert_eq!(physics("e2", true).lattice.particles_per_side, 32);
        let e4 = physics("e4", true);
        assert_eq!(e4.lattice.particles_per_side, QUICK_SIDE);
        assert_ne!(e4.initial.seed, physics("e5", true).initial.seed);
    }

    #[test]
    fn scaled_baths_move_with_the_box() {
        let sc = shipped("fig12").unwrap();
        let text = scene::load_text("fig12").unwrap();
        let half = scene::parse(&text, &[scaled_baths(&sc, 0.5)]).unwrap();
        assert_eq!(
            half.baths[0].shape,
            BathShape::Point {
                position: vec![90.0, 90.0]
            }
        );
        assert_eq!(half.baths[0].temperature, sc.baths[0].temperature);
        assert_eq!(half.baths[0].mode, sc.baths[0].mode);
    }

    #[test]
    fn histogram_fractions_sum_to_one() {
        let h = histogram(&[0.0, 0.01, 0.5, 0.999, 1.0], 50);
        assert_eq!(h.len(), 50);
        assert!((h.iter().map(|p| p.1).sum::<f64>() - 1.0).abs() < 1e-15);
        assert_eq!(h[0], (0.01, 0.4));
        assert_eq!(h[49].1, 0.4);
    }
}
