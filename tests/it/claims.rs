//! Claims that regenerate: the numbers README.md and docs/ quote from committed reports.
//!
//! A quote is a blockquote whose first line is `> From [TEXT](PATH) ...`: each later line of
//! the block must be a line of the report at PATH (relative to the document), verbatim. The
//! reports are written by named commands (`demix-maint targets-report`, `demix study`, the
//! solver bench, `demix-maint scaling-report`, `demix-maint fluctuations-report`,
//! `demix reproduce`), so a quote that no longer
//! matches its regenerated report fails here, and a sentence cannot be tuned by hand.

use demix::scene::{AUTO_DIRECT_MAX_PARTICLES, AUTO_DIRECT_MAX_PARTICLES_2H};
use std::path::{Path, PathBuf};

/// The documents that quote reports.
const DOCS: [&str; 5] = [
    "README.md",
    "docs/performance.md",
    "docs/guide.md",
    "docs/results.md",
    "docs/reference.md",
];

/// One quote: the report it names and its lines.
struct Quote {
    report: PathBuf,
    lines: Vec<String>,
    at: usize,
}

/// The quotes of the document at `path`.
fn quotes(path: &Path) -> Vec<Quote> {
    let text = std::fs::read_to_string(path).unwrap();
    let dir = path.parent().unwrap();
    let mut v: Vec<Quote> = Vec::new();
    let mut open: Option<Quote> = None;
    for (k, line) in text.lines().enumerate() {
        let Some(body) = line.strip_prefix('>') else {
            v.extend(open.take());
            continue;
        };
        let body = body.trim();
        if let Some(rest) = body.strip_prefix("From [") {
            v.extend(open.take());
            let target = rest
                .split_once("](")
                .and_then(|(_, r)| r.split_once(')'))
                .map(|(p, _)| p)
                .unwrap_or_else(|| panic!("{}:{}: a quote names no report", path.display(), k + 1));
            open = Some(Quote {
                report: dir.join(target),
                lines: Vec::new(),
                at: k + 1,
            });
        } else if let Some(q) = open.as_mut() {
            if !body.is_empty() {
                q.lines.push(body.to_string());
            }
        }
    }
    v.extend(open);
    v
}

#[test]
fn every_quoted_line_is_a_line_of_its_report() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut total = 0;
    for doc in DOCS {
        let path = root.join(doc);
        for q in quotes(&path) {
            let report = std::fs::read_to_string(&q.report)
                .unwrap_or_else(|e| panic!("{doc}:{}: report {}: {e}", q.at, q.report.display()));
            let lines: Vec<&str> = report.lines().map(str::trim).collect();
            assert!(!q.lines.is_empty(), "{doc}:{}: an empty quote", q.at);
            for l in &q.lines {
                assert!(
                    lines.contains(&l.as_str()),
                    "{doc}:{}: not in {} as written:\n{l}",
                    q.at,
                    q.report.display()
                );
                total += 1;
            }
        }
    }
    // The performance page quotes its reports; a parser that found nothing would pass.
    assert!(total >= 20, "only {total} quoted lines found");
}

/// The largest side `n` with `n^2 <= particles`.
fn side(particles: usize) -> usize {
    (1..).take_while(|n| n * n <= particles).last().unwrap()
}

/// The documented `auto` switch is the code's, and the code's lies where the committed
/// crossover measurement puts it: within one measured step (two per side) of the largest
/// side where faer was faster.
#[test]
fn the_auto_switch_point_is_the_codes_and_the_measured_one() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (n, m) = (
        side(AUTO_DIRECT_MAX_PARTICLES),
        side(AUTO_DIRECT_MAX_PARTICLES_2H),
    );
    let perf = std::fs::read_to_string(root.join("docs/performance.md")).unwrap();
    // The sentence may wrap: compare with runs of whitespace as one space.
    let perf = perf.split_whitespace().collect::<Vec<_>>().join(" ");
    let said = if n == m {
        format!("`faer` up to {n}x{n} particles with or without surface tension")
    } else {
        format!("`faer` up to {n}x{n} particles ({m}x{m} with surface tension)")
    };
    assert!(
        perf.contains(&said),
        "docs/performance.md does not say: {said}"
    );
    let report = std::fs::read_to_string(root.join("docs/targets/targets.md")).unwrap();
    for (what, code) in [("without", n), ("with", m)] {
        let line = report
            .lines()
            .find(|l| l.starts_with(&format!("- {what} surface tension faer was faster")))
            .unwrap_or_else(|| panic!("targets.md: no crossover line {what} surface tension"));
        let measured: usize = line
            .split("up to ")
            .nth(1)
            .and_then(|r| r.split('x').next())
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        // The sides are measured two apart: the code's switch must lie within one
        // measured step of the last side where faer won.
        assert!(
            measured.abs_diff(code) < 2,
            "{what} surface tension: auto switches past {code}x{code}, measured crossover after {measured}x{measured}"
        );
    }
}

/// The number after `marker` in `text` (digits and the point).
fn number_after(text: &str, marker: &str) -> f64 {
    let at = text
        .find(marker)
        .unwrap_or_else(|| panic!("no `{marker}` in {text}"));
    let rest = &text[at + marker.len()..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(rest.len());
    rest[..end]
        .trim_end_matches('.')
        .parse()
        .unwrap_or_else(|e| panic!("`{marker}` in {text}: {e}"))
}

#[test]
fn the_critical_scenes_name_the_t_c_their_reports_measured() {
    // critical_2d and critical_3d quote T_c (the isolated system's particle temperature)
    // and the bath's T_c for the semigrand sampler: each must round the fss.json of the
    // report it names.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (scene, report) in [
        ("critical_2d", "docs/fss-2d"),
        ("critical_3d", "docs/fss-3d"),
    ] {
        let text = std::fs::read_to_string(root.join(format!("data/scenes/{scene}.json"))).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let d = v["description"].as_str().unwrap();
        assert!(d.contains(&format!("({report})")), "{scene}: {d}");
        let fss: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.join(report).join("fss.json")).unwrap(),
        )
        .unwrap();
        let tc = fss["tc_particles"]["value"].as_f64().unwrap();
        let bath = fss["tc"]["value"].as_f64().unwrap();
        assert!(
            (number_after(d, "T_c = ") - tc).abs() < 5e-4,
            "{scene}: {tc}"
        );
        assert!(
            (number_after(d, "--temperature ") - bath).abs() < 5e-4,
            "{scene}: {bath}"
        );
        assert_eq!(
            v["fluctuations"]["k_B"].as_f64(),
            fss["k_b"].as_f64(),
            "{scene}"
        );
    }
}
