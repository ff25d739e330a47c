//! Pictures of a field on the lattice (grey-scale PNG).

use crate::error::Error;
use crate::io::atomic::write_atomic;
use crate::physics::lattice::Lattice;
use std::path::Path;

/// Writes a grey-scale PNG of a field on the lattice (the mid-plane slice in 3D), mapping
/// `lo` to black and `hi` to white, `y` pointing up, enlarged to at least 256 pixels.
pub fn write_field_png(
    path: &Path,
    lat: &Lattice,
    field: &[f64],
    lo: f64,
    hi: f64,
) -> Result<(), Error> {
    let n = lat.n;
    let zoom = 256_usize.div_ceil(n).max(1);
    let side = n * zoom;
    let z = if lat.dim == 3 { n / 2 } else { 0 };
    let mut pixels = vec![0u8; side * side];
    let span = if hi > lo { hi - lo } else { 1.0 };
    for row in 0..side {
        let iy = n - 1 - row / zoom;
        for colp in 0..side {
            let ix = colp / zoom;
            let i = lat.index([ix as i64, iy as i64, z as i64]);
            let v = ((field[i] - lo) / span).clamp(0.0, 1.0);
            pixels[row * side + colp] = (v * 255.0).round() as u8;
        }
    }
    write_png(
        path,
        (side as u32, side as u32),
        png::ColorType::Grayscale,
        &pixels,
    )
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
