//! The ETA of a whole campaign, from the measured wall times of its
//! finished runs: per domain, the mean wall time of its finished runs
//! times the runs left (a running run counts for what its progress says is
//! left), divided by the runs going at once — at least the longest single
//! run left.

use super::queue::RunState;
use std::collections::BTreeMap;

use super::display::duration;
use super::store::RunStatus;

/// A campaign's ETA and what it is based on.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignEta {
    /// Wall time until every queued and running run has ended [s]; `None`
    /// when it cannot be estimated (`basis` says why).
    pub eta_s: Option<f64>,
    /// What the estimate rests on, or why there is none, in words.
    pub basis: String,
}

/// The ETA of a campaign whose runs are `runs`, whose finished runs took
/// `finished` (domain, wall time over all attempts [s]), with `slots` runs
/// at once in live workers (used when none of its runs is running now).
pub fn estimate(runs: &[RunStatus], finished: &[(String, f64)], slots: usize) -> CampaignEta {
    let left: Vec<&RunStatus> = runs
        .iter()
        .filter(|r| matches!(r.state, RunState::Queued | RunState::Running))
        .collect();
    if left.is_empty() {
        return CampaignEta {
            eta_s: Some(0.0),
            basis: "no run is queued or running".into(),
        };
    }
    let finished: Vec<&(String, f64)> = finished
        .iter()
        .filter(|(_, t)| t.is_finite() && *t >= 0.0)
        .collect();
    if finished.is_empty() {
        return CampaignEta {
            eta_s: None,
            basis: format!(
                "ETA unknown: no run of the campaign has finished yet ({} left)",
                left.len()
            ),
        };
    }
    let mut per_domain: BTreeMap<&str, (f64, usize)> = BTreeMap::new();
    for (d, t) in &finished {
        let e = per_domain.entry(d.as_str()).or_default();
        e.0 += t;
        e.1 += 1;
    }
    let overall = finished.iter().map(|(_, t)| t).sum::<f64>() / finished.len() as f64;
    let mut assumed: Vec<&str> = Vec::new();
    let mut work = 0.0;
    let mut longest: f64 = 0.0;
    for r in &left {
        let mean = match per_domain.get(r.domain.name()) {
            Some((sum, n)) => sum / *n as f64,
            None => {
                if !assumed.contains(&r.domain.name()) {
                    assumed.push(r.domain.name());
                }
                overall
            }
        };
        let part = if r.state == RunState::Running {
            1.0 - r.fraction.unwrap_or(0.0).clamp(0.0, 1.0)
        } else {
            1.0
        };
        work += mean * part;
        longest = longest.max(mean * part);
    }
    let running = left.iter().filter(|r| r.state == RunState::Running).count();
    let at_once = if running > 0 { running } else { slots };
    if at_once == 0 {
        return CampaignEta {
            eta_s: None,
            basis: format!(
                "ETA unknown: no worker is running the campaign ({} runs left): start one (campaign worker)",
                left.len()
            ),
        };
    }
    let means: Vec<String> = per_domain
        .iter()
        .map(|(d, (sum, n))| {
            format!(
                "{d} {} over {n} run{}",
                duration(sum / *n as f64),
                if *n == 1 { "" } else { "s" }
            )
        })
        .collect();
    let mut basis = format!(
        "mean wall time of the finished runs per domain ({}) × {} runs left / {at_once} at once{}",
        means.join(", "),
        left.len(),
        if running > 0 {
            " (the runs running now)"
        } else {
            " (the live workers' slots)"
        }
    );
    if !assumed.is_empty() {
        basis.push_str(&format!(
            "; {} has no finished run yet: the campaign's mean {} is assumed",
            assumed.join(", "),
            duration(overall)
        ));
    }
    CampaignEta {
        eta_s: Some((work / at_once as f64).max(longest)),
        basis,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::ShapeKind;

    fn run(domain: &str, state: &str, fraction: Option<f64>) -> RunStatus {
        RunStatus {
            id: 0,
            run_key: String::new(),
            domain: domain.parse().unwrap(),
            shape: ShapeKind::Star,
            psi: 0.5,
            seed: 1,
            state: RunState::parse(state).unwrap(),
            attempts: 0,
            max_attempts: 1,
            phase: None,
            fraction,
            sim_time_s: None,
            eta_s: None,
            lease_owner: None,
            host: None,
            slurm_job: None,
            last_error: None,
        }
    }

    #[test]
    fn mean_per_domain_times_runs_left_over_runs_at_once() {
        let runs = [
            run("3d", "done", None),
            run("2d", "done", None),
            run("3d", "running", Some(0.5)),
            run("3d", "queued", None),
            run("3d", "queued", None),
            run("2d", "queued", None),
        ];
        let finished = [("3d".to_string(), 100.0), ("2d".to_string(), 10.0)];
        // Work left: 3d 0.5·100 + 2·100, 2d 10 = 260 s, one at a time.
        let eta = estimate(&runs, &finished, 4);
        assert_eq!(eta.eta_s, Some(260.0));
        assert!(
            eta.basis.contains("3d 1 min 40 s over 1 run"),
            "{}",
            eta.basis
        );
        assert!(
            eta.basis.contains("4 runs left / 1 at once"),
            "{}",
            eta.basis
        );
        // Nothing running: the live workers' slots, but not shorter than
        // the longest run left.
        let queued: Vec<RunStatus> = runs
            .iter()
            .cloned()
            .map(|mut r| {
                if r.state == RunState::Running {
                    r.state = RunState::Queued;
                }
                r
            })
            .collect();
        let eta = estimate(&queued, &finished, 2);
        assert_eq!(eta.eta_s, Some(310.0 / 2.0));
        let eta = estimate(&queued, &finished, 100);
        assert_eq!(eta.eta_s, Some(100.0));
    }

    #[test]
    fn unknown_until_a_run_finishes_and_without_workers() {
        let runs = [run("3d", "queued", None), run("2d", "queued", None)];
        let eta = estimate(&runs, &[], 2);
        assert_eq!(eta.eta_s, None);
        assert!(eta.basis.starts_with("ETA unknown"), "{}", eta.basis);
        let eta = estimate(&runs, &[("3d".into(), 50.0)], 0);
        assert_eq!(eta.eta_s, None);
        assert!(eta.basis.contains("campaign worker"), "{}", eta.basis);
        // A domain without a finished run takes the campaign's mean.
        let eta = estimate(&runs, &[("3d".into(), 50.0)], 1);
        assert_eq!(eta.eta_s, Some(100.0));
        assert!(
            eta.basis.contains("2d has no finished run"),
            "{}",
            eta.basis
        );
        let done = [run("3d", "done", None)];
        assert_eq!(estimate(&done, &[], 0).eta_s, Some(0.0));
    }
}
