//! granular-campaign: the `campaign` command line over the workspace's
//! crates (ARCHITECTURE.md). The crates are re-exported under the names the
//! layers have always had, so that `granular_campaign::dem::…` and
//! `granular_campaign::campaign::store::…` keep working for tests and
//! library users:
//! - [`geometry`], [`dem`], [`analysis`], [`run`], [`atomic_file`],
//!   [`digest`]: the physics crate (`granular-physics`);
//! - [`campaign`]: campaign files, the queue and its store, workers, Slurm,
//!   archives, the plan (`granular-queue`);
//! - [`report`]: the report, its figures, refinement rounds
//!   (`granular-report`);
//! - [`cli`]: the `campaign` command line, this crate's own code.

pub use granular_physics::{analysis, atomic_file, dem, digest, geometry, run};
pub use granular_queue as campaign;
pub use granular_report as report;
pub use granular_stamp::CODE_VERSION;

pub mod cli;
