//! Heartbeats and progress: every lease renewed each quarter lease, and a
//! run's changed progress.json passed on to the store in between.

use std::time::Duration;

use super::child::terminate;
use super::{Active, WorkerConfig};
use crate::store::{Store, StoreError, WorkerIdentity};
use granular_physics::run::dir::RunDir;
use granular_physics::run::progress::RunProgress;

/// How often the runs' progress.json (written by the runs at most every
/// 2 s) is looked at between heartbeats, and passed on to the store when
/// it changed.
pub(super) const PROGRESS_EVERY: Duration = Duration::from_secs(2);

/// Renew every lease and record progress; a lost lease stops its child.
pub(super) async fn heartbeat(
    store: &Store,
    config: &WorkerConfig,
    identity: &WorkerIdentity,
    active: &mut [Active],
) -> Result<(), StoreError> {
    store.worker_heartbeat(identity, config.jobs).await?;
    for a in active.iter_mut().filter(|a| !a.lease_lost) {
        let progress = RunProgress::read(&RunDir::new(&a.dir));
        renew(store, config, a, progress).await?;
    }
    Ok(())
}

/// Between heartbeats: the progress of each run whose progress.json has
/// changed since it was last stored (renewing its lease with it), so that
/// `status` is a few seconds behind the run, not a quarter lease.
pub(super) async fn report_progress(
    store: &Store,
    config: &WorkerConfig,
    active: &mut [Active],
) -> Result<(), StoreError> {
    for a in active.iter_mut().filter(|a| !a.lease_lost) {
        let progress = RunProgress::read(&RunDir::new(&a.dir));
        if progress.is_some() && progress != a.reported {
            renew(store, config, a, progress).await?;
        }
    }
    Ok(())
}

/// Renew one run's lease with its progress; a lost lease stops its child.
async fn renew(
    store: &Store,
    config: &WorkerConfig,
    a: &mut Active,
    progress: Option<RunProgress>,
) -> Result<(), StoreError> {
    if store
        .heartbeat(
            a.claim.id,
            &a.claim.lease_token,
            config.lease_ms,
            progress.as_ref(),
        )
        .await?
    {
        a.reported = progress;
    } else {
        a.lease_lost = true;
        terminate(&a.child);
    }
    Ok(())
}
