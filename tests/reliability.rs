//! Issue 17, reliability and security, through the binary: each test is
//! named after what broke. Hostile campaign names, oversized inputs, a child
//! that cannot write its log, damaged checkpoints, workers killed twice, a
//! database that goes away under a running worker, SQLite files that are
//! not (or not only) ours, the schema upgrade that recounts worker deaths.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use assert_cmd::Command;
use serde_json::Value;
use support::{
    TestDb, campaign, campaign_bin, slow_stars_campaign, spheres_campaign, status, submit_detached,
    wait_for, worker, write_file,
};

on_both_backends!(
    hostile_campaign_names_are_refused_everywhere_and_write_nothing,
    damaged_checkpoint_inside_a_campaign_is_moved_aside_and_the_run_recovers,
    two_worker_sigkills_do_not_fail_a_run_with_max_attempts_2,
    child_with_stderr_on_a_full_device_keeps_its_finished_result,
    child_that_exits_101_after_its_result_keeps_it_and_a_panic_names_itself,
    upgrade_from_schema_2_counts_expired_leases_as_worker_deaths,
    report_without_name_reports_every_campaign_it_can,
    retry_fresh_moves_the_checkpoint_aside,
    a_refused_result_names_its_run_and_field_and_is_stored_once_allowed,
);

fn stderr_of(out: &assert_cmd::assert::Assert) -> String {
    String::from_utf8_lossy(&out.get_output().stderr).to_string()
}

fn finish(w: Child) -> String {
    let out = w.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "worker failed: {err}");
    err
}

/// The only run directory of a campaign.
fn the_run_dir(dir: &Path, name: &str) -> PathBuf {
    std::fs::read_dir(dir.join("runs").join(name))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path()
}

/// Every file under `dir`, relative, sorted.
fn tree(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            out.push(p.strip_prefix(dir).unwrap().display().to_string());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out.sort();
    out
}

/// `--new-name ../../escape` wrote runs and the report outside their
/// folders, and a newline in a name put its own line into the Slurm job
/// script. Every way a name enters is refused with exit 2 now, and nothing
/// reaches the file system, the database or a script.
fn hostile_campaign_names_are_refused_everywhere_and_write_nothing(db: &TestDb, dir: &Path) {
    let work = dir.join("work");
    std::fs::create_dir_all(&work).unwrap();
    let good = spheres_campaign(&work, "base", 1, "");
    submit_detached(db, &work, &good);
    let before = db.fingerprint();
    let files_before = tree(dir);
    let abs = dir.join("abs").display().to_string();
    let hostile = [
        "../x",
        "../../escape",
        abs.as_str(),
        "a\ntouch INJECTED",
        "it's",
        "a\"b",
        "..",
        "",
    ];
    for name in hostile {
        let cases: Vec<Vec<&str>> = vec![
            vec!["submit", "--new-name", name, good.to_str().unwrap()],
            vec![
                "submit",
                "--detach",
                "--new-name",
                name,
                good.to_str().unwrap(),
            ],
            vec!["status", name],
            vec!["cancel", name],
            vec!["retry", name],
            vec!["report", name],
            vec!["worker", "--exit-when-empty", "--campaign", name],
            vec![
                "slurm",
                name,
                "--workers",
                "1",
                "--time",
                "00:10:00",
                "--dry-run",
            ],
        ];
        for args in cases {
            let out = campaign(db, &work).args(&args).assert().code(2);
            let err = stderr_of(&out);
            assert!(
                err.contains("not allowed") || err.contains("is empty"),
                "{args:?}: {err}"
            );
            assert_eq!(
                err.lines().count(),
                1,
                "{args:?}: the name breaks lines: {err}"
            );
        }
        // The same name in a campaign file.
        let text = std::fs::read_to_string(&good)
            .unwrap()
            .replace("name = \"base\"", &format!("name = {}", toml_string(name)));
        let file = write_file(&work, "hostile.toml", &text);
        let out = campaign(db, &work)
            .args(["submit", "--detach"])
            .arg(&file)
            .assert()
            .code(2);
        assert!(stderr_of(&out).contains("name"), "{}", stderr_of(&out));
        std::fs::remove_file(&file).unwrap();
    }
    assert_eq!(
        db.fingerprint(),
        before,
        "a hostile name changed the database"
    );
    assert_eq!(
        tree(dir),
        files_before,
        "a hostile name reached the file system"
    );
    assert!(!dir.join("x").exists() && !dir.join("abs").exists());
    // A hostile name already in a database (written by an older build or
    // by hand): the worker refuses to start its runs, nothing escapes.
    db.execute("UPDATE campaigns SET name = '../../evil'");
    let err = finish(worker(db, &work, &["--retry-backoff", "0.1"]));
    assert!(err.contains("failed"), "{err}");
    assert!(!dir.join("evil").exists() && !dir.parent().unwrap().join("evil").exists());
    let s = status(db, &work);
    let error = s["campaigns"][0]["runs"][0]["last_error"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        error.contains("not started") && error.contains("not allowed"),
        "{s}"
    );
}

fn toml_string(s: &str) -> String {
    serde_json::to_string(s).unwrap()
}

/// Hostile --partition/--account values would become lines of their own
/// in the job script (sbatch does not parse shell quoting in #SBATCH
/// lines): refused, no script written.
#[test]
fn slurm_script_never_carries_a_hostile_partition_or_account() {
    let dir = support::scratch("slurm-hostile");
    let db = TestDb::sqlite(&dir);
    let file = spheres_campaign(&dir, "arr", 1, "");
    submit_detached(&db, &dir, &file);
    for (flag, value) in [
        ("--partition", "compute\ntouch INJECTED"),
        ("--account", "x'; touch INJECTED; '"),
        ("--partition", "a b"),
    ] {
        let out = campaign(&db, &dir)
            .args([
                "slurm",
                "arr",
                "--workers",
                "1",
                "--time",
                "00:10:00",
                "--dry-run",
            ])
            .args([flag, value])
            .arg("--checkpoint-dir")
            .arg(dir.join("ckpt"))
            .assert()
            .code(2);
        // Refused by the flag's own check (which names the flag) or by the
        // job script's (which says what is not allowed).
        let err = stderr_of(&out);
        assert!(
            err.contains("not allowed") || err.contains(&format!("{flag} ")),
            "{err}"
        );
    }
    let newline_dir = dir.join("ck\ntouch INJECTED");
    let out = campaign(&db, &dir)
        .args([
            "slurm",
            "arr",
            "--workers",
            "1",
            "--time",
            "00:10:00",
            "--dry-run",
        ])
        .arg("--checkpoint-dir")
        .arg(&newline_dir)
        .assert()
        .code(2);
    assert!(
        stderr_of(&out).contains("control character"),
        "{}",
        stderr_of(&out)
    );
    assert!(!dir.join("ckpt").exists());
    assert!(!newline_dir.exists());
    // A good dry run quotes what it interpolates.
    let out = campaign(&db, &dir)
        .args([
            "slurm",
            "arr",
            "--workers",
            "1",
            "--time",
            "00:10:00",
            "--dry-run",
        ])
        .arg("--checkpoint-dir")
        .arg(dir.join("it's here"))
        .assert()
        .success();
    let script = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(script.contains(r"'\''s here"), "{script}");
}

/// `seeds = 1000000000000` aborted submit allocating 8 TB; `seeds = 100000`
/// queued 100k runs; huge N, domains and thread counts were accepted and
/// aborted the child; `simulate` with dt = 1e-300 ran forever. Each is
/// refused now, at once, with the numbers, and nothing is written.
#[test]
fn oversized_inputs_are_refused_with_their_numbers_before_anything_is_written() {
    let dir = support::scratch("limits");
    let db = TestDb::sqlite(&dir);
    let cases: &[(&str, &str)] = &[
        ("seeds = 1000000000000", "more than 10000 for one campaign"),
        ("seeds = 100000", "more than 10000 for one campaign"),
        (
            "n = 1000000000",
            "N = 1000000000 is more than 1000000 particles",
        ),
        (
            "width_over_length = 10000.0\nn = \"auto\"",
            "the automatic N of width_over_length = 10000",
        ),
        (
            "threads_per_run = 100000",
            "threads_per_run = 100000 is more than 1024",
        ),
    ];
    for (k, (change, expected)) in cases.iter().enumerate() {
        let mut text = std::fs::read_to_string(spheres_campaign(&dir, "big", 1, ""))
            .unwrap()
            .replace("seeds = 1\n", "")
            .replace("n = 3\n", "")
            .replace("width_over_length = 3.0\n", "")
            .replace("threads_per_run = 1\n", "");
        if !change.starts_with("seeds") {
            text = format!("seeds = 1\n{text}");
        }
        if change.starts_with("seeds") || change.starts_with("threads") {
            text = format!("{change}\n{text}");
        } else {
            text = text.replace("[defaults]\n", &format!("[defaults]\n{change}\n"));
        }
        let file = write_file(&dir, &format!("big{k}.toml"), &text);
        let start = Instant::now();
        let out = campaign(&db, &dir)
            .args(["submit", "--detach"])
            .arg(&file)
            .assert()
            .code(2);
        let err = stderr_of(&out);
        assert!(
            err.contains(expected),
            "case {k}: expected '{expected}' in {err}"
        );
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "case {k} took {:?}",
            start.elapsed()
        );
        assert!(!dir.join("c.db").exists(), "case {k} created the database");
    }
    // `campaign run` refuses the same before allocating.
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args([
            "run",
            "--domain",
            "3d",
            "--psi",
            "0.7",
            "--n",
            "1000000000",
            "--out",
        ])
        .arg(dir.join("run"))
        .assert()
        .code(2);
    assert!(
        stderr_of(&out).contains("more than 1000000 particles"),
        "{}",
        stderr_of(&out)
    );
    assert!(!dir.join("run").exists());
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args([
            "run",
            "--domain",
            "2d",
            "--psi",
            "0.7",
            "--threads",
            "100000",
            "--out",
        ])
        .arg(dir.join("run"))
        .assert()
        .code(2);
    assert!(
        stderr_of(&out).contains("more than 1024 threads"),
        "{}",
        stderr_of(&out)
    );
    // A run larger than the machine it is to run on (100 MB here).
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .env("CAMPAIGN_MACHINE_MEMORY", "100000000")
        .args([
            "run", "--domain", "2d", "--psi", "0.7", "--n", "5000", "--out",
        ])
        .arg(dir.join("run"))
        .assert()
        .code(2);
    assert!(
        stderr_of(&out).contains("N = 5000 needs about 142 MiB of memory, this machine has 95 MiB"),
        "{}",
        stderr_of(&out)
    );
    assert!(!dir.join("run").exists());
    // A scene of 1e300 steps.
    for (dt, duration) in [("1e-300", "1.0"), ("1e-6", "1e300")] {
        let scene = write_file(
            &dir,
            "scene.json",
            &format!(
                "{{\"dt\": {dt}, \"duration\": {duration}, \"particles\": [{{\"shape\": \"sphere\", \"psi\": 1.0, \"position\": [0, 0, 0]}}]}}"
            ),
        );
        let start = Instant::now();
        let out = Command::cargo_bin("campaign")
            .unwrap()
            .arg("simulate")
            .arg(&scene)
            .arg("--out")
            .arg(dir.join("traj.jsonl"))
            .assert()
            .code(2);
        let err = stderr_of(&out);
        assert!(
            err.contains("steps, more than 1000000000 for one scene"),
            "{err}"
        );
        assert!(err.len() < 400, "{err}");
        assert!(start.elapsed() < Duration::from_secs(5));
        assert!(!dir.join("traj.jsonl").exists());
    }
}

/// `psi = 1e-300` printed 300 zeros; a 10 MB value was echoed whole.
#[test]
fn messages_cut_long_values_and_print_tiny_numbers_briefly() {
    let dir = support::scratch("messages");
    let db = TestDb::sqlite(&dir);
    let text = std::fs::read_to_string(spheres_campaign(&dir, "m", 1, ""))
        .unwrap()
        .replace("psi = [1.0]", "psi = [1e-300]")
        .replace("shape = \"sphere\"\n", "");
    let file = write_file(&dir, "m.toml", &text);
    let out = campaign(&db, &dir)
        .args(["submit", "--detach"])
        .arg(&file)
        .assert()
        .code(2);
    let err = stderr_of(&out);
    assert!(!err.contains("0000000000"), "{err}");
    assert!(err.contains("1.00000e-300"), "{err}");
    let long = "y".repeat(100_000); // about the most one argument may hold
    let out = campaign(&db, &dir).args(["status", &long]).assert().code(2);
    let err = stderr_of(&out);
    assert!(err.len() < 2000, "{} bytes echoed", err.len());
    assert!(err.contains('…'), "{err}");
}

/// A checkpoint that fails verification failed every attempt and every
/// retry. The worker now moves it aside (kept, named in run.log) and the
/// run starts fresh without spending an attempt (max_attempts = 1 here).
fn damaged_checkpoint_inside_a_campaign_is_moved_aside_and_the_run_recovers(
    db: &TestDb,
    dir: &Path,
) {
    let file = slow_stars_campaign(dir, "slow", 1);
    submit_detached(db, dir, &file);
    let args = ["--lease-seconds", "1", "--checkpoint-every", "0.3"];
    let mut first = worker(db, dir, &args);
    let runs = dir.join("runs").join("slow");
    wait_for("a checkpoint", Duration::from_secs(60), || {
        std::fs::read_dir(&runs)
            .ok()
            .and_then(|mut d| d.next())
            .and_then(|e| e.ok())
            .is_some_and(|e| e.path().join("checkpoint.bin").exists())
    });
    first.kill().unwrap();
    first.wait().unwrap();
    let run = the_run_dir(dir, "slow");
    let checkpoint = run.join("checkpoint.bin");
    // The orphaned child checkpoints once more and stops: wait for quiet.
    wait_stable(&checkpoint);
    let mut bytes = std::fs::read(&checkpoint).unwrap();
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 64] {
        *b ^= 0xff;
    }
    std::fs::write(&checkpoint, &bytes).unwrap();
    let err = finish(worker(db, dir, &args));
    assert!(err.contains("failed verification"), "{err}");
    let s = status(db, dir);
    assert_eq!(s["campaigns"][0]["done"], 1, "{s}");
    let rejected: Vec<_> = std::fs::read_dir(&run)
        .unwrap()
        .flatten()
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with("checkpoint.bin.rejected-")
        })
        .collect();
    assert_eq!(rejected.len(), 1, "the damaged checkpoint is kept aside");
    let log = std::fs::read_to_string(run.join("run.log")).unwrap();
    assert!(
        log.contains("moved to") && log.contains("rejected-"),
        "{log}"
    );
    assert_eq!(db.count("SELECT attempts FROM runs"), 1);
    assert_eq!(db.count("SELECT worker_deaths FROM runs"), 1);
}

/// `campaign retry --fresh`: the next worker moves the checkpoint aside
/// and starts over.
fn retry_fresh_moves_the_checkpoint_aside(db: &TestDb, dir: &Path) {
    let file = spheres_campaign(dir, "fresh", 1, "");
    submit_detached(db, dir, &file);
    finish(worker(db, dir, &[]));
    // Pretend the run failed and left a (valid or not) checkpoint.
    db.execute("UPDATE runs SET state = 'failed'");
    let run = the_run_dir(dir, "fresh");
    std::fs::write(run.join("checkpoint.bin"), b"old state").unwrap();
    let out = campaign(db, dir)
        .args(["retry", "fresh", "--fresh"])
        .assert()
        .success();
    assert!(String::from_utf8_lossy(&out.get_output().stdout).contains("queued 1"));
    let err = finish(worker(db, dir, &[]));
    assert!(err.contains("retry --fresh"), "{err}");
    assert!(!run.join("checkpoint.bin").exists());
    assert_eq!(db.count("SELECT fresh_start FROM runs"), 0);
    assert_eq!(status(db, dir)["campaigns"][0]["done"], 1);
}

fn wait_stable(path: &Path) {
    let mut last = None;
    let mut same = 0;
    for _ in 0..100 {
        let m = std::fs::metadata(path).and_then(|m| m.modified()).ok();
        if m == last {
            same += 1;
            if same >= 10 {
                return;
            }
        } else {
            same = 0;
            last = m;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// With max_attempts = 2, two worker SIGKILLs marked a healthy,
/// checkpointed run failed. Worker deaths are counted apart now; the run
/// finishes on its first attempt.
fn two_worker_sigkills_do_not_fail_a_run_with_max_attempts_2(db: &TestDb, dir: &Path) {
    let file = slow_stars_campaign(dir, "slow", 2);
    submit_detached(db, dir, &file);
    let args = ["--lease-seconds", "1", "--checkpoint-every", "0.2"];
    let runs = dir.join("runs").join("slow");
    for kill in 0..2 {
        let mut w = worker(db, dir, &args);
        // A fresh checkpoint of this worker's child.
        let since = std::time::SystemTime::now();
        wait_for("a checkpoint", Duration::from_secs(60), || {
            std::fs::read_dir(&runs)
                .ok()
                .and_then(|mut d| d.next())
                .and_then(|e| e.ok())
                .and_then(|e| std::fs::metadata(e.path().join("checkpoint.bin")).ok())
                .and_then(|m| m.modified().ok())
                .is_some_and(|t| t > since)
        });
        w.kill().unwrap();
        w.wait().unwrap();
        eprintln!("killed worker {kill}");
        wait_stable(&the_run_dir(dir, "slow").join("checkpoint.bin"));
    }
    finish(worker(db, dir, &args));
    let s = status(db, dir);
    let run = &s["campaigns"][0]["runs"][0];
    assert_eq!(run["state"], "done", "{s}");
    assert_eq!(run["attempts"], 1, "{s}");
    assert_eq!(db.count("SELECT worker_deaths FROM runs"), 2);
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE outcome = 'lease-expired'"),
        2
    );
}

/// A child that could not write to stderr (full disk) panicked with exit
/// 101 after writing result.json; the worker threw the result away and
/// spent an attempt. run.log on /dev/full here: the result is kept.
fn child_with_stderr_on_a_full_device_keeps_its_finished_result(db: &TestDb, dir: &Path) {
    if !Path::new("/dev/full").exists() {
        eprintln!("skipped: no /dev/full");
        return;
    }
    let file = spheres_campaign(dir, "full", 1, "");
    submit_detached(db, dir, &file);
    let key = only_run_key(db, dir);
    let run = dir.join("runs").join("full").join(&key[..16]);
    std::fs::create_dir_all(&run).unwrap();
    std::os::unix::fs::symlink("/dev/full", run.join("run.log")).unwrap();
    let err = finish(worker(db, dir, &[]));
    assert!(err.contains("done full"), "{err}");
    assert!(!err.contains("failed full"), "{err}");
    let s = status(db, dir);
    assert_eq!(s["campaigns"][0]["done"], 1, "{s}");
    assert_eq!(db.count("SELECT COUNT(*) FROM results"), 1);
    assert_eq!(db.count("SELECT attempts FROM runs"), 1);
}

fn only_run_key(db: &TestDb, dir: &Path) -> String {
    status(db, dir)["campaigns"][0]["runs"][0]["run_key"]
        .as_str()
        .unwrap()
        .to_string()
}

/// The schema of version 3 counts worker deaths apart: a database of
/// version 2 whose run lost a worker is upgraded by the next writing
/// command, with the expired attempt moved from `attempts` to
/// `worker_deaths`.
fn upgrade_from_schema_2_counts_expired_leases_as_worker_deaths(db: &TestDb, dir: &Path) {
    let engine = match db {
        TestDb::Sqlite(_) => "sqlite",
        TestDb::Postgres(_) => "postgres",
    };
    let old = dir.join("migrations-v2");
    std::fs::create_dir_all(&old).unwrap();
    let source = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("crates/queue/migrations")
        .join(engine);
    for f in ["0001_initial.sql", "0002_slurm.sql"] {
        std::fs::copy(source.join(f), old.join(f)).unwrap();
    }
    db.migrate_with(&old);
    db.execute(
        "INSERT INTO campaigns (id, name, spec_toml, spec_hash, code_version, threads_per_run, created_at, updated_at)
         VALUES (1, 'old', '', '', '0', 1, 0, 0)",
    );
    db.execute(
        "INSERT INTO runs (id, campaign_id, run_key, spec_json, domain, shape, psi, seed, state, attempts, max_attempts, next_attempt_at, updated_at)
         VALUES (1, 1, 'ab', '{}', '2d', 'sphere', 1.0, 1, 'queued', 2, 2, 0, 0)",
    );
    db.execute(
        "INSERT INTO attempts (run_id, number, worker_id, host, pid, lease_token, started_at, ended_at, outcome)
         VALUES (1, 1, 'w', 'h', 1, 't1', 0, 1, 'lease-expired')",
    );
    let out = campaign(db, dir).arg("status").assert().code(2);
    assert!(
        stderr_of(&out).contains("older than this build"),
        "{}",
        stderr_of(&out)
    );
    campaign(db, dir).args(["cancel", "old"]).assert().success();
    assert_eq!(db.count("SELECT MAX(version) FROM _sqlx_migrations"), 5);
    assert_eq!(db.count("SELECT worker_deaths FROM runs"), 1);
    assert_eq!(db.count("SELECT attempts FROM runs"), 1);
    assert_eq!(db.count("SELECT max_worker_deaths FROM runs"), 10);
    status(db, dir);
}

/// `campaign report` without NAME stopped at the first campaign whose
/// report could not be written. Now it writes every other one and names
/// the ones it could not, with why (exit 1).
fn report_without_name_reports_every_campaign_it_can(db: &TestDb, dir: &Path) {
    for name in ["first", "second"] {
        let file = spheres_campaign(dir, name, 1, "");
        campaign(db, dir)
            .arg("submit")
            .arg(&file)
            .assert()
            .success();
    }
    std::fs::remove_dir_all(dir.join("report")).unwrap();
    std::fs::create_dir_all(dir.join("report")).unwrap();
    // report/first is a file: that report cannot be written.
    std::fs::write(dir.join("report").join("first"), "in the way").unwrap();
    let out = campaign(db, dir).arg("report").assert().code(1);
    let err = stderr_of(&out);
    assert!(err.contains("1 of 2 campaigns reported"), "{err}");
    assert!(err.contains("no report for campaign \"first\""), "{err}");
    assert!(dir.join("report/second/summary.json").exists(), "{err}");
}

/// A 4 s PostgreSQL outage made every worker exit 1 ("Connection reset by
/// peer") and their runs waited for their leases. Here the worker's
/// database refuses connections and its sessions are killed for 6 s while
/// runs are going: the worker rides it out, the campaign finishes, every
/// run is done exactly once.
#[test]
fn postgres_outage_under_a_running_worker_is_ridden_out() {
    let Some(db) = TestDb::postgres("outage") else {
        return;
    };
    let dir = support::scratch("pg-outage");
    let file = slow_stars_campaign(&dir, "slow", 1);
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("seeds = 1", "seeds = 3");
    std::fs::write(&file, text).unwrap();
    submit_detached(&db, &dir, &file);
    let w = worker(
        &db,
        &dir,
        &["--lease-seconds", "20", "--checkpoint-every", "0.5"],
    );
    wait_for("a run to finish", Duration::from_secs(120), || {
        db.count("SELECT COUNT(*) FROM runs WHERE state = 'done'") >= 1
    });
    let started = Instant::now();
    db.outage(Duration::from_secs(6));
    let err = finish(w);
    eprintln!(
        "outage drill: {:?} from outage start to worker exit",
        started.elapsed()
    );
    assert!(err.contains("database error"), "{err}");
    assert!(err.contains("the database answers again"), "{err}");
    assert_eq!(
        db.count("SELECT COUNT(*) FROM runs WHERE state = 'done'"),
        3
    );
    assert_eq!(db.count("SELECT COUNT(*) FROM results"), 3);
    // Nothing finished was computed again.
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE outcome = 'done'"),
        3
    );
    assert_eq!(db.count("SELECT MAX(attempts) FROM runs"), 1);
}

/// A worker gives up after --db-outage-seconds, with a clear message.
#[test]
fn worker_gives_up_after_the_outage_limit_with_a_clear_message() {
    let Some(db) = TestDb::postgres("giveup") else {
        return;
    };
    let dir = support::scratch("pg-giveup");
    let file = slow_stars_campaign(&dir, "slow", 1);
    submit_detached(&db, &dir, &file);
    let w = worker(
        &db,
        &dir,
        &["--db-outage-seconds", "2", "--checkpoint-every", "0.5"],
    );
    wait_for("the run to start", Duration::from_secs(60), || {
        db.count("SELECT COUNT(*) FROM runs WHERE state = 'running'") == 1
    });
    let blocker = db.begin_outage();
    let out = w.wait_with_output().unwrap();
    db.end_outage(blocker);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("giving up: the database"), "{err}");
    assert!(err.contains("--db-outage-seconds"), "{err}");
}

/// After `submit --detach` the campaign often sat only in campaign.db-wal:
/// a plain copy of campaign.db held no tables.
#[test]
fn copy_of_the_database_right_after_submit_detach_holds_the_queue() {
    let dir = support::scratch("wal-copy");
    for k in 0..5 {
        let db = TestDb::Sqlite(dir.join(format!("c{k}.db")));
        let file = spheres_campaign(&dir, "copy", 4, "");
        submit_detached(&db, &dir, &file);
        let copy = dir.join(format!("copy{k}.db"));
        std::fs::copy(dir.join(format!("c{k}.db")), &copy).unwrap();
        let wal = dir.join(format!("c{k}.db-wal"));
        assert!(
            std::fs::metadata(&wal).map(|m| m.len()).unwrap_or(0) == 0,
            "the WAL still holds pages"
        );
        assert_eq!(TestDb::Sqlite(copy).count("SELECT COUNT(*) FROM runs"), 4);
    }
}

/// A random, truncated or foreign file hung 30 s and said "pool timed
/// out", and a read-only command switched another program's database to
/// WAL; submit added 7 tables to it. Each is refused within 2 s with the
/// real cause, and left byte-identical.
#[test]
fn garbage_truncated_and_foreign_databases_are_refused_fast_and_untouched() {
    let dir = support::scratch("foreign");
    // A real campaign database to truncate.
    let good = TestDb::Sqlite(dir.join("good.db"));
    let file = spheres_campaign(&dir, "g", 30, "");
    submit_detached(&good, &dir, &file);
    let bytes = std::fs::read(dir.join("good.db")).unwrap();
    std::fs::write(dir.join("truncated.db"), &bytes[..bytes.len() / 2]).unwrap();
    let garbage: Vec<u8> = (0..100_000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    std::fs::write(dir.join("garbage.db"), &garbage).unwrap();
    // Another program's database: a table of its own, rollback journal.
    let foreign = TestDb::Sqlite(dir.join("foreign.db"));
    foreign.execute_creating("CREATE TABLE notes (id INTEGER PRIMARY KEY, body TEXT)");
    foreign.execute("INSERT INTO notes (body) VALUES ('mine')");
    let marked = TestDb::Sqlite(dir.join("marked.db"));
    marked.execute_creating("PRAGMA application_id = 42");
    marked.execute("CREATE TABLE campaigns (id INTEGER)");
    let cases = [
        ("garbage.db", "not a SQLite database"),
        ("truncated.db", "truncated"),
        ("foreign.db", "belongs to another program"),
        ("marked.db", "belongs to another program"),
    ];
    for (name, expected) in cases {
        let path = dir.join(name);
        let before = std::fs::read(&path).unwrap();
        for args in [
            vec!["status"],
            vec!["list"],
            vec!["worker", "--exit-when-empty"],
            vec!["submit", "--detach", file.to_str().unwrap()],
            vec!["cancel", "g"],
        ] {
            let start = Instant::now();
            let out = Command::cargo_bin("campaign")
                .unwrap()
                .args(&args)
                .arg("--db")
                .arg(&path)
                .current_dir(&dir)
                .assert()
                .code(2);
            let err = stderr_of(&out);
            let took = start.elapsed();
            assert!(err.contains(expected), "{name} {args:?}: {err}");
            assert!(
                took < Duration::from_secs(2),
                "{name} {args:?} took {took:?}"
            );
            assert_eq!(
                std::fs::read(&path).unwrap(),
                before,
                "{name} {args:?} changed it"
            );
            assert!(!dir.join(format!("{name}-wal")).exists(), "{name} {args:?}");
        }
    }
    // Ours is marked.
    assert_eq!(good.count("PRAGMA application_id"), 0x4743_4d50);
}

/// A small tmpfs mounted for a test (root only), unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(at: &Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(at).unwrap();
        let ok = Process::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("skipped: cannot mount a tmpfs here (needs root)");
            return None;
        }
        Some(Tmpfs(at.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Process::new("umount").arg(&self.0).status();
    }
}

/// SQLite hitting a full disk made the worker exit 1. Here the database's
/// file system is full for 5 s under a worker: it retries, reconnects
/// (a connection whose rollback failed stays inside a transaction) and
/// finishes every run exactly once when space is back.
/// A worker whose database disk stays full past its outage budget gives
/// up saying so, where, and how to resume; once the space is back a new
/// worker finishes every run.
#[test]
fn a_worker_that_gives_up_on_a_full_disk_says_how_to_resume() {
    let dir = support::scratch("disk-full-give-up");
    let Some(fs) = Tmpfs::mount(&dir.join("fs"), "3M") else {
        return;
    };
    let db = TestDb::Sqlite(fs.0.join("c.db"));
    submit_detached(&db, &dir, &spheres_campaign(&dir, "stuck", 6, ""));
    let filler = fs.0.join("filler");
    let free = free_kib(&fs.0);
    std::fs::write(&filler, vec![0u8; ((free - 40) * 1024) as usize]).unwrap_or(());
    let runs = dir.join("runs-elsewhere");
    let runs_arg = [
        "--runs-dir",
        runs.to_str().unwrap(),
        "--db-outage-seconds",
        "3",
    ];
    let out = worker(&db, &dir, &runs_arg).wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "the worker should give up: {err}");
    let words = format!(
        "the disk under the database {} is full (",
        fs.0.join("c.db").display()
    );
    assert!(err.contains(&words), "{err}");
    assert!(
        err.contains("once there is space again, start `campaign worker --db"),
        "{err}"
    );
    std::fs::remove_file(&filler).unwrap();
    let err = finish(worker(&db, &dir, &runs_arg[..2]));
    assert_eq!(
        db.count("SELECT COUNT(*) FROM runs WHERE state = 'done'"),
        6,
        "{err}"
    );
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE ended_at IS NULL"),
        0
    );
}

#[test]
fn sqlite_disk_full_under_a_worker_is_ridden_out() {
    let dir = support::scratch("disk-full");
    let Some(fs) = Tmpfs::mount(&dir.join("fs"), "3M") else {
        return;
    };
    let db = TestDb::Sqlite(fs.0.join("c.db"));
    let file = spheres_campaign(&dir, "full", 10, "");
    submit_detached(&db, &dir, &file);
    let filler = fs.0.join("filler");
    let free = free_kib(&fs.0);
    std::fs::write(&filler, vec![0u8; ((free - 40) * 1024) as usize]).unwrap_or(());
    let runs = dir.join("runs-elsewhere");
    let w = worker(&db, &dir, &["--runs-dir", runs.to_str().unwrap()]);
    std::thread::sleep(Duration::from_secs(5));
    std::fs::remove_file(&filler).unwrap();
    let err = finish(w);
    assert!(err.contains("database or disk is full"), "{err}");
    // In the tool's own words too: where, and how much room is left.
    let words = format!(
        "the disk under the database {} is full (",
        fs.0.join("c.db").display()
    );
    assert!(err.contains(&words) && err.contains(" KiB free)"), "{err}");
    assert!(err.contains("the database answers again"), "{err}");
    assert_eq!(
        db.count("SELECT COUNT(*) FROM runs WHERE state = 'done'"),
        10
    );
    assert_eq!(db.count("SELECT COUNT(*) FROM results"), 10);
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE outcome = 'done'"),
        10
    );
}

/// A stand-in for the children: runs the real `campaign run`, then prints
/// `tail` to stderr and exits with `code`.
fn odd_child(dir: &Path, body: &str) -> PathBuf {
    let path = dir.join("odd-child.sh");
    std::fs::write(
        &path,
        format!(
            "#!/bin/sh\n{body}\n",
            body = body.replace("CAMPAIGN", &campaign_bin().display().to_string())
        ),
    )
    .unwrap();
    assert!(
        Process::new("chmod")
            .arg("+x")
            .arg(&path)
            .status()
            .unwrap()
            .success()
    );
    path
}

/// The worker threw away a result.json the child had written when the
/// child's exit was odd (101 after a failed log write) and said only "exit
/// status 101". A complete result of the attempt is kept now; and a child
/// that panics before finishing is failed with the panic's message.
fn child_that_exits_101_after_its_result_keeps_it_and_a_panic_names_itself(
    db: &TestDb,
    dir: &Path,
) {
    let file = spheres_campaign(dir, "odd", 1, "");
    submit_detached(db, dir, &file);
    let after = odd_child(dir, "CAMPAIGN \"$@\"; exit 101");
    let out = Process::new(campaign_bin())
        .args(["worker", "--exit-when-empty", "--jobs", "1"])
        .env("CAMPAIGN_DB", db.arg())
        .env("CAMPAIGN_RUN_BINARY", &after)
        .current_dir(dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("its result is kept"), "{err}");
    assert_eq!(db.count("SELECT COUNT(*) FROM results"), 1);
    assert_eq!(db.count("SELECT attempts FROM runs"), 1);

    let file = spheres_campaign(dir, "panics", 1, "");
    submit_detached(db, dir, &file);
    let panics = odd_child(
        dir,
        "echo \"thread 'main' panicked at crates/physics/src/run/execute.rs:1:1:\" >&2\necho 'index out of bounds: the len is 3 but the index is 7' >&2\necho 'note: run with `RUST_BACKTRACE=1` environment variable to display a backtrace' >&2\nexit 101",
    );
    let out = Process::new(campaign_bin())
        .args([
            "worker",
            "--exit-when-empty",
            "--jobs",
            "1",
            "--campaign",
            "panics",
            "--retry-backoff",
            "0.1",
        ])
        .env("CAMPAIGN_DB", db.arg())
        .env("CAMPAIGN_RUN_BINARY", &panics)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = status(db, dir);
    let run = s["campaigns"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "panics")
        .unwrap()["runs"][0]
        .clone();
    assert_eq!(run["state"], "failed", "{s}");
    assert_eq!(
        run["last_error"],
        "the run panicked (exit status 101): panic: index out of bounds: the len is 3 but the index is 7",
        "{s}"
    );
}

/// OS errors appeared twice in messages (thiserror's `{source}` in the
/// message is also its `source()`, which `{:#}` prints again).
#[test]
fn os_errors_are_printed_once() {
    let dir = support::scratch("os-once");
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args([
            "run",
            "--domain",
            "2d",
            "--shape",
            "sphere",
            "--n",
            "3",
            "--out",
            "/dev/null/x",
        ])
        .current_dir(&dir)
        .assert()
        .failure();
    let err = stderr_of(&out);
    assert_eq!(err.matches("os error 20").count(), 1, "{err}");
}

/// Issue 31 (1): the first 100 bytes of a SQLite file, as (page size,
/// page count, whether the count is valid), and the file's length.
fn sqlite_header(path: &Path) -> (u64, u64, bool, u64) {
    let bytes = std::fs::read(path).unwrap();
    let page_size = match u16::from_be_bytes([bytes[16], bytes[17]]) {
        1 => 65_536,
        n => n as u64,
    };
    let pages = u32::from_be_bytes([bytes[28], bytes[29], bytes[30], bytes[31]]) as u64;
    (
        page_size,
        pages,
        bytes[92..96] == bytes[24..28],
        bytes.len() as u64,
    )
}

/// Whether SQLite reads the database whole (`PRAGMA quick_check` says ok),
/// through a read-only connection.
fn sqlite_checks_ok(path: &Path) -> bool {
    use sqlx::Connection;
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
        .block_on(async {
            let options = sqlx::sqlite::SqliteConnectOptions::new()
                .filename(path)
                .read_only(true);
            let Ok(mut conn) = sqlx::SqliteConnection::connect_with(&options).await else {
                return false;
            };
            let answer: Result<String, _> = sqlx::query_scalar("PRAGMA quick_check")
                .fetch_one(&mut conn)
                .await;
            let _ = conn.close().await;
            answer.is_ok_and(|a| a == "ok")
        })
}

/// A full disk cut short the checkpoint of a WAL database: page 1 was
/// written with the new page count, the file could not grow, the pages
/// stayed in its -wal. SQLite checked it clean, yet every command refused
/// it as "truncated … restore it from a copy". Built here without a full
/// disk: a reader holds the WAL, a second submission writes into it, the
/// copy of the main file gets the WAL's newest page 1. It opens, and its
/// runs read back; without its WAL the same file is refused as truncated,
/// and left untouched.
#[test]
fn a_database_whose_pages_are_in_its_wal_opens_and_reads_its_runs() {
    use sqlx::Connection;
    let dir = support::scratch("wal-pages");
    let db = TestDb::Sqlite(dir.join("c.db"));
    submit_detached(&db, &dir, &spheres_campaign(&dir, "first", 2, ""));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    // A read transaction keeps the checkpoints from copying the second
    // submission's pages into the main file.
    let mut reader = rt.block_on(async {
        let options = sqlx::sqlite::SqliteConnectOptions::new().filename(dir.join("c.db"));
        let mut conn = sqlx::SqliteConnection::connect_with(&options)
            .await
            .unwrap();
        sqlx::query("BEGIN").execute(&mut conn).await.unwrap();
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM runs")
            .fetch_one(&mut conn)
            .await
            .unwrap();
        assert_eq!(n, 2);
        conn
    });
    submit_detached(&db, &dir, &spheres_campaign(&dir, "second", 80, ""));
    let copy = dir.join("copy.db");
    std::fs::copy(dir.join("c.db"), &copy).unwrap();
    let wal = std::fs::read(dir.join("c.db-wal")).unwrap();
    rt.block_on(async {
        sqlx::query("ROLLBACK").execute(&mut reader).await.unwrap();
        reader.close().await.unwrap();
    });
    // The checkpoint's first write: the WAL's newest page 1 over the main
    // file's (frames: a 24-byte header, its page number first, then the
    // page; after the WAL's 32-byte header).
    let (page_size, _, _, _) = sqlite_header(&copy);
    let frame = 24 + page_size as usize;
    let newest_page_1 = (0..(wal.len() - 32) / frame)
        .rev()
        .map(|k| 32 + k * frame)
        .find(|at| wal[*at..*at + 4] == 1u32.to_be_bytes())
        .expect("the second submission wrote page 1 into the WAL");
    let mut main = std::fs::read(&copy).unwrap();
    main[..page_size as usize].copy_from_slice(&wal[newest_page_1 + 24..newest_page_1 + frame]);
    std::fs::write(&copy, &main).unwrap();
    std::fs::write(dir.join("copy.db-wal"), &wal).unwrap();
    // The situation of the issue: shorter than its header says, and sound.
    let (page_size, pages, valid, length) = sqlite_header(&copy);
    assert!(
        valid && length < pages * page_size,
        "premise: {length} bytes, header {pages} × {page_size} (valid: {valid})"
    );
    assert!(
        sqlite_checks_ok(&copy),
        "premise: SQLite reads the copy whole"
    );
    let copied = TestDb::Sqlite(copy.clone());
    let s = status(&copied, &dir);
    let runs: Vec<i64> = s["campaigns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["total"].as_i64().unwrap())
        .collect();
    assert_eq!(runs, vec![2, 80], "{s}");
    // The tool's own writes go on, and its close checkpoints the file whole.
    campaign(&copied, &dir)
        .args(["cancel", "second"])
        .assert()
        .success();
    let (page_size, pages, _, length) = sqlite_header(&copy);
    assert!(
        length >= pages * page_size,
        "{length} < {pages} × {page_size}"
    );
    assert_eq!(
        copied.count("SELECT COUNT(*) FROM runs WHERE state = 'cancelled'"),
        80
    );

    // Without its WAL nothing holds the missing pages: refused, untouched.
    let alone = dir.join("alone.db");
    std::fs::write(&alone, &main).unwrap();
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args(["status", "--db"])
        .arg(&alone)
        .assert()
        .code(2);
    let err = stderr_of(&out);
    assert!(err.contains("it is truncated"), "{err}");
    assert!(err.contains("restore it from a copy"), "{err}");
    assert_eq!(std::fs::read(&alone).unwrap(), main);
    assert!(!dir.join("alone.db-wal").exists());
    // With a WAL that does not hold them: SQLite says so, and so do we.
    let short = dir.join("short.db");
    std::fs::write(&short, &main).unwrap();
    std::fs::write(dir.join("short.db-wal"), &wal[..32]).unwrap();
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args(["status", "--db"])
        .arg(&short)
        .assert()
        .code(2);
    let err = stderr_of(&out);
    assert!(err.contains("SQLite cannot read it whole"), "{err}");
    assert!(err.contains("restore it from a copy"), "{err}");
    assert_eq!(std::fs::read(&short).unwrap(), main);
}

/// The df of a folder's file system: free KiB.
fn free_kib(at: &Path) -> u64 {
    let out = Process::new("df")
        .args(["-k", "--output=avail"])
        .arg(at)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    text.lines().last().unwrap().trim().parse::<u64>().unwrap()
}

/// Seed → final-state hash of a campaign's done runs (`campaign results`).
fn final_hashes(db: &TestDb, dir: &Path, name: &str) -> Vec<(u64, String)> {
    let out = campaign(db, dir)
        .args(["results", name, "--format", "json"])
        .assert()
        .success();
    let rows: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let mut hashes: Vec<(u64, String)> = rows
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["state"] == "done")
        .map(|r| {
            (
                r["seed"].as_u64().unwrap(),
                r["final_state_hash"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    hashes.sort();
    hashes
}

/// The database on a 400 KB file system: a submission that fits in its
/// WAL but whose checkpoint cannot grow the main file left the file
/// shorter than its header says, and once the file system was grown every
/// command refused it ("truncated … restore it from a copy"). Now the
/// commands open it, `retry` and `worker` resume the campaign, its runs
/// end with the final states they have on a disk that never filled, and
/// the file is whole again after them.
#[test]
fn a_full_disk_under_the_database_leaves_it_usable_once_the_disk_is_grown() {
    let dir = support::scratch("disk-grown");
    let Some(fs) = Tmpfs::mount(&dir.join("fs"), "400k") else {
        return;
    };
    let db = TestDb::Sqlite(fs.0.join("c.db"));
    submit_detached(&db, &dir, &spheres_campaign(&dir, "small", 2, ""));
    // Room for the next submission's WAL (~100 KB), not for its checkpoint.
    let filler = fs.0.join("filler");
    let free = free_kib(&fs.0);
    std::fs::write(&filler, vec![0u8; ((free - 150) * 1024) as usize]).unwrap();
    let out = campaign(&db, &dir)
        .args(["submit", "--detach", "--db-outage-seconds", "5"])
        .arg(spheres_campaign(&dir, "big", 80, ""))
        .assert();
    let err = stderr_of(&out);
    let (page_size, pages, valid, length) = sqlite_header(&fs.0.join("c.db"));
    let cut_short = valid && length < pages * page_size;
    eprintln!(
        "after the full disk: submit exited {:?}, c.db has {length} bytes, its header says {pages} × {page_size}{}",
        out.get_output().status.code(),
        if cut_short { " (cut short)" } else { "" }
    );
    assert!(
        cut_short,
        "premise: the checkpoint was cut short by the full disk ({err})"
    );
    // The file system grows.
    let grown = Process::new("mount")
        .args(["-o", "remount,size=4m"])
        .arg(&fs.0)
        .status()
        .unwrap();
    assert!(grown.success());
    let runs = dir.join("runs-elsewhere");
    let s = status(&db, &dir);
    assert_eq!(s["campaigns"].as_array().unwrap().len(), 2, "{s}");
    campaign(&db, &dir)
        .args(["cancel", "big"])
        .assert()
        .success();
    campaign(&db, &dir)
        .args(["retry", "small"])
        .assert()
        .success();
    let err = finish(worker(&db, &dir, &["--runs-dir", runs.to_str().unwrap()]));
    assert!(err.contains("done small"), "{err}");
    assert_eq!(
        db.count("SELECT COUNT(*) FROM runs WHERE state = 'done'"),
        2
    );
    // Each run ends with the packing it has where the disk never filled.
    let reference_dir = support::scratch("disk-grown-reference");
    let reference = TestDb::sqlite(&reference_dir);
    campaign(&reference, &reference_dir)
        .arg("submit")
        .arg(spheres_campaign(&reference_dir, "small", 2, ""))
        .assert()
        .success();
    assert_eq!(
        final_hashes(&db, &dir, "small"),
        final_hashes(&reference, &reference_dir, "small")
    );
    campaign(&db, &dir)
        .args(["retry", "big"])
        .assert()
        .success();
    assert_eq!(
        db.count("SELECT COUNT(*) FROM runs WHERE state = 'queued'"),
        80
    );
    let (page_size, pages, _, length) = sqlite_header(&fs.0.join("c.db"));
    assert!(
        length >= pages * page_size,
        "{length} < {pages} × {page_size}"
    );
    std::fs::remove_file(&filler).unwrap();
}

/// Issue 31 (2): a result the database refused for good (not an outage)
/// made the worker exit 1 and left the run's attempt open. Here the
/// database refuses results whose k has no interval: the worker names the
/// run and the field, keeps result.json, ends each attempt as failed; once
/// the refusal is gone, `retry` and a worker store the result.
fn a_refused_result_names_its_run_and_field_and_is_stored_once_allowed(db: &TestDb, dir: &Path) {
    submit_detached(db, dir, &spheres_campaign(dir, "refused", 1, ""));
    let (refuse, allow) = match db {
        TestDb::Sqlite(_) => (
            "CREATE TRIGGER refuse BEFORE INSERT ON results WHEN NEW.k_ci_low IS NULL
             BEGIN SELECT RAISE(ABORT, 'this test refuses results.k_ci_low'); END",
            "DROP TRIGGER refuse",
        ),
        TestDb::Postgres(_) => (
            "ALTER TABLE results ALTER COLUMN k_ci_low SET NOT NULL",
            "ALTER TABLE results ALTER COLUMN k_ci_low DROP NOT NULL",
        ),
    };
    db.execute(refuse);
    let err = finish(worker(db, dir, &["--retry-backoff", "0.1"]));
    assert!(err.contains("could not be stored"), "{err}");
    assert!(err.contains("refused 2d Ψ=1 seed 1"), "{err}");
    assert!(err.contains("k_ci95[0]"), "{err}");
    assert!(err.contains("result.json is kept"), "{err}");
    let run_dir = the_run_dir(dir, "refused");
    let kept: Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("result.json")).unwrap())
            .unwrap();
    assert!(
        kept["analysis"]["contacts"]["forces"]["tail"]["missing"].is_string(),
        "premise: k has no interval: {kept}"
    );
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE ended_at IS NULL"),
        0
    );
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE outcome = 'failed'"),
        2
    );
    assert_eq!(
        db.count("SELECT COUNT(*) FROM runs WHERE state = 'failed'"),
        1
    );
    assert_eq!(db.count("SELECT COUNT(*) FROM results"), 0);
    db.execute(allow);
    campaign(db, dir)
        .args(["retry", "refused"])
        .assert()
        .success();
    let err = finish(worker(db, dir, &[]));
    assert!(err.contains("done refused"), "{err}");
    assert_eq!(db.count("SELECT COUNT(*) FROM results"), 1);
    assert_eq!(
        db.count("SELECT COUNT(*) FROM attempts WHERE ended_at IS NULL"),
        0
    );
}
