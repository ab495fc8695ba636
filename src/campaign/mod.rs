//! The campaign layer: campaign files, the job queue and its store, workers.

pub mod spec;
