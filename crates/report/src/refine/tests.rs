//! A refinement round through the store, without any simulation: a
//! campaign whose runs are finished with synthetic results of a known
//! k(Ψ), then a round proposed (writing nothing), recorded and read back,
//! the campaign file submitted again, and the report's view of the round.
//! On SQLite always; on PostgreSQL when `CAMPAIGN_TEST_POSTGRES_URL` names
//! a server (required when `CAMPAIGN_REQUIRE_POSTGRES` is set, as in CI).

use std::path::Path;

use serde_json::{Value, json};

use super::*;
use crate::build_refined_report;
use crate::fits::hinge;
use granular_physics::run::result::RunResult;
use granular_queue::queue::Outcome;
use granular_queue::store::scratch_db::{on_scratch_postgres, on_scratch_sqlite};
use granular_queue::store::{DbLocation, WorkerIdentity};

/// The paper's stars in 2D clothing: k = 1.38 above Ψ_crit = 0.70, falling
/// to 0.87 at 0.42; a fixed ±0.03 by seed keeps the fit's interval open.
fn k_of(psi: f64, seed: u64) -> f64 {
    hinge(psi, 0.70, 1.38, 0.51 / 0.28) + 0.03 * [-1.0, 0.0, 1.0][(seed as usize - 1) % 3]
}

const CAMPAIGN: &str = "name = \"refine\"\nseeds = 3\n[defaults]\nn = 16\nwidth_over_length = 3.0\n\
[[domain]]\ndomain = \"2d\"\nshape = \"cross\"\npsi = [0.995, 0.86, 0.754, 0.702, 0.619, 0.53, 0.473]\n";

/// A complete `result.json` of a tiny 2D run (an earlier version's), with
/// the spec, Ψ, seed and k of the run overwritten.
fn synthetic_result(spec: &granular_physics::run::spec::RunSpec, k: f64) -> RunResult {
    let mut v: Value = serde_json::from_str(include_str!(
        "../../../physics/tests/snapshots/result-v1988239-2d.json"
    ))
    .unwrap();
    v["spec"] = serde_json::to_value(spec).unwrap();
    v["psi"] = json!(spec.psi);
    v["seed"] = json!(spec.seed);
    v["k"] = json!(k);
    v["k_ci95"] = json!([k - 0.04, k + 0.04]);
    v["k_stderr"] = json!(0.02);
    serde_json::from_value(v).unwrap()
}

/// Claim every queued run and finish it with its synthetic result.
async fn finish_all(store: &Store) {
    let worker = WorkerIdentity {
        id: "w".into(),
        host: "h".into(),
        pid: 1,
        slurm_job: None,
    };
    for claimed in store.claim(&worker, 1000, 60_000, None).await.unwrap() {
        let result = synthetic_result(&claimed.spec, k_of(claimed.spec.psi, claimed.spec.seed));
        let stored = store
            .finish(
                claimed.id,
                &claimed.lease_token,
                &Outcome::Done,
                Some(&result),
                1000,
            )
            .await
            .unwrap();
        assert!(stored);
    }
}

async fn run_count(store: &Store) -> usize {
    store.status(Some("refine")).await.unwrap()[0].runs.len()
}

async fn round_trip(db: &DbLocation) {
    let campaign = parse_campaign(CAMPAIGN, Path::new("refine.toml")).unwrap();
    let store = Store::open_for_writing(db).await.unwrap();
    store.submit(&campaign, "refine").await.unwrap();
    finish_all(&store).await;
    let (domain, shape) = (Domain::TwoD, ShapeKind::Cross);

    let before = standing(&store, "refine", domain, shape).await.unwrap();
    let ci = before.ci95.expect("the synthetic k(Ψ) has a fitted Ψ_crit");
    assert!(ci[0] <= 0.70 && 0.70 <= ci[1], "{ci:?}");

    // Proposing writes nothing.
    let rows = run_count(&store).await;
    let proposal = propose(&store, "refine", domain, shape, RefineTarget::PsiCrit, 3, 1)
        .await
        .unwrap();
    assert_eq!(run_count(&store).await, rows);
    assert!(store.refine_rounds("refine").await.unwrap().is_empty());
    assert_eq!(proposal.runs.len(), 3);
    for (run, pick) in proposal.runs.iter().zip(&proposal.record.picks) {
        assert!(
            pick.psi >= ci[0] - 1e-3 && pick.psi <= ci[1] + 1e-3,
            "{pick:?}"
        );
        assert!(pick.planned_hours > 0.0, "{pick:?}");
        // The block's settings, the new Ψ, the key its spec implies.
        assert_eq!(run.spec.psi, pick.psi);
        assert_eq!(run.spec.width_over_length, Some(3.0));
        assert_eq!(run.key, run_key(&run.spec));
        assert_eq!(run.key, pick.run_key);
    }
    // Seeds never repeat a run of the campaign at the same Ψ.
    let mut seen: Vec<(u64, u64)> = campaign
        .runs
        .iter()
        .map(|r| ((r.spec.psi * 1e6).round() as u64, r.spec.seed))
        .collect();
    for r in &proposal.runs {
        let id = ((r.spec.psi * 1e6).round() as u64, r.spec.seed);
        assert!(!seen.contains(&id), "{id:?} repeats a run");
        seen.push(id);
    }

    let round = record(&store, "refine", &proposal).await.unwrap();
    assert_eq!(round, 1);
    let refined = store.refined_run_keys("refine").await.unwrap();
    assert_eq!(refined.len(), 3);
    assert!(refined.iter().all(|(_, r)| *r == 1));
    let rounds = store.refine_rounds("refine").await.unwrap();
    assert_eq!(rounds.len(), 1);
    assert_eq!(rounds[0].record, proposal.record);
    assert_eq!((rounds[0].domain, rounds[0].shape), (domain, shape));
    assert_eq!(rounds[0].target, "psi-crit");

    // The campaign file, which does not list the refined runs, is still
    // the campaign's: submitting it again adds nothing and refuses nothing.
    let again = store.submit(&campaign, "refine").await.unwrap();
    assert_eq!(
        (again.added, again.already_present),
        (0, campaign.runs.len())
    );

    // Recording the same runs twice is refused whole.
    assert!(record(&store, "refine", &proposal).await.is_err());
    assert_eq!(store.refine_rounds("refine").await.unwrap().len(), 1);
    assert_eq!(run_count(&store).await, rows + 3);

    // Once the round's runs are done the report counts them and refits.
    finish_all(&store).await;
    let results = store.results("refine").await.unwrap();
    let runs = store.status(Some("refine")).await.unwrap().remove(0).runs;
    let report = build_refined_report("refine", &results, &runs, &rounds);
    assert_eq!(report.refine_rounds.len(), 1);
    let summary = &report.refine_rounds[0];
    assert_eq!((summary.runs, summary.finished), (3, 3));
    assert_eq!(summary.ci95_before, Some(ci));
    let after = summary.ci95_after.expect("refitted after the round");
    assert!(
        after[1] - after[0] <= ci[1] - ci[0] + 1e-9,
        "{after:?} vs {ci:?}"
    );
    let refined: usize = report.domains[0]
        .points
        .iter()
        .map(|p| p.refined_runs)
        .sum();
    assert_eq!(refined, 3);
    store.close().await;
}

#[tokio::test]
async fn a_refinement_round_is_proposed_recorded_and_reported_on_sqlite() {
    on_scratch_sqlite("refine", |db| async move { round_trip(&db).await }).await;
}

#[tokio::test]
async fn a_refinement_round_is_proposed_recorded_and_reported_on_postgres() {
    on_scratch_postgres("refine", |db| async move { round_trip(&db).await }).await;
}
