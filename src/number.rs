//! Numbers as text: every number demix writes or names in a message is in its shortest
//! round-trip form, so it reads back bit-identical.

/// Shortest decimal that reads back to the same `f64` (Rust's float formatting is
/// round-trip exact), in scientific form for very small or large magnitudes.
pub fn fmt_f64(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || (1e-5..1e16).contains(&a) || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A CSV cell: a finite value in shortest form, empty for a value that does not exist or
/// is not finite (an observable undefined there, an error from too few samples).
pub fn cell(v: Option<f64>) -> String {
    v.filter(|v| v.is_finite()).map(fmt_f64).unwrap_or_default()
}
