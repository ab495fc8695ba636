//! `campaign refine`: rounds of new runs where the study is least certain
//! (docs/operations.md, "Refining a campaign").
//!
//! A round reads the campaign's results as the report does, asks
//! [`choose`] where runs help most (Ψ inside Ψ_crit's interval, or further
//! seeds where k's interval is widest), builds each run's spec from the
//! campaign's own file as if its Ψ list held the new Ψ
//! ([`granular_queue::spec::spec_beside`]: same defaults and overrides, the
//! run key its spec implies), and records the round with its reasons
//! beside the runs it queues ([`Store::add_refine_round`]).

pub mod choose;

use std::path::Path;

use crate::{DomainReport, FitPoint, build_report};
use granular_physics::geometry::{Domain, ShapeKind};
use granular_physics::run::plan::plan;
use granular_queue::spec::{PlannedRun, parse_campaign, run_key, spec_beside};
use granular_queue::store::{RecordedPick, RoundRecord, RunStatus, Store, StoreError};

/// What a round narrows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RefineTarget {
    /// New Ψ values inside Ψ_crit's interval.
    #[value(name = "psi-crit")]
    PsiCrit,
    /// Further seeds where k's interval is widest.
    K,
}

impl RefineTarget {
    /// The name recorded with a round.
    pub fn name(self) -> &'static str {
        match self {
            RefineTarget::PsiCrit => "psi-crit",
            RefineTarget::K => "k",
        }
    }
}

/// Runs a round adds at most.
pub const ROUND_SIZE: usize = 4;

/// A proposed round: the runs, why, and what it costs.
#[derive(Debug, Clone)]
pub struct Proposal {
    pub domain: Domain,
    pub shape: ShapeKind,
    pub target: RefineTarget,
    pub record: RoundRecord,
    pub runs: Vec<PlannedRun>,
    /// The campaign file's attempt limits, for the new runs.
    pub max_attempts: u32,
    pub max_worker_deaths: u32,
}

impl Proposal {
    /// Planned hours of the round's runs, one after the other.
    pub fn planned_hours(&self) -> f64 {
        self.record.picks.iter().map(|p| p.planned_hours).sum()
    }
}

/// Why no round could be proposed.
#[derive(Debug, thiserror::Error)]
pub enum RefineError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("cannot refine campaign '{campaign}' in {domain}: {why}")]
    Cannot {
        campaign: String,
        domain: Domain,
        why: String,
    },
}

/// Where the domain stands: Ψ_crit and its interval (when fitted), and the
/// report entry.
pub struct Standing {
    pub entry: Option<DomainReport>,
    pub psi_crit: Option<f64>,
    pub ci95: Option<[f64; 2]>,
    /// In words, for the round's record and the terminal.
    pub summary: String,
}

impl Standing {
    /// Width of Ψ_crit's interval [-].
    pub fn width(&self) -> Option<f64> {
        self.ci95.map(|c| c[1] - c[0])
    }
}

/// The per-run points of k(Ψ) of a report entry.
fn fit_points(entry: &DomainReport) -> Vec<FitPoint> {
    entry
        .points
        .iter()
        .flat_map(|p| p.k_values.iter().map(|&k| FitPoint { psi: p.psi, k }))
        .collect()
}

/// Where campaign `name` stands in `domain` and `shape`, as its report
/// would say.
pub async fn standing(
    store: &Store,
    name: &str,
    domain: Domain,
    shape: ShapeKind,
) -> Result<Standing, RefineError> {
    let runs = store.campaign_runs(name).await?;
    standing_among(store, name, &runs, domain, shape).await
}

/// [`standing`] with the campaign's runs already read.
async fn standing_among(
    store: &Store,
    name: &str,
    runs: &[RunStatus],
    domain: Domain,
    shape: ShapeKind,
) -> Result<Standing, RefineError> {
    let results = store.results(name).await?;
    let report = build_report(name, &results, runs);
    let entry = report
        .domains
        .into_iter()
        .find(|d| d.domain == domain && d.shape == shape);
    let Some(entry) = entry else {
        return Ok(Standing {
            entry: None,
            psi_crit: None,
            ci95: None,
            summary: format!("no finished {domain} {shape} run yet"),
        });
    };
    let points = fit_points(&entry);
    Ok(match choose::psi_crit_interval(&points) {
        Ok((psi_crit, ci)) => Standing {
            summary: format!(
                "Ψ_crit = {psi_crit:.3} [{:.3}, {:.3}] (width {:.3}) from {} runs",
                ci[0],
                ci[1],
                ci[1] - ci[0],
                points.len()
            ),
            psi_crit: Some(psi_crit),
            ci95: Some(ci),
            entry: Some(entry),
        },
        Err(why) => Standing {
            summary: format!("Ψ_crit not fitted from {} runs: {why}", points.len()),
            psi_crit: None,
            ci95: None,
            entry: Some(entry),
        },
    })
}

/// Propose the next round of up to `size` runs for campaign `name` in
/// `domain` and `shape`, priced on `threads` threads per run. Writes
/// nothing.
pub async fn propose(
    store: &Store,
    name: &str,
    domain: Domain,
    shape: ShapeKind,
    target: RefineTarget,
    size: usize,
    threads: usize,
) -> Result<Proposal, RefineError> {
    let cannot = |why: String| RefineError::Cannot {
        campaign: name.to_string(),
        domain,
        why,
    };
    let source = store.campaign_source(name).await?;
    let campaign = parse_campaign(&source, Path::new(name))
        .map_err(|e| cannot(format!("its stored campaign file no longer reads: {e}")))?;
    let existing = store.campaign_runs(name).await?;
    let here = standing_among(store, name, &existing, domain, shape).await?;
    let entry = here
        .entry
        .as_ref()
        .ok_or_else(|| cannot(here.summary.clone()))?;
    let hours = |psi: f64| {
        spec_beside(&source, domain, shape, psi, 1)
            .ok()
            .and_then(|spec| plan(&spec, threads).ok())
            .map(|p| p.hours)
    };
    let picks = match target {
        RefineTarget::PsiCrit => {
            choose::psi_crit_picks(&fit_points(entry), &hours, size).map_err(cannot)?
        }
        RefineTarget::K => {
            let widths: Vec<(f64, usize, Option<f64>)> = entry
                .points
                .iter()
                .map(|p| (p.psi, p.k_runs, p.k_ci95.map(|c| c[1] - c[0])))
                .collect();
            choose::k_picks(&widths, size)
        }
    };
    let mut taken: Vec<(f64, u64)> = existing
        .iter()
        .filter(|r| r.domain == domain && r.shape == shape)
        .map(|r| (r.psi, r.seed.max(0) as u64))
        .collect();
    let mut runs = Vec::new();
    let mut recorded = Vec::new();
    for pick in picks {
        let seed = (1..)
            .find(|s| {
                !taken
                    .iter()
                    .any(|&(p, t)| t == *s && (p - pick.psi).abs() < 1e-9)
            })
            .unwrap_or(1);
        taken.push((pick.psi, seed));
        let spec = spec_beside(&source, domain, shape, pick.psi, seed).map_err(&cannot)?;
        let planned_hours = plan(&spec, threads).map(|p| p.hours).unwrap_or(f64::NAN);
        let key = run_key(&spec);
        recorded.push(RecordedPick {
            run_key: key.clone(),
            psi: pick.psi,
            seed,
            planned_hours,
            reason: pick.reason,
        });
        runs.push(PlannedRun { key, spec });
    }
    Ok(Proposal {
        domain,
        shape,
        target,
        record: RoundRecord {
            before: here.summary,
            psi_crit_before: here.psi_crit,
            ci95_before: here.ci95,
            picks: recorded,
        },
        runs,
        max_attempts: campaign.max_attempts,
        max_worker_deaths: campaign.max_worker_deaths,
    })
}

/// Record `proposal` as the next round of campaign `name` and queue its
/// runs; returns the round's number.
pub async fn record(store: &Store, name: &str, proposal: &Proposal) -> Result<i64, RefineError> {
    Ok(store
        .add_refine_round(
            name,
            proposal.domain,
            proposal.shape,
            proposal.target.name(),
            &proposal.record,
            &proposal.runs,
            proposal.max_attempts,
            proposal.max_worker_deaths,
        )
        .await?)
}

#[cfg(test)]
mod tests;
