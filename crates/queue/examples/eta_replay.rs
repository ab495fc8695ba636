//! Replay a log of runs' progress (`scripts/progress-log.py`) through this
//! build's running-run ETA ([`granular_queue::run_eta::run_remainder`]) and
//! print, per finished run, the ETA's error at 25, 50 and 75 % of its wall
//! time: (ETA − the wall time the run really had left) / that time left,
//! from the logged progress nearest that moment. The rates are those a
//! status would have had then: the built-in ones until the run's own
//! count, and the runs of the log finished by then (for the phase
//! correction and the plan's rate).
//!
//! `cargo run --release -p granular-queue --example eta_replay -- LOG [--at 0.5] [--limit 0.3]`
//!
//! Exits 1 if a run's error at `--at` is larger than `--limit`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use granular_physics::run::progress::RunProgress;
use granular_physics::run::protocol::Phase;
use granular_physics::run::result::RunResult;
use granular_queue::rates::{FinishedSample, Rates};
use granular_queue::run_eta::{corrected_plan, run_remainder};
use serde::Deserialize;

#[derive(Deserialize)]
struct Line {
    /// When the progress was read (Unix seconds).
    t: f64,
    run_dir: PathBuf,
    progress: RunProgress,
}

struct Run {
    result: RunResult,
    /// (time read, progress), in order.
    samples: Vec<(f64, RunProgress)>,
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str, default: f64| -> anyhow::Result<f64> {
        match args.iter().position(|a| a == name) {
            Some(i) => Ok(args
                .get(i + 1)
                .ok_or_else(|| anyhow::anyhow!("{name} needs a number"))?
                .parse()?),
            None => Ok(default),
        }
    };
    let at = flag("--at", 0.5)?;
    let limit = flag("--limit", 0.3)?;
    let Some(log) = args.first().filter(|a| !a.starts_with("--")) else {
        anyhow::bail!(
            "usage: eta_replay LOG [--at 0.5] [--limit 0.3] (a log of scripts/progress-log.py)"
        );
    };
    let mut runs: BTreeMap<PathBuf, Run> = BTreeMap::new();
    for (i, text) in std::fs::read_to_string(log)?.lines().enumerate() {
        let line: Line =
            serde_json::from_str(text).map_err(|e| anyhow::anyhow!("{log} line {}: {e}", i + 1))?;
        if !runs.contains_key(&line.run_dir) {
            // Runs without a result (unfinished, failed) have no truth.
            let Ok(text) = std::fs::read_to_string(line.run_dir.join("result.json")) else {
                continue;
            };
            let result = RunResult::from_json(&text)?;
            runs.insert(
                line.run_dir.clone(),
                Run {
                    result,
                    samples: Vec::new(),
                },
            );
        }
        if let Some(run) = runs.get_mut(&line.run_dir) {
            let mut progress = line.progress;
            // Logs of builds before `phase_cap_step`: a capped phase's
            // fraction is its steps so far over its capped length.
            if progress.phase_cap_step.is_none()
                && matches!(progress.phase, Phase::Settle | Phase::Equilibrate)
                && progress.fraction > 0.0
                && let Some(start) = progress.phase_start_step
            {
                let into = progress.step.saturating_sub(start) as f64;
                progress.phase_cap_step = Some(start + (into / progress.fraction).round() as u64);
            }
            run.samples.push((line.t, progress));
        }
    }
    // A run counts as finished from its last logged progress on.
    let ended: Vec<(f64, FinishedSample)> = runs
        .values()
        .filter_map(|r| {
            let t = r.samples.last()?.0;
            Some((t, FinishedSample::of(&r.result, (t * 1000.0) as i64)?))
        })
        .collect();
    println!(
        "{:<44} {:>7} {:>8} {:>8} {:>8}  phase at {:.0} %",
        "run",
        "wall_s",
        "err@25%",
        "err@50%",
        "err@75%",
        100.0 * at
    );
    let mut worst: f64 = 0.0;
    for run in runs.values() {
        let r = &run.result;
        let wall = r.wall_time_s;
        let error_at = |q: f64| -> Option<(f64, String)> {
            let (t, p) = run.samples.iter().min_by(|a, b| {
                let d = |s: &(f64, RunProgress)| (s.1.wall_time_s.unwrap_or(0.0) - q * wall).abs();
                d(a).total_cmp(&d(b))
            })?;
            let rates = Rates {
                host: String::new(),
                finished: ended
                    .iter()
                    .filter(|(end, _)| end < t)
                    .map(|(_, s)| s.clone())
                    .collect(),
                calibration: None,
            };
            let remainder = run_remainder(&r.spec, r.threads, Some(p), &rates)?;
            let left = wall - p.wall_time_s?;
            // Why: the model's work left and rate against the truth (the
            // run's real particle-steps after this point, the fill's
            // counted as the model counts them, over the time it took).
            let factor = corrected_plan(&r.spec, r.threads, &rates)?.fill_rate_factor;
            let total = r.particle_steps as f64;
            let fill_total =
                total - r.steps.saturating_sub(r.phase_steps.fill) as f64 * r.n_particles as f64;
            let done = p.particle_steps? as f64;
            let fill_done = fill_total.min(done);
            let true_work =
                (fill_total - fill_done) / factor + (total - fill_total) - (done - fill_done);
            (left > 0.0).then(|| {
                (
                    (remainder.eta_s - left) / left,
                    format!(
                        "{} {:.0} %: work {:.2}, rate {:.2} of the truth",
                        p.phase.name(),
                        100.0 * p.fraction,
                        remainder.work_left / true_work,
                        remainder.rate / (true_work / left)
                    ),
                )
            })
        };
        let cells: Vec<String> = [0.25, 0.5, 0.75]
            .iter()
            .map(|&q| error_at(q).map_or("-".into(), |(e, _)| format!("{:+.0} %", 100.0 * e)))
            .collect();
        let (e, phase) = error_at(at).unwrap_or((f64::NAN, "-".into()));
        if e.is_finite() {
            worst = worst.max(e.abs());
        }
        println!(
            "{:<44} {:>7.0} {:>8} {:>8} {:>8}  {phase}",
            format!(
                "{:?} {:?} Ψ={:.3} seed {}",
                r.spec.domain, r.shape, r.psi, r.seed
            ),
            wall,
            cells[0],
            cells[1],
            cells[2]
        );
    }
    println!(
        "largest |error| at {:.0} % of the wall time: {:.0} % (limit {:.0} %)",
        100.0 * at,
        100.0 * worst,
        100.0 * limit
    );
    if worst > limit {
        std::process::exit(1);
    }
    Ok(())
}
