//! Every result a run can produce is stored and read back, on SQLite and
//! PostgreSQL: results whose optional fields are each missing, NaN or
//! infinite, stored one after another on the same connections, between
//! results that have every field. PostgreSQL refused a result whose k was
//! defined after one whose k was not ("incorrect binary data format in
//! bind parameter 6": see `nullable_floats`), and a heartbeat with
//! progress after one without. On PostgreSQL when
//! `CAMPAIGN_TEST_POSTGRES_URL` names a server (required when
//! `CAMPAIGN_REQUIRE_POSTGRES` is set).

use std::path::Path;

use super::scratch_db::{on_scratch_postgres, on_scratch_sqlite};
use super::{DbLocation, Store, WorkerIdentity};
use crate::queue::Outcome;
use crate::spec::parse_campaign;
use granular_physics::analysis::{Measured, TailK};
use granular_physics::run::progress::RunProgress;
use granular_physics::run::result::RunResult;

#[tokio::test]
async fn results_with_missing_and_non_finite_fields_are_stored_on_sqlite() {
    on_scratch_sqlite(
        "results",
        |db| async move { every_result_is_stored(&db).await },
    )
    .await;
}

#[tokio::test]
async fn results_with_missing_and_non_finite_fields_are_stored_on_postgres() {
    on_scratch_postgres(
        "results",
        |db| async move { every_result_is_stored(&db).await },
    )
    .await;
}

/// The optional fields of a result that the results table has columns for.
const OPTIONAL: [&str; 6] = [
    "packing_fraction",
    "coordination_number",
    "k",
    "k_ci95",
    "k_mle",
    "shape_type",
];

/// `base` with `field` set to `value` (`None`: missing; a float: that
/// value, non-finite ones included).
fn with(base: &RunResult, field: &str, value: Option<f64>) -> RunResult {
    let mut r = base.clone();
    let a = &mut r.analysis;
    // A value set by hand (non-finite ones included), or missing.
    let measured = |v: Option<f64>| match v {
        Some(v) => Measured::Value(v),
        None => Measured::missing("not measured"),
    };
    let c = &mut a.contacts.forces;
    match field {
        "packing_fraction" => a.structure.packing_fraction = measured(value),
        "coordination_number" => a.structure.coordination_number = measured(value),
        "k" => {
            c.tail = match (value, c.tail.value()) {
                (Some(k), Some(t)) => Measured::Value(TailK { k, ..t.clone() }),
                _ => Measured::missing("not measured"),
            }
        }
        "k_ci95" => {
            c.tail = match (value, c.tail.value()) {
                (Some(v), Some(t)) => Measured::Value(TailK {
                    ci95: [v, v],
                    ..t.clone()
                }),
                _ => Measured::missing("not measured"),
            }
        }
        "k_mle" => c.k_mle = measured(value),
        "shape_type" => {
            c.shape_type = match value {
                Some(_) => Measured::Value(granular_physics::analysis::ShapeType::B),
                None => Measured::missing("not measured"),
            }
        }
        _ => unreachable!("{field}"),
    }
    r
}

/// A complete result (every optional field present), then for each field
/// and each of missing, NaN, +∞ and −∞ a result with it so, each followed
/// by a complete one: stored in turn (one connection), all must come back
/// as their `result.json` reads (JSON writes non-finite numbers as null),
/// the typed columns NULL where the value is missing or not finite.
async fn every_result_is_stored(db: &DbLocation) {
    let text = include_str!("../../../physics/tests/snapshots/result-v1988239-2d.json");
    let mut full = RunResult::from_json(text).unwrap();
    let a = &mut full.analysis;
    a.structure.packing_fraction = Measured::Value(0.61);
    a.structure.coordination_number = Measured::Value(3.9);
    a.contacts.forces.tail = Measured::Value(TailK {
        k: 0.9,
        ci95: [0.85, 0.94],
        stderr: Measured::Value(0.023),
    });
    a.contacts.forces.k_mle = Measured::Value(0.88);
    a.contacts.forces.shape_type = Measured::Value(granular_physics::analysis::ShapeType::A);
    let mut results = vec![full.clone()];
    for field in OPTIONAL {
        for value in [
            None,
            Some(f64::NAN),
            Some(f64::INFINITY),
            Some(f64::NEG_INFINITY),
        ] {
            results.push(with(&full, field, value));
            results.push(full.clone());
        }
    }
    let campaign = parse_campaign(
        &format!(
            "name = \"results\"\nseeds = {}\n[defaults]\nn = 3\n[[domain]]\ndomain = \"2d\"\nshape = \"sphere\"\npsi = [1.0]\n",
            results.len()
        ),
        Path::new("results.toml"),
    )
    .unwrap();
    let store = Store::open_for_writing(db).await.unwrap();
    store.submit(&campaign, "results").await.unwrap();
    let worker = WorkerIdentity {
        id: "w".into(),
        host: "h".into(),
        pid: 1,
        slurm_job: None,
    };
    let mut claimed = store.claim(&worker, 1000, 60_000, None).await.unwrap();
    // PostgreSQL returns the claimed rows in no particular order; results
    // come back in queue (id) order.
    claimed.sort_by_key(|c| c.id);
    assert_eq!(claimed.len(), results.len());
    let progress: RunProgress = serde_json::from_str(
        r#"{"phase": "compress", "fraction": 0.5, "sim_time_s": 0.25, "step": 10}"#,
    )
    .unwrap();
    for (k, (c, r)) in claimed.iter().zip(&results).enumerate() {
        // Heartbeats without progress, then with: the same mix of NULL and
        // present floats.
        let p = (k % 2 == 1).then_some(&progress);
        assert!(
            store
                .heartbeat(c.id, &c.lease_token, 60_000, p)
                .await
                .unwrap()
        );
        let stored = store
            .finish(c.id, &c.lease_token, &Outcome::Done, Some(r), 0)
            .await;
        assert!(
            matches!(stored, Ok(true)),
            "result {k} ({}): {stored:?}",
            describe(r)
        );
    }
    let back = store.results("results").await.unwrap();
    assert_eq!(back.len(), results.len());
    for (k, (b, r)) in back.iter().zip(&results).enumerate() {
        // As its result.json would read: a measured quantity holding a
        // non-finite number is written as missing (so every result reads
        // back); were a file not to read as a result, the stored row
        // would say so too, and keep the text.
        match RunResult::from_json(&r.to_value().to_string()) {
            Ok(expected) => assert_eq!(
                b.result.as_ref(),
                Ok(&expected),
                "result {k} ({})",
                describe(r)
            ),
            Err(_) => assert!(b.result.is_err(), "result {k} ({})", describe(r)),
        }
    }
    // The typed columns hold the finite values only.
    let rows: Vec<TypedColumns> = sqlx::query_as(
        "SELECT s.packing_fraction, s.coordination_number, s.k, s.k_ci_low, s.k_mle
             FROM results s JOIN runs r ON r.id = s.run_id ORDER BY r.id",
    )
    .fetch_all(&store.pool())
    .await
    .unwrap();
    for (row, r) in rows.iter().zip(&results) {
        let a = &r.analysis;
        let c = &a.contacts.forces;
        let finite = |x: Option<f64>| x.filter(|v| v.is_finite());
        assert_eq!(
            *row,
            (
                finite(a.structure.packing_fraction.get()),
                finite(a.structure.coordination_number.get()),
                finite(c.k()),
                finite(c.k_ci95().map(|c| c[0])),
                finite(c.k_mle.get())
            ),
            "{}",
            describe(r)
        );
    }
    store.close().await;
}

/// packing_fraction, coordination_number, k, k_ci_low, k_mle of a row.
type TypedColumns = (
    Option<f64>,
    Option<f64>,
    Option<f64>,
    Option<f64>,
    Option<f64>,
);

/// The optional fields of a result, for messages.
fn describe(r: &RunResult) -> String {
    let a = &r.analysis;
    let c = &a.contacts.forces;
    format!(
        "packing_fraction {:?}, coordination_number {:?}, k {:?}, k_mle {:?}, shape_type {:?}",
        a.structure.packing_fraction,
        a.structure.coordination_number,
        c.tail,
        c.k_mle,
        c.shape_type
    )
}
