//! What the command line runs, by what a user runs: one run ([`run`], with its integrators;
//! its memory in [`memory`], its typed summary in [`summary`], its analysis in
//! [`analyze`]); the samplers ([`sample`], the semigrand one with it); the studies of many runs
//! ([`studies`]); the paper's reproduction ([`reproduce`]); and the charts and curves they
//! draw and read ([`report`]).

pub mod analyze;
pub mod memory;
pub mod report;
pub mod reproduce;
pub mod run;
pub mod sample;
pub mod studies;
pub mod summary;
