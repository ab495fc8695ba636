//! A whole campaign as rows, for `campaign export` and `campaign import`
//! ([`crate::archive`]): read from one consistent snapshot of the
//! database, and added to another database in one write transaction.
//!
//! The rows carry the queue's own values (times in Unix ms, states by
//! name); a result is `result.json` as stored, so a result written by
//! another build travels unchanged and is read only where it is imported.

use serde::{Deserialize, Serialize};
use sqlx::Row;
use sqlx::any::AnyRow;

use super::results::insert_result;
use super::*;

/// A campaign with every run, attempt and result the store holds of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignSnapshot {
    pub campaign: CampaignRow,
    /// In queue order.
    pub runs: Vec<RunRow>,
    /// `campaign refine` rounds, in order (absent from archives of
    /// campaigns without any, and from those of builds before them).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub refine_rounds: Vec<RefineRoundRow>,
}

/// A `refine_rounds` row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefineRoundRow {
    pub round: i64,
    pub domain: String,
    pub shape: String,
    pub target: String,
    /// The round's record (`RoundRecord` as JSON).
    pub record_json: String,
    /// [Unix ms].
    pub created_at: i64,
}

/// The `campaigns` row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignRow {
    pub name: String,
    pub description: Option<String>,
    /// The campaign file as submitted.
    pub spec_toml: String,
    /// SHA-256 of `spec_toml` (hex).
    pub spec_hash: String,
    /// Version of the build that submitted it.
    pub code_version: String,
    pub threads_per_run: i64,
    /// [Unix ms].
    pub created_at: i64,
    /// [Unix ms].
    pub updated_at: i64,
}

/// A `runs` row with its attempts and its result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// SHA-256 of the run's canonical spec (hex).
    pub run_key: String,
    /// The resolved run spec (canonical JSON).
    pub spec_json: String,
    pub domain: String,
    pub shape: String,
    /// Sphericity Ψ as submitted [-].
    pub psi: f64,
    pub seed: i64,
    pub state: RunState,
    /// Attempts that ended on their own (or the current one).
    pub attempts: i64,
    pub max_attempts: i64,
    /// Attempts ended by their worker's death.
    pub worker_deaths: i64,
    pub max_worker_deaths: i64,
    /// The next worker moves the checkpoint aside first.
    pub fresh_start: bool,
    pub lease_owner: Option<String>,
    pub lease_token: Option<String>,
    /// [Unix ms].
    pub lease_expires_at: Option<i64>,
    /// [Unix ms].
    pub next_attempt_at: i64,
    pub phase: Option<String>,
    /// Progress of the current attempt, 0 to 1 [-].
    pub fraction: Option<f64>,
    /// Simulated time of the current attempt [s].
    pub sim_time_s: Option<f64>,
    /// Start of the current (or last) attempt [Unix ms].
    pub started_at: Option<i64>,
    pub last_error: Option<String>,
    /// [Unix ms].
    pub updated_at: i64,
    /// The `campaign refine` round that added it (`None`: the campaign
    /// file's run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refine_round: Option<i64>,
    /// Its `attempts` rows, first first.
    pub attempt_rows: Vec<AttemptRow>,
    /// Its `results` row, once done.
    pub result: Option<ResultRow>,
}

/// An `attempts` row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttemptRow {
    /// 1, 2, … over all attempts, worker deaths included.
    pub number: i64,
    pub worker_id: String,
    pub host: String,
    pub pid: i64,
    /// Unique in a database (a UUID and the run's row id).
    pub lease_token: String,
    /// [Unix ms].
    pub started_at: i64,
    /// [Unix ms]; `None` while it runs.
    pub ended_at: Option<i64>,
    pub outcome: Option<String>,
    pub error: Option<String>,
}

/// A `results` row: `result.json` as stored (its other columns are
/// derived from it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultRow {
    pub result_json: String,
    /// [Unix ms].
    pub created_at: i64,
}

impl Store {
    /// Every row of campaign `name`, read in one snapshot (a run finishing
    /// meanwhile is seen either before or after, never half).
    pub async fn snapshot(&self, name: &str) -> Result<CampaignSnapshot, StoreError> {
        match self.snapshot_if_present(name).await? {
            Some(snapshot) => Ok(snapshot),
            None => Err(StoreError::UnknownCampaign {
                name: name.to_string(),
                db: self.db.clone(),
                known: self.campaign_names().await?,
            }),
        }
    }

    /// [`Store::snapshot`], or `None` when no campaign is named `name`.
    pub async fn snapshot_if_present(
        &self,
        name: &str,
    ) -> Result<Option<CampaignSnapshot>, StoreError> {
        let mut tx = self
            .pool()
            .begin_with(self.backend().begin_snapshot())
            .await
            .in_store(self)?;
        let row = sqlx::query(
            "SELECT id, name, description, spec_toml, spec_hash, code_version, threads_per_run, created_at, updated_at
             FROM campaigns WHERE name = $1",
        )
        .bind(name)
        .fetch_optional(&mut *tx)
        .await
        .in_store(self)?;
        let Some(row) = row else {
            return Ok(None);
        };
        let id: i64 = row.get("id");
        let campaign = CampaignRow {
            name: row.get("name"),
            description: row.get("description"),
            spec_toml: row.get("spec_toml"),
            spec_hash: row.get("spec_hash"),
            code_version: row.get("code_version"),
            threads_per_run: row.get("threads_per_run"),
            created_at: row.get("created_at"),
            updated_at: row.get("updated_at"),
        };
        let rows = sqlx::query(
            "SELECT id, run_key, spec_json, domain, shape, psi, seed, state, attempts, max_attempts,
                    worker_deaths, max_worker_deaths, fresh_start, lease_owner, lease_token,
                    lease_expires_at, next_attempt_at, phase, fraction, sim_time_s, started_at,
                    last_error, updated_at, refine_round
             FROM runs WHERE campaign_id = $1 ORDER BY id",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await
        .in_store(self)?;
        let mut runs = Vec::with_capacity(rows.len());
        let mut index = std::collections::HashMap::new();
        for r in &rows {
            index.insert(r.get::<i64, _>("id"), runs.len());
            runs.push(run_row(r).map_err(|why| self.refused(why))?);
        }
        let attempts = sqlx::query(
            "SELECT a.run_id, a.number, a.worker_id, a.host, a.pid, a.lease_token, a.started_at,
                    a.ended_at, a.outcome, a.error
             FROM attempts a JOIN runs r ON r.id = a.run_id WHERE r.campaign_id = $1 ORDER BY a.id",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await
        .in_store(self)?;
        for a in &attempts {
            let run = index[&a.get::<i64, _>("run_id")];
            runs[run].attempt_rows.push(AttemptRow {
                number: a.get("number"),
                worker_id: a.get("worker_id"),
                host: a.get("host"),
                pid: a.get("pid"),
                lease_token: a.get("lease_token"),
                started_at: a.get("started_at"),
                ended_at: a.get("ended_at"),
                outcome: a.get("outcome"),
                error: a.get("error"),
            });
        }
        let results = sqlx::query(
            "SELECT s.run_id, s.result_json, s.created_at
             FROM results s JOIN runs r ON r.id = s.run_id WHERE r.campaign_id = $1",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await
        .in_store(self)?;
        for s in &results {
            let run = index[&s.get::<i64, _>("run_id")];
            runs[run].result = Some(ResultRow {
                result_json: s.get("result_json"),
                created_at: s.get("created_at"),
            });
        }
        let refine_rounds = sqlx::query(
            "SELECT round, domain, shape, target, record_json, created_at FROM refine_rounds
             WHERE campaign_id = $1 ORDER BY round",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await
        .in_store(self)?
        .iter()
        .map(|r| RefineRoundRow {
            round: r.get("round"),
            domain: r.get("domain"),
            shape: r.get("shape"),
            target: r.get("target"),
            record_json: r.get("record_json"),
            created_at: r.get("created_at"),
        })
        .collect();
        tx.rollback().await.in_store(self)?;
        Ok(Some(CampaignSnapshot {
            campaign,
            runs,
            refine_rounds,
        }))
    }

    /// Add `runs` (with their attempts and results) to campaign
    /// `campaign.name`, inserting the campaign row first where there is
    /// none, in one write transaction. `before_commit` runs inside it, after
    /// the rows are written: its error rolls everything back and is
    /// returned as the inner error. A run already present (added by a
    /// concurrent submit or import since the caller looked) fails the
    /// transaction with the database's unique-key error.
    pub async fn add_runs<E>(
        &self,
        campaign: &CampaignRow,
        runs: &[RunRow],
        rounds: &[RefineRoundRow],
        before_commit: impl FnOnce() -> Result<(), E>,
    ) -> Result<Result<(), E>, StoreError> {
        crate::guard::check_name(&campaign.name).map_err(StoreError::InvalidName)?;
        let results: Vec<Option<RunResult>> = runs
            .iter()
            .map(|r| match &r.result {
                None => Ok(None),
                Some(s) => RunResult::from_json(&s.result_json).map(Some).map_err(|e| {
                    self.refused(format!(
                        "the result of run {} does not read with this build ({e})",
                        r.run_key
                    ))
                }),
            })
            .collect::<Result<_, _>>()?;
        let mut tx = self.begin().await?;
        if let Some(lock) = self.backend().serialize_submissions() {
            sqlx::query(lock).execute(&mut *tx).await.in_store(self)?;
        }
        let existing: Option<i64> = sqlx::query_scalar("SELECT id FROM campaigns WHERE name = $1")
            .bind(&campaign.name)
            .fetch_optional(&mut *tx)
            .await
            .in_store(self)?;
        let campaign_id = match existing {
            Some(id) => id,
            None => insert_campaign(&mut tx, campaign).await.in_store(self)?,
        };
        for (run, result) in runs.iter().zip(&results) {
            let run_id = insert_run(&mut tx, campaign_id, run).await.in_store(self)?;
            for a in &run.attempt_rows {
                insert_attempt(&mut tx, run_id, a).await.in_store(self)?;
            }
            if let (Some(result), Some(stored)) = (result, &run.result) {
                insert_result(self, &mut tx, run_id, result, stored.created_at).await?;
            }
        }
        for round in rounds {
            // Rounds already here (an earlier import) stay as they are.
            sqlx::query(
                "INSERT INTO refine_rounds (campaign_id, round, domain, shape, target, record_json, created_at)
                 VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT (campaign_id, round) DO NOTHING",
            )
            .bind(campaign_id)
            .bind(round.round)
            .bind(&round.domain)
            .bind(&round.shape)
            .bind(&round.target)
            .bind(&round.record_json)
            .bind(round.created_at)
            .execute(&mut *tx)
            .await
            .in_store(self)?;
        }
        if let Err(e) = before_commit() {
            tx.rollback().await.in_store(self)?;
            return Ok(Err(e));
        }
        tx.commit().await.in_store(self)?;
        Ok(Ok(()))
    }
}

/// A run's row, or why its state does not read.
fn run_row(r: &AnyRow) -> Result<RunRow, String> {
    let state: String = r.get("state");
    let run_key: String = r.get("run_key");
    Ok(RunRow {
        state: RunState::parse(&state)
            .ok_or_else(|| format!("run {run_key} has the unknown state '{state}'"))?,
        run_key,
        spec_json: r.get("spec_json"),
        domain: r.get("domain"),
        shape: r.get("shape"),
        psi: r.get("psi"),
        seed: r.get("seed"),
        attempts: r.get("attempts"),
        max_attempts: r.get("max_attempts"),
        worker_deaths: r.get("worker_deaths"),
        max_worker_deaths: r.get("max_worker_deaths"),
        fresh_start: r.get::<i64, _>("fresh_start") != 0,
        lease_owner: r.get("lease_owner"),
        lease_token: r.get("lease_token"),
        lease_expires_at: r.get("lease_expires_at"),
        next_attempt_at: r.get("next_attempt_at"),
        phase: r.get("phase"),
        fraction: r.get("fraction"),
        sim_time_s: r.get("sim_time_s"),
        started_at: r.get("started_at"),
        last_error: r.get("last_error"),
        updated_at: r.get("updated_at"),
        refine_round: r.get("refine_round"),
        attempt_rows: Vec::new(),
        result: None,
    })
}

async fn insert_campaign(tx: &mut Tx, c: &CampaignRow) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar(
        "INSERT INTO campaigns (name, description, spec_toml, spec_hash, code_version, threads_per_run, created_at, updated_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8) RETURNING id",
    )
    .bind(&c.name)
    .bind(&c.description)
    .bind(&c.spec_toml)
    .bind(&c.spec_hash)
    .bind(&c.code_version)
    .bind(c.threads_per_run)
    .bind(c.created_at)
    .bind(c.updated_at)
    .fetch_one(&mut **tx)
    .await
}

async fn insert_run(tx: &mut Tx, campaign_id: i64, r: &RunRow) -> Result<i64, sqlx::Error> {
    // Not cached: binds the optional floats fraction and sim_time_s (see
    // `nullable_floats`).
    sqlx::query_scalar(
        "INSERT INTO runs (campaign_id, run_key, spec_json, domain, shape, psi, seed, state, attempts,
            max_attempts, worker_deaths, max_worker_deaths, fresh_start, lease_owner, lease_token,
            lease_expires_at, next_attempt_at, phase, fraction, sim_time_s, started_at, last_error, updated_at,
            refine_round)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18, $19,
            $20, $21, $22, $23, $24) RETURNING id",
    )
    .persistent(false)
    .bind(campaign_id)
    .bind(&r.run_key)
    .bind(&r.spec_json)
    .bind(&r.domain)
    .bind(&r.shape)
    .bind(r.psi)
    .bind(r.seed)
    .bind(r.state.name())
    .bind(r.attempts)
    .bind(r.max_attempts)
    .bind(r.worker_deaths)
    .bind(r.max_worker_deaths)
    .bind(r.fresh_start as i64)
    .bind(&r.lease_owner)
    .bind(&r.lease_token)
    .bind(r.lease_expires_at)
    .bind(r.next_attempt_at)
    .bind(&r.phase)
    .bind(r.fraction)
    .bind(r.sim_time_s)
    .bind(r.started_at)
    .bind(&r.last_error)
    .bind(r.updated_at)
    .bind(r.refine_round)
    .fetch_one(&mut **tx)
    .await
}

async fn insert_attempt(tx: &mut Tx, run_id: i64, a: &AttemptRow) -> Result<(), sqlx::Error> {
    sqlx::query(
        "INSERT INTO attempts (run_id, number, worker_id, host, pid, lease_token, started_at, ended_at, outcome, error)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)",
    )
    .bind(run_id)
    .bind(a.number)
    .bind(&a.worker_id)
    .bind(&a.host)
    .bind(a.pid)
    .bind(&a.lease_token)
    .bind(a.started_at)
    .bind(a.ended_at)
    .bind(&a.outcome)
    .bind(&a.error)
    .execute(&mut **tx)
    .await?;
    Ok(())
}
