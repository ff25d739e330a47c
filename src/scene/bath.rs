//! The particles a bath's region holds (MODEL.md section 5, `bath_i`).

use super::spec::{BathShape, Orientation};
use crate::error::SceneError;
use crate::number::fmt_f64;
use crate::physics::lattice::Lattice;

/// An invalid field of a bath shape: the field's name inside the shape (`at`, `width`,
/// `position`, `min`, `max`, `center`, `radius`), its value and what is allowed.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct ShapeError {
    /// The field inside the shape, e.g. `radius`.
    pub key: &'static str,
    /// The offending value as given.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

impl ShapeError {
    fn new(key: &'static str, value: String, allowed: impl Into<String>) -> Self {
        ShapeError {
            key,
            value,
            allowed: allowed.into(),
        }
    }

    /// The scene error of this field in bath number `bath`: key `baths[<bath>].<key>`.
    pub fn in_bath(self, bath: usize) -> SceneError {
        SceneError::new(
            &format!("baths[{bath}].{}", self.key),
            self.value,
            self.allowed,
        )
    }
}

/// Checks that field `key` gives `d` finite coordinates.
fn coordinates(key: &'static str, v: &[f64], d: usize) -> Result<(), ShapeError> {
    if v.len() != d || v.iter().any(|c| !c.is_finite()) {
        return Err(ShapeError::new(
            key,
            format!("{v:?}"),
            format!("{d} finite coordinates"),
        ));
    }
    Ok(())
}

/// The particles a bath shape holds, in increasing index order (one for a point).
pub(crate) fn bath_members(lat: &Lattice, shape: &BathShape) -> Result<Vec<usize>, ShapeError> {
    let d = lat.dim;
    match shape {
        BathShape::Line {
            orientation,
            at,
            width,
        } => line(lat, *orientation, *at, *width),
        BathShape::Point { position } => {
            coordinates("position", position, d)?;
            let dl = lat.spacing();
            let mut c = [0i64; 3];
            for k in 0..d {
                c[k] = (position[k] / dl).round() as i64;
            }
            Ok(vec![lat.index(c)])
        }
        BathShape::Box { min, max } => {
            coordinates("min", min, d)?;
            coordinates("max", max, d)?;
            Ok((0..lat.len())
                .filter(|&i| {
                    let p = lat.position(i);
                    (0..d).all(|k| p[k] >= min[k] && p[k] <= max[k])
                })
                .collect())
        }
        BathShape::Disk { center, radius } => disk(lat, center, *radius),
    }
}

/// Whole rows (`horizontal`) or columns (`vertical`), `width` wide, centred on the one
/// nearest `at`.
fn line(
    lat: &Lattice,
    orientation: Orientation,
    at: f64,
    width: usize,
) -> Result<Vec<usize>, ShapeError> {
    let n = lat.n;
    if !at.is_finite() {
        return Err(ShapeError::new("at", fmt_f64(at), "a finite coordinate"));
    }
    if width == 0 || width > n {
        return Err(ShapeError::new(
            "width",
            width.to_string(),
            format!("1 to {n}"),
        ));
    }
    let centre = (at / lat.spacing()).round() as i64;
    let lo = centre - (width as i64 - 1) / 2;
    let rows: Vec<usize> = (0..width as i64)
        .map(|k| (lo + k).rem_euclid(n as i64) as usize)
        .collect();
    let axis = match orientation {
        Orientation::Horizontal => 1,
        Orientation::Vertical => 0,
    };
    Ok((0..lat.len())
        .filter(|&i| rows.contains(&lat.coords(i)[axis]))
        .collect())
}

/// The particles within `radius` of `center`, by the minimum image.
fn disk(lat: &Lattice, center: &[f64], radius: f64) -> Result<Vec<usize>, ShapeError> {
    let d = lat.dim;
    coordinates("center", center, d)?;
    if !(radius >= 0.0 && radius.is_finite()) {
        return Err(ShapeError::new("radius", fmt_f64(radius), ">= 0"));
    }
    Ok((0..lat.len())
        .filter(|&i| {
            let p = lat.position(i);
            let r2: f64 = (0..d)
                .map(|k| {
                    let mut dx = (p[k] - center[k]).rem_euclid(lat.side);
                    if dx > 0.5 * lat.side {
                        dx -= lat.side;
                    }
                    dx * dx
                })
                .sum();
            r2 <= radius * radius
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice() -> Lattice {
        Lattice {
            dim: 2,
            n: 8,
            side: 8.0,
        }
    }

    #[test]
    fn a_line_holds_whole_rows_and_a_point_one_particle() {
        let lat = lattice();
        let line = BathShape::Line {
            orientation: Orientation::Horizontal,
            at: 3.0,
            width: 2,
        };
        let rows = bath_members(&lat, &line).unwrap();
        assert_eq!(rows.len(), 16);
        assert!(rows.iter().all(|&i| [3, 4].contains(&lat.coords(i)[1])));
        let point = BathShape::Point {
            position: vec![2.0, 5.0],
        };
        let p = bath_members(&lat, &point).unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(&lat.coords(p[0])[..2], &[2, 5]);
    }

    #[test]
    fn an_invalid_field_names_its_bath() {
        let disk = BathShape::Disk {
            center: vec![1.0, 1.0],
            radius: -1.0,
        };
        let e = bath_members(&lattice(), &disk).unwrap_err();
        assert_eq!(e.key, "radius");
        assert_eq!(
            e.in_bath(2).to_string(),
            "invalid scene: `baths[2].radius` = -1; allowed: >= 0"
        );
    }
}
