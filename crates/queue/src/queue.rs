//! The queue's state machine as pure functions over plain data: which runs
//! may be claimed, and what an attempt's outcome does to its run. The store
//! persists what these decide (its claim statement encodes
//! [`is_claimable`]; `store::claim_tests` holds the two together).

use serde::{Deserialize, Serialize};

/// State of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum RunState {
    Queued,
    Running,
    Done,
    Failed,
    Cancelled,
}

impl RunState {
    pub const ALL: [RunState; 5] = [
        RunState::Queued,
        RunState::Running,
        RunState::Done,
        RunState::Failed,
        RunState::Cancelled,
    ];

    pub fn name(self) -> &'static str {
        match self {
            RunState::Queued => "queued",
            RunState::Running => "running",
            RunState::Done => "done",
            RunState::Failed => "failed",
            RunState::Cancelled => "cancelled",
        }
    }

    pub fn parse(s: &str) -> Option<RunState> {
        RunState::ALL.into_iter().find(|r| r.name() == s)
    }

    /// Done, failed or cancelled: nothing more will happen to it.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            RunState::Done | RunState::Failed | RunState::Cancelled
        )
    }
}

/// What the queue knows of a run when deciding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunTicket {
    pub state: RunState,
    pub attempts: u32,
    pub max_attempts: u32,
    /// Unix ms; `None` when not leased.
    pub lease_expires_at: Option<i64>,
    /// Unix ms before which a retry must not start.
    pub next_attempt_at: i64,
}

/// A run can be claimed when it is queued and its retry time has come, or
/// when it is running under a lease that has expired (its worker is gone).
pub fn is_claimable(t: &RunTicket, now: i64) -> bool {
    match t.state {
        RunState::Queued => t.next_attempt_at <= now,
        RunState::Running => t.lease_expires_at.is_some_and(|e| e < now),
        _ => false,
    }
}

/// How an attempt ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The run finished and its result is stored.
    Done,
    /// Stopped by SIGINT/SIGTERM after checkpointing: not the run's fault.
    Interrupted,
    /// The run failed with this error.
    Failed(String),
}

impl Outcome {
    pub fn name(&self) -> &'static str {
        match self {
            Outcome::Done => "done",
            Outcome::Interrupted => "interrupted",
            Outcome::Failed(_) => "failed",
        }
    }
}

/// What an outcome does to its run.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub state: RunState,
    pub attempts: u32,
    pub next_attempt_at: i64,
    pub last_error: Option<String>,
}

/// Delay before retry number `attempts + 1` [ms]: `base · 2^(attempts − 1)`,
/// at most one hour.
pub fn backoff_ms(attempts: u32, base_ms: i64) -> i64 {
    let doublings = attempts.saturating_sub(1).min(20);
    (base_ms.saturating_mul(1 << doublings)).min(3_600_000)
}

/// The run after an attempt (counted at claim) ended with `outcome`.
/// An interruption gives the attempt back; a failure retries with backoff
/// until `max_attempts`, then fails the run.
pub fn after_attempt(
    t: &RunTicket,
    outcome: &Outcome,
    now: i64,
    backoff_base_ms: i64,
) -> Transition {
    match outcome {
        Outcome::Done => Transition {
            state: RunState::Done,
            attempts: t.attempts,
            next_attempt_at: now,
            last_error: None,
        },
        Outcome::Interrupted => Transition {
            state: RunState::Queued,
            attempts: t.attempts.saturating_sub(1),
            next_attempt_at: now,
            last_error: None,
        },
        Outcome::Failed(error) if t.attempts >= t.max_attempts => Transition {
            state: RunState::Failed,
            attempts: t.attempts,
            next_attempt_at: now,
            last_error: Some(error.clone()),
        },
        Outcome::Failed(error) => Transition {
            state: RunState::Queued,
            attempts: t.attempts,
            next_attempt_at: now + backoff_ms(t.attempts, backoff_base_ms),
            last_error: Some(error.clone()),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ticket(state: RunState, attempts: u32) -> RunTicket {
        RunTicket {
            state,
            attempts,
            max_attempts: 3,
            lease_expires_at: None,
            next_attempt_at: 0,
        }
    }

    #[test]
    fn claimable_runs() {
        assert!(is_claimable(&ticket(RunState::Queued, 0), 0));
        let mut later = ticket(RunState::Queued, 1);
        later.next_attempt_at = 100;
        assert!(!is_claimable(&later, 99));
        assert!(is_claimable(&later, 100));
        let mut leased = ticket(RunState::Running, 1);
        leased.lease_expires_at = Some(50);
        assert!(!is_claimable(&leased, 50));
        assert!(is_claimable(&leased, 51));
        for s in [RunState::Done, RunState::Failed, RunState::Cancelled] {
            assert!(!is_claimable(&ticket(s, 1), i64::MAX));
        }
    }

    #[test]
    fn failures_retry_with_backoff_then_fail() {
        let t = after_attempt(
            &ticket(RunState::Running, 1),
            &Outcome::Failed("boom".into()),
            1000,
            500,
        );
        assert_eq!((t.state, t.next_attempt_at), (RunState::Queued, 1500));
        let t = after_attempt(
            &ticket(RunState::Running, 2),
            &Outcome::Failed("boom".into()),
            1000,
            500,
        );
        assert_eq!(t.next_attempt_at, 2000);
        let t = after_attempt(
            &ticket(RunState::Running, 3),
            &Outcome::Failed("boom".into()),
            1000,
            500,
        );
        assert_eq!(t.state, RunState::Failed);
        assert_eq!(t.last_error.as_deref(), Some("boom"));
    }

    #[test]
    fn interruption_gives_the_attempt_back() {
        let t = after_attempt(&ticket(RunState::Running, 2), &Outcome::Interrupted, 7, 500);
        assert_eq!(
            (t.state, t.attempts, t.next_attempt_at),
            (RunState::Queued, 1, 7)
        );
    }

    #[test]
    fn backoff_is_capped() {
        assert_eq!(backoff_ms(1, 1000), 1000);
        assert_eq!(backoff_ms(4, 1000), 8000);
        assert_eq!(backoff_ms(40, 1000), 3_600_000);
    }
}
