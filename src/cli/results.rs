//! `campaign results NAME --format csv|json|parquet [--out FILE]`: a
//! campaign's runs as data, one row per run: its place in the queue (key,
//! state, domain, shape, Ψ, seed, attempts), the fields of its spec and the
//! scalar fields of its `result.json`, ready for pandas or polars.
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
//! column (other values as JSON text), one of nulls only a DOUBLE. Being
//! binary, it goes to standard output only when that is not a terminal.
//! `--out` files are written atomically (temporary file, sync, rename).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use serde_json::{Map, Value};

use super::queue::{DbArgs, runtime, store_error};
use super::result_row::add_result;
use super::{quiet, usage};
use crate::atomic_file::write_bytes_atomically;
use crate::campaign::store::Store;
use crate::run::result::RunResult;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// Comma-separated values with a header row (RFC 4180 quoting).
    Csv,
    /// A JSON array of one object per run.
    Json,
    /// Apache Parquet (binary; typed, nullable columns): needs --out FILE
    /// or a pipe.
    Parquet,
}

#[derive(Debug, Args)]
pub struct ResultsArgs {
    /// Campaign name.
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// Table format (parquet is binary: give --out FILE, or pipe standard
    /// output).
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

pub fn results(args: ResultsArgs) -> Result<ExitCode> {
    check_destination(
        args.format,
        args.out.as_deref(),
        std::io::stdout().is_terminal(),
    )?;
    let rt = runtime()?;
    let rows = rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let status = store.status(Some(&args.name)).await.map_err(store_error)?;
        let mut results: BTreeMap<String, RunResult> = store
            .results(&args.name)
            .await
            .map_err(store_error)?
            .into_iter()
            .filter_map(|s| match s.result {
                Ok(r) => Some((s.run_key, r)),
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
                if let Some(result) = results.remove(&r.run_key) {
                    add_result(&mut row, result);
                }
                row
            })
            .collect::<Vec<_>>(),
        )
    })?;
    let columns = columns(&rows);
    let bytes = match args.format {
        Format::Csv => csv(&columns, &rows).into_bytes(),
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
            (serde_json::to_string_pretty(&full).context("results as JSON")? + "\n").into_bytes()
        }
        Format::Parquet => parquet(&columns, &rows).context("results as Parquet")?,
    };
    match &args.out {
        Some(path) => {
            write_out(path, &bytes).map_err(|e| {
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
            out.write_all(&bytes)
                .and_then(|()| out.flush())
                .context("cannot write to standard output")?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Binary Parquet goes to a file, or to standard output only when that is
/// not a terminal (a pipe or a redirection).
fn check_destination(format: Format, out: Option<&Path>, stdout_is_terminal: bool) -> Result<()> {
    if format == Format::Parquet && out.is_none() && stdout_is_terminal {
        return Err(usage(
            "--format parquet writes binary data, not for a terminal: give --out FILE, \
             or send standard output to a file or pipe (`> runs.parquet`)",
        ));
    }
    Ok(())
}

/// `bytes` into `path` atomically (a reader never sees half a table); a
/// path that exists and is no regular file (`/dev/stdout`, a FIFO) is
/// written in place, as a rename would replace it.
fn write_out(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => std::fs::write(path, bytes),
        _ => write_bytes_atomically(path, bytes),
    }
}

/// The Parquet type of a column, from the values of all rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Int,
    Double,
    Bool,
    Text,
}

fn kind(column: &str, rows: &[Map<String, Value>]) -> Kind {
    let mut kind: Option<Kind> = None;
    for value in rows.iter().filter_map(|r| r.get(column)) {
        let this = match value {
            Value::Null => continue,
            Value::Number(n) if n.is_i64() => Kind::Int,
            Value::Number(_) => Kind::Double,
            Value::Bool(_) => Kind::Bool,
            Value::String(_) | Value::Array(_) | Value::Object(_) => Kind::Text,
        };
        kind = Some(match (kind, this) {
            (None, k) => k,
            (Some(a), b) if a == b => a,
            (Some(Kind::Int | Kind::Double), Kind::Int | Kind::Double) => Kind::Double,
            _ => Kind::Text,
        });
    }
    // A column of nulls only: DOUBLE, as result fields (k) are.
    kind.unwrap_or(Kind::Double)
}

/// The table as one Parquet file (one row group, uncompressed): every
/// column OPTIONAL, typed by [`kind`].
fn parquet(columns: &[String], rows: &[Map<String, Value>]) -> parquet::errors::Result<Vec<u8>> {
    use parquet::basic::{LogicalType, Repetition, Type as Physical};
    use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
    use parquet::file::properties::WriterProperties;
    use parquet::file::writer::SerializedFileWriter;
    use parquet::schema::types::Type;

    let kinds: Vec<Kind> = columns.iter().map(|c| kind(c, rows)).collect();
    let fields = columns
        .iter()
        .zip(&kinds)
        .map(|(name, kind)| {
            let (physical, logical) = match kind {
                Kind::Int => (Physical::INT64, None),
                Kind::Double => (Physical::DOUBLE, None),
                Kind::Bool => (Physical::BOOLEAN, None),
                Kind::Text => (Physical::BYTE_ARRAY, Some(LogicalType::String)),
            };
            Type::primitive_type_builder(name, physical)
                .with_repetition(Repetition::OPTIONAL)
                .with_logical_type(logical)
                .build()
                .map(Arc::new)
        })
        .collect::<parquet::errors::Result<Vec<_>>>()?;
    let schema = Type::group_type_builder("runs")
        .with_fields(fields)
        .build()?;
    let mut bytes = Vec::new();
    let mut writer = SerializedFileWriter::new(
        &mut bytes,
        Arc::new(schema),
        Arc::new(WriterProperties::builder().build()),
    )?;
    let mut group = writer.next_row_group()?;
    for (column, kind) in columns.iter().zip(&kinds) {
        let values: Vec<Option<&Value>> = rows
            .iter()
            .map(|r| r.get(column).filter(|v| !v.is_null()))
            .collect();
        // Definition level 1: the value is there; 0: null.
        let levels: Vec<i16> = values.iter().map(|v| i16::from(v.is_some())).collect();
        let present = values.iter().flatten();
        let mut col = group.next_column()?.ok_or_else(|| {
            parquet::errors::ParquetError::General(format!("no column writer for {column}"))
        })?;
        match kind {
            Kind::Int => {
                let v: Vec<i64> = present.filter_map(|v| v.as_i64()).collect();
                col.typed::<Int64Type>()
                    .write_batch(&v, Some(&levels), None)?;
            }
            Kind::Double => {
                let v: Vec<f64> = present.filter_map(|v| v.as_f64()).collect();
                col.typed::<DoubleType>()
                    .write_batch(&v, Some(&levels), None)?;
            }
            Kind::Bool => {
                let v: Vec<bool> = present.filter_map(|v| v.as_bool()).collect();
                col.typed::<BoolType>()
                    .write_batch(&v, Some(&levels), None)?;
            }
            Kind::Text => {
                let v: Vec<ByteArray> = present
                    .map(|v| match v {
                        Value::String(s) => ByteArray::from(s.as_str()),
                        other => ByteArray::from(other.to_string().into_bytes()),
                    })
                    .collect();
                col.typed::<ByteArrayType>()
                    .write_batch(&v, Some(&levels), None)?;
            }
        }
        col.close()?;
    }
    group.close()?;
    writer.close()?;
    Ok(bytes)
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

    #[test]
    fn parquet_column_kinds_follow_the_values() {
        let rows: Vec<Map<String, Value>> = [
            json!({"i": 1, "f": 0.5, "m": 2, "b": true, "s": "x", "x": 1, "n": null}),
            json!({"i": -3, "f": 2.0, "m": 0.25, "b": null, "s": "y", "x": "z", "a": [1]}),
            json!({}),
        ]
        .into_iter()
        .map(|v| v.as_object().unwrap().clone())
        .collect();
        let of = |c: &str| kind(c, &rows);
        assert_eq!(of("i"), Kind::Int);
        assert_eq!(of("f"), Kind::Double);
        assert_eq!(of("m"), Kind::Double);
        assert_eq!(of("b"), Kind::Bool);
        assert_eq!(of("s"), Kind::Text);
        assert_eq!(of("x"), Kind::Text);
        assert_eq!(of("a"), Kind::Text);
        assert_eq!(of("n"), Kind::Double);
        assert_eq!(of("absent"), Kind::Double);
    }

    #[test]
    fn parquet_is_refused_only_for_a_terminal() {
        let file = Path::new("runs.parquet");
        let err = check_destination(Format::Parquet, None, true).unwrap_err();
        assert!(err.to_string().contains("--out FILE"), "{err}");
        assert!(err.downcast_ref::<super::super::UsageError>().is_some());
        assert!(check_destination(Format::Parquet, None, false).is_ok());
        assert!(check_destination(Format::Parquet, Some(file), true).is_ok());
        assert!(check_destination(Format::Csv, None, true).is_ok());
    }
}
