//! Results of done runs: stored typed ([`RunResult`]) with the columns
//! that queries filter on, read back typed.

use super::*;

impl Store {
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
        .in_store(self)?;
        Ok(rows
            .into_iter()
            .map(|(run_key, json)| StoredResult {
                result: RunResult::from_json(&json)
                    .map_err(|e| format!("its stored result does not read ({e})")),
                run_key,
            })
            .collect())
    }
}

/// Store a run's result (replacing an earlier one of the same run).
pub(super) async fn insert_result(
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
