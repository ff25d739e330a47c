//! What the command line runs: a run, its analysis, the accuracy study, the paper's
//! reproduction, and the studies of many runs (coarsening ensembles, relaxation against
//! the distance to T_c, the block analysis of the fluctuating model's critical region).

pub mod analyze;
pub mod batch;
pub mod critical;
pub mod curves;
pub mod ensemble;
pub mod ensemble_report;
pub mod figures;
pub mod fss;
pub mod memory;
pub mod relaxation;
pub mod reproduce;
pub mod run;
pub mod sample;
pub mod semigrand;
pub mod slowing;
pub mod stepper;
pub mod study;
pub mod summary;
pub mod tolerance;
