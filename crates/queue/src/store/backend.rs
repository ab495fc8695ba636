//! The two database engines behind [`super::Store`] and what differs between
//! them: where the database is, how to connect, its migrations, how a write
//! transaction starts, row locks and catalogue queries. Every other
//! statement is shared SQL with `$N` placeholders, which both SQLite and
//! PostgreSQL accept.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use sqlx::AnyPool;
use sqlx::any::{AnyConnectOptions, AnyPoolOptions};
use sqlx::migrate::Migrator;
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{ConnectOptions, Executor};

/// Migrations of the embedded SQLite database.
pub static SQLITE_MIGRATOR: Migrator = sqlx::migrate!("migrations/sqlite");
/// Migrations of a shared PostgreSQL database (same schema versions).
pub static POSTGRES_MIGRATOR: Migrator = sqlx::migrate!("migrations/postgres");

/// A database engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

impl Backend {
    /// This engine's migrations.
    pub fn migrator(self) -> &'static Migrator {
        match self {
            Backend::Sqlite => &SQLITE_MIGRATOR,
            Backend::Postgres => &POSTGRES_MIGRATOR,
        }
    }

    /// Statement that opens a write transaction. SQLite takes the write
    /// lock at once (`IMMEDIATE`), so two writers never deadlock upgrading
    /// read locks; PostgreSQL locks rows as it goes.
    pub fn begin_write(self) -> &'static str {
        match self {
            Backend::Sqlite => "BEGIN IMMEDIATE",
            Backend::Postgres => "BEGIN",
        }
    }

    /// Statement that opens a read transaction whose reads all see one
    /// snapshot: SQLite's deferred `BEGIN` (its first read fixes the WAL
    /// snapshot), PostgreSQL's `REPEATABLE READ`.
    pub fn begin_snapshot(self) -> &'static str {
        match self {
            Backend::Sqlite => "BEGIN",
            Backend::Postgres => "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY",
        }
    }

    /// Suffix of the claim's inner `SELECT … FROM runs r …`: on PostgreSQL
    /// concurrent claimers skip the rows another transaction is claiming
    /// instead of queueing behind it; SQLite has one writer at a time.
    pub fn skip_locked_runs(self) -> &'static str {
        match self {
            Backend::Sqlite => "",
            Backend::Postgres => " FOR UPDATE OF r SKIP LOCKED",
        }
    }

    /// Suffix of a `SELECT` whose rows the transaction will update.
    pub fn lock_rows(self) -> &'static str {
        match self {
            Backend::Sqlite => "",
            Backend::Postgres => " FOR UPDATE",
        }
    }

    /// Statement that serialises submissions (a transaction-scoped advisory
    /// lock on PostgreSQL; SQLite's `BEGIN IMMEDIATE` already does).
    pub fn serialize_submissions(self) -> Option<&'static str> {
        match self {
            Backend::Sqlite => None,
            Backend::Postgres => Some("SELECT pg_advisory_xact_lock(7305729184500341) IS NULL"),
        }
    }

    /// Statement that marks a database as this program's (SQLite's
    /// `application_id` in the file header).
    pub fn mark_as_ours(self) -> Option<&'static str> {
        match self {
            Backend::Sqlite => Some("PRAGMA application_id = 1195593040"),
            Backend::Postgres => None,
        }
    }

    /// Query with one text column, non-empty when sqlx's migration table
    /// exists.
    pub fn migrations_table_query(self) -> &'static str {
        match self {
            Backend::Sqlite => {
                "SELECT name FROM sqlite_master WHERE type = 'table' AND name = '_sqlx_migrations'"
            }
            Backend::Postgres => {
                "SELECT CAST(table_name AS TEXT) FROM information_schema.tables
                 WHERE table_schema = current_schema() AND table_name = '_sqlx_migrations'"
            }
        }
    }
}

/// SQLite `application_id` of a campaign database: "GCMP" (the value
/// [`Backend::mark_as_ours`] writes; a unit test holds the two together).
pub const APPLICATION_ID: i32 = 0x4743_4d50;

/// Look at a SQLite file before anything is allowed to change it, within
/// about two seconds: a file that is not SQLite, is truncated, malformed or
/// unreadable is refused with the real cause (a main file shorter than its
/// header says is truncated only when SQLite cannot read it whole: in WAL
/// mode the missing pages may be in the -wal file); so is a database that is not
/// empty and not this program's (another `application_id`, or tables but
/// no campaign queue). The file is only read (a read-only connection), so
/// a refused file is left byte-identical. A missing or empty file passes.
pub async fn inspect_sqlite(path: &Path) -> Result<(), String> {
    use sqlx::{Connection, Row};
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(format!("cannot read it: {e}")),
    };
    if meta.is_dir() {
        return Err("it is a folder, not a SQLite file".into());
    }
    if meta.len() == 0 {
        return Ok(());
    }
    // A writer in another process (a first submission, a WAL checkpoint)
    // writes page 1 with the new page count before the pages that extend
    // the file, so a healthy database can look truncated for a few
    // milliseconds. Only a shortfall that lasts is a truncated file.
    let mut looks = read_header_and_length(path)?;
    for _ in 0..TRUNCATION_RECHECKS {
        if looks.missing_bytes().is_none() {
            break;
        }
        tokio::time::sleep(TRUNCATION_RECHECK_INTERVAL).await;
        looks = read_header_and_length(path)?;
    }
    let options = SqliteConnectOptions::new()
        .filename(path)
        .read_only(true)
        .busy_timeout(Duration::from_secs(2));
    if let Some(expected) = looks.missing_bytes() {
        // The main file alone is not the database: in WAL mode its pages
        // may be in the -wal file, as after a checkpoint that a full disk
        // cut short (page 1 written with the new page count, the file not
        // grown). Only what SQLite itself cannot read is truncated; without
        // a WAL nothing can hold the missing pages, and SQLite is not asked
        // (it would create an empty WAL beside the refused file).
        let wal = wal_path(path);
        let wal_bytes = std::fs::metadata(&wal).map(|m| m.len()).unwrap_or(0);
        let truncated = |why: String| {
            format!(
                "it is truncated: the file has {} bytes, its header says {} pages of {} bytes ({expected} bytes), {why}; restore it from a copy",
                looks.length, looks.pages, looks.page_size
            )
        };
        if wal_bytes == 0 {
            return Err(truncated(format!(
                "and there is no WAL ({}) that could hold the rest",
                wal.display()
            )));
        }
        if let Err(why) = sqlite_checks_clean(&options).await {
            return Err(truncated(format!(
                "and SQLite cannot read it whole with its WAL ({why})"
            )));
        }
        tracing::debug!(
            "{}: {} bytes, its header says {expected}: the rest is in its WAL, and SQLite checks it clean",
            path.display(),
            looks.length
        );
    }
    let mut conn = tokio::time::timeout(
        Duration::from_secs(2),
        sqlx::SqliteConnection::connect_with(&options),
    )
    .await
    .map_err(|_| "it cannot be opened within 2 s".to_string())?
    .map_err(|e| format!("cannot open it: {e}{}", read_only_hint(path)))?;
    let looked = async {
        let app: i64 = sqlx::query_scalar("PRAGMA application_id")
            .fetch_one(&mut conn)
            .await?;
        let tables: Vec<String> = sqlx::query(
            "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name",
        )
        .fetch_all(&mut conn)
        .await?
        .iter()
        .map(|r| r.get::<String, _>(0))
        .collect();
        Ok::<_, sqlx::Error>((app, tables))
    };
    let looked = tokio::time::timeout(Duration::from_secs(2), looked).await;
    let _ = conn.close().await;
    let (app, tables) = looked
        .map_err(|_| "it cannot be read within 2 s (locked by another program?)".to_string())?
        .map_err(|e| format!("cannot read it: {e}{}", read_only_hint(path)))?;
    let ours = app == APPLICATION_ID as i64
        || (app == 0
            && (tables.is_empty()
                || tables.iter().any(|t| t == "_sqlx_migrations")
                    && tables.iter().any(|t| t == "campaigns")));
    if !ours {
        return Err(format!(
            "it belongs to another program (application_id {app:#x}, tables {}): campaign does not touch it; pass another --db",
            crate::guard::cut(&tables.join(", "), 200)
        ));
    }
    Ok(())
}

/// The -wal file of a SQLite database.
fn wal_path(path: &Path) -> PathBuf {
    let mut wal = path.as_os_str().to_owned();
    wal.push("-wal");
    PathBuf::from(wal)
}

/// Ask SQLite whether a database reads whole: a read-only connection (the
/// file and its WAL are left as they are) and `PRAGMA quick_check`, within
/// [`QUICK_CHECK_LIMIT`]. `Err` says what SQLite answered.
async fn sqlite_checks_clean(options: &SqliteConnectOptions) -> Result<(), String> {
    use sqlx::Connection;
    let checked = async {
        let mut conn = sqlx::SqliteConnection::connect_with(options).await?;
        let lines: Vec<String> = sqlx::query_scalar("PRAGMA quick_check")
            .fetch_all(&mut conn)
            .await?;
        let _ = conn.close().await;
        Ok::<_, sqlx::Error>(lines)
    };
    match tokio::time::timeout(QUICK_CHECK_LIMIT, checked).await {
        Err(_) => Err(format!(
            "its check did not end within {} s",
            QUICK_CHECK_LIMIT.as_secs()
        )),
        Ok(Err(e)) => Err(e.to_string()),
        Ok(Ok(lines)) if lines.len() == 1 && lines[0] == "ok" => Ok(()),
        Ok(Ok(lines)) => Err(format!(
            "quick_check: {}",
            crate::guard::cut(&lines.join("; "), 300)
        )),
    }
}

/// How long SQLite's check of a file that looks truncated may take: the
/// check reads every page (a 10,000-run campaign's database in well under
/// a second); a larger limit than the 2 s of the rest of the inspection,
/// which it needs only after a full disk or a damaged copy.
const QUICK_CHECK_LIMIT: Duration = Duration::from_secs(20);

/// How often, and how far apart, a file that looks shorter than its header
/// says is read again before it is called truncated: 6 × 50 ms outlasts any
/// write of a campaign database by far, and stays well inside the 2 s the
/// inspection may take.
const TRUNCATION_RECHECKS: usize = 6;
const TRUNCATION_RECHECK_INTERVAL: Duration = Duration::from_millis(50);

/// What the first 100 bytes of a SQLite file and its length say about its size.
struct HeaderAndLength {
    /// Bytes of the file, from its metadata.
    length: u64,
    /// Bytes per page (the header's 1 means 65,536).
    page_size: u64,
    /// Pages the header counts.
    pages: u64,
    /// Whether the page count is valid: the header's "version valid for"
    /// equals its change counter (older writers leave it stale).
    count_valid: bool,
}

impl HeaderAndLength {
    /// The length the header asks for, when the file is shorter.
    fn missing_bytes(&self) -> Option<u64> {
        let expected = self.page_size * self.pages;
        (self.count_valid && self.pages > 0 && self.length < expected).then_some(expected)
    }
}

/// Read a SQLite file's header and length; an error says the file is not
/// SQLite or cannot be read.
fn read_header_and_length(path: &Path) -> Result<HeaderAndLength, String> {
    use std::io::Read;
    let mut header = [0u8; 100];
    let mut f = std::fs::File::open(path).map_err(|e| format!("cannot read it: {e}"))?;
    let mut got = 0;
    while got < header.len() {
        match f.read(&mut header[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) => return Err(format!("cannot read it: {e}")),
        }
    }
    if got < header.len() || &header[..16] != b"SQLite format 3\0" {
        return Err(format!(
            "it is not a SQLite database (its first {got} bytes are not SQLite's header): pass the campaign database with --db"
        ));
    }
    let length = f
        .metadata()
        .map_err(|e| format!("cannot read it: {e}"))?
        .len();
    Ok(HeaderAndLength {
        length,
        page_size: match u16::from_be_bytes([header[16], header[17]]) {
            1 => 65_536,
            n => n as u64,
        },
        pages: u32::from_be_bytes([header[28], header[29], header[30], header[31]]) as u64,
        count_valid: header[92..96] == header[24..28],
    })
}

/// Why SQLite may be unable to open a file: it (or its folder, where the
/// WAL's -wal and -shm files go) cannot be written.
fn read_only_hint(path: &Path) -> String {
    if let Err(e) = std::fs::OpenOptions::new().append(true).open(path) {
        return format!(" (the file cannot be written: {e})");
    }
    let folder = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let probe = folder.join(format!(".campaign-write-test-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            String::new()
        }
        Err(e) => format!(
            " (its folder {} cannot be written, and SQLite's WAL needs to: {e})",
            folder.display()
        ),
    }
}

/// Where the campaign database is, from `--db` / `CAMPAIGN_DB`: a
/// `postgres://` (or `postgresql://`) URL, or else a SQLite file (a path, or
/// a `sqlite:` URL).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DbLocation {
    Sqlite(PathBuf),
    Postgres(String),
}

impl FromStr for DbLocation {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        if s.is_empty() {
            return Err(
                "the database location is empty: pass a SQLite file or a postgres:// URL".into(),
            );
        }
        if s.starts_with("postgres://") || s.starts_with("postgresql://") {
            url::Url::parse(s).map_err(|e| {
                format!("'{}' is not a valid PostgreSQL URL ({e}): write postgres://USER@HOST:PORT/DATABASE", redact(s))
            })?;
            return Ok(DbLocation::Postgres(s.to_string()));
        }
        if let Some(rest) = s
            .strip_prefix("sqlite://")
            .or_else(|| s.strip_prefix("sqlite:"))
        {
            return Ok(DbLocation::Sqlite(PathBuf::from(rest)));
        }
        if s.contains("://") {
            return Err(format!(
                "unsupported database URL '{}': use a SQLite file path or a postgres:// URL",
                redact(s)
            ));
        }
        Ok(DbLocation::Sqlite(PathBuf::from(s)))
    }
}

impl From<&Path> for DbLocation {
    fn from(p: &Path) -> Self {
        DbLocation::Sqlite(p.to_path_buf())
    }
}

/// Shown in messages: the path, or the URL without its password.
impl fmt::Display for DbLocation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DbLocation::Sqlite(p) => write!(f, "{}", p.display()),
            DbLocation::Postgres(u) => write!(f, "{}", redact(u)),
        }
    }
}

/// A URL with its password replaced by `***`.
pub fn redact(url: &str) -> String {
    match url::Url::parse(url) {
        Ok(mut u) if u.password().is_some() => {
            let _ = u.set_password(Some("***"));
            u.to_string()
        }
        Ok(u) => u.to_string(),
        Err(_) => url.split('@').next_back().unwrap_or("").to_string(),
    }
}

impl DbLocation {
    pub fn backend(&self) -> Backend {
        match self {
            DbLocation::Sqlite(_) => Backend::Sqlite,
            DbLocation::Postgres(_) => Backend::Postgres,
        }
    }

    /// Whether there may be a database to open: a SQLite file must exist;
    /// a server is asked when connecting.
    pub fn may_exist(&self) -> bool {
        match self {
            DbLocation::Sqlite(p) => p.exists(),
            DbLocation::Postgres(_) => true,
        }
    }

    /// Default folder of the run directories: `runs/` beside a SQLite
    /// file, `./runs` for a server.
    pub fn default_runs_dir(&self) -> PathBuf {
        match self {
            DbLocation::Sqlite(p) => p
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."))
                .join("runs"),
            DbLocation::Postgres(_) => PathBuf::from("runs"),
        }
    }

    /// The location as other processes (cluster jobs) should be given it:
    /// an absolute SQLite path, or the URL without its password (which
    /// belongs in `~/.pgpass`, not in job scripts).
    pub fn for_jobs(&self) -> String {
        match self {
            DbLocation::Sqlite(p) => std::path::absolute(p)
                .unwrap_or_else(|_| p.clone())
                .display()
                .to_string(),
            DbLocation::Postgres(u) => match url::Url::parse(u) {
                Ok(mut url) => {
                    let _ = url.set_password(None);
                    url.to_string()
                }
                Err(_) => u.clone(),
            },
        }
    }

    /// Whether the URL carries a password.
    pub fn has_password(&self) -> bool {
        match self {
            DbLocation::Sqlite(_) => false,
            DbLocation::Postgres(u) => url::Url::parse(u).is_ok_and(|u| u.password().is_some()),
        }
    }

    /// Connect a pool. SQLite: WAL journal, `synchronous = NORMAL`, 30 s
    /// busy timeout, foreign keys, on every pooled connection; the file is
    /// created only if `create`.
    pub async fn connect(&self, create: bool) -> Result<AnyPool, sqlx::Error> {
        sqlx::any::install_default_drivers();
        match self {
            DbLocation::Sqlite(path) => {
                const PRAGMAS: &str = "PRAGMA busy_timeout = 30000; PRAGMA journal_mode = WAL;
                                 PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;";
                let url = SqliteConnectOptions::new()
                    .filename(path)
                    .create_if_missing(create)
                    .to_url_lossy();
                let options = AnyConnectOptions::from_url(&url)?;
                // One connection first: a file that cannot take the pragmas
                // (read-only file or folder) is reported at once with its
                // cause; the pool would retry it until its timeout and then
                // say only "pool timed out".
                set_pragmas_on_a_probe(&options, PRAGMAS).await?;
                AnyPoolOptions::new()
                    .max_connections(4)
                    .after_connect(|conn, _| {
                        Box::pin(async move {
                            conn.execute(PRAGMAS).await?;
                            Ok(())
                        })
                    })
                    .connect_with(options)
                    .await
            }
            DbLocation::Postgres(url) => {
                AnyPoolOptions::new()
                    .max_connections(4)
                    .acquire_timeout(Duration::from_secs(10))
                    .connect(url)
                    .await
            }
        }
    }
}

/// How often, and how far apart, the first connection retries its pragmas
/// when SQLite answers "database is locked" (see
/// [`set_pragmas_on_a_probe`]): 10 s in all.
const PRAGMA_RETRIES: u32 = 200;
const PRAGMA_RETRY_INTERVAL: Duration = Duration::from_millis(50);

/// Open one connection, set `pragmas` on it and close it, retrying while
/// SQLite answers "database is locked" (code 5). Switching a new file to
/// the WAL journal needs its exclusive lock, and SQLite can refuse that at
/// once, without waiting out the busy timeout, while another process is
/// creating or converting the same file: six concurrent first `submit`s
/// failed so in 2 of 150 rounds. Every other error is returned at once.
async fn set_pragmas_on_a_probe(
    options: &AnyConnectOptions,
    pragmas: &str,
) -> Result<(), sqlx::Error> {
    let locked = |e: &sqlx::Error| {
        e.as_database_error()
            .and_then(|d| d.code())
            .is_some_and(|code| code == "5")
    };
    let mut tries = 0;
    loop {
        let attempt = async {
            let mut probe =
                <sqlx::AnyConnection as sqlx::Connection>::connect_with(options).await?;
            probe.execute(pragmas).await?;
            sqlx::Connection::close(probe).await
        };
        match attempt.await {
            Err(e) if locked(&e) && tries < PRAGMA_RETRIES => {
                tries += 1;
                tokio::time::sleep(PRAGMA_RETRY_INTERVAL).await;
            }
            outcome => return outcome,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locations_parse_by_scheme() {
        assert_eq!(
            "runs/c.db".parse::<DbLocation>().unwrap(),
            DbLocation::Sqlite("runs/c.db".into())
        );
        assert_eq!(
            "sqlite:///tmp/c.db".parse::<DbLocation>().unwrap(),
            DbLocation::Sqlite("/tmp/c.db".into())
        );
        let pg: DbLocation = "postgres://u:secret@db.example:5433/sweep".parse().unwrap();
        assert_eq!(pg.backend(), Backend::Postgres);
        assert!(pg.has_password());
        assert!(!pg.to_string().contains("secret"), "{pg}");
        assert!(!pg.for_jobs().contains("secret"), "{}", pg.for_jobs());
        assert!(
            pg.for_jobs()
                .starts_with("postgres://u@db.example:5433/sweep")
        );
        let err = "mysql://h/db".parse::<DbLocation>().unwrap_err();
        assert!(err.contains("postgres://"), "{err}");
        assert!("".parse::<DbLocation>().is_err());
    }

    #[test]
    fn the_mark_is_the_application_id() {
        let mark = Backend::Sqlite.mark_as_ours().unwrap();
        assert!(mark.ends_with(&APPLICATION_ID.to_string()), "{mark}");
    }

    #[test]
    fn sqlite_runs_dir_is_beside_the_file() {
        let db: DbLocation = "/data/sweep/c.db".parse().unwrap();
        assert_eq!(db.default_runs_dir(), PathBuf::from("/data/sweep/runs"));
        let db: DbLocation = "c.db".parse().unwrap();
        assert_eq!(db.default_runs_dir(), PathBuf::from("./runs"));
    }
}
