//! The campaign database (SQLite through sqlx). Every SQL statement of the
//! project lives here; the decisions come from [`super::queue`].
//!
//! Practice: WAL journal, `synchronous = NORMAL`, `busy_timeout` 30 s and
//! foreign keys, all set through the connect options so every pooled
//! connection has them; every write transaction starts `BEGIN IMMEDIATE`;
//! the claim is one `UPDATE … RETURNING` statement; heartbeats and
//! completions filter on the lease token. Migrations run only in
//! [`Store::open_for_writing`] (submit, cancel, retry), never in workers.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Serialize;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};
use sqlx::{Row, Sqlite, Transaction};

use super::queue::{Outcome, RunState, RunTicket, after_attempt};
use super::spec::Campaign;
use crate::run::spec::RunSpec;

/// The embedded migrations.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("migrations/sqlite");

/// Why a store operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error(
        "no campaign database at {0}: submit a campaign first (campaign submit FILE) or pass --db PATH"
    )]
    Missing(PathBuf),
    #[error(
        "the database {path} has schema version {found}, newer than this build's {known}: use a newer campaign binary"
    )]
    NewerSchema {
        path: PathBuf,
        found: i64,
        known: i64,
    },
    #[error(
        "the database {path} has schema version {found}, older than this build's {known}: run any writing command (campaign submit, cancel or retry) to upgrade it"
    )]
    OlderSchema {
        path: PathBuf,
        found: i64,
        known: i64,
    },
    #[error("no campaign named '{name}' in {path}{}", known_names(.known))]
    UnknownCampaign {
        name: String,
        path: PathBuf,
        known: Vec<String>,
    },
    #[error(
        "campaign '{name}' already exists with a different specification (runs that were submitted are missing from the new file): submit it with --new-name NAME, or restore the original file"
    )]
    ChangedSpec { name: String },
    #[error("cannot use the database {path}: {source}")]
    Sql { path: PathBuf, source: sqlx::Error },
    #[error("cannot migrate the database {path}: {source}")]
    Migrate {
        path: PathBuf,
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
    /// Attempt number, from 1.
    pub attempt: u32,
    pub max_attempts: u32,
    pub threads_per_run: usize,
}

/// What a worker reports with a heartbeat.
#[derive(Debug, Clone, Default)]
pub struct RunProgress {
    pub phase: Option<String>,
    pub fraction: Option<f64>,
    pub sim_time_s: Option<f64>,
}

/// Who a worker is.
#[derive(Debug, Clone)]
pub struct WorkerIdentity {
    pub id: String,
    pub host: String,
    pub pid: u32,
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
    pub last_error: Option<String>,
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
}

/// The campaign database.
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
    path: PathBuf,
}

impl Store {
    fn options(path: &Path, create: bool) -> SqliteConnectOptions {
        SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(create)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(Duration::from_secs(30))
            .foreign_keys(true)
    }

    async fn connect(path: &Path, create: bool) -> Result<Self, StoreError> {
        let pool = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(Self::options(path, create))
            .await
            .map_err(|source| StoreError::Sql {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Store {
            pool,
            path: path.to_path_buf(),
        })
    }

    /// Open (creating if needed) and bring the schema up to date. For the
    /// commands that write: submit, cancel, retry.
    pub async fn open_for_writing(path: &Path) -> Result<Self, StoreError> {
        let store = Self::connect(path, true).await?;
        store.refuse_newer_schema().await?;
        MIGRATOR
            .run(&store.pool)
            .await
            .map_err(|source| StoreError::Migrate {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(store)
    }

    /// Open an existing database whose schema is current (workers, status).
    pub async fn open_existing(path: &Path) -> Result<Self, StoreError> {
        if !path.exists() {
            return Err(StoreError::Missing(path.to_path_buf()));
        }
        let store = Self::connect(path, false).await?;
        let found = store.schema_version().await?;
        let known = known_schema_version();
        if found > known {
            return Err(StoreError::NewerSchema {
                path: path.to_path_buf(),
                found,
                known,
            });
        }
        if found < known {
            return Err(StoreError::OlderSchema {
                path: path.to_path_buf(),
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
                path: self.path.clone(),
                found,
                known,
            });
        }
        Ok(())
    }

    /// Highest applied migration (0 for a new file).
    async fn schema_version(&self) -> Result<i64, StoreError> {
        let exists: Option<String> = sqlx::query_scalar(
            "SELECT name FROM sqlite_master WHERE type = 'table' AND name = '_sqlx_migrations'",
        )
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| self.sql(e))?;
        if exists.is_none() {
            return Ok(0);
        }
        let v: Option<i64> =
            sqlx::query_scalar("SELECT MAX(version) FROM _sqlx_migrations WHERE success = 1")
                .fetch_one(&self.pool)
                .await
                .map_err(|e| self.sql(e))?;
        Ok(v.unwrap_or(0))
    }

    fn sql(&self, source: sqlx::Error) -> StoreError {
        StoreError::Sql {
            path: self.path.clone(),
            source,
        }
    }

    /// Path of the database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    async fn begin(&self) -> Result<Transaction<'static, Sqlite>, StoreError> {
        self.pool
            .begin_with("BEGIN IMMEDIATE")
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
        let mut tx = self.begin().await?;
        let now = now_ms();
        let existing: Option<i64> = sqlx::query_scalar("SELECT id FROM campaigns WHERE name = ?")
            .bind(name)
            .fetch_optional(&mut *tx)
            .await
            .map_err(|e| self.sql(e))?;
        let id = match existing {
            Some(id) => {
                let keys: Vec<String> = sqlx::query_scalar("SELECT run_key FROM runs WHERE campaign_id = ?")
                    .bind(id)
                    .fetch_all(&mut *tx)
                    .await
                    .map_err(|e| self.sql(e))?;
                let planned: std::collections::HashSet<&str> = campaign.runs.iter().map(|r| r.key.as_str()).collect();
                if keys.iter().any(|k| !planned.contains(k.as_str())) {
                    return Err(StoreError::ChangedSpec { name: name.to_string() });
                }
                sqlx::query("UPDATE campaigns SET spec_toml = ?, spec_hash = ?, updated_at = ? WHERE id = ?")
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
                 VALUES (?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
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
                "INSERT INTO runs (campaign_id, run_key, spec_json, domain, shape, psi, seed, max_attempts, updated_at)
                 VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT (campaign_id, run_key) DO NOTHING",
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
        let rows = sqlx::query(
            "UPDATE runs SET state = 'running', attempts = attempts + 1, lease_owner = ?1,
                    lease_token = ?2 || '-' || id, lease_expires_at = ?3 + ?4, started_at = ?3,
                    phase = NULL, fraction = NULL, updated_at = ?3
             WHERE id IN (
                SELECT r.id FROM runs r JOIN campaigns c ON c.id = r.campaign_id
                WHERE ((r.state = 'queued' AND r.next_attempt_at <= ?3)
                    OR (r.state = 'running' AND r.lease_expires_at < ?3))
                  AND (?5 IS NULL OR c.name = ?5)
                ORDER BY r.id LIMIT ?6)
             RETURNING id, campaign_id, run_key, spec_json, lease_token, attempts, max_attempts",
        )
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
            let id: i64 = row.get("id");
            let campaign_id: i64 = row.get("campaign_id");
            let lease_token: String = row.get("lease_token");
            // An attempt whose worker vanished ends here.
            sqlx::query(
                "UPDATE attempts SET ended_at = ?, outcome = 'lease-expired', error = 'the worker stopped renewing its lease'
                 WHERE run_id = ? AND ended_at IS NULL",
            )
            .bind(now)
            .bind(id)
            .execute(&mut *tx)
            .await
            .map_err(|e| self.sql(e))?;
            let attempt: i64 = row.get("attempts");
            sqlx::query(
                "INSERT INTO attempts (run_id, number, worker_id, host, pid, lease_token, started_at) VALUES (?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(id)
            .bind(attempt)
            .bind(&worker.id)
            .bind(&worker.host)
            .bind(worker.pid as i64)
            .bind(&lease_token)
            .bind(now)
            .execute(&mut *tx)
            .await
            .map_err(|e| self.sql(e))?;
            let (campaign, threads): (String, i64) =
                sqlx::query_as("SELECT name, threads_per_run FROM campaigns WHERE id = ?")
                    .bind(campaign_id)
                    .fetch_one(&mut *tx)
                    .await
                    .map_err(|e| self.sql(e))?;
            let spec_json: String = row.get("spec_json");
            let spec: RunSpec = serde_json::from_str(&spec_json)
                .map_err(|e| self.sql(sqlx::Error::Decode(Box::new(e))))?;
            claimed.push(ClaimedRun {
                id,
                campaign,
                run_key: row.get("run_key"),
                spec,
                lease_token,
                attempt: attempt as u32,
                max_attempts: row.get::<i64, _>("max_attempts") as u32,
                threads_per_run: threads.max(1) as usize,
            });
        }
        tx.commit().await.map_err(|e| self.sql(e))?;
        Ok(claimed)
    }

    /// Extend a lease and record progress. `false`: the lease is lost
    /// (expired and reclaimed, or the run was cancelled) — stop the run.
    pub async fn heartbeat(
        &self,
        run_id: i64,
        token: &str,
        lease_ms: i64,
        progress: &RunProgress,
    ) -> Result<bool, StoreError> {
        let now = now_ms();
        let mut tx = self.begin().await?;
        let done = sqlx::query(
            "UPDATE runs SET lease_expires_at = ?, phase = COALESCE(?, phase), fraction = COALESCE(?, fraction),
                    sim_time_s = COALESCE(?, sim_time_s), updated_at = ?
             WHERE id = ? AND lease_token = ? AND state = 'running'",
        )
        .bind(now + lease_ms)
        .bind(&progress.phase)
        .bind(progress.fraction)
        .bind(progress.sim_time_s)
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
        result: Option<&serde_json::Value>,
        backoff_base_ms: i64,
    ) -> Result<bool, StoreError> {
        let now = now_ms();
        let mut tx = self.begin().await?;
        let row = sqlx::query(
            "SELECT attempts, max_attempts, lease_expires_at, next_attempt_at FROM runs
             WHERE id = ? AND lease_token = ? AND state = 'running'",
        )
        .bind(run_id)
        .bind(token)
        .fetch_optional(&mut *tx)
        .await
        .map_err(|e| self.sql(e))?;
        let Some(row) = row else {
            sqlx::query("UPDATE attempts SET ended_at = ?, outcome = 'lease-lost' WHERE lease_token = ? AND ended_at IS NULL")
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
            "UPDATE attempts SET ended_at = ?, outcome = ?, error = ? WHERE lease_token = ?",
        )
        .bind(now)
        .bind(outcome.name())
        .bind(error)
        .bind(token)
        .execute(&mut *tx)
        .await
        .map_err(|e| self.sql(e))?;
        sqlx::query(
            "UPDATE runs SET state = ?, attempts = ?, next_attempt_at = ?, last_error = COALESCE(?, last_error),
                    lease_owner = NULL, lease_token = NULL, lease_expires_at = NULL,
                    phase = CASE WHEN ? = 'done' THEN 'done' ELSE phase END, updated_at = ?
             WHERE id = ?",
        )
        .bind(t.state.name())
        .bind(t.attempts as i64)
        .bind(t.next_attempt_at)
        .bind(&t.last_error)
        .bind(t.state.name())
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

    /// Register a worker (or refresh its heartbeat).
    pub async fn worker_heartbeat(
        &self,
        w: &WorkerIdentity,
        jobs: usize,
    ) -> Result<(), StoreError> {
        let now = now_ms();
        let mut tx = self.begin().await?;
        sqlx::query(
            "INSERT INTO workers (id, host, pid, jobs, started_at, last_heartbeat) VALUES (?, ?, ?, ?, ?, ?)
             ON CONFLICT (id) DO UPDATE SET last_heartbeat = excluded.last_heartbeat",
        )
        .bind(&w.id)
        .bind(&w.host)
        .bind(w.pid as i64)
        .bind(jobs as i64)
        .bind(now)
        .bind(now)
        .execute(&mut *tx)
        .await
        .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))
    }

    /// Mark a worker stopped.
    pub async fn worker_stopped(&self, w: &WorkerIdentity) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        sqlx::query("UPDATE workers SET stopped_at = ? WHERE id = ?")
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
             WHERE r.state IN ('queued', 'running') AND (?1 IS NULL OR c.name = ?1)",
        )
        .bind(campaign)
        .fetch_one(&self.pool)
        .await
        .map_err(|e| self.sql(e))?;
        Ok(n > 0)
    }

    /// Names of all campaigns.
    pub async fn campaign_names(&self) -> Result<Vec<String>, StoreError> {
        sqlx::query_scalar("SELECT name FROM campaigns ORDER BY id")
            .fetch_all(&self.pool)
            .await
            .map_err(|e| self.sql(e))
    }

    async fn campaign_id(&self, name: &str) -> Result<i64, StoreError> {
        let id: Option<i64> = sqlx::query_scalar("SELECT id FROM campaigns WHERE name = ?")
            .bind(name)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| self.sql(e))?;
        match id {
            Some(id) => Ok(id),
            None => Err(StoreError::UnknownCampaign {
                name: name.to_string(),
                path: self.path.clone(),
                known: self.campaign_names().await?,
            }),
        }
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
            let rows = sqlx::query(
                "SELECT r.id, r.run_key, r.domain, r.shape, r.psi, r.seed, r.state, r.attempts, r.max_attempts,
                        r.phase, r.fraction, r.sim_time_s, r.started_at, r.lease_owner, r.last_error
                 FROM runs r JOIN campaigns c ON c.id = r.campaign_id WHERE c.name = ? ORDER BY r.id",
            )
            .bind(&name)
            .fetch_all(&self.pool)
            .await
            .map_err(|e| self.sql(e))?;
            let runs: Vec<RunStatus> = rows.iter().map(|r| run_status(r, now)).collect();
            let count = |s: RunState| runs.iter().filter(|r| r.state == s.name()).count();
            out.push(CampaignStatus {
                total: runs.len(),
                queued: count(RunState::Queued),
                running: count(RunState::Running),
                done: count(RunState::Done),
                failed: count(RunState::Failed),
                cancelled: count(RunState::Cancelled),
                name,
                runs,
            });
        }
        Ok(out)
    }

    /// Cancel the campaign's queued and running runs (workers notice at
    /// their next heartbeat). Returns how many were cancelled.
    pub async fn cancel(&self, name: &str) -> Result<u64, StoreError> {
        let id = self.campaign_id(name).await?;
        let mut tx = self.begin().await?;
        let done = sqlx::query(
            "UPDATE runs SET state = 'cancelled', lease_token = NULL, lease_owner = NULL, lease_expires_at = NULL, updated_at = ?
             WHERE campaign_id = ? AND state IN ('queued', 'running')",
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
    pub async fn retry(&self, name: &str, failed_only: bool) -> Result<u64, StoreError> {
        let id = self.campaign_id(name).await?;
        let mut tx = self.begin().await?;
        let done = sqlx::query(
            "UPDATE runs SET state = 'queued', attempts = 0, next_attempt_at = 0, updated_at = ?
             WHERE campaign_id = ? AND (state = 'failed' OR (? = 0 AND state = 'cancelled'))",
        )
        .bind(now_ms())
        .bind(id)
        .bind(failed_only as i64)
        .execute(&mut *tx)
        .await
        .map_err(|e| self.sql(e))?;
        tx.commit().await.map_err(|e| self.sql(e))?;
        Ok(done.rows_affected())
    }

    /// `result.json` of every done run of a campaign, with its run key.
    pub async fn results(
        &self,
        name: &str,
    ) -> Result<Vec<(String, serde_json::Value)>, StoreError> {
        let id = self.campaign_id(name).await?;
        let rows: Vec<(String, String)> = sqlx::query_as(
            "SELECT r.run_key, s.result_json FROM results s JOIN runs r ON r.id = s.run_id WHERE r.campaign_id = ? ORDER BY r.id",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await
        .map_err(|e| self.sql(e))?;
        Ok(rows
            .into_iter()
            .filter_map(|(k, j)| serde_json::from_str(&j).ok().map(|v| (k, v)))
            .collect())
    }

    /// Close the pool (flushes the WAL on the last connection).
    pub async fn close(&self) {
        self.pool.close().await;
    }
}

/// Highest migration this build knows.
pub fn known_schema_version() -> i64 {
    MIGRATOR.iter().map(|m| m.version).max().unwrap_or(0)
}

fn run_status(r: &sqlx::sqlite::SqliteRow, now: i64) -> RunStatus {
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
        last_error: r.get("last_error"),
    }
}

async fn insert_result(
    tx: &mut Transaction<'static, Sqlite>,
    run_id: i64,
    r: &serde_json::Value,
    now: i64,
) -> Result<(), sqlx::Error> {
    let f = |k: &str| r.get(k).and_then(|v| v.as_f64());
    let ci = |i: usize| {
        r.get("k_ci95")
            .and_then(|v| v.get(i))
            .and_then(|v| v.as_f64())
    };
    sqlx::query(
        "INSERT OR REPLACE INTO results (run_id, n_particles, steps, packing_fraction, coordination_number, k, k_ci_low,
            k_ci_high, k_mle, shape_type, top_wall_force_n, bottom_wall_force_n, side_wall_force_n, height_over_width,
            max_overlap_over_d, final_state_hash, wall_time_s, sim_time_s, particle_steps_per_s, result_json, created_at)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(run_id)
    .bind(r.get("n_particles").and_then(|v| v.as_i64()).unwrap_or(0))
    .bind(r.get("steps").and_then(|v| v.as_i64()).unwrap_or(0))
    .bind(f("packing_fraction"))
    .bind(f("coordination_number"))
    .bind(f("k"))
    .bind(ci(0))
    .bind(ci(1))
    .bind(f("k_mle"))
    .bind(r.get("shape_type").and_then(|v| v.as_str()))
    .bind(f("top_wall_force_n"))
    .bind(f("bottom_wall_force_n"))
    .bind(f("side_wall_force_n"))
    .bind(f("height_over_width"))
    .bind(f("max_overlap_over_d"))
    .bind(r.get("final_state_hash").and_then(|v| v.as_str()).unwrap_or(""))
    .bind(f("wall_time_s"))
    .bind(f("sim_time_s"))
    .bind(f("particle_steps_per_s"))
    .bind(r.to_string())
    .bind(now)
    .execute(&mut **tx)
    .await?;
    Ok(())
}
