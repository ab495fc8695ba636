//! The children: `campaign run` started on a claimed run, asked to
//! checkpoint and stop (SIGTERM), and reaped, their exit status and
//! result.json read as the attempt's outcome and stored.

use std::path::Path;
use std::process::Stdio;

use tokio::process::{Child, Command};

use super::lines::{ATTEMPT_LINE, finished_line, log_tail};
use super::{Active, WorkerConfig, WorkerSummary, hostname};
use crate::guard;
use crate::queue::Outcome;
use crate::store::{ClaimedRun, Store, StoreError};
use granular_physics::run::dir::RunDir;
use granular_physics::run::execute::EXIT_INTERRUPTED;
use granular_physics::run::result::RunResult;

/// Write the run's spec into its directory and start `campaign run` on it.
pub(super) fn spawn_run(
    config: &WorkerConfig,
    claim: &ClaimedRun,
    dir: &Path,
) -> std::io::Result<Child> {
    std::fs::create_dir_all(dir)?;
    let spec = toml::to_string(&claim.spec.resolved()).map_err(std::io::Error::other)?;
    std::fs::write(RunDir::new(dir).spec(), spec)?;
    // An earlier attempt's progress is not this one's.
    let _ = std::fs::remove_file(RunDir::new(dir).progress());
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(RunDir::new(dir).log())?;
    let threads = config.threads_per_run.unwrap_or(claim.threads_per_run);
    // Where each attempt begins in the log. Best effort: a log that cannot
    // be written (full disk) must not keep the run from starting.
    {
        use std::io::Write;
        let _ = writeln!(
            log,
            "{ATTEMPT_LINE}{}/{} of {} {} Ψ={} seed {} started {} on {} ({} thread{})",
            claim.attempt,
            claim.max_attempts,
            claim.campaign,
            claim.spec.domain,
            claim.spec.psi,
            claim.spec.seed,
            crate::display::utc(crate::store::now_ms()),
            hostname(),
            threads,
            if threads == 1 { "" } else { "s" }
        );
    }
    Command::new(&config.binary)
        .arg("run")
        .arg("--spec")
        .arg(RunDir::new(dir).spec())
        .arg("--out")
        .arg(dir)
        .arg("--threads")
        .arg(threads.to_string())
        .arg("--checkpoint-every")
        .arg(config.checkpoint_every_s.to_string())
        .arg("--exit-with-parent")
        // Info: the run's progress lines (phase, %, simulated time, top
        // force, every 10 s and at each phase) go into run.log.
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::from(log))
        .kill_on_drop(false)
        .spawn()
}

/// Ask a child to checkpoint and stop.
pub(super) fn terminate(child: &Child) {
    if let Some(pid) = child.id() {
        // `kill` is the portable way to send SIGTERM without unsafe code.
        let _ = std::process::Command::new("kill")
            .args(["-TERM", &pid.to_string()])
            .status();
    }
}

/// Record the outcome of every child that has exited.
pub(super) async fn reap(
    store: &Store,
    config: &WorkerConfig,
    active: &mut Vec<Active>,
    summary: &mut WorkerSummary,
) -> Result<(), StoreError> {
    let mut k = 0;
    while k < active.len() {
        let status = match active[k].child.try_wait() {
            Ok(Some(status)) => status,
            Ok(None) => {
                k += 1;
                continue;
            }
            Err(e) => {
                tracing::warn!("cannot wait for a run: {e}");
                k += 1;
                continue;
            }
        };
        let a = &active[k];
        let outcome = outcome_of(status, &a.dir);
        let result = match &outcome {
            Outcome::Done => read_result(&a.dir),
            // A complete result written by this attempt counts whatever the
            // exit: a child that cannot write its log (full disk) panics
            // after writing its result.
            Outcome::Failed(_) if wrote_result_since(&a.dir, a.started) => read_result(&a.dir),
            _ => None,
        };
        let outcome = match (&outcome, &result) {
            (Outcome::Done, None) => Outcome::Failed(format!(
                "the run exited 0 but {} is unreadable",
                RunDir::new(&a.dir).result().display()
            )),
            (Outcome::Failed(why), Some(_)) => {
                eprintln!(
                    "{}: the run wrote a complete result.json but then ended badly ({}): its result is kept",
                    a.dir.display(),
                    guard::cut(why, 200)
                );
                Outcome::Done
            }
            _ => outcome,
        };
        // Stored before the child is forgotten: if the database fails
        // here, the next round stores it.
        let stored = store
            .finish(
                a.claim.id,
                &a.claim.lease_token,
                &outcome,
                result.as_ref(),
                config.backoff_base_ms,
            )
            .await;
        let (outcome, kept) = match stored {
            Ok(kept) => (outcome, kept),
            Err(e @ StoreError::ResultRefused { .. }) if !super::is_transient(&e) => {
                let failed = result_refused(&a.claim, &a.dir, &e);
                let kept = store
                    .finish(
                        a.claim.id,
                        &a.claim.lease_token,
                        &failed,
                        None,
                        config.backoff_base_ms,
                    )
                    .await?;
                (failed, kept)
            }
            Err(e) => return Err(e),
        };
        let a = active.swap_remove(k);
        match (&outcome, kept && !a.lease_lost) {
            (_, false) => summary.lost += 1,
            (Outcome::Done, true) => summary.done += 1,
            (Outcome::Interrupted, true) => summary.interrupted += 1,
            (Outcome::Failed(_), true) => summary.failed += 1,
        }
        if config.verbose {
            let wall_s = a.started.elapsed().map(|d| d.as_secs_f64()).unwrap_or(0.0);
            super::live::say(&finished_line(
                &a.claim,
                &outcome,
                result.as_ref(),
                kept,
                wall_s,
            ));
        }
    }
    Ok(())
}

/// A result the database refused for good (not an outage): say which run
/// and which field, keep result.json where it is, and end the attempt as
/// failed with that reason, so that it is not left open and the run is
/// retried (with backoff, or by `campaign retry` once its attempts are
/// spent) and stored once the cause is gone.
fn result_refused(claim: &ClaimedRun, dir: &Path, e: &StoreError) -> Outcome {
    let why = format!(
        "the result of {} {} Ψ={} seed {} (run {}) could not be stored: {e}; its result.json is kept in {}",
        claim.campaign,
        claim.spec.domain,
        claim.spec.psi,
        claim.spec.seed,
        claim.run_key,
        dir.display()
    );
    eprintln!("{why}");
    Outcome::Failed(why)
}

fn outcome_of(status: std::process::ExitStatus, dir: &Path) -> Outcome {
    match status.code() {
        Some(0) => Outcome::Done,
        Some(code) if code == i32::from(EXIT_INTERRUPTED) => Outcome::Interrupted,
        code => {
            let tail = log_tail(&RunDir::new(dir).log());
            let how = match code {
                Some(101) => "the run panicked (exit status 101)".to_string(),
                Some(c) => format!("exit status {c}"),
                None => "killed by a signal".to_string(),
            };
            Outcome::Failed(if tail.is_empty() {
                how
            } else {
                format!("{how}: {tail}")
            })
        }
    }
}

/// Whether result.json was written since `since` (by this attempt).
fn wrote_result_since(dir: &Path, since: std::time::SystemTime) -> bool {
    std::fs::metadata(RunDir::new(dir).result())
        .and_then(|m| m.modified())
        .is_ok_and(|t| t >= since)
}

/// The run's complete result, if its result.json reads as one.
fn read_result(dir: &Path) -> Option<RunResult> {
    let text = std::fs::read_to_string(RunDir::new(dir).result()).ok()?;
    RunResult::from_json(&text).ok()
}
