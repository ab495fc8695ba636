//! The campaign report (docs/spec.md §7; Conzelmann et al., Phys. Rev. E 102,
//! 062902, 2020, Figs. 5–8): per (domain, shape, Ψ) aggregates over seeds,
//! fits of k(Ψ) across sphericity with Ψ_crit, the paper's values beside
//! ours, figures, tables and tidy CSV files.
//!
//! The core is pure: [`build_report`] turns `result.json` values and the
//! queue's run list into a [`Report`]; [`write_report`] writes its files;
//! [`report_campaign`] does both from a [`Store`]. It works on partial
//! campaigns: runs not done are listed with their state and last error.
//!
//! - [`records`]: reading one `result.json`;
//! - [`aggregate`]: means, spreads, pooled k, pooled histograms;
//! - [`fits`]: linear, paper-form and breakpoint fits across Ψ;
//! - [`paper`]: the paper's values and the analytic distances;
//! - [`tables`]: markdown/HTML tables and the terminal summary;
//! - [`files`]: CSV, JSON, markdown and HTML outputs;
//! - [`figures`]: the PNG and SVG figures.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Serialize;

use granular_physics::geometry::{Domain, ShapeKind};
use granular_physics::run::dir::RunDir;
use granular_queue::queue::RunState;
use granular_queue::store::{RefineRound, RunStatus, Store, StoreError, StoredResult};

pub mod aggregate;
pub mod figures;
pub mod files;
pub mod fit_choice;
pub mod fit_status;
pub mod fits;
pub mod paper;
pub mod psi_groups;
pub mod records;
pub mod refine;
pub mod refinement;
pub mod results_table;
pub mod run_view;
pub mod tables;
#[cfg(test)]
mod tests;

pub use aggregate::PsiPoint;
pub use files::{ReportFiles, write_report};
pub use fits::{BreakpointFit, FitPoint, LinearFit, PaperFormFit, Param};
pub use paper::PaperValues;
pub use tables::{markdown_tables, terminal_summary};

use aggregate::{Series, aggregate_point, group_series};
use fit_status::{FitStatus, breakpoint_status, linear_status, paper_form_status};
use fits::{BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, fit_breakpoint, fit_linear, fit_paper_form};
use records::{RunRecord, read_records};

/// Ψ_crit from the breakpoint fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PsiCrit {
    /// Fitted breakpoint [-].
    pub value: Option<f64>,
    /// Bootstrap 95 % interval [-].
    pub ci95: Option<[f64; 2]>,
    /// The whole hinge fit.
    pub fit: Option<BreakpointFit>,
}

/// One (domain, shape) of the campaign: its points and fits across Ψ.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DomainReport {
    pub domain: Domain,
    pub shape: ShapeKind,
    /// One point per Ψ, increasing.
    pub points: Vec<PsiPoint>,
    pub linear_fit: Option<LinearFit>,
    pub paper_form_fit: Option<PaperFormFit>,
    pub psi_crit: PsiCrit,
    /// Geometric Ψ_crit of the shape (`docs/physics.md`) [-].
    pub psi_crit_geometric: Option<f64>,
    /// What the paper reports for this entry.
    pub paper: PaperValues,
    /// The runs' protocols (fill and measured state) with their counts:
    /// k depends on them (docs/physics.md, "Protocol equivalence").
    pub protocols: BTreeMap<String, usize>,
    /// Each fit's status ("ok", "not-fitted", "not-determined") and
    /// reason, keyed `linear_fit`, `paper_form_fit`, `psi_crit`
    /// ([`fit_status`]); a fit that is not ok is null above.
    pub fit_status: BTreeMap<String, FitStatus>,
}

impl DomainReport {
    /// The per-run points of k(Ψ) the fits use.
    pub fn fit_points(series: &Series<'_>) -> Vec<FitPoint> {
        series
            .by_psi
            .iter()
            .flatten()
            .filter_map(|r| r.k().map(|k| FitPoint { psi: r.psi, k }))
            .collect()
    }
}

/// A run that has no result (yet).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissingRun {
    pub run_key: String,
    pub domain: Domain,
    pub shape: ShapeKind,
    pub psi: f64,
    pub seed: i64,
    /// queued, running, failed, cancelled, or "done" without a result.
    pub state: String,
    pub attempts: i64,
    pub last_error: Option<String>,
}

/// A finished run whose tail exponent is null, with the analysis' reason.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunWithoutK {
    pub run_key: String,
    pub domain: Domain,
    pub shape: ShapeKind,
    pub psi: f64,
    pub seed: u64,
    pub reason: String,
}

/// A run whose P(f) differs between the upper and lower halves of the
/// packing (k beyond each other's 95 % intervals).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DepthGradientRun {
    pub run_key: String,
    pub domain: Domain,
    pub shape: ShapeKind,
    pub psi: f64,
    pub seed: u64,
    pub k_upper: Option<f64>,
    pub k_upper_ci95: Option<[f64; 2]>,
    pub k_lower: Option<f64>,
    pub k_lower_ci95: Option<[f64; 2]>,
    /// Total particle weight over the target force [-].
    pub weight_over_load: Option<f64>,
}

/// A run whose compressed packing is less than the paper's two widths high
/// (Sec. II B): its k belongs to a shallower packing than the paper's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShortRun {
    pub run_key: String,
    pub domain: Domain,
    pub shape: ShapeKind,
    pub psi: f64,
    pub seed: u64,
    pub n_particles: usize,
    /// Height of the compressed packing over the domain's width [-].
    pub height_over_width: f64,
}

fn runs_below_height_rule(records: &[RunRecord]) -> Vec<ShortRun> {
    records
        .iter()
        .filter(|r| r.height_over_width < granular_physics::run::protocol::HEIGHT_RULE)
        .map(|r| ShortRun {
            run_key: r.key.clone(),
            domain: r.domain,
            shape: r.shape,
            psi: r.psi,
            seed: r.seed,
            n_particles: r.n_particles,
            height_over_width: r.height_over_width,
        })
        .collect()
}

fn depth_gradient_runs(records: &[RunRecord]) -> Vec<DepthGradientRun> {
    records
        .iter()
        .filter(|r| r.has_depth_gradient())
        .map(|r| DepthGradientRun {
            run_key: r.key.clone(),
            domain: r.domain,
            shape: r.shape,
            psi: r.psi,
            seed: r.seed,
            k_upper: r.k_upper(),
            k_upper_ci95: r.k_upper_ci95(),
            k_lower: r.k_lower(),
            k_lower_ci95: r.k_lower_ci95(),
            weight_over_load: r.weight_over_load,
        })
        .collect()
}

/// How many runs the campaign has, by state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct RunCounts {
    /// Runs in the queue (or results, without a queue).
    pub total: usize,
    pub done: usize,
    pub queued: usize,
    pub running: usize,
    pub failed: usize,
    pub cancelled: usize,
    /// Results the report read.
    pub results: usize,
}

/// The campaign report; `summary.json` is its JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub campaign: String,
    pub counts: RunCounts,
    /// One entry per (domain, shape), in the paper's order.
    pub domains: Vec<DomainReport>,
    /// Runs without a result.
    pub missing: Vec<MissingRun>,
    /// Finished runs whose k is null.
    pub without_k: Vec<RunWithoutK>,
    /// Runs whose upper and lower halves' k differ beyond their intervals.
    pub depth_gradient: Vec<DepthGradientRun>,
    /// Runs whose compressed packing is below the height rule.
    pub below_height_rule: Vec<ShortRun>,
    /// Results that could not be read, with why.
    pub skipped: Vec<String>,
    /// `campaign refine` rounds, each with Ψ_crit before and after.
    pub refine_rounds: Vec<refinement::RoundSummary>,
}

/// Why [`report_campaign`] failed.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("cannot write the report to {dir}: {source}")]
    Write {
        dir: PathBuf,
        source: std::io::Error,
    },
}

/// Aggregate, fit and compare one (domain, shape).
fn domain_report(series: &Series<'_>) -> DomainReport {
    let points: Vec<PsiPoint> = series
        .by_psi
        .iter()
        .map(|runs| aggregate_point(series.shape, runs))
        .collect();
    let fit_points = DomainReport::fit_points(series);
    let mut protocols = BTreeMap::new();
    for r in series.by_psi.iter().flatten() {
        *protocols.entry(r.protocol.clone()).or_insert(0) += 1;
    }
    let mut fit_status = BTreeMap::new();
    let psis: Vec<f64> = points
        .iter()
        .filter(|p| p.k_runs > 0)
        .map(|p| p.psi)
        .collect();
    // A fit is kept only when it says something (fit_status).
    fn judged<T>(
        fit_status: &mut BTreeMap<String, FitStatus>,
        key: &str,
        fit: Result<T, String>,
        status: impl Fn(&T) -> FitStatus,
    ) -> Option<T> {
        let s = fit
            .as_ref()
            .map_or_else(|why| FitStatus::not_fitted(why.clone()), &status);
        let ok = s.is_ok();
        fit_status.insert(key.to_string(), s);
        fit.ok().filter(|_| ok)
    }
    let linear_fit = judged(
        &mut fit_status,
        "linear_fit",
        fit_linear(&fit_points),
        linear_status,
    );
    let paper_form_fit = judged(
        &mut fit_status,
        "paper_form_fit",
        fit_paper_form(&fit_points),
        paper_form_status,
    );
    let hinge = judged(
        &mut fit_status,
        "psi_crit",
        fit_breakpoint(&fit_points, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED),
        |h| breakpoint_status(h, &psis),
    );
    DomainReport {
        domain: series.domain,
        shape: series.shape,
        points,
        linear_fit,
        paper_form_fit,
        psi_crit: PsiCrit {
            value: hinge.as_ref().map(|h| h.psi_crit),
            ci95: hinge.as_ref().and_then(|h| h.profile_ci95),
            fit: hinge,
        },
        psi_crit_geometric: paper::geometric_psi_crit(series.shape),
        paper: paper::paper_values(series.domain, series.shape),
        fit_status,
        protocols,
    }
}

/// Counts by state from the queue's runs (from the results alone when
/// there is no run list).
fn run_counts(runs: &[RunStatus], results: usize) -> RunCounts {
    let count = |s: RunState| runs.iter().filter(|r| r.state == s).count();
    if runs.is_empty() {
        return RunCounts {
            total: results,
            done: results,
            results,
            ..RunCounts::default()
        };
    }
    RunCounts {
        total: runs.len(),
        done: count(RunState::Done),
        queued: count(RunState::Queued),
        running: count(RunState::Running),
        failed: count(RunState::Failed),
        cancelled: count(RunState::Cancelled),
        results,
    }
}

/// Runs not done, and done runs without a result (when the results carry
/// their run keys).
fn missing_runs(runs: &[RunStatus], records: &[RunRecord]) -> Vec<MissingRun> {
    let keys: BTreeSet<&str> = records.iter().map(|r| r.key.as_str()).collect();
    runs.iter()
        .filter(|r| {
            r.state != RunState::Done || (!keys.is_empty() && !keys.contains(r.run_key.as_str()))
        })
        .map(|r| MissingRun {
            run_key: r.run_key.clone(),
            domain: r.domain,
            shape: r.shape,
            psi: r.psi,
            seed: r.seed,
            state: if r.state == RunState::Done {
                "done (no result)".into()
            } else {
                r.state.name().into()
            },
            attempts: r.attempts,
            last_error: r.last_error.clone(),
        })
        .collect()
}

fn runs_without_k(records: &[RunRecord]) -> Vec<RunWithoutK> {
    records
        .iter()
        .filter(|r| r.k().is_none())
        .map(|r| RunWithoutK {
            run_key: r.key.clone(),
            domain: r.domain,
            shape: r.shape,
            psi: r.psi,
            seed: r.seed,
            reason: r.k_missing_reason().unwrap_or("k is null").to_string(),
        })
        .collect()
}

/// Build the report of campaign `campaign` from its runs' `result.json`
/// values and the queue's run list (empty when unknown). Pure; never
/// panics, never NaN: what cannot be computed is null with a reason.
pub fn build_report(campaign: &str, results: &[StoredResult], runs: &[RunStatus]) -> Report {
    build_refined_report(campaign, results, runs, &[])
}

/// [`build_report`] of a campaign with `campaign refine` rounds: its
/// points count their refined runs, and each round gets Ψ_crit before and
/// after it.
pub fn build_refined_report(
    campaign: &str,
    results: &[StoredResult],
    runs: &[RunStatus],
    rounds: &[RefineRound],
) -> Report {
    let (records, skipped) = read_records(results);
    let mut domains: Vec<DomainReport> = group_series(&records).iter().map(domain_report).collect();
    refinement::count_refined_runs(&mut domains, &records, rounds);
    Report {
        refine_rounds: refinement::round_summaries(&records, rounds),
        campaign: campaign.to_string(),
        counts: run_counts(runs, records.len()),
        domains,
        missing: missing_runs(runs, &records),
        without_k: runs_without_k(&records),
        depth_gradient: depth_gradient_runs(&records),
        below_height_rule: runs_below_height_rule(&records),
        skipped,
    }
}

/// Report campaign `name` from the store into `out_dir` (created if
/// needed): reads the results and the run list, builds and writes.
pub async fn report_campaign(
    store: &Store,
    name: &str,
    out_dir: &Path,
) -> Result<Report, ReportError> {
    report_campaign_with_runs(store, name, out_dir, None).await
}

/// [`report_campaign`], and when `runs_dir` holds the run directories
/// (`runs_dir/<campaign>/<key>`), paper Fig. 4b from the first finished 2D
/// run whose `packing.json` is there.
pub async fn report_campaign_with_runs(
    store: &Store,
    name: &str,
    out_dir: &Path,
    runs_dir: Option<&Path>,
) -> Result<Report, ReportError> {
    let results = store.results(name).await?;
    let runs = store.campaign_runs(name).await?;
    let rounds = store.refine_rounds(name).await?;
    let report = build_refined_report(name, &results, &runs, &rounds);
    let stress = runs_dir.and_then(|dir| stress_snapshot(dir, name, &results));
    files::write_report_with_packing(&report, &results, out_dir, stress.as_ref()).map_err(
        |source| ReportError::Write {
            dir: out_dir.to_path_buf(),
            source,
        },
    )?;
    Ok(report)
}

/// The run of paper Fig. 4b: the lowest-Ψ run of a front-view domain
/// (pseudo-2D T = L as in the paper, else 2D, else T = 2L; the lowest seed
/// among equals) whose packing can be read, with each particle's
/// normalised first stress invariant.
fn stress_snapshot(
    runs_dir: &Path,
    campaign: &str,
    results: &[StoredResult],
) -> Option<figures::StressSnapshot> {
    let preference = |d: Domain| match d {
        Domain::Pseudo2dT1 => Some(0),
        Domain::TwoD => Some(1),
        Domain::Pseudo2dT2 => Some(2),
        Domain::ThreeD => None,
    };
    let mut candidates: Vec<(&StoredResult, &granular_physics::run::result::RunResult)> = results
        .iter()
        .filter_map(|s| s.result.as_ref().ok().map(|r| (s, r)))
        .filter(|(_, r)| preference(r.domain).is_some())
        .collect();
    candidates.sort_by(|a, b| {
        preference(a.1.domain)
            .cmp(&preference(b.1.domain))
            .then(a.1.spec.psi.total_cmp(&b.1.spec.psi))
            .then(a.1.seed.cmp(&b.1.seed))
    });
    candidates.into_iter().find_map(|(stored, r)| {
        let dir = RunDir::new(granular_queue::layout::run_dir(
            runs_dir,
            campaign,
            &stored.run_key,
        ));
        let packing: granular_physics::dem::packing::Packing =
            serde_json::from_str(&std::fs::read_to_string(dir.packing()).ok()?).ok()?;
        let invariant = granular_physics::analysis::forces::normalise_by_mean(
            &granular_physics::analysis::stress::first_invariants(&packing),
        )
        .ok()?;
        (invariant.len() == packing.particles.len()).then(|| figures::StressSnapshot {
            label: format!(
                "{} {} Ψ = {:.3}, seed {}",
                r.domain,
                r.shape.name(),
                r.spec.psi,
                r.seed
            ),
            reference_margin: granular_physics::analysis::rdf::RDF_WALL_MARGIN_OVER_L
                * r.aspect_ratio
                * r.spec.material.diameter,
            invariant,
            packing,
        })
    })
}
