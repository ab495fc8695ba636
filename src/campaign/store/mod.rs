//! The campaign database: one store, two engines (SQLite embedded, or a
//! shared PostgreSQL server for clusters) through sqlx's `Any` driver. Every
//! SQL statement of the project lives here and in [`backend`]; the
//! decisions come from [`super::queue`], shared by both engines.
//!
//! Practice: every write transaction starts with [`Backend::begin_write`]
//! (SQLite `BEGIN IMMEDIATE`); the claim is one `UPDATE … RETURNING`
//! statement (on PostgreSQL over `FOR UPDATE SKIP LOCKED` rows); heartbeats
//! and completions filter on the lease token. Migrations run only in
//! [`Store::open_for_writing`] (submit, cancel, retry, slurm), never in
//! workers; on PostgreSQL sqlx holds an advisory lock while migrating, so
//! concurrent submissions cannot race them.

pub mod backend;
#[cfg(test)]
mod claim_tests;
mod lookup;

use crate::run::progress::RunProgress;
use crate::run::result::RunResult;
use serde::Serialize;
use sqlx::any::AnyRow;
use sqlx::{Any, AnyPool, Row, Transaction};

pub use backend::{Backend, DbLocation};
pub use lookup::{AttemptRecord, RunRecord};

use super::queue::{Outcome, RunState, RunTicket, after_attempt};
use super::spec::Campaign;
use crate::run::spec::RunSpec;

/// Why a store operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error(
        "no campaign database at {0}: submit a campaign first (campaign submit FILE) or pass --db PATH"
    )]
    Missing(DbLocation),
    #[error(
        "the database {0} holds no campaign queue yet: submit a campaign first (campaign submit FILE --db {0})"
    )]
    Empty(DbLocation),
    #[error(
        "the database {db} has schema version {found}, newer than this build's {known}: use a newer campaign binary"
    )]
    NewerSchema {
        db: DbLocation,
        found: i64,
        known: i64,
    },
    #[error(
        "the database {db} has schema version {found}, older than this build's {known}: run any writing command (campaign submit, cancel or retry) to upgrade it"
    )]
    OlderSchema {
        db: DbLocation,
        found: i64,
        known: i64,
    },
    #[error("no campaign named '{name}' in {db}{}", known_names(.known))]
    UnknownCampaign {
        name: String,
        db: DbLocation,
        known: Vec<String>,
    },
    #[error(
        "campaign '{name}' already exists with a different specification (runs that were submitted are missing from the new file): submit it with --new-name NAME, or restore the original file"
    )]
    ChangedSpec { name: String },
    #[error(
        "cannot connect to the database {db}: {source}: check that the server runs and that the URL's host, port, user and database are right (passwords go in ~/.pgpass)"
    )]
    Unreachable { db: DbLocation, source: sqlx::Error },
    #[error("{0}")]
    InvalidName(String),
    #[error("refusing the database {db}: {why}")]
    Refused { db: DbLocation, why: String },
    #[error(
        "giving up: the database {db} failed for {seconds:.0} s (--db-outage-seconds), last error: {last}; {running} runs were still going: they checkpoint and stop, and other workers resume them once their leases expire"
    )]
    Outage {
        db: DbLocation,
        seconds: f64,
        running: usize,
        last: String,
    },
    #[error("cannot use the database {db}: {source}")]
    Sql { db: DbLocation, source: sqlx::Error },
    #[error("cannot migrate the database {db}: {source}")]
    Migrate {
        db: DbLocation,
        source: sqlx::migrate::MigrateError,
    },
}

fn known_names(known: &[String]) -> String {
    if known.is_empty() {
        ": the database has no campaigns yet".into()
    } else {
        format!(": known campaigns are {}", known.join(", "))
    }
}

/// Current time in Unix milliseconds.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// A run handed to a worker.
#[derive(Debug, Clone)]
pub struct ClaimedRun {
    pub id: i64,
    pub campaign: String,
    pub run_key: String,
    pub spec: RunSpec,
    pub lease_token: String,
    /// Attempts that ended on their own (failed or this one), from 1.
    pub attempt: u32,
    pub max_attempts: u32,
    /// Attempts ended by their worker's death (lease expired), counted
    /// apart from `attempt`.
    pub worker_deaths: u32,
    pub max_worker_deaths: u32,
    /// Start over: move the checkpoint aside first (`retry --fresh`).
    pub fresh: bool,
    pub threads_per_run: usize,
}

/// One done run's stored result, by run key.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredResult {
    pub run_key: String,
    /// The result, or why the stored JSON does not read as one.
    pub result: Result<RunResult, String>,
}

/// Who a worker is.
#[derive(Debug, Clone)]
pub struct WorkerIdentity {
    pub id: String,
    /// Host name (the Slurm node under Slurm).
    pub host: String,
    pub pid: u32,
    /// `JOBID_TASK` of the Slurm array task this worker is, if any.
    pub slurm_job: Option<String>,
}

/// Result of a submission.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubmitSummary {
    pub campaign: String,
    pub added: usize,
    pub already_present: usize,
}

/// A run as shown by `status`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunStatus {
    pub id: i64,
    pub run_key: String,
    pub domain: String,
    pub shape: String,
    pub psi: f64,
    pub seed: i64,
    pub state: String,
    pub attempts: i64,
    pub max_attempts: i64,
    pub phase: Option<String>,
    pub fraction: Option<f64>,
    pub sim_time_s: Option<f64>,
    pub eta_s: Option<f64>,
    pub lease_owner: Option<String>,
    /// Host of the run's latest attempt.
    pub host: Option<String>,
    /// Slurm array task (`JOBID_TASK`) of the run's latest attempt.
    pub slurm_job: Option<String>,
    pub last_error: Option<String>,
}

/// A Slurm job array submitted for a campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SlurmJob {
    pub job_id: String,
    pub workers: i64,
    pub time_limit_s: i64,
    pub partition: Option<String>,
    pub account: Option<String>,
    /// Unix ms.
    pub submitted_at: i64,
    /// Array tasks per Slurm state from `squeue` (empty: the job has left
    /// the queue); absent where squeue was not asked or cannot run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tasks: Option<std::collections::BTreeMap<String, usize>>,
}

/// A campaign as shown by `status` and `list`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignStatus {
    pub name: String,
    pub total: usize,
    pub queued: usize,
    pub running: usize,
    pub done: usize,
    pub failed: usize,
    pub cancelled: usize,
    pub runs: Vec<RunStatus>,
    pub slurm_jobs: Vec<SlurmJob>,
    /// Wall time until the campaign's queued and running runs have ended
    /// [s], from the wall times of its finished runs; `None` before the
    /// first finishes or while no worker runs it ([`super::eta`]).
    pub eta_s: Option<f64>,
    /// What `eta_s` is based on, or why it is unknown.
    pub eta_basis: String,
}

/// The campaign database.
#[derive(Debug, Clone)]
pub struct Store {
    /// Replaced by [`Store::reconnect`] after trouble.
    pool: std::sync::Arc<std::sync::RwLock<AnyPool>>,
    db: DbLocation,
}

type Tx = Transaction<'static, Any>;

impl Store {
    async fn connect(db: &DbLocation, create: bool) -> Result<Self, StoreError> {
        if let DbLocation::Sqlite(path) = db {
            backend::inspect_sqlite(path)
                .await
                .map_err(|why| StoreError::Refused {
                    db: db.clone(),
                    why,
                })?;
        }
        let pool = db.connect(create).await.map_err(|source| match db {
            DbLocation::Postgres(_) => StoreError::Unreachable {
                db: db.clone(),
                source,
            },
            DbLocation::Sqlite(_) => StoreError::Sql {
                db: db.clone(),
                source,
            },
        })?;
        Ok(Store {
            pool: std::sync::Arc::new(std::sync::RwLock::new(pool)),
            db: db.clone(),
        })
    }

    fn backend(&self) -> Backend {
        self.db.backend()
    }

    fn pool(&self) -> AnyPool {
        self.pool
            .read()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .clone()
    }

    /// Replace the connection pool with a new one (after database trouble:
    /// a SQLite connection whose rollback failed on a full disk stays
    /// marked as inside a transaction). The old pool is closed.
    pub async fn reconnect(&self) -> Result<(), StoreError> {
        let fresh = self.db.connect(false).await.map_err(|e| self.sql(e))?;
        let old = {
            let mut guard = self
                .pool
                .write()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            std::mem::replace(&mut *guard, fresh)
        };
        let _ = tokio::time::timeout(std::time::Duration::from_secs(2), old.close()).await;
        Ok(())
    }

    /// Open (creating a SQLite file if needed) and bring the schema up to
    /// date. For the commands that write: submit, cancel, retry, slurm.
    pub async fn open_for_writing(db: &DbLocation) -> Result<Self, StoreError> {
        let store = Self::connect(db, true).await?;
        store.refuse_newer_schema().await?;
        store.migrate().await?;
        if let Some(mark) = store.backend().mark_as_ours() {
            sqlx::query(mark)
                .execute(&store.pool())
                .await
                .map_err(|e| store.sql(e))?;
        }
        Ok(store)
    }

    /// Apply the pending migrations, one process at a time: on PostgreSQL
    /// sqlx holds an advisory lock; on SQLite, where it takes none, they
    /// run inside one `BEGIN EXCLUSIVE` transaction (each migration in a
    /// savepoint), so a concurrent submit waits and then finds them applied.
    async fn migrate(&self) -> Result<(), StoreError> {
        let migrator = self.backend().migrator();
        let failed = |source| StoreError::Migrate {
            db: self.db.clone(),
            source,
        };
        match self.backend() {
            Backend::Postgres => migrator.run(&self.pool()).await.map_err(failed),
            Backend::Sqlite => {
                let mut tx = self
                    .pool()
                    .begin_with("BEGIN EXCLUSIVE")
                    .await
                    .map_err(|e| self.sql(e))?;
                migrator.run(&mut *tx).await.map_err(failed)?;
                tx.commit().await.map_err(|e| self.sql(e))
            }
        }
    }

    /// Open an existing database whose schema is current (workers, status).
    pub async fn open_existing(db: &DbLocation) -> Result<Self, StoreError> {
        if !db.may_exist() {
            return Err(StoreError::Missing(db.clone()));
        }
        let store = Self::connect(db, false).await?;
        let found = store.schema_version().await?;
        let known = known_schema_version();
        if found == 0 {
            return Err(StoreError::Empty(db.clone()));
        }
        if found > known {
            return Err(StoreError::NewerSchema {
                db: db.clone(),
                found,
                known,
            });
        }
        if found < known {
            return Err(StoreError::OlderSchema {
                db: db.clone(),
                found,
                known,
            });
        }
        Ok(store)
    }

    async fn refuse_newer_schema(&self) -> Result<(), StoreError> {
        let found = self.schema_version().await?;
        let known = known_schema_version();
        if found > known {
            return Err(StoreError::NewerSchema {
                db: self.db.clone(),
                found,
                known,
            });
        }
        Ok(())
    }

    /// Highest applied migration (0 for a new database).
    async fn schema_version(&self) -> Result<i64, StoreError> {
        let exists: Option<String> = sqlx::query_scalar(self.backend().migrations_table_query())
            .fetch_optional(&self.pool())
            .await
            .map_err(|e| self.sql(e))?;
        if exists.is_none() {
            return Ok(0);
        }
        let v: Option<i64> =
            sqlx::query_scalar("SELECT MAX(version) FROM _sqlx_migrations WHERE success")
                .fetch_one(&self.pool())
                .await
                .map_err(|e| self.sql(e))?;
        Ok(v.unwrap_or(0))
    }

    fn sql(&self, source: sqlx::Error) -> StoreError {
        StoreError::Sql {
            db: self.db.clone(),
            source,
        }
    }

    /// Where the database is.
    pub fn location(&self) -> &DbLocation {
        &self.db
    }

    async fn begin(&self) -> Result<Tx, StoreError> {
        self.pool()
            .begin_with(self.backend().begin_write())
            .await
            .map_err(|e| self.sql(e))
    }

    /// Insert a campaign and its runs idempotently: runs already present
    /// (same key) are left alone; a campaign that grew gets only its new
    /// runs; one whose submitted runs are no longer all in the file is
    /// refused ([`StoreError::ChangedSpec`]).
    pub async fn submit(
        &self,
        campaign: &Campaign,
        name: &str,
    ) -> Result<SubmitSummary, StoreError> {
        super::guard::check_name(name).map_err(StoreError::InvalidName)?;
        let mut tx = self.begin().await?;
        if let Some(lock) = self.backend().serialize_submissions() {
            sqlx::query(lock)
                .execute(&mut *tx)
                .await
                .map_err(|e| self.sql(e))?;
        }
        let now = now_ms();
        let existing: Option<i64> = sqlx::query_scalar("SELECT id FROM campaigns WHERE name = $1")
            .bind(name)
            .fetch_optional(&mut *tx)
            .await
            .map_err(|e| self.sql(e))?;
        let id = match existing {
            Some(id) => {
                let keys: Vec<String> =
                    sqlx::query_scalar("SELECT run_key FROM runs WHERE campaign_id = $1")
                        .bind(id)
                        .fetch_all(&mut *tx)
                        .await
                        .map_err(|e| self.sql(e))?;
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
                .map_err(|e| self.sql(e))?;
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
            .bind(env!("CARGO_PKG_VERSION"))
            .bind(campaign.threads_per_run as i64)
            .bind(now)
            .bind(now)
            .fetch_one(&mut *tx)
            .await
            .map_err(|e| self.sql(e))?,
        };
        let mut added = 0;
        for run in &campaign.runs {
            let spec = run.spec.resolved();
            let done = sqlx::query(
                "INSERT INTO runs (campaign_id, run_key, spec_json, domain, shape, psi, seed, max_attempts, updated_at, max_worker_deaths)
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10) ON CONFLICT (campaign_id, run_key) DO NOTHING",
            )
            .bind(id)
            .bind(&run.key)
            .bind(String::from_utf8_lossy(&spec.canonical_json()).to_string())
            .bind(spec.domain.name())
            .bind(spec.shape().name())
            .bind(spec.psi)
            .bind(spec.seed as i64)
            .bind(campaign.max_attempts as i64)
            .bind(now)
            .bind(campaign.max_worker_deaths as i64)
            .execute(&mut *tx)
            .await
            .map_err(|e| self.sql(e))?;
            added += done.rows_affected() as usize;
        }
        tx.commit().await.map_err(|e| self.sql(e))?;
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
                    phase = NULL, fraction = NULL, updated_at = $3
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
            .map_err(|e| self.sql(e))?;
        let mut claimed = Vec::with_capacity(rows.len());
        for row in rows {
            claimed.push(self.open_attempt(&mut tx, &row, worker, now).await?);
        }
        tx.commit().await.map_err(|e| self.sql(e))?;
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
        .map_err(|e| self.sql(e))?;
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
        .map_err(|e| self.sql(e))?;
        let (campaign, threads): (String, i64) =
            sqlx::query_as("SELECT name, threads_per_run FROM campaigns WHERE id = $1")
                .bind(campaign_id)
                .fetch_one(&mut **tx)
                .await
                .map_err(|e| self.sql(e))?;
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
        let done = sqlx::query(
            "UPDATE runs SET lease_expires_at = $1, phase = COALESCE($2, phase), fraction = COALESCE($3, fraction),
                    sim_time_s = COALESCE($4, sim_time_s), updated_at = $5
             WHERE id = $6 AND lease_token = $7 AND state = 'running'",
        )
        .bind(now + lease_ms)
        .bind(progress.map(|p| p.phase.name()))
        .bind(progress.map(|p| p.fraction))
        .bind(progress.map(|p| p.sim_time_s))
        .bind(now)
        .bind(run_id)
        .bind(token)
        .execute(&mut *tx)
        .await
        .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))?;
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
            .map_err(|e| self.sql(e))?;
        let Some(row) = row else {
            sqlx::query(
                "UPDATE attempts SET ended_at = $1, outcome = 'lease-lost' WHERE lease_token = $2 AND ended_at IS NULL",
            )
            .bind(now)
            .bind(token)
            .execute(&mut *tx)
            .await
            .map_err(|e| self.sql(e))?;
            tx.commit().await.map_err(|e| self.sql(e))?;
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
        .map_err(|e| self.sql(e))?;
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
        .map_err(|e| self.sql(e))?;
        if let Some(result) = result {
            insert_result(&mut tx, run_id, result, now)
                .await
                .map_err(|e| self.sql(e))?;
        }
        tx.commit().await.map_err(|e| self.sql(e))?;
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
        .map_err(|e| self.sql(e))?;
        sqlx::query(
            "UPDATE attempts SET ended_at = $1, outcome = 'failed', error = $2 WHERE lease_token = $3 AND ended_at IS NULL",
        )
        .bind(now)
        .bind(error)
        .bind(token)
        .execute(&mut *tx)
        .await
        .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))?;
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
            .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))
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
        .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))
    }

    /// Mark a worker stopped.
    pub async fn worker_stopped(&self, w: &WorkerIdentity) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        sqlx::query("UPDATE workers SET stopped_at = $1 WHERE id = $2")
            .bind(now_ms())
            .bind(&w.id)
            .execute(&mut *tx)
            .await
            .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))
    }

    /// Whether any run (of the campaign, if given) is queued or running.
    pub async fn has_pending(&self, campaign: Option<&str>) -> Result<bool, StoreError> {
        let n: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM runs r JOIN campaigns c ON c.id = r.campaign_id
             WHERE r.state IN ('queued', 'running') AND ($1 IS NULL OR c.name = $1)",
        )
        .bind(campaign)
        .fetch_one(&self.pool())
        .await
        .map_err(|e| self.sql(e))?;
        Ok(n > 0)
    }

    /// Median wall time [s] of the finished runs (of the campaign, if
    /// given), or `None` before the first one finishes: what a worker
    /// expects its next run to take.
    pub async fn expected_run_seconds(
        &self,
        campaign: Option<&str>,
    ) -> Result<Option<f64>, StoreError> {
        let mut times: Vec<f64> = sqlx::query_scalar(
            "SELECT s.wall_time_s FROM results s JOIN runs r ON r.id = s.run_id
             JOIN campaigns c ON c.id = r.campaign_id
             WHERE s.wall_time_s IS NOT NULL AND ($1 IS NULL OR c.name = $1)",
        )
        .bind(campaign)
        .fetch_all(&self.pool())
        .await
        .map_err(|e| self.sql(e))?;
        if times.is_empty() {
            return Ok(None);
        }
        times.sort_by(f64::total_cmp);
        let m = times.len() / 2;
        Ok(Some(if times.len() % 2 == 1 {
            times[m]
        } else {
            0.5 * (times[m - 1] + times[m])
        }))
    }

    /// Domain and wall time over all attempts [s] of each done run of a
    /// campaign.
    pub async fn finished_wall_times(&self, name: &str) -> Result<Vec<(String, f64)>, StoreError> {
        sqlx::query_as(
            "SELECT r.domain, s.wall_time_s FROM results s JOIN runs r ON r.id = s.run_id
             JOIN campaigns c ON c.id = r.campaign_id
             WHERE c.name = $1 AND r.state = 'done' AND s.wall_time_s IS NOT NULL ORDER BY r.id",
        )
        .bind(name)
        .fetch_all(&self.pool())
        .await
        .map_err(|e| self.sql(e))
    }

    /// Runs at once (`--jobs`) of the workers that have not stopped and
    /// were heard from in the last five minutes (at `now`, Unix ms).
    pub async fn live_worker_slots(&self, now: i64) -> Result<usize, StoreError> {
        let n: Option<i64> = sqlx::query_scalar(
            "SELECT CAST(SUM(jobs) AS BIGINT) FROM workers WHERE stopped_at IS NULL AND last_heartbeat > $1",
        )
        .bind(now - 300_000)
        .fetch_one(&self.pool())
        .await
        .map_err(|e| self.sql(e))?;
        Ok(n.unwrap_or(0).max(0) as usize)
    }

    /// Names of all campaigns.
    pub async fn campaign_names(&self) -> Result<Vec<String>, StoreError> {
        sqlx::query_scalar("SELECT name FROM campaigns ORDER BY id")
            .fetch_all(&self.pool())
            .await
            .map_err(|e| self.sql(e))
    }

    async fn campaign_id(&self, name: &str) -> Result<i64, StoreError> {
        let id: Option<i64> = sqlx::query_scalar("SELECT id FROM campaigns WHERE name = $1")
            .bind(name)
            .fetch_optional(&self.pool())
            .await
            .map_err(|e| self.sql(e))?;
        match id {
            Some(id) => Ok(id),
            None => Err(StoreError::UnknownCampaign {
                name: name.to_string(),
                db: self.db.clone(),
                known: self.campaign_names().await?,
            }),
        }
    }

    /// The campaign's threads per run.
    pub async fn threads_per_run(&self, name: &str) -> Result<usize, StoreError> {
        let id = self.campaign_id(name).await?;
        let t: i64 = sqlx::query_scalar("SELECT threads_per_run FROM campaigns WHERE id = $1")
            .bind(id)
            .fetch_one(&self.pool())
            .await
            .map_err(|e| self.sql(e))?;
        Ok(t.max(1) as usize)
    }

    /// Status of one campaign or of all.
    pub async fn status(&self, name: Option<&str>) -> Result<Vec<CampaignStatus>, StoreError> {
        let names = match name {
            Some(n) => {
                self.campaign_id(n).await?;
                vec![n.to_string()]
            }
            None => self.campaign_names().await?,
        };
        let now = now_ms();
        let mut out = Vec::new();
        for name in names {
            // Host and Slurm task come from the run's latest attempt.
            let rows = sqlx::query(
                "SELECT r.id, r.run_key, r.domain, r.shape, r.psi, r.seed, r.state, r.attempts, r.max_attempts,
                        r.phase, r.fraction, r.sim_time_s, r.started_at, r.lease_owner, r.last_error,
                        a.host, w.slurm_job
                 FROM runs r JOIN campaigns c ON c.id = r.campaign_id
                 LEFT JOIN attempts a ON a.id = (SELECT MAX(b.id) FROM attempts b WHERE b.run_id = r.id)
                 LEFT JOIN workers w ON w.id = a.worker_id
                 WHERE c.name = $1 ORDER BY r.id",
            )
            .bind(&name)
            .fetch_all(&self.pool())
            .await
            .map_err(|e| self.sql(e))?;
            let runs: Vec<RunStatus> = rows.iter().map(|r| run_status(r, now)).collect();
            let count = |s: RunState| runs.iter().filter(|r| r.state == s.name()).count();
            let slurm_jobs = self.slurm_jobs(&name).await?;
            let eta = if runs
                .iter()
                .any(|r| r.state == "queued" || r.state == "running")
            {
                let finished = self.finished_wall_times(&name).await?;
                let slots = self.live_worker_slots(now).await?;
                super::eta::estimate(&runs, &finished, slots)
            } else {
                super::eta::estimate(&runs, &[], 0)
            };
            out.push(CampaignStatus {
                eta_s: eta.eta_s,
                eta_basis: eta.basis,
                total: runs.len(),
                queued: count(RunState::Queued),
                running: count(RunState::Running),
                done: count(RunState::Done),
                failed: count(RunState::Failed),
                cancelled: count(RunState::Cancelled),
                name,
                runs,
                slurm_jobs,
            });
        }
        Ok(out)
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
        .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))
    }

    /// The Slurm job arrays submitted for a campaign, oldest first.
    pub async fn slurm_jobs(&self, campaign: &str) -> Result<Vec<SlurmJob>, StoreError> {
        let rows = sqlx::query(
            "SELECT j.job_id, j.workers, j.time_limit_s, j.partition, j.account, j.submitted_at
             FROM slurm_jobs j JOIN campaigns c ON c.id = j.campaign_id WHERE c.name = $1 ORDER BY j.id",
        )
        .bind(campaign)
        .fetch_all(&self.pool())
        .await
        .map_err(|e| self.sql(e))?;
        Ok(rows
            .iter()
            .map(|r| SlurmJob {
                job_id: r.get("job_id"),
                workers: r.get("workers"),
                time_limit_s: r.get("time_limit_s"),
                partition: r.get("partition"),
                account: r.get("account"),
                submitted_at: r.get("submitted_at"),
                tasks: None,
            })
            .collect())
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
        .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))?;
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
        .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))?;
        Ok(done.rows_affected())
    }

    /// The result of every done run of a campaign, in queue order. A
    /// stored result that does not read as a [`RunResult`] (written by
    /// another version, or edited) comes back with the reason instead.
    pub async fn results(&self, name: &str) -> Result<Vec<StoredResult>, StoreError> {
        let id = self.campaign_id(name).await?;
        let rows: Vec<(String, String)> = sqlx::query_as(
            "SELECT r.run_key, s.result_json FROM results s JOIN runs r ON r.id = s.run_id
             WHERE r.campaign_id = $1 ORDER BY r.id",
        )
        .bind(id)
        .fetch_all(&self.pool())
        .await
        .map_err(|e| self.sql(e))?;
        Ok(rows
            .into_iter()
            .map(|(run_key, json)| StoredResult {
                result: RunResult::from_json(&json)
                    .map_err(|e| format!("its stored result does not read ({e})")),
                run_key,
            })
            .collect())
    }

    /// Close the pool. On SQLite the WAL is checkpointed into the main
    /// file first, so the .db file alone is a complete copy of the queue
    /// once a command has ended (best effort: another process may hold a
    /// read lock, then its last connection checkpoints).
    pub async fn close(&self) {
        if self.backend() == Backend::Sqlite
            && let Ok(mut conn) = self.pool().acquire().await
        {
            // Waiting at most half a second for other processes' readers
            // and writers: a status next to busy workers must not hang.
            let _ = sqlx::query("PRAGMA busy_timeout = 500")
                .execute(&mut *conn)
                .await;
            let _ = sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
                .execute(&mut *conn)
                .await;
        }
        self.pool().close().await;
    }
}

/// Highest migration this build knows (the same for both engines).
pub fn known_schema_version() -> i64 {
    Backend::Sqlite
        .migrator()
        .iter()
        .map(|m| m.version)
        .max()
        .unwrap_or(0)
}

fn run_status(r: &AnyRow, now: i64) -> RunStatus {
    let fraction: Option<f64> = r.get("fraction");
    let started: Option<i64> = r.get("started_at");
    let state: String = r.get("state");
    let eta_s = match (state.as_str(), fraction, started) {
        ("running", Some(f), Some(t0)) if f > 0.01 => {
            Some((now - t0) as f64 / 1000.0 * (1.0 - f) / f)
        }
        _ => None,
    };
    RunStatus {
        id: r.get("id"),
        run_key: r.get("run_key"),
        domain: r.get("domain"),
        shape: r.get("shape"),
        psi: r.get("psi"),
        seed: r.get("seed"),
        state,
        attempts: r.get("attempts"),
        max_attempts: r.get("max_attempts"),
        phase: r.get("phase"),
        fraction,
        sim_time_s: r.get("sim_time_s"),
        eta_s,
        lease_owner: r.get("lease_owner"),
        host: r.get("host"),
        slurm_job: r.get("slurm_job"),
        last_error: r.get("last_error"),
    }
}

/// Store a run's result (replacing an earlier one of the same run).
async fn insert_result(
    tx: &mut Tx,
    run_id: i64,
    r: &RunResult,
    now: i64,
) -> Result<(), sqlx::Error> {
    let a = &r.analysis;
    sqlx::query("DELETE FROM results WHERE run_id = $1")
        .bind(run_id)
        .execute(&mut **tx)
        .await?;
    sqlx::query(
        "INSERT INTO results (run_id, n_particles, steps, packing_fraction, coordination_number, k, k_ci_low,
            k_ci_high, k_mle, shape_type, top_wall_force_n, bottom_wall_force_n, side_wall_force_n, height_over_width,
            max_overlap_over_d, final_state_hash, wall_time_s, sim_time_s, particle_steps_per_s, result_json, created_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18, $19, $20, $21)",
    )
    .bind(run_id)
    .bind(r.n_particles as i64)
    .bind(r.steps as i64)
    .bind(a.packing_fraction)
    .bind(a.coordination_number)
    .bind(a.k)
    .bind(a.k_ci95.map(|c| c[0]))
    .bind(a.k_ci95.map(|c| c[1]))
    .bind(a.k_mle)
    .bind(a.shape_type.map(|t| t.name()))
    .bind(r.top_wall_force_n)
    .bind(r.bottom_wall_force_n)
    .bind(r.side_wall_force_n)
    .bind(r.height_over_width)
    .bind(r.max_overlap_over_d)
    .bind(&r.final_state_hash)
    .bind(r.wall_time_s)
    .bind(r.sim_time_s)
    .bind(r.particle_steps_per_s)
    .bind(r.to_value().to_string())
    .bind(now)
    .execute(&mut **tx)
    .await?;
    Ok(())
}
