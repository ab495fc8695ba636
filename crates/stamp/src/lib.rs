//! granular-stamp: the version that results and campaigns record as
//! `code_version`. Its own crate, so that the commit stamp, which changes
//! with every edit of a tracked file (`-dirty`), rebuilds only this crate
//! and those that record it (queue, report, the binary), not the simulator.
//! The physics crate is told the stamp through `RunOptions::code_version`.

/// The package version and the commit it was built from (`build.rs`), e.g.
/// `0.1.0+019a78c1d2e3` (`-dirty` when built from uncommitted changes,
/// `unknown` outside a git checkout).
pub const CODE_VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), "+", env!("GIT_COMMIT"));
