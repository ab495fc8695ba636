//! `campaign refine`'s rounds: their record, and the runs they add to a
//! campaign (each carrying its round's number, so that the campaign file,
//! which does not list them, can still be submitted again).

use serde::{Deserialize, Serialize};
use sqlx::Row;

use super::*;
use crate::spec::PlannedRun;

/// One pick of a round, as recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedPick {
    pub run_key: String,
    /// Sphericity [-] and seed of the new run.
    pub psi: f64,
    pub seed: u64,
    /// Planned wall time of the run on the round's threads per run [h].
    pub planned_hours: f64,
    /// Why this run, in words.
    pub reason: String,
}

/// What a round saw and chose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundRecord {
    /// The state of the domain before the round, in words (Ψ_crit and its
    /// interval, or why it is not fitted).
    pub before: String,
    /// Ψ_crit and its 95 % profile interval before the round, where fitted.
    pub psi_crit_before: Option<f64>,
    pub ci95_before: Option<[f64; 2]>,
    pub picks: Vec<RecordedPick>,
}

/// A recorded refinement round.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RefineRound {
    /// 1, 2, … within the campaign.
    pub round: i64,
    pub domain: Domain,
    pub shape: ShapeKind,
    /// "psi-crit" or "k".
    pub target: String,
    pub record: RoundRecord,
    /// Unix time [ms].
    pub created_at: i64,
}

impl Store {
    /// The campaign's file as last submitted.
    pub async fn campaign_source(&self, name: &str) -> Result<String, StoreError> {
        let id = self.campaign_id(name).await?;
        sqlx::query_scalar("SELECT spec_toml FROM campaigns WHERE id = $1")
            .bind(id)
            .fetch_one(&self.pool())
            .await
            .in_store(self)
    }

    /// The refinement rounds of campaign `name`, in order.
    pub async fn refine_rounds(&self, name: &str) -> Result<Vec<RefineRound>, StoreError> {
        let id = self.campaign_id(name).await?;
        let rows = sqlx::query(
            "SELECT round, domain, shape, target, record_json, created_at FROM refine_rounds
             WHERE campaign_id = $1 ORDER BY round",
        )
        .bind(id)
        .fetch_all(&self.pool())
        .await
        .in_store(self)?;
        rows.iter()
            .map(|row| {
                let round: i64 = row.get("round");
                let bad = |what: String| StoreError::Refused {
                    db: self.db.clone(),
                    why: format!("its record of refine round {round} cannot be read: {what}"),
                };
                let domain: String = row.get("domain");
                let shape: String = row.get("shape");
                let record: String = row.get("record_json");
                Ok(RefineRound {
                    round,
                    domain: domain.parse::<Domain>().map_err(|e| bad(e.to_string()))?,
                    shape: shape.parse::<ShapeKind>().map_err(|e| bad(e.to_string()))?,
                    target: row.get("target"),
                    record: serde_json::from_str(&record).map_err(|e| bad(e.to_string()))?,
                    created_at: row.get("created_at"),
                })
            })
            .collect()
    }

    /// Record the next round of campaign `name` and queue its runs, in one
    /// transaction; returns the round's number. Runs whose key the
    /// campaign already holds are refused (the picks chose unused seeds).
    #[allow(clippy::too_many_arguments)]
    pub async fn add_refine_round(
        &self,
        name: &str,
        domain: Domain,
        shape: ShapeKind,
        target: &str,
        record: &RoundRecord,
        runs: &[PlannedRun],
        max_attempts: u32,
        max_worker_deaths: u32,
    ) -> Result<i64, StoreError> {
        let id = self.campaign_id(name).await?;
        let mut tx = self.begin().await?;
        let now = now_ms();
        let last: Option<i64> =
            sqlx::query_scalar("SELECT MAX(round) FROM refine_rounds WHERE campaign_id = $1")
                .bind(id)
                .fetch_one(&mut *tx)
                .await
                .in_store(self)?;
        let round = last.unwrap_or(0) + 1;
        // Serialising plain data with finite or null numbers cannot fail.
        let json = serde_json::to_string(record).unwrap_or_default();
        sqlx::query(
            "INSERT INTO refine_rounds (campaign_id, round, domain, shape, target, record_json, created_at)
             VALUES ($1, $2, $3, $4, $5, $6, $7)",
        )
        .bind(id)
        .bind(round)
        .bind(domain.name())
        .bind(shape.name())
        .bind(target)
        .bind(&json)
        .bind(now)
        .execute(&mut *tx)
        .await
        .in_store(self)?;
        for run in runs {
            let spec = run.spec.resolved();
            let added = sqlx::query(
                "INSERT INTO runs (campaign_id, run_key, spec_json, domain, shape, psi, seed, max_attempts, updated_at, max_worker_deaths, refine_round)
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11) ON CONFLICT (campaign_id, run_key) DO NOTHING",
            )
            .bind(id)
            .bind(&run.key)
            .bind(String::from_utf8_lossy(&spec.canonical_json()).to_string())
            .bind(spec.domain.name())
            .bind(spec.shape().name())
            .bind(spec.psi)
            .bind(spec.seed as i64)
            .bind(max_attempts as i64)
            .bind(now)
            .bind(max_worker_deaths as i64)
            .bind(round)
            .execute(&mut *tx)
            .await
            .in_store(self)?;
            if added.rows_affected() == 0 {
                return Err(StoreError::Refused {
                    db: self.db.clone(),
                    why: format!(
                        "refine round {round}: run {} (Ψ = {}, seed {}) is already in campaign '{name}'; nothing was written",
                        run.key, spec.psi, spec.seed
                    ),
                });
            }
        }
        tx.commit().await.in_store(self)?;
        Ok(round)
    }

    /// Keys of the runs the refinement rounds of campaign `name` added,
    /// with their round.
    pub async fn refined_run_keys(&self, name: &str) -> Result<Vec<(String, i64)>, StoreError> {
        let id = self.campaign_id(name).await?;
        let rows = sqlx::query(
            "SELECT run_key, refine_round FROM runs WHERE campaign_id = $1 AND refine_round IS NOT NULL ORDER BY id",
        )
        .bind(id)
        .fetch_all(&self.pool())
        .await
        .in_store(self)?;
        Ok(rows
            .iter()
            .map(|r| {
                (
                    r.get::<String, _>("run_key"),
                    r.get::<i64, _>("refine_round"),
                )
            })
            .collect())
    }
}
