//! Reads of the queue: status of campaigns and runs, pending work, run
//! times for ETAs and deadlines, worker slots, Slurm jobs.

use sqlx::Row;
use sqlx::any::AnyRow;

use super::*;
use crate::eta::{RunLeft, estimate};
use crate::rates::{FinishedSample, Rates, describe};
use crate::run_eta::{RunRemainder, run_remainder};

impl Store {
    /// Whether any run (of the campaign, if given) is queued or running.
    pub async fn has_pending(&self, campaign: Option<&str>) -> Result<bool, StoreError> {
        let n: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM runs r JOIN campaigns c ON c.id = r.campaign_id
             WHERE r.state IN ('queued', 'running') AND ($1 IS NULL OR c.name = $1)",
        )
        .bind(campaign)
        .fetch_one(&self.pool())
        .await
        .in_store(self)?;
        Ok(n > 0)
    }

    /// Median wall time [s] of the finished runs (of the campaign, if
    /// given), or `None` before the first one finishes: what a worker
    /// expects its next run to take.
    pub async fn expected_run_seconds(
        &self,
        campaign: Option<&str>,
    ) -> Result<Option<f64>, StoreError> {
        let mut times: Vec<f64> = sqlx::query_scalar(
            "SELECT s.wall_time_s FROM results s JOIN runs r ON r.id = s.run_id
             JOIN campaigns c ON c.id = r.campaign_id
             WHERE s.wall_time_s IS NOT NULL AND ($1 IS NULL OR c.name = $1)",
        )
        .bind(campaign)
        .fetch_all(&self.pool())
        .await
        .in_store(self)?;
        if times.is_empty() {
            return Ok(None);
        }
        times.sort_by(f64::total_cmp);
        let m = times.len() / 2;
        Ok(Some(if times.len() % 2 == 1 {
            times[m]
        } else {
            0.5 * (times[m - 1] + times[m])
        }))
    }

    /// Runs at once (`--jobs`) of the workers that have not stopped and
    /// were heard from in the last five minutes (at `now`, Unix ms).
    pub async fn live_worker_slots(&self, now: i64) -> Result<usize, StoreError> {
        let n: Option<i64> = sqlx::query_scalar(
            "SELECT CAST(SUM(jobs) AS BIGINT) FROM workers WHERE stopped_at IS NULL AND last_heartbeat > $1",
        )
        .bind(now - 300_000)
        .fetch_one(&self.pool())
        .await
        .in_store(self)?;
        Ok(n.unwrap_or(0).max(0) as usize)
    }

    /// Names of all campaigns.
    pub async fn campaign_names(&self) -> Result<Vec<String>, StoreError> {
        sqlx::query_scalar("SELECT name FROM campaigns ORDER BY id")
            .fetch_all(&self.pool())
            .await
            .in_store(self)
    }

    pub(super) async fn campaign_id(&self, name: &str) -> Result<i64, StoreError> {
        let id: Option<i64> = sqlx::query_scalar("SELECT id FROM campaigns WHERE name = $1")
            .bind(name)
            .fetch_optional(&self.pool())
            .await
            .in_store(self)?;
        match id {
            Some(id) => Ok(id),
            None => Err(StoreError::UnknownCampaign {
                name: name.to_string(),
                db: self.db.clone(),
                known: self.campaign_names().await?,
            }),
        }
    }

    /// The campaign's threads per run.
    pub async fn threads_per_run(&self, name: &str) -> Result<usize, StoreError> {
        let id = self.campaign_id(name).await?;
        let t: i64 = sqlx::query_scalar("SELECT threads_per_run FROM campaigns WHERE id = $1")
            .bind(id)
            .fetch_one(&self.pool())
            .await
            .in_store(self)?;
        Ok(t.max(1) as usize)
    }

    /// The largest threads per run among the campaigns that have runs
    /// queued or running (`None` when none has): how many runs at once fit
    /// on a machine, for a worker not told.
    pub async fn widest_waiting_threads_per_run(&self) -> Result<Option<usize>, StoreError> {
        let t: Option<i64> = sqlx::query_scalar(
            "SELECT MAX(c.threads_per_run) FROM campaigns c WHERE EXISTS (
                 SELECT 1 FROM runs r WHERE r.campaign_id = c.id AND r.state IN ('queued', 'running'))",
        )
        .fetch_one(&self.pool())
        .await
        .in_store(self)?;
        Ok(t.map(|t| t.max(1) as usize))
    }

    /// The runs of campaign `name` as `status` shows them, in queue order.
    pub async fn campaign_runs(&self, name: &str) -> Result<Vec<RunStatus>, StoreError> {
        Ok(self
            .status(Some(name))
            .await?
            .into_iter()
            .next()
            .map(|c| c.runs)
            .unwrap_or_default())
    }

    /// Status of one campaign or of all, with the rates of [`Store::rates`].
    pub async fn status(&self, name: Option<&str>) -> Result<Vec<CampaignStatus>, StoreError> {
        let rates = self.rates().await?;
        self.status_with(name, &rates).await
    }

    /// The rates a plan or ETA made here uses: this database's finished
    /// runs on this host, this host's calibration, the built-in rates
    /// ([`crate::rates`]).
    pub async fn rates(&self) -> Result<Rates, StoreError> {
        let host = crate::worker::this_host();
        Ok(Rates {
            finished: self.finished_samples(&host).await?,
            calibration: crate::calibration::load(Some(&self.db), &host),
            host,
        })
    }

    /// A rate sample of each done run whose finished attempt ran on `host`.
    pub async fn finished_samples(&self, host: &str) -> Result<Vec<FinishedSample>, StoreError> {
        let rows: Vec<(String, Option<i64>)> = sqlx::query_as(
            "SELECT s.result_json, a.ended_at FROM results s JOIN runs r ON r.id = s.run_id
             JOIN attempts a ON a.id = (SELECT MAX(b.id) FROM attempts b WHERE b.run_id = r.id AND b.outcome = 'done')
             WHERE r.state = 'done' AND a.host = $1 ORDER BY r.id",
        )
        .bind(host)
        .fetch_all(&self.pool())
        .await
        .in_store(self)?;
        Ok(rows
            .iter()
            .filter_map(|(json, ended)| {
                FinishedSample::of(&RunResult::from_json(json).ok()?, ended.unwrap_or(0))
            })
            .collect())
    }

    /// Status of one campaign or of all, the ETAs from `rates`.
    pub async fn status_with(
        &self,
        name: Option<&str>,
        rates: &Rates,
    ) -> Result<Vec<CampaignStatus>, StoreError> {
        let names = match name {
            Some(n) => {
                self.campaign_id(n).await?;
                vec![n.to_string()]
            }
            None => self.campaign_names().await?,
        };
        let now = now_ms();
        let mut out = Vec::new();
        for name in names {
            // Host and Slurm task come from the run's latest attempt: one
            // grouping of the attempts, not a subquery per run, which
            // PostgreSQL plans as a scan of all attempts per run until it
            // has statistics (24 s for 10,000 runs right after they were
            // queued and finished).
            let rows = sqlx::query(
                "SELECT r.id, r.run_key, r.domain, r.shape, r.psi, r.seed, r.state, r.attempts, r.max_attempts,
                        r.phase, r.fraction, r.sim_time_s, r.started_at, r.lease_owner, r.last_error,
                        r.spec_json, r.progress_json, c.threads_per_run, a.host, w.slurm_job
                 FROM runs r JOIN campaigns c ON c.id = r.campaign_id
                 LEFT JOIN (SELECT run_id, MAX(id) AS id FROM attempts GROUP BY run_id) latest
                        ON latest.run_id = r.id
                 LEFT JOIN attempts a ON a.id = latest.id
                 LEFT JOIN workers w ON w.id = a.worker_id
                 WHERE c.name = $1 ORDER BY r.id",
            )
            .bind(&name)
            .fetch_all(&self.pool())
            .await
            .in_store(self)?;
            let threads = queued_threads(&rows);
            let mut runs: Vec<RunStatus> = Vec::with_capacity(rows.len());
            let mut left: Vec<RunLeft> = Vec::new();
            for row in &rows {
                let mut run = run_status(row).map_err(|why| self.refused(why))?;
                if matches!(run.state, RunState::Queued | RunState::Running) {
                    let seconds = remainder_of(row, run.state, threads, rates).map(|r| r.eta_s);
                    if run.state == RunState::Running {
                        run.eta_s = seconds;
                    }
                    left.push(RunLeft {
                        running: run.state == RunState::Running,
                        seconds,
                    });
                }
                runs.push(run);
            }
            let count = |s: RunState| runs.iter().filter(|r| r.state == s).count();
            let slurm_jobs = self.slurm_jobs(&name).await?;
            let slots = if left.is_empty() {
                0
            } else {
                self.live_worker_slots(now).await?
            };
            let eta = estimate(&left, slots, &rates_in_words(&runs, threads, rates));
            out.push(CampaignStatus {
                eta_s: eta.eta_s,
                eta_basis: eta.basis,
                total: runs.len(),
                queued: count(RunState::Queued),
                running: count(RunState::Running),
                done: count(RunState::Done),
                failed: count(RunState::Failed),
                cancelled: count(RunState::Cancelled),
                name,
                runs,
                slurm_jobs,
            });
        }
        Ok(out)
    }

    /// The Slurm job arrays submitted for a campaign, oldest first.
    pub async fn slurm_jobs(&self, campaign: &str) -> Result<Vec<SlurmJob>, StoreError> {
        let rows = sqlx::query(
            "SELECT j.job_id, j.workers, j.time_limit_s, j.partition, j.account, j.submitted_at
             FROM slurm_jobs j JOIN campaigns c ON c.id = j.campaign_id WHERE c.name = $1 ORDER BY j.id",
        )
        .bind(campaign)
        .fetch_all(&self.pool())
        .await
        .in_store(self)?;
        Ok(rows
            .iter()
            .map(|r| SlurmJob {
                job_id: r.get("job_id"),
                workers: r.get("workers"),
                time_limit_s: r.get("time_limit_s"),
                partition: r.get("partition"),
                account: r.get("account"),
                submitted_at: r.get("submitted_at"),
                tasks: None,
            })
            .collect())
    }
}

/// A running run's stored progress, if it reads.
fn progress_of(r: &AnyRow) -> Option<RunProgress> {
    r.get::<Option<String>, _>("progress_json")
        .and_then(|p| serde_json::from_str(&p).ok())
}

/// Threads per run the queued runs will have: those the running runs
/// report (a worker's `--threads-per-run` overrides the campaign's, and the
/// workers running now are the best guess of those to come; the most
/// common count, the larger on a tie), else the campaign's
/// `threads_per_run`.
fn queued_threads(rows: &[AnyRow]) -> usize {
    let mut counts = std::collections::BTreeMap::<usize, usize>::new();
    for r in rows {
        if r.get::<String, _>("state") == "running"
            && let Some(t) = progress_of(r).and_then(|p| p.threads)
        {
            *counts.entry(t.max(1)).or_default() += 1;
        }
    }
    match counts.into_iter().max_by_key(|&(threads, n)| (n, threads)) {
        Some((threads, _)) => threads,
        None => rows
            .first()
            .map_or(1, |r| r.get::<i64, _>("threads_per_run").max(1) as usize),
    }
}

/// What is left of a queued or running run's row: its spec planned, its
/// stored progress (running runs, whose own thread count it carries;
/// queued runs take `threads`) — `None` where the spec does not read or
/// plan.
fn remainder_of(
    r: &AnyRow,
    state: RunState,
    threads: usize,
    rates: &Rates,
) -> Option<RunRemainder> {
    let spec: RunSpec = serde_json::from_str(&r.get::<String, _>("spec_json")).ok()?;
    let progress = match state {
        RunState::Running => progress_of(r),
        _ => None,
    };
    run_remainder(&spec, threads, progress.as_ref(), rates)
}

/// The rates the campaign's runs' shapes take, in words.
fn rates_in_words(runs: &[RunStatus], threads: usize, rates: &Rates) -> String {
    let mut shapes: Vec<ShapeKind> = runs
        .iter()
        .filter(|r| matches!(r.state, RunState::Queued | RunState::Running))
        .map(|r| r.shape)
        .collect();
    shapes.sort_by_key(|s| s.name());
    shapes.dedup();
    let used: Vec<_> = shapes.into_iter().map(|s| rates.rate(s, threads)).collect();
    describe(&used)
}

/// A run's row, or why its domain, shape or state does not read (a
/// database edited by hand or written by another version).
fn run_status(r: &AnyRow) -> Result<RunStatus, String> {
    let fraction: Option<f64> = r.get("fraction");
    let id: i64 = r.get("id");
    let state: String = r.get("state");
    let state = RunState::parse(&state)
        .ok_or_else(|| format!("run {id} has the unknown state '{state}'"))?;
    let domain: String = r.get("domain");
    let domain: Domain = domain.parse().map_err(|e| format!("run {id}: {e}"))?;
    let shape: String = r.get("shape");
    let shape: ShapeKind = shape.parse().map_err(|e| format!("run {id}: {e}"))?;
    Ok(RunStatus {
        id,
        run_key: r.get("run_key"),
        domain,
        shape,
        psi: r.get("psi"),
        seed: r.get("seed"),
        state,
        attempts: r.get("attempts"),
        max_attempts: r.get("max_attempts"),
        phase: r.get("phase"),
        fraction,
        sim_time_s: r.get("sim_time_s"),
        // Set by the caller, from the plan's model of the run.
        eta_s: None,
        lease_owner: r.get("lease_owner"),
        host: r.get("host"),
        slurm_job: r.get("slurm_job"),
        last_error: r.get("last_error"),
    })
}
