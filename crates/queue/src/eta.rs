//! The ETA of a whole campaign from the same per-run remainders as each
//! running run's ETA ([`super::run_eta`]): a running run counts for the
//! work its plan leaves after where it is, over its own measured rate; a
//! queued run for its planned work, over the rate the plan uses on this
//! machine ([`super::rates`]). The runs left then go, in queue order, to
//! the first of the slots to free (the running runs hold theirs), as
//! workers claim them.

/// One run left: running (its slot is taken until it ends) or queued.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunLeft {
    pub running: bool,
    /// Wall time it still needs [s]; `None` where it cannot be told (its
    /// spec does not plan).
    pub seconds: Option<f64>,
}

/// A campaign's ETA and what it is based on.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignEta {
    /// Wall time until every queued and running run has ended [s]; `None`
    /// when it cannot be estimated (`basis` says why).
    pub eta_s: Option<f64>,
    /// What the estimate rests on, or why there is none, in words.
    pub basis: String,
}

/// The ETA of the runs `left` (queue order) with `slots` runs at once in
/// live workers (at least the runs running now); `rates` says in words
/// which rates the queued runs' hours take.
pub fn estimate(left: &[RunLeft], slots: usize, rates: &str) -> CampaignEta {
    if left.is_empty() {
        return CampaignEta {
            eta_s: Some(0.0),
            basis: "no run is queued or running".into(),
        };
    }
    let running = left.iter().filter(|r| r.running).count();
    let at_once = slots.max(running);
    if at_once == 0 {
        return CampaignEta {
            eta_s: None,
            basis: format!(
                "ETA unknown: no worker is running the campaign ({} runs left): start one (campaign worker)",
                left.len()
            ),
        };
    }
    let unknown = left.iter().filter(|r| r.seconds.is_none()).count();
    if unknown == left.len() {
        return CampaignEta {
            eta_s: None,
            basis: format!(
                "ETA unknown: none of the {} runs left has a plan",
                left.len()
            ),
        };
    }
    let mut free_at = vec![0.0f64; at_once];
    for (k, r) in left.iter().filter(|r| r.running).enumerate() {
        free_at[k] = r.seconds.unwrap_or(0.0).max(0.0);
    }
    for r in left.iter().filter(|r| !r.running) {
        let Some(s) = r.seconds else { continue };
        let slot = free_at
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(0, |(k, _)| k);
        free_at[slot] += s.max(0.0);
    }
    let mut basis = format!(
        "{} run{} left, {at_once} at once: {}each running run's work left in its plan over its own rate so far, each queued run's planned work over {rates}",
        left.len(),
        if left.len() == 1 { "" } else { "s" },
        if running > 0 {
            format!("{running} running, ")
        } else {
            String::new()
        },
    );
    if unknown > 0 {
        basis.push_str(&format!(
            "; {unknown} run{} without a plan not counted",
            if unknown == 1 { "" } else { "s" }
        ));
    }
    CampaignEta {
        eta_s: Some(free_at.into_iter().fold(0.0, f64::max)),
        basis,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn running(s: f64) -> RunLeft {
        RunLeft {
            running: true,
            seconds: Some(s),
        }
    }

    fn queued(s: f64) -> RunLeft {
        RunLeft {
            running: false,
            seconds: Some(s),
        }
    }

    /// Running runs hold their slots; queued runs go, in order, to the
    /// slot that frees first.
    #[test]
    fn queued_runs_follow_the_running_ones_in_the_first_free_slot() {
        // Slots free at 10 and 40; queued 30 → slot 1 (ends 40), 5 → slot 1
        // or 2 … : 10+30 = 40, then 40+5 = 45 vs 40: ends at 45.
        let left = [running(10.0), running(40.0), queued(30.0), queued(5.0)];
        let eta = estimate(&left, 2, "R");
        assert_eq!(eta.eta_s, Some(45.0));
        assert!(
            eta.basis.contains("4 runs left, 2 at once"),
            "{}",
            eta.basis
        );
        assert!(eta.basis.contains("over R"), "{}", eta.basis);
        // More live slots than running runs: the queued runs start now.
        let eta = estimate(&left, 4, "R");
        assert_eq!(eta.eta_s, Some(40.0));
        // Nothing running: the live workers' slots.
        let eta = estimate(&[queued(10.0), queued(10.0), queued(10.0)], 2, "R");
        assert_eq!(eta.eta_s, Some(20.0));
    }

    #[test]
    fn unknown_without_workers_or_plans() {
        let eta = estimate(&[queued(10.0)], 0, "R");
        assert_eq!(eta.eta_s, None);
        assert!(eta.basis.contains("campaign worker"), "{}", eta.basis);
        // A running run counts as a slot even if no worker is heard from.
        assert_eq!(estimate(&[running(7.0)], 0, "R").eta_s, Some(7.0));
        let none = RunLeft {
            running: false,
            seconds: None,
        };
        let eta = estimate(&[none], 1, "R");
        assert_eq!(eta.eta_s, None);
        let eta = estimate(&[none, queued(3.0)], 1, "R");
        assert_eq!(eta.eta_s, Some(3.0));
        assert!(eta.basis.contains("1 run without a plan"), "{}", eta.basis);
        assert_eq!(estimate(&[], 0, "R").eta_s, Some(0.0));
    }
}
