//! The studies of many runs, each a room of its own over one batch of child `demix`
//! processes ([`batch`]: resumable, `--jobs`, `--ranks`): the accuracy study
//! ([`study`]), the tolerance's cost to a coarsening study ([`tolerance`]), independent
//! seeds ([`ensemble`], [`ensemble_report`]), relaxation against `T_c - T` ([`relaxation`])
//! and critical slowing down ([`slowing`]), the block analysis of the isolated system
//! ([`critical`]) and finite-size scaling in the semigrand ensemble ([`fss`]).

pub mod batch;
pub mod critical;
pub mod ensemble;
pub mod ensemble_report;
pub mod fss;
pub mod relaxation;
pub mod slowing;
pub mod study;
pub mod tolerance;
