use super::*;
use crate::analysis::ShapeType;
use crate::run::schema1::NOT_RECORDED;

const V1988239: &str = include_str!("../../../tests/snapshots/result-v1988239-2d.json");
const DROP_STAR: &str = include_str!("../../../tests/snapshots/result-drop-3d-star.json");

/// A result.json written by the version before the pour fill (commit
/// 1988239, a tiny 2D lattice run) still reads: the fields it lacks take
/// the values that version had (lattice fill, first-reach measurement).
#[test]
fn a_result_of_the_previous_version_reads_with_its_protocol() {
    let r = RunResult::from_json(V1988239).unwrap();
    assert_eq!(r.schema_version, SCHEMA_VERSION);
    assert_eq!(r.fill, Fill::Lattice);
    assert_eq!(r.measure_state, MeasureState::FirstReach);
    assert_eq!(r.n_particles, 16);
    assert_eq!(r.max_impact_speed_m_s, None);
    assert!(r.final_state_hash.starts_with("dad58a0d675094f7"));
    // And it writes back with every run field it had; the analysis fields
    // move into their groups.
    let again = r.to_value();
    let old: serde_json::Value = serde_json::from_str(V1988239).unwrap();
    let moved = analysis_keys();
    for (key, value) in old.as_object().unwrap() {
        if key == "spec" || moved.contains(&key.as_str()) {
            continue; // the spec gains the new fields, resolved
        }
        assert_eq!(&again[key], value, "{key}");
    }
    for key in moved {
        assert!(again.get(key).is_none(), "{key} stays at the top level");
    }
    assert_eq!(again["schema_version"], 2);
}

/// The schema-1 analysis fields (those the conversion moves).
fn analysis_keys() -> Vec<&'static str> {
    vec![
        "pf_hist",
        "pf_wall_hist",
        "pi_hist",
        "k",
        "k_ci95",
        "k_stderr",
        "k_mle",
        "mueth",
        "shape_type",
        "rdf",
        "rdf_peaks_over_l",
        "n_rdf_reference",
        "packing_fraction",
        "coordination_number",
        "rattler_fraction",
        "f_max",
        "i_max",
        "n_force_contacts",
        "notes",
    ]
}

/// The schema-1 snapshot of the tiny 2D run converts: k missing with the
/// note of schema 1 as its reason, the fields it had as values, the
/// fields it did not know as not recorded.
#[test]
fn schema_1_of_the_2d_run_converts_with_its_reasons() {
    let r = RunResult::from_json(V1988239).unwrap();
    let a = &r.analysis;
    let c = &a.contacts.forces;
    let no_tail = "only 0 tail bins (f > 1) with at least 5 counts (need 5)";
    assert_eq!(c.tail.reason(), Some(no_tail));
    assert_eq!(c.k(), None);
    assert_eq!(c.k_mle.get(), Some(1.3928033027804265));
    assert_eq!(c.n, 20);
    let hist = c.hist.value().unwrap();
    assert_eq!(
        hist.counts[..14],
        [5, 3, 1, 0, 1, 4, 0, 1, 0, 2, 0, 1, 1, 1]
    );
    assert_eq!(hist.total, 20);
    assert_eq!(c.mueth.value().unwrap().beta, 0.55696749188621);
    assert_eq!(c.shape_type.get(), Some(ShapeType::B));
    assert_eq!(a.structure.packing_fraction.get(), Some(0.6118812862365163));
    assert_eq!(a.stress.pi_hist.value().unwrap().total, 16);
    let rdf_why = "no particle is 10.000 L from the side walls, bottom and top (of 16 particles)";
    assert_eq!(a.rdf.curve.reason(), Some(rdf_why));
    assert_eq!(a.rdf.peaks.len(), 3);
    assert!(a.rdf.peaks.iter().all(|p| p.reason() == Some(rdf_why)));
    // Fields that version did not have.
    assert_eq!(a.pairs.forces.tail.reason(), Some(NOT_RECORDED));
    assert_eq!(a.pairs.forces.hist.reason(), Some(NOT_RECORDED));
    assert_eq!(a.pairs.forces.n, 0);
    assert_eq!(a.halves.upper.tail.reason(), Some(NOT_RECORDED));
    assert!(a.contacts.k_window.iter().all(|w| !w.tail.is_value()));
    assert_eq!(r.warnings, RunWarnings::default());
    // Written as schema 2, it reads back the same.
    let back = RunResult::from_json(&r.to_value().to_string()).unwrap();
    assert_eq!(back, r);
}

/// The schema-1 snapshot of a 3D drop run of stars (with pairs, halves,
/// windows and k_eq2) converts value for value.
#[test]
fn schema_1_of_the_3d_drop_converts_value_for_value() {
    let r = RunResult::from_json(DROP_STAR).unwrap();
    let a = &r.analysis;
    let c = &a.contacts.forces;
    let tail = c.tail.value().unwrap();
    assert_eq!(tail.k, 1.0420103817471882);
    assert_eq!(tail.ci95, [0.9531649992733149, 1.1308557642210615]);
    assert_eq!(tail.stderr.get(), Some(0.04259201310086645));
    assert_eq!(c.k_mle.get(), Some(0.8919968831359315));
    assert_eq!(c.n, 2798);
    let hist = c.hist.value().unwrap();
    assert_eq!(hist.counts[..6], [661, 342, 327, 274, 217, 169]);
    assert_eq!(hist.total, 2798);
    let eq2 = a.contacts.k_eq2.value().unwrap();
    assert_eq!(eq2.k, 1.0627885639218158);
    assert_eq!(eq2.ci95, [1.0009567733581257, 1.1246203544855058]);
    assert_eq!(eq2.stderr.reason(), Some(NOT_RECORDED));
    let windows: Vec<(f64, Option<f64>)> = a
        .contacts
        .k_window
        .iter()
        .map(|w| (w.f_min, w.tail.value().map(|t| t.k)))
        .collect();
    assert_eq!(
        windows,
        [
            (1.0, Some(1.0420103817471882)),
            (1.5, Some(0.9835906912017194)),
            (2.0, Some(0.8865031441860673))
        ]
    );
    let p = &a.pairs.forces;
    assert_eq!(p.k(), Some(1.1166971412231539));
    assert_eq!(p.k_ci95(), Some([1.003283867347291, 1.2301104150990168]));
    assert_eq!(p.k_stderr(), Some(0.05320945743807404));
    assert_eq!(p.n, 1998);
    assert_eq!(
        p.hist.value().unwrap().counts[..5],
        [489, 249, 206, 198, 157]
    );
    assert_eq!(p.k_mle.reason(), Some(NOT_RECORDED));
    let h = &a.halves;
    assert_eq!(h.upper.k(), Some(0.6905117329423776));
    assert_eq!(
        h.upper.k_ci95(),
        Some([0.5336560486572273, 0.8473674172275278])
    );
    assert_eq!(h.lower.k(), Some(1.1577147781275834));
    assert_eq!((h.upper.n, h.lower.n), (1187, 1611));
    assert!(h.has_gradient());
    assert_eq!(a.wall_hist.value().unwrap().total, 276);
    let rdf_why = "no particle is 10.000 L from bottom and top and 3.000 L from the cylinder wall (of 700 particles)";
    assert_eq!(a.rdf.curve.reason(), Some(rdf_why));
    assert!(a.rdf.peaks_over_l().is_empty());
    assert!(
        r.warnings
            .below_height_rule
            .as_deref()
            .unwrap()
            .starts_with("the compressed packing is 0.808 widths high")
    );
    assert_eq!(r.warnings.measured_at_cap, None);
    let back = RunResult::from_json(&r.to_value().to_string()).unwrap();
    assert_eq!(back, r);
}

/// A schema-1 interval with a null end (a NaN that serde_json wrote as
/// null) no longer makes the file unreadable: k is missing, saying why.
#[test]
fn a_null_in_a_schema_1_interval_reads_as_missing() {
    let mut v: serde_json::Value = serde_json::from_str(DROP_STAR).unwrap();
    v["k_ci95"] = serde_json::json!([null, 1.1]);
    let r: RunResult = serde_json::from_value(v).unwrap();
    assert_eq!(
        r.analysis.contacts.forces.tail.reason(),
        Some(crate::analysis::measured::NON_FINITE)
    );
}

/// A schema later than this build's is refused with its number.
#[test]
fn a_later_schema_is_refused() {
    let mut v = RunResult::from_json(DROP_STAR).unwrap().to_value();
    v["schema_version"] = serde_json::json!(3);
    let err = RunResult::from_json(&v.to_string()).unwrap_err();
    assert!(err.to_string().contains("schema_version 3"), "{err}");
}
