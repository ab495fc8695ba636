//! `campaign show RUN` and `campaign logs RUN [--follow]`: one run of the
//! queue, named by its run key, a unique prefix of it (the run directory's
//! name is one), or `CAMPAIGN:domain:psi:seed`.

use crate::run::dir::RunDir;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use crate::analysis::Measured;
use anyhow::{Context, Result};
use clap::Args;
use serde_json::{Value, json};
use std::collections::BTreeMap;

use super::queue::{DbArgs, runtime, store_error};
use super::status::same_psi;
use super::{quiet, usage};
use crate::campaign::display::{duration, utc};
use crate::campaign::guard::{check_name, cut, quoted};
use crate::campaign::layout::run_dir;
use crate::campaign::queue::RunState;
use crate::campaign::store::{AttemptRecord, RunRecord, Store, now_ms};
use crate::run::result::RunResult;
use crate::run::spec::{Domain, RunSpec};

/// How RUN is written, for help texts and errors.
const RUN_FORMS: &str = "the run key (hex, as in `campaign status --json`), a unique prefix of it \
                         (the run directory's name is one), or CAMPAIGN:domain:psi:seed \
                         (e.g. demo:3d:0.419:1)";

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// The run: its key (hex), a unique prefix of it (the run directory's
    /// name is one), or CAMPAIGN:domain:psi:seed (e.g. demo:3d:0.419:1).
    pub run: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// One JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Where the run directories are (default: runs/ beside a SQLite
    /// database, ./runs for PostgreSQL).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct LogsArgs {
    /// The run: its key (hex), a unique prefix of it (the run directory's
    /// name is one), or CAMPAIGN:domain:psi:seed (e.g. demo:3d:0.419:1).
    pub run: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// Keep printing new lines until the run is done, failed or cancelled
    /// (waits for a queued run to start), then exit 0.
    #[arg(long, short)]
    pub follow: bool,
    /// Where the run directories are (default: runs/ beside a SQLite
    /// database, ./runs for PostgreSQL).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
}

/// RUN as given on the command line.
#[derive(Debug, Clone, PartialEq)]
enum RunSelector {
    /// Lower-case hex, 1 to 64 digits.
    KeyPrefix(String),
    At {
        campaign: String,
        domain: Domain,
        /// Sphericity Ψ as in the campaign file [-].
        psi: f64,
        seed: u64,
    },
}

/// Digits of a SHA-256 run key.
const KEY_DIGITS: usize = 64;

fn parse_selector(text: &str) -> Result<RunSelector, String> {
    let s = text.trim();
    if s.contains(':') {
        let parts: Vec<&str> = s.split(':').collect();
        let [campaign, domain, psi, seed] = parts[..] else {
            return Err(format!(
                "run {} has {} parts separated by ':', not 4: write CAMPAIGN:domain:psi:seed (e.g. demo:3d:0.419:1)",
                quoted(s, 80),
                parts.len()
            ));
        };
        check_name(campaign).map_err(|e| format!("run {}: {e}", quoted(s, 80)))?;
        let domain: Domain = domain
            .parse()
            .map_err(|e| format!("run {}: {e}", quoted(s, 80)))?;
        let psi: f64 = psi
            .parse()
            .ok()
            .filter(|p: &f64| p.is_finite() && *p > 0.0 && *p <= 1.0)
            .ok_or_else(|| {
                format!(
                    "run {}: Ψ '{psi}' is not a sphericity: give a value in (0, 1], as in the campaign file",
                    quoted(s, 80)
                )
            })?;
        let seed: u64 = seed.parse().map_err(|_| {
            format!(
                "run {}: seed '{seed}' is not a whole number ≥ 0: give the seed as in `campaign status`",
                quoted(s, 80)
            )
        })?;
        return Ok(RunSelector::At {
            campaign: campaign.to_string(),
            domain,
            psi,
            seed,
        });
    }
    if s.is_empty() {
        return Err(format!("the run is empty: give {RUN_FORMS}"));
    }
    if !s.chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(format!(
            "run {} is neither a run key (hex digits) nor CAMPAIGN:domain:psi:seed: give {RUN_FORMS}",
            quoted(s, 80)
        ));
    }
    if s.len() > KEY_DIGITS {
        return Err(format!(
            "run key {} has {} hex digits, more than a run key's {KEY_DIGITS}: give the key or a prefix of it",
            quoted(s, 80),
            s.len()
        ));
    }
    Ok(RunSelector::KeyPrefix(s.to_ascii_lowercase()))
}

/// `CAMPAIGN:domain:psi:seed` of a run.
fn selector_of(r: &RunRecord) -> String {
    format!("{}:{}:{}:{}", r.campaign, r.domain, r.psi, r.seed)
}

/// A matching run for an error's list: `KEY16 (CAMPAIGN:domain:psi:seed,
/// shape, state)`.
fn listed(r: &RunRecord) -> String {
    format!(
        "{} ({}, {}, {})",
        &r.run_key[..r.run_key.len().min(16)],
        selector_of(r),
        r.shape,
        r.state
    )
}

/// Matches listed in an error.
const LISTED: usize = 10;

/// The one run RUN names, or an error (exit 2) that says why not and what
/// to give instead.
pub(super) async fn resolve(store: &Store, text: &str) -> Result<RunRecord> {
    let selector = parse_selector(text).map_err(usage)?;
    let db = store.location();
    match selector {
        RunSelector::KeyPrefix(prefix) => {
            let mut found = store
                .runs_with_key_prefix(&prefix, LISTED + 1)
                .await
                .map_err(store_error)?;
            match found.len() {
                0 => Err(usage(format!(
                    "no run key in {db} starts with '{prefix}': `campaign status --json` lists the keys (run_key), or give CAMPAIGN:domain:psi:seed"
                ))),
                1 => Ok(found.remove(0)),
                n => {
                    let same_key = found.iter().all(|r| r.run_key == found[0].run_key);
                    let more = if n > LISTED { " and more" } else { "" };
                    found.truncate(LISTED);
                    let list: Vec<String> = found.iter().map(listed).collect();
                    let fix = if same_key {
                        "the same run is in several campaigns: give CAMPAIGN:domain:psi:seed"
                    } else {
                        "give more digits of the key, or CAMPAIGN:domain:psi:seed"
                    };
                    Err(usage(format!(
                        "run key prefix '{prefix}' is ambiguous, it matches {}{more}: {}; {fix}",
                        found.len(),
                        list.join(", ")
                    )))
                }
            }
        }
        RunSelector::At {
            campaign,
            domain,
            psi,
            seed,
        } => {
            let at = store
                .runs_at(&campaign, domain.name(), seed as i64)
                .await
                .map_err(store_error)?;
            let (mut found, others): (Vec<RunRecord>, Vec<RunRecord>) =
                at.into_iter().partition(|r| same_psi(r.psi, psi));
            match found.len() {
                0 if others.is_empty() => Err(usage(format!(
                    "campaign '{campaign}' has no {domain} run of seed {seed}: `campaign status {campaign}` lists its runs"
                ))),
                0 => {
                    let mut psis: Vec<String> = others.iter().map(|r| r.psi.to_string()).collect();
                    psis.dedup();
                    Err(usage(format!(
                        "campaign '{campaign}' has no {domain} run of seed {seed} with Ψ = {psi}: its {domain} runs of seed {seed} have Ψ = {}",
                        psis.join(", ")
                    )))
                }
                1 => Ok(found.remove(0)),
                n => {
                    found.truncate(LISTED);
                    let list: Vec<String> = found.iter().map(listed).collect();
                    Err(usage(format!(
                        "{} names {n} runs (they differ in other fields of the spec): {}; give the run key (or a longer prefix of it) instead",
                        quoted(text.trim(), 80),
                        list.join(", ")
                    )))
                }
            }
        }
    }
}

pub fn show(args: ShowArgs) -> Result<ExitCode> {
    let runs_dir = args
        .runs_dir
        .clone()
        .unwrap_or_else(|| args.db.db.default_runs_dir());
    let rt = runtime()?;
    let (run, attempts) = rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let run = resolve(&store, &args.run).await;
        let attempts = match &run {
            Ok(r) => store.attempts(r.id).await.map_err(store_error),
            Err(_) => Ok(Vec::new()),
        };
        store.close().await;
        Ok::<_, anyhow::Error>((run?, attempts?))
    })?;
    let dir = run_dir(&runs_dir, &run.campaign, &run.run_key);
    let shown = Shown::of(&run, &attempts, &dir);
    let mut out = std::io::stdout().lock();
    let text = if args.json {
        shown.json().to_string() + "\n"
    } else {
        shown.text()
    };
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("cannot write to standard output")?;
    Ok(ExitCode::SUCCESS)
}

/// What `show` prints of a run.
struct Shown<'a> {
    run: &'a RunRecord,
    attempts: &'a [AttemptRecord],
    dir: &'a Path,
    spec: Option<RunSpec>,
    result: Option<Result<RunResult, String>>,
    /// Time the current attempt has been going [s], while running.
    running_for_s: Option<f64>,
}

impl<'a> Shown<'a> {
    fn of(run: &'a RunRecord, attempts: &'a [AttemptRecord], dir: &'a Path) -> Self {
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

    fn json(&self) -> Value {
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

    fn text(&self) -> String {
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

pub fn logs(args: LogsArgs) -> Result<ExitCode> {
    let runs_dir = args
        .runs_dir
        .clone()
        .unwrap_or_else(|| args.db.db.default_runs_dir());
    let rt = runtime()?;
    rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let result = follow(&store, &args, &runs_dir).await;
        store.close().await;
        result
    })
}

/// How often `--follow` looks at the log file and at the run's state.
const POLL: Duration = Duration::from_millis(500);

async fn follow(store: &Store, args: &LogsArgs, runs_dir: &Path) -> Result<ExitCode> {
    let mut run = resolve(store, &args.run).await?;
    let path = RunDir::new(run_dir(runs_dir, &run.campaign, &run.run_key)).log();
    if !path.exists() && !args.follow {
        return Err(usage(if run.state == "queued" {
            format!(
                "run {} has not started yet (queued): no {} yet; `campaign logs {} --follow` waits for it",
                selector_of(&run),
                path.display(),
                args.run.trim()
            )
        } else {
            format!(
                "run {} ({}) has no log at {}: if its workers wrote the run directories elsewhere, give that directory as --runs-dir",
                selector_of(&run),
                run.state,
                path.display()
            )
        }));
    }
    let mut offset = 0;
    let mut waiting_said = false;
    loop {
        // The state is read before the file: once it is final, the lines
        // the run wrote before are all in the file.
        let over = RunState::parse(&run.state).is_some_and(RunState::is_terminal);
        offset = print_new(&path, offset)?;
        if !args.follow || over {
            if args.follow && !quiet() {
                eprintln!("run {} is {}", selector_of(&run), run.state);
            }
            return Ok(ExitCode::SUCCESS);
        }
        if !path.exists() && !waiting_said && !quiet() {
            eprintln!(
                "run {} is {}: waiting for {}",
                selector_of(&run),
                run.state,
                path.display()
            );
            waiting_said = true;
        }
        tokio::time::sleep(POLL).await;
        run = match store.run_record(run.id).await.map_err(store_error)? {
            Some(r) => r,
            None => {
                return Err(anyhow::anyhow!(
                    "run {} is no longer in {}",
                    selector_of(&run),
                    store.location()
                ));
            }
        };
    }
}

/// Copy what `path` holds past `offset` to standard output; the new
/// offset. A file that shrank (replaced) is printed again from its start;
/// one that does not exist (yet) prints nothing.
fn print_new(path: &Path, offset: u64) -> Result<u64> {
    let mut file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(offset),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let len = file
        .metadata()
        .with_context(|| format!("cannot read {}", path.display()))?
        .len();
    let from = if len < offset { 0 } else { offset };
    file.seek(SeekFrom::Start(from))
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut bytes = Vec::new();
    file.take(len - from)
        .read_to_end(&mut bytes)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut out = std::io::stdout().lock();
    out.write_all(&bytes)
        .and_then(|()| out.flush())
        .context("cannot write to standard output")?;
    Ok(from + bytes.len() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_selectors_parse_or_say_what_to_give() {
        assert_eq!(
            parse_selector("ABC123").unwrap(),
            RunSelector::KeyPrefix("abc123".into())
        );
        assert_eq!(
            parse_selector("demo:3d:0.419:1").unwrap(),
            RunSelector::At {
                campaign: "demo".into(),
                domain: Domain::ThreeD,
                psi: 0.419,
                seed: 1
            }
        );
        for (bad, says) in [
            ("demo:3d:0.419", "not 4"),
            ("demo:4d:0.419:1", "pseudo2d-T1"),
            ("demo:3d:1.5:1", "(0, 1]"),
            ("demo:3d:0.5:-1", "seed"),
            ("../x:3d:0.5:1", "not allowed"),
            ("runs/demo", "CAMPAIGN:domain:psi:seed"),
            ("", "empty"),
            (&"a".repeat(65), "more than a run key's 64"),
        ] {
            let err = parse_selector(bad).unwrap_err();
            assert!(err.contains(says), "{bad}: {err}");
        }
    }
}
