//! The equilibrium files of a window of outputs (a fluctuating run's from
//! `run.average_from`, `demix sample`'s after its burn-in):
//!
//! - `structure_mean.csv`: `k,S,S_err,count`, the mean structure factor per shell and the
//!   standard error of that mean over the window's outputs (taken as independent);
//! - `histograms.csv`: `quantity,lo,hi,count,density`, the particles' `x` over `[0, 1]`
//!   and `T` over `[0, 3 <T>]` pooled over the window (`density` normalised over the
//!   whole range, samples above the top counted in a last row `T,top,inf`);
//! - `modes.csv`: `t,mode,mx,my,mz,re_x,im_x,re_U,im_U`, per output the amplitudes of `x`
//!   and `U` in the slowest lattice modes ([`crate::physics::equilibrium`]), appended;
//! - `autocorrelation.csv`: `lag,tau,C,C_err`, the modes' normalised `x` autocorrelation
//!   at lags of whole outputs (`tau` the lag in time, for equally spaced outputs).
//!
//! - `blocks.json`, `block_moments.csv`, `block_histograms.csv`: the block analysis
//!   ([`crate::physics::blocks`]): the raw sums per block size and group of time blocks;
//!   per block size `<dx^2>`, the Binder cumulant, the peaks of `P_l(x)` and their
//!   distance with jackknife errors (`l,blocks,samples,m2,m2_err,binder,binder_err,x_d,
//!   x_d_err,x_l,x_l_err,width,width_err`); and `P_l(x)` itself (`l,lo,hi,count,density`).
//!
//! Everything but `modes.csv` is rewritten whole, atomically, at each output; the sums
//! behind them live in the checkpoint, so a resumed run ends with the same files.

use crate::error::Error;
use crate::io::append::AppendCsv;
use crate::io::atomic::write_atomic;
use crate::number::{cell, fmt_f64};
use crate::physics::blocks::{BlockLayout, BlockSums, BLOCK_BINS};
use crate::physics::equilibrium::{
    autocorrelation, mode_amplitudes, slowest_modes, Accumulated, BINS,
};
use crate::physics::lattice::Lattice;
use crate::physics::structure::StructureFactor;
use crate::physics::thermo::Fluid;
use std::path::Path;

/// The files of an equilibrium window.
pub const WINDOW_FILES: &[&str] = &[
    "structure_mean.csv",
    "histograms.csv",
    "modes.csv",
    "autocorrelation.csv",
    BLOCKS_FILE,
    "block_moments.csv",
    "block_histograms.csv",
];

/// The header of `modes.csv`.
pub const MODES_HEADER: &str = "t,mode,mx,my,mz,re_x,im_x,re_U,im_U";

/// The raw block sums of the window ([`BlockSums`], JSON): what `demix critical` reads.
pub const BLOCKS_FILE: &str = "blocks.json";

/// Most lags of `autocorrelation.csv`.
pub const MAX_LAG: usize = 200;

/// The window's sums and the modes' series, with their files.
#[derive(Debug)]
pub struct EquilibriumLog {
    /// The sums (what a checkpoint keeps).
    pub acc: Accumulated,
    modes: Vec<[i64; 3]>,
    series: Vec<Vec<[f64; 4]>>,
    times: Vec<f64>,
    file: AppendCsv,
    blocks: BlockLayout,
}

impl EquilibriumLog {
    /// An empty window on `lattice`.
    pub fn new(lattice: &Lattice) -> Self {
        EquilibriumLog {
            acc: Accumulated::default(),
            modes: slowest_modes(lattice),
            series: Vec::new(),
            times: Vec::new(),
            file: AppendCsv::new(MODES_HEADER),
            blocks: BlockLayout::of(lattice),
        }
    }

    /// The window of a resumed run: its sums `acc` and the first `samples` outputs of its
    /// `modes.csv` in `dir` (later rows, written after the checkpoint, dropped).
    pub fn read(dir: &Path, lattice: &Lattice, acc: Accumulated) -> Result<Self, Error> {
        let mut log = EquilibriumLog::new(lattice);
        let path = dir.join("modes.csv");
        let per = log.modes.len();
        let want = acc.samples as usize * per;
        let lines = if want == 0 && !path.exists() {
            Vec::new()
        } else {
            AppendCsv::read_lines(&path, MODES_HEADER)?
        };
        let kept = &lines[..want.min(lines.len())];
        for block in kept.chunks(per) {
            let mut amps = Vec::new();
            let mut t = 0.0;
            for l in block {
                let f: Vec<f64> = l.split(',').filter_map(|v| v.parse().ok()).collect();
                if f.len() == 9 {
                    t = f[0];
                    amps.push([f[5], f[6], f[7], f[8]]);
                }
            }
            log.times.push(t);
            log.series.push(amps);
        }
        log.file = AppendCsv::resumed(MODES_HEADER, kept);
        log.acc = acc;
        Ok(log)
    }

    /// Adds a sample of the state `y` (its structure factor `sf`) to the open block.
    pub fn sample(&mut self, fluid: &Fluid, y: &[f64], sf: &StructureFactor) {
        let t_mean = self.acc.push(fluid, y, y.len() / 2, sf);
        let x: Vec<f64> = y.iter().step_by(2).copied().collect();
        self.acc.lattice_blocks.push(&self.blocks, &x, t_mean);
    }

    /// Closes the open block at the output at time `t` of the state `y`, whose modes'
    /// amplitudes it appends to `modes.csv`.
    pub fn output(&mut self, t: f64, lattice: &Lattice, y: &[f64]) {
        self.acc.close_block();
        let amps = mode_amplitudes(lattice, y, &self.modes);
        for (k, (m, a)) in self.modes.iter().zip(&amps).enumerate() {
            let cells = [
                fmt_f64(t),
                k.to_string(),
                m[0].to_string(),
                m[1].to_string(),
                m[2].to_string(),
                fmt_f64(a[0]),
                fmt_f64(a[1]),
                fmt_f64(a[2]),
                fmt_f64(a[3]),
            ];
            self.file.line(&cells.join(","));
        }
        self.series.push(amps);
        self.times.push(t);
    }

    /// Appends the pending modes to `modes.csv` in `dir`.
    pub fn write_modes(&mut self, dir: &Path) -> Result<(), Error> {
        self.file.write(&dir.join("modes.csv"))
    }

    /// Writes the window's files into `dir`: `modes.csv` up to date, the others whole
    /// (at a checkpoint and at the end: the autocorrelation's cost grows with the outputs).
    pub fn write(&mut self, dir: &Path) -> Result<(), Error> {
        self.file.write(&dir.join("modes.csv"))?;
        write_atomic(
            &dir.join("structure_mean.csv"),
            self.structure_mean().as_bytes(),
        )?;
        write_atomic(&dir.join("histograms.csv"), self.histograms().as_bytes())?;
        let blocks = &self.acc.lattice_blocks;
        let raw = serde_json::to_string(blocks).expect("block sums serialise") + "\n";
        write_atomic(&dir.join(BLOCKS_FILE), raw.as_bytes())?;
        write_atomic(
            &dir.join("block_moments.csv"),
            block_moments(blocks).as_bytes(),
        )?;
        write_atomic(
            &dir.join("block_histograms.csv"),
            block_histograms(blocks).as_bytes(),
        )?;
        write_atomic(
            &dir.join("autocorrelation.csv"),
            self.autocorrelation().as_bytes(),
        )
    }

    fn structure_mean(&self) -> String {
        let mut s = String::from("k,S,S_err,count\n");
        let a = &self.acc;
        for sh in &a.shells {
            let mean = sh.s / a.samples.max(1) as f64;
            let err = a.block_error(sh.sb, sh.s2).filter(|e| e.is_finite());
            let err = err.map_or(String::new(), fmt_f64);
            s.push_str(&format!(
                "{},{},{err},{}\n",
                fmt_f64(sh.k),
                fmt_f64(mean),
                sh.count
            ));
        }
        s
    }

    fn histograms(&self) -> String {
        let mut s = String::from("quantity,lo,hi,count,density\n");
        let a = &self.acc;
        let rows = |name: &str, counts: &[u64], top: f64, extra: u64, s: &mut String| {
            let total = counts.iter().sum::<u64>() + extra;
            let w = top / BINS as f64;
            for (b, &c) in counts.iter().enumerate() {
                let d = c as f64 / (total.max(1) as f64 * w);
                s.push_str(&format!(
                    "{name},{},{},{c},{}\n",
                    fmt_f64(b as f64 * w),
                    fmt_f64((b + 1) as f64 * w),
                    fmt_f64(d)
                ));
            }
        };
        rows("x", &a.x_counts, 1.0, 0, &mut s);
        rows("T", &a.t_counts, a.t_top, a.t_above, &mut s);
        s.push_str(&format!("T,{},inf,{},\n", fmt_f64(a.t_top), a.t_above));
        s
    }

    fn autocorrelation(&self) -> String {
        let mut s = String::from("lag,tau,C,C_err\n");
        let c = autocorrelation(&self.series, MAX_LAG);
        let dt = if self.times.len() > 1 {
            self.times[1] - self.times[0]
        } else {
            0.0
        };
        for (lag, (m, e)) in c.iter().enumerate() {
            s.push_str(&format!(
                "{lag},{},{},{}\n",
                fmt_f64(lag as f64 * dt),
                fmt_f64(*m),
                fmt_f64(*e)
            ));
        }
        s
    }
}

/// `block_moments.csv`: per block size, `<dx^2>`, the Binder cumulant, the peaks of
/// `P_l(x)` and their distance, each with its jackknife error over the groups.
fn block_moments(sums: &BlockSums) -> String {
    let mut s = String::from(
        "l,blocks,samples,m2,m2_err,binder,binder_err,x_d,x_d_err,x_l,x_l_err,width,width_err\n",
    );
    for size in &sums.sizes {
        let Some(e) = size.estimates() else { continue };
        let samples: u64 = size.groups.iter().map(|g| g.samples).sum();
        let cells: Vec<String> = [e.m2, e.binder, e.x_d, e.x_l, e.width]
            .iter()
            .flat_map(|v| [cell(Some(v.value)), cell(Some(v.error))])
            .collect();
        s.push_str(&format!(
            "{},{},{samples},{}\n",
            size.l,
            size.blocks,
            cells.join(",")
        ));
    }
    s
}

/// `block_histograms.csv`: `l,lo,hi,count,density`, `P_l(x)` pooled over the window.
fn block_histograms(sums: &BlockSums) -> String {
    let mut s = String::from("l,lo,hi,count,density\n");
    let w = 1.0 / BLOCK_BINS as f64;
    for size in &sums.sizes {
        let counts: Vec<u64> = (0..BLOCK_BINS)
            .map(|b| {
                size.groups
                    .iter()
                    .map(|g| g.counts.get(b).copied().unwrap_or(0))
                    .sum()
            })
            .collect();
        let total = counts.iter().sum::<u64>().max(1) as f64;
        for (b, c) in counts.iter().enumerate() {
            s.push_str(&format!(
                "{},{},{},{c},{}\n",
                size.l,
                fmt_f64(b as f64 * w),
                fmt_f64((b + 1) as f64 * w),
                fmt_f64(*c as f64 / (total * w))
            ));
        }
    }
    s
}
