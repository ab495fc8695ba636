//! `campaign export` and `campaign import` through the binary: a campaign
//! exported from a SQLite database is imported into the database under
//! test (SQLite, and PostgreSQL when configured), where status, report,
//! results, show and logs must say what they said on the original, and a
//! worker must resume an unfinished run from its checkpoint. Importing
//! again changes nothing; conflicting or damaged archives are refused with
//! nothing written.

mod support;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::time::Duration;

use assert_cmd::Command;
use serde_json::Value;
use support::{TestDb, campaign, slow_stars_campaign, spheres_campaign, stdout, wait_for};

on_both_backends!(
    round_trip_keeps_status_report_results_and_files,
    importing_twice_changes_nothing,
    a_different_result_under_the_same_key_is_refused_with_nothing_written,
    a_damaged_archive_is_refused_with_nothing_written,
    a_running_run_comes_in_queued_and_resumes_from_its_checkpoint,
);

fn json(c: &mut Command) -> Value {
    serde_json::from_str(&stdout(c)).unwrap()
}

/// The source side: a SQLite database in `dir/src`, its runs in
/// `dir/src/runs`.
fn source(dir: &Path) -> (TestDb, PathBuf) {
    let src = dir.join("src");
    std::fs::create_dir_all(&src).unwrap();
    (TestDb::sqlite(&src), src)
}

/// A finished tiny campaign `name` of two runs in the source database.
fn finished_source(dir: &Path, name: &str) -> (TestDb, PathBuf) {
    let (db, src) = source(dir);
    let file = spheres_campaign(&src, name, 2, "");
    campaign(&db, &src)
        .arg("submit")
        .arg(&file)
        .assert()
        .success();
    (db, src)
}

fn export(db: &TestDb, cwd: &Path, name: &str, out: &Path, extra: &[&str]) {
    campaign(db, cwd)
        .args(["export", name, "--out"])
        .arg(out)
        .args(extra)
        .assert()
        .success();
}

fn import(db: &TestDb, cwd: &Path, archive: &Path) -> assert_cmd::assert::Assert {
    campaign(db, cwd).arg("import").arg(archive).assert()
}

/// Every file under `root`, with its bytes.
fn tree(root: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

/// The counts and the runs (key, state, attempts) of `status --json`.
fn counts_and_runs(status: &Value) -> Value {
    let c = &status["campaigns"][0];
    let runs: Vec<Value> = c["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| serde_json::json!([r["run_key"], r["state"], r["attempts"], r["max_attempts"]]))
        .collect();
    serde_json::json!({
        "name": c["name"], "total": c["total"], "queued": c["queued"], "running": c["running"],
        "done": c["done"], "failed": c["failed"], "cancelled": c["cancelled"], "runs": runs,
    })
}

fn round_trip_keeps_status_report_results_and_files(db: &TestDb, dir: &Path) {
    let (src_db, src) = finished_source(dir, "trip");
    let archive = dir.join("trip.tar.gz");
    export(&src_db, &src, "trip", &archive, &["--with-packings"]);
    let out = import(db, dir, &archive).success();
    let said = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(said.contains("2 runs added (2 done"), "{said}");

    let status = |d: &TestDb, cwd: &Path| json(campaign(d, cwd).args(["status", "trip", "--json"]));
    let original = status(&src_db, &src);
    assert_eq!(original["campaigns"][0]["done"], 2, "{original}");
    assert_eq!(
        counts_and_runs(&status(db, dir)),
        counts_and_runs(&original)
    );

    let summary = |d: &TestDb, cwd: &Path| {
        json(campaign(d, cwd).args(["report", "trip", "--json"]))["reports"][0]["summary"].clone()
    };
    let expected = summary(&src_db, &src);
    assert!(expected["counts"].is_object(), "{expected}");
    assert_eq!(summary(db, dir), expected);

    let results = |d: &TestDb, cwd: &Path| {
        stdout(campaign(d, cwd).args(["results", "trip", "--format", "json"]))
    };
    assert_eq!(results(db, dir), results(&src_db, &src));

    // show: the same attempts, and the run directory where this database's
    // layout puts it, with the original's files.
    let key = original["campaigns"][0]["runs"][0]["run_key"]
        .as_str()
        .unwrap()
        .to_string();
    let show = |d: &TestDb, cwd: &Path| json(campaign(d, cwd).args(["show", &key, "--json"]));
    let (here, there) = (show(db, dir), show(&src_db, &src));
    assert_eq!(here["attempts"], there["attempts"]);
    assert_eq!(here["state"], "done");
    let run_dir = dir.join("runs").join("trip").join(&key[..16]);
    let src_dir = src.join("runs").join("trip").join(&key[..16]);
    for file in [
        "result.json",
        "run.log",
        "packing.json",
        "packing.vtu",
        "contacts.vtp",
        "contacts.csv",
    ] {
        assert_eq!(
            std::fs::read(run_dir.join(file)).unwrap(),
            std::fs::read(src_dir.join(file)).unwrap(),
            "{file}"
        );
    }
    assert!(!run_dir.join("checkpoint.bin").exists());
    assert_eq!(
        stdout(campaign(db, dir).args(["logs", &key])),
        stdout(campaign(&src_db, &src).args(["logs", &key]))
    );
}

fn importing_twice_changes_nothing(db: &TestDb, dir: &Path) {
    let (src_db, src) = finished_source(dir, "twice");
    let archive = dir.join("twice.tar.gz");
    export(&src_db, &src, "twice", &archive, &[]);
    import(db, dir, &archive).success();
    let before = (db.fingerprint(), tree(&dir.join("runs")));
    let out = import(db, dir, &archive).success();
    let said = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(
        said.contains("nothing imported") && said.contains("2 runs"),
        "{said}"
    );
    assert_eq!((db.fingerprint(), tree(&dir.join("runs"))), before);
    assert_eq!(db.count("SELECT COUNT(*) FROM runs"), 2);
    assert_eq!(db.count("SELECT COUNT(*) FROM results"), 2);
}

fn a_different_result_under_the_same_key_is_refused_with_nothing_written(db: &TestDb, dir: &Path) {
    let (src_db, src) = finished_source(dir, "clash");
    let first = dir.join("first.tar.gz");
    export(&src_db, &src, "clash", &first, &[]);
    // The same runs, one of them with another result.
    let key: String = {
        let s = json(campaign(&src_db, &src).args(["status", "clash", "--json"]));
        s["campaigns"][0]["runs"][1]["run_key"]
            .as_str()
            .unwrap()
            .to_string()
    };
    src_db.execute(&format!(
        "UPDATE results SET result_json = json_set(result_json, '$.wall_time_s', 12345.5)
         WHERE run_id = (SELECT id FROM runs WHERE run_key = '{key}')"
    ));
    let second = dir.join("second.tar.gz");
    export(&src_db, &src, "clash", &second, &[]);

    import(db, dir, &first).success();
    let before = (db.fingerprint(), tree(&dir.join("runs")));
    let out = import(db, dir, &second).code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        err.contains(&key) && err.contains("another result"),
        "{err}"
    );
    assert!(err.contains("nothing was imported"), "{err}");
    assert_eq!((db.fingerprint(), tree(&dir.join("runs"))), before);
}

/// The archive with `member`'s content replaced by `content`, every other
/// member (the manifest too) as it was: what a tampered or bit-rotten
/// member looks like once the compression is intact.
fn with_member_replaced(archive: &Path, member: &str, content: &[u8]) -> Vec<u8> {
    let mut reader = tar::Archive::new(flate2::read::GzDecoder::new(
        std::fs::File::open(archive).unwrap(),
    ));
    let mut builder = tar::Builder::new(flate2::write::GzEncoder::new(
        Vec::new(),
        flate2::Compression::default(),
    ));
    for entry in reader.entries().unwrap() {
        let mut entry = entry.unwrap();
        let path = entry.path().unwrap().to_str().unwrap().to_string();
        let mut bytes = Vec::new();
        entry.read_to_end(&mut bytes).unwrap();
        if path == member {
            bytes = content.to_vec();
        }
        let mut header = entry.header().clone();
        header.set_size(bytes.len() as u64);
        builder
            .append_data(&mut header, &path, bytes.as_slice())
            .unwrap();
    }
    builder.into_inner().unwrap().finish().unwrap()
}

fn a_damaged_archive_is_refused_with_nothing_written(db: &TestDb, dir: &Path) {
    let (src_db, src) = finished_source(dir, "rot");
    let archive = dir.join("rot.tar.gz");
    export(&src_db, &src, "rot", &archive, &[]);
    let bytes = std::fs::read(&archive).unwrap();
    let key: String = {
        let s = json(campaign(&src_db, &src).args(["status", "rot", "--json"]));
        s["campaigns"][0]["runs"][0]["run_key"]
            .as_str()
            .unwrap()
            .to_string()
    };
    // The database under test already holds another campaign.
    let other = spheres_campaign(dir, "other", 1, "");
    campaign(db, dir)
        .args(["submit", "--detach"])
        .arg(&other)
        .assert()
        .success();
    let before = db.fingerprint();

    let result = format!("runs/{key}/result.json");
    let original: Vec<u8> = {
        let mut r = tar::Archive::new(flate2::read::GzDecoder::new(bytes.as_slice()));
        let mut e = r
            .entries()
            .unwrap()
            .map(|e| e.unwrap())
            .find(|e| e.path().unwrap().to_str() == Some(result.as_str()))
            .unwrap();
        let mut v = Vec::new();
        e.read_to_end(&mut v).unwrap();
        v
    };
    let mut altered = original.clone();
    let at = altered.len() / 2;
    altered[at] = if altered[at] == b'7' { b'8' } else { b'7' };
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 2] ^= 0x10;
    let cases: Vec<(&str, Vec<u8>, Vec<&str>)> = vec![
        (
            "truncated",
            bytes[..bytes.len() * 2 / 3].to_vec(),
            vec!["damaged"],
        ),
        ("flipped", flipped, vec!["damaged"]),
        (
            "altered",
            with_member_replaced(&archive, &result, &altered),
            vec!["damaged", &result, "does not match the manifest"],
        ),
        (
            "cut member",
            with_member_replaced(&archive, &result, &original[..original.len() - 1]),
            vec!["damaged", &result],
        ),
        (
            "not an archive",
            b"name = \"rot\"\n".to_vec(),
            vec!["not a campaign archive", "campaign export"],
        ),
    ];
    for (what, content, expected) in cases {
        let path = dir.join(format!("{}.tar.gz", what.replace(' ', "-")));
        std::fs::write(&path, content).unwrap();
        let out = import(db, dir, &path).code(2);
        let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        for e in expected {
            assert!(err.contains(e), "{what}: expected '{e}' in: {err}");
        }
        assert_eq!(db.fingerprint(), before, "{what} changed the database");
        assert!(
            !dir.join("runs").join("rot").exists(),
            "{what} wrote run files"
        );
    }
    // The intact archive goes in.
    import(db, dir, &archive).success();
    assert_eq!(db.count("SELECT COUNT(*) FROM results"), 2);
}

fn worker(db: &TestDb, cwd: &Path) -> Child {
    Process::new(assert_cmd::cargo::cargo_bin("campaign"))
        .args([
            "worker",
            "--exit-when-empty",
            "--jobs",
            "1",
            "--checkpoint-every",
            "0.3",
        ])
        .env("CAMPAIGN_DB", db.arg())
        .current_dir(cwd)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(w: Child) {
    let out = w.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn final_hash(run_dir: &Path) -> Value {
    let r: Value =
        serde_json::from_slice(&std::fs::read(run_dir.join("result.json")).unwrap()).unwrap();
    r["final_state_hash"].clone()
}

/// A worker killed mid-run leaves its run `running` under a lease, and its
/// orphaned child checkpoints and stops. Exported then with its
/// checkpoint, the run comes in queued, its attempt closed and given back,
/// and the first worker there resumes it at once from the checkpoint, to
/// the state the original reaches when it carries on.
fn a_running_run_comes_in_queued_and_resumes_from_its_checkpoint(db: &TestDb, dir: &Path) {
    let (src_db, src) = source(dir);
    let file = slow_stars_campaign(&src, "slow", 3);
    campaign(&src_db, &src)
        .args(["submit", "--detach"])
        .arg(&file)
        .assert()
        .success();
    let key: String = {
        let s = json(campaign(&src_db, &src).args(["status", "slow", "--json"]));
        s["campaigns"][0]["runs"][0]["run_key"]
            .as_str()
            .unwrap()
            .to_string()
    };
    let src_dir = src.join("runs").join("slow").join(&key[..16]);
    let mut first = worker(&src_db, &src);
    wait_for("a checkpoint", Duration::from_secs(60), || {
        src_dir.join("checkpoint.bin").exists()
    });
    first.kill().unwrap(); // SIGKILL: the lease stays
    first.wait().unwrap();
    wait_for("the orphaned run to stop", Duration::from_secs(60), || {
        std::fs::read_to_string(src_dir.join("run.log"))
            .is_ok_and(|l| l.contains("interrupted; checkpoint"))
    });
    let s = json(campaign(&src_db, &src).args(["status", "slow", "--json"]));
    assert_eq!(s["campaigns"][0]["running"], 1, "{s}");

    let archive = dir.join("slow.tar.gz");
    export(&src_db, &src, "slow", &archive, &["--with-checkpoints"]);
    let out = import(db, dir, &archive).success();
    let said = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(said.contains("1 that were running queued again"), "{said}");
    let run_dir = dir.join("runs").join("slow").join(&key[..16]);
    assert_eq!(
        std::fs::read(run_dir.join("checkpoint.bin")).unwrap(),
        std::fs::read(src_dir.join("checkpoint.bin")).unwrap()
    );
    let s = json(campaign(db, dir).args(["status", "slow", "--json"]));
    let run = &s["campaigns"][0]["runs"][0];
    assert_eq!(
        (&run["state"], &run["attempts"], &run["lease_owner"]),
        (&"queued".into(), &0.into(), &Value::Null),
        "{s}"
    );
    assert_eq!(
        db.count(
            "SELECT COUNT(*) FROM attempts WHERE outcome = 'interrupted' AND ended_at IS NOT NULL"
        ),
        1
    );

    // Resumed here at once (no lease to wait out), and on the original once
    // its lease has expired: the same final state.
    finish(worker(db, dir));
    let s = json(campaign(db, dir).args(["status", "slow", "--json"]));
    assert_eq!(s["campaigns"][0]["done"], 1, "{s}");
    let log = std::fs::read_to_string(run_dir.join("run.log")).unwrap();
    let last_attempt = log.rsplit("worker: attempt ").next().unwrap();
    assert!(last_attempt.contains("resuming from"), "{log}");
    src_db.execute("UPDATE runs SET lease_expires_at = 0");
    finish(worker(&src_db, &src));
    assert_eq!(final_hash(&run_dir), final_hash(&src_dir));
}
