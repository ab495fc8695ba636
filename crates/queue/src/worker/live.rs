//! The worker's live lines on a terminal: one per running run (phase, %,
//! particle-steps/s, ETA) and one per campaign with runs left (its ETA),
//! redrawn in place below the started and done lines. In a pipe or a log
//! file (standard error not a terminal) there are no live lines, only the
//! started and done lines, as before.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::Active;
use crate::display::duration;
use crate::rates::Rates;
use crate::run_eta::{corrected_plan, remainder};
use crate::store::{CampaignStatus, Store};
use granular_physics::run::plan::RunPlan;

/// How often the campaigns' ETAs are asked of the store.
pub(super) const CAMPAIGN_EVERY: Duration = Duration::from_secs(15);

/// The terminal's lines, while a worker draws them.
static BOARD: Mutex<Option<MultiProgress>> = Mutex::new(None);

/// Print a started/done line: above the live lines on a terminal, else
/// plainly on standard error.
pub(crate) fn say(line: &str) {
    let board = BOARD.lock().ok().and_then(|b| b.clone());
    match board {
        Some(m) if m.println(line).is_ok() => {}
        _ => eprintln!("{line}"),
    }
}

/// The live lines of one worker.
pub(super) struct Live {
    multi: Option<MultiProgress>,
    runs: HashMap<i64, ProgressBar>,
    campaigns: Vec<ProgressBar>,
    last_campaigns: Option<Instant>,
    rates: Rates,
    /// Each active run's plan (by run id), made once.
    plans: HashMap<i64, Option<RunPlan>>,
}

impl Live {
    /// Live lines when `enabled` and standard error is a terminal.
    pub(super) fn new(enabled: bool, rates: Rates) -> Self {
        let multi = (enabled && std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr()));
        if let Ok(mut b) = BOARD.lock() {
            *b = multi.clone();
        }
        Live {
            multi,
            runs: HashMap::new(),
            campaigns: Vec::new(),
            last_campaigns: None,
            rates,
            plans: HashMap::new(),
        }
    }

    fn bar(multi: &MultiProgress) -> ProgressBar {
        let bar = multi.add(ProgressBar::new_spinner());
        bar.set_style(
            ProgressStyle::with_template("{msg}").unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar
    }

    /// Redraw the runs' lines; every [`CAMPAIGN_EVERY`], the campaigns'
    /// (of `campaign`, or every campaign with runs left).
    pub(super) async fn update(
        &mut self,
        store: &Store,
        active: &[Active],
        campaign: Option<&str>,
    ) {
        let Some(multi) = self.multi.clone() else {
            return;
        };
        self.runs.retain(|id, bar| {
            let keep = active.iter().any(|a| a.claim.id == *id);
            if !keep {
                bar.finish_and_clear();
                multi.remove(bar);
            }
            keep
        });
        self.plans
            .retain(|id, _| active.iter().any(|a| a.claim.id == *id));
        for a in active {
            let planned = self.plans.entry(a.claim.id).or_insert_with(|| {
                corrected_plan(&a.claim.spec, a.claim.threads_per_run, &self.rates)
            });
            let text = run_line(a, planned.as_ref(), &self.rates);
            let bar = self.runs.entry(a.claim.id).or_insert_with(|| {
                let bar = ProgressBar::new_spinner();
                bar.set_style(
                    ProgressStyle::with_template("{msg}")
                        .unwrap_or_else(|_| ProgressStyle::default_bar()),
                );
                match self.campaigns.first() {
                    Some(first) => multi.insert_before(first, bar),
                    None => multi.add(bar),
                }
            });
            bar.set_message(text);
        }
        if self
            .last_campaigns
            .is_some_and(|t| t.elapsed() < CAMPAIGN_EVERY)
        {
            return;
        }
        self.last_campaigns = Some(Instant::now());
        // The store's status: best effort, the runs go on without it.
        let Ok(status) = store.status_with(campaign, &self.rates).await else {
            return;
        };
        let lines: Vec<String> = status
            .iter()
            .filter(|c| c.queued + c.running > 0)
            .map(campaign_line)
            .collect();
        while self.campaigns.len() > lines.len() {
            if let Some(bar) = self.campaigns.pop() {
                bar.finish_and_clear();
                multi.remove(&bar);
            }
        }
        while self.campaigns.len() < lines.len() {
            self.campaigns.push(Self::bar(&multi));
        }
        for (bar, line) in self.campaigns.iter().zip(lines) {
            bar.set_message(line);
        }
    }

    /// Take the live lines off the terminal.
    pub(super) fn clear(&mut self) {
        if let Some(multi) = &self.multi {
            for bar in self.runs.values().chain(&self.campaigns) {
                bar.finish_and_clear();
            }
            let _ = multi.clear();
        }
        self.runs.clear();
        self.campaigns.clear();
        if let Ok(mut b) = BOARD.lock() {
            *b = None;
        }
    }
}

/// `  3d star Ψ=0.86 seed 1: settle 45 %, 1.92 M particle-steps/s, ETA 1 min 10 s`.
fn run_line(a: &Active, planned: Option<&RunPlan>, rates: &Rates) -> String {
    let spec = &a.claim.spec;
    let run = format!(
        "  {} {} {} Ψ={} seed {}",
        a.claim.campaign,
        spec.domain,
        spec.shape(),
        spec.psi,
        spec.seed
    );
    let Some(p) = a.reported.as_ref() else {
        return format!("{run}: starting");
    };
    let r = planned.map(|planned| {
        let threads = p.threads.unwrap_or(a.claim.threads_per_run);
        let rate = rates
            .rate(a.claim.spec.shape(), threads)
            .particle_steps_per_s;
        remainder(planned, Some(p), rate)
    });
    format!(
        "{run}: {} {:.0} %{}{}",
        p.phase.name(),
        100.0 * p.fraction,
        r.as_ref()
            .and_then(|r| r.particle_steps_per_s)
            .map(|v| format!(", {:.2} M particle-steps/s", v / 1e6))
            .unwrap_or_default(),
        r.map(|r| format!(", ETA {}", duration(r.eta_s)))
            .unwrap_or_default()
    )
}

/// `campaign demo: 3 done, 2 running, 5 queued — ETA 12 min`.
fn campaign_line(c: &CampaignStatus) -> String {
    format!(
        "campaign {}: {} done, {} running, {} queued{} — {}",
        c.name,
        c.done,
        c.running,
        c.queued,
        if c.failed > 0 {
            format!(", {} failed", c.failed)
        } else {
            String::new()
        },
        match c.eta_s {
            Some(e) => format!("ETA {}", duration(e)),
            None => c.eta_basis.clone(),
        }
    )
}
