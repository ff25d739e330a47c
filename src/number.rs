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
