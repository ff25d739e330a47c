//! Running the `demix` binary from a test, and the checks the study commands' tests share.

use std::process::Output;

/// `demix args`, waited for.
pub fn run<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_demix"))
        .args(args)
        .output()
        .expect("demix runs")
}

/// The standard error of a run that succeeded (else the test fails with it).
pub fn ok(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    err
}

/// Fails unless `demix args` is refused without a panic, its message naming every one of
/// `names`; the refusal's output.
pub fn refused(args: &[&str], names: &[&str]) -> Output {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "accepted: {args:?}");
    assert!(!err.contains("panicked"), "{err}");
    for n in names {
        assert!(err.contains(n), "{args:?}: `{n}` not in {err}");
    }
    out
}

/// The least-squares slope of `ln l` against `ln t`, written out here.
pub fn log_slope(t: &[f64], l: &[f64]) -> f64 {
    let (x, y): (Vec<f64>, Vec<f64>) = t.iter().zip(l).map(|(a, b)| (a.ln(), b.ln())).unzip();
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    sxy / sxx
}

/// Fails unless `a` is `b` to 1e-12 relative (or both are zero).
pub fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-12 * b.abs().max(1e-300) || a == b,
        "{what}: {a} against {b}"
    );
}
