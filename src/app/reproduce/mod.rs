//! `demix reproduce`: the paper's figures from the program's own runs, with their data as
//! CSV, plots as PNG and `REPRODUCTION.md` comparing paper and demix side by side.
//!
//! Each run lives in `OUT/runs/<case>`; a finished case is reused, an interrupted one is
//! resumed from its checkpoint, so the full set survives interruption. Every case starts
//! from a shipped scene (Table I is `e1` to `e9`); what the reproduction changes, and the
//! quick mode's reductions, are overrides on it. One file per figure writes its runs, CSV,
//! PNG and section of the report.

mod common;
mod fig11_12;
mod fig3;
mod fig4;
mod fig5;
mod fig6;
mod fig7;
mod fig8_10;
mod pattern;
mod scan9_10;
mod summary_read;

use crate::error::Error;
use crate::io::atomic::write_atomic;
use common::{Ctx, QUICK_BOX, QUICK_SIDE};
pub use pattern::Pattern;
use std::fmt::Write as _;
use std::path::PathBuf;

/// The figures, in the order of the paper.
pub const FIGURES: &[&str] = &[
    "fig3", "fig4", "fig5", "fig6", "fig7", "fig8-10", "fig11-12",
];

/// Options of `demix reproduce`.
#[derive(Clone, Debug)]
pub struct Options {
    /// Output directory.
    pub out: PathBuf,
    /// Reduced versions (smaller lattices, fewer sweep points).
    pub quick: bool,
    /// With `fig8-10`, also the scan of box and `D0` behind Figs. 9-10.
    pub scan: bool,
    /// No progress lines.
    pub quiet: bool,
    /// Set by SIGINT/SIGTERM.
    pub interrupt: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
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
    let mut md = header(opts);
    let table1 = if want("fig3") || want("fig5") || want("fig7") {
        common::table1(&cx)?
    } else {
        Vec::new()
    };
    for &f in FIGURES.iter().filter(|f| want(f)) {
        match f {
            "fig3" => fig3::write(&cx, &table1, &mut md),
            "fig4" => fig4::write(&cx, &mut md),
            "fig5" => fig5::write(&cx, &table1, &mut md),
            "fig6" => fig6::write(&cx, &mut md),
            "fig7" => fig7::write(&cx, &table1, &mut md),
            "fig8-10" => fig8_10::write(&cx, &mut md).and_then(|()| {
                if cx.opts.scan {
                    scan9_10::write(&cx, &mut md)
                } else {
                    Ok(())
                }
            }),
            "fig11-12" => fig11_12::write(&cx, &mut md),
            _ => unreachable!("FIGURES lists the figures written here"),
        }?;
    }
    let path = opts.out.join("REPRODUCTION.md");
    write_atomic(&path, md.as_bytes())?;
    Ok(path)
}

/// The report's title and the mode it was made in.
fn header(opts: &Options) -> String {
    let mut md = String::new();
    writeln!(
        md,
        "# demix against the paper\n\nThieulot, Janssen and Espanol, Phys. Rev. E 72, 016714 (2005). Produced by \
         `demix reproduce{}{}`; every number below is measured by that command. {}\n",
        if opts.quick { " --quick" } else { "" },
        if opts.scan { " --scan" } else { "" },
        if opts.quick {
            format!(
                "Quick mode: {QUICK_SIDE}x{QUICK_SIDE} lattices (box {QUICK_BOX}, so N0 = 9.49 as in the paper) \
                 unless a table says otherwise, fewer sweep points; the full set uses the paper's lattices."
            )
        } else {
            "Full mode: the paper's lattices.".to_string()
        }
    )
    .unwrap();
    md
}
