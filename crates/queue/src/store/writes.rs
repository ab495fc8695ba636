//! The queue's writes: submitting, claiming, heartbeats and leases,
//! finishing attempts (the decisions of [`crate::queue`]),
//! cancelling, retrying and the Slurm job records.

use sqlx::Row;
use sqlx::any::AnyRow;

use super::results::insert_result;
use super::*;
use crate::per_spec::Resolved;

/// Runs inserted by one statement of [`Store::submit`]: 10 parameters each,
/// 5,000 a statement, well inside SQLite's 32,766 and PostgreSQL's 65,535.
const SUBMIT_BATCH: usize = 500;

impl Store {
    /// Insert a campaign and its runs idempotently: runs already present
    /// (same key) are left alone; a campaign that grew gets only its new
    /// runs; one whose submitted runs are no longer all in the file is
    /// refused ([`StoreError::ChangedSpec`]).
    pub async fn submit(
        &self,
        campaign: &Campaign,
        name: &str,
    ) -> Result<SubmitSummary, StoreError> {
        crate::guard::check_name(name).map_err(StoreError::InvalidName)?;
        let mut tx = self.begin().await?;
        if let Some(lock) = self.backend().serialize_submissions() {
            sqlx::query(lock).execute(&mut *tx).await.in_store(self)?;
        }
        let now = now_ms();
        let existing: Option<i64> = sqlx::query_scalar("SELECT id FROM campaigns WHERE name = $1")
            .bind(name)
            .fetch_optional(&mut *tx)
            .await
            .in_store(self)?;
        let id = match existing {
            Some(id) => {
                let keys: Vec<String> =
                    // Runs of refinement rounds are not in the file.
                    sqlx::query_scalar(
                        "SELECT run_key FROM runs WHERE campaign_id = $1 AND refine_round IS NULL",
                    )
                        .bind(id)
                        .fetch_all(&mut *tx)
                        .await
                        .in_store(self)?;
                let planned: std::collections::HashSet<&str> =
                    campaign.runs.iter().map(|r| r.key.as_str()).collect();
                if keys.iter().any(|k| !planned.contains(k.as_str())) {
                    return Err(StoreError::ChangedSpec {
                        name: name.to_string(),
                    });
                }
                sqlx::query(
                    "UPDATE campaigns SET spec_toml = $1, spec_hash = $2, updated_at = $3 WHERE id = $4",
                )
                .bind(&campaign.source)
                .bind(&campaign.source_hash)
                .bind(now)
                .bind(id)
                .execute(&mut *tx)
                .await
                .in_store(self)?;
                id
            }
            None => sqlx::query_scalar(
                "INSERT INTO campaigns (name, description, spec_toml, spec_hash, code_version, threads_per_run, created_at, updated_at)
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8) RETURNING id",
            )
            .bind(name)
            .bind(&campaign.description)
            .bind(&campaign.source)
            .bind(&campaign.source_hash)
            .bind(granular_stamp::CODE_VERSION)
            .bind(campaign.threads_per_run as i64)
            .bind(now)
            .bind(now)
            .fetch_one(&mut *tx)
            .await
            .in_store(self)?,
        };
        let mut added = 0;
        // One statement per batch of runs, all in the one transaction: a
        // statement per run took ~4 ms each on PostgreSQL (10,000 runs:
        // 41 s with the resolving below).
        let mut resolved = Resolved::new();
        for batch in campaign.runs.chunks(SUBMIT_BATCH) {
            let rows: Vec<String> = (0..batch.len())
                .map(|k| {
                    let p = |j: usize| format!("${}", k * 10 + j);
                    format!(
                        "({}, {}, {}, {}, {}, {}, {}, {}, {}, {})",
                        p(1),
                        p(2),
                        p(3),
                        p(4),
                        p(5),
                        p(6),
                        p(7),
                        p(8),
                        p(9),
                        p(10)
                    )
                })
                .collect();
            let sql = format!(
                "INSERT INTO runs (campaign_id, run_key, spec_json, domain, shape, psi, seed, max_attempts, updated_at, max_worker_deaths)
                 VALUES {} ON CONFLICT (campaign_id, run_key) DO NOTHING",
                rows.join(", ")
            );
            let mut insert = sqlx::query(&sql);
            for run in batch {
                let spec = resolved.of(&run.spec);
                // `spec.canonical_json()`, its second resolving shared too.
                let canonical = resolved.of(&spec);
                insert = insert
                    .bind(id)
                    .bind(&run.key)
                    .bind(serde_json::to_string(&canonical).expect("RunSpec serialises"))
                    .bind(spec.domain.name())
                    .bind(spec.shape().name())
                    .bind(spec.psi)
                    .bind(spec.seed as i64)
                    .bind(campaign.max_attempts as i64)
                    .bind(now)
                    .bind(campaign.max_worker_deaths as i64);
            }
            let done = insert.execute(&mut *tx).await.in_store(self)?;
            added += done.rows_affected() as usize;
        }
        tx.commit().await.in_store(self)?;
        Ok(SubmitSummary {
            campaign: name.to_string(),
            added,
            already_present: campaign.runs.len() - added,
        })
    }

    /// Claim up to `limit` runs in one atomic statement (see
    /// [`super::queue::is_claimable`]); the attempt count rises by one and
    /// an attempt row is opened for each.
    pub async fn claim(
        &self,
        worker: &WorkerIdentity,
        limit: usize,
        lease_ms: i64,
        campaign: Option<&str>,
    ) -> Result<Vec<ClaimedRun>, StoreError> {
        let now = now_ms();
        let token = uuid::Uuid::new_v4().to_string();
        let mut tx = self.begin().await?;
        // The claimable condition mirrors queue::is_claimable.
        let claim = format!(
            "UPDATE runs SET state = 'running', lease_owner = $1,
                    attempts = CASE WHEN state = 'running' THEN attempts ELSE attempts + 1 END,
                    worker_deaths = CASE WHEN state = 'running' THEN worker_deaths + 1 ELSE worker_deaths END,
                    lease_token = $2 || '-' || CAST(id AS TEXT), lease_expires_at = $3 + $4, started_at = $3,
                    phase = NULL, fraction = NULL, progress_json = NULL, updated_at = $3
             WHERE id IN (
                SELECT r.id FROM runs r JOIN campaigns c ON c.id = r.campaign_id
                WHERE ((r.state = 'queued' AND r.next_attempt_at <= $3)
                    OR (r.state = 'running' AND r.lease_expires_at < $3))
                  AND ($5 IS NULL OR c.name = $5)
                ORDER BY r.id LIMIT $6{})
             RETURNING id, campaign_id, run_key, spec_json, lease_token, attempts, max_attempts,
                       worker_deaths, max_worker_deaths, fresh_start",
            self.backend().skip_locked_runs()
        );
        let rows = sqlx::query(&claim)
            .bind(&worker.id)
            .bind(&token)
            .bind(now)
            .bind(lease_ms)
            .bind(campaign)
            .bind(limit as i64)
            .fetch_all(&mut *tx)
            .await
            .in_store(self)?;
        let mut claimed = Vec::with_capacity(rows.len());
        for row in rows {
            claimed.push(self.open_attempt(&mut tx, &row, worker, now).await?);
        }
        tx.commit().await.in_store(self)?;
        Ok(claimed)
    }

    /// Close the attempt of a vanished worker and open the claimer's.
    async fn open_attempt(
        &self,
        tx: &mut Tx,
        row: &AnyRow,
        worker: &WorkerIdentity,
        now: i64,
    ) -> Result<ClaimedRun, StoreError> {
        let id: i64 = row.get("id");
        let campaign_id: i64 = row.get("campaign_id");
        let lease_token: String = row.get("lease_token");
        sqlx::query(
            "UPDATE attempts SET ended_at = $1, outcome = 'lease-expired', error = 'the worker stopped renewing its lease'
             WHERE run_id = $2 AND ended_at IS NULL",
        )
        .bind(now)
        .bind(id)
        .execute(&mut **tx)
        .await
        .in_store(self)?;
        let attempt: i64 = row.get("attempts");
        let deaths: i64 = row.get("worker_deaths");
        sqlx::query(
            "INSERT INTO attempts (run_id, number, worker_id, host, pid, lease_token, started_at)
             VALUES ($1, $2, $3, $4, $5, $6, $7)",
        )
        .bind(id)
        .bind(attempt + deaths)
        .bind(&worker.id)
        .bind(&worker.host)
        .bind(worker.pid as i64)
        .bind(&lease_token)
        .bind(now)
        .execute(&mut **tx)
        .await
        .in_store(self)?;
        let (campaign, threads): (String, i64) =
            sqlx::query_as("SELECT name, threads_per_run FROM campaigns WHERE id = $1")
                .bind(campaign_id)
                .fetch_one(&mut **tx)
                .await
                .in_store(self)?;
        let spec_json: String = row.get("spec_json");
        let spec: RunSpec = serde_json::from_str(&spec_json)
            .map_err(|e| self.sql(sqlx::Error::Decode(Box::new(e))))?;
        Ok(ClaimedRun {
            id,
            campaign,
            run_key: row.get("run_key"),
            spec,
            lease_token,
            attempt: attempt as u32,
            max_attempts: row.get::<i64, _>("max_attempts") as u32,
            worker_deaths: deaths as u32,
            max_worker_deaths: row.get::<i64, _>("max_worker_deaths") as u32,
            fresh: row.get::<i64, _>("fresh_start") != 0,
            threads_per_run: threads.max(1) as usize,
        })
    }

    /// Extend a lease and record progress. `false`: the lease is lost
    /// (expired and reclaimed, or the run was cancelled) — stop the run.
    pub async fn heartbeat(
        &self,
        run_id: i64,
        token: &str,
        lease_ms: i64,
        progress: Option<&RunProgress>,
    ) -> Result<bool, StoreError> {
        let now = now_ms();
        let mut tx = self.begin().await?;
        let done = nullable_floats(
            "UPDATE runs SET lease_expires_at = $1, phase = COALESCE($2, phase), fraction = COALESCE($3, fraction),
                    sim_time_s = COALESCE($4, sim_time_s), progress_json = COALESCE($8, progress_json), updated_at = $5
             WHERE id = $6 AND lease_token = $7 AND state = 'running'",
        )
        .bind(now + lease_ms)
        .bind(progress.map(|p| p.phase.name()))
        .bind(progress.map(|p| p.fraction))
        .bind(progress.map(|p| p.sim_time_s))
        .bind(now)
        .bind(run_id)
        .bind(token)
        .bind(progress.and_then(|p| serde_json::to_string(p).ok()))
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        tx.commit().await.in_store(self)?;
        Ok(done.rows_affected() == 1)
    }

    /// Record the end of an attempt (guarded by the lease token) and move
    /// the run as [`after_attempt`] decides. `result` is `result.json` for
    /// [`Outcome::Done`]. Returns `false` if the lease was lost meanwhile.
    pub async fn finish(
        &self,
        run_id: i64,
        token: &str,
        outcome: &Outcome,
        result: Option<&RunResult>,
        backoff_base_ms: i64,
    ) -> Result<bool, StoreError> {
        let now = now_ms();
        let mut tx = self.begin().await?;
        let leased = format!(
            "SELECT attempts, max_attempts, lease_expires_at, next_attempt_at FROM runs
             WHERE id = $1 AND lease_token = $2 AND state = 'running'{}",
            self.backend().lock_rows()
        );
        let row = sqlx::query(&leased)
            .bind(run_id)
            .bind(token)
            .fetch_optional(&mut *tx)
            .await
            .in_store(self)?;
        let Some(row) = row else {
            sqlx::query(
                "UPDATE attempts SET ended_at = $1, outcome = 'lease-lost' WHERE lease_token = $2 AND ended_at IS NULL",
            )
            .bind(now)
            .bind(token)
            .execute(&mut *tx)
            .await
            .in_store(self)?;
            tx.commit().await.in_store(self)?;
            return Ok(false);
        };
        let ticket = RunTicket {
            state: RunState::Running,
            attempts: row.get::<i64, _>("attempts") as u32,
            max_attempts: row.get::<i64, _>("max_attempts") as u32,
            lease_expires_at: row.get("lease_expires_at"),
            next_attempt_at: row.get("next_attempt_at"),
        };
        let t = after_attempt(&ticket, outcome, now, backoff_base_ms);
        let error = match outcome {
            Outcome::Failed(e) => Some(e.as_str()),
            _ => None,
        };
        sqlx::query(
            "UPDATE attempts SET ended_at = $1, outcome = $2, error = $3 WHERE lease_token = $4",
        )
        .bind(now)
        .bind(outcome.name())
        .bind(error)
        .bind(token)
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        sqlx::query(
            "UPDATE runs SET state = $1, attempts = $2, next_attempt_at = $3, last_error = COALESCE($4, last_error),
                    lease_owner = NULL, lease_token = NULL, lease_expires_at = NULL,
                    phase = CASE WHEN $1 = 'done' THEN 'done' ELSE phase END,
                    fraction = CASE WHEN $1 = 'done' THEN 1.0 ELSE fraction END, updated_at = $5
             WHERE id = $6",
        )
        .bind(t.state.name())
        .bind(t.attempts as i64)
        .bind(t.next_attempt_at)
        .bind(&t.last_error)
        .bind(now)
        .bind(run_id)
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        if let Some(result) = result {
            insert_result(self, &mut tx, run_id, result, now).await?;
        }
        tx.commit().await.in_store(self)?;
        Ok(true)
    }

    /// Fail a claimed run at once, whatever its attempts (it keeps killing
    /// its workers). Returns `false` if the lease was lost meanwhile.
    pub async fn give_up(&self, run_id: i64, token: &str, error: &str) -> Result<bool, StoreError> {
        let now = now_ms();
        let mut tx = self.begin().await?;
        let done = sqlx::query(
            "UPDATE runs SET state = 'failed', last_error = $1, lease_owner = NULL, lease_token = NULL,
                    lease_expires_at = NULL, updated_at = $2
             WHERE id = $3 AND lease_token = $4 AND state = 'running'",
        )
        .bind(error)
        .bind(now)
        .bind(run_id)
        .bind(token)
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        sqlx::query(
            "UPDATE attempts SET ended_at = $1, outcome = 'failed', error = $2 WHERE lease_token = $3 AND ended_at IS NULL",
        )
        .bind(now)
        .bind(error)
        .bind(token)
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        tx.commit().await.in_store(self)?;
        Ok(done.rows_affected() == 1)
    }

    /// The fresh start a claim asked for has been made (its checkpoint is
    /// moved aside): later attempts resume again.
    pub async fn fresh_started(&self, run_id: i64, token: &str) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        sqlx::query("UPDATE runs SET fresh_start = 0 WHERE id = $1 AND lease_token = $2")
            .bind(run_id)
            .bind(token)
            .execute(&mut *tx)
            .await
            .in_store(self)?;
        tx.commit().await.in_store(self)
    }

    /// Register a worker (or refresh its heartbeat).
    pub async fn worker_heartbeat(
        &self,
        w: &WorkerIdentity,
        jobs: usize,
    ) -> Result<(), StoreError> {
        let now = now_ms();
        let mut tx = self.begin().await?;
        sqlx::query(
            "INSERT INTO workers (id, host, pid, jobs, started_at, last_heartbeat, slurm_job)
             VALUES ($1, $2, $3, $4, $5, $5, $6)
             ON CONFLICT (id) DO UPDATE SET last_heartbeat = excluded.last_heartbeat",
        )
        .bind(&w.id)
        .bind(&w.host)
        .bind(w.pid as i64)
        .bind(jobs as i64)
        .bind(now)
        .bind(&w.slurm_job)
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        tx.commit().await.in_store(self)
    }

    /// Mark a worker stopped.
    pub async fn worker_stopped(&self, w: &WorkerIdentity) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        sqlx::query("UPDATE workers SET stopped_at = $1 WHERE id = $2")
            .bind(now_ms())
            .bind(&w.id)
            .execute(&mut *tx)
            .await
            .in_store(self)?;
        tx.commit().await.in_store(self)
    }

    /// Record a submitted Slurm job array.
    pub async fn record_slurm_job(
        &self,
        campaign: &str,
        job: &SlurmJob,
        script: &str,
    ) -> Result<(), StoreError> {
        let id = self.campaign_id(campaign).await?;
        let mut tx = self.begin().await?;
        sqlx::query(
            "INSERT INTO slurm_jobs (campaign_id, job_id, workers, time_limit_s, partition, account, script, submitted_at)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8)",
        )
        .bind(id)
        .bind(&job.job_id)
        .bind(job.workers)
        .bind(job.time_limit_s)
        .bind(&job.partition)
        .bind(&job.account)
        .bind(script)
        .bind(job.submitted_at)
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        tx.commit().await.in_store(self)
    }

    /// Cancel the campaign's queued and running runs (workers notice at
    /// their next heartbeat). Returns how many were cancelled.
    pub async fn cancel(&self, name: &str) -> Result<u64, StoreError> {
        let id = self.campaign_id(name).await?;
        let mut tx = self.begin().await?;
        let done = sqlx::query(
            "UPDATE runs SET state = 'cancelled', lease_token = NULL, lease_owner = NULL, lease_expires_at = NULL, updated_at = $1
             WHERE campaign_id = $2 AND state IN ('queued', 'running')",
        )
        .bind(now_ms())
        .bind(id)
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        tx.commit().await.in_store(self)?;
        Ok(done.rows_affected())
    }

    /// Queue failed runs again (and cancelled ones unless `failed_only`),
    /// with a fresh attempt budget. Returns how many.
    /// With `fresh`, their workers move the checkpoints aside and start
    /// them over.
    pub async fn retry(
        &self,
        name: &str,
        failed_only: bool,
        fresh: bool,
    ) -> Result<u64, StoreError> {
        let id = self.campaign_id(name).await?;
        let mut tx = self.begin().await?;
        let done = sqlx::query(
            "UPDATE runs SET state = 'queued', attempts = 0, worker_deaths = 0, next_attempt_at = 0, updated_at = $1,
                    fresh_start = $4
             WHERE campaign_id = $2 AND (state = 'failed' OR ($3 = 0 AND state = 'cancelled'))",
        )
        .bind(now_ms())
        .bind(id)
        .bind(failed_only as i64)
        .bind(fresh as i64)
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        tx.commit().await.in_store(self)?;
        Ok(done.rows_affected())
    }
}
