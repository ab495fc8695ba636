//! What `campaign show` prints of one run: its place in the queue, its
//! attempts, its directory, the key fields of its result and its resolved
//! spec, as text for a terminal or one JSON object.

use std::collections::BTreeMap;
use std::path::Path;

use granular_physics::analysis::Measured;
use granular_physics::run::dir::RunDir;
use granular_physics::run::result::RunResult;
use granular_physics::run::spec::RunSpec;
use granular_queue::display::{duration, utc};
use granular_queue::guard::cut;
use granular_queue::queue::RunState;
use granular_queue::store::{AttemptRecord, RunRecord, now_ms};
use serde_json::{Value, json};

/// A run's name for people: `CAMPAIGN:domain:psi:seed` (Ψ as written in
/// the campaign file).
pub fn selector_of(r: &RunRecord) -> String {
    format!("{}:{}:{}:{}", r.campaign, r.domain, r.psi, r.seed)
}

/// What `show` prints of a run.
pub struct Shown<'a> {
    run: &'a RunRecord,
    attempts: &'a [AttemptRecord],
    dir: &'a Path,
    spec: Option<RunSpec>,
    result: Option<Result<RunResult, String>>,
    /// Time the current attempt has been going [s], while running.
    running_for_s: Option<f64>,
}

impl<'a> Shown<'a> {
    /// The view of `run` with its `attempts`, its directory at `dir`.
    pub fn of(run: &'a RunRecord, attempts: &'a [AttemptRecord], dir: &'a Path) -> Self {
        let result = run
            .result_json
            .as_deref()
            .map(|j| RunResult::from_json(j).map_err(|e| e.to_string()));
        let running_for_s = match (run.state.as_str(), run.started_at) {
            ("running", Some(t0)) => Some(((now_ms() - t0) as f64 / 1000.0).max(0.0)),
            _ => None,
        };
        Shown {
            run,
            attempts,
            dir,
            spec: serde_json::from_str(&run.spec_json).ok(),
            result,
            running_for_s,
        }
    }

    fn result(&self) -> Option<&RunResult> {
        self.result.as_ref().and_then(|r| r.as_ref().ok())
    }

    /// As one JSON object (`campaign show --json`).
    pub fn json(&self) -> Value {
        let r = self.run;
        let result = match &self.result {
            Some(Ok(res)) => json!({
                "n_particles": res.n_particles,
                "measure_state": res.measure_state,
                "k": res.analysis.contacts.forces.k(),
                "k_ci95": res.analysis.contacts.forces.k_ci95(),
                "shape_type": res.analysis.contacts.forces.shape_type.get(),
                "max_impact_speed_m_s": res.max_impact_speed_m_s,
                "top_wall_force_n": res.top_wall_force_n,
                "bottom_wall_force_n": res.bottom_wall_force_n,
                "packing_fraction": res.analysis.structure.packing_fraction.get(),
                "coordination_number": res.analysis.structure.coordination_number.get(),
                "steps": res.steps,
                "sim_time_s": res.sim_time_s,
                "wall_time_s": res.wall_time_s,
                "missing": res.analysis.missing().into_iter().collect::<BTreeMap<_, _>>(),
                "warnings": res.warnings,
            }),
            Some(Err(e)) => json!({ "unreadable": e }),
            None => Value::Null,
        };
        let spec: Value = serde_json::from_str(&r.spec_json).unwrap_or(Value::Null);
        json!({
            "run_key": r.run_key,
            "campaign": r.campaign,
            "run": selector_of(r),
            "domain": r.domain,
            "shape": r.shape,
            "psi": r.psi,
            "seed": r.seed,
            "state": r.state,
            "attempts": r.attempts,
            "max_attempts": r.max_attempts,
            "worker_deaths": r.worker_deaths,
            "dir": self.dir.display().to_string(),
            "wall_time_s": self.result().map(|x| x.wall_time_s),
            "running_for_s": self.running_for_s,
            "phase": r.phase,
            "fraction": r.fraction,
            "sim_time_s": r.sim_time_s,
            "last_error": r.last_error,
            "spec": spec,
            "result": result,
            "attempt_history": self.attempts,
        })
    }

    /// As lines of `name  value` for a terminal.
    pub fn text(&self) -> String {
        let r = self.run;
        let mut out = String::new();
        let mut line = |name: &str, value: String| {
            out.push_str(&format!("{name:<17}{value}\n"));
        };
        line("run", r.run_key.clone());
        line("name", selector_of(r));
        line(
            "spec",
            format!("{} {} Ψ = {}, seed {}", r.domain, r.shape, r.psi, r.seed),
        );
        let attempts = format!(
            "{}{}",
            if r.attempts == 0 {
                format!("no attempt yet, at most {}", r.max_attempts)
            } else {
                format!("attempt {} of at most {}", r.attempts, r.max_attempts)
            },
            if r.worker_deaths > 0 {
                format!(", {} more ended by their worker's death", r.worker_deaths)
            } else {
                String::new()
            }
        );
        let state = match RunState::parse(&r.state) {
            Some(RunState::Running) => format!(
                "running: {} {:.0} %{} ({attempts}, going for {})",
                r.phase.as_deref().unwrap_or("starting"),
                100.0 * r.fraction.unwrap_or(0.0),
                r.sim_time_s
                    .map(|t| format!(", simulated t = {t:.4} s"))
                    .unwrap_or_default(),
                duration(self.running_for_s.unwrap_or(0.0))
            ),
            _ => format!("{} ({attempts})", r.state),
        };
        line("state", state);
        if let Some(e) = &r.last_error {
            line("last error", cut(e, 1000));
        }
        line("directory", self.dir.display().to_string());
        match &self.result {
            Some(Ok(res)) => {
                line(
                    "wall time",
                    format!(
                        "{} over all attempts ({} steps, simulated {:.4} s)",
                        duration(res.wall_time_s),
                        res.steps,
                        res.sim_time_s
                    ),
                );
                line("particles", res.n_particles.to_string());
                line("measured at", name_of(&res.measure_state));
                let forces = &res.analysis.contacts.forces;
                let interval = if forces.k_ci95().is_some() {
                    " (95 % interval)"
                } else {
                    ""
                };
                line("tail exponent", format!("{}{interval}", res.k_summary()));
                line(
                    "P(f) shape type",
                    match &forces.shape_type {
                        Measured::Value(t) => name_of(t),
                        Measured::Missing { reason } => format!("undefined ({reason})"),
                    },
                );
                line(
                    "max impact speed",
                    res.max_impact_speed_m_s
                        .map(|v| format!("{v:.3} m/s"))
                        .unwrap_or_else(|| "not recorded".into()),
                );
                line(
                    "wall forces",
                    format!(
                        "top {:.2} N, bottom {:.2} N",
                        res.top_wall_force_n, res.bottom_wall_force_n
                    ),
                );
                line(
                    "result file",
                    RunDir::new(self.dir).result().display().to_string(),
                );
            }
            Some(Err(e)) => line("result", format!("stored but unreadable: {e}")),
            None => line("result", "none yet".into()),
        }
        if !self.attempts.is_empty() {
            out.push_str("attempts\n");
            for a in self.attempts {
                let end = match a.ended_at {
                    Some(t) => format!(
                        "{} ({})",
                        utc(t),
                        duration((t - a.started_at) as f64 / 1000.0)
                    ),
                    None => "…".into(),
                };
                out.push_str(&format!(
                    "  {:>2}  {} → {end}  {} on {} (pid {}){}\n",
                    a.number,
                    utc(a.started_at),
                    a.outcome.as_deref().unwrap_or("running"),
                    a.host,
                    a.pid,
                    a.error
                        .as_deref()
                        .map(|e| format!(": {}", cut(e, 300)))
                        .unwrap_or_default()
                ));
            }
        }
        out.push_str("resolved spec\n");
        let spec = self
            .spec
            .as_ref()
            .and_then(|s| toml::to_string(s).ok())
            .unwrap_or_else(|| r.spec_json.clone());
        for l in spec.lines() {
            out.push_str(&format!("  {l}\n"));
        }
        out
    }
}

/// A value's serde name (`equilibrium`, `A`).
fn name_of<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}
