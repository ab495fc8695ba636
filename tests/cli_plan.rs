//! `campaign plan` through the binary: every shipped campaign file plans,
//! in both forms, without creating any database; `submit --dry-run` prints
//! the same plan and writes nothing.

use assert_cmd::Command;
use serde_json::Value;

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gc-cli-plan-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn campaign_files() -> Vec<std::path::PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_shipped_campaign_plans_without_a_database() {
    let files = campaign_files();
    assert!(files.len() >= 4, "{files:?}");
    let cwd = scratch("files");
    for file in files {
        let table = Command::cargo_bin("campaign")
            .unwrap()
            .current_dir(&cwd)
            .args(["plan"])
            .arg(&file)
            .assert()
            .success();
        let text = String::from_utf8_lossy(&table.get_output().stdout).to_string();
        assert!(text.contains("total:"), "{}: {text}", file.display());
        let json = Command::cargo_bin("campaign")
            .unwrap()
            .current_dir(&cwd)
            .args(["plan", "--json"])
            .arg(&file)
            .assert()
            .success();
        let plan: Value = serde_json::from_slice(&json.get_output().stdout).unwrap();
        let runs = plan["runs"].as_array().unwrap();
        assert!(!runs.is_empty(), "{}", file.display());
        for key in [
            "domain",
            "shape",
            "psi",
            "seed",
            "n",
            "dt_s",
            "particle_steps",
            "hours",
        ] {
            assert!(
                runs.iter().all(|r| !r[key].is_null()),
                "{}: a run lacks {key}",
                file.display()
            );
        }
        let total: f64 = runs
            .iter()
            .map(|r| r["particle_steps"].as_f64().unwrap())
            .sum();
        let stated = plan["total_particle_steps"].as_f64().unwrap();
        assert!(
            (total - stated).abs() <= 1e-9 * stated,
            "{}",
            file.display()
        );
        assert!(plan["total_hours"].as_f64().unwrap() > 0.0);
    }
    let left: Vec<_> = std::fs::read_dir(&cwd).unwrap().collect();
    assert!(left.is_empty(), "plan wrote {left:?}");
}

#[test]
fn literal_protocol_warns_about_impacts_and_dry_run_writes_nothing() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let cwd = scratch("dry");
    let literal = Command::cargo_bin("campaign")
        .unwrap()
        .current_dir(&cwd)
        .arg("plan")
        .arg(root.join("campaigns/paper-literal.toml"))
        .assert()
        .success();
    let text = String::from_utf8_lossy(&literal.get_output().stdout).to_string();
    assert!(text.contains("over 3 m/s"), "{text}");
    let db = cwd.join("c.db");
    let dry = Command::cargo_bin("campaign")
        .unwrap()
        .current_dir(&cwd)
        .args(["submit", "--dry-run", "--db"])
        .arg(&db)
        .arg(root.join("campaigns/smoke.toml"))
        .assert()
        .success();
    let text = String::from_utf8_lossy(&dry.get_output().stdout).to_string();
    assert!(text.contains("campaign 'smoke': 8 runs"), "{text}");
    assert!(!db.exists());
    let left: Vec<_> = std::fs::read_dir(&cwd).unwrap().collect();
    assert!(left.is_empty(), "dry run wrote {left:?}");
}

/// `--jobs` and `--threads-per-run` plan the pool `submit` would start:
/// the wall time lies between the longest run and the sum of all runs,
/// one thread per run is counted at the one-thread rate, and a pool that
/// cannot exist is refused with the flag named.
#[test]
fn the_plan_counts_runs_at_once() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let cwd = scratch("pool");
    let plan_of = |args: &[&str]| -> Value {
        let out = Command::cargo_bin("campaign")
            .unwrap()
            .current_dir(&cwd)
            .args(["plan", "--json"])
            .args(args)
            .arg(root.join("campaigns/paper.toml"))
            .assert()
            .success();
        serde_json::from_slice(&out.get_output().stdout).unwrap()
    };
    let serial = plan_of(&["--jobs", "1", "--threads-per-run", "2"]);
    assert_eq!(serial["jobs"], 1);
    assert_eq!(serial["threads_per_run"], 2);
    let total = serial["total_hours"].as_f64().unwrap();
    assert!((serial["wall_hours"].as_f64().unwrap() - total).abs() <= 1e-9 * total);
    let pair = plan_of(&["--jobs", "2", "--threads-per-run", "1"]);
    let runs = pair["runs"].as_array().unwrap();
    let longest = runs
        .iter()
        .map(|r| r["hours"].as_f64().unwrap())
        .fold(0.0, f64::max);
    let wall = pair["wall_hours"].as_f64().unwrap();
    let sum = pair["total_hours"].as_f64().unwrap();
    assert!(
        wall >= longest && wall >= 0.5 * sum && wall < sum,
        "{wall} {longest} {sum}"
    );
    // One thread is slower than two, but by less than half.
    assert!(sum > total && sum < 2.0 * total, "{sum} {total}");
    for (flags, named) in [
        (vec!["--jobs", "0"], "--jobs"),
        (vec!["--threads-per-run", "0"], "--threads-per-run"),
    ] {
        let out = Command::cargo_bin("campaign")
            .unwrap()
            .current_dir(&cwd)
            .arg("plan")
            .args(&flags)
            .arg(root.join("campaigns/paper.toml"))
            .assert()
            .code(2);
        let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        assert!(err.contains(named), "{flags:?}: {err}");
    }
    // More threads per run than cores: the warning's fix is fewer threads,
    // since no --jobs would help; more runs than the cores hold: --jobs.
    let cores = std::thread::available_parallelism().unwrap().get();
    let more_than_cores = (cores + 1).to_string();
    let warnings = |args: &[&str]| plan_of(args)["warnings"].to_string();
    let w = warnings(&["--jobs", "1", "--threads-per-run", &more_than_cores]);
    assert!(
        w.contains(&format!("give --threads-per-run {cores} or fewer")),
        "{w}"
    );
    let w = warnings(&["--jobs", &more_than_cores, "--threads-per-run", "1"]);
    assert!(w.contains(&format!("give --jobs {cores}")), "{w}");
    let left: Vec<_> = std::fs::read_dir(&cwd).unwrap().collect();
    assert!(left.is_empty(), "plan wrote {left:?}");
}
