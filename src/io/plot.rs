//! Line and marker plots as PNG (plotters), the one plotting helper of the crate
//! (`demix reproduce`, `demix study`, `demix analyze` and the study commands): one chart
//! per picture ([`plot`]) or several stacked ([`plot_panels`]).

use crate::error::Error;
use std::path::Path;

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A line through the points, in order.
    Line,
    /// A filled circle at each point.
    Markers,
    /// A line and a circle at each point (the legend shows the line).
    LineAndMarkers,
    /// A translucent filled polygon through the points (a band: its upper edge forward,
    /// its lower edge back, as [`Series::band`] builds it), in the colour of the series
    /// after it (the line it surrounds, drawn on top).
    Band,
}

/// One series of a plot.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points `(x, y)`; non-finite ones, and non-positive ones on a log axis, are skipped.
    pub points: Vec<(f64, f64)>,
    /// How it is drawn.
    pub style: Style,
}

impl Series {
    /// A line through `points`.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            label: label.into(),
            points,
            style: Style::Line,
        }
    }

    /// A circle at each of `points`.
    pub fn markers(label: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            label: label.into(),
            points,
            style: Style::Markers,
        }
    }

    /// The band between `lower` and `upper` (points at the same `x`, in order), e.g. a
    /// mean minus and plus its standard error.
    pub fn band(label: impl Into<String>, lower: &[(f64, f64)], upper: &[(f64, f64)]) -> Series {
        let points = upper.iter().chain(lower.iter().rev()).copied().collect();
        Series {
            label: label.into(),
            points,
            style: Style::Band,
        }
    }
}

/// One axis of a plot.
pub struct Axis<'a> {
    /// The axis description.
    pub label: &'a str,
    /// Logarithmic scale.
    pub log: bool,
    /// The range shown; `None`: from the data (the y range padded by 5 % when linear).
    pub range: Option<(f64, f64)>,
}

impl<'a> Axis<'a> {
    /// A linear axis with its range from the data.
    pub fn linear(label: &'a str) -> Axis<'a> {
        Axis {
            label,
            log: false,
            range: None,
        }
    }

    /// A logarithmic axis with its range from the data.
    pub fn log(label: &'a str) -> Axis<'a> {
        Axis {
            label,
            log: true,
            range: None,
        }
    }
}

/// What surrounds the series: title, axes, picture size and fonts.
pub struct Frame<'a> {
    /// Caption above the chart.
    pub title: &'a str,
    /// Horizontal axis.
    pub x: Axis<'a>,
    /// Vertical axis.
    pub y: Axis<'a>,
    /// Picture size in pixels.
    pub size: (u32, u32),
    /// Caption font size.
    pub caption_size: u32,
    /// Margin around the chart, in pixels.
    pub margin: u32,
    /// Heights of the x and y label areas, in pixels.
    pub label_areas: (u32, u32),
    /// Tick labels of the y axis; `None`: plotters' default.
    pub y_ticks: Option<&'a dyn Fn(&f64) -> String>,
}

impl<'a> Frame<'a> {
    /// An 800 x 520 frame with linear axes from the data.
    pub fn new(title: &'a str, x: Axis<'a>, y: Axis<'a>) -> Frame<'a> {
        Frame {
            title,
            x,
            y,
            size: (800, 520),
            caption_size: 20,
            margin: 12,
            label_areas: (40, 70),
            y_ticks: None,
        }
    }
}

/// Whether `p` can be drawn on the frame's axes.
fn drawable(frame: &Frame, p: (f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite() && (!frame.x.log || p.0 > 0.0) && (!frame.y.log || p.1 > 0.0)
}

/// The ranges shown: the axes' own, or those of the drawable points.
fn ranges(frame: &Frame, series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &p in series.iter().flat_map(|s| s.points.iter()) {
        if !drawable(frame, p) {
            continue;
        }
        x0 = x0.min(p.0);
        x1 = x1.max(p.0);
        y0 = y0.min(p.1);
        y1 = y1.max(p.1);
    }
    // Nothing drawable: a unit range rather than an infinite one (which the axes' ticks
    // would never finish dividing).
    if !(x0.is_finite() && x1.is_finite()) {
        (x0, x1) = (0.0, 1.0);
    }
    if !(y0.is_finite() && y1.is_finite()) {
        (y0, y1) = (0.0, 1.0);
    }
    if !(x1 > x0) {
        x1 = x0 + 1.0;
    }
    if !(y1 > y0) {
        y1 = y0 + 1.0;
    }
    let pad = if frame.y.log { 0.0 } else { 0.05 * (y1 - y0) };
    (
        frame.x.range.unwrap_or((x0, x1)),
        frame.y.range.unwrap_or((y0 - pad, y1 + pad)),
    )
}

/// Draws `series` in `frame` to the PNG `path` (written atomically).
pub fn plot(path: &Path, frame: &Frame, series: &[Series]) -> Result<(), Error> {
    plot_panels(path, frame.size, &[(frame, series)])
}

/// Draws the `panels`, each a frame and its series, stacked from top to bottom in one PNG
/// of `size` pixels at `path` (each frame's own `size` is not used), written atomically.
pub fn plot_panels(
    path: &Path,
    size: (u32, u32),
    panels: &[(&Frame, &[Series])],
) -> Result<(), Error> {
    use plotters::prelude::*;
    let rgb = vec![0u8; 3 * size.0 as usize * size.1 as usize];
    crate::io::picture::draw_rgb(path, size, rgb, |root| {
        root.fill(&WHITE)?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        for (area, (frame, series)) in areas.iter().zip(panels) {
            chart(area, frame, series)?;
        }
        Ok(())
    })
}

/// The bitmap area a chart is drawn on.
type Area<'a> = crate::io::picture::Canvas<'a>;

/// Draws one chart, `series` in `frame`, on `area`.
fn chart(area: &Area, frame: &Frame, series: &[Series]) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    let ((x0, x1), (y0, y1)) = ranges(frame, series);
    let mut b = ChartBuilder::on(area);
    b.caption(frame.title, ("sans-serif", frame.caption_size))
        .margin(frame.margin)
        .x_label_area_size(frame.label_areas.0)
        .y_label_area_size(frame.label_areas.1);
    macro_rules! body {
        ($chart:ident) => {{
            let mut mesh = $chart.configure_mesh();
            mesh.x_desc(frame.x.label).y_desc(frame.y.label);
            if let Some(f) = frame.y_ticks {
                mesh.y_label_formatter(f);
            }
            mesh.draw()?;
            for (k, s) in series.iter().enumerate() {
                let color = Palette99::pick(k + usize::from(s.style == Style::Band)).to_rgba();
                let p: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|&q| (!frame.x.log || q.0 > 0.0) && (!frame.y.log || q.1 > 0.0))
                    .collect();
                match s.style {
                    Style::Markers => {
                        $chart
                            .draw_series(p.iter().map(|&q| Circle::new(q, 4, color.filled())))?
                            .label(s.label.clone())
                            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
                        continue;
                    }
                    Style::Band => {
                        let fill = color.mix(0.25).filled();
                        $chart
                            .draw_series(std::iter::once(Polygon::new(p.clone(), fill)))?
                            .label(s.label.clone())
                            .legend(move |(x, y)| {
                                Rectangle::new([(x, y - 4), (x + 20, y + 4)], fill)
                            });
                        continue;
                    }
                    Style::Line | Style::LineAndMarkers => {}
                }
                $chart
                    .draw_series(LineSeries::new(p.clone(), color.stroke_width(2)))?
                    .label(s.label.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
                if s.style == Style::LineAndMarkers {
                    $chart.draw_series(p.iter().map(|&q| Circle::new(q, 4, color.filled())))?;
                }
            }
            $chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
        }};
    }
    match (frame.x.log, frame.y.log) {
        (false, false) => {
            let mut chart = b.build_cartesian_2d(x0..x1, y0..y1)?;
            body!(chart);
        }
        (true, false) => {
            let mut chart = b.build_cartesian_2d((x0..x1).log_scale(), y0..y1)?;
            body!(chart);
        }
        (false, true) => {
            let mut chart = b.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?;
            body!(chart);
        }
        (true, true) => {
            let mut chart = b.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
            body!(chart);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_with_nothing_drawable_gets_a_finite_range() {
        let frame = Frame::new("t", Axis::linear("x"), Axis::linear("y"));
        let nan = vec![Series::markers(
            "nan",
            vec![(f64::NAN, 1.0), (2.0, f64::NAN)],
        )];
        let ((x0, x1), (y0, y1)) = ranges(&frame, &nan);
        assert!([x0, x1, y0, y1].iter().all(|v| v.is_finite()) && x1 > x0 && y1 > y0);
        let ((x0, x1), _) = ranges(&frame, &[Series::line("one", vec![(3.0, 4.0)])]);
        assert_eq!((x0, x1), (3.0, 4.0));
    }
}
