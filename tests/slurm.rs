//! `campaign slurm`: the sbatch script (snapshot), submission through
//! stand-ins for `sbatch` and `squeue` on PATH, one array task executed as
//! Slurm would, and the refusals. The real thing, on a one-node Slurm
//! cluster, is scripts/slurm-local-test.sh.

mod support;

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use granular_campaign::campaign::slurm::{JobArray, sbatch_script};
use serde_json::Value;
use support::{TestDb, spheres_campaign};

on_both_backends!(submission_through_stand_ins_records_the_job_and_a_task_drains_the_queue);

/// The script of a fixed job array, compared with tests/snapshots/
/// (regenerate with UPDATE_SNAPSHOTS=1 after a deliberate change).
#[test]
fn sbatch_script_matches_its_snapshot() {
    let job = JobArray {
        campaign: "paper".into(),
        workers: 64,
        time_limit_s: 12 * 3600,
        partition: Some("compute".into()),
        account: Some("granular".into()),
        threads_per_run: 2,
        checkpoint_dir: "/scratch/sweep/runs".into(),
        db: "postgres://sweep@db.cluster:5432/campaigns".into(),
        binary: "/home/me/bin/campaign".into(),
        sbatch_args: vec!["--qos=long".into(), "--mem=8G".into()],
    };
    let script = sbatch_script(&job);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots/job_array.sbatch");
    if std::env::var("UPDATE_SNAPSHOTS").is_ok() {
        std::fs::write(&path, &script).unwrap();
    }
    let expected = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        script,
        expected,
        "the script differs from {}",
        path.display()
    );
    // What the issue asks of it, independently of the snapshot.
    for line in [
        "#SBATCH --array=0-63\n",
        "#SBATCH --cpus-per-task=2\n",
        "#SBATCH --time=12:00:00\n",
        "#SBATCH --signal=B:USR1@300\n",
        "#SBATCH --partition=compute\n",
        "#SBATCH --account=granular\n",
        "--exit-when-empty",
        "--deadline \"$deadline\"",
        "--runs-dir '/scratch/sweep/runs'",
    ] {
        assert!(script.contains(line), "missing {line:?} in:\n{script}");
    }
}

/// A folder with executable stand-ins for `sbatch` and `squeue`.
fn stand_ins(dir: &Path, sbatch_body: &str) -> PathBuf {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let write = |name: &str, body: &str| {
        let p = bin.join(name);
        std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).unwrap();
        let chmod = std::process::Command::new("chmod")
            .arg("+x")
            .arg(&p)
            .status()
            .unwrap();
        assert!(chmod.success());
    };
    write("sbatch", sbatch_body);
    write(
        "squeue",
        &format!(
            "echo \"$@\" > {}\nprintf '4242_0|RUNNING\\n4242_1|PENDING\\n4242_2|PENDING\\n'",
            dir.join("squeue-args").display()
        ),
    );
    bin
}

fn campaign(db: &TestDb, dir: &Path, bin: &Path) -> Command {
    let mut c = Command::cargo_bin("campaign").unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    c.env("CAMPAIGN_DB", db.arg())
        .env("PATH", path)
        .current_dir(dir);
    c
}

fn submission_through_stand_ins_records_the_job_and_a_task_drains_the_queue(
    db: &TestDb,
    dir: &Path,
) {
    let sbatch = format!(
        "echo \"$@\" > {args}\ncp \"$2\" {script}\necho '4242;testcluster'",
        args = dir.join("sbatch-args").display(),
        script = dir.join("submitted.sbatch").display()
    );
    let bin = stand_ins(dir, &sbatch);
    let file = spheres_campaign(dir, "arr", 3, "");
    campaign(db, dir, &bin)
        .args(["submit", "--detach"])
        .arg(&file)
        .assert()
        .success();
    let out = campaign(db, dir, &bin)
        .args(["slurm", "arr", "--workers", "3", "--time", "01:00:00"])
        .args(["--account", "proj", "--checkpoint-dir"])
        .arg(dir.join("ckpt"))
        .assert()
        .success();
    assert_eq!(
        String::from_utf8_lossy(&out.get_output().stdout).trim(),
        "4242"
    );
    let args = std::fs::read_to_string(dir.join("sbatch-args")).unwrap();
    assert!(args.starts_with("--parsable "), "{args}");
    let script = std::fs::read_to_string(dir.join("submitted.sbatch")).unwrap();
    for line in [
        "--array=0-2",
        "--account=proj",
        "--cpus-per-task=1",
        "--time=01:00:00",
    ] {
        assert!(script.contains(line), "missing {line} in:\n{script}");
    }

    // status records the job and asks squeue about its tasks.
    let out = campaign(db, dir, &bin)
        .args(["status", "--json"])
        .assert()
        .success();
    let s: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let job = &s["campaigns"][0]["slurm_jobs"][0];
    assert_eq!(job["job_id"], "4242", "{s}");
    assert_eq!(job["workers"], 3);
    assert_eq!(job["time_limit_s"], 3600);
    assert_eq!(job["tasks"]["RUNNING"], 1, "{s}");
    assert_eq!(job["tasks"]["PENDING"], 2, "{s}");
    assert!(
        std::fs::read_to_string(dir.join("squeue-args"))
            .unwrap()
            .contains("--jobs=4242")
    );
    let out = campaign(db, dir, &bin).arg("status").assert().success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(
        text.contains("slurm job 4242 (3 workers, time limit 01:00:00): 2 PENDING, 1 RUNNING"),
        "{text}"
    );

    // One array task, run as Slurm would run it: it drains the queue, and
    // every run records the node and array task it ran on.
    let task = std::process::Command::new("bash")
        .arg(dir.join("submitted.sbatch"))
        .env("SLURM_JOB_ID", "4243")
        .env("SLURM_ARRAY_JOB_ID", "4242")
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURMD_NODENAME", "node07")
        .env_remove("CAMPAIGN_DB")
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        task.status.success(),
        "{}",
        String::from_utf8_lossy(&task.stderr)
    );
    let out = campaign(db, dir, &bin)
        .args(["status", "--json"])
        .assert()
        .success();
    let s: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let c = &s["campaigns"][0];
    assert_eq!(c["done"], 3, "{s}");
    for run in c["runs"].as_array().unwrap() {
        assert_eq!(run["host"], "node07", "{s}");
        assert_eq!(run["slurm_job"], "4242_1", "{s}");
    }
    assert!(
        dir.join("ckpt/arr").is_dir(),
        "run directories go to --checkpoint-dir"
    );
}

#[test]
fn refused_submissions_say_why_and_record_nothing() {
    let dir = support::scratch("slurm-refused");
    let db = TestDb::sqlite(&dir);
    let bin = stand_ins(
        &dir,
        "echo 'sbatch: error: invalid partition specified: gpu' >&2\nexit 1",
    );
    let file = spheres_campaign(&dir, "arr", 1, "");
    campaign(&db, &dir, &bin)
        .args(["submit", "--detach"])
        .arg(&file)
        .assert()
        .success();
    let out = campaign(&db, &dir, &bin)
        .args([
            "slurm",
            "arr",
            "--workers",
            "2",
            "--time",
            "00:30:00",
            "--partition",
            "gpu",
        ])
        .assert()
        .code(1);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(err.contains("sbatch refused the job"), "{err}");
    assert!(err.contains("invalid partition specified: gpu"), "{err}");
    assert_eq!(db.count("SELECT COUNT(*) FROM slurm_jobs"), 0);

    for (args, expected) in [
        (
            vec!["arr", "--workers", "0", "--time", "01:00:00"],
            "--workers must be at least 1",
        ),
        (
            vec!["arr", "--workers", "2", "--time", "90 minutes"],
            "write HH:MM:SS",
        ),
        (
            vec!["nope", "--workers", "2", "--time", "01:00:00"],
            "no campaign named 'nope'",
        ),
    ] {
        let out = campaign(&db, &dir, &bin)
            .arg("slurm")
            .args(&args)
            .arg("--dry-run")
            .assert()
            .code(2);
        let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        assert!(err.contains(expected), "{args:?}: {err}");
    }

    // A campaign with nothing left to do gets no workers.
    campaign(&db, &dir, &bin)
        .args(["cancel", "arr"])
        .assert()
        .success();
    let out = campaign(&db, &dir, &bin)
        .args(["slurm", "arr", "--workers", "2", "--time", "01:00:00"])
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(err.contains("nothing for Slurm workers to do"), "{err}");
}

#[test]
fn without_sbatch_the_error_points_to_dry_run() {
    let dir = support::scratch("slurm-none");
    let db = TestDb::sqlite(&dir);
    let file = spheres_campaign(&dir, "arr", 1, "");
    let empty = dir.join("empty-bin");
    std::fs::create_dir_all(&empty).unwrap();
    let mut c = Command::cargo_bin("campaign").unwrap();
    c.env("CAMPAIGN_DB", db.arg()).current_dir(&dir);
    c.args(["submit", "--detach"]).arg(&file).assert().success();
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .env("CAMPAIGN_DB", db.arg())
        .env("PATH", &empty)
        .current_dir(&dir)
        .args(["slurm", "arr", "--workers", "1", "--time", "00:10:00"])
        .assert()
        .code(1);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(err.contains("cannot run sbatch"), "{err}");
    assert!(err.contains("--dry-run"), "{err}");
}
