//! What an import would do, decided from plain rows before anything is
//! written: which of the archive's runs are new here (and how they go in),
//! which are already present, and which conflict with what this database
//! holds. Import only adds; nothing stored here is replaced.

use std::collections::HashMap;
use std::fmt;

use crate::queue::{Outcome, RunState, RunTicket, after_attempt};
use crate::store::{CampaignRow, CampaignSnapshot, RunRow};

/// The `error` an import writes into the attempt that was running when
/// the campaign was exported.
pub const HANDED_BACK: &str = "still running when the campaign was exported: queued again on import, to resume from its checkpoint";

/// What importing an archive into a database does.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The campaign row, where this database has none yet.
    pub new_campaign: Option<CampaignRow>,
    /// The runs to add, as they go in, in the archive's order.
    pub new_runs: Vec<RunRow>,
    /// Runs of the archive this database already holds (left as they are).
    pub present: usize,
    /// New runs that were running when exported and go in queued.
    pub handed_back: usize,
}

/// Why a run of the archive cannot be imported next to this database's.
#[derive(Debug, Clone, PartialEq)]
pub enum Conflict {
    /// The campaign is here with another campaign file.
    CampaignFile { here: String, archive: String },
    /// The same run key with another spec.
    Spec { run: String },
    /// Done on both sides with different results.
    Result { run: String },
    /// Done in the archive, not here: its result would replace this
    /// database's unfinished run.
    DoneOnlyInArchive { run: String, here: RunState },
}

impl fmt::Display for Conflict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Conflict::CampaignFile { here, archive } => write!(
                f,
                "the campaign was submitted here from another campaign file (SHA-256 {here}, the archive's {archive})"
            ),
            Conflict::Spec { run } => write!(f, "run {run} has another spec here"),
            Conflict::Result { run } => write!(f, "run {run} has another result here"),
            Conflict::DoneOnlyInArchive { run, here } => write!(
                f,
                "run {run} is done in the archive but {} here",
                here.name()
            ),
        }
    }
}

/// The conflicts of an archive's campaign with a database, for the error.
#[derive(Debug, Clone, PartialEq)]
pub struct Conflicts {
    pub campaign: String,
    /// The database, as shown.
    pub db: String,
    pub list: Vec<Conflict>,
}

/// Conflicts named in the message.
const LISTED: usize = 10;

impl fmt::Display for Conflicts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let shown: Vec<String> = self
            .list
            .iter()
            .take(LISTED)
            .map(|c| c.to_string())
            .collect();
        let more = match self.list.len().saturating_sub(LISTED) {
            0 => String::new(),
            n => format!("; and {n} more"),
        };
        write!(
            f,
            "campaign '{}' of the archive conflicts with the one in {}: {}{more}; nothing was imported: import into another database (--db), or compare the two with `campaign results {}`",
            self.campaign,
            self.db,
            shown.join("; "),
            self.campaign
        )
    }
}

/// A run as named in conflicts: its key and `CAMPAIGN:domain:psi:seed`.
fn label(campaign: &str, run: &RunRow) -> String {
    format!(
        "{} ({campaign}:{}:{}:{})",
        run.run_key, run.domain, run.psi, run.seed
    )
}

/// Decide the import of `archive` (exported at `exported_at`) into a
/// database holding `here` of the same campaign (`None`: not at all), at
/// `now` [Unix ms]; or every conflict.
pub fn plan(
    archive: &CampaignSnapshot,
    exported_at: i64,
    here: Option<&CampaignSnapshot>,
    now: i64,
) -> Result<Plan, Vec<Conflict>> {
    let name = &archive.campaign.name;
    let mut conflicts = Vec::new();
    if let Some(here) = here.filter(|h| h.campaign.spec_hash != archive.campaign.spec_hash) {
        conflicts.push(Conflict::CampaignFile {
            here: here.campaign.spec_hash.clone(),
            archive: archive.campaign.spec_hash.clone(),
        });
    }
    let mine_by_key: HashMap<&str, &RunRow> = here
        .map(|h| h.runs.iter().map(|r| (r.run_key.as_str(), r)).collect())
        .unwrap_or_default();
    let mut new_runs = Vec::new();
    let (mut present, mut running) = (0, 0);
    for run in &archive.runs {
        let Some(mine) = mine_by_key.get(run.run_key.as_str()) else {
            running += usize::from(run.state == RunState::Running);
            new_runs.push(handed_back(run, exported_at, now));
            continue;
        };
        let run_label = || label(name, run);
        if mine.spec_json != run.spec_json {
            conflicts.push(Conflict::Spec { run: run_label() });
            continue;
        }
        match (&mine.result, &run.result) {
            (Some(a), Some(b)) if !same_json(&a.result_json, &b.result_json) => {
                conflicts.push(Conflict::Result { run: run_label() })
            }
            (None, Some(_)) => conflicts.push(Conflict::DoneOnlyInArchive {
                run: run_label(),
                here: mine.state,
            }),
            // Equal, or further along here than in the archive.
            _ => present += 1,
        }
    }
    if !conflicts.is_empty() {
        return Err(conflicts);
    }
    Ok(Plan {
        new_campaign: here.is_none().then(|| archive.campaign.clone()),
        handed_back: running,
        new_runs,
        present,
    })
}

/// Two stored `result.json` texts hold the same values (whitespace and key
/// order aside). Two that read as results are compared as this build reads
/// them, so a schema-1 result in an archive equals its schema-2 conversion
/// stored here by an earlier import.
fn same_json(a: &str, b: &str) -> bool {
    let as_result = |t: &str| {
        granular_physics::run::result::RunResult::from_json(t)
            .ok()
            .map(|r| r.to_value())
    };
    if let (Some(x), Some(y)) = (as_result(a), as_result(b)) {
        return x == y;
    }
    match (
        serde_json::from_str::<serde_json::Value>(a),
        serde_json::from_str::<serde_json::Value>(b),
    ) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// A run as it goes in: one that was running is handed back as its worker
/// would on SIGTERM ([`Outcome::Interrupted`]: queued, the attempt given
/// back, the lease cleared) and its open attempt closed at the export, so
/// the first worker here resumes it from its checkpoint. Other runs go in
/// as they were.
fn handed_back(run: &RunRow, exported_at: i64, now: i64) -> RunRow {
    if run.state != RunState::Running {
        return run.clone();
    }
    let ticket = RunTicket {
        state: RunState::Running,
        attempts: run.attempts.max(0) as u32,
        max_attempts: run.max_attempts.max(0) as u32,
        lease_expires_at: run.lease_expires_at,
        next_attempt_at: run.next_attempt_at,
    };
    let t = after_attempt(&ticket, &Outcome::Interrupted, now, 0);
    let mut run = run.clone();
    run.state = t.state;
    run.attempts = t.attempts as i64;
    run.next_attempt_at = t.next_attempt_at;
    run.lease_owner = None;
    run.lease_token = None;
    run.lease_expires_at = None;
    run.updated_at = now;
    for a in run.attempt_rows.iter_mut().filter(|a| a.ended_at.is_none()) {
        a.ended_at = Some(exported_at);
        a.outcome = Some(Outcome::Interrupted.name().to_string());
        a.error = Some(HANDED_BACK.to_string());
    }
    run
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::{AttemptRow, ResultRow};

    fn run(key: char, state: RunState, result: Option<&str>) -> RunRow {
        RunRow {
            run_key: key.to_string().repeat(64),
            spec_json: "{}".into(),
            domain: "2d".into(),
            shape: "sphere".into(),
            psi: 1.0,
            seed: 1,
            state,
            attempts: 1,
            max_attempts: 2,
            worker_deaths: 0,
            max_worker_deaths: 10,
            fresh_start: false,
            lease_owner: (state == RunState::Running).then(|| "w".into()),
            lease_token: (state == RunState::Running).then(|| "t-1".into()),
            lease_expires_at: (state == RunState::Running).then_some(500),
            next_attempt_at: 0,
            phase: None,
            fraction: None,
            sim_time_s: None,
            started_at: Some(100),
            last_error: None,
            updated_at: 100,
            refine_round: None,
            attempt_rows: vec![AttemptRow {
                number: 1,
                worker_id: "w".into(),
                host: "h".into(),
                pid: 1,
                lease_token: "t-1".into(),
                started_at: 100,
                ended_at: (state != RunState::Running).then_some(200),
                outcome: (state != RunState::Running).then(|| "done".into()),
                error: None,
            }],
            result: result.map(|r| ResultRow {
                result_json: r.into(),
                created_at: 200,
            }),
        }
    }

    fn snapshot(runs: Vec<RunRow>) -> CampaignSnapshot {
        CampaignSnapshot {
            campaign: CampaignRow {
                name: "c".into(),
                description: None,
                spec_toml: "name = \"c\"".into(),
                spec_hash: "h".into(),
                code_version: "0".into(),
                threads_per_run: 1,
                created_at: 1,
                updated_at: 1,
            },
            runs,
            refine_rounds: Vec::new(),
        }
    }

    #[test]
    fn everything_is_new_in_an_empty_database() {
        let a = snapshot(vec![run('a', RunState::Done, Some("{\"k\":1}"))]);
        let p = plan(&a, 300, None, 400).unwrap();
        assert_eq!(p.new_campaign.as_ref(), Some(&a.campaign));
        assert_eq!(p.new_runs, a.runs);
        assert_eq!((p.present, p.handed_back), (0, 0));
    }

    #[test]
    fn the_same_archive_again_adds_nothing() {
        let a = snapshot(vec![
            run('a', RunState::Done, Some("{\"k\": 1, \"n\": 2}")),
            run('b', RunState::Queued, None),
        ]);
        let mut here = a.clone();
        // Stored again by another build: same values, other spacing.
        here.runs[0].result.as_mut().unwrap().result_json = "{\"n\":2,\"k\":1}".into();
        // Finished here since: further along than the archive.
        here.runs[1].state = RunState::Done;
        here.runs[1].result = Some(ResultRow {
            result_json: "{}".into(),
            created_at: 9,
        });
        let p = plan(&a, 300, Some(&here), 400).unwrap();
        assert!(p.new_runs.is_empty() && p.new_campaign.is_none());
        assert_eq!(p.present, 2);
    }

    #[test]
    fn other_results_specs_and_files_conflict_with_the_run_named() {
        let a = snapshot(vec![
            run('a', RunState::Done, Some("{\"k\":1}")),
            run('b', RunState::Done, Some("{\"k\":2}")),
            run('c', RunState::Done, Some("{\"k\":3}")),
            run('d', RunState::Queued, None),
        ]);
        let mut here = a.clone();
        here.runs[0].result.as_mut().unwrap().result_json = "{\"k\":1.5}".into();
        here.runs[1].spec_json = "{\"x\":1}".into();
        here.runs[2].state = RunState::Queued;
        here.runs[2].result = None;
        here.campaign.spec_hash = "other".into();
        let c = plan(&a, 300, Some(&here), 400).unwrap_err();
        assert_eq!(c.len(), 4, "{c:?}");
        assert!(matches!(&c[0], Conflict::CampaignFile { .. }));
        let text: Vec<String> = c.iter().map(|c| c.to_string()).collect();
        assert!(text[1].contains(&"a".repeat(64)) && text[1].contains("another result"));
        assert!(text[2].contains(&"b".repeat(64)) && text[2].contains("another spec"));
        assert!(text[3].contains("done in the archive but queued here"));
        assert!(text[3].contains("(c:2d:1:1)"), "{}", text[3]);
    }

    #[test]
    fn a_running_run_comes_in_queued_with_its_attempt_given_back() {
        let a = snapshot(vec![run('a', RunState::Running, None)]);
        let p = plan(&a, 300, None, 400).unwrap();
        let r = &p.new_runs[0];
        assert_eq!(p.handed_back, 1);
        assert_eq!(
            (r.state, r.attempts, r.next_attempt_at),
            (RunState::Queued, 0, 400)
        );
        assert_eq!(
            (&r.lease_owner, &r.lease_token, r.lease_expires_at),
            (&None, &None, None)
        );
        let attempt = &r.attempt_rows[0];
        assert_eq!(attempt.ended_at, Some(300));
        assert_eq!(attempt.outcome.as_deref(), Some("interrupted"));
        assert_eq!(attempt.lease_token, "t-1");
    }
}
