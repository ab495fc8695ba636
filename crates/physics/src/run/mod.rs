//! One DEM run of the study, from a [`spec::RunSpec`] to a compressed
//! packing on disk (docs/spec.md §4–5).

pub mod dir;
pub mod domain;
pub mod execute;
pub mod plan;
pub mod pour;
pub mod progress;
pub mod protocol;
pub mod result;
pub mod schema1;
pub mod series;
pub mod spec;
