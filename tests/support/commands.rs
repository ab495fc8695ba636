//! Running the `campaign` binary from a test, and waiting on it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use assert_cmd::Command;
use serde_json::Value;

use super::TestDb;

/// The `campaign` binary cargo built for these tests.
pub fn campaign_bin() -> PathBuf {
    assert_cmd::cargo::cargo_bin("campaign")
}

/// `campaign` against the test's database (through CAMPAIGN_DB), run in
/// its scratch folder (so run directories and reports land there).
pub fn campaign(db: &TestDb, dir: &Path) -> Command {
    let mut c = Command::cargo_bin("campaign").unwrap();
    c.env("CAMPAIGN_DB", db.arg()).current_dir(dir);
    c
}

/// `campaign status --json` of the test's database.
pub fn status(db: &TestDb, dir: &Path) -> Value {
    let out = campaign(db, dir)
        .args(["status", "--json"])
        .assert()
        .success();
    serde_json::from_slice(&out.get_output().stdout).unwrap()
}

/// `campaign submit --detach FILE`: queue the runs, start nothing.
pub fn submit_detached(db: &TestDb, dir: &Path, file: &Path) {
    campaign(db, dir)
        .args(["submit", "--detach"])
        .arg(file)
        .assert()
        .success();
}

/// A worker of one run at a time that exits when the queue is empty, its
/// standard error piped for the test to read.
pub fn worker(db: &TestDb, dir: &Path, extra: &[&str]) -> Child {
    Process::new(campaign_bin())
        .args(["worker", "--exit-when-empty", "--jobs", "1"])
        .args(extra)
        .env("CAMPAIGN_DB", db.arg())
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Standard output of a command that must succeed.
pub fn stdout(c: &mut Command) -> String {
    let out = c.assert().success();
    String::from_utf8_lossy(&out.get_output().stdout).to_string()
}

/// `out` parsed as JSON, or a failure that shows it.
pub fn json_of(out: &[u8]) -> Value {
    serde_json::from_slice(out)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(out)))
}

/// Poll `done` every 0.1 s; fail after `timeout`, naming `what`.
pub fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Wait for `child` at most `limit`; kill it (and fail) past that.
pub fn wait_at_most(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
