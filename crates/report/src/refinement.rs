//! The report's view of `campaign refine` rounds: which points hold
//! refined runs, and Ψ_crit with its interval before and after each round
//! (the runs of the campaign file and of the rounds up to it).

use std::collections::BTreeMap;

use serde::Serialize;

use super::DomainReport;
use super::fits::{FitPoint, PSI_TOLERANCE};
use super::records::RunRecord;
use crate::refine::choose::psi_crit_interval;
use granular_physics::geometry::{Domain, ShapeKind};
use granular_queue::store::RefineRound;

/// One round as the report shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoundSummary {
    pub round: i64,
    pub domain: Domain,
    pub shape: ShapeKind,
    /// "psi-crit" or "k".
    pub target: String,
    /// Unix time [ms] the round was queued.
    pub created_at: i64,
    /// Runs the round added, and of them those with a result.
    pub runs: usize,
    pub finished: usize,
    /// Ψ of the added runs, increasing, each once [-].
    pub psi: Vec<f64>,
    /// Ψ_crit and its 95 % profile interval before the round (as recorded)
    /// and after it (refitted on the finished runs up to this round) [-].
    pub psi_crit_before: Option<f64>,
    pub ci95_before: Option<[f64; 2]>,
    pub psi_crit_after: Option<f64>,
    pub ci95_after: Option<[f64; 2]>,
    /// Why Ψ_crit is not fitted after the round, where it is not.
    pub after_note: Option<String>,
}

/// Round of each refined run's key.
fn round_of_key(rounds: &[RefineRound]) -> BTreeMap<&str, i64> {
    rounds
        .iter()
        .flat_map(|r| {
            r.record
                .picks
                .iter()
                .map(move |p| (p.run_key.as_str(), r.round))
        })
        .collect()
}

/// Count each point's runs that refinement rounds added.
pub fn count_refined_runs(
    domains: &mut [DomainReport],
    records: &[RunRecord],
    rounds: &[RefineRound],
) {
    let refined = round_of_key(rounds);
    for d in domains {
        for p in &mut d.points {
            p.refined_runs = records
                .iter()
                .filter(|r| r.domain == d.domain && r.shape == d.shape)
                .filter(|r| (r.psi - p.psi).abs() < PSI_TOLERANCE)
                .filter(|r| refined.contains_key(r.key.as_str()))
                .count();
        }
    }
}

/// Every round with Ψ_crit refitted after it.
pub fn round_summaries(records: &[RunRecord], rounds: &[RefineRound]) -> Vec<RoundSummary> {
    let refined = round_of_key(rounds);
    rounds
        .iter()
        .map(|round| {
            // The file's runs and those of rounds up to this one.
            let points: Vec<FitPoint> = records
                .iter()
                .filter(|r| r.domain == round.domain && r.shape == round.shape)
                .filter(|r| {
                    refined
                        .get(r.key.as_str())
                        .is_none_or(|&n| n <= round.round)
                })
                .filter_map(|r| r.k().map(|k| FitPoint { psi: r.psi, k }))
                .collect();
            let after = psi_crit_interval(&points);
            let mut psi: Vec<f64> = round.record.picks.iter().map(|p| p.psi).collect();
            psi.sort_by(f64::total_cmp);
            psi.dedup_by(|a, b| (*a - *b).abs() < PSI_TOLERANCE);
            RoundSummary {
                round: round.round,
                domain: round.domain,
                shape: round.shape,
                target: round.target.clone(),
                created_at: round.created_at,
                runs: round.record.picks.len(),
                finished: round
                    .record
                    .picks
                    .iter()
                    .filter(|p| records.iter().any(|r| r.key == p.run_key))
                    .count(),
                psi,
                psi_crit_before: round.record.psi_crit_before,
                ci95_before: round.record.ci95_before,
                psi_crit_after: after.as_ref().ok().map(|a| a.0),
                ci95_after: after.as_ref().ok().map(|a| a.1),
                after_note: after.err(),
            }
        })
        .collect()
}
