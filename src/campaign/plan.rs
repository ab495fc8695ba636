//! `campaign plan`: a campaign file expanded into its runs with the
//! predicted cost of each ([`crate::run::plan`]), without touching any
//! database.

use serde::Serialize;

use super::spec::Campaign;
use crate::geometry::ShapeKind;
use crate::run::plan::{RunPlan, plan, rate_two_threads};
use crate::run::spec::Domain;

/// One run of the plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannedRunCost {
    pub domain: Domain,
    pub shape: ShapeKind,
    pub psi: f64,
    pub seed: u64,
    pub key: String,
    #[serde(flatten)]
    pub plan: RunPlan,
}

/// The whole campaign's plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignPlan {
    pub campaign: String,
    pub threads_per_run: usize,
    pub runs: Vec<PlannedRunCost>,
    pub total_particle_steps: f64,
    /// Sum of the runs' hours (one run at a time on `threads_per_run`
    /// threads).
    pub total_hours: f64,
    /// Warnings about the campaign as a whole (e.g. runs over --max-hours).
    pub warnings: Vec<String>,
    /// Where the rates and models come from.
    pub basis: String,
}

/// Plan every run of `campaign`; runs longer than `max_hours` are named in
/// the warnings.
pub fn plan_campaign(campaign: &Campaign, max_hours: Option<f64>) -> Result<CampaignPlan, String> {
    let threads = campaign.threads_per_run;
    let mut runs = Vec::with_capacity(campaign.runs.len());
    for r in &campaign.runs {
        let p = plan(&r.spec, threads).map_err(|e| {
            format!(
                "{} Ψ = {} seed {}: {e}",
                r.spec.domain, r.spec.psi, r.spec.seed
            )
        })?;
        runs.push(PlannedRunCost {
            domain: r.spec.domain,
            shape: r.spec.shape(),
            psi: r.spec.psi,
            seed: r.spec.seed,
            key: r.key.clone(),
            plan: p,
        });
    }
    let total_particle_steps = runs.iter().map(|r| r.plan.particle_steps).sum();
    let total_hours = runs.iter().map(|r| r.plan.hours).sum();
    let mut warnings = Vec::new();
    if let Some(limit) = max_hours {
        let long: Vec<String> = runs
            .iter()
            .filter(|r| r.plan.hours > limit)
            .map(|r| {
                format!(
                    "{} Ψ = {} seed {} ({:.1} h)",
                    r.domain, r.psi, r.seed, r.plan.hours
                )
            })
            .collect();
        if !long.is_empty() {
            warnings.push(format!(
                "{} run{} predicted longer than --max-hours {limit}: {}",
                long.len(),
                if long.len() == 1 { "" } else { "s" },
                long.join(", ")
            ));
        }
    }
    Ok(CampaignPlan {
        campaign: campaign.name.clone(),
        threads_per_run: threads,
        runs,
        total_particle_steps,
        total_hours,
        warnings,
        basis: format!(
            "hours = predicted particle-steps / measured rate (2 threads of this project's 2-core VM: crosses {:.1}, stars {:.1}, spheres {:.0} M particle-steps/s); N, fill, settling and measurement times from models calibrated on measured runs (docs/performance.md, \"Predicting a run\")",
            rate_two_threads(ShapeKind::Cross) / 1e6,
            rate_two_threads(ShapeKind::Star) / 1e6,
            rate_two_threads(ShapeKind::Sphere) / 1e6
        ),
    })
}

/// The plan as a table: one row per run, the totals, the warnings.
pub fn render_plan(p: &CampaignPlan) -> String {
    let mut out = format!(
        "campaign '{}': {} runs, {} threads per run\n\n",
        p.campaign,
        p.runs.len(),
        p.threads_per_run
    );
    out.push_str(&format!(
        "{:<12} {:<7} {:>6} {:>4} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>8} {:>7}\n",
        "domain",
        "shape",
        "psi",
        "seed",
        "n",
        "dt_s",
        "fill",
        "settle",
        "compress",
        "measure",
        "part-steps",
        "hours",
        "v_imp"
    ));
    for r in &p.runs {
        let q = &r.plan;
        out.push_str(&format!(
            "{:<12} {:<7} {:>6} {:>4} {:>7} {:>9.2e} {:>9} {:>9} {:>9} {:>9} {:>10.2e} {:>8.2} {:>7.2}\n",
            r.domain.name(),
            r.shape.name(),
            r.psi,
            r.seed,
            q.n,
            q.dt_s,
            q.fill_steps,
            q.settle_steps,
            q.compress_steps,
            q.measure_steps,
            q.particle_steps,
            q.hours,
            q.impact_speed_m_s
        ));
    }
    out.push_str(&format!(
        "\ntotal: {:.3e} particle-steps, {:.1} h one run at a time ({:.1} days)\n",
        p.total_particle_steps,
        p.total_hours,
        p.total_hours / 24.0
    ));
    let mut seen = std::collections::BTreeSet::new();
    for r in &p.runs {
        for w in &r.plan.warnings {
            let line = format!("{} Ψ = {}: {w}", r.domain, r.psi);
            if seen.insert(line.clone()) {
                out.push_str(&format!("warning: {line}\n"));
            }
        }
    }
    for w in &p.warnings {
        out.push_str(&format!("warning: {w}\n"));
    }
    out.push_str(&format!("basis: {}\n", p.basis));
    out
}
