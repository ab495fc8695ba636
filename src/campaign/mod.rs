//! The campaign layer: campaign files, the job queue and its store, workers.

pub mod queue;
pub mod report;
pub mod spec;
pub mod store;
pub mod worker;
