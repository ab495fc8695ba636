//! Helpers shared by the integration tests of the command line: the
//! database a test runs against (`db`), the small campaign files the tests
//! submit (`campaigns`), and running the `campaign` binary and waiting on it
//! (`commands`). One home, so that a fix to a helper reaches every test.
#![allow(dead_code, unused_imports)] // each test binary uses its own part of this module

mod campaigns;
mod commands;
mod db;

pub use campaigns::*;
pub use commands::*;
pub use db::*;
