//! What the command line runs: a run, its analysis, the accuracy study and the paper's
//! reproduction.

pub mod analyze;
pub mod batch;
pub mod child;
pub mod curves;
pub mod ensemble;
pub mod ensemble_report;
pub mod figures;
pub mod memory;
pub mod reproduce;
pub mod run;
pub mod scaling;
pub mod stepper;
pub mod study;
pub mod summary;
pub mod targets;
