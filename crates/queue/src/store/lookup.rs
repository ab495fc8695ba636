//! One run of the store, looked up for `campaign show` and `campaign logs`:
//! by (a prefix of) its run key, or by campaign, domain, seed (and Ψ,
//! matched by the caller), with its attempts and its stored result.

use serde::Serialize;
use sqlx::Row;
use sqlx::any::AnyRow;

use super::{InStore, Store, StoreError};

/// A run with everything the store knows of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRecord {
    pub id: i64,
    pub campaign: String,
    /// SHA-256 of the run's canonical spec (hex, 64 characters).
    pub run_key: String,
    pub domain: String,
    pub shape: String,
    /// Sphericity Ψ as submitted [-].
    pub psi: f64,
    pub seed: i64,
    pub state: String,
    /// Attempts that ended on their own (or the current one).
    pub attempts: i64,
    pub max_attempts: i64,
    /// Attempts ended by their worker's death.
    pub worker_deaths: i64,
    pub phase: Option<String>,
    /// Progress of the current attempt, 0 to 1 [-].
    pub fraction: Option<f64>,
    /// Simulated time of the current attempt [s].
    pub sim_time_s: Option<f64>,
    /// Start of the current (or last) attempt [Unix ms].
    pub started_at: Option<i64>,
    /// Last change of the run's row [Unix ms].
    pub updated_at: i64,
    pub last_error: Option<String>,
    /// The resolved run spec (canonical JSON).
    pub spec_json: String,
    /// `result.json` of a done run.
    pub result_json: Option<String>,
}

/// One attempt at a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttemptRecord {
    /// 1, 2, … over all attempts, worker deaths included.
    pub number: i64,
    pub worker_id: String,
    pub host: String,
    pub pid: i64,
    /// [Unix ms].
    pub started_at: i64,
    /// [Unix ms]; `None` while it runs.
    pub ended_at: Option<i64>,
    /// done, failed, interrupted, lease-lost or lease-expired; `None` while
    /// it runs.
    pub outcome: Option<String>,
    pub error: Option<String>,
}

const RUN_COLUMNS: &str =
    "r.id, c.name AS campaign, r.run_key, r.domain, r.shape, r.psi, r.seed, r.state,
    r.attempts, r.max_attempts, r.worker_deaths, r.phase, r.fraction, r.sim_time_s, r.started_at,
    r.updated_at, r.last_error, r.spec_json, s.result_json
    FROM runs r JOIN campaigns c ON c.id = r.campaign_id LEFT JOIN results s ON s.run_id = r.id";

fn record(r: &AnyRow) -> RunRecord {
    RunRecord {
        id: r.get("id"),
        campaign: r.get("campaign"),
        run_key: r.get("run_key"),
        domain: r.get("domain"),
        shape: r.get("shape"),
        psi: r.get("psi"),
        seed: r.get("seed"),
        state: r.get("state"),
        attempts: r.get("attempts"),
        max_attempts: r.get("max_attempts"),
        worker_deaths: r.get("worker_deaths"),
        phase: r.get("phase"),
        fraction: r.get("fraction"),
        sim_time_s: r.get("sim_time_s"),
        started_at: r.get("started_at"),
        updated_at: r.get("updated_at"),
        last_error: r.get("last_error"),
        spec_json: r.get("spec_json"),
        result_json: r.get("result_json"),
    }
}

impl Store {
    /// The runs (of every campaign) whose key starts with `prefix`
    /// (lower-case hex; the caller checks it), oldest first, at most
    /// `limit`.
    pub async fn runs_with_key_prefix(
        &self,
        prefix: &str,
        limit: usize,
    ) -> Result<Vec<RunRecord>, StoreError> {
        let rows = sqlx::query(&format!(
            "SELECT {RUN_COLUMNS} WHERE r.run_key LIKE $1 ORDER BY r.id LIMIT $2"
        ))
        .bind(format!("{prefix}%"))
        .bind(limit as i64)
        .fetch_all(&self.pool())
        .await
        .in_store(self)?;
        Ok(rows.iter().map(record).collect())
    }

    /// The runs of a campaign with this domain and seed, every Ψ, oldest
    /// first. An unknown campaign is [`StoreError::UnknownCampaign`].
    pub async fn runs_at(
        &self,
        campaign: &str,
        domain: &str,
        seed: i64,
    ) -> Result<Vec<RunRecord>, StoreError> {
        let id = self.campaign_id(campaign).await?;
        let rows = sqlx::query(&format!(
            "SELECT {RUN_COLUMNS} WHERE r.campaign_id = $1 AND r.domain = $2 AND r.seed = $3 ORDER BY r.id"
        ))
        .bind(id)
        .bind(domain)
        .bind(seed)
        .fetch_all(&self.pool())
        .await
        .in_store(self)?;
        Ok(rows.iter().map(record).collect())
    }

    /// One run by its row id (`None` once it is gone).
    pub async fn run_record(&self, id: i64) -> Result<Option<RunRecord>, StoreError> {
        let row = sqlx::query(&format!("SELECT {RUN_COLUMNS} WHERE r.id = $1"))
            .bind(id)
            .fetch_optional(&self.pool())
            .await
            .in_store(self)?;
        Ok(row.as_ref().map(record))
    }

    /// The attempts at a run, first first.
    pub async fn attempts(&self, run_id: i64) -> Result<Vec<AttemptRecord>, StoreError> {
        let rows = sqlx::query(
            "SELECT number, worker_id, host, pid, started_at, ended_at, outcome, error
             FROM attempts WHERE run_id = $1 ORDER BY id",
        )
        .bind(run_id)
        .fetch_all(&self.pool())
        .await
        .in_store(self)?;
        Ok(rows
            .iter()
            .map(|r| AttemptRecord {
                number: r.get("number"),
                worker_id: r.get("worker_id"),
                host: r.get("host"),
                pid: r.get("pid"),
                started_at: r.get("started_at"),
                ended_at: r.get("ended_at"),
                outcome: r.get("outcome"),
                error: r.get("error"),
            })
            .collect())
    }
}
