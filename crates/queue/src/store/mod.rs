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
//!
//! - this file: errors, the types of the store's answers, connecting,
//!   migrations and the schema version;
//! - [`writes`]: submit, claim, heartbeats, finish, cancel, retry, Slurm;
//! - [`views`]: campaign and run status, pending work, run times;
//! - [`results`]: the typed results of done runs;
//! - [`lookup`]: one run by key, prefix or `CAMPAIGN:domain:psi:seed`;
//! - [`refine`]: `campaign refine`'s rounds and the runs they add;
//! - [`snapshot`]: a whole campaign as rows, read for `campaign export`
//!   and added by `campaign import`.

pub mod backend;
#[cfg(test)]
mod claim_tests;
mod lookup;
mod refine;
#[cfg(test)]
mod result_tests;
mod results;
#[cfg(any(test, feature = "test-support"))]
pub mod scratch_db;
mod snapshot;
#[cfg(test)]
mod status_tests;
mod views;
mod writes;

use granular_physics::run::progress::RunProgress;
use granular_physics::run::result::RunResult;
use serde::Serialize;
use sqlx::{Any, AnyPool, Transaction};

pub use backend::{Backend, DbLocation};
pub use lookup::{AttemptRecord, RunRecord};
pub use refine::{RecordedPick, RefineRound, RoundRecord};
pub use snapshot::{AttemptRow, CampaignRow, CampaignSnapshot, ResultRow, RunRow};

use super::queue::{Outcome, RunState, RunTicket, after_attempt};
use super::spec::Campaign;
use granular_physics::geometry::{Domain, ShapeKind};
use granular_physics::run::spec::RunSpec;

/// Attaches the database to an sqlx error: `query(...).await.in_store(self)?`
/// is the one way SQL errors become [`StoreError::Sql`].
trait InStore<T> {
    fn in_store(self, store: &Store) -> Result<T, StoreError>;
}

impl<T> InStore<T> for Result<T, sqlx::Error> {
    fn in_store(self, store: &Store) -> Result<T, StoreError> {
        self.map_err(|e| store.sql(e))
    }
}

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
        "giving up: the database {db} failed for {seconds:.0} s (--db-outage-seconds), last error: {last}; {running} runs were still going: they checkpoint and stop, and other workers resume them once their leases expire{resume}"
    )]
    Outage {
        db: DbLocation,
        seconds: f64,
        running: usize,
        last: String,
        /// How to resume, where the cause is known (a full disk).
        resume: String,
    },
    #[error("cannot use the database {db}: {source}")]
    Sql { db: DbLocation, source: sqlx::Error },
    /// A result the database would not store, with the field it named.
    #[error("the database {db} refused the result's {field}: {source}")]
    ResultRefused {
        db: DbLocation,
        field: String,
        source: sqlx::Error,
    },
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

/// A statement that binds an optional float (`Option<f64>`), prepared
/// anew at each execution instead of cached on its connection. sqlx 0.8.6's
/// `Any` driver sends a NULL `f64` to PostgreSQL as a `real` (4-byte)
/// parameter: its `AnyArguments::convert_into` swaps the two float kinds
/// of a NULL (sqlx issue 4284). PostgreSQL fixes a prepared statement's
/// parameter types at its first execution, and sqlx caches the statement
/// per connection by its text, so once a statement had run with a NULL
/// there, the next run on that connection binding a present float sent 8
/// bytes for a 4-byte parameter and was refused: "incorrect binary data
/// format in bind parameter 6" (a result whose k is defined, after one
/// whose k was not). An uncached statement takes the types of each
/// execution's own values; a NULL `real` is cast to the column's type.
fn nullable_floats(sql: &str) -> sqlx::query::Query<'_, Any, sqlx::any::AnyArguments<'_>> {
    sqlx::query(sql).persistent(false)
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
    pub domain: Domain,
    pub shape: ShapeKind,
    pub psi: f64,
    pub seed: i64,
    pub state: RunState,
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
        let fresh = self.db.connect(false).await.in_store(self)?;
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
                .in_store(&store)?;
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
                    .in_store(self)?;
                migrator.run(&mut *tx).await.map_err(failed)?;
                tx.commit().await.in_store(self)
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
            .in_store(self)?;
        if exists.is_none() {
            return Ok(0);
        }
        let v: Option<i64> =
            sqlx::query_scalar("SELECT MAX(version) FROM _sqlx_migrations WHERE success")
                .fetch_one(&self.pool())
                .await
                .in_store(self)?;
        Ok(v.unwrap_or(0))
    }

    fn sql(&self, source: sqlx::Error) -> StoreError {
        StoreError::Sql {
            db: self.db.clone(),
            source,
        }
    }

    /// A row this build cannot read.
    fn refused(&self, why: String) -> StoreError {
        StoreError::Refused {
            db: self.db.clone(),
            why,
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
            .in_store(self)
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
