//! CLI conventions through the binary: closed pipes end a command without a
//! panic; a debug-logging `submit` piped into `head` ends when `head` does;
//! `status` filters, `--watch` ending when nothing is left, `--json` with
//! each run's directory, wall time and k; `list --json`, `report --json`;
//! `results` as CSV, JSON and Parquet; `completions`; `slurm --sbatch-arg`; the scene format's example.

mod support;

use std::io::Read;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command as Process, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use assert_cmd::Command;
use serde_json::Value;
use support::{TINY_MIXED, campaign_bin, json_of, scratch, tiny_campaign_file, wait_at_most};

fn campaign(dir: &Path) -> Command {
    let mut c = Command::cargo_bin("campaign").unwrap();
    c.current_dir(dir);
    c
}

/// Ended normally or by SIGPIPE, the convention for a closed pipe: not a
/// panic (101) and no panic message.
fn assert_pipe_ending(status: ExitStatus, stderr: &str, what: &str) {
    assert!(
        status.success() || status.signal() == Some(13),
        "{what}: {status:?}, stderr: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{what} panicked: {stderr}");
}

/// Run `campaign ARGS` with standard output a pipe whose reader is gone.
fn with_closed_stdout(dir: &Path, args: &[&str]) -> (ExitStatus, String) {
    let mut child = Process::new(campaign_bin())
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // close the only reader
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let status = wait_at_most(&mut child, Duration::from_secs(60), &args.join(" "));
    (status, stderr)
}

#[test]
fn closed_stdout_ends_commands_without_a_panic() {
    let dir = scratch("pipe");
    let (file, db) = tiny_campaign_file(&dir, TINY_MIXED);
    campaign(&dir)
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    let db = db.to_str().unwrap();
    for args in [
        &["status", "--json", "--db", db][..],
        &["status", "--db", db],
        &["list", "--db", db],
        &["list", "--json", "--db", db],
        &["shape", "--shape", "star", "--psi", "0.7", "--json"],
        &["completions", "bash"],
        &["run", "--help"],
    ] {
        let (status, stderr) = with_closed_stdout(&dir, args);
        assert_pipe_ending(status, &stderr, &args.join(" "));
    }
    // The issue's own pipeline.
    let out = Process::new("sh")
        .arg("-c")
        .arg(format!(
            "'{}' status --json --db '{db}' | true",
            campaign_bin().display()
        ))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// `RUST_LOG=debug campaign submit … 2>&1 | head -5` went on after head
/// had gone: its writes into the closed pipe failed unseen (the logger drops
/// write errors) until a worker line's `eprintln!` panicked. Now the first
/// write after head exits ends submit by SIGPIPE, like any Unix tool: the
/// pipeline ends within seconds, with most of the campaign still queued.
/// With -vv (SQL statements logged every poll) output never pauses; with
/// RUST_LOG=debug (SQL off) the worker's per-run lines reach head's limit.
#[test]
fn debug_logging_into_a_closed_pipe_ends_submit() {
    let dir = scratch("head");
    // Eight quick runs, one at a time: two lines each ("started", "done").
    let many = TINY_MIXED.replace(
        "psi = [0.96, 0.754]",
        "psi = [0.96, 0.9, 0.85, 0.8, 0.754, 0.7, 0.65, 0.6]",
    );
    let (file, _) = tiny_campaign_file(&dir, &many);
    for (k, (env, flags)) in [("debug", ""), ("", "-vv")].into_iter().enumerate() {
        let db = dir.join(format!("head-{k}.db"));
        let what = format!("RUST_LOG={env} campaign {flags} submit … 2>&1 | head -5");
        let start = Instant::now();
        let mut child = Process::new("bash")
            .arg("-c")
            .arg(format!(
                "RUST_LOG={env} '{}' {flags} submit '{}' --db '{}' --jobs 1 2>&1 | head -5; exit ${{PIPESTATUS[0]}}",
                campaign_bin().display(),
                file.display(),
                db.display()
            ))
            .current_dir(&dir)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut shown = String::new();
        child
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut shown)
            .unwrap();
        let status = wait_at_most(&mut child, Duration::from_secs(60), &what);
        let took = start.elapsed().as_secs_f64();
        eprintln!(
            "{what}: ended after {took:.1} s, submit's status {status:?}; head showed:\n{shown}"
        );
        assert_eq!(shown.lines().count(), 5, "{shown}");
        assert!(!shown.contains("panicked"), "{shown}");
        // SIGPIPE at its next write, or SIGTERM from its output watch
        // (before the worker's own SIGTERM handler is installed).
        assert!(
            matches!(status.code(), Some(141 | 143)),
            "{what}: submit should end by SIGPIPE or SIGTERM: {status:?}"
        );
        // It ended because the pipe closed, not because the work was done
        // (with -vv the SQL of opening the database may fill head already:
        // then there is no campaign yet).
        let out = campaign(&dir)
            .args(["status", "--json", "--db"])
            .arg(&db)
            .output()
            .unwrap();
        if out.status.success() {
            let c = &json_of(&out.stdout)["campaigns"][0];
            assert!(
                c["queued"].as_u64().unwrap() >= 3,
                "{what}: the campaign ran on after head had gone: {c}"
            );
        } else {
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.contains("no campaign"), "{what}: {err}");
        }
    }
}

/// `campaign submit FILE 2>&1 | head -2` with nothing more to say for a
/// while (one long run): submit notices head leaving at once, not at its
/// next line minutes later, and hands its run back like on SIGTERM.
#[test]
fn submit_stops_when_its_reader_leaves_and_hands_the_run_back() {
    let dir = scratch("reader");
    // One 3D run of about a minute.
    let long = TINY_MIXED
        .replace("n = 16", "n = 120")
        .replace("settle = \"early-stop\"", "settle = \"paper\"");
    let long = long[..long.find("[[domain]]").unwrap()].to_string()
        + "[[domain]]\ndomain = \"3d\"\npsi = [0.86]\n";
    let (file, db) = tiny_campaign_file(&dir, &long);
    let start = Instant::now();
    let mut child = Process::new("bash")
        .arg("-c")
        .arg(format!(
            "'{}' submit '{}' --db '{}' --jobs 1 2>&1 | head -2; exit ${{PIPESTATUS[0]}}",
            campaign_bin().display(),
            file.display(),
            db.display()
        ))
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut shown = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut shown)
        .unwrap();
    let status = wait_at_most(&mut child, Duration::from_secs(30), "submit | head -2");
    let took = start.elapsed().as_secs_f64();
    eprintln!("submit … 2>&1 | head -2 ended after {took:.1} s ({status:?}):\n{shown}");
    assert!(!shown.contains("panicked"), "{shown}");
    let out = campaign(&dir)
        .args(["status", "--json", "--db"])
        .arg(&db)
        .assert()
        .success();
    let c = &json_of(&out.get_output().stdout)["campaigns"][0];
    assert_eq!(c["running"], 0, "{c}");
    assert!(c["queued"].as_u64().unwrap() >= 1, "handed back: {c}");
    assert_eq!(c["failed"], 0, "{c}");
}

#[test]
fn status_filters_counts_and_json_fields() {
    let dir = scratch("filters");
    let (file, db) = tiny_campaign_file(&dir, TINY_MIXED);
    campaign(&dir)
        .args(["-q", "submit", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    let status = |extra: &[&str]| {
        let out = campaign(&dir)
            .args(["status", "--json", "--db"])
            .arg(&db)
            .args(extra)
            .assert()
            .success();
        json_of(&out.get_output().stdout)["campaigns"][0].clone()
    };
    let all = status(&[]);
    assert_eq!(all["total"], 3);
    assert_eq!(all["done"], 3);
    for run in all["runs"].as_array().unwrap() {
        let dir_of_run = PathBuf::from(run["dir"].as_str().unwrap());
        assert!(
            dir_of_run.join("result.json").is_file(),
            "{}",
            dir_of_run.display()
        );
        assert!(run["wall_time_s"].as_f64().unwrap() > 0.0, "{run}");
        assert!(run.get("k").is_some(), "{run}");
    }
    let two_d = status(&["--domain", "2d"]);
    assert_eq!(two_d["total"], 2);
    assert!(
        two_d["runs"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["domain"] == "2d")
    );
    let one = status(&["--domain", "2d", "--psi", "0.754"]);
    assert_eq!(one["total"], 1);
    assert_eq!(one["runs"][0]["psi"].as_f64().unwrap(), 0.754);
    assert_eq!(status(&["--state", "failed"])["total"], 0);
    assert_eq!(status(&["--state", "done"])["done"], 3);

    // Bad filters are refused with the choices.
    let out = campaign(&dir)
        .args(["status", "--db"])
        .arg(&db)
        .args(["--domain", "4d"])
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(err.contains("pseudo2d-T1"), "{err}");
    let out = campaign(&dir)
        .args(["status", "--db"])
        .arg(&db)
        .args(["--state", "finished"])
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(err.contains("cancelled"), "{err}");
    let out = campaign(&dir)
        .args(["status", "--db"])
        .arg(&db)
        .args(["--psi", "1.5"])
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(err.contains("(0, 1]"), "{err}");

    // list --json and report --json.
    let out = campaign(&dir)
        .args(["list", "--json", "--db"])
        .arg(&db)
        .assert()
        .success();
    let list = json_of(&out.get_output().stdout);
    assert_eq!(list["campaigns"][0]["name"], "tiny");
    assert_eq!(list["campaigns"][0]["done"], 3);
    let out = campaign(&dir)
        .args(["report", "tiny", "--json", "--db"])
        .arg(&db)
        .args(["--out"])
        .arg(dir.join("rep"))
        .assert()
        .success();
    let report = json_of(&out.get_output().stdout);
    let summary = &report["reports"][0]["summary"];
    assert_eq!(summary["campaign"], "tiny");
    // --out naming a file is a usage error that says the report is a folder.
    let file = dir.join("rep/summary.json");
    let out = campaign(&dir)
        .args(["report", "tiny", "--db"])
        .arg(&db)
        .arg("--out")
        .arg(&file)
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        err.contains("that is a file") && err.contains("give a folder"),
        "{err}"
    );
    let on_disk: Value =
        serde_json::from_slice(&std::fs::read(dir.join("rep/summary.json")).unwrap()).unwrap();
    assert_eq!(*summary, on_disk);
    // The report's runs.csv: Ψ as in the campaign file.
    let runs_csv = std::fs::read_to_string(dir.join("rep/runs.csv")).unwrap();
    let psi_col = runs_csv
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "psi")
        .unwrap();
    let mut psis: Vec<String> = runs_csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(psi_col).unwrap().to_string())
        .collect();
    psis.sort();
    assert_eq!(psis, ["0.754", "0.86", "0.96"], "{runs_csv}");

    // results: CSV on standard output, JSON into a file.
    let out = campaign(&dir)
        .args(["results", "tiny", "--db"])
        .arg(&db)
        .assert()
        .success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "run_key",
        "state",
        "domain",
        "psi",
        "seed",
        "spec_dt",
        "k",
        "k_ci95_lo",
        "wall_time_s",
    ] {
        assert!(header.contains(&col), "{col}: {header:?}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3);
    assert!(rows.iter().all(|r| r.len() == header.len()), "{text}");
    let at = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let mut psis: Vec<&str> = rows.iter().map(|r| r[at("psi")]).collect();
    psis.sort();
    assert_eq!(psis, ["0.754", "0.86", "0.96"]);
    assert!(rows.iter().all(|r| r[at("state")] == "done"));
    let file = dir.join("results.json");
    campaign(&dir)
        .args(["results", "tiny", "--format", "json", "--out"])
        .arg(&file)
        .arg("--db")
        .arg(&db)
        .assert()
        .success();
    let table = json_of(&std::fs::read(&file).unwrap());
    let table = table.as_array().unwrap();
    assert_eq!(table.len(), 3);
    let mut psis: Vec<f64> = table.iter().map(|r| r["psi"].as_f64().unwrap()).collect();
    psis.sort_by(f64::total_cmp);
    assert_eq!(psis, [0.754, 0.86, 0.96]);
    assert!(table.iter().all(|r| r["n_particles"] == 16), "{table:?}");
    campaign(&dir)
        .args(["results", "nope", "--db"])
        .arg(&db)
        .assert()
        .code(2);
}

/// One 2D run done, then the campaign grown by a second Ψ left queued: the
/// Parquet export has the CSV's rows and columns, Ψ as a DOUBLE of the
/// campaign file's value, and nulls for the queued run's results.
#[test]
fn results_as_parquet_read_back() {
    use parquet::basic::{LogicalType, Type as Physical};
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;

    let dir = scratch("parquet");
    let one = TINY_MIXED.split("[[domain]]").next().unwrap().to_string()
        + "[[domain]]\ndomain = \"2d\"\nshape = \"cross\"\npsi = [0.96]\n";
    let (file, db) = tiny_campaign_file(&dir, &one);
    campaign(&dir)
        .args(["-q", "submit", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    let grown = one.replace("psi = [0.96]", "psi = [0.96, 0.754]");
    let (file, _) = tiny_campaign_file(&dir, &grown);
    campaign(&dir)
        .args(["-q", "submit", "--detach", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();

    let out = campaign(&dir)
        .args(["results", "tiny", "--db"])
        .arg(&db)
        .assert()
        .success();
    let csv = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert!(header.contains(&"n_particles"), "{csv}");

    let path = dir.join("runs.parquet");
    campaign(&dir)
        .args(["results", "tiny", "--format", "parquet", "--out"])
        .arg(&path)
        .arg("--db")
        .arg(&db)
        .assert()
        .success();
    let reader = SerializedFileReader::new(std::fs::File::open(&path).unwrap()).unwrap();
    let meta = reader.metadata().file_metadata();
    assert_eq!(meta.num_rows(), 2);
    let columns = meta.schema_descr().columns();
    let names: Vec<&str> = columns.iter().map(|c| c.name()).collect();
    assert_eq!(names, header);
    let column = |name: &str| columns.iter().find(|c| c.name() == name).unwrap();
    assert_eq!(column("psi").physical_type(), Physical::DOUBLE);
    assert_eq!(column("seed").physical_type(), Physical::INT64);
    assert_eq!(column("n_particles").physical_type(), Physical::INT64);
    assert_eq!(column("state").physical_type(), Physical::BYTE_ARRAY);
    assert_eq!(
        column("state").logical_type_ref(),
        Some(&LogicalType::String)
    );
    assert!(columns.iter().all(|c| c.self_type().is_optional()));

    let rows: Vec<Vec<(String, Field)>> = reader
        .get_row_iter(None)
        .unwrap()
        .map(|r| {
            r.unwrap()
                .get_column_iter()
                .map(|(n, f)| (n.clone(), f.clone()))
                .collect()
        })
        .collect();
    let get = |row: &[(String, Field)], name: &str| {
        row.iter().find(|(n, _)| n == name).unwrap().1.clone()
    };
    let by_state = |state: &str| {
        rows.iter()
            .find(|r| get(r, "state") == Field::Str(state.into()))
            .unwrap_or_else(|| panic!("no {state} run: {rows:?}"))
    };
    let done = by_state("done");
    let queued = by_state("queued");
    assert_eq!(get(done, "psi"), Field::Double(0.96));
    assert_eq!(get(queued, "psi"), Field::Double(0.754));
    assert_eq!(get(done, "n_particles"), Field::Long(16));
    assert_eq!(get(queued, "n_particles"), Field::Null);
    assert!(matches!(get(done, "wall_time_s"), Field::Double(t) if t > 0.0));
    assert_eq!(get(queued, "wall_time_s"), Field::Null);

    // Into a pipe it goes to standard output, the same table.
    let out = campaign(&dir)
        .args(["results", "tiny", "--format", "parquet", "--db"])
        .arg(&db)
        .assert()
        .success();
    let bytes = &out.get_output().stdout;
    assert!(bytes.starts_with(b"PAR1") && bytes.ends_with(b"PAR1"));
    let piped_path = dir.join("piped.parquet");
    std::fs::write(&piped_path, bytes).unwrap();
    let piped = SerializedFileReader::new(std::fs::File::open(&piped_path).unwrap()).unwrap();
    assert_eq!(piped.metadata().file_metadata().num_rows(), 2);
}

#[test]
fn cancelled_runs_are_counted_and_watch_ends_when_nothing_is_left() {
    let dir = scratch("watch");
    let (file, db) = tiny_campaign_file(&dir, TINY_MIXED);
    campaign(&dir)
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    // Queued runs: --watch keeps going; a worker then drains the queue and
    // the watch must end by itself.
    let mut watch = Process::new(campaign_bin())
        .args(["status", "--watch", "--db"])
        .arg(&db)
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    assert!(
        watch.try_wait().unwrap().is_none(),
        "--watch ended while runs were queued"
    );
    campaign(&dir)
        .args(["-q", "worker", "--exit-when-empty", "--jobs", "2", "--db"])
        .arg(&db)
        .assert()
        .success();
    let status = wait_at_most(&mut watch, Duration::from_secs(20), "status --watch");
    assert!(status.success(), "{status:?}");
    let mut out = String::new();
    watch
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    assert!(!out.contains('\x1b'), "terminal codes into a pipe: {out:?}");
    assert!(out.contains("3 done"), "{out}");

    // Cancelled runs appear in the per-domain lines too.
    let dir = scratch("cancel");
    let (file, db) = tiny_campaign_file(&dir, TINY_MIXED);
    campaign(&dir)
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    campaign(&dir)
        .args(["cancel", "tiny", "--db"])
        .arg(&db)
        .assert()
        .success();
    let mut watch = Process::new(campaign_bin())
        .args(["status", "--watch", "--db"])
        .arg(&db)
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let status = wait_at_most(&mut watch, Duration::from_secs(10), "status --watch");
    assert!(status.success());
    let mut out = String::new();
    watch
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    assert!(out.contains("3 cancelled"), "{out}");
    assert!(
        out.contains(
            "  2d              2 runs: 0 done, 0 running, 0 queued, 0 failed, 2 cancelled"
        ),
        "{out}"
    );
    let out = campaign(&dir)
        .args(["status", "--json", "--state", "cancelled", "--db"])
        .arg(&db)
        .assert()
        .success();
    assert_eq!(
        json_of(&out.get_output().stdout)["campaigns"][0]["cancelled"],
        3
    );
}

#[test]
fn completions_for_every_shell() {
    for shell in ["bash", "zsh", "fish", "elvish", "powershell"] {
        let out = Command::cargo_bin("campaign")
            .unwrap()
            .args(["completions", shell])
            .assert()
            .success();
        let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
        assert!(text.contains("campaign"), "{shell}");
        assert!(text.contains("sbatch-arg"), "{shell}: no --sbatch-arg");
    }
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["completions", "tcsh"])
        .assert()
        .code(2);
}

#[test]
fn help_shows_defaults_and_cites_only_the_repository() {
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args(["run", "--help"])
        .assert()
        .success();
    let help = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(help.contains("docs/spec.md §2"), "{help}");
    assert!(help.contains("Random seed"), "{help}");
    assert!(help.contains("[default: 2]"), "{help}");
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args(["simulate", "--help"])
        .assert()
        .success();
    let help = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(help.contains("docs/scene-format.md"), "{help}");
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .arg("--help")
        .assert()
        .success();
    let help = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    for flag in ["--quiet", "--verbose", "RUST_LOG", "completions"] {
        assert!(help.contains(flag), "{flag}: {help}");
    }
}

#[test]
fn slurm_sbatch_args_reach_the_script_and_injection_is_refused() {
    let dir = scratch("sbatch");
    let (file, db) = tiny_campaign_file(&dir, TINY_MIXED);
    campaign(&dir)
        .args(["submit", "--detach", "--db"])
        .arg(&db)
        .arg(&file)
        .assert()
        .success();
    let slurm = |extra: &[&str]| {
        let mut c = campaign(&dir);
        c.args([
            "slurm",
            "tiny",
            "--workers",
            "2",
            "--time",
            "1:00:00",
            "--dry-run",
        ])
        .arg("--db")
        .arg(&db)
        .arg("--checkpoint-dir")
        .arg(dir.join("runs"))
        .args(extra);
        c.assert()
    };
    let out = slurm(&[
        "--sbatch-arg=--qos=long",
        "--sbatch-arg",
        "--mem=8G",
        "--sbatch-arg=-C gpu",
    ])
    .success();
    let script = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    for line in [
        "#SBATCH --qos=long\n",
        "#SBATCH --mem=8G\n",
        "#SBATCH -C gpu\n",
    ] {
        assert!(script.contains(line), "{line}: {script}");
    }
    for (bad, says) in [
        (
            "--sbatch-arg=--qos=long\n#SBATCH --time=99:00:00",
            "control character",
        ),
        ("--sbatch-arg=--time=2:00:00", "use --time"),
        ("--sbatch-arg=qos", "not an sbatch option"),
        ("--partition=a\nb", "not a Slurm name"),
    ] {
        let out = slurm(&[bad]).code(2);
        let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        assert!(err.contains(says), "{bad:?}: {err}");
    }
}

/// The example of docs/scene-format.md runs as documented.
#[test]
fn scene_format_example_runs() {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/scene-format.md"))
            .unwrap();
    let start = doc.find("```json\n").expect("a json example") + 8;
    let end = start + doc[start..].find("```").unwrap();
    let dir = scratch("scene");
    let scene = dir.join("stars.json");
    std::fs::write(&scene, &doc[start..end]).unwrap();
    let out = dir.join("stars.jsonl");
    Command::cargo_bin("campaign")
        .unwrap()
        .arg("simulate")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let text = std::fs::read_to_string(&out).unwrap();
    let frames: Vec<Value> = text.lines().map(|l| json_of(l.as_bytes())).collect();
    assert_eq!(frames.len(), 6, "start + 2500 steps / 500");
    for key in [
        "step",
        "t",
        "kinetic_energy",
        "particles",
        "contacts",
        "wall_forces",
    ] {
        assert!(frames[0].get(key).is_some(), "{key}");
    }
    assert_eq!(frames[0]["particles"].as_array().unwrap().len(), 2);
    assert_eq!(frames[0]["wall_forces"].as_array().unwrap().len(), 2);
}
