//! `campaign results NAME --format csv|json [--out FILE]`: a campaign's runs
//! as data, one row per run: its place in the queue (key, state, domain,
//! shape, Ψ, seed, attempts), the fields of its spec and the scalar fields
//! of its `result.json`, ready for pandas or polars.
//!
//! Ψ is the campaign file's value (`psi`), written in Rust's shortest
//! round-trip form, so `df[df.psi == 0.96]` finds the runs of Ψ = 0.96; the
//! sphericity of the particle actually built from it is `psi_shape`.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use serde_json::{Map, Value};

use super::queue::{DbArgs, runtime, store_error};
use super::{quiet, usage};
use crate::campaign::store::Store;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// Comma-separated values with a header row (RFC 4180 quoting).
    Csv,
    /// A JSON array of one object per run.
    Json,
}

#[derive(Debug, Args)]
pub struct ResultsArgs {
    /// Campaign name.
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// Table format.
    #[arg(long, value_enum, default_value_t = Format::Csv)]
    pub format: Format,
    /// Write the table to FILE (default: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

/// Queue columns first, in this order.
const QUEUE_COLUMNS: [&str; 8] = [
    "run_key", "campaign", "state", "domain", "shape", "psi", "seed", "attempts",
];

/// Result fields left out of the table: the spec (flattened separately),
/// and what duplicates a queue column.
const SKIPPED: [&str; 6] = ["spec", "domain", "shape", "seed", "run_key", "psi"];

pub fn results(args: ResultsArgs) -> Result<ExitCode> {
    let rt = runtime()?;
    let rows = rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let status = store.status(Some(&args.name)).await.map_err(store_error)?;
        let results: BTreeMap<String, Value> = store
            .results(&args.name)
            .await
            .map_err(store_error)?
            .into_iter()
            .filter_map(|s| match s.result {
                Ok(r) => Some((s.run_key, r.to_value())),
                Err(why) => {
                    tracing::warn!(
                        "run {}: {why}; its result columns are left empty",
                        s.run_key
                    );
                    None
                }
            })
            .collect();
        store.close().await;
        let runs = status.into_iter().flat_map(|c| c.runs);
        Ok::<_, anyhow::Error>(
            runs.map(|r| {
                let mut row = Map::new();
                row.insert("run_key".into(), Value::from(r.run_key.clone()));
                row.insert("campaign".into(), Value::from(args.name.clone()));
                row.insert("state".into(), Value::from(r.state.name()));
                row.insert("domain".into(), Value::from(r.domain.name()));
                row.insert("shape".into(), Value::from(r.shape.name()));
                row.insert("psi".into(), Value::from(r.psi));
                row.insert("seed".into(), Value::from(r.seed));
                row.insert("attempts".into(), Value::from(r.attempts));
                if let Some(result) = results.get(&r.run_key) {
                    add_result(&mut row, result);
                }
                row
            })
            .collect::<Vec<_>>(),
        )
    })?;
    let columns = columns(&rows);
    let text = match args.format {
        Format::Csv => csv(&columns, &rows),
        Format::Json => {
            let full: Vec<Value> = rows
                .iter()
                .map(|r| {
                    Value::Object(
                        columns
                            .iter()
                            .map(|c| (c.clone(), r.get(c).cloned().unwrap_or(Value::Null)))
                            .collect(),
                    )
                })
                .collect();
            serde_json::to_string_pretty(&full).context("results as JSON")? + "\n"
        }
    };
    match &args.out {
        Some(path) => {
            std::fs::write(path, &text).map_err(|e| {
                usage(format!(
                    "cannot write {}: {e} (give --out a writable file)",
                    path.display()
                ))
            })?;
            if !quiet() {
                eprintln!(
                    "{} runs of '{}' written to {}",
                    rows.len(),
                    args.name,
                    path.display()
                );
            }
        }
        None => {
            let mut out = std::io::stdout().lock();
            out.write_all(text.as_bytes())
                .and_then(|()| out.flush())
                .context("cannot write to standard output")?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The spec's fields (flattened: `material.kn` → `spec_material_kn`) and
/// the result's scalar fields; `k_ci95` becomes `k_ci95_lo`, `k_ci95_hi`;
/// the template's Ψ becomes `psi_shape`. Arrays and histograms stay in
/// `result.json`.
fn add_result(row: &mut Map<String, Value>, result: &Value) {
    if let Some(spec) = result.get("spec").and_then(Value::as_object) {
        flatten("spec", spec, row);
    }
    let Some(obj) = result.as_object() else {
        return;
    };
    if let Some(psi) = obj.get("psi") {
        row.insert("psi_shape".into(), psi.clone());
    }
    for (key, value) in obj {
        if SKIPPED.contains(&key.as_str()) {
            continue;
        }
        match value {
            _ if key == "k_ci95" => {
                let end = |k: usize| value.get(k).cloned().unwrap_or(Value::Null);
                row.insert("k_ci95_lo".into(), end(0));
                row.insert("k_ci95_hi".into(), end(1));
            }
            Value::Object(inner) if key == "mueth" => flatten("mueth", inner, row),
            Value::Array(_) | Value::Object(_) => {}
            scalar => {
                row.insert(key.clone(), scalar.clone());
            }
        }
    }
}

fn flatten(prefix: &str, obj: &Map<String, Value>, row: &mut Map<String, Value>) {
    for (key, value) in obj {
        let name = format!("{prefix}_{key}");
        match value {
            Value::Object(inner) => flatten(&name, inner, row),
            Value::Array(_) => {}
            scalar => {
                row.insert(name, scalar.clone());
            }
        }
    }
}

/// Queue columns, then every other column in the order first seen.
fn columns(rows: &[Map<String, Value>]) -> Vec<String> {
    let mut out: Vec<String> = QUEUE_COLUMNS.iter().map(|c| c.to_string()).collect();
    for row in rows {
        for key in row.keys() {
            if !out.contains(key) {
                out.push(key.clone());
            }
        }
    }
    out
}

/// One CSV field: numbers in shortest round-trip form, null as empty,
/// quoted when it holds a comma, quote or line break.
fn field(v: Option<&Value>) -> String {
    let text = match v {
        None | Some(Value::Null) => return String::new(),
        Some(Value::String(s)) => s.clone(),
        Some(other) => other.to_string(),
    };
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text
    }
}

fn csv(columns: &[String], rows: &[Map<String, Value>]) -> String {
    let mut out = columns
        .iter()
        .map(|c| field(Some(&Value::from(c.as_str()))))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    for row in rows {
        let line: Vec<String> = columns.iter().map(|c| field(row.get(c))).collect();
        out.push_str(&line.join(","));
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

    #[test]
    fn result_fields_are_flattened() {
        let mut row = Map::new();
        add_result(
            &mut row,
            &json!({
                "spec": {"psi": 0.96, "n": 16, "material": {"kn": 1e5}},
                "psi": 0.9600000000000116,
                "k": 1.3, "k_ci95": [1.2, 1.4], "pf_hist": {"x": [1]},
                "mueth": {"a": 1.0, "b": 0.5, "beta": 1.2}, "rdf_peaks_over_l": [0.5]
            }),
        );
        assert_eq!(row["spec_psi"], 0.96);
        assert_eq!(row["spec_material_kn"], 1e5);
        assert_eq!(row["psi_shape"], 0.9600000000000116);
        assert_eq!(row["k_ci95_lo"], 1.2);
        assert_eq!(row["mueth_beta"], 1.2);
        assert!(!row.contains_key("pf_hist") && !row.contains_key("psi"));
        let mut row = Map::new();
        add_result(&mut row, &json!({"k": null, "k_ci95": null}));
        assert_eq!(row["k_ci95_lo"], Value::Null);
        assert!(row.contains_key("k_ci95_hi") && !row.contains_key("k_ci95"));
    }
}
