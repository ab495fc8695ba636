//! `campaign run` through the binary: files, refusals, and SIGINT →
//! checkpoint → resume ending bit-identical to an uninterrupted run.

use std::process::{Command as Process, Stdio};
use std::time::Duration;

use assert_cmd::Command;
use serde_json::Value;

/// A tiny 3d run (see crates/physics/tests/run_protocol.rs for the choice of numbers),
/// long enough (paper settling rule, ~1 s of wall time) to be interrupted.
const TINY: &[&str] = &[
    "run",
    "--domain",
    "3d",
    "--psi",
    "0.75",
    "--n",
    "16",
    "--width-over-length",
    "3",
    "--target-force",
    "10",
    "--dt",
    "5e-6",
];

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gc-cli-run-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn result(dir: &std::path::Path) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("result.json")).unwrap()).unwrap()
}

#[test]
fn run_writes_result_and_sigint_resumes_bit_identically() {
    let reference = scratch("reference");
    Command::cargo_bin("campaign")
        .unwrap()
        .args(TINY)
        .arg("--out")
        .arg(&reference)
        .assert()
        .success();
    let expected = result(&reference);
    for key in [
        "n_particles",
        "steps",
        "top_wall_force_n",
        "final_state_hash",
        "height_over_width",
    ] {
        assert!(expected.get(key).is_some(), "result.json lacks {key}");
    }

    let interrupted = scratch("interrupted");
    let mut child = Process::new(assert_cmd::cargo::cargo_bin("campaign"))
        .args(TINY)
        .arg("--out")
        .arg(&interrupted)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(400));
    let killed = Process::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    if status.code() == Some(0) {
        // The run finished before the signal arrived: nothing to resume.
        assert_eq!(
            result(&interrupted)["final_state_hash"],
            expected["final_state_hash"]
        );
        return;
    }
    assert_eq!(status.code(), Some(75), "interrupted runs exit with 75");
    assert!(interrupted.join("checkpoint.bin").exists());
    Command::cargo_bin("campaign")
        .unwrap()
        .args(TINY)
        .arg("--out")
        .arg(&interrupted)
        .assert()
        .success();
    assert_eq!(
        result(&interrupted)["final_state_hash"],
        expected["final_state_hash"]
    );
}

#[test]
fn refused_spec_exits_2_with_the_numbers() {
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args([
            "run", "--domain", "2d", "--psi", "0.75", "--dt", "1e-3", "--out",
        ])
        .arg(scratch("refused"))
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(err.contains("exceeds t_col/20"), "{err}");
}

#[test]
fn spec_file_and_flags_combine() {
    let dir = scratch("specfile");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        "domain = \"2d\"\npsi = 0.75\nseed = 9\nn = 12\nwidth_over_length = 3.0\ntarget_force = 5.0\ndt = 5e-6\nsettle = \"early-stop\"\nsettle_tolerance = 1e-8\n",
    )
    .unwrap();
    Command::cargo_bin("campaign")
        .unwrap()
        .args(["run", "--spec"])
        .arg(&spec)
        .args(["--seed", "10", "--out"])
        .arg(dir.join("out"))
        .assert()
        .success();
    let r = result(&dir.join("out"));
    assert_eq!(r["spec"]["seed"], 10);
    assert_eq!(r["n_particles"], 12);
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "domain = \"4d\"\npsi = 0.75\nseed = 1\n").unwrap();
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .args(["run", "--spec"])
        .arg(&bad)
        .arg("--out")
        .arg(dir.join("bad"))
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(err.contains("bad.toml") && err.contains("domain"), "{err}");
}

#[test]
fn result_carries_the_analysis_and_analyze_rewrites_it() {
    let dir = scratch("analysis");
    Command::cargo_bin("campaign")
        .unwrap()
        .args(TINY)
        .args([
            "--settle",
            "early-stop",
            "--settle-tolerance",
            "1e-8",
            "--out",
        ])
        .arg(&dir)
        .assert()
        .success();
    let r = result(&dir);
    assert_eq!(r["schema_version"], 2);
    let a = &r["analysis"];
    for path in [
        "/contacts/forces/hist",
        "/contacts/forces/tail",
        "/contacts/forces/k_mle",
        "/contacts/forces/mueth",
        "/contacts/forces/shape_type",
        "/contacts/forces/f_max",
        "/contacts/k_eq2",
        "/contacts/k_window",
        "/pairs/forces/tail",
        "/halves/upper/tail",
        "/stress/pi_hist",
        "/stress/i_max",
        "/rdf/curve",
        "/rdf/peaks",
        "/rdf/n_reference",
        "/structure/packing_fraction",
        "/structure/coordination_number",
        "/structure/rattler_fraction",
    ] {
        assert!(
            a.pointer(path).is_some(),
            "result.json lacks analysis{path}"
        );
    }
    for hist in ["/contacts/forces/hist", "/stress/pi_hist"] {
        let h = a.pointer(hist).unwrap();
        assert_eq!(h["bin_centres"].as_array().unwrap().len(), 50, "{hist}");
        assert_eq!(h["densities"].as_array().unwrap().len(), 50, "{hist}");
    }
    // 16 particles in a 3 L cylinder: no particle is 10 L from the ends.
    assert_eq!(a["rdf"]["n_reference"], 0);
    assert!(a["rdf"]["curve"]["missing"].as_str().is_some());
    let vtu = std::fs::read_to_string(dir.join("packing.vtu")).unwrap();
    assert!(vtu.contains("stress_invariant"));

    // Re-analysis from the files reproduces the analysis.
    std::fs::write(dir.join("result.json"), {
        let mut stale = r.clone();
        stale["analysis"]["contacts"]["forces"]["tail"] = serde_json::json!({"missing": "stale"});
        serde_json::to_vec(&stale).unwrap()
    })
    .unwrap();
    Command::cargo_bin("campaign")
        .unwrap()
        .arg("analyze")
        .arg(&dir)
        .assert()
        .success();
    assert_eq!(result(&dir)["analysis"], r["analysis"]);
    let out = Command::cargo_bin("campaign")
        .unwrap()
        .arg("analyze")
        .arg(scratch("nothing-here"))
        .assert()
        .code(2);
    assert!(String::from_utf8_lossy(&out.get_output().stderr).contains("result.json"));
}
