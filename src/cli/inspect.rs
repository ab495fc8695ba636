//! `campaign show RUN` and `campaign logs RUN [--follow]`: one run of the
//! queue, named by its run key, a unique prefix of it (the run directory's
//! name is one), or `CAMPAIGN:domain:psi:seed`.

use crate::run::dir::RunDir;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;

use super::queue::{DbArgs, runtime, store_error};
use super::status::same_psi;
use super::{quiet, usage};
use crate::campaign::guard::{check_name, quoted};
use crate::campaign::layout::run_dir;
use crate::campaign::queue::RunState;
use crate::campaign::store::{RunRecord, Store};
use crate::report::run_view::{Shown, selector_of};
use crate::run::spec::Domain;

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
