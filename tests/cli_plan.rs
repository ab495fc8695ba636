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
            .env("XDG_CACHE_HOME", cwd.join("cache"))
            .args(["plan"])
            .arg(&file)
            .assert()
            .success();
        let text = String::from_utf8_lossy(&table.get_output().stdout).to_string();
        assert!(text.contains("total:"), "{}: {text}", file.display());
        let json = Command::cargo_bin("campaign")
            .unwrap()
            .current_dir(&cwd)
            .env("XDG_CACHE_HOME", cwd.join("cache"))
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
        .env("XDG_CACHE_HOME", cwd.join("cache"))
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
        .env("XDG_CACHE_HOME", cwd.join("cache"))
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
            .env("XDG_CACHE_HOME", cwd.join("cache"))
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
            .env("XDG_CACHE_HOME", cwd.join("cache"))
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

/// The plan's rates come from this machine: with the finished runs of a
/// database on this host (an archive of the equivalence campaign, run on
/// host `vm` with one thread per run, imported), each shape's hours are its
/// planned work over the measured rate — the runs' particle-steps, the
/// fill's counted `1 / fill_rate_factor` each (stars 0.85, 1.1 in the
/// drop, as here; crosses 0.79, 1.0 in the drop),
/// over their wall time — and the plan says so; without the database, the
/// built-in rates (the cache directory holds no calibration here).
#[test]
fn finished_runs_on_this_host_give_the_plan_its_rates() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let cwd = scratch("finished");
    let db = cwd.join("c.db");
    let archive = root.join("docs/results/equivalence/equiv-drop-free.tar.gz");
    let file = root.join("scripts/equivalence/drop-free.toml");
    Command::cargo_bin("campaign")
        .unwrap()
        .current_dir(&cwd)
        .env("XDG_CACHE_HOME", cwd.join("cache"))
        .args(["import", "--db"])
        .arg(&db)
        .arg(&archive)
        .assert()
        .success();
    let plan_of = |with_db: bool, host: &str| -> Value {
        let mut cmd = Command::cargo_bin("campaign").unwrap();
        cmd.current_dir(&cwd)
            .env("XDG_CACHE_HOME", cwd.join("cache"))
            .env("SLURMD_NODENAME", host)
            .args(["plan", "--json", "--threads-per-run", "1", "--db"]);
        if with_db {
            cmd.arg(&db);
        } else {
            cmd.arg(cwd.join("absent.db"));
        }
        let out = cmd.arg(&file).assert().success();
        serde_json::from_slice(&out.get_output().stdout).unwrap()
    };
    let built_in = plan_of(false, "vm");
    let measured = plan_of(true, "vm");
    let elsewhere = plan_of(true, "another-host");
    // The measured rates, from the archive's result.json files.
    let unpacked = cwd.join("unpacked");
    std::fs::create_dir_all(&unpacked).unwrap();
    let gz = flate2::read::GzDecoder::new(std::fs::File::open(&archive).unwrap());
    tar::Archive::new(gz).unpack(&unpacked).unwrap();
    let mut sums: std::collections::BTreeMap<String, (f64, f64, usize)> = Default::default();
    for entry in std::fs::read_dir(unpacked.join("runs")).unwrap() {
        let r: Value = serde_json::from_slice(
            &std::fs::read(entry.unwrap().path().join("result.json")).unwrap(),
        )
        .unwrap();
        let shape = r["shape"].as_str().unwrap().to_string();
        let factor = match (shape.as_str(), r["fill"].as_str().unwrap()) {
            ("star", "drop") => 1.1,
            ("star", _) => 0.85,
            (_, "drop") => 1.0,
            _ => 0.79,
        };
        let total = r["particle_steps"].as_f64().unwrap();
        let later = (r["steps"].as_f64().unwrap() - r["phase_steps"]["fill"].as_f64().unwrap())
            * r["n_particles"].as_f64().unwrap();
        let fill = (total - later).max(0.0);
        let e = sums.entry(shape).or_default();
        e.0 += later + fill / factor;
        e.1 += r["wall_time_s"].as_f64().unwrap();
        e.2 += 1;
    }
    let rate_of = |plan: &Value, shape: &str| -> Value {
        plan["rates"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["shape"] == shape)
            .unwrap()
            .clone()
    };
    for (shape, (work, wall, runs)) in &sums {
        let expected = work / wall;
        let m = rate_of(&measured, shape);
        assert_eq!(m["source"], "finished-runs", "{m}");
        assert_eq!(m["runs"], *runs as u64, "{m}");
        assert_eq!(m["host"], "vm", "{m}");
        let got = m["particle_steps_per_s"].as_f64().unwrap();
        assert!(
            (got - expected).abs() <= 1e-9 * expected,
            "{shape}: {got} {expected}"
        );
        let b = rate_of(&built_in, shape);
        assert_eq!(b["source"], "built-in", "{b}");
        assert_eq!(rate_of(&elsewhere, shape)["source"], "built-in");
        let built_rate = b["particle_steps_per_s"].as_f64().unwrap();
        // Each run's hours scale by the built-in over the measured rate.
        let runs_of = |plan: &Value| -> Vec<f64> {
            plan["runs"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|r| r["shape"] == shape.as_str())
                .map(|r| r["hours"].as_f64().unwrap())
                .collect()
        };
        let (before, after) = (runs_of(&built_in), runs_of(&measured));
        assert!(!before.is_empty());
        for (b, a) in before.iter().zip(&after) {
            let scaled = b * built_rate / expected;
            assert!((a - scaled).abs() <= 1e-9 * scaled, "{shape}: {a} {scaled}");
        }
    }
    let basis = measured["basis"].as_str().unwrap();
    assert!(
        basis.contains("finished runs of this database on vm"),
        "{basis}"
    );
    assert!(
        built_in["basis"]
            .as_str()
            .unwrap()
            .contains("campaign calibrate"),
        "{}",
        built_in["basis"]
    );
    let _ = std::fs::remove_dir_all(&cwd);
}
