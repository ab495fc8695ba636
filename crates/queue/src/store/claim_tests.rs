//! The claim statement of [`Store::claim`] against [`is_claimable`]: every
//! combination of state, retry time and lease expiry is set on a run of a
//! real queue, one claim takes what the SQL allows, and that must be
//! exactly the runs the pure function allows. On SQLite always; on
//! PostgreSQL when `CAMPAIGN_TEST_POSTGRES_URL` names a server
//! (`scripts/pg-test-server.sh`; required when `CAMPAIGN_REQUIRE_POSTGRES`
//! is set, as in CI).

use std::collections::BTreeSet;
use std::path::Path;

use super::scratch_db::{on_scratch_postgres, on_scratch_sqlite};
use super::{DbLocation, Store, WorkerIdentity, now_ms};
use crate::queue::{RunState, RunTicket, is_claimable};
use crate::spec::parse_campaign;

const HOUR_MS: i64 = 3_600_000;

#[tokio::test]
async fn the_claim_statement_takes_exactly_the_claimable_runs_on_sqlite() {
    on_scratch_sqlite("claim", |db| async move { claim_agrees(&db).await }).await;
}

#[tokio::test]
async fn the_claim_statement_takes_exactly_the_claimable_runs_on_postgres() {
    on_scratch_postgres("claim", |db| async move { claim_agrees(&db).await }).await;
}

/// Every state × retry time × lease expiry on a run of the queue at `db`;
/// one claim must take exactly the runs `is_claimable` allows.
async fn claim_agrees(db: &DbLocation) {
    // 5 states × 2 retry times × 3 lease expiries = 30 runs.
    let psis: Vec<String> = (0..10)
        .map(|i| format!("{:.2}", 0.5 + 0.04 * i as f64))
        .collect();
    let text = format!(
        "name = \"claim\"\nseeds = 3\n[defaults]\nn = 16\n[[domain]]\ndomain = \"2d\"\nshape = \"cross\"\npsi = [{}]\n",
        psis.join(", ")
    );
    let campaign = parse_campaign(&text, Path::new("claim.toml")).unwrap();
    let store = Store::open_for_writing(db).await.unwrap();
    store.submit(&campaign, "claim").await.unwrap();
    let ids: Vec<i64> = sqlx::query_scalar("SELECT id FROM runs ORDER BY id")
        .fetch_all(&store.pool())
        .await
        .unwrap();
    assert_eq!(ids.len(), 30);

    // An hour either side of now: the claim's own clock cannot cross them.
    let now = now_ms();
    let (past, future) = (now - HOUR_MS, now + HOUR_MS);
    let mut combos = Vec::new();
    for state in RunState::ALL {
        for next_attempt_at in [past, future] {
            for lease_expires_at in [None, Some(past), Some(future)] {
                combos.push(RunTicket {
                    state,
                    attempts: 1,
                    max_attempts: 3,
                    lease_expires_at,
                    next_attempt_at,
                });
            }
        }
    }
    let mut expected = BTreeSet::new();
    for (&id, t) in ids.iter().zip(&combos) {
        sqlx::query(
            "UPDATE runs SET state = $1, attempts = $2, max_attempts = $3, lease_expires_at = $4,
                    next_attempt_at = $5 WHERE id = $6",
        )
        .bind(t.state.name())
        .bind(t.attempts as i64)
        .bind(t.max_attempts as i64)
        .bind(t.lease_expires_at)
        .bind(t.next_attempt_at)
        .bind(id)
        .execute(&store.pool())
        .await
        .unwrap();
        if is_claimable(t, now) {
            expected.insert(id);
        }
    }
    // Queued and due (3 lease values), running with an expired lease (2
    // retry times): 5 runs.
    assert_eq!(expected.len(), 5);

    let worker = WorkerIdentity {
        id: "w".into(),
        host: "h".into(),
        pid: 1,
        slurm_job: None,
    };
    let claimed: BTreeSet<i64> = store
        .claim(&worker, 100, 60_000, None)
        .await
        .unwrap()
        .iter()
        .map(|c| c.id)
        .collect();
    store.close().await;
    assert_eq!(claimed, expected, "{db}");
}
