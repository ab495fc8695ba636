//! Database trouble that may pass (connection lost, server restarting, disk
//! full, busy) told from lasting errors, and the backoff the worker waits
//! out an outage with.

use std::time::{Duration, Instant};

use crate::guard;
use crate::store::{DbLocation, Store, StoreError};

/// Whether a store error may pass by itself: the connection was lost or
/// refused, the server is shutting down or starting, the disk is full, the
/// database is busy. Errors of the data or the schema are not.
pub fn is_transient(e: &StoreError) -> bool {
    match e {
        StoreError::Sql { source, .. }
        | StoreError::Unreachable { source, .. }
        | StoreError::ResultRefused { source, .. } => transient_sqlx(source),
        _ => false,
    }
}

/// Whether a store error says that the database's disk is full: SQLite's
/// FULL (13), PostgreSQL's `disk_full` (53100), or the OS's ENOSPC.
pub fn is_disk_full(e: &StoreError) -> bool {
    let source = match e {
        StoreError::Sql { source, .. }
        | StoreError::Unreachable { source, .. }
        | StoreError::ResultRefused { source, .. } => source,
        _ => return false,
    };
    match source {
        sqlx::Error::Database(d) => d.code().is_some_and(|c| {
            c == "53100" || (c.len() != 5 && c.parse::<i64>().is_ok_and(|n| n & 0xff == 13))
        }),
        sqlx::Error::Io(io) => io.kind() == std::io::ErrorKind::StorageFull,
        _ => false,
    }
}

/// Free space [bytes] on the file system that holds `path` (its folder when
/// the file does not exist), `None` where it cannot be asked.
pub fn free_bytes(path: &std::path::Path) -> Option<u64> {
    let at = if path.exists() {
        path
    } else {
        path.parent().filter(|p| !p.as_os_str().is_empty())?
    };
    let st = rustix::fs::statvfs(at).ok()?;
    Some(st.f_bavail.saturating_mul(st.f_frsize))
}

/// "the disk under the database … is full (… free)": the words of a full
/// disk, with where and how much is left.
pub fn disk_full_words(db: &DbLocation) -> String {
    match db {
        DbLocation::Sqlite(path) => match free_bytes(path) {
            Some(free) => format!(
                "the disk under the database {} is full ({} free)",
                path.display(),
                guard::bytes(free)
            ),
            None => format!("the disk under the database {} is full", path.display()),
        },
        DbLocation::Postgres(_) => "the PostgreSQL server's disk is full".to_string(),
    }
}

/// A connection left in a state where it cannot start a transaction.
pub(super) fn poisoned(e: &StoreError) -> bool {
    matches!(
        e,
        StoreError::Sql {
            source: sqlx::Error::InvalidSavePointStatement | sqlx::Error::BeginFailed,
            ..
        }
    )
}

fn transient_sqlx(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::InvalidSavePointStatement | sqlx::Error::BeginFailed => true,
        sqlx::Error::Io(_)
        | sqlx::Error::Tls(_)
        | sqlx::Error::Protocol(_)
        | sqlx::Error::PoolTimedOut
        | sqlx::Error::WorkerCrashed => true,
        sqlx::Error::Database(d) => d.code().is_some_and(|c| transient_code(&c)),
        _ => false,
    }
}

/// PostgreSQL SQLSTATEs and SQLite result codes of passing trouble.
fn transient_code(code: &str) -> bool {
    // A SQLSTATE has five characters (often all digits); SQLite's codes
    // have at most four digits.
    if code.len() != 5
        && let Ok(n) = code.parse::<i64>()
    {
        // SQLite: BUSY, LOCKED, IOERR, FULL, CANTOPEN, PROTOCOL (extended
        // codes carry the primary one in their low byte).
        return matches!(n & 0xff, 5 | 6 | 10 | 13 | 14 | 15);
    }
    // PostgreSQL: connection exceptions, insufficient resources (disk full,
    // too many connections), system errors, operator intervention (admin
    // shutdown, crash shutdown, cannot connect now), serialization failures
    // and deadlocks, a database not accepting connections, lock timeouts.
    ["08", "53", "58", "57P", "40001", "40P01", "55000", "55P03"]
        .iter()
        .any(|p| code.starts_with(p))
}

/// How long the database has been failing, and the next retry delay.
pub(super) struct Outage {
    limit: Duration,
    since: Option<Instant>,
    delay: Duration,
    tries: u32,
}

impl Outage {
    const FIRST: Duration = Duration::from_millis(250);
    const CAP: Duration = Duration::from_secs(10);

    pub(super) fn new(limit: Duration) -> Self {
        Outage {
            limit,
            since: None,
            delay: Self::FIRST,
            tries: 0,
        }
    }

    /// A round succeeded.
    pub(super) fn over(&mut self) {
        if let Some(since) = self.since.take() {
            eprintln!(
                "the database answers again after {:.1} s ({} retries); carrying on",
                since.elapsed().as_secs_f64(),
                self.tries
            );
        }
        self.delay = Self::FIRST;
        self.tries = 0;
    }

    /// A round failed with a transient error: how long to wait before the
    /// next, or the error that ends the worker once the outage has lasted
    /// longer than the limit.
    pub(super) fn next_delay(
        &mut self,
        store: &Store,
        e: &StoreError,
        running: usize,
        round_started: Instant,
    ) -> Result<Duration, StoreError> {
        // The outage began when the failing round did (a PostgreSQL pool
        // waits up to 10 s for a connection before it says so).
        let since = *self.since.get_or_insert(round_started);
        let full = is_disk_full(e).then(|| disk_full_words(store.location()));
        let error = match &full {
            Some(words) => format!("{words}: {}", guard::cut(&error_chain(e), 300)),
            None => guard::cut(&error_chain(e), 300),
        };
        if since.elapsed() > self.limit {
            return Err(StoreError::Outage {
                db: store.location().clone(),
                seconds: since.elapsed().as_secs_f64(),
                running,
                last: error,
                resume: match full {
                    Some(_) => format!(
                        "; once there is space again, start `campaign worker --db {}` again: the database keeps every finished run, and the runs that were going resume from their checkpoints",
                        store.location()
                    ),
                    None => String::new(),
                },
            });
        }
        // Full jitter in [delay/2, delay], doubling up to the cap.
        let jittered = self.delay.mul_f64(0.5 + 0.5 * rand::random::<f64>());
        if self.tries == 0 || self.tries.is_power_of_two() {
            eprintln!(
                "database error ({error}): retrying in {:.1} s, {running} runs keep going (outage {:.0} s of at most {:.0} s, --db-outage-seconds)",
                jittered.as_secs_f64(),
                since.elapsed().as_secs_f64(),
                self.limit.as_secs_f64()
            );
        }
        self.tries += 1;
        self.delay = (self.delay * 2).min(Self::CAP);
        Ok(jittered)
    }
}

/// An error with its causes, each once.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut msg = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let t = c.to_string();
        if !msg.contains(&t) {
            msg.push_str(": ");
            msg.push_str(&t);
        }
        cause = c.source();
    }
    msg
}

#[cfg(test)]
mod tests {
    use super::transient_code;
    use crate::guard::bytes;

    #[test]
    fn free_space_reads_in_the_unit_that_fits() {
        assert_eq!(bytes(12 * 1024), "12 KiB");
        assert_eq!(bytes(3 * 1024 * 1024 + 400 * 1024), "3 MiB");
        assert_eq!(bytes(5 * 1024 * 1024 * 1024), "5.0 GiB");
    }

    #[test]
    fn passing_database_trouble_is_told_from_lasting() {
        // PostgreSQL: refused, admin shutdown, not accepting connections,
        // disk full, too many connections, deadlock.
        for c in [
            "08006", "57P01", "57P03", "55000", "53100", "53300", "40P01",
        ] {
            assert!(transient_code(c), "{c}");
        }
        // PostgreSQL: unique violation, syntax error, undefined table.
        for c in ["23505", "42601", "42P01"] {
            assert!(!transient_code(c), "{c}");
        }
        // SQLite: BUSY, BUSY_SNAPSHOT (517), IOERR_WRITE (778), FULL.
        for c in ["5", "517", "778", "13"] {
            assert!(transient_code(c), "{c}");
        }
        // SQLite: CORRUPT, NOTADB, CONSTRAINT_UNIQUE (2067).
        for c in ["11", "26", "2067"] {
            assert!(!transient_code(c), "{c}");
        }
    }
}
