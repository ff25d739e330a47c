//! `scaling.csv` (one row per benchmark) and `scaling.png` (log-log time per call).

use super::measure::Row;
use super::tables::{kernel_rank, series, Facts};
use demix::bench::pair_kernel;
use demix::error::Error;
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::Path;

/// One row per benchmark: times, ns per particle, rates.
pub(super) fn write_csv(path: &Path, rows: &[Row], facts: &[Facts]) -> Result<(), Error> {
    let mut s = String::from(
        "kernel,pattern,dim,n,particles,pairs,mean_ns,ci_low_ns,ci_high_ns,ns_per_particle,pairs_per_s,particles_per_s\n",
    );
    for r in rows {
        let np = r.lat.particles() as f64;
        let pairs = facts.iter().find(|f| f.lat == r.lat).map_or(0, |f| f.pairs);
        let secs = r.e.mean_ns * 1e-9;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{pairs},{:.1},{:.1},{:.1},{:.3},{},{:.4e}",
            r.kernel,
            r.lat.pattern(),
            r.lat.dim,
            r.lat.n,
            r.lat.particles(),
            r.e.mean_ns,
            r.e.lo_ns,
            r.e.hi_ns,
            r.e.mean_ns / np,
            if pair_kernel(r.kernel) {
                format!("{:.4e}", pairs as f64 / secs)
            } else {
                String::new()
            },
            np / secs
        );
    }
    demix::io::atomic::write_atomic(path, s.as_bytes())
}

/// Legend names of the kernels.
fn legend_name(kernel: &str) -> &str {
    match kernel {
        "rhs" => "RHS",
        "jac_assemble" => "Jacobian assembly",
        "jv_assembled" => "J v, assembled",
        "avg_blocks" => "averaged blocks",
        "fft_setup" => "FFT set-up",
        "fft_solve" => "FFT solve (P^-1 r)",
        "cvode_gmres_fft" => "CVODE step, gmres_fft",
        "cvode_faer" => "CVODE step, faer",
        "lu_factor" => "faer LU factor",
        "lu_solve" => "faer LU solve",
        other => other,
    }
}

/// Matplotlib's tab10 colours, one per kernel.
const TAB10: [plotters::style::RGBColor; 10] = {
    use plotters::style::RGBColor as C;
    [
        C(0x1f, 0x77, 0xb4),
        C(0xff, 0x7f, 0x0e),
        C(0x2c, 0xa0, 0x2c),
        C(0xd6, 0x27, 0x28),
        C(0x94, 0x67, 0xbd),
        C(0x8c, 0x56, 0x4b),
        C(0xe3, 0x77, 0xc2),
        C(0x7f, 0x7f, 0x7f),
        C(0xbc, 0xbd, 0x22),
        C(0x17, 0xbe, 0xcf),
    ]
};

type Chart<'a> = plotters::chart::ChartContext<
    'a,
    plotters::prelude::BitMapBackend<'a>,
    plotters::prelude::Cartesian2d<
        plotters::coord::combinators::LogCoord<f64>,
        plotters::coord::combinators::LogCoord<f64>,
    >,
>;

/// One kernel's line: solid with filled dots for q = 0, dashed with open dots for q > 0.
fn draw_line(
    chart: &mut Chart,
    kernel: &str,
    q1: bool,
    line: Vec<(f64, f64)>,
    label: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    let color = TAB10[kernel_rank(kernel) % TAB10.len()].to_rgba();
    let style = color.stroke_width(2);
    let anno = if q1 {
        chart.draw_series(DashedLineSeries::new(line.clone(), 8, 5, style))?
    } else {
        chart.draw_series(LineSeries::new(line.clone(), style))?
    };
    if label {
        anno.label(legend_name(kernel)).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
        });
    }
    let dot = if q1 {
        color.stroke_width(2)
    } else {
        color.filled()
    };
    chart.draw_series(line.iter().map(|&p| Circle::new(p, 4, dot)))?;
    Ok(())
}

/// One panel: the 2D or the 3D series.
fn panel(
    area: &plotters::drawing::DrawingArea<plotters::prelude::BitMapBackend, plotters::coord::Shift>,
    dim: usize,
    rows: &[Row],
) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    let s = series(rows);
    let mut mine: Vec<_> = s
        .iter()
        .filter(|(k, _)| k.1.starts_with(&format!("{dim}d")))
        .collect();
    if mine.is_empty() {
        return Ok(());
    }
    let pts = mine.iter().flat_map(|(_, p)| p.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for &(n, t) in pts {
        (x0, x1) = (x0.min(n), x1.max(n));
        (y0, y1) = (y0.min(t * 1e-9), y1.max(t * 1e-9));
    }
    if x1 / x0 < 8.0 {
        let gm = (x0 * x1).sqrt();
        (x0, x1) = (gm / 2.9, gm * 2.9);
    }
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{dim}D (solid, filled: q = 0; dashed, open: q > 0)"),
            ("sans-serif", 18),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(
            (x0 / 1.5..x1 * 1.5).log_scale(),
            (y0 / 2.0..y1 * 2.0).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("particles N")
        .y_desc("seconds per call")
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    mine.sort_by_key(|(k, _)| (kernel_rank(k.0), k.1.clone()));
    let mut labelled = BTreeSet::new();
    for ((kernel, pattern), pts) in mine {
        let line = pts.iter().map(|&(n, t)| (n, t * 1e-9)).collect();
        let label = labelled.insert(*kernel);
        draw_line(&mut chart, kernel, pattern.ends_with("q1"), line, label)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        // At 12-13 px plotters' TrueType rendering loses the top of 'J' and 'j'.
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// Both panels into `path` (written atomically).
pub(super) fn plot(path: &Path, rows: &[Row]) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    let size = (1500, 720);
    let mut rgb = vec![0u8; 3 * 1500 * 720];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled("demix kernels: time per call", ("sans-serif", 24))?;
        for (area, dim) in root.split_evenly((1, 2)).iter().zip([2usize, 3]) {
            panel(area, dim, rows)?;
        }
        root.present()?;
    }
    demix::io::picture::write_png(path, size, png::ColorType::Rgb, &rgb)?;
    Ok(())
}
