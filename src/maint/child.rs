//! A child `demix` process measured from outside: its exit status, wall and CPU time and
//! peak resident set (`VmHWM` of `/proc/<pid>/status`, read until it exits). The reports that
//! quote memory and time of whole runs (the scaling report's memory per particle, the
//! targets report) measure them this way, so the numbers include everything a user's run
//! pays for.

use demix::error::{Error, ReportProblem};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What was measured of one child run.
#[derive(Clone, Copy, Debug)]
pub struct Measured {
    /// Peak resident set, bytes.
    pub peak_bytes: f64,
    /// Wall seconds from spawn to exit.
    pub wall_s: f64,
    /// CPU seconds (user and system, all threads), as last sampled before it exited
    /// (every 20 ms: at most that much is missed).
    pub cpu_s: f64,
}

/// `VmHWM` of process `pid`, bytes, while it runs.
fn peak_of(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// User plus system CPU seconds of process `pid` so far (`/proc/<pid>/stat` fields 14 and
/// 15, in the kernel's `USER_HZ` = 100 ticks per second of the Linux ABI).
fn cpu_of(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name, field 2, is in parentheses and may hold spaces: count from after it.
    let rest = &s[s.rfind(')')? + 1..];
    let mut f = rest.split_whitespace().skip(11);
    let utime: f64 = f.next()?.parse().ok()?;
    let stime: f64 = f.next()?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Runs `cmd` (stdout discarded, stderr passed through) and measures it; `what` names the
/// run in the error when it fails or no peak could be read.
pub fn run_measured(mut cmd: Command, what: &str) -> Result<Measured, Error> {
    let start = Instant::now();
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| Error::io(what.to_string(), e))?;
    let (mut peak, mut cpu_s) = (0.0f64, 0.0f64);
    let status = loop {
        if let Some(status) = child
            .try_wait()
            .map_err(|e| Error::io(what.to_string(), e))?
        {
            break status;
        }
        peak = peak.max(peak_of(child.id()).unwrap_or(0.0));
        cpu_s = cpu_s.max(cpu_of(child.id()).unwrap_or(0.0));
        std::thread::sleep(Duration::from_millis(20));
    };
    let wall_s = start.elapsed().as_secs_f64();
    if !status.success() || peak == 0.0 {
        return Err(Error::Report(ReportProblem::Probe {
            what: what.to_string(),
            status: status.to_string(),
            peak,
        }));
    }
    Ok(Measured {
        peak_bytes: peak,
        wall_s,
        cpu_s,
    })
}
