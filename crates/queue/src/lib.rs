//! granular-queue: campaign files, the job queue and its store, workers,
//! Slurm job arrays of workers, campaign archives (export and import).

pub mod archive;
pub mod calibrate;
pub mod calibration;
pub mod display;
pub mod eta;
pub mod guard;
pub mod layout;
pub mod per_spec;
pub mod plan;
pub mod queue;
pub mod rates;
pub mod run_eta;
pub mod slurm;
pub mod spec;
pub mod store;
pub mod worker;
