//! Pictures of a field on the lattice (grey scale), with a caption and a colour scale, so
//! that a picture read alone says what it shows ([`write_field_picture`]).

use crate::error::Error;
use crate::io::atomic::write_atomic;
use crate::physics::lattice::Lattice;
use std::path::Path;

/// Height of the caption strip above the field, in pixels.
const CAPTION: usize = 30;

/// Width of the colour scale's strip right of the field (bar and labels), in pixels.
const SCALE: usize = 84;

/// Width of the colour bar itself, in pixels.
const BAR: usize = 16;

/// `v` to four significant digits, without trailing zeros (exponent form outside
/// `[1e-3, 1e5)`): the scale's and caption's numbers.
pub fn short(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.3e}");
    }
    let digits = (3 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Writes a grey-scale picture of a field on the lattice (the mid-plane slice in 3D, `y`
/// pointing up, enlarged to at least 256 pixels), with `caption` above it (e.g. `x at t = 4000`) and a
/// colour scale right of it from `lo` (black) to `hi` (white), labelled at its ends and
/// middle; an RGB PNG, written atomically.
pub fn write_field_picture(
    path: &Path,
    lat: &Lattice,
    field: &[f64],
    (lo, hi): (f64, f64),
    caption: &str,
) -> Result<(), Error> {
    use plotters::prelude::*;
    let n = lat.n;
    let zoom = 256_usize.div_ceil(n).max(1);
    let side = n * zoom;
    let z = if lat.dim == 3 { n / 2 } else { 0 };
    let (w, h) = (side + SCALE, side + CAPTION);
    let mut rgb = vec![255u8; 3 * w * h];
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut put = |row: usize, col: usize, g: u8| {
        let k = 3 * (row * w + col);
        rgb[k..k + 3].fill(g);
    };
    for row in 0..side {
        let iy = n - 1 - row / zoom;
        for colp in 0..side {
            let i = lat.index([(colp / zoom) as i64, iy as i64, z as i64]);
            let v = ((field[i] - lo) / span).clamp(0.0, 1.0);
            put(CAPTION + row, colp, (v * 255.0).round() as u8);
        }
        // The bar: white (hi) at the top to black (lo) at the bottom.
        let g = (255.0 * (1.0 - row as f64 / (side - 1).max(1) as f64)).round() as u8;
        for c in 0..BAR {
            put(CAPTION + row, side + 8 + c, g);
        }
    }
    let mid = 0.5 * (lo + hi);
    let labels = [
        (short(hi), CAPTION),
        (short(mid), CAPTION + side / 2),
        (short(lo), CAPTION + side - 12),
    ];
    draw_rgb(path, (w as u32, h as u32), rgb, |root| {
        let font = ("sans-serif", 15).into_font().color(&BLACK);
        root.draw(&Text::new(caption.to_string(), (6, 7), font.clone()))?;
        let small = ("sans-serif", 12).into_font().color(&BLACK);
        for (text, y) in &labels {
            let at = ((side + BAR + 12) as i32, *y as i32);
            root.draw(&Text::new(text.clone(), at, small.clone()))?;
        }
        Ok(())
    })
}

/// The drawing area of an RGB buffer.
pub type Canvas<'a> =
    plotters::drawing::DrawingArea<plotters::backend::BitMapBackend<'a>, plotters::coord::Shift>;

/// Draws with `draw` on the RGB buffer `rgb` of `size` pixels (its content kept as the
/// background) and writes it as a PNG at `path`, atomically: the pictures' and the charts'
/// one way from plotters to a file.
pub fn draw_rgb(
    path: &Path,
    size: (u32, u32),
    mut rgb: Vec<u8>,
    draw: impl FnOnce(&Canvas) -> Result<(), Box<dyn std::error::Error>>,
) -> Result<(), Error> {
    use plotters::prelude::IntoDrawingArea;
    let drawn = (|| -> Result<(), Box<dyn std::error::Error>> {
        let root =
            plotters::prelude::BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw(&root)?;
        root.present()?;
        Ok(())
    })();
    drawn.map_err(|e| Error::Picture {
        path: path.to_path_buf(),
        message: e.to_string(),
        encoding: false,
    })?;
    write_png(path, size, png::ColorType::Rgb, &rgb)
}

/// Writes the 8-bit `pixels` (rows from the top, `color`'s channels per pixel) of an image
/// of `size` pixels as a PNG at `path`, atomically.
pub fn write_png(
    path: &Path,
    size: (u32, u32),
    color: png::ColorType,
    pixels: &[u8],
) -> Result<(), Error> {
    let encoding = |e: png::EncodingError| Error::Picture {
        path: path.to_path_buf(),
        message: e.to_string(),
        encoding: true,
    };
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, size.0, size.1);
        enc.set_color(color);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(encoding)?;
        w.write_image_data(pixels).map_err(encoding)?;
    }
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_numbers_are_short_and_exact_to_four_digits() {
        assert_eq!(short(0.0), "0");
        assert_eq!(short(1.0), "1");
        assert_eq!(short(0.73818), "0.7382");
        assert_eq!(short(4000.0), "4000");
        assert_eq!(short(12345.0), "12345");
        assert_eq!(short(2.5e6), "2.500e6");
        assert_eq!(short(-0.5), "-0.5");
    }
}
