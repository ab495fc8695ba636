//! One run through the binary: `campaign show` and `campaign logs` by run
//! key, key prefix and CAMPAIGN:domain:psi:seed, their errors for unknown
//! and ambiguous runs, `logs --follow` ending with the run, the progress
//! lines in run.log, the worker's line with wall time and k, and the
//! campaign ETA of `status`.

mod support;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::time::{Duration, Instant};

use assert_cmd::Command;
use serde_json::Value;
use support::{
    TINY_MIXED, campaign_bin, json_of, scratch, stdout, tiny_campaign_file, wait_at_most,
};

/// `campaign ARGS --db DB` in `dir`.
fn campaign(dir: &Path, db: &Path, args: &[&str]) -> Command {
    let mut c = Command::cargo_bin("campaign").unwrap();
    c.current_dir(dir).args(args).arg("--db").arg(db);
    c
}

/// Standard error of a command that must exit 2 (bad input).
fn refused(c: &mut Command) -> String {
    let out = c.assert().code(2);
    String::from_utf8_lossy(&out.get_output().stderr).to_string()
}

fn status(dir: &Path, db: &Path) -> Value {
    json_of(stdout(&mut campaign(dir, db, &["status", "--json"])).as_bytes())["campaigns"][0]
        .clone()
}

#[test]
fn show_and_logs_of_a_finished_run_by_key_prefix_and_name() {
    let dir = scratch("finished");
    let (file, db) = tiny_campaign_file(&dir, TINY_MIXED);
    // Before any run has finished: the ETA is unknown, and says so.
    campaign(&dir, &db, &["submit", "--detach"])
        .arg(&file)
        .assert()
        .success();
    let c = status(&dir, &db);
    assert_eq!(c["eta_s"], Value::Null, "{c}");
    assert!(
        c["eta_basis"].as_str().unwrap().contains("ETA unknown"),
        "{c}"
    );
    let text = stdout(&mut campaign(&dir, &db, &["status"]));
    assert!(text.contains("ETA unknown"), "{text}");
    let out = campaign(&dir, &db, &["worker", "--exit-when-empty", "--jobs", "2"])
        .assert()
        .success();
    // The worker's lines: wall time and k of each run.
    let worker = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    let done_line = worker
        .lines()
        .find(|l| l.contains("done tiny 2d Ψ=0.96 seed 1: "))
        .unwrap_or_else(|| panic!("{worker}"));
    assert!(
        done_line.contains(" s, k = ") || done_line.contains(" s, k undefined"),
        "{done_line}"
    );
    let c = status(&dir, &db);
    assert_eq!(c["done"], 3, "{c}");
    assert_eq!(c["eta_s"], 0.0, "{c}");
    let run = c["runs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["domain"] == "2d" && r["psi"] == 0.96)
        .unwrap()
        .clone();
    let key = run["run_key"].as_str().unwrap().to_string();

    // show: by key, by prefix (the run directory's name, in capitals too),
    // by CAMPAIGN:domain:psi:seed; the same run each time.
    let show =
        |run: &str| json_of(stdout(&mut campaign(&dir, &db, &["show", run, "--json"])).as_bytes());
    let shown = show(&key);
    assert_eq!(shown["run_key"], key.as_str());
    assert_eq!(shown["run"], "tiny:2d:0.96:1");
    assert_eq!(shown["state"], "done");
    assert_eq!(shown["attempts"], 1);
    assert_eq!(shown["spec"]["n"], 16, "{shown}");
    assert!(shown["wall_time_s"].as_f64().unwrap() > 0.0, "{shown}");
    let run_dir = PathBuf::from(shown["dir"].as_str().unwrap());
    assert!(run_dir.join("result.json").is_file(), "{shown}");
    let result = &shown["result"];
    assert_eq!(result["n_particles"], 16, "{shown}");
    for field in [
        "measure_state",
        "k",
        "k_ci95",
        "shape_type",
        "max_impact_speed_m_s",
        "top_wall_force_n",
        "bottom_wall_force_n",
    ] {
        assert!(result.get(field).is_some(), "{field}: {shown}");
    }
    assert_eq!(shown["attempt_history"][0]["outcome"], "done", "{shown}");
    let dir_name = run_dir.file_name().unwrap().to_str().unwrap().to_string();
    assert_eq!(show(&dir_name)["run_key"], key.as_str());
    assert_eq!(show(&key[..6].to_uppercase())["run_key"], key.as_str());
    assert_eq!(show("tiny:2d:0.96:1")["run_key"], key.as_str());
    let text = stdout(&mut campaign(&dir, &db, &["show", &key[..8]]));
    for part in [
        key.as_str(),
        "tiny:2d:0.96:1",
        "done (attempt 1 of at most 1)",
        "wall time",
        "tail exponent",
        "max impact speed",
        "wall forces      top ",
        "resolved spec",
    ] {
        assert!(text.contains(part), "{part}: {text}");
    }

    // logs: the worker's attempt line, the progress lines, the end.
    for how in [key.as_str(), &key[..10], "tiny:2d:0.96:1"] {
        let log = stdout(&mut campaign(&dir, &db, &["logs", how]));
        assert!(log.contains("worker: attempt 1/1 of tiny 2d"), "{log}");
        assert!(
            log.lines()
                .any(|l| l.contains(" INFO fill ") && l.contains("% t = ")),
            "a progress line: {log}"
        );
        assert!(log.contains("top force"), "{log}");
        assert!(log.contains("done: 16 particles"), "{log}");
    }
    // --follow on a finished run prints the log and ends at once.
    let log = stdout(&mut campaign(&dir, &db, &["logs", &key, "--follow"]));
    assert!(log.contains("done: 16 particles"), "{log}");

    // plot: by name into --out, by run directory into that directory; a
    // 3D run (cylinder) too. Every figure is a PNG with an SVG twin.
    let plots = dir.join("plots");
    for (run, out) in [
        ("tiny:2d:0.96:1".to_string(), Some(&plots)),
        (run_dir.display().to_string(), None),
        ("tiny:3d:0.86:1".to_string(), Some(&plots)),
    ] {
        let mut c = campaign(&dir, &db, &["plot", &run]);
        if let Some(out) = out {
            c.arg("--out").arg(out);
        }
        let printed = stdout(&mut c);
        let into = out.cloned().unwrap_or_else(|| run_dir.clone());
        for name in ["plot_pf", "plot_pi", "plot_packing"] {
            let png = into.join(format!("{name}.png"));
            assert!(printed.contains(&png.display().to_string()), "{printed}");
            let bytes = std::fs::read(&png).unwrap();
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", png.display());
            let svg = std::fs::read_to_string(png.with_extension("svg")).unwrap();
            assert!(svg.contains("<svg") && svg.len() > 2_000, "{name}");
        }
    }

    // Unknown runs: what is wrong and what to give.
    let firsts: Vec<char> = c["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["run_key"].as_str().unwrap().chars().next().unwrap())
        .collect();
    let absent = "0123456789abcdef"
        .chars()
        .find(|ch| !firsts.contains(ch))
        .unwrap()
        .to_string();
    let err = refused(&mut campaign(&dir, &db, &["show", &absent]));
    assert!(
        err.contains(&format!(
            "no run key in {} starts with '{absent}'",
            db.display()
        )) && err.contains("status --json"),
        "{err}"
    );
    let err = refused(&mut campaign(&dir, &db, &["logs", "tiny:2d:0.5:1"]));
    assert!(
        err.contains("no 2d run of seed 1 with Ψ = 0.5") && err.contains("Ψ = 0.96, 0.754"),
        "{err}"
    );
    let err = refused(&mut campaign(&dir, &db, &["show", "tiny:2d:0.96:7"]));
    assert!(err.contains("no 2d run of seed 7"), "{err}");
    let err = refused(&mut campaign(&dir, &db, &["show", "nope:2d:0.96:1"]));
    assert!(
        err.contains("no campaign named 'nope'") && err.contains("tiny"),
        "{err}"
    );
    let err = refused(&mut campaign(&dir, &db, &["show", "runs/tiny"]));
    assert!(err.contains("CAMPAIGN:domain:psi:seed"), "{err}");
    let err = refused(&mut campaign(&dir, &db, &["show", "tiny:2d:0.96"]));
    assert!(err.contains("not 4"), "{err}");

    // Ambiguous: the same runs under a second campaign name.
    campaign(&dir, &db, &["submit", "--detach", "--new-name", "again"])
        .arg(&file)
        .assert()
        .success();
    let err = refused(&mut campaign(&dir, &db, &["show", &key[..12]]));
    assert!(
        err.contains(&format!("run key prefix '{}' is ambiguous", &key[..12]))
            && err.contains("tiny:2d:0.96:1")
            && err.contains("again:2d:0.96:1")
            && err.contains("give CAMPAIGN:domain:psi:seed"),
        "{err}"
    );
    // The other name form tells them apart; the new one has no log yet.
    assert_eq!(show("again:2d:0.96:1")["state"], "queued");
    let err = refused(&mut campaign(&dir, &db, &["logs", "again:2d:0.96:1"]));
    assert!(
        err.contains("not started yet") && err.contains("--follow"),
        "{err}"
    );
    let err = refused(&mut campaign(&dir, &db, &["plot", "again:2d:0.96:1"]));
    assert!(
        err.contains("has not finished") && err.contains("campaign show"),
        "{err}"
    );
}

#[test]
fn logs_follow_waits_for_the_run_and_ends_with_it() {
    let dir = scratch("follow");
    let one = TINY_MIXED[..TINY_MIXED.find("[[domain]]").unwrap()].to_string()
        + "[[domain]]\ndomain = \"3d\"\npsi = [0.86]\n";
    let (file, db) = tiny_campaign_file(&dir, &one);
    campaign(&dir, &db, &["submit", "--detach"])
        .arg(&file)
        .assert()
        .success();
    let mut follow = Process::new(campaign_bin())
        .args(["logs", "tiny:3d:0.86:1", "--follow", "--db"])
        .arg(&db)
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        follow.try_wait().unwrap().is_none(),
        "--follow ended while the run was queued"
    );
    campaign(
        &dir,
        &db,
        &["-q", "worker", "--exit-when-empty", "--jobs", "1"],
    )
    .assert()
    .success();
    let status = wait_at_most(&mut follow, Duration::from_secs(20), "logs --follow");
    assert!(status.success(), "{status:?}");
    let mut out = String::new();
    follow
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    let mut err = String::new();
    follow
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    // The whole log, once: from the attempt line to the run's last line.
    assert_eq!(out.matches("worker: attempt 1/1").count(), 1, "{out}");
    assert!(out.contains("top force"), "{out}");
    assert!(out.contains("done: 16 particles"), "{out}");
    assert!(err.contains("is done"), "{err}");
}

/// A run of about a minute: `show` sees its progress within seconds (not
/// only at the lease renewal, 15 s by default), `logs` its first lines,
/// and a cancel stops it.
#[test]
fn show_and_logs_of_a_running_run_see_its_progress_within_seconds() {
    let dir = scratch("running");
    let long = TINY_MIXED[..TINY_MIXED.find("[[domain]]").unwrap()]
        .replace("n = 16", "n = 120")
        .replace("settle = \"early-stop\"", "settle = \"paper\"")
        + "[[domain]]\ndomain = \"3d\"\npsi = [0.86]\n";
    let (file, db) = tiny_campaign_file(&dir, &long);
    campaign(&dir, &db, &["submit", "--detach"])
        .arg(&file)
        .assert()
        .success();
    let mut worker = Process::new(campaign_bin())
        .args(["-q", "worker", "--exit-when-empty", "--jobs", "1", "--db"])
        .arg(&db)
        .current_dir(&dir)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut started_at = None;
    let seen = loop {
        let out = campaign(&dir, &db, &["show", "tiny:3d:0.86:1", "--json"])
            .assert()
            .success();
        let shown = json_of(&out.get_output().stdout);
        if shown["state"] == "running" {
            started_at.get_or_insert_with(Instant::now);
            if shown["fraction"].as_f64().unwrap_or(0.0) > 0.0 {
                break shown;
            }
        }
        assert_ne!(
            shown["state"], "done",
            "ended before its progress was seen: {shown}"
        );
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no progress in the store after 30 s: {shown}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    let lag = started_at.unwrap().elapsed();
    assert!(
        lag < Duration::from_secs(10),
        "progress reached the store {lag:?} after the run started"
    );
    assert!(seen["phase"].is_string(), "{seen}");
    assert!(seen["running_for_s"].as_f64().is_some(), "{seen}");
    assert_eq!(seen["result"], Value::Null, "{seen}");
    let text = stdout(&mut campaign(&dir, &db, &["show", "tiny:3d:0.86:1"]));
    assert!(text.contains("running: "), "{text}");
    let log = stdout(&mut campaign(&dir, &db, &["logs", "tiny:3d:0.86:1"]));
    assert!(log.contains("worker: attempt 1/1 of tiny 3d"), "{log}");
    campaign(&dir, &db, &["cancel", "tiny"]).assert().success();
    let status = wait_at_most(&mut worker, Duration::from_secs(30), "worker after cancel");
    assert!(status.success(), "{status:?}");
    assert_eq!(
        json_of(
            stdout(&mut campaign(
                &dir,
                &db,
                &["show", "tiny:3d:0.86:1", "--json"]
            ))
            .as_bytes()
        )["state"],
        "cancelled"
    );
}
