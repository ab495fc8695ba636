//! The worker's lines: the one it prints for each ended attempt, the one
//! that opens each attempt in run.log, and the reason for a failure read
//! back from the end of run.log.

use std::path::Path;

use crate::guard;
use crate::queue::Outcome;
use crate::store::ClaimedRun;
use granular_physics::run::result::RunResult;

/// The worker's line for an ended attempt: `done demo 3d Ψ=0.419 seed 1:
/// 4 min 38 s, k = 0.90 [0.85, 0.94]`, `failed … (attempt 1/2, queued
/// again): ERROR`, `interrupted …: checkpointed after 2 min 01 s, queued
/// again`, `lease lost: …`. `attempt_wall_s` is this attempt's wall time
/// [s]; a done run reports its result's (over all attempts).
pub(super) fn finished_line(
    claim: &ClaimedRun,
    outcome: &Outcome,
    result: Option<&RunResult>,
    kept: bool,
    attempt_wall_s: f64,
) -> String {
    use crate::display::duration;
    let run = format!(
        "{} {} Ψ={} seed {}",
        claim.campaign, claim.spec.domain, claim.spec.psi, claim.spec.seed
    );
    if !kept {
        return format!(
            "lease lost: {run} after {} (cancelled, or another worker has it now)",
            duration(attempt_wall_s)
        );
    }
    match outcome {
        Outcome::Done => match result {
            Some(r) => format!("done {run}: {}, {}", duration(r.wall_time_s), r.k_summary()),
            None => format!("done {run}: {} (this attempt)", duration(attempt_wall_s)),
        },
        Outcome::Interrupted => format!(
            "interrupted {run}: checkpointed after {}, queued again",
            duration(attempt_wall_s)
        ),
        Outcome::Failed(error) => format!(
            "failed {run} (attempt {}/{}, {}) after {}: {}",
            claim.attempt,
            claim.max_attempts,
            if claim.attempt < claim.max_attempts {
                "queued again"
            } else {
                "no attempt left"
            },
            duration(attempt_wall_s),
            guard::cut(error, 300)
        ),
    }
}

/// The worker's line that opens each attempt in run.log.
pub(super) const ATTEMPT_LINE: &str = "worker: attempt ";

/// Why a run's log says its latest attempt failed: the message of a panic,
/// else the last line that is neither Rust's backtrace hint nor a progress
/// (info) line, cut to 500 characters.
pub(super) fn log_tail(path: &Path) -> String {
    use std::io::{Read, Seek, SeekFrom};
    // Only the end of a long log matters, and no more than that is read (a
    // log that is a device, such as /dev/full, never ends).
    const TAIL: u64 = 64 * 1024;
    let Ok(mut file) = std::fs::File::open(path) else {
        return String::new();
    };
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    if file
        .seek(SeekFrom::Start(len.saturating_sub(TAIL)))
        .is_err()
    {
        return String::new();
    }
    let mut bytes = Vec::new();
    if file.take(TAIL).read_to_end(&mut bytes).is_err() {
        return String::new();
    }
    let text = String::from_utf8_lossy(&bytes);
    let tail = text.trim_start_matches('\0');
    // The latest attempt's lines only.
    let tail = match tail.rfind(&format!("\n{ATTEMPT_LINE}")) {
        Some(i) => &tail[i + 1..],
        None => tail,
    };
    let lines: Vec<&str> = tail
        .lines()
        .map(str::trim_end)
        .filter(|l| !l.trim().is_empty() && !l.starts_with(ATTEMPT_LINE) && !is_info_line(l))
        .collect();
    let panic = lines.iter().rposition(|l| l.contains("panicked at"));
    let line = match panic {
        Some(i) => match lines.get(i + 1) {
            Some(message) if !message.starts_with("note: ") => format!("panic: {message}"),
            _ => lines[i].to_string(),
        },
        None => lines
            .iter()
            .rev()
            .find(|l| !l.starts_with("note: run with `RUST_BACKTRACE"))
            .map(|l| l.to_string())
            .unwrap_or_default(),
    };
    guard::cut(&line, 500)
}

/// A tracing line of level INFO (`2025-03-01T14:05:09.123456Z  INFO …`):
/// progress, not a reason for a failure.
fn is_info_line(line: &str) -> bool {
    let mut words = line.split_whitespace();
    words
        .next()
        .is_some_and(|t| t.ends_with('Z') && t.contains('T'))
        && words.next() == Some("INFO")
}

#[cfg(test)]
mod tests {
    use super::log_tail;
    use granular_physics::run::dir::RunDir;

    #[test]
    fn a_failure_is_told_by_the_latest_attempt_not_its_progress() {
        let dir = std::env::temp_dir().join(format!("gc-log-tail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = RunDir::new(&dir).log();
        std::fs::write(
            &log,
            "worker: attempt 1/2 of c 2d Ψ=0.9 seed 1 started …\n\
             error: simulation failed: overlap\n\
             worker: attempt 2/2 of c 2d Ψ=0.9 seed 1 started …\n\
             2025-03-01T14:05:09.123456Z  INFO fill 0% t = 0.0000 s, top force 0.0 N, wall 0 s\n",
        )
        .unwrap();
        // Killed without a word: nothing of the first attempt, no progress.
        assert_eq!(log_tail(&log), "");
        std::fs::write(
            &log,
            "worker: attempt 1/2 of c 2d Ψ=0.9 seed 1 started …\n\
             2025-03-01T14:05:09.123456Z  INFO settle 40% t = 0.1 s\n\
             2025-03-01T14:05:10.123456Z  WARN slow\n\
             error: simulation failed: overlap\n",
        )
        .unwrap();
        assert_eq!(log_tail(&log), "error: simulation failed: overlap");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
