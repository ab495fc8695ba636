//! `campaign status`: progress of campaigns as tables or JSON, with the
//! `--domain`, `--psi` and `--state` filters and `--watch`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use serde_json::json;

use super::queue::{DbArgs, named, runtime, store_error};
use super::{quiet, usage};
use crate::campaign::layout::run_dir;
use crate::campaign::queue::RunState;
use crate::campaign::store::{CampaignStatus, Store};
use crate::run::result::RunResult;
use crate::run::spec::Domain;

#[derive(Debug, Args)]
pub struct StatusArgs {
    /// Campaign (all if absent).
    pub name: Option<String>,
    #[command(flatten)]
    pub db: DbArgs,
    /// One JSON object instead of tables (with --watch, one per refresh,
    /// a line each, with its time `now_ms`, Unix ms).
    #[arg(long)]
    pub json: bool,
    /// Refresh every two seconds until no run is queued or running (then
    /// exit 0) or until interrupted.
    #[arg(long)]
    pub watch: bool,
    /// Only runs of this domain: 2d, pseudo2d-T1, pseudo2d-T2 or 3d (default:
    /// every domain).
    #[arg(long)]
    pub domain: Option<Domain>,
    /// Only runs of this sphericity Ψ, as written in the campaign file
    /// (default: every Ψ).
    #[arg(long)]
    pub psi: Option<f64>,
    /// Only runs in this state: queued, running, done, failed or cancelled
    /// (default: every state).
    #[arg(long, value_parser = parse_state)]
    pub state: Option<RunState>,
    /// Where the run directories are, for each run's `dir` in --json
    /// (default: runs/ beside a SQLite database, ./runs for PostgreSQL).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
}

/// `--state`: a run state by its name in the queue.
fn parse_state(s: &str) -> Result<RunState, String> {
    RunState::parse(s).ok_or_else(|| {
        let names: Vec<_> = RunState::ALL.iter().map(|r| r.name()).collect();
        format!("unknown state '{s}': choose one of {}", names.join(", "))
    })
}

pub fn status(args: StatusArgs) -> Result<ExitCode> {
    named("NAME", args.name.as_deref())?;
    if let Some(psi) = args.psi
        && !(psi.is_finite() && psi > 0.0 && psi <= 1.0)
    {
        return Err(usage(format!(
            "--psi {psi} is not a sphericity: give a value in (0, 1], as in the campaign file"
        )));
    }
    let filter = RunFilter {
        domain: args.domain.map(|d| d.to_string()),
        psi: args.psi,
        state: args.state,
    };
    let runs_dir = args
        .runs_dir
        .clone()
        .unwrap_or_else(|| args.db.db.default_runs_dir());
    // Clear-screen codes only for a terminal; a pipe or file gets the
    // refreshes one after another.
    let terminal = std::io::IsTerminal::is_terminal(&std::io::stdout());
    let rt = runtime()?;
    rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let mut first = true;
        // The rates (finished runs, calibration) change slowly: read again
        // every 30 s, not at each refresh.
        let mut rates = store.rates().await.map_err(store_error)?;
        let mut rates_read = std::time::Instant::now();
        loop {
            if rates_read.elapsed() >= std::time::Duration::from_secs(30) {
                rates = store.rates().await.map_err(store_error)?;
                rates_read = std::time::Instant::now();
            }
            let mut status = store
                .status_with(args.name.as_deref(), &rates)
                .await
                .map_err(store_error)?;
            ask_squeue(&mut status);
            // Whether anything is left, judged before the filters.
            let active = status.iter().any(|c| c.queued + c.running > 0);
            for c in &mut status {
                filter.apply(c);
            }
            if args.json {
                let mut campaigns = Vec::with_capacity(status.len());
                for c in &status {
                    campaigns.push(status_json(&store, c, &runs_dir).await?);
                }
                println!(
                    "{}",
                    json!({ "campaigns": campaigns, "now_ms": crate::campaign::store::now_ms() })
                );
            } else {
                if args.watch && terminal {
                    print!("\x1b[2J\x1b[H");
                } else if !first {
                    println!();
                }
                print_status(&status);
            }
            first = false;
            if !args.watch {
                break;
            }
            if !active {
                if !args.json && !quiet() {
                    eprintln!("nothing queued or running: done watching");
                }
                break;
            }
            tokio::time::sleep(std::time::Duration::from_secs(2)).await;
        }
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

/// The `--domain`, `--psi` and `--state` filters of `status`.
struct RunFilter {
    domain: Option<String>,
    psi: Option<f64>,
    state: Option<RunState>,
}

impl RunFilter {
    fn keeps(&self, r: &crate::campaign::store::RunStatus) -> bool {
        self.domain.as_ref().is_none_or(|d| r.domain.name() == d)
            && self.psi.is_none_or(|p| same_psi(r.psi, p))
            && self.state.is_none_or(|s| r.state == s)
    }

    /// Keep the runs that pass, and count only those.
    fn apply(&self, c: &mut CampaignStatus) {
        if self.domain.is_none() && self.psi.is_none() && self.state.is_none() {
            return;
        }
        c.runs.retain(|r| self.keeps(r));
        let of = |s: RunState| c.runs.iter().filter(|r| r.state == s).count();
        c.total = c.runs.len();
        c.queued = of(RunState::Queued);
        c.running = of(RunState::Running);
        c.done = of(RunState::Done);
        c.failed = of(RunState::Failed);
        c.cancelled = of(RunState::Cancelled);
    }
}

/// Whether a stored Ψ is the value `wanted` of a campaign file: equal to 9
/// significant digits (stored values of a range may carry float noise).
pub(super) fn same_psi(stored: f64, wanted: f64) -> bool {
    (stored - wanted).abs() <= 1e-9 * wanted.abs().max(1.0)
}

/// A campaign of `status --json`: the store's fields, and for each run its
/// directory and, once done, its wall time [s] and k.
async fn status_json(
    store: &Store,
    c: &CampaignStatus,
    runs_dir: &Path,
) -> Result<serde_json::Value> {
    let results: std::collections::HashMap<String, RunResult> = if c.done > 0 {
        store
            .results(&c.name)
            .await
            .map_err(store_error)?
            .into_iter()
            .filter_map(|s| Some((s.run_key, s.result.ok()?)))
            .collect()
    } else {
        Default::default()
    };
    let mut value = serde_json::to_value(c).context("status as JSON")?;
    if let Some(runs) = value.get_mut("runs").and_then(|r| r.as_array_mut()) {
        for (run, r) in runs.iter_mut().zip(&c.runs) {
            let result = results.get(&r.run_key);

            if let Some(obj) = run.as_object_mut() {
                obj.insert(
                    "dir".into(),
                    json!(run_dir(runs_dir, &c.name, &r.run_key).display().to_string()),
                );
                obj.insert("wall_time_s".into(), json!(result.map(|r| r.wall_time_s)));
                obj.insert(
                    "k".into(),
                    json!(result.and_then(|r| r.analysis.contacts.forces.k())),
                );
            }
        }
    }
    Ok(value)
}

/// ` on HOST (slurm JOB_TASK)` of a running run.
fn place(r: &crate::campaign::store::RunStatus) -> String {
    match (&r.host, &r.slurm_job) {
        (Some(h), Some(j)) => format!(" on {h} (slurm {j})"),
        (Some(h), None) => format!(" on {h}"),
        _ => r
            .lease_owner
            .as_deref()
            .map(|o| format!(" on {o}"))
            .unwrap_or_default(),
    }
}

/// The state of each recorded Slurm job array, where squeue answers.
fn ask_squeue(status: &mut [CampaignStatus]) {
    for job in status.iter_mut().flat_map(|c| c.slurm_jobs.iter_mut()) {
        job.tasks = crate::campaign::slurm::array_states(&job.job_id);
    }
}

/// Counts per campaign and domain, Slurm jobs, running runs with progress
/// and place, failures.
pub fn print_status(status: &[CampaignStatus]) {
    for c in status {
        println!(
            "{}: {} runs — {} done, {} running, {} queued, {} failed, {} cancelled",
            c.name, c.total, c.done, c.running, c.queued, c.failed, c.cancelled
        );
        match c.eta_s {
            Some(e) if e > 0.0 => println!(
                "  ETA {} for the whole campaign: {}",
                crate::campaign::display::duration(e),
                c.eta_basis
            ),
            Some(_) => {}
            None => println!("  {}", c.eta_basis),
        }
        for j in &c.slurm_jobs {
            let tasks = match &j.tasks {
                None => String::new(),
                Some(t) if t.is_empty() => ": no longer in the queue".into(),
                Some(t) => format!(
                    ": {}",
                    t.iter()
                        .map(|(s, n)| format!("{n} {s}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            };
            println!(
                "  slurm job {} ({} workers, time limit {}){tasks}",
                j.job_id,
                j.workers,
                crate::campaign::slurm::format_time_limit(j.time_limit_s.max(0) as u64)
            );
        }
        let mut domains: Vec<&str> = c.runs.iter().map(|r| r.domain.name()).collect();
        domains.dedup();
        let mut seen = std::collections::BTreeSet::new();
        for d in domains.into_iter().filter(|d| seen.insert(*d)) {
            let of = |s: RunState| {
                c.runs
                    .iter()
                    .filter(|r| r.domain.name() == d && r.state == s)
                    .count()
            };
            let total = c.runs.iter().filter(|r| r.domain.name() == d).count();
            println!(
                "  {d:<12} {total:>4} runs: {} done, {} running, {} queued, {} failed, {} cancelled",
                of(RunState::Done),
                of(RunState::Running),
                of(RunState::Queued),
                of(RunState::Failed),
                of(RunState::Cancelled)
            );
        }
        for r in c.runs.iter().filter(|r| r.state == RunState::Running) {
            println!(
                "  running  {} {} Ψ={} seed {}: {} {:.0}%{}{}",
                r.domain,
                r.shape,
                r.psi,
                r.seed,
                r.phase.as_deref().unwrap_or("starting"),
                100.0 * r.fraction.unwrap_or(0.0),
                r.eta_s
                    .map(|e| format!(", ETA {e:.0} s"))
                    .unwrap_or_default(),
                place(r)
            );
        }
        for r in c.runs.iter().filter(|r| r.state == RunState::Failed) {
            println!(
                "  failed   {} {} Ψ={} seed {} after {} attempts: {}",
                r.domain,
                r.shape,
                r.psi,
                r.seed,
                r.attempts,
                r.last_error.as_deref().unwrap_or("no error recorded")
            );
        }
    }
}
