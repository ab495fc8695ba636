//! `campaign refine`: add runs where a campaign's study is least certain,
//! one round at a time or until Ψ_crit's interval is narrow enough.

use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::queue::{DbArgs, named, runtime, store_error};
use super::submit::{PoolArgs, worker_config};
use super::{quiet, usage};
use crate::campaign::store::Store;
use crate::campaign::worker::run_worker;
use crate::geometry::{Domain, ShapeKind};
use crate::report::refine::{
    self, Proposal, ROUND_SIZE, RefineError, RefineTarget, propose, standing,
};

#[derive(Debug, Args)]
pub struct RefineArgs {
    /// Campaign to refine.
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// Domain whose study is refined: 2d, pseudo2d-T1, pseudo2d-T2 or 3d.
    #[arg(long)]
    pub domain: Domain,
    /// Particle shape (default: the domain's, cross in 2d, star elsewhere).
    #[arg(long)]
    pub shape: Option<ShapeKind>,
    /// psi-crit: new Ψ inside Ψ_crit's 95 % interval, chosen to narrow it
    /// most per planned hour; k: further seeds where k's interval is widest.
    #[arg(long)]
    pub target: RefineTarget,
    /// Most runs refinement may add in this domain, counting earlier rounds
    /// (so a command rerun with the same flags goes on where it stopped).
    #[arg(long, default_value_t = ROUND_SIZE)]
    pub max_runs: usize,
    /// Rounds of refine, work the runs here, refit, until Ψ_crit's interval
    /// is narrower than this [-] or --max-runs is spent (default: one
    /// round, queued only).
    #[arg(long)]
    pub until_width: Option<f64>,
    /// Print the next round's runs with their planned cost and write
    /// nothing.
    #[arg(long)]
    pub dry_run: bool,
    #[command(flatten)]
    pub pool: PoolArgs,
}

pub fn refine(args: RefineArgs) -> Result<ExitCode> {
    named("campaign", Some(&args.name))?;
    if let Some(w) = args.until_width
        && !(w.is_finite() && w > 0.0)
    {
        return Err(usage(format!(
            "--until-width {w}: give the interval width to reach, a positive number (e.g. 0.05)"
        )));
    }
    if args.until_width.is_some() && args.target != RefineTarget::PsiCrit {
        return Err(usage(
            "--until-width is a width of Ψ_crit's interval: use it with --target psi-crit",
        ));
    }
    let shape = args.shape.unwrap_or(args.domain.default_shape());
    let rt = runtime()?;
    rt.block_on(async {
        let store = if args.dry_run {
            Store::open_existing(&args.db.db).await
        } else {
            Store::open_for_writing(&args.db.db).await
        }
        .map_err(store_error)?;
        let outcome = rounds(&store, &args, shape).await;
        store.close().await;
        outcome
    })
}

/// The rounds of one command: one, or until the width or the budget.
async fn rounds(store: &Store, args: &RefineArgs, shape: ShapeKind) -> Result<ExitCode> {
    let name = args.name.as_str();
    let threads = match args.pool.threads_per_run {
        Some(t) => t,
        None => store.threads_per_run(name).await.map_err(store_error)?,
    };
    loop {
        let here = standing(store, name, args.domain, shape)
            .await
            .map_err(refine_error)?;
        say(&format!("{name} {} {shape}: {}", args.domain, here.summary));
        if let (Some(goal), Some(width)) = (args.until_width, here.width())
            && width < goal
        {
            say(&format!("done: the interval is narrower than {goal}"));
            return Ok(ExitCode::SUCCESS);
        }
        let spent = spent_runs(store, name, args.domain, shape).await?;
        let left = args.max_runs.saturating_sub(spent);
        if left == 0 {
            say(&format!(
                "the budget is spent: {spent} refined runs in {} {shape} (--max-runs {})",
                args.domain, args.max_runs
            ));
            return Ok(if args.until_width.is_some() {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            });
        }
        let proposal = propose(
            store,
            name,
            args.domain,
            shape,
            args.target,
            left.min(ROUND_SIZE),
            threads,
        )
        .await
        .map_err(refine_error)?;
        print!("{}", render(&proposal, threads));
        if proposal.runs.is_empty() {
            say("no run to add: nothing was written");
            return Ok(ExitCode::from(1));
        }
        if args.dry_run {
            return Ok(ExitCode::SUCCESS);
        }
        let round = refine::record(store, name, &proposal)
            .await
            .map_err(refine_error)?;
        say(&format!(
            "round {round}: {} runs queued in campaign '{name}'",
            proposal.runs.len()
        ));
        if args.until_width.is_none() {
            say("work them off with `campaign worker`, then `campaign report`");
            return Ok(ExitCode::SUCCESS);
        }
        let mut config = worker_config(&args.pool, &args.db.db)?;
        config.exit_when_empty = true;
        config.campaign = Some(name.to_string());
        let worked = run_worker(store, &config).await.map_err(store_error)?;
        if store.has_pending(Some(name)).await.map_err(store_error)? {
            say(&format!(
                "stopped with runs left ({} done, {} failed): rerun this command to go on",
                worked.done, worked.failed
            ));
            return Ok(ExitCode::from(1));
        }
    }
}

/// Runs the earlier rounds added in this domain and shape.
async fn spent_runs(store: &Store, name: &str, domain: Domain, shape: ShapeKind) -> Result<usize> {
    Ok(store
        .refine_rounds(name)
        .await
        .map_err(store_error)?
        .iter()
        .filter(|r| r.domain == domain && r.shape == shape)
        .map(|r| r.record.picks.len())
        .sum())
}

/// The round as a table: Ψ, seed, planned hours, why.
fn render(p: &Proposal, threads: usize) -> String {
    let mut out = format!(
        "next round ({}, {} runs, {:.2} h planned on {threads} thread{} each):\n",
        p.target.name(),
        p.runs.len(),
        p.planned_hours(),
        if threads == 1 { "" } else { "s" }
    );
    out.push_str(&format!("{:>7} {:>5} {:>8}  why\n", "psi", "seed", "hours"));
    for pick in &p.record.picks {
        out.push_str(&format!(
            "{:>7.3} {:>5} {:>8.2}  {}\n",
            pick.psi, pick.seed, pick.planned_hours, pick.reason
        ));
    }
    out
}

fn say(line: &str) {
    if !quiet() {
        eprintln!("{line}");
    }
}

fn refine_error(e: RefineError) -> anyhow::Error {
    match e {
        RefineError::Store(s) => store_error(s),
        other => usage(other),
    }
}
