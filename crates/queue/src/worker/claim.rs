//! Claiming runs into free slots: whether another run fits before the
//! deadline, the claim itself, a rejected checkpoint moved aside before a
//! run starts, and a claimed attempt that never started ended as failed.

use std::path::Path;

use super::child::spawn_run;
use super::{Active, WorkerConfig, checked_run_dir};
use crate::guard;
use crate::queue::Outcome;
use crate::store::{ClaimedRun, Store, StoreError, WorkerIdentity};
use granular_physics::run::dir::RunDir;

/// Whether a run claimed now would end before the deadline, judged by the
/// median wall time of the finished runs (unknown before the first one
/// finishes: then it is tried). A run that does not fit after all is
/// checkpointed at the time-limit warning and resumed by the next job.
pub(super) async fn time_for_another_run(
    store: &Store,
    config: &WorkerConfig,
) -> Result<bool, StoreError> {
    let Some(deadline) = config.deadline_ms else {
        return Ok(true);
    };
    let left_s = (deadline - crate::store::now_ms()) as f64 / 1000.0;
    let expected = store
        .expected_run_seconds(config.campaign.as_deref())
        .await?;
    let fits = left_s > 0.0 && expected.is_none_or(|e| e < left_s);
    if !fits {
        eprintln!(
            "not claiming more runs: {:.0} s left before the deadline{}",
            left_s.max(0.0),
            expected
                .map(|e| format!(", a run takes about {e:.0} s"))
                .unwrap_or_default()
        );
    }
    Ok(fits)
}

/// Claim runs until `jobs` are active or none is claimable.
pub(super) async fn fill(
    store: &Store,
    config: &WorkerConfig,
    identity: &WorkerIdentity,
    active: &mut Vec<Active>,
) -> Result<(), StoreError> {
    while active.len() < config.jobs {
        let Some(claim) = store
            .claim(identity, 1, config.lease_ms, config.campaign.as_deref())
            .await?
            .pop()
        else {
            break;
        };
        if claim.worker_deaths > claim.max_worker_deaths {
            // Its workers keep dying while they run it (out of memory, a
            // node it crashes): stop handing it out.
            let error = format!(
                "{} workers died (lease expired) while running it, more than max_worker_deaths = {}: look at its run.log and the nodes' logs, then campaign retry",
                claim.worker_deaths, claim.max_worker_deaths
            );
            eprintln!("{}: {error}", claim.run_key);
            store.give_up(claim.id, &claim.lease_token, &error).await?;
            continue;
        }
        if claim.attempt > claim.max_attempts {
            let error = "no attempt left (max_attempts)";
            fail_claim(store, config, &claim, error.to_string()).await?;
            continue;
        }
        let dir = match checked_run_dir(&config.runs_dir, &claim.campaign, &claim.run_key) {
            Ok(dir) => dir,
            Err(e) => {
                fail_claim(store, config, &claim, format!("not started: {e}")).await?;
                continue;
            }
        };
        prepare_checkpoint(&claim, &dir);
        let started = std::time::SystemTime::now();
        match spawn_run(config, &claim, &dir) {
            Ok(child) => {
                if config.verbose {
                    super::live::say(&format!(
                        "started {} {} Ψ={} seed {} (attempt {}/{})",
                        claim.campaign,
                        claim.spec.domain,
                        claim.spec.psi,
                        claim.spec.seed,
                        claim.attempt,
                        claim.max_attempts
                    ));
                }
                let (id, token, fresh) = (claim.id, claim.lease_token.clone(), claim.fresh);
                active.push(Active {
                    claim,
                    child,
                    dir,
                    lease_lost: false,
                    started,
                    reported: None,
                });
                if fresh {
                    store.fresh_started(id, &token).await?;
                }
            }
            Err(e) => {
                let error = format!("cannot start the run in {}: {e}", dir.display());
                fail_claim(store, config, &claim, error).await?;
            }
        }
    }
    Ok(())
}

/// Before a run starts: a checkpoint that fails verification (not a
/// checkpoint, another format version, corrupt, another spec) or one a
/// `retry --fresh` asked to drop is moved aside, kept for inspection and
/// named in the run's log, so the run starts fresh instead of failing
/// every attempt. One that cannot be read at all is left to the run, which
/// reports why.
fn prepare_checkpoint(claim: &ClaimedRun, dir: &Path) {
    let path = RunDir::new(dir).checkpoint();
    if !path.exists() {
        return;
    }
    let why = if claim.fresh {
        "campaign retry --fresh asked to start over".to_string()
    } else {
        match granular_physics::run::execute::checkpoint_rejection(&claim.spec, &path) {
            None => return,
            Some(why) => why,
        }
    };
    let aside = dir.join(format!(
        "checkpoint.bin.rejected-{}",
        crate::store::now_ms()
    ));
    let line = match std::fs::rename(&path, &aside) {
        Ok(()) => format!(
            "worker: checkpoint {} moved to {} ({}); the run starts fresh",
            path.display(),
            aside.display(),
            guard::cut(&why, 400)
        ),
        Err(e) => format!(
            "worker: checkpoint {} should be moved aside ({}) but cannot be: {e}",
            path.display(),
            guard::cut(&why, 400)
        ),
    };
    eprintln!("{line}");
    if let Ok(mut log) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(RunDir::new(dir).log())
    {
        use std::io::Write;
        let _ = writeln!(log, "{line}");
    }
}

/// End a claimed attempt that never started a child as failed.
async fn fail_claim(
    store: &Store,
    config: &WorkerConfig,
    claim: &ClaimedRun,
    error: String,
) -> Result<(), StoreError> {
    store
        .finish(
            claim.id,
            &claim.lease_token,
            &Outcome::Failed(error),
            None,
            config.backoff_base_ms,
        )
        .await?;
    Ok(())
}
