//! The columns of `campaign results` that come from a run's result: the
//! run's own fields as they are, the analysis mapped from its groups
//! (result.json schema 2) to the flat names the table has always had
//! (`k`, `k_ci95_lo`, `k_pairs`, `packing_fraction`, …; README.md lists
//! them). A missing quantity is an empty cell.

use granular_physics::analysis::{Analysis, ForceStatistics, Measured, TailK};
use granular_physics::run::result::RunResult;
use serde_json::{Map, Value, json};

/// Result fields left out of the table: the spec (flattened separately),
/// what duplicates a queue column, the layout's version, the warnings
/// (text) and the analysis (mapped by [`analysis_columns`]).
const SKIPPED: [&str; 9] = [
    "spec",
    "domain",
    "shape",
    "seed",
    "run_key",
    "psi",
    "schema_version",
    "warnings",
    "analysis",
];

/// Run fields that are objects of numbers, flattened (`phase_steps_fill`).
const FLATTENED: [&str; 2] = ["phase_steps", "stage_seconds"];

/// The spec's fields (flattened: `material.kn` → `spec_material_kn`), the
/// run's scalar fields (`phase_steps` and `stage_seconds` flattened), the
/// template's Ψ as `psi_shape` and the analysis columns.
pub fn add_result(row: &mut Map<String, Value>, mut result: RunResult) {
    for (name, value) in analysis_columns(&result.analysis) {
        row.insert(name, value);
    }
    // The run's own fields come from its JSON, the analysis left out: it
    // is mapped above, and serialising it only to skip it was a third of
    // `campaign results` for 10,000 runs.
    result.analysis = Analysis::unmeasured("mapped to its columns");
    row.insert("psi_shape".into(), json!(result.psi));
    // The fields are moved into the row, not copied.
    let Value::Object(fields) = result.to_value() else {
        return;
    };
    for (key, value) in fields {
        match value {
            Value::Object(spec) if key == "spec" => flatten("spec", spec, row),
            _ if SKIPPED.contains(&key.as_str()) => {}
            Value::Object(inner) if FLATTENED.contains(&key.as_str()) => flatten(&key, inner, row),
            Value::Array(_) | Value::Object(_) => {}
            scalar => {
                row.insert(key, scalar);
            }
        }
    }
}

/// `obj`'s scalars under `prefix_key`, nested objects recursively.
fn flatten(prefix: &str, obj: Map<String, Value>, row: &mut Map<String, Value>) {
    for (key, value) in obj {
        let name = format!("{prefix}_{key}");
        match value {
            Value::Object(inner) => flatten(&name, inner, row),
            Value::Array(_) => {}
            scalar => {
                row.insert(name, scalar);
            }
        }
    }
}

/// A measured number, or null.
fn num(m: &Measured<f64>) -> Value {
    m.get().map_or(Value::Null, |v| json!(v))
}

/// `name`, `name_ci95_lo`, `name_ci95_hi` (and `name_stderr` with
/// `stderr`) of a tail fit.
fn tail_columns(out: &mut Vec<(String, Value)>, name: &str, t: &Measured<TailK>, stderr: bool) {
    let t = t.value();
    let end = |i: usize| t.map_or(Value::Null, |t| json!(t.ci95[i]));
    out.push((name.into(), t.map_or(Value::Null, |t| json!(t.k))));
    out.push((format!("{name}_ci95_lo"), end(0)));
    out.push((format!("{name}_ci95_hi"), end(1)));
    if stderr {
        let se = t.and_then(|t| t.stderr.get());
        out.push((
            format!("{name}_stderr"),
            se.map_or(Value::Null, |v| json!(v)),
        ));
    }
}

/// The Mueth fit's parameters as `{prefix}_a`, `{prefix}_a_se`, … (null
/// when there is no fit).
fn mueth_columns(out: &mut Vec<(String, Value)>, prefix: &str, s: &ForceStatistics) {
    let m = s.mueth.get();
    let field = |f: fn(&granular_physics::analysis::Mueth) -> f64| {
        m.as_ref().map_or(Value::Null, |m| json!(f(m)))
    };
    for (key, value) in [
        ("a", field(|m| m.a)),
        ("a_se", field(|m| m.a_se)),
        ("b", field(|m| m.b)),
        ("b_se", field(|m| m.b_se)),
        ("beta", field(|m| m.beta)),
        ("beta_se", field(|m| m.beta_se)),
    ] {
        out.push((format!("{prefix}_{key}"), value));
    }
}

/// The shape type's name, or null.
fn shape(s: &ForceStatistics) -> Value {
    s.shape_type.get().map_or(Value::Null, |t| json!(t.name()))
}

/// The analysis as the table's flat columns, each named explicitly.
pub fn analysis_columns(a: &Analysis) -> Vec<(String, Value)> {
    let mut out: Vec<(String, Value)> = Vec::new();
    let (c, p) = (&a.contacts.forces, &a.pairs.forces);
    let (upper, lower) = (&a.halves.upper, &a.halves.lower);
    // The element contacts: the paper's P(f).
    out.push(("n_force_contacts".into(), json!(c.n)));
    tail_columns(&mut out, "k", &c.tail, true);
    out.push(("k_mle".into(), num(&c.k_mle)));
    out.push(("shape_type".into(), shape(c)));
    out.push(("f_max".into(), num(&c.f_max)));
    mueth_columns(&mut out, "mueth", c);
    tail_columns(&mut out, "k_eq2", &a.contacts.k_eq2, false);
    // Particle pairs.
    out.push(("n_pair_contacts".into(), json!(p.n)));
    tail_columns(&mut out, "k_pairs", &p.tail, true);
    out.push(("shape_type_pairs".into(), shape(p)));
    mueth_columns(&mut out, "mueth_pairs", p);
    out.push((
        "elements_per_pair_mean".into(),
        num(&a.pairs.elements_per_pair_mean),
    ));
    out.push((
        "elements_per_pair_max".into(),
        json!(a.pairs.elements_per_pair_max),
    ));
    // The halves of the height.
    tail_columns(&mut out, "k_upper", &upper.tail, false);
    tail_columns(&mut out, "k_lower", &lower.tail, false);
    out.push(("n_upper_contacts".into(), json!(upper.n)));
    out.push(("n_lower_contacts".into(), json!(lower.n)));
    // Stress, RDF, structure.
    out.push(("i_max".into(), num(&a.stress.i_max)));
    out.push(("n_rdf_reference".into(), json!(a.rdf.n_reference)));
    let s = &a.structure;
    out.push(("packing_fraction".into(), num(&s.packing_fraction)));
    out.push(("coordination_number".into(), num(&s.coordination_number)));
    out.push(("rattler_fraction".into(), num(&s.rattler_fraction)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const DROP_STAR: &str =
        include_str!("../../../physics/tests/snapshots/result-drop-3d-star.json");
    const V1988239: &str = include_str!("../../../physics/tests/snapshots/result-v1988239-2d.json");

    #[test]
    fn result_fields_are_mapped_to_the_flat_names() {
        let r = RunResult::from_json(DROP_STAR).unwrap();
        let mut row = Map::new();
        add_result(&mut row, r.clone());
        assert_eq!(row["spec_psi"], 0.53);
        assert_eq!(row["spec_material_kn"], r.spec.material.kn);
        assert_eq!(row["psi_shape"], r.psi);
        assert_eq!(row["phase_steps_fill"], r.phase_steps.fill);
        assert!(row.contains_key("stage_seconds_contacts"));
        assert_eq!(row["k"], 1.0420103817471882);
        assert_eq!(row["k_ci95_lo"], 0.9531649992733149);
        assert_eq!(row["k_ci95_hi"], 1.1308557642210615);
        assert_eq!(row["k_stderr"], 0.04259201310086645);
        assert_eq!(row["k_pairs_ci95_hi"], 1.2301104150990168);
        assert_eq!(row["k_upper"], 0.6905117329423776);
        assert_eq!(row["n_pair_contacts"], 1998);
        assert_eq!(row["mueth_beta"], 1.0144203549350692);
        assert_eq!(row["shape_type"], "B");
        assert_eq!(row["fill"], "drop");
        for gone in ["pf_hist", "psi", "analysis", "notes", "warnings", "k_ci95"] {
            assert!(!row.contains_key(gone), "{gone}");
        }
        // A missing k: empty cells under the same names.
        let r = RunResult::from_json(V1988239).unwrap();
        let mut row = Map::new();
        add_result(&mut row, r);
        assert_eq!(row["k"], Value::Null);
        assert_eq!(row["k_ci95_lo"], Value::Null);
        assert_eq!(row["k_ci95_hi"], Value::Null);
        assert_eq!(row["k_mle"], 1.3928033027804265);
    }
}
