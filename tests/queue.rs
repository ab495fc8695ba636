//! The campaign queue through the binary: concurrent workers, killed
//! workers, signals, retries, idempotent submission, validation that leaves
//! the database untouched.

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use assert_cmd::Command;
use serde_json::Value;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gc-queue-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn campaign_bin() -> PathBuf {
    assert_cmd::cargo::cargo_bin("campaign")
}

/// Runs of three spheres in a 2d box 3 d wide, compressed to 1 N: each is a
/// few tenths of a second of work.
fn tiny_campaign(dir: &Path, name: &str, seeds: usize, extra: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "name = \"{name}\"\nseeds = {seeds}\nmax_attempts = 2\nthreads_per_run = 1\n[defaults]\nn = 3\nwidth_over_length = 3.0\ntarget_force = 1.0\nsettle = \"early-stop\"\nsettle_tolerance = 1e-7\n{extra}\n[[domain]]\ndomain = \"2d\"\nshape = \"sphere\"\npsi = [1.0]\n"
        ),
    )
    .unwrap();
    path
}

fn status(db: &Path) -> Value {
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args(["status", "--json", "--db"])
        .arg(db)
        .assert()
        .success();
    serde_json::from_slice(&out.get_output().stdout).unwrap()
}

fn sqlite_count(db: &Path, sql: &str) -> i64 {
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display()))
            .await
            .unwrap();
        let n: i64 = sqlx::query_scalar(sql).fetch_one(&pool).await.unwrap();
        pool.close().await;
        n
    })
}

fn worker(db: &Path, extra: &[&str]) -> Child {
    Process::new(campaign_bin())
        .args(["worker", "--exit-when-empty", "--jobs", "1", "--db"])
        .arg(db)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn four_workers_drain_200_runs_exactly_once() {
    let dir = scratch("drain");
    let db = dir.join("c.db");
    let file = tiny_campaign(&dir, "drain", 200, "");
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    let workers: Vec<Child> = (0..4).map(|_| worker(&db, &[])).collect();
    for w in workers {
        let out = w.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        assert!(!err.contains("locked"), "{err}");
    }
    let s = status(&db);
    assert_eq!(s["campaigns"][0]["done"], 200);
    // Exactly once: one successful attempt and one result per run, every
    // attempt closed.
    assert_eq!(sqlite_count(&db, "SELECT COUNT(*) FROM results"), 200);
    assert_eq!(
        sqlite_count(&db, "SELECT COUNT(*) FROM attempts WHERE outcome = 'done'"),
        200
    );
    assert_eq!(
        sqlite_count(&db, "SELECT COUNT(*) FROM attempts WHERE ended_at IS NULL"),
        0
    );
    assert_eq!(
        sqlite_count(&db, "SELECT COUNT(*) FROM runs WHERE attempts != 1"),
        0
    );
    assert!(sqlite_count(&db, "SELECT COUNT(DISTINCT worker_id) FROM attempts") >= 2);
}

/// A run that lasts a few seconds (paper settling rule), checkpointed
/// every half second.
const SLOW: &str = "settle = \"paper\"\nn = 16\ntarget_force = 10.0\n";

fn slow_campaign(dir: &Path, name: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "name = \"{name}\"\nseeds = 1\nmax_attempts = 3\nthreads_per_run = 1\n[defaults]\nwidth_over_length = 3.0\ndt = 5e-6\n{SLOW}\n[[domain]]\ndomain = \"3d\"\npsi = [0.75]\n"
        ),
    )
    .unwrap();
    path
}

fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn final_hash(dir: &Path) -> Value {
    let runs = dir.join("runs").join("slow");
    let entry = std::fs::read_dir(&runs)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let r: Value =
        serde_json::from_slice(&std::fs::read(entry.join("result.json")).unwrap()).unwrap();
    r["final_state_hash"].clone()
}

#[test]
fn killed_worker_is_replaced_and_the_run_resumes_bit_identically() {
    // Reference: the same run, uninterrupted, by one worker.
    let reference = scratch("reference");
    let file = slow_campaign(&reference, "slow");
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--db"])
        .arg(reference.join("c.db"))
        .arg(&file)
        .assert()
        .success();
    let expected = final_hash(&reference);

    let dir = scratch("killed");
    let db = dir.join("c.db");
    let file = slow_campaign(&dir, "slow");
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    let args = ["--lease-seconds", "2", "--checkpoint-every", "0.3"];
    let mut first = worker(&db, &args);
    let runs = dir.join("runs").join("slow");
    wait_for("a checkpoint", Duration::from_secs(60), || {
        std::fs::read_dir(&runs)
            .ok()
            .and_then(|mut d| d.next())
            .and_then(|e| e.ok())
            .is_some_and(|e| e.path().join("checkpoint.bin").exists())
    });
    first.kill().unwrap(); // SIGKILL: no chance to clean up
    first.wait().unwrap();
    let second = worker(&db, &args);
    let out = second.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(status(&db)["campaigns"][0]["done"], 1);
    assert_eq!(final_hash(&dir), expected);
    // The dead worker's attempt is closed as expired; the run took 2 attempts.
    assert_eq!(
        sqlite_count(
            &db,
            "SELECT COUNT(*) FROM attempts WHERE outcome = 'lease-expired'"
        ),
        1
    );
    assert_eq!(sqlite_count(&db, "SELECT attempts FROM runs"), 2);
}

#[test]
fn sigterm_requeues_without_burning_an_attempt() {
    let dir = scratch("sigterm");
    let db = dir.join("c.db");
    let file = slow_campaign(&dir, "slow");
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    let w = worker(&db, &[]);
    wait_for("the run to start", Duration::from_secs(30), || {
        status(&db)["campaigns"][0]["running"] == 1
    });
    std::thread::sleep(Duration::from_millis(500));
    let pid = w.id().to_string();
    assert!(
        Process::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let out = w.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = status(&db);
    let run = &s["campaigns"][0]["runs"][0];
    assert_eq!(run["state"], "queued", "{s}");
    assert_eq!(run["attempts"], 0, "{s}");
    assert_eq!(
        sqlite_count(
            &db,
            "SELECT COUNT(*) FROM attempts WHERE outcome = 'interrupted'"
        ),
        1
    );
}

#[test]
fn always_failing_run_fails_after_max_attempts_with_its_error() {
    let dir = scratch("failing");
    let db = dir.join("c.db");
    // A wall pushing towards 10 MN crushes three spheres: the overlap guard
    // (half an element diameter) stops every attempt.
    let file = tiny_campaign(&dir, "failing", 1, "compression_speed = 50.0\n");
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("target_force = 1.0", "target_force = 1e7");
    std::fs::write(&file, text).unwrap();
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--retry-backoff", "0.1", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .code(1);
    let s = status(&db);
    let run = &s["campaigns"][0]["runs"][0];
    assert_eq!(run["state"], "failed");
    assert_eq!(run["attempts"], 2);
    assert!(
        run["last_error"].as_str().unwrap().contains("overlap"),
        "{s}"
    );
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args(["status", "--db"])
        .arg(&db)
        .assert()
        .success();
    assert!(String::from_utf8_lossy(&out.get_output().stdout).contains("overlap"));
}

#[test]
fn resubmission_is_idempotent_and_growth_adds_only_new_runs() {
    let dir = scratch("idempotent");
    let db = dir.join("c.db");
    let file = tiny_campaign(&dir, "grow", 2, "");
    let submit = |file: &Path| {
        let out = Command::cargo_bin("campaign")
            .unwrap()
            .args(["submit", "--detach", "--db"])
            .arg(&db)
            .arg(file)
            .assert()
            .success();
        String::from_utf8_lossy(&out.get_output().stderr).to_string()
    };
    assert!(submit(&file).contains("2 runs added"));
    assert!(submit(&file).contains("0 runs added, 2 already present"));
    let grown = tiny_campaign(&dir, "grow", 3, "");
    assert!(submit(&grown).contains("1 runs added, 2 already present"));
    // A changed spec under the same name is refused; --new-name takes it.
    let changed = tiny_campaign(&dir, "grow", 3, "compression_speed = 0.3\n");
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&changed)
        .assert()
        .code(2);
    assert!(String::from_utf8_lossy(&out.get_output().stderr).contains("--new-name"));
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--detach", "--new-name", "grow2", "--db"])
        .arg(&db)
        .arg(&changed)
        .assert()
        .success();
    assert_eq!(status(&db)["campaigns"].as_array().unwrap().len(), 2);
}

#[test]
fn invalid_campaign_files_name_the_place_and_leave_the_database_alone() {
    let dir = scratch("invalid");
    let db = dir.join("c.db");
    let good = tiny_campaign(&dir, "base", 1, "");
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&good)
        .assert()
        .success();
    let before = std::fs::read(&db).unwrap();
    let cases: &[(&str, &str)] = &[
        (
            "name = \"x\"\nseeds = 1\n[[domain]]\ndomain = \"2d\"\npsi = [1.7]\n",
            ":5: domain[0].psi[0] = 1.7",
        ),
        (
            "name = \"x\"\nseeds = 0\n[[domain]]\ndomain = \"2d\"\npsi = [0.7]\n",
            ":2: seeds",
        ),
        (
            "name = \"x\"\nseeds = 1\n[defaults]\ndt = 0.5\n[[domain]]\ndomain = \"3d\"\npsi = [0.7]\n",
            "exceeds t_col/20",
        ),
        (
            "name = \"x\"\nseeds = 1\n[defaults]\nwidth_over_length = 0.5\n[[domain]]\ndomain = \"3d\"\npsi = [0.7]\n",
            "not wider than the largest particle",
        ),
        (
            "name = \"x\"\nseeds = 1\n[[domain]]\ndomain = \"2d\"\npsi = [0.7]\nn = -4\n",
            "must be positive",
        ),
        (
            "name = \"x\"\nseeds = 1\n[[domain]]\ndomain = \"2d\"\npsi = [0.7\n",
            "unclosed array",
        ),
        (
            "name = \"x\"\nseeds = 1\nthreads = 2\n[[domain]]\ndomain = \"2d\"\npsi = [0.7]\n",
            "threads",
        ),
        ("name = \"x\"\nseeds = 1\n", "domain"),
    ];
    for (k, (text, expected)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{k}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = Command::cargo_bin("campaign")
            .unwrap()
            .args(["submit", "--detach", "--db"])
            .arg(&db)
            .arg(&path)
            .assert()
            .code(2);
        let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        assert!(
            err.contains(expected),
            "case {k}: expected '{expected}' in: {err}"
        );
        assert!(
            err.contains(&format!("bad{k}.toml")),
            "case {k} does not name the file: {err}"
        );
        assert_eq!(
            std::fs::read(&db).unwrap(),
            before,
            "case {k} changed the database"
        );
    }
}

#[test]
fn missing_database_and_unknown_campaign_are_user_errors() {
    let dir = scratch("missing");
    for args in [
        vec!["status"],
        vec!["worker"],
        vec!["list"],
        vec!["cancel", "x"],
        vec!["retry", "x"],
    ] {
        let out = Command::cargo_bin("campaign")
            .unwrap()
            .args(&args)
            .arg("--db")
            .arg(dir.join("none.db"))
            .assert()
            .code(2);
        assert!(String::from_utf8_lossy(&out.get_output().stderr).contains("no campaign database"));
    }
    assert!(!dir.join("none.db").exists());
}

#[test]
fn smoke_campaign_end_to_end() {
    let dir = scratch("smoke");
    let db = dir.join("c.db");
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--db"])
        .arg(&db)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/smoke.toml"))
        .assert()
        .success();
    let s = status(&db);
    let c = &s["campaigns"][0];
    assert_eq!(c["name"], "smoke");
    assert_eq!(c["done"], c["total"]);
    assert_eq!(c["total"], 8);
}

#[test]
fn database_of_a_newer_schema_is_refused_untouched() {
    let dir = scratch("newer");
    let db = dir.join("c.db");
    let file = tiny_campaign(&dir, "newer", 1, "");
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    // Pretend a later build applied migration 999.
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display())).await.unwrap();
        sqlx::query(
            "INSERT INTO _sqlx_migrations (version, description, success, checksum, execution_time) VALUES (999, 'future', 1, x'00', 0)",
        )
        .execute(&pool)
        .await
        .unwrap();
        pool.close().await;
    });
    let before = std::fs::read(&db).unwrap();
    for args in [
        vec!["status"],
        vec!["worker", "--exit-when-empty"],
        vec!["cancel", "newer"],
    ] {
        let out = Command::cargo_bin("campaign")
            .unwrap()
            .args(&args)
            .arg("--db")
            .arg(&db)
            .assert()
            .code(2);
        let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        assert!(err.contains("newer than this build"), "{args:?}: {err}");
    }
    assert_eq!(std::fs::read(&db).unwrap(), before);
}
