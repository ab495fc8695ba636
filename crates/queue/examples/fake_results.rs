//! Fake results for benchmarks of large campaigns: every queued run of a
//! campaign is claimed and finished through the store's own API
//! ([`Store::claim`], [`Store::finish`]), each with a copy of a small
//! stored 2D result (crates/physics/tests/snapshots/result-v1988239-2d.json) given the
//! run's spec, Ψ and seed and a made-up k. Nothing is simulated: for
//! timing `status`, `results` and `report` (scripts/bench-large-campaign.sh),
//! never for physics.
//!
//! `cargo run --release --example fake_results -- DB CAMPAIGN`

use granular_physics::analysis::{Measured, TailK};
use granular_physics::run::result::RunResult;
use granular_queue::queue::Outcome;
use granular_queue::store::{DbLocation, Store, WorkerIdentity};

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let [_, db, campaign] = args.as_slice() else {
        anyhow::bail!("usage: fake_results DB CAMPAIGN (a SQLite file or postgres:// URL)");
    };
    let db: DbLocation = db.parse().map_err(anyhow::Error::msg)?;
    let store = Store::open_existing(&db).await?;
    let template = RunResult::from_json(include_str!(
        "../../physics/tests/snapshots/result-v1988239-2d.json"
    ))?;
    let worker = WorkerIdentity {
        id: format!("fake-results-{}", std::process::id()),
        host: "fake".into(),
        pid: std::process::id(),
        slurm_job: None,
    };
    let mut finished = 0;
    loop {
        let claimed = store.claim(&worker, 500, 3_600_000, Some(campaign)).await?;
        if claimed.is_empty() {
            break;
        }
        for c in &claimed {
            let mut r = template.clone();
            r.spec = c.spec.resolved();
            r.domain = c.spec.domain;
            r.psi = c.spec.psi;
            r.seed = c.spec.seed;
            // A k falling with Ψ, spread by seed; every tenth undefined.
            let spread = (c.spec.seed % 7) as f64 * 0.01;
            let k = 2.0 - c.spec.psi + spread;
            r.analysis.contacts.forces.tail = if c.spec.seed % 10 != 0 {
                Measured::Value(TailK {
                    k,
                    ci95: [k - 0.1, k + 0.1],
                    stderr: Measured::Value(0.05),
                })
            } else {
                Measured::missing("every tenth fake run has no k")
            };
            store
                .finish(c.id, &c.lease_token, &Outcome::Done, Some(&r), 0)
                .await?;
            finished += 1;
        }
    }
    store.close().await;
    eprintln!("{finished} fake results stored in campaign '{campaign}' of {db}");
    Ok(())
}
