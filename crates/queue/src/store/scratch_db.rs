//! Scratch databases for the tests of the store and of the crates above it
//! (feature `test-support`): a SQLite file in a fresh
//! temporary folder, or a fresh database on the PostgreSQL server that
//! `CAMPAIGN_TEST_POSTGRES_URL` names (`scripts/pg-test-server.sh`; the
//! PostgreSQL variant is skipped with a message without it, and required
//! when `CAMPAIGN_REQUIRE_POSTGRES` is set, as in CI). Each is removed
//! after the test body has run.

use std::future::Future;

use sqlx::Connection;

use super::DbLocation;

/// Run `body` on a scratch SQLite database named after `name`.
pub async fn on_scratch_sqlite<F: Future<Output = ()>>(
    name: &str,
    body: impl FnOnce(DbLocation) -> F,
) {
    let dir = std::env::temp_dir().join(format!("gc-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    body(dir.join("scratch.db").as_path().into()).await;
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Run `body` on a scratch PostgreSQL database named after `name`, or
/// skip (with a message) where no test server is configured.
pub async fn on_scratch_postgres<F: Future<Output = ()>>(
    name: &str,
    body: impl FnOnce(DbLocation) -> F,
) {
    let Ok(admin) = std::env::var("CAMPAIGN_TEST_POSTGRES_URL") else {
        assert!(
            std::env::var("CAMPAIGN_REQUIRE_POSTGRES").is_err(),
            "CAMPAIGN_REQUIRE_POSTGRES is set but CAMPAIGN_TEST_POSTGRES_URL is not"
        );
        eprintln!("skipped: set CAMPAIGN_TEST_POSTGRES_URL to run the PostgreSQL variant");
        return;
    };
    let database = format!("gc_{}_{name}", std::process::id());
    let drop = format!("DROP DATABASE IF EXISTS {database} WITH (FORCE)");
    let mut conn = sqlx::PgConnection::connect(&admin).await.unwrap();
    for statement in [drop.clone(), format!("CREATE DATABASE {database}")] {
        sqlx::Executor::execute(&mut conn, statement.as_str())
            .await
            .unwrap();
    }
    let mut url = url::Url::parse(&admin).unwrap();
    url.set_path(&database);
    body(DbLocation::Postgres(url.to_string())).await;
    sqlx::Executor::execute(&mut conn, drop.as_str())
        .await
        .unwrap();
    conn.close().await.unwrap();
}
