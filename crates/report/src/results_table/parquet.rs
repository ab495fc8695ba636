//! `campaign results --format parquet`: the table as one Parquet file,
//! every column OPTIONAL and typed from its values.

use std::sync::Arc;

use serde_json::{Map, Value};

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
pub(super) fn parquet(
    columns: &[String],
    rows: &[Map<String, Value>],
) -> parquet::errors::Result<Vec<u8>> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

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
}
