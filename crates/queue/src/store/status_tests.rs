//! The campaign ETA rates its queued runs on the thread count the running
//! runs report: a worker's `--threads-per-run` overrides the campaign
//! file's, and the paper campaign (file: 2 threads, workers: 1) was told
//! the 2-thread rate for every queued run.

use std::path::Path;

use super::scratch_db::on_scratch_sqlite;
use super::{ClaimedRun, DbLocation, Store, WorkerIdentity};
use crate::rates::Rates;
use crate::spec::parse_campaign;
use granular_physics::run::progress::RunProgress;

#[tokio::test]
async fn queued_runs_take_the_running_runs_thread_count() {
    on_scratch_sqlite("threads", |db| async move { threads_follow(&db).await }).await;
}

async fn threads_follow(db: &DbLocation) {
    let campaign = parse_campaign(
        "name = \"t\"\nseeds = 3\nthreads_per_run = 2\n[defaults]\nn = 3\n[[domain]]\ndomain = \"2d\"\nshape = \"sphere\"\npsi = [1.0]\n",
        Path::new("t.toml"),
    )
    .unwrap();
    let store = Store::open_for_writing(db).await.unwrap();
    store.submit(&campaign, "t").await.unwrap();
    let rates = Rates::built_in();
    let basis = |status: &[super::CampaignStatus]| status[0].eta_basis.clone();
    let worker = WorkerIdentity {
        id: "w".into(),
        host: "h".into(),
        pid: 1,
        slurm_job: None,
    };
    let claimed = store.claim(&worker, 1, 60_000, None).await.unwrap();
    let c = &claimed[0];
    // A running run that does not say its threads (an older worker): the
    // campaign's two.
    beat(&store, c, "").await;
    let before = store.status_with(Some("t"), &rates).await.unwrap();
    assert!(
        basis(&before).contains("on 2 threads"),
        "{}",
        basis(&before)
    );
    // One that runs on one thread: the queued runs too.
    beat(&store, c, r#", "threads": 1"#).await;
    let during = store.status_with(Some("t"), &rates).await.unwrap();
    assert!(
        basis(&during).contains("on 1 thread "),
        "{}",
        basis(&during)
    );
    assert!(
        !basis(&during).contains("on 2 threads"),
        "{}",
        basis(&during)
    );
}

/// A heartbeat of the claimed run `c` with a fill progress, `threads`
/// (JSON) appended to its fields.
async fn beat(store: &Store, c: &ClaimedRun, threads: &str) {
    let progress: RunProgress = serde_json::from_str(&format!(
        r#"{{"phase": "fill", "fraction": 0.5, "sim_time_s": 0.01, "step": 10{threads}}}"#
    ))
    .unwrap();
    let alive = store.heartbeat(c.id, &c.lease_token, 60_000, Some(&progress));
    assert!(alive.await.unwrap());
}
