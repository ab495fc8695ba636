//! `campaign results`: a campaign's runs as a table, one row per run: its
//! place in the queue (key, campaign, state, domain, shape, Ψ, seed,
//! attempts), the fields of its spec and the scalar fields of its
//! `result.json` ([`row`]), ready for pandas or polars as CSV, JSON or
//! Parquet.
//!
//! Ψ is the campaign file's value (`psi`), written in Rust's shortest
//! round-trip form (a DOUBLE of exactly that value in Parquet), so
//! `df[df.psi == 0.96]` finds the runs of Ψ = 0.96; the sphericity of the
//! particle actually built from it is `psi_shape`.
//!
//! Parquet has the CSV's columns, in the same order, each OPTIONAL (null
//! where a run lacks the value, e.g. a queued run's results) and typed from
//! its values: all integers INT64, any other number DOUBLE, booleans
//! BOOLEAN, strings UTF-8 BYTE_ARRAY; a column mixing kinds is a string
//! column (other values as JSON text), one of nulls only a DOUBLE.

mod parquet;
pub mod row;

use std::collections::BTreeMap;
use std::fmt::Write as _;

use granular_physics::run::result::RunResult;
use granular_queue::store::RunStatus;
use serde_json::{Map, Value};

/// Queue columns first, in this order.
const QUEUE_COLUMNS: [&str; 8] = [
    "run_key", "campaign", "state", "domain", "shape", "psi", "seed", "attempts",
];

/// The table: its columns in order, and one map of column to value per
/// run (a column a run lacks is null).
#[derive(Debug, Clone, PartialEq)]
pub struct ResultsTable {
    pub columns: Vec<String>,
    pub rows: Vec<Map<String, Value>>,
}

impl ResultsTable {
    /// The rows of `runs` (in their order) of campaign `campaign`, each with
    /// its result from `results` (keyed by run key) where it has one.
    pub fn of(
        campaign: &str,
        runs: impl IntoIterator<Item = RunStatus>,
        mut results: BTreeMap<String, RunResult>,
    ) -> ResultsTable {
        let rows: Vec<Map<String, Value>> = runs
            .into_iter()
            .map(|r| {
                let mut row = Map::new();
                row.insert("run_key".into(), Value::from(r.run_key.clone()));
                row.insert("campaign".into(), Value::from(campaign));
                row.insert("state".into(), Value::from(r.state.name()));
                row.insert("domain".into(), Value::from(r.domain.name()));
                row.insert("shape".into(), Value::from(r.shape.name()));
                row.insert("psi".into(), Value::from(r.psi));
                row.insert("seed".into(), Value::from(r.seed));
                row.insert("attempts".into(), Value::from(r.attempts));
                if let Some(result) = results.remove(&r.run_key) {
                    row::add_result(&mut row, result);
                }
                row
            })
            .collect();
        ResultsTable {
            columns: columns(&rows),
            rows,
        }
    }

    /// RFC 4180 CSV with a header row.
    pub fn csv(&self) -> String {
        csv(&self.columns, &self.rows)
    }

    /// A pretty JSON array of one object per run, every column in each.
    pub fn json(&self) -> serde_json::Result<String> {
        let full: Vec<Value> = self
            .rows
            .iter()
            .map(|r| {
                Value::Object(
                    self.columns
                        .iter()
                        .map(|c| (c.clone(), r.get(c).cloned().unwrap_or(Value::Null)))
                        .collect(),
                )
            })
            .collect();
        Ok(serde_json::to_string_pretty(&full)? + "\n")
    }

    /// One Parquet file (one row group, uncompressed).
    pub fn parquet(&self) -> ::parquet::errors::Result<Vec<u8>> {
        parquet::parquet(&self.columns, &self.rows)
    }
}

/// Queue columns, then every other column in the order first seen.
fn columns(rows: &[Map<String, Value>]) -> Vec<String> {
    let mut out: Vec<String> = QUEUE_COLUMNS.iter().map(|c| c.to_string()).collect();
    // A set beside the list: searching the list for each key of each row
    // took 10 s for 10,000 runs of ~100 columns.
    let mut seen: std::collections::HashSet<String> = out.iter().cloned().collect();
    for row in rows {
        for key in row.keys() {
            if !seen.contains(key) {
                seen.insert(key.clone());
                out.push(key.clone());
            }
        }
    }
    out
}

/// One CSV field onto `out`: numbers in shortest round-trip form, null as
/// empty, text quoted when it holds a comma, quote or line break. Written
/// in place: a 10,000-run table has over a million cells.
fn push_field(out: &mut String, v: Option<&Value>) {
    match v {
        None | Some(Value::Null) => {}
        // A number or a boolean never needs quoting.
        Some(Value::Number(n)) => {
            let _ = write!(out, "{n}");
        }
        Some(Value::Bool(b)) => out.push_str(if *b { "true" } else { "false" }),
        Some(Value::String(s)) => push_text(out, s),
        Some(other) => push_text(out, &other.to_string()),
    }
}

fn push_text(out: &mut String, text: &str) {
    if text.contains([',', '"', '\n', '\r']) {
        out.push('"');
        out.push_str(&text.replace('"', "\"\""));
        out.push('"');
    } else {
        out.push_str(text);
    }
}

fn csv(columns: &[String], rows: &[Map<String, Value>]) -> String {
    let mut out = String::new();
    for row in std::iter::once(None).chain(rows.iter().map(Some)) {
        for (i, c) in columns.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            match row {
                None => push_text(&mut out, c),
                Some(row) => push_field(&mut out, row.get(c)),
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn csv_quotes_and_leaves_nulls_empty() {
        let row: Map<String, Value> = json!({"a": 0.96, "b": "x, \"y\"", "c": null, "d": true})
            .as_object()
            .unwrap()
            .clone();
        let cols: Vec<String> = ["a", "b", "c", "d", "e"].map(String::from).to_vec();
        assert_eq!(
            csv(&cols, &[row]),
            "a,b,c,d,e\n0.96,\"x, \"\"y\"\"\",,true,\n"
        );
    }
}
