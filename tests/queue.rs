//! The campaign queue through the binary, on both database engines:
//! concurrent workers, killed workers, signals, retries, idempotent
//! submission, validation that leaves the database untouched.

mod support;

use std::path::Path;
use std::process::{Child, Command as Process, Stdio};
use std::time::Duration;

use assert_cmd::Command;
use serde_json::Value;
use support::{
    TestDb, campaign, campaign_bin, slow_stars_campaign, spheres_campaign, status, submit_detached,
    wait_for, worker,
};

on_both_backends!(
    eight_workers_drain_200_runs_exactly_once,
    killed_worker_is_replaced_and_the_run_resumes_bit_identically,
    sigterm_requeues_without_burning_an_attempt,
    slurm_warning_signal_requeues_without_burning_an_attempt,
    always_failing_run_fails_after_max_attempts_with_its_error,
    resubmission_is_idempotent_and_growth_adds_only_new_runs,
    invalid_campaign_files_name_the_place_and_leave_the_database_alone,
    smoke_campaign_end_to_end,
    database_of_a_newer_schema_is_refused_untouched,
    worker_stops_claiming_when_a_run_would_outlast_its_deadline,
    concurrent_first_submissions_migrate_once_and_queue_once,
    a_worker_told_nothing_runs_one_thread_runs_on_every_core,
);

/// Eight workers, one run at a time each, on a 2-core machine: every run
/// completes exactly once.
fn eight_workers_drain_200_runs_exactly_once(db: &TestDb, dir: &Path) {
    let file = spheres_campaign(dir, "drain", 200, "");
    submit_detached(db, dir, &file);
    let workers: Vec<Child> = (0..8).map(|_| worker(db, dir, &[])).collect();
    for w in workers {
        let out = w.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        assert!(!err.contains("locked"), "{err}");
    }
    let s = status(db, dir);
    assert_eq!(s["campaigns"][0]["done"], 200);
    // Exactly once: one successful attempt and one result per run, every
    // attempt closed.
    assert_eq!(db.count("SELECT COUNT(*) FROM results"), 200);
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE outcome = 'done'"),
        200
    );
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE ended_at IS NULL"),
        0
    );
    assert_eq!(db.count("SELECT COUNT(*) FROM runs WHERE attempts != 1"), 0);
    assert!(db.count("SELECT COUNT(DISTINCT worker_id) FROM attempts") >= 2);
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

/// SIGKILL a worker mid-run: its lease expires, a second worker reclaims the
/// run and resumes it from the checkpoint to the same final state as an
/// uninterrupted run.
fn killed_worker_is_replaced_and_the_run_resumes_bit_identically(db: &TestDb, dir: &Path) {
    // Reference: the same run, uninterrupted, by one worker (always SQLite).
    let reference = dir.join("reference");
    std::fs::create_dir_all(&reference).unwrap();
    let file = slow_stars_campaign(&reference, "slow", 3);
    campaign(&TestDb::sqlite(&reference), &reference)
        .arg("submit")
        .arg(&file)
        .assert()
        .success();
    let expected = final_hash(&reference);

    let file = slow_stars_campaign(dir, "slow", 3);
    submit_detached(db, dir, &file);
    let args = ["--lease-seconds", "2", "--checkpoint-every", "0.3"];
    let mut first = worker(db, dir, &args);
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
    let second = worker(db, dir, &args);
    let out = second.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(status(db, dir)["campaigns"][0]["done"], 1);
    assert_eq!(final_hash(dir), expected);
    // The dead worker's attempt is closed as expired and counted as a
    // worker death, not as one of the run's attempts.
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE outcome = 'lease-expired'"),
        1
    );
    assert_eq!(db.count("SELECT attempts FROM runs"), 1);
    assert_eq!(db.count("SELECT worker_deaths FROM runs"), 1);
}

/// Send `signal` to a worker running a long run (300 stars, paper
/// settling: minutes, so it cannot finish first): it checkpoints and hands
/// the run back, queued, with its attempt not counted.
fn signal_requeues(db: &TestDb, dir: &Path, signal: &str) {
    let file = slow_stars_campaign(dir, "slow", 3);
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("n = 16", "n = 300");
    std::fs::write(&file, text).unwrap();
    submit_detached(db, dir, &file);
    let w = worker(db, dir, &[]);
    wait_for("the run to start", Duration::from_secs(30), || {
        status(db, dir)["campaigns"][0]["running"] == 1
    });
    std::thread::sleep(Duration::from_millis(500));
    let pid = w.id().to_string();
    assert!(
        Process::new("kill")
            .args([signal, &pid])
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
    let s = status(db, dir);
    let run = &s["campaigns"][0]["runs"][0];
    assert_eq!(run["state"], "queued", "{s}");
    assert_eq!(run["attempts"], 0, "{s}");
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE outcome = 'interrupted'"),
        1
    );
}

fn sigterm_requeues_without_burning_an_attempt(db: &TestDb, dir: &Path) {
    signal_requeues(db, dir, "-TERM");
}

/// Slurm's `--signal=B:USR1@…` warning before the time limit.
fn slurm_warning_signal_requeues_without_burning_an_attempt(db: &TestDb, dir: &Path) {
    signal_requeues(db, dir, "-USR1");
}

fn always_failing_run_fails_after_max_attempts_with_its_error(db: &TestDb, dir: &Path) {
    // A wall pushing towards 10 MN crushes three spheres: the overlap guard
    // (half an element diameter) stops every attempt.
    let file = spheres_campaign(dir, "failing", 1, "compression_speed = 50.0\n");
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("target_force = 1.0", "target_force = 1e7");
    std::fs::write(&file, text).unwrap();
    campaign(db, dir)
        .args(["submit", "--retry-backoff", "0.1"])
        .arg(&file)
        .assert()
        .code(1);
    let s = status(db, dir);
    let run = &s["campaigns"][0]["runs"][0];
    assert_eq!(run["state"], "failed");
    assert_eq!(run["attempts"], 2);
    assert!(
        run["last_error"].as_str().unwrap().contains("overlap"),
        "{s}"
    );
    let out = campaign(db, dir).arg("status").assert().success();
    assert!(String::from_utf8_lossy(&out.get_output().stdout).contains("overlap"));
}

fn resubmission_is_idempotent_and_growth_adds_only_new_runs(db: &TestDb, dir: &Path) {
    let file = spheres_campaign(dir, "grow", 2, "");
    let submit = |file: &Path| {
        let out = campaign(db, dir)
            .args(["submit", "--detach"])
            .arg(file)
            .assert()
            .success();
        String::from_utf8_lossy(&out.get_output().stderr).to_string()
    };
    assert!(submit(&file).contains("2 runs added"));
    assert!(submit(&file).contains("0 runs added, 2 already present"));
    let grown = spheres_campaign(dir, "grow", 3, "");
    assert!(submit(&grown).contains("1 runs added, 2 already present"));
    // A changed spec under the same name is refused; --new-name takes it.
    let changed = spheres_campaign(dir, "grow", 3, "compression_speed = 0.3\n");
    let out = campaign(db, dir)
        .args(["submit", "--detach"])
        .arg(&changed)
        .assert()
        .code(2);
    assert!(String::from_utf8_lossy(&out.get_output().stderr).contains("--new-name"));
    campaign(db, dir)
        .args(["submit", "--detach", "--new-name", "grow2"])
        .arg(&changed)
        .assert()
        .success();
    assert_eq!(status(db, dir)["campaigns"].as_array().unwrap().len(), 2);
}

fn invalid_campaign_files_name_the_place_and_leave_the_database_alone(db: &TestDb, dir: &Path) {
    let good = spheres_campaign(dir, "base", 1, "");
    submit_detached(db, dir, &good);
    let before = db.fingerprint();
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
        let out = campaign(db, dir)
            .args(["submit", "--detach"])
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
        assert_eq!(db.fingerprint(), before, "case {k} changed the database");
    }
}

#[test]
fn missing_sqlite_database_and_unknown_campaign_are_user_errors() {
    let dir = support::scratch("missing");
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

/// A server that does not answer and a database without the queue's
/// tables are named, with what to do, and nothing is created.
#[test]
fn postgres_connection_problems_are_user_errors() {
    let dir = support::scratch("pg-errors");
    // Port 9 (discard) on this machine: nothing listens there.
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args(["status", "--db", "postgres://u:hunter2@127.0.0.1:9/none"])
        .current_dir(&dir)
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        err.contains("cannot connect to the database postgres://u:***@127.0.0.1:9/none"),
        "{err}"
    );
    assert!(!err.contains("hunter2"), "the password is printed: {err}");
    let Some(db) = TestDb::postgres("empty") else {
        return;
    };
    for args in [vec!["status"], vec!["worker", "--exit-when-empty"]] {
        let out = campaign(&db, &dir).args(&args).assert().code(2);
        let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        assert!(
            err.contains("holds no campaign queue yet"),
            "{args:?}: {err}"
        );
    }
    assert_eq!(
        db.count("SELECT COUNT(*) FROM information_schema.tables WHERE table_schema = 'public'"),
        0
    );
}

fn smoke_campaign_end_to_end(db: &TestDb, dir: &Path) {
    campaign(db, dir)
        .arg("submit")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/smoke.toml"))
        .assert()
        .success();
    let s = status(db, dir);
    let c = &s["campaigns"][0];
    assert_eq!(c["name"], "smoke");
    assert_eq!(c["done"], c["total"]);
    assert_eq!(c["total"], 8);
    assert!(dir.join("report/smoke/summary.json").exists());
}

fn database_of_a_newer_schema_is_refused_untouched(db: &TestDb, dir: &Path) {
    let file = spheres_campaign(dir, "newer", 1, "");
    submit_detached(db, dir, &file);
    db.pretend_newer_schema();
    let before = db.fingerprint();
    for args in [
        vec!["status"],
        vec!["worker", "--exit-when-empty"],
        vec!["cancel", "newer"],
    ] {
        let out = campaign(db, dir).args(&args).assert().code(2);
        let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        assert!(err.contains("newer than this build"), "{args:?}: {err}");
    }
    assert_eq!(db.fingerprint(), before);
}

/// With a deadline, a worker claims nothing once the campaign's median
/// finished run (made 1000 s long here) would not end before it, and leaves
/// the rest queued for the next allocation.
fn worker_stops_claiming_when_a_run_would_outlast_its_deadline(db: &TestDb, dir: &Path) {
    // One finished run, so the worker has a wall time to judge by; then
    // the campaign grows by two runs.
    let file = spheres_campaign(dir, "deadline", 1, "");
    campaign(db, dir)
        .arg("submit")
        .arg(&file)
        .assert()
        .success();
    let file = spheres_campaign(dir, "deadline", 3, "");
    submit_detached(db, dir, &file);
    db.execute("UPDATE results SET wall_time_s = 1000");
    let queued_before = db.count("SELECT COUNT(*) FROM runs WHERE state = 'queued'");
    assert!(queued_before >= 1);
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs();
    let out = Process::new(campaign_bin())
        .args(["worker", "--jobs", "1", "--exit-when-empty", "--deadline"])
        .arg((now + 600).to_string())
        .env("CAMPAIGN_DB", db.arg())
        .current_dir(dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("not claiming more runs"), "{err}");
    assert!(err.contains("a run takes about 1000 s"), "{err}");
    assert_eq!(
        db.count("SELECT COUNT(*) FROM runs WHERE state = 'queued'"),
        queued_before
    );
}

/// Six submissions of one campaign at once on a new database: the schema
/// is created once (PostgreSQL: under sqlx's advisory lock), the runs are
/// queued once, every submission succeeds.
fn concurrent_first_submissions_migrate_once_and_queue_once(db: &TestDb, dir: &Path) {
    let file = spheres_campaign(dir, "race", 5, "");
    let submits: Vec<Child> = (0..6)
        .map(|_| {
            Process::new(campaign_bin())
                .args(["submit", "--detach"])
                .arg(&file)
                .env("CAMPAIGN_DB", db.arg())
                .current_dir(dir)
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut added = 0;
    for s in submits {
        let out = s.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(out.status.success(), "{err}");
        if err.contains("5 runs added") {
            added += 1;
        } else {
            assert!(err.contains("0 runs added, 5 already present"), "{err}");
        }
    }
    assert_eq!(added, 1);
    assert_eq!(db.count("SELECT COUNT(*) FROM runs"), 5);
    assert_eq!(db.count("SELECT COUNT(*) FROM campaigns"), 1);
    assert_eq!(
        db.count("SELECT COUNT(*) FROM _sqlx_migrations"),
        db.count("SELECT MAX(version) FROM _sqlx_migrations")
    );
}

/// `campaign worker` without --jobs fits its runs to the machine by the
/// campaigns' threads per run, as `submit` does: runs of one thread go
/// one per core (it used to run one per two cores, half a 2-core machine
/// idle under a campaign of one-thread runs).
fn a_worker_told_nothing_runs_one_thread_runs_on_every_core(db: &TestDb, dir: &Path) {
    if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
        eprintln!("skipped: this machine has one core, so one run at a time either way");
        return;
    }
    let file = spheres_campaign(dir, "cores", 4, "");
    submit_detached(db, dir, &file);
    campaign(db, dir)
        .args(["worker", "--exit-when-empty"])
        .assert()
        .success();
    assert_eq!(status(db, dir)["campaigns"][0]["done"], 4);
    // Two attempts overlap in time: one worker ran two runs at once.
    let overlapping = db.count(
        "SELECT COUNT(*) FROM attempts a JOIN attempts b
         ON a.id < b.id AND b.started_at < a.ended_at AND a.started_at < b.ended_at",
    );
    assert!(overlapping >= 1, "the runs went one at a time");
}
