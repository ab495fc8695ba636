//! Reading `result.json` schema 1 (every file and stored result written
//! before `schema_version` existed) as schema 2 (docs/operations.md,
//! "result.json schema 2").
//!
//! Schema 1 kept the analysis as flat fields beside the run's (`k`,
//! `k_ci95`, `k_stderr`, `k_pairs`, …, `packing_fraction`), `null` where a
//! quantity was missing, with the reason in a `notes` map keyed by field
//! name. [`upgrade`] moves those fields into the groups of
//! [`crate::analysis::Analysis`] under `analysis`, each missing quantity
//! taking its note as reason (or a stated one where schema 1 gave none
//! or did not record the quantity), and the two notes about the run
//! itself (`height_over_width`, `measure_state`) into
//! [`super::result::RunWarnings`]. The run's own fields are left as they
//! are; their defaults for fields added later still apply.

use std::collections::BTreeMap;

use serde_json::{Map, Value, json};

use crate::analysis::K_WINDOW_STARTS;
use crate::analysis::measured::NON_FINITE;
use crate::analysis::rdf_peaks::PEAKS_REPORTED;

/// Reason of a quantity that schema 1 left null without a note.
pub const NO_REASON: &str = "missing in a schema-1 result, which gave no reason";
/// Reason of a quantity that the version which wrote the result did not
/// record.
pub const NOT_RECORDED: &str = "not recorded by the version that wrote this (schema-1) result";

/// The schema-1 fields and their notes, taken out of the result object.
struct Fields {
    obj: Map<String, Value>,
    notes: BTreeMap<String, String>,
}

impl Fields {
    /// Field `key`, removed (`null` when absent).
    fn take(&mut self, key: &str) -> Value {
        self.obj.remove(key).unwrap_or(Value::Null)
    }

    /// The note of the first of `keys` that has one, else `fallback`.
    fn reason(&self, keys: &[&str], fallback: &str) -> String {
        keys.iter()
            .find_map(|k| self.notes.get(*k))
            .cloned()
            .unwrap_or_else(|| fallback.to_string())
    }

    /// Field `key` as a measured value: itself, or missing with its note
    /// (not recorded where the field is absent).
    fn measured(&mut self, key: &str) -> Value {
        let fallback = if self.obj.contains_key(key) {
            NO_REASON
        } else {
            NOT_RECORDED
        };
        let reason = self.reason(&[key], fallback);
        measured(self.take(key), reason)
    }

    /// A histogram that schema 1 always wrote (all bins 0 when missing):
    /// missing where its note says so.
    fn histogram(&mut self, key: &str) -> Value {
        let hist = self.take(key);
        match self.notes.get(key) {
            Some(why) => missing(why),
            None => measured(hist, NO_REASON.into()),
        }
    }

    /// The tail fit of fields `k`, `{k}_ci95` and, when present,
    /// `{k}_stderr`, missing with the first note of `note_keys`.
    fn tail(&mut self, k: &str, note_keys: &[&str]) -> Value {
        let fallback = if self.obj.contains_key(k) {
            NO_REASON
        } else {
            NOT_RECORDED
        };
        let reason = self.reason(note_keys, fallback);
        let value = self.take(k);
        let ci95 = self.take(&format!("{k}_ci95"));
        let stderr = match self.obj.remove(&format!("{k}_stderr")) {
            Some(s) => measured(s, self.reason(note_keys, NO_REASON)),
            None => missing(NOT_RECORDED),
        };
        tail(value, ci95, stderr, reason)
    }
}

/// `{"missing": why}`.
fn missing(why: &str) -> Value {
    json!({ "missing": why })
}

/// `value`, or missing for `reason` when it is null (or an array holding
/// a null: a non-finite number that schema 1 wrote as null).
fn measured(value: Value, reason: String) -> Value {
    match &value {
        Value::Null => missing(&reason),
        Value::Array(a) if a.iter().any(Value::is_null) => missing(NON_FINITE),
        _ => value,
    }
}

/// A tail fit from its k, interval and standard error: missing for
/// `reason` unless k and both ends of the interval are numbers.
fn tail(k: Value, ci95: Value, stderr: Value, reason: String) -> Value {
    let ends = ci95
        .as_array()
        .filter(|c| c.len() == 2 && c.iter().all(Value::is_number));
    match (&k, ends) {
        (Value::Number(_), Some(_)) => json!({ "k": k, "ci95": ci95, "stderr": stderr }),
        (Value::Number(_), None) if ci95.is_null() => {
            missing(&format!("{reason} (schema 1 gave k without its interval)"))
        }
        (Value::Number(_), None) => missing(NON_FINITE),
        _ => missing(&reason),
    }
}

/// The counting of one `P(f)` with only the fields schema 1 kept: the
/// rest missing as not recorded.
fn counting(n: Value, hist: Value, tail: Value) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("n".into(), if n.is_null() { json!(0) } else { n });
    m.insert("hist".into(), hist);
    m.insert("tail".into(), tail);
    for key in ["k_mle", "mueth", "shape_type", "f_max"] {
        m.insert(key.into(), missing(NOT_RECORDED));
    }
    m
}

/// Schema-1 result `v` (an object without `schema_version`) as schema 2.
pub fn upgrade(v: Value) -> Result<Value, String> {
    let Value::Object(mut obj) = v else {
        return Err("a result is a JSON object".into());
    };
    let notes: BTreeMap<String, String> = match obj.remove("notes") {
        Some(Value::Object(n)) => n
            .into_iter()
            .filter_map(|(k, v)| v.as_str().map(|s| (k, s.to_string())))
            .collect(),
        _ => BTreeMap::new(),
    };
    let mut f = Fields { obj, notes };

    // --- The element contacts (the paper's P(f)).
    let mut elements = counting(
        f.take("n_force_contacts"),
        f.histogram("pf_hist"),
        f.tail("k", &["k", "k_ci95", "k_stderr"]),
    );
    for key in ["k_mle", "mueth", "shape_type", "f_max"] {
        elements.insert(key.into(), f.measured(key));
    }
    let eq2_fallback = if f.obj.contains_key("k_eq2") {
        NO_REASON
    } else {
        NOT_RECORDED
    };
    let eq2_reason = f.reason(&["k_eq2"], eq2_fallback);
    let k_eq2 = tail(
        f.take("k_eq2"),
        f.take("k_eq2_ci95"),
        missing(NOT_RECORDED),
        eq2_reason,
    );
    let windows: Vec<Value> = match f.take("k_window") {
        Value::Array(w) => w
            .into_iter()
            .map(|w| {
                json!({
                    "f_min": w["f_min"],
                    "tail": tail(w["k"].clone(), w["k_ci95"].clone(), missing(NOT_RECORDED), NO_REASON.into()),
                })
            })
            .collect(),
        _ => K_WINDOW_STARTS
            .iter()
            .map(|s| json!({ "f_min": s, "tail": missing(NOT_RECORDED) }))
            .collect(),
    };
    let contacts = json!({ "forces": elements, "k_eq2": k_eq2, "k_window": windows });
    let wall_reason = f.reason(&["pf_wall_hist"], NO_REASON);
    let wall_hist = measured(f.take("pf_wall_hist"), wall_reason);

    // --- Particle pairs (absent before they existed).
    let pairs_reason = f.reason(&["pf_pairs_hist"], NOT_RECORDED);
    let pairs_hist = measured(f.take("pf_pairs_hist"), pairs_reason);
    let pairs_tail = f.tail("k_pairs", &["k_pairs", "k_pairs_ci95"]);
    let mut pairs = counting(f.take("n_pair_contacts"), pairs_hist, pairs_tail);
    for (from, to) in [("mueth_pairs", "mueth"), ("shape_type_pairs", "shape_type")] {
        let reason = f.reason(&[from], NOT_RECORDED);
        pairs.insert(to.into(), measured(f.take(from), reason));
    }
    let per_pair_mean = measured(f.take("elements_per_pair_mean"), NOT_RECORDED.into());
    let per_pair_max = match f.take("elements_per_pair_max") {
        Value::Null => json!(0),
        n => n,
    };
    let pairs = json!({
        "forces": pairs,
        "elements_per_pair_mean": per_pair_mean,
        "elements_per_pair_max": per_pair_max,
    });

    // --- The halves of the height: k, its interval and the count only.
    let mut half = |name: &str| {
        let key = format!("k_{name}");
        let reason = f.reason(&[&key], NOT_RECORDED);
        let t = tail(
            f.take(&key),
            f.take(&format!("{key}_ci95")),
            missing(NOT_RECORDED),
            reason,
        );
        counting(
            f.take(&format!("n_{name}_contacts")),
            missing(NOT_RECORDED),
            t,
        )
    };
    let halves = json!({ "upper": half("upper"), "lower": half("lower") });

    // --- Stress, RDF, structure.
    let stress = json!({ "pi_hist": f.histogram("pi_hist"), "i_max": f.measured("i_max") });
    let rdf_curve = f.take("rdf");
    let curve = match f.notes.get("rdf") {
        Some(why) => missing(why),
        None if rdf_curve["r_over_l"]
            .as_array()
            .is_some_and(|a| !a.is_empty()) =>
        {
            rdf_curve
        }
        None => missing(NO_REASON),
    };
    let positions = f.take("rdf_peaks_over_l");
    let sds = f.take("rdf_peaks_sd_over_l");
    let positions = positions.as_array().cloned().unwrap_or_default();
    let peaks_reason = f.reason(&["rdf_peaks_over_l"], NO_REASON);
    let peaks: Vec<Value> = (0..PEAKS_REPORTED.max(positions.len()))
        .map(|i| match positions.get(i) {
            Some(r) => json!({
                "r_over_l": r,
                "sd_over_l": measured(sds.get(i).cloned().unwrap_or(Value::Null), NOT_RECORDED.into()),
            }),
            None => missing(&peaks_reason),
        })
        .collect();
    let n_reference = match f.take("n_rdf_reference") {
        Value::Null => json!(0),
        n => n,
    };
    let rdf = json!({ "curve": curve, "peaks": peaks, "n_reference": n_reference });
    let structure = json!({
        "packing_fraction": f.measured("packing_fraction"),
        "coordination_number": f.measured("coordination_number"),
        "rattler_fraction": f.measured("rattler_fraction"),
    });

    let mut warnings = Map::new();
    for (note, to) in [
        ("height_over_width", "below_height_rule"),
        ("measure_state", "measured_at_cap"),
    ] {
        if let Some(why) = f.notes.get(note) {
            warnings.insert(to.into(), json!(why));
        }
    }
    let mut obj = f.obj;
    obj.insert(
        "analysis".into(),
        json!({
            "contacts": contacts,
            "wall_hist": wall_hist,
            "pairs": pairs,
            "halves": halves,
            "stress": stress,
            "rdf": rdf,
            "structure": structure,
        }),
    );
    obj.insert("warnings".into(), Value::Object(warnings));
    obj.insert("schema_version".into(), json!(2));
    Ok(Value::Object(obj))
}
