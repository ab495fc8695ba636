//! Results of done runs: stored typed ([`RunResult`]) with the columns
//! that queries filter on, read back typed.

use rayon::prelude::*;

use super::*;

impl Store {
    /// The result of every done run of a campaign, in queue order. A
    /// stored result that does not read as a [`RunResult`] (written by
    /// another version, or edited) comes back with the reason instead.
    pub async fn results(&self, name: &str) -> Result<Vec<StoredResult>, StoreError> {
        let id = self.campaign_id(name).await?;
        // Put in queue order here, not by the database: an ORDER BY would
        // sort the whole result texts (94 MB for 10,000 runs) through a
        // temporary B-tree on disk (SQLite) or an external sort
        // (PostgreSQL, beyond work_mem).
        let mut rows: Vec<(i64, String, String)> = sqlx::query_as(
            "SELECT r.id, r.run_key, s.result_json FROM results s JOIN runs r ON r.id = s.run_id
             WHERE r.campaign_id = $1",
        )
        .bind(id)
        .fetch_all(&self.pool())
        .await
        .in_store(self)?;
        rows.sort_unstable_by_key(|(id, _, _)| *id);
        // Each text is read on its own: in parallel, in the same order.
        Ok(rows
            .into_par_iter()
            .map(|(_, run_key, json)| StoredResult {
                result: RunResult::from_json(&json)
                    .map_err(|e| format!("its stored result does not read ({e})")),
                run_key,
            })
            .collect())
    }
}

/// The typed columns of a stored result, in the order they are bound
/// after `run_id` (`$2`, `$3`, …), each with the quantity it holds, named
/// as `campaign results` and schema 1 name it (`k_ci95[0]` is the lower
/// end of the element contacts' k interval, `analysis.contacts.forces.tail`
/// in schema 2): messages about a refused result name it.
const RESULT_COLUMNS: [(&str, &str); 19] = [
    ("n_particles", "n_particles"),
    ("steps", "steps"),
    ("packing_fraction", "packing_fraction"),
    ("coordination_number", "coordination_number"),
    ("k", "k"),
    ("k_ci_low", "k_ci95[0]"),
    ("k_ci_high", "k_ci95[1]"),
    ("k_mle", "k_mle"),
    ("shape_type", "shape_type"),
    ("top_wall_force_n", "top_wall_force_n"),
    ("bottom_wall_force_n", "bottom_wall_force_n"),
    ("side_wall_force_n", "side_wall_force_n"),
    ("height_over_width", "height_over_width"),
    ("max_overlap_over_d", "max_overlap_over_d"),
    ("final_state_hash", "final_state_hash"),
    ("wall_time_s", "wall_time_s"),
    ("sim_time_s", "sim_time_s"),
    ("particle_steps_per_s", "particle_steps_per_s"),
    ("result_json", "the whole result (result_json)"),
];

/// A float for a typed column: a non-finite value is stored as NULL, as
/// the result's JSON holds it (JSON has no NaN or infinity: `result.json`
/// and `result_json` write a measured quantity that holds one as missing,
/// a run field as `null`), so both engines store the same (PostgreSQL
/// would keep NaN and ±∞, SQLite turns NaN into NULL).
fn finite(x: Option<f64>) -> Option<f64> {
    x.filter(|v| v.is_finite())
}

/// Which field of the result a refused insert names: PostgreSQL names a
/// bind parameter ("… in bind parameter 6") or a column ("null value in
/// column \"k\" …"), SQLite a column ("NOT NULL constraint failed:
/// results.final_state_hash").
fn field_of(e: &sqlx::Error) -> String {
    let Some(d) = e.as_database_error() else {
        return "the result's row".into();
    };
    let msg = d.message();
    let parameter = msg
        .split("parameter ")
        .nth(1)
        .and_then(|rest| rest.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse::<usize>().ok());
    let column = match parameter {
        Some(1) => return "run_id".into(),
        Some(n) => RESULT_COLUMNS.get(n.wrapping_sub(2)).copied(),
        None => RESULT_COLUMNS
            .iter()
            .find(|(c, _)| {
                names(msg, &format!("results.{c}")) || msg.contains(&format!("column \"{c}\""))
            })
            .copied(),
    };
    match column {
        Some((column, field)) => format!("field {field} (column {column})"),
        None => "the result's row".into(),
    }
}

/// Whether `msg` has `name` as a whole word (`results.k` is not in
/// `results.k_mle`).
fn names(msg: &str, name: &str) -> bool {
    msg.match_indices(name).any(|(at, _)| {
        !msg[at + name.len()..].starts_with(|c: char| c.is_ascii_alphanumeric() || c == '_')
    })
}

/// Store a run's result (replacing an earlier one of the same run). An
/// error names the field the database refused
/// ([`StoreError::ResultRefused`]).
pub(super) async fn insert_result(
    store: &Store,
    tx: &mut Tx,
    run_id: i64,
    r: &RunResult,
    now: i64,
) -> Result<(), StoreError> {
    let a = &r.analysis;
    let c = &a.contacts.forces;
    sqlx::query("DELETE FROM results WHERE run_id = $1")
        .bind(run_id)
        .execute(&mut **tx)
        .await
        .in_store(store)?;
    let columns: Vec<&str> = RESULT_COLUMNS.iter().map(|(c, _)| *c).collect();
    let placeholders: Vec<String> = (1..=RESULT_COLUMNS.len() + 2)
        .map(|k| format!("${k}"))
        .collect();
    let sql = format!(
        "INSERT INTO results (run_id, {}, created_at) VALUES ({})",
        columns.join(", "),
        placeholders.join(", ")
    );
    nullable_floats(&sql)
        .bind(run_id)
        .bind(r.n_particles as i64)
        .bind(r.steps as i64)
        .bind(finite(a.structure.packing_fraction.get()))
        .bind(finite(a.structure.coordination_number.get()))
        .bind(finite(c.k()))
        .bind(finite(c.k_ci95().map(|c| c[0])))
        .bind(finite(c.k_ci95().map(|c| c[1])))
        .bind(finite(c.k_mle.get()))
        .bind(c.shape_type.get().map(|t| t.name()))
        .bind(finite(Some(r.top_wall_force_n)))
        .bind(finite(Some(r.bottom_wall_force_n)))
        .bind(finite(Some(r.side_wall_force_n)))
        .bind(finite(Some(r.height_over_width)))
        .bind(finite(Some(r.max_overlap_over_d)))
        .bind(&r.final_state_hash)
        .bind(finite(Some(r.wall_time_s)))
        .bind(finite(Some(r.sim_time_s)))
        .bind(finite(Some(r.particle_steps_per_s)))
        .bind(r.to_value().to_string())
        .bind(now)
        .execute(&mut **tx)
        .await
        .map_err(|source| StoreError::ResultRefused {
            db: store.db.clone(),
            field: field_of(&source),
            source,
        })?;
    Ok(())
}
