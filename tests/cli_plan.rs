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
