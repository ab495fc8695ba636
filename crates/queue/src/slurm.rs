//! Slurm job arrays of pull workers (`campaign slurm`): the sbatch script,
//! its submission with `sbatch --parsable`, and the array's state from
//! `squeue`. Each array task is one `campaign worker --exit-when-empty`
//! against the shared database; Slurm's time-limit warning (`USR1`) makes
//! it checkpoint its run and hand it back, and a `--deadline` keeps it from
//! claiming a run that would not fit in what is left of the allocation.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What to submit.
#[derive(Debug, Clone, PartialEq)]
pub struct JobArray {
    pub campaign: String,
    /// Array tasks, one worker each.
    pub workers: usize,
    /// Time limit of each task [s].
    pub time_limit_s: u64,
    pub partition: Option<String>,
    pub account: Option<String>,
    /// Threads of the one run a task works on at a time (its CPUs).
    pub threads_per_run: usize,
    /// Run directories (checkpoints, results) on a file system every node
    /// sees; Slurm's logs go to its `slurm/` folder.
    pub checkpoint_dir: PathBuf,
    /// The database as the jobs reach it (no password: see ~/.pgpass).
    pub db: String,
    /// The `campaign` binary the tasks run.
    pub binary: PathBuf,
    /// Further sbatch options, one `#SBATCH` line each, as returned by
    /// [`sbatch_arg`] (e.g. `--qos=long`, `--mem=8G`).
    pub sbatch_args: Vec<String>,
}

/// Options the script sets itself, long and short form, with the flag of
/// `campaign slurm` that sets them where there is one.
const OWN_OPTIONS: [(&str, Option<char>, Option<&str>); 9] = [
    ("job-name", Some('J'), None),
    ("array", Some('a'), Some("--workers")),
    ("ntasks", Some('n'), None),
    ("cpus-per-task", Some('c'), Some("--threads-per-run")),
    ("time", Some('t'), Some("--time")),
    ("signal", None, None),
    ("output", Some('o'), Some("--checkpoint-dir")),
    ("partition", Some('p'), Some("--partition")),
    ("account", Some('A'), Some("--account")),
];

/// Check one `--sbatch-arg` and give it as its `#SBATCH` line carries it:
/// one sbatch option, `--name=value`, `--name value`, `-x value` or a bare
/// `--flag`. A value with spaces is put in double quotes. Refused: line
/// breaks or other control characters (they would start a line of their
/// own in the script), quotes and backslashes, anything that is not an
/// option, and the options the script sets itself.
pub fn sbatch_arg(arg: &str) -> Result<String, String> {
    let shown = arg.escape_debug();
    if let Some(c) = arg.chars().find(|c| c.is_control()) {
        return Err(format!(
            "--sbatch-arg \"{shown}\" contains the control character {:?}: give one sbatch option on one line, e.g. --sbatch-arg=--qos=long",
            c
        ));
    }
    if let Some(c) = arg.chars().find(|c| matches!(c, '"' | '\'' | '\\' | '`')) {
        return Err(format!(
            "--sbatch-arg \"{shown}\" contains {c}: write the value without quotes (a value with spaces is quoted for you)"
        ));
    }
    let arg = arg.trim();
    let (option, value) = match arg.split_once(['=', ' ']) {
        Some((o, v)) => (o, Some(v.trim())),
        None => (arg, None),
    };
    let name = option
        .strip_prefix("--")
        .or_else(|| option.strip_prefix('-').filter(|n| n.chars().count() == 1));
    let valid_name = name.is_some_and(|n| {
        n.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && n.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    });
    let Some(name) = name.filter(|_| valid_name) else {
        return Err(format!(
            "--sbatch-arg \"{shown}\" is not an sbatch option: give one such as --sbatch-arg=--qos=long, --sbatch-arg=--mem=8G or --sbatch-arg='-C gpu'"
        ));
    };
    for (long, short, flag) in OWN_OPTIONS {
        let same = name == long || (name.len() == 1 && short.is_some_and(|s| name.starts_with(s)));
        if same {
            let how = match flag {
                Some(f) => format!("use {f} of campaign slurm"),
                None => "campaign slurm sets it itself".to_string(),
            };
            return Err(format!(
                "--sbatch-arg \"{shown}\" sets --{long}, which the job script sets already: {how}"
            ));
        }
    }
    Ok(match value {
        None => option.to_string(),
        Some("") => {
            return Err(format!(
                "--sbatch-arg \"{shown}\" has an empty value: give --{name}=VALUE"
            ));
        }
        Some(v) if v.contains(' ') => format!("{option}=\"{v}\""),
        Some(v) if option.starts_with("--") => format!("{option}={v}"),
        Some(v) => format!("{option} {v}"),
    })
}

/// Why Slurm could not take the job.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    #[error(
        "cannot run sbatch ({0}): run `campaign slurm` on a Slurm login node, or use --dry-run and submit the script with sbatch yourself"
    )]
    NoSbatch(std::io::Error),
    #[error("sbatch refused the job ({status}): {stderr}")]
    Refused { status: String, stderr: String },
    #[error("sbatch printed no job id (stdout: '{0}')")]
    NoJobId(String),
}

/// Parse a Slurm time limit `HH:MM:SS` (or `D-HH:MM:SS`) into seconds.
pub fn parse_time_limit(s: &str) -> Result<u64, String> {
    let bad = || {
        format!("--time '{s}' is not a time limit: write HH:MM:SS (or D-HH:MM:SS), e.g. 12:00:00")
    };
    let (days, hms) = match s.split_once('-') {
        Some((d, rest)) => (d.parse::<u64>().map_err(|_| bad())?, rest),
        None => (0, s),
    };
    let parts: Vec<u64> = hms
        .split(':')
        .map(|p| p.parse::<u64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    let [h, m, sec] = parts[..] else {
        return Err(bad());
    };
    if m >= 60 || sec >= 60 {
        return Err(bad());
    }
    let total = days * 86_400 + h * 3600 + m * 60 + sec;
    if total == 0 {
        return Err(format!(
            "--time '{s}' is zero: give the allocation some time"
        ));
    }
    Ok(total)
}

/// `HH:MM:SS` for Slurm (hours may exceed 24).
pub fn format_time_limit(s: u64) -> String {
    format!("{:02}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// How long before the time limit Slurm warns the worker [s]: five
/// minutes, or a fifth of a short limit (Slurm may signal up to a minute
/// early; a checkpoint takes seconds).
pub fn warning_lead_s(time_limit_s: u64) -> u64 {
    (time_limit_s / 5).clamp(1, 300)
}

impl JobArray {
    /// Why this job array cannot be written safely: a campaign name that
    /// is not one ([`super::guard::check_name`]), a partition or account
    /// with characters a `#SBATCH` line cannot carry (sbatch does not parse
    /// shell quoting there), or paths and the database location with
    /// control characters (a newline would start a line of its own in the
    /// script). Empty when the script is safe.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Err(e) = super::guard::check_name(&self.campaign) {
            out.push(e);
        }
        let directive_safe = |v: &str| {
            !v.is_empty()
                && v.len() <= 128
                && v.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.,+@".contains(c))
        };
        for (flag, value) in [
            ("--partition", &self.partition),
            ("--account", &self.account),
        ] {
            if let Some(v) = value
                && !directive_safe(v)
            {
                out.push(format!(
                    "{flag} {} is not allowed: use ASCII letters, digits and - _ . , + @ only",
                    super::guard::quoted(v, 80)
                ));
            }
        }
        let paths = [
            (
                "--checkpoint-dir",
                self.checkpoint_dir.display().to_string(),
            ),
            ("the campaign binary", self.binary.display().to_string()),
            ("--db", self.db.clone()),
        ];
        for (what, value) in paths {
            // `%` would be expanded by Slurm in --output; control
            // characters would break the script's lines.
            if value.chars().any(|c| c.is_control()) || (what != "--db" && value.contains('%')) {
                out.push(format!(
                    "{what} {} contains a control character or '%', which a job script cannot carry: use another path",
                    super::guard::quoted(&value, 120)
                ));
            }
        }
        out
    }
}

/// Quote for a POSIX shell.
fn sh(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The sbatch script of a job array.
pub fn sbatch_script(job: &JobArray) -> String {
    let lead = warning_lead_s(job.time_limit_s);
    let logs = job.checkpoint_dir.join("slurm");
    let mut s = String::new();
    s.push_str("#!/bin/bash\n");
    s.push_str(&format!(
        "# Pull workers of campaign '{}', written by `campaign slurm` ({} {}).\n",
        job.campaign,
        "granular-campaign",
        env!("CARGO_PKG_VERSION")
    ));
    s.push_str(
        "# Each array task is one worker: it claims runs from the shared database\n\
         # until none is left or the next would not end before the time limit;\n\
         # on Slurm's warning (USR1) it checkpoints its run and hands it back.\n",
    );
    let mut directive = |k: &str, v: &str| s.push_str(&format!("#SBATCH --{k}={v}\n"));
    directive("job-name", &format!("campaign-{}", job.campaign));
    directive("array", &format!("0-{}", job.workers.saturating_sub(1)));
    directive("ntasks", "1");
    directive("cpus-per-task", &job.threads_per_run.to_string());
    directive("time", &format_time_limit(job.time_limit_s));
    directive("signal", &format!("B:USR1@{lead}"));
    directive("output", &logs.join("%x-%A_%a.out").display().to_string());
    if let Some(p) = &job.partition {
        directive("partition", p);
    }
    if let Some(a) = &job.account {
        directive("account", a);
    }
    for arg in &job.sbatch_args {
        s.push_str(&format!("#SBATCH {arg}\n"));
    }
    s.push_str("set -euo pipefail\n");
    s.push_str(&format!(
        "# No run is claimed that would not end {lead} s before the limit.\n\
         deadline=$(( $(date +%s) + {} - {lead} ))\n",
        job.time_limit_s
    ));
    s.push_str(&format!("export CAMPAIGN_DB={}\n", sh(&job.db)));
    s.push_str(&format!(
        "exec {} worker --campaign {} --exit-when-empty --jobs 1 \\\n  --threads-per-run {} --runs-dir {} --deadline \"$deadline\"\n",
        sh(&job.binary.display().to_string()),
        sh(&job.campaign),
        job.threads_per_run,
        sh(&job.checkpoint_dir.display().to_string()),
    ));
    s
}

/// Where the script of a submission is kept.
pub fn script_path(job: &JobArray, now_s: u64) -> PathBuf {
    job.checkpoint_dir
        .join("slurm")
        .join(format!("{}-{now_s}.sbatch", job.campaign))
}

/// Submit a script with `sbatch --parsable`; returns the job id.
pub fn submit(script: &Path) -> Result<String, SlurmError> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(script)
        .output()
        .map_err(SlurmError::NoSbatch)?;
    if !out.status.success() {
        return Err(SlurmError::Refused {
            status: out.status.to_string(),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    parse_job_id(&String::from_utf8_lossy(&out.stdout))
}

/// `sbatch --parsable` prints `JOBID` or `JOBID;CLUSTER`.
fn parse_job_id(stdout: &str) -> Result<String, SlurmError> {
    let id = stdout
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .and_then(|l| l.split(';').next())
        .unwrap_or("");
    if !id.is_empty() && id.chars().all(|c| c.is_ascii_digit()) {
        Ok(id.to_string())
    } else {
        Err(SlurmError::NoJobId(stdout.trim().to_string()))
    }
}

/// Tasks of a job array per state (`RUNNING`, `PENDING`, …) from
/// `squeue`; empty once the job has left the queue; `None` when squeue
/// cannot be run here.
pub fn array_states(job_id: &str) -> Option<BTreeMap<String, usize>> {
    let out = Command::new("squeue")
        .args(["--noheader", "--array", "--format=%i|%T"])
        .arg(format!("--jobs={job_id}"))
        .output()
        .ok()?;
    let mut states = BTreeMap::new();
    if !out.status.success() {
        // squeue refuses ids it no longer knows: the job has ended.
        let err = String::from_utf8_lossy(&out.stderr);
        return err.contains("Invalid job id").then_some(states);
    }
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        if let Some((_, state)) = line.trim().split_once('|') {
            *states.entry(state.to_string()).or_insert(0) += 1;
        }
    }
    Some(states)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limits_parse_like_slurm() {
        assert_eq!(parse_time_limit("12:00:00"), Ok(43_200));
        assert_eq!(parse_time_limit("00:05:30"), Ok(330));
        assert_eq!(parse_time_limit("2-01:00:00"), Ok(2 * 86_400 + 3600));
        assert_eq!(parse_time_limit("100:00:00"), Ok(360_000));
        for bad in ["12:00", "1:60:00", "ab:00:00", "00:00:00", "", "1--2:00:00"] {
            let err = parse_time_limit(bad).unwrap_err();
            assert!(err.contains("--time"), "{bad}: {err}");
        }
        assert_eq!(format_time_limit(360_000), "100:00:00");
        assert_eq!(format_time_limit(330), "00:05:30");
    }

    #[test]
    fn warning_comes_five_minutes_early_or_a_fifth_of_a_short_limit() {
        assert_eq!(warning_lead_s(43_200), 300);
        assert_eq!(warning_lead_s(600), 120);
        assert_eq!(warning_lead_s(3), 1);
    }

    #[test]
    fn job_ids_from_parsable_output() {
        assert_eq!(parse_job_id("4242\n").unwrap(), "4242");
        assert_eq!(parse_job_id("4242;cluster1\n").unwrap(), "4242");
        assert!(parse_job_id("Submitted batch job 4242").is_err());
        assert!(parse_job_id("").is_err());
    }

    #[test]
    fn sbatch_args_are_one_option_on_one_line() {
        assert_eq!(sbatch_arg("--qos=long").unwrap(), "--qos=long");
        assert_eq!(sbatch_arg("--mem 8G").unwrap(), "--mem=8G");
        assert_eq!(sbatch_arg("-C gpu").unwrap(), "-C gpu");
        assert_eq!(sbatch_arg("--exclusive").unwrap(), "--exclusive");
        assert_eq!(
            sbatch_arg("--comment=two words").unwrap(),
            "--comment=\"two words\""
        );
        for (bad, says) in [
            ("--qos=long\n#SBATCH --time=99:00:00", "control character"),
            ("--qos=long\rx", "control character"),
            ("--comment=\"x\"", "quotes"),
            ("qos=long", "not an sbatch option"),
            ("", "not an sbatch option"),
            ("-", "not an sbatch option"),
            ("--=x", "not an sbatch option"),
            ("--time=1:00:00", "use --time"),
            ("-t 1:00:00", "use --time"),
            ("--array=0-3", "use --workers"),
            ("-p big", "use --partition"),
            ("--signal=B:USR1@60", "sets it itself"),
            ("--mem=", "empty value"),
        ] {
            let err = sbatch_arg(bad).unwrap_err();
            assert!(
                err.contains(says) || (says == "quotes" && err.contains("without quotes")),
                "{bad:?}: {err}"
            );
        }
    }

    #[test]
    fn shell_quoting_survives_quotes() {
        assert_eq!(sh("it's"), r"'it'\''s'");
    }
}
