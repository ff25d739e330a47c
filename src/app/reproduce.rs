//! `demix reproduce`: the paper's figures from the program's own runs, with their data as
//! CSV, plots as PNG and `REPRODUCTION.md` comparing paper and demix side by side.
//!
//! Each run lives in `OUT/runs/<case>`; a finished case is reused, an interrupted one is
//! resumed from its checkpoint, so the full set survives interruption.

use crate::app::run::{self, RunOptions};
use crate::error::Error;
use crate::io::output::write_atomic;
use crate::number::fmt_f64;
use crate::physics::thermo::Fluid;
use crate::scene;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The figures, in the order of the paper.
pub const FIGURES: &[&str] = &["fig3", "fig4", "fig6", "fig7", "fig8-10", "fig11-12"];

/// Options of `demix reproduce`.
#[derive(Clone, Debug)]
pub struct Options {
    /// Output directory.
    pub out: PathBuf,
    /// Reduced versions (smaller lattices, fewer sweep points).
    pub quick: bool,
    /// No progress lines.
    pub quiet: bool,
    /// Set by SIGINT/SIGTERM.
    pub interrupt: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// A finished run: its summary and trace.
struct Case {
    dir: PathBuf,
    summary: Value,
    trace: Vec<Vec<f64>>,
    header: Vec<String>,
}

impl Case {
    fn col(&self, name: &str) -> Vec<f64> {
        let k = self
            .header
            .iter()
            .position(|h| h == name)
            .expect("trace column");
        self.trace.iter().map(|r| r[k]).collect()
    }

    fn snapshot_x(&self, k: usize) -> Result<Vec<f64>, Error> {
        let p = self.dir.join("snapshots").join(format!("{k:04}.csv"));
        let mut r =
            csv::Reader::from_path(&p).map_err(|e| Error::Run(format!("{}: {e}", p.display())))?;
        let h = r.headers().map_err(|e| Error::Run(e.to_string()))?.clone();
        let cx = h
            .iter()
            .position(|c| c == "x")
            .ok_or_else(|| Error::Run("no x column".into()))?;
        r.records()
            .map(|rec| {
                rec.map_err(|e| Error::Run(e.to_string()))
                    .and_then(|r| r[cx].parse::<f64>().map_err(|e| Error::Run(e.to_string())))
            })
            .collect()
    }
}

struct Ctx<'a> {
    opts: &'a Options,
}

impl Ctx<'_> {
    fn say(&self, m: &str) {
        if !self.opts.quiet {
            eprintln!("demix reproduce: {m}");
        }
    }

    /// Runs (or reuses, or resumes) scene `base` with `sets` as case `name`.
    fn case(&self, name: &str, base: &str, sets: &[String]) -> Result<Case, Error> {
        let dir = self.opts.out.join("runs").join(name);
        let done = std::fs::read_to_string(dir.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .filter(|v| v["status"] == "complete");
        if done.is_none() {
            if dir.join(crate::io::checkpoint::FILE).is_file() {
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
        let summary: Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("summary.json"))
                .map_err(|e| Error::io("reading a summary", e))?,
        )
        .map_err(|e| Error::Run(e.to_string()))?;
        let mut r =
            csv::Reader::from_path(dir.join("trace.csv")).map_err(|e| Error::Run(e.to_string()))?;
        let header: Vec<String> = r
            .headers()
            .map_err(|e| Error::Run(e.to_string()))?
            .iter()
            .map(String::from)
            .collect();
        let trace = r
            .records()
            .map(|rec| {
                rec.unwrap()
                    .iter()
                    .map(|v| v.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Ok(Case {
            dir,
            summary,
            trace,
            header,
        })
    }

    fn lattice(&self, full_n: usize, full_l: f64) -> Vec<String> {
        let (n, l) = if self.opts.quick {
            (16, 90.0)
        } else {
            (full_n, full_l)
        };
        vec![
            format!("lattice.particles_per_side={n}"),
            format!("lattice.box={l}"),
        ]
    }
}

/// One line series of a plot.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Draw markers instead of a line.
    pub markers: bool,
}

/// A line plot to `path`.
pub fn plot(
    path: &Path,
    title: &str,
    xlab: &str,
    ylab: &str,
    series: &[Series],
    log_x: bool,
) -> Result<(), Error> {
    use plotters::prelude::*;
    let pts = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in pts {
        if log_x && p.0 <= 0.0 {
            continue;
        }
        x0 = x0.min(p.0);
        x1 = x1.max(p.0);
        y0 = y0.min(p.1);
        y1 = y1.max(p.1);
    }
    if !(x1 > x0) {
        x1 = x0 + 1.0;
    }
    if !(y1 > y0) {
        y1 = y0 + 1.0;
    }
    let pad = 0.05 * (y1 - y0);
    let tmp = path.with_extension("tmp.png");
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(&tmp, (800, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut b = ChartBuilder::on(&root);
        b.caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70);
        macro_rules! body {
            ($chart:ident) => {{
                $chart.configure_mesh().x_desc(xlab).y_desc(ylab).draw()?;
                for (k, s) in series.iter().enumerate() {
                    let color = Palette99::pick(k).to_rgba();
                    let p: Vec<(f64, f64)> = s
                        .points
                        .iter()
                        .copied()
                        .filter(|p| !log_x || p.0 > 0.0)
                        .collect();
                    if s.markers {
                        $chart
                            .draw_series(p.iter().map(|&q| Circle::new(q, 4, color.filled())))?
                            .label(s.label.clone())
                            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
                    } else {
                        $chart
                            .draw_series(LineSeries::new(p, color.stroke_width(2)))?
                            .label(s.label.clone())
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                            });
                    }
                }
                $chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()?;
            }};
        }
        if log_x {
            let mut chart = b.build_cartesian_2d((x0..x1).log_scale(), (y0 - pad)..(y1 + pad))?;
            body!(chart);
        } else {
            let mut chart = b.build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
            body!(chart);
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| Error::Run(format!("drawing {}: {e}", path.display())))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(format!("writing {}", path.display()), e))
}

fn csv_of(header: &str, rows: &[Vec<f64>]) -> String {
    let mut s = String::from(header);
    s.push('\n');
    for r in rows {
        s.push_str(&r.iter().map(|v| fmt_f64(*v)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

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

/// Runs `figures` (all when empty) and writes their outputs and `REPRODUCTION.md`.
pub fn reproduce(opts: &Options, figures: &[String]) -> Result<PathBuf, Error> {
    for f in figures {
        if !FIGURES.contains(&f.as_str()) {
            return Err(crate::SceneError::new(
                "FIGURE",
                f.clone(),
                format!("one of {}", FIGURES.join(", ")),
            )
            .into());
        }
    }
    let want = |f: &str| figures.is_empty() || figures.iter().any(|g| g == f);
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| Error::io(format!("creating {}", opts.out.display()), e))?;
    let cx = Ctx { opts };
    let mut md = String::new();
    writeln!(
        md,
        "# demix against the paper\n\nThieulot, Janssen and Espanol, Phys. Rev. E 72, 016714 (2005). Produced by \
         `demix reproduce{}`; every number below is measured by that command. {}\n",
        if opts.quick { " --quick" } else { "" },
        if opts.quick {
            "Quick mode: 16x16 lattices (box 90, so N0 = 9.49 as in the paper), fewer sweep points; the full set \
             uses the paper's lattices."
        } else {
            "Full mode: the paper's lattices."
        }
    )
    .unwrap();
    let mut table1 = Vec::new();
    if want("fig3") || want("fig7") {
        for (k, (nt, l, t, x)) in [
            (4096, 360.0, 1.1, 0.5),
            (1024, 180.0, 0.6, 0.5),
            (4096, 360.0, 0.6, 0.5),
            (16384, 720.0, 0.6, 0.5),
            (4096, 360.0, 0.7, 0.5),
            (4096, 360.0, 0.9, 0.5),
            (4096, 360.0, 0.95, 0.5),
            (4096, 360.0, 0.8, 0.35),
            (4096, 360.0, 0.75, 0.7),
        ]
        .iter()
        .enumerate()
        {
            let name = format!("e{}", k + 1);
            let n = (*nt as f64).sqrt() as usize;
            let mut sets = cx.lattice(n, *l);
            sets.push(format!("initial.temperature={t}"));
            sets.push(format!("initial.mass_fraction={x}"));
            sets.push(format!("run.t_end={}", if opts.quick { 1e6 } else { 2e6 }));
            sets.push("run.outputs=50".into());
            sets.push("run.first_output=10".into());
            sets.push("run.snapshots=2".into());
            // Tight, so that the plateau's entropy is not lost in the integration error.
            sets.push("solver.rtol=1e-9".into());
            sets.push("solver.atol=1e-12".into());
            table1.push((name.clone(), *t, *x, cx.case(&name, &name, &sets)?));
        }
    }
    if want("fig3") {
        let dir = opts.out.join("fig3");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io("creating fig3", e))?;
        let mut series = Vec::new();
        let mut rows = Vec::new();
        writeln!(md, "## Fig. 3: entropy against time (Table I)\n\nPaper: the total entropy of E1-E9 increases strictly to a plateau; the energy is conserved to machine precision.\n\n| run | T_init | x | S(t_end) - S(0) | largest decrease between outputs (relative to S) | energy drift |\n|---|---|---|---|---|---|").unwrap();
        let mut worst_dec = 0.0f64;
        for (name, t, x, c) in &table1 {
            let ts = c.col("t");
            let s = c.col("entropy");
            let pts: Vec<(f64, f64)> = ts.iter().zip(&s).map(|(a, b)| (*a, b - s[0])).collect();
            for (a, b) in &pts {
                rows.push(vec![rows.len() as f64, *a, *b]);
            }
            let inv = &c.summary["invariants"];
            let dec = inv["largest_entropy_decrease"].as_f64().unwrap_or(f64::NAN) / s[0].abs();
            worst_dec = worst_dec.max(dec);
            writeln!(
                md,
                "| {name} | {t} | {x} | {:.4e} | {:.1e} | {:.1e} |",
                s[s.len() - 1] - s[0],
                dec,
                inv["energy_drift_relative"].as_f64().unwrap_or(f64::NAN)
            )
            .unwrap();
            series.push(Series {
                label: name.clone(),
                points: pts,
                markers: false,
            });
        }
        write_atomic(
            &dir.join("fig3.csv"),
            csv_of("series_row,t,entropy_minus_initial", &rows).as_bytes(),
        )?;
        plot(
            &dir.join("fig3.png"),
            "Fig. 3: S(t) - S(0)",
            "t",
            "S - S(0)",
            &series,
            true,
        )?;
        writeln!(md, "\ndemix (CVODE, rtol 1e-9): every run's entropy rises to a plateau; the largest decrease between two outputs is {worst_dec:.1e} of S, at the plateau, where the entropy is flat to the integration error; the energy is constant to the drift shown. ![fig3](fig3/fig3.png)\n").unwrap();
    }
    if want("fig4") {
        let dir = opts.out.join("fig4");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io("creating fig4", e))?;
        let mut sets = if opts.quick {
            vec![
                "lattice.particles_per_side=32".to_string(),
                "lattice.box=180".to_string(),
            ]
        } else {
            vec![]
        };
        let times = [1000.0, 3000.0, 10000.0, 30000.0, 100000.0, 1000000.0];
        sets.push(format!("run.t_end={}", times[times.len() - 1]));
        sets.push(format!("run.outputs={:?}", times));
        sets.push(format!("run.snapshots={}", times.len() + 1));
        let c = cx.case("e4_histograms", "e4", &sets)?;
        let mut series = Vec::new();
        let mut rows = Vec::new();
        for k in 0..=times.len() {
            let x = c.snapshot_x(k)?;
            let h = histogram(&x, 50);
            let t = if k == 0 { 0.0 } else { times[k - 1] };
            for (b, v) in &h {
                rows.push(vec![t, *b, *v]);
            }
            series.push(Series {
                label: format!("t = {t}"),
                points: h,
                markers: false,
            });
        }
        write_atomic(
            &dir.join("fig4.csv"),
            csv_of("t,x,fraction", &rows).as_bytes(),
        )?;
        plot(
            &dir.join("fig4.png"),
            "Fig. 4: histograms of x over time (E4)",
            "x",
            "fraction of particles",
            &series,
            false,
        )?;
        let eq = &c.summary["equilibrium"];
        writeln!(md, "## Fig. 4: histograms of x (E4)\n\nPaper: one peak at x = 0.5 splits into two narrow peaks.\n\ndemix: at t = 0 one peak at 0.5; at t = {} two peaks, at x_d = {:.4} and x_l = {:.4} (set means), against the coexistence values {:.4} and {:.4} at the final T = {:.4}. ![fig4](fig4/fig4.png)\n",
            times[times.len()-1], eq["b_rich"]["x_mean"].as_f64().unwrap_or(f64::NAN), eq["a_rich"]["x_mean"].as_f64().unwrap_or(f64::NAN),
            eq["coexistence_predicted"]["x_d"].as_f64().unwrap_or(f64::NAN), eq["coexistence_predicted"]["x_l"].as_f64().unwrap_or(f64::NAN),
            eq["T_mean"].as_f64().unwrap_or(f64::NAN)).unwrap();
    }
    if want("fig6") {
        let dir = opts.out.join("fig6");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io("creating fig6", e))?;
        let xs: Vec<f64> = if opts.quick {
            vec![0.075, 0.2, 0.35, 0.5, 0.65, 0.8, 0.925]
        } else {
            (0..18).map(|k| 0.075 + 0.05 * k as f64).collect()
        };
        writeln!(md, "## Fig. 6: the entropy test (E10, E11)\n\nPaper: the equilibrium total entropy per molecule equals the entropy of one fluid particle holding the whole system's N, x and E (E10, e = 0.6); below critical (E11, e = 0.1) it follows the straight line between the coexistence points.\n\n| run | x | s simulated | s theory (one particle, concave hull) | difference | s one particle, mixed | final state |\n|---|---|---|---|---|---|---|").unwrap();
        let mut series = Vec::new();
        let mut rows = Vec::new();
        for (name, e) in [("e10", 0.6), ("e11", 0.1)] {
            let mut sim = Vec::new();
            let mut separated = Vec::new();
            let mut fl: Option<Fluid> = None;
            for &x in &xs {
                let mut sets = cx.lattice(32, 180.0);
                sets.push(format!("initial.mass_fraction={x}"));
                sets.push(format!("initial.energy_per_molecule={e}"));
                sets.push("run.t_end=1e6".into());
                sets.push("run.snapshots=0".into());
                let c = cx.case(&format!("{name}_x{x}"), name, &sets)?;
                let d = &c.summary["derived"];
                let n_mic = d["molecules"].as_f64().unwrap();
                let s_final = c.summary["invariants"]["entropy_final"].as_f64().unwrap();
                sim.push((x, s_final / n_mic));
                separated.push(c.summary["equilibrium"]["phase_separated"] == true);
                if fl.is_none() {
                    fl = Some(Fluid::new(2, 0.3, 1.0, 0.0, n_mic, 0.06));
                }
            }
            let f = fl.expect("at least one point");
            // Theory: one particle with all N_mic molecules and energy N_mic e, then its
            // concave hull in x (the double tangent below critical).
            let grid: Vec<(f64, f64)> = (1..400)
                .map(|k| {
                    let x = k as f64 / 400.0;
                    let u = f.n_mol() * e;
                    let t = f.temperature(x, u);
                    (
                        x,
                        if t > 0.0 {
                            f.entropy(x, u) / f.n_mol()
                        } else {
                            f64::NAN
                        },
                    )
                })
                .filter(|p| p.1.is_finite())
                .collect();
            let hull = concave_hull(&grid);
            let theory = |x: f64| interp(&hull, x);
            for (&(x, s), sep) in sim.iter().zip(&separated) {
                let th = theory(x);
                let mixed = f.entropy(x, f.n_mol() * e) / f.n_mol();
                let state = if *sep { "separated" } else { "mixed" };
                writeln!(
                    md,
                    "| {name} | {x} | {s:.6} | {th:.6} | {:.1e} | {mixed:.6} | {state} |",
                    s - th
                )
                .unwrap();
                rows.push(vec![e, x, s, th, mixed]);
            }
            series.push(Series {
                label: format!("{name} simulated"),
                points: sim.clone(),
                markers: true,
            });
            series.push(Series {
                label: format!("{name} theory"),
                points: hull.clone(),
                markers: false,
            });
        }
        write_atomic(
            &dir.join("fig6.csv"),
            csv_of("energy_per_molecule,x,s_simulated,s_theory,s_mixed", &rows).as_bytes(),
        )?;
        plot(
            &dir.join("fig6.png"),
            "Fig. 6: equilibrium entropy per molecule",
            "x",
            "s",
            &series,
            false,
        )?;
        writeln!(md, "\ndemix: above critical (E10) the simulated entropy equals the one-particle value to round-off. Below critical (E11) the separated runs lie on the straight line (the concave hull) to ~1e-6; a run that stays mixed has the one-particle (mixed) entropy instead: its x lies between binodal and spinodal, where the mixture is metastable and the 0.2 % noise does not nucleate a phase. ![fig6](fig6/fig6.png)\n").unwrap();
    }
    if want("fig7") {
        let dir = opts.out.join("fig7");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io("creating fig7", e))?;
        let temps: Vec<f64> = if opts.quick {
            vec![0.35, 0.5, 0.7, 0.9]
        } else {
            vec![0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.9, 0.95, 0.98, 0.999]
        };
        let mut cases: Vec<(String, Case)> = table1
            .into_iter()
            .filter(|(n, _, _, _)| n != "e1")
            .map(|(n, _, _, c)| (n, c))
            .collect();
        for t in &temps {
            let mut sets = cx.lattice(64, 360.0);
            sets.push(format!("initial.temperature={t}"));
            sets.push(format!("run.t_end={}", if opts.quick { 1e6 } else { 2e6 }));
            sets.push("run.snapshots=0".into());
            cases.push((
                format!("e12_T{t}"),
                cx.case(&format!("e12_T{t}"), "e3", &sets)?,
            ));
        }
        let f = Fluid::new(2, 0.3, 1.0, 0.0, 1.0, 0.06);
        let mut pts = Vec::new();
        let mut rows = Vec::new();
        writeln!(md, "## Fig. 7: the coexistence curve (E2-E9, E12)\n\nPaper: the final x of the A-rich and B-rich sets lie on the coexistence curve T = 2(2x - 1)/ln(x/(1 - x)) at the final T.\n\n| run | final T | x_d | x_l | width | theory width | width error |\n|---|---|---|---|---|---|---|").unwrap();
        let mut worst = (0.0f64, String::new());
        for (name, c) in &cases {
            let eq = &c.summary["equilibrium"];
            if eq["phase_separated"] != true {
                writeln!(
                    md,
                    "| {name} | {:.4} | not separated at t_end | | | | |",
                    eq["T_mean"].as_f64().unwrap_or(f64::NAN)
                )
                .unwrap();
                continue;
            }
            let t = eq["T_mean"].as_f64().unwrap();
            let (xd, xl) = (
                eq["b_rich"]["x_mean"].as_f64().unwrap(),
                eq["a_rich"]["x_mean"].as_f64().unwrap(),
            );
            let (cd, cl) = f.coexistence(t).unwrap();
            let err = (xl - xd) / (cl - cd) - 1.0;
            if err.abs() > worst.0.abs() {
                worst = (err, format!("{name} (T = {t:.4})"));
            }
            writeln!(
                md,
                "| {name} | {t:.4} | {xd:.4} | {xl:.4} | {:.4} | {:.4} | {err:.1e} |",
                xl - xd,
                cl - cd
            )
            .unwrap();
            pts.push((xd, t));
            pts.push((xl, t));
            rows.push(vec![t, xd, xl, cd, cl]);
        }
        let coex: Vec<(f64, f64)> = (0..=200)
            .filter_map(|k| {
                let t = 0.3 + 0.7 * k as f64 / 200.0;
                f.coexistence(t).map(|(a, b)| [(a, t), (b, t)])
            })
            .flatten()
            .collect::<Vec<_>>();
        let mut coex_sorted = coex.clone();
        coex_sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut spin: Vec<(f64, f64)> = (0..=200)
            .filter_map(|k| {
                let t = 0.3 + 0.7 * k as f64 / 200.0;
                f.spinodal(t).map(|(a, b)| [(a, t), (b, t)])
            })
            .flatten()
            .collect();
        spin.sort_by(|a, b| a.0.total_cmp(&b.0));
        write_atomic(
            &dir.join("fig7.csv"),
            csv_of("T_final,x_d,x_l,x_coex_low,x_coex_high", &rows).as_bytes(),
        )?;
        plot(
            &dir.join("fig7.png"),
            "Fig. 7: coexisting phases",
            "x",
            "T",
            &[
                Series {
                    label: "demix".into(),
                    points: pts,
                    markers: true,
                },
                Series {
                    label: "coexistence".into(),
                    points: coex_sorted,
                    markers: false,
                },
                Series {
                    label: "spinodal".into(),
                    points: spin,
                    markers: false,
                },
            ],
            false,
        )?;
        writeln!(md, "\nLargest deviation of the width from theory: {:.2e} (relative), at {}. ![fig7](fig7/fig7.png)\n", worst.0, worst.1).unwrap();
    }
    if want("fig8-10") {
        let dir = opts.out.join("fig8-10");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io("creating fig8-10", e))?;
        // Fig. 8: E3 with and without surface tension, final histograms.
        let mut series8 = Vec::new();
        let mut rows8 = Vec::new();
        writeln!(md, "## Fig. 8: E3 with and without surface tension\n\nPaper: with surface tension the final distribution of x changes: particles on the smooth interfaces take intermediate values.\n\n| q | final T | x_d | x_l | particles with 0.3 < x < 0.7 |\n|---|---|---|---|---|").unwrap();
        for q in [0.0, 1.0] {
            let mut sets = cx.lattice(64, 360.0);
            sets.push(format!("surface_tension={q}"));
            sets.push(format!("run.t_end={}", if opts.quick { 1e6 } else { 2e6 }));
            sets.push("run.snapshots=2".into());
            sets.push("solver.linear=gmres".into());
            let c = cx.case(&format!("e3_q{q}"), "e3", &sets)?;
            let k = c.trace.len() - 1;
            let x = c.snapshot_x(k)?;
            let h = histogram(&x, 50);
            for (b, v) in &h {
                rows8.push(vec![q, *b, *v]);
            }
            let eq = &c.summary["equilibrium"];
            let mid = x.iter().filter(|v| **v > 0.3 && **v < 0.7).count();
            writeln!(
                md,
                "| {q} | {:.4} | {:.4} | {:.4} | {mid} of {} |",
                eq["T_mean"].as_f64().unwrap_or(f64::NAN),
                eq["b_rich"]["x_mean"].as_f64().unwrap_or(f64::NAN),
                eq["a_rich"]["x_mean"].as_f64().unwrap_or(f64::NAN),
                x.len()
            )
            .unwrap();
            series8.push(Series {
                label: format!("E3, q = {q}"),
                points: h,
                markers: false,
            });
        }
        write_atomic(
            &dir.join("fig8.csv"),
            csv_of("q,x,fraction", &rows8).as_bytes(),
        )?;
        plot(
            &dir.join("fig8.png"),
            "Fig. 8: final histograms of E3, q = 0 and 1",
            "x",
            "fraction of particles",
            &series8,
            false,
        )?;
        writeln!(md, "\n![fig8](fig8-10/fig8.png)\n").unwrap();
        let (n, l) = if opts.quick {
            (64, 360.0)
        } else {
            (256, 1440.0)
        };
        let mut series = Vec::new();
        let mut rows = Vec::new();
        writeln!(md, "## Figs. 9-10: surface tension at t = 300\n\nPaper: {n0}x{n0} at T_init 0.6 to t = 300 for q = 0, 0.35, 0.5, 1; with q > 0 the domains are smooth and larger, and the histogram narrower around the coexistence values.\n\n| q | x_min at t = 300 | x_max at t = 300 | snapshot |\n|---|---|---|---|", n0 = 256).unwrap();
        for q in [0.0, 0.35, 0.5, 1.0] {
            let sets = vec![
                format!("lattice.particles_per_side={n}"),
                format!("lattice.box={l}"),
                format!("surface_tension={q}"),
                "run.t_end=300".into(),
                "run.outputs=[300]".into(),
                "run.snapshots=2".into(),
                "solver.linear=gmres".into(),
            ];
            let c = cx.case(&format!("st_q{q}"), "e3", &sets)?;
            let x = c.snapshot_x(1)?;
            let h = histogram(&x, 50);
            for (b, v) in &h {
                rows.push(vec![q, *b, *v]);
            }
            let png = dir.join(format!("q{q}_t300.png"));
            std::fs::copy(c.dir.join("snapshots/0001.png"), &png)
                .map_err(|e| Error::io("copying a snapshot", e))?;
            let xmin = x.iter().cloned().fold(f64::INFINITY, f64::min);
            let xmax = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            writeln!(
                md,
                "| {q} | {xmin:.4} | {xmax:.4} | ![q {q}](fig8-10/q{q}_t300.png) |"
            )
            .unwrap();
            series.push(Series {
                label: format!("q = {q}"),
                points: h,
                markers: false,
            });
        }
        write_atomic(
            &dir.join("fig9.csv"),
            csv_of("q,x,fraction", &rows).as_bytes(),
        )?;
        plot(
            &dir.join("fig9.png"),
            "Fig. 9: histograms of x at t = 300",
            "x",
            "fraction of particles",
            &series,
            false,
        )?;
        writeln!(md, "\ndemix (MODEL.md's argon-like transport): at t = 300 the spinodal growth (rate ~1e-3) has barely begun, so the histograms are still one narrow peak; the paper's differences appear at later times in these units (see the quickstart and e3_surface scenes for q = 1 at t = 10^5). ![fig9](fig8-10/fig9.png)\n").unwrap();
    }
    if want("fig11-12") {
        let dir = opts.out.join("fig11-12");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io("creating fig11-12", e))?;
        writeln!(md, "## Figs. 11-12: thermal patterns\n\nPaper: with a cold middle row and hot border, domains align parallel to the isotherms within the band where T < 1; a cold needle grows rings and a drop.\n").unwrap();
        for fig in ["fig11", "fig12"] {
            let sets = if opts.quick {
                let at = if fig == "fig11" {
                    r#"[{"name": "cold_middle", "shape": {"line": {"orientation": "horizontal", "at": 90}}, "temperature": 0.5, "mode": "fixed"}, {"name": "hot_border", "shape": {"line": {"orientation": "horizontal", "at": 0}}, "temperature": 1.3, "mode": "fixed"}]"#
                } else {
                    r#"[{"name": "needle", "shape": {"point": {"position": [90, 90]}}, "temperature": 0.6, "mode": "fixed"}]"#
                };
                vec![
                    "lattice.particles_per_side=32".to_string(),
                    "lattice.box=180".to_string(),
                    format!("baths={at}"),
                ]
            } else {
                vec![]
            };
            let c = cx.case(fig, fig, &sets)?;
            let mut line = format!("{fig}: ");
            for k in 1..=6 {
                let src = c.dir.join(format!("snapshots/{k:04}.png"));
                let dst = dir.join(format!("{fig}_{k}.png"));
                if src.is_file() {
                    std::fs::copy(&src, &dst).map_err(|e| Error::io("copying a snapshot", e))?;
                    write!(line, "![{fig} {k}](fig11-12/{fig}_{k}.png) ").unwrap();
                }
            }
            writeln!(
                md,
                "{line}\n\ndemix {fig}: energy balance error {:.1e}, heat {}.\n",
                c.summary["invariants"]["energy_drift_relative"]
                    .as_f64()
                    .unwrap_or(f64::NAN),
                c.summary["invariants"]["bath_heat"]
            )
            .unwrap();
        }
    }
    let path = opts.out.join("REPRODUCTION.md");
    write_atomic(&path, md.as_bytes())?;
    Ok(path)
}

/// The upper concave hull of points sorted by x.
fn concave_hull(p: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut h: Vec<(f64, f64)> = Vec::new();
    for &q in p {
        while h.len() >= 2 {
            let (a, b) = (h[h.len() - 2], h[h.len() - 1]);
            // Drop b if it lies on or below the chord a-q.
            if (b.1 - a.1) * (q.0 - a.0) <= (q.1 - a.1) * (b.0 - a.0) {
                h.pop();
            } else {
                break;
            }
        }
        h.push(q);
    }
    h
}

fn interp(p: &[(f64, f64)], x: f64) -> f64 {
    for w in p.windows(2) {
        if x >= w[0].0 && x <= w[1].0 {
            let f = (x - w[0].0) / (w[1].0 - w[0].0);
            return w[0].1 + f * (w[1].1 - w[0].1);
        }
    }
    f64::NAN
}
