//! The campaign database a test runs against: a SQLite file in the test's
//! scratch folder, or a fresh database on the PostgreSQL server named by
//! `CAMPAIGN_TEST_POSTGRES_URL` (see scripts/pg-test-server.sh). Without
//! that variable the PostgreSQL variants are skipped with a message, unless
//! `CAMPAIGN_REQUIRE_POSTGRES=1` (set by .ci/run) makes that a failure.

use std::path::{Path, PathBuf};

use sqlx::Connection;

/// A scratch folder unique to this test process and name.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gc-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub enum TestDb {
    Sqlite(PathBuf),
    Postgres(String),
}

fn block_on<T>(f: impl std::future::Future<Output = T>) -> T {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
        .block_on(f)
}

impl TestDb {
    pub fn sqlite(dir: &Path) -> TestDb {
        TestDb::Sqlite(dir.join("c.db"))
    }

    /// A new, empty PostgreSQL database for this test, or `None` (skip)
    /// when no server is configured.
    pub fn postgres(name: &str) -> Option<TestDb> {
        let Ok(admin) = std::env::var("CAMPAIGN_TEST_POSTGRES_URL") else {
            assert!(
                std::env::var("CAMPAIGN_REQUIRE_POSTGRES").is_err(),
                "CAMPAIGN_REQUIRE_POSTGRES is set but CAMPAIGN_TEST_POSTGRES_URL is not: start a server with scripts/pg-test-server.sh"
            );
            eprintln!(
                "skipped: set CAMPAIGN_TEST_POSTGRES_URL (scripts/pg-test-server.sh) to run the PostgreSQL variant"
            );
            return None;
        };
        let db = format!("gc_{}_{name}", std::process::id());
        block_on(async {
            let mut conn = sqlx::PgConnection::connect(&admin).await.unwrap();
            sqlx::Executor::execute(
                &mut conn,
                format!("DROP DATABASE IF EXISTS {db} WITH (FORCE)").as_str(),
            )
            .await
            .unwrap();
            sqlx::Executor::execute(&mut conn, format!("CREATE DATABASE {db}").as_str())
                .await
                .unwrap();
            conn.close().await.unwrap();
        });
        let mut url = url::Url::parse(&admin).unwrap();
        url.set_path(&db);
        Some(TestDb::Postgres(url.to_string()))
    }

    /// The `--db` argument.
    pub fn arg(&self) -> String {
        match self {
            TestDb::Sqlite(p) => p.display().to_string(),
            TestDb::Postgres(u) => u.clone(),
        }
    }

    fn url(&self) -> String {
        match self {
            TestDb::Sqlite(p) => format!("sqlite://{}", p.display()),
            TestDb::Postgres(u) => u.clone(),
        }
    }

    /// Value of a `SELECT COUNT(*) …`-like query returning one integer.
    pub fn count(&self, sql: &str) -> i64 {
        let url = self.url();
        block_on(async {
            sqlx::any::install_default_drivers();
            let mut conn = sqlx::AnyConnection::connect(&url).await.unwrap();
            let n: i64 = sqlx::query_scalar(sql).fetch_one(&mut conn).await.unwrap();
            conn.close().await.unwrap();
            n
        })
    }

    /// Run one statement.
    pub fn execute(&self, sql: &str) {
        let url = self.url();
        block_on(async {
            sqlx::any::install_default_drivers();
            let mut conn = sqlx::AnyConnection::connect(&url).await.unwrap();
            sqlx::query(sql).execute(&mut conn).await.unwrap();
            conn.close().await.unwrap();
        })
    }

    /// Run one statement on a SQLite file, creating it if needed.
    pub fn execute_creating(&self, sql: &str) {
        let TestDb::Sqlite(p) = self else {
            panic!("execute_creating is for SQLite files")
        };
        let url = format!("sqlite://{}?mode=rwc", p.display());
        block_on(async {
            sqlx::any::install_default_drivers();
            let mut conn = sqlx::AnyConnection::connect(&url).await.unwrap();
            sqlx::query(sql).execute(&mut conn).await.unwrap();
            conn.close().await.unwrap();
        })
    }

    /// Apply the migrations of a folder (an older schema, for upgrade
    /// tests), creating a SQLite file if needed.
    pub fn migrate_with(&self, folder: &Path) {
        let url = match self {
            TestDb::Sqlite(p) => format!("sqlite://{}?mode=rwc", p.display()),
            TestDb::Postgres(u) => u.clone(),
        };
        let folder = folder.to_path_buf();
        block_on(async move {
            sqlx::any::install_default_drivers();
            let migrator = sqlx::migrate::Migrator::new(folder).await.unwrap();
            let mut conn = sqlx::AnyConnection::connect(&url).await.unwrap();
            migrator.run(&mut conn).await.unwrap();
            conn.close().await.unwrap();
        })
    }

    /// PostgreSQL only: the database stops accepting connections and its
    /// sessions are killed (as in a server restart), until `end_outage`.
    /// Other tests' databases on the same server are not affected.
    pub fn begin_outage(&self) -> String {
        let TestDb::Postgres(u) = self else {
            panic!("outages are simulated on PostgreSQL")
        };
        let name = url::Url::parse(u)
            .unwrap()
            .path()
            .trim_start_matches('/')
            .to_string();
        admin(&[
            format!("ALTER DATABASE {name} ALLOW_CONNECTIONS false"),
            format!(
                "SELECT COUNT(pg_terminate_backend(pid)) FROM pg_stat_activity WHERE datname = '{name}'"
            ),
        ]);
        name
    }

    pub fn end_outage(&self, name: String) {
        admin(&[format!("ALTER DATABASE {name} ALLOW_CONNECTIONS true")]);
    }

    /// An outage of `length`, sessions killed every 100 ms meanwhile.
    pub fn outage(&self, length: std::time::Duration) {
        let start = std::time::Instant::now();
        let name = self.begin_outage();
        while start.elapsed() < length {
            admin(&[format!(
                "SELECT COUNT(pg_terminate_backend(pid)) FROM pg_stat_activity WHERE datname = '{name}'"
            )]);
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        self.end_outage(name);
    }

    /// Record a migration from a later build (version 999).
    pub fn pretend_newer_schema(&self) {
        self.execute(match self {
            TestDb::Sqlite(_) => {
                "INSERT INTO _sqlx_migrations (version, description, success, checksum, execution_time) VALUES (999, 'future', 1, x'00', 0)"
            }
            TestDb::Postgres(_) => {
                "INSERT INTO _sqlx_migrations (version, description, success, checksum, execution_time) VALUES (999, 'future', TRUE, '\\x00'::bytea, 0)"
            }
        });
    }

    /// Something that changes when anything is written: the SQLite file's
    /// bytes; on PostgreSQL the row counts and latest update times.
    pub fn fingerprint(&self) -> String {
        match self {
            TestDb::Sqlite(p) => {
                let bytes = std::fs::read(p).unwrap();
                format!("{} bytes, {:x}", bytes.len(), fnv(&bytes))
            }
            TestDb::Postgres(_) => [
                "SELECT COUNT(*) FROM campaigns",
                "SELECT COUNT(*) FROM runs",
                "SELECT COUNT(*) FROM attempts",
                "SELECT COUNT(*) FROM _sqlx_migrations",
                "SELECT COALESCE(MAX(updated_at), 0) FROM campaigns",
                "SELECT COALESCE(MAX(updated_at), 0) FROM runs",
            ]
            .iter()
            .map(|q| self.count(q).to_string())
            .collect::<Vec<_>>()
            .join(","),
        }
    }
}

/// Statements on the server's admin database (CAMPAIGN_TEST_POSTGRES_URL).
fn admin(statements: &[String]) {
    let url = std::env::var("CAMPAIGN_TEST_POSTGRES_URL").unwrap();
    block_on(async {
        let mut conn = sqlx::PgConnection::connect(&url).await.unwrap();
        for sql in statements {
            sqlx::Executor::execute(&mut conn, sql.as_str())
                .await
                .unwrap();
        }
        conn.close().await.unwrap();
    })
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf29ce484222325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

/// `mod NAME { sqlite, postgres }` tests calling `NAME(db, dir)`.
#[macro_export]
macro_rules! on_both_backends {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            #[test]
            fn sqlite() {
                let dir = $crate::support::scratch(concat!(stringify!($name), "-sqlite"));
                super::$name(&$crate::support::TestDb::sqlite(&dir), &dir);
            }
            #[test]
            fn postgres() {
                let dir = $crate::support::scratch(concat!(stringify!($name), "-pg"));
                if let Some(db) = $crate::support::TestDb::postgres(stringify!($name)) {
                    super::$name(&db, &dir);
                }
            }
        }
    )*};
}
