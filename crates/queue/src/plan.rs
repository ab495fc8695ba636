//! `campaign plan`: a campaign file expanded into its runs with the
//! predicted cost of each ([`granular_physics::run::plan`]), without touching any
//! database.

use serde::Serialize;

use super::guard::cores;
use super::per_spec::PerSpec;
use super::rates::{RateUsed, Rates, describe};
use super::spec::Campaign;
use granular_physics::geometry::ShapeKind;
use granular_physics::run::plan::{RunPlan, plan};
use granular_physics::run::spec::Domain;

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

/// How the runs will be worked off: `jobs` runs at once, each on
/// `threads_per_run` threads (`submit`'s and `worker`'s `--jobs` and
/// `--threads-per-run`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanPool {
    pub threads_per_run: usize,
    pub jobs: usize,
}

impl PlanPool {
    /// The pool `submit` starts on this machine: the campaign's threads per
    /// run unless `threads_per_run` is given, and as many runs at once as
    /// the cores hold unless `jobs` is given.
    pub fn for_this_machine(
        campaign: &Campaign,
        threads_per_run: Option<usize>,
        jobs: Option<usize>,
    ) -> Self {
        let threads_per_run = threads_per_run.unwrap_or(campaign.threads_per_run).max(1);
        let jobs = jobs.unwrap_or(cores() / threads_per_run).max(1);
        PlanPool {
            threads_per_run,
            jobs,
        }
    }
}

/// The whole campaign's plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignPlan {
    pub campaign: String,
    pub threads_per_run: usize,
    /// Runs at once.
    pub jobs: usize,
    /// Cores of the machine that made the plan.
    pub cores: usize,
    pub runs: Vec<PlannedRunCost>,
    pub total_particle_steps: f64,
    /// Sum of the runs' hours, each on `threads_per_run` threads.
    pub total_hours: f64,
    /// Hours until the last run ends with `jobs` runs at once, each run
    /// taken in the queue's order by the first free slot [h].
    pub wall_hours: f64,
    /// The same campaign with one thread per run and a run per core, when
    /// that differs from this pool: (jobs, wall hours).
    pub one_thread_per_run: Option<OneThreadPerRun>,
    /// Warnings about the campaign as a whole (e.g. runs over --max-hours).
    pub warnings: Vec<String>,
    /// Where the rates and models come from, in words.
    pub basis: String,
    /// The rates the hours divide by, per shape, with their source and
    /// when they were measured.
    pub rates: Vec<RateUsed>,
}

/// The wall time of the campaign worked off with one thread per run and as
/// many runs at once as the machine has cores.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OneThreadPerRun {
    pub jobs: usize,
    pub wall_hours: f64,
}

/// Hours until the last of the runs (`hours` each, in queue order) ends
/// when `jobs` of them go at once: workers claim runs by queue position,
/// so each run goes to the slot that frees first.
pub fn wall_hours(hours: &[f64], jobs: usize) -> f64 {
    let mut free_at = vec![0.0f64; jobs.max(1)];
    for &h in hours {
        let slot = free_at
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(k, _)| k)
            .unwrap_or(0);
        free_at[slot] += h;
    }
    free_at.into_iter().fold(0.0, f64::max)
}

/// Plan every run of `campaign` for `pool`, its hours at `rates`
/// (finished runs here, this host's calibration, the built-in rates, in
/// that order); runs longer than `max_hours` are named in the warnings.
pub fn plan_campaign(
    campaign: &Campaign,
    max_hours: Option<f64>,
    pool: PlanPool,
    rates: &Rates,
) -> Result<CampaignPlan, String> {
    let threads = pool.threads_per_run;
    let mut runs = Vec::with_capacity(campaign.runs.len());
    // The seeds of one Ψ share their model.
    let mut models = PerSpec::new();
    let mut used: Vec<RateUsed> = Vec::new();
    for r in &campaign.runs {
        let mut p = models
            .get(&r.spec, |spec| {
                plan(spec, threads).map_err(|e| e.to_string())
            })
            .map_err(|e| {
                format!(
                    "{} Ψ = {} seed {}: {e}",
                    r.spec.domain, r.spec.psi, r.spec.seed
                )
            })?;
        let shape = r.spec.shape();
        let rate = match used.iter().find(|u| u.shape == shape) {
            Some(u) => u.particle_steps_per_s,
            None => {
                let u = rates.rate(shape, threads);
                let rate = u.particle_steps_per_s;
                used.push(u);
                rate
            }
        };
        p.hours = p.hours_at(rate);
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
    let hours: Vec<f64> = runs.iter().map(|r| r.plan.hours).collect();
    let total_hours = hours.iter().sum();
    let wall = wall_hours(&hours, pool.jobs);
    let cores = cores();
    // One thread per run scales by runs, not by threads: on a machine with
    // spare cores per run the same campaign may end sooner that way.
    let one_thread_per_run = (threads > 1 || pool.jobs != cores).then(|| {
        let rate_of = |shape, t| {
            used.iter()
                .find(|u| u.shape == shape && u.threads == t)
                .map_or_else(
                    || rates.rate(shape, t).particle_steps_per_s,
                    |u| u.particle_steps_per_s,
                )
        };
        let one: Vec<f64> = runs
            .iter()
            .zip(&hours)
            .map(|(r, h)| h * rate_of(r.shape, threads) / rate_of(r.shape, 1))
            .collect();
        OneThreadPerRun {
            jobs: cores,
            wall_hours: wall_hours(&one, cores),
        }
    });
    let mut warnings = Vec::new();
    if pool.jobs * threads > cores {
        // With more threads per run than cores, no --jobs helps.
        let fix = if threads > cores {
            format!("give --threads-per-run {cores} or fewer")
        } else {
            format!("give --jobs {}", cores / threads)
        };
        warnings.push(format!(
            "{} runs at once × {threads} threads = {} threads on {cores} cores: the runs would share cores, and the wall time assumes they do not; {fix}",
            pool.jobs,
            pool.jobs * threads,
        ));
    }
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
        jobs: pool.jobs,
        cores,
        runs,
        total_particle_steps,
        total_hours,
        wall_hours: wall,
        one_thread_per_run,
        warnings,
        basis: format!(
            "hours = predicted particle-steps (the fill's counted as the slower steps they are) / the rate of the dense phases: {}; N, fill, settling and measurement times from models calibrated on measured runs (docs/performance.md, \"Predicting a run\")",
            describe(&used)
        ),
        rates: used,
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
        "\ntotal: {:.3e} particle-steps, {:.1} h of runs on {} thread{} each\n",
        p.total_particle_steps,
        p.total_hours,
        p.threads_per_run,
        if p.threads_per_run == 1 { "" } else { "s" }
    ));
    out.push_str(&format!(
        "wall time: {:.1} h ({:.1} days) with {} run{} at once (--jobs {} --threads-per-run {})\n",
        p.wall_hours,
        p.wall_hours / 24.0,
        p.jobs,
        if p.jobs == 1 { "" } else { "s" },
        p.jobs,
        p.threads_per_run
    ));
    if let Some(one) = p.one_thread_per_run
        && one.wall_hours < 0.95 * p.wall_hours
    {
        out.push_str(&format!(
            "tip: one thread per run and a run per core (--jobs {} --threads-per-run 1) ends in {:.1} h ({:.1} days): runs scale better than threads\n",
            one.jobs,
            one.wall_hours,
            one.wall_hours / 24.0
        ));
    }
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

#[cfg(test)]
mod tests {
    use super::wall_hours;

    /// Runs go to the slot that frees first, in queue order: a long run
    /// queued last ends last; queued first, it runs beside the short ones.
    #[test]
    fn wall_time_follows_the_queue_order() {
        assert_eq!(wall_hours(&[1.0, 1.0, 1.0, 3.0], 2), 4.0);
        assert_eq!(wall_hours(&[3.0, 1.0, 1.0, 1.0], 2), 3.0);
        assert_eq!(wall_hours(&[1.0, 2.0, 3.0], 1), 6.0);
        assert_eq!(wall_hours(&[1.0, 2.0, 3.0], 8), 3.0);
        assert_eq!(wall_hours(&[], 2), 0.0);
    }
}
