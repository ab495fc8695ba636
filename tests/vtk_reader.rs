//! `packing.vtu` and `contacts.vtp` of a 2D and a 3D run, read back by
//! VTK's own XML readers (python's `vtk` module, through
//! tests/support/read_vtk.py): what VTK sees must be what was written —
//! every point, every cell, every array with its full length.
//!
//! Without python's `vtk` the test prints why and passes, unless
//! `CAMPAIGN_REQUIRE_VTK=1` (set by .ci/run, which installs it) makes that
//! a failure.

use std::path::{Path, PathBuf};
use std::process::Command as Process;

use assert_cmd::Command;
use serde_json::Value;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gc-vtk-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/read_vtk.py")
}

/// Whether python's vtk can be imported; `None` (skip) when not, unless
/// the environment requires it.
fn vtk_available() -> bool {
    let probe = Process::new("python3").args(["-c", "import vtk"]).output();
    let ok = matches!(&probe, Ok(o) if o.status.success());
    if !ok {
        let why = match probe {
            Ok(o) => String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("no message")
                .trim()
                .to_string(),
            Err(e) => format!("python3 not runnable: {e}"),
        };
        assert!(
            std::env::var("CAMPAIGN_REQUIRE_VTK").as_deref() != Ok("1"),
            "CAMPAIGN_REQUIRE_VTK=1 but python's vtk is not importable ({why}); pip install vtk"
        );
        eprintln!(
            "skipping the VTK reader test: python's vtk is not importable ({why}); pip install vtk to run it"
        );
    }
    ok
}

/// What VTK read from `path`.
fn read_with_vtk(path: &Path) -> Value {
    let out = Process::new("python3")
        .arg(script())
        .arg(path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "read_vtk.py {} failed: {stderr}",
        path.display()
    );
    let seen: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        seen["messages"],
        Value::Array(vec![]),
        "VTK complained reading {}",
        path.display()
    );
    seen
}

/// `(name, components)` of each DataArray between `<section>` and
/// `</section>` of the written file.
fn written_arrays(xml: &str, section: &str) -> Vec<(String, u64)> {
    let start = xml.find(&format!("<{section}")).unwrap();
    let end = xml.find(&format!("</{section}>")).unwrap();
    let attr = |tag: &str, name: &str| {
        tag.find(&format!(" {name}=\"")).map(|k| {
            let v = &tag[k + name.len() + 3..];
            v[..v.find('"').unwrap()].to_string()
        })
    };
    xml[start..end]
        .split("<DataArray ")
        .skip(1)
        .map(|a| {
            let tag = &a[..a.find('>').unwrap()];
            (
                attr(tag, "Name").unwrap(),
                attr(tag, "NumberOfComponents").map_or(1, |c| c.parse().unwrap()),
            )
        })
        .collect()
}

/// Every array written into `section` is there in VTK's `data`, with
/// `tuples` tuples of the written component count, and nothing else is.
fn check_arrays(xml: &str, section: &str, data: &Value, tuples: u64, file: &str) {
    let written = written_arrays(xml, section);
    assert!(!written.is_empty(), "{file}: no arrays in {section}");
    let seen = data.as_object().unwrap();
    assert_eq!(
        seen.len(),
        written.len(),
        "{file} {section}: VTK read {:?}, the file has {written:?}",
        seen.keys().collect::<Vec<_>>()
    );
    for (name, components) in &written {
        let a = &seen
            .get(name)
            .unwrap_or_else(|| panic!("{file}: VTK did not read {section} array {name}"));
        assert_eq!(a["components"], *components, "{file} {section} {name}");
        assert_eq!(a["tuples"], tuples, "{file} {section} {name}");
        assert_eq!(
            a["values"].as_array().unwrap().len() as u64,
            tuples * components,
            "{file} {section} {name}"
        );
    }
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn assert_close(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-12 * w.abs().max(1e-300),
            "{what}[{k}]: VTK read {g}, written {w}"
        );
    }
}

/// A tiny run (16 particles, W = 3 L, 10 N) into `dir`, with `extra`
/// flags.
fn tiny_run(domain: &str, psi: &str, dir: &Path, extra: &[&str]) {
    Command::cargo_bin("campaign")
        .unwrap()
        .args([
            "run",
            "--domain",
            domain,
            "--psi",
            psi,
            "--n",
            "16",
            "--width-over-length",
            "3",
            "--target-force",
            "10",
            "--dt",
            "2.5e-6",
            "--settle",
            "early-stop",
            "--settle-tolerance",
            "1e-8",
            "--threads",
            "1",
        ])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .assert()
        .success();
}

fn check_run(domain: &str, psi: &str) {
    let dir = scratch(domain);
    tiny_run(domain, psi, &dir, &[]);
    let packing: Value =
        serde_json::from_slice(&std::fs::read(dir.join("packing.json")).unwrap()).unwrap();
    let particles = packing["particles"].as_array().unwrap();
    let contacts = packing["contacts"].as_array().unwrap();
    assert_eq!(particles.len(), 16);
    assert!(!contacts.is_empty(), "{domain}: a packing without contacts");

    // packing.vtu: one line cell per element, two points each.
    let vtu_path = dir.join("packing.vtu");
    let vtu = std::fs::read_to_string(&vtu_path).unwrap();
    let seen = read_with_vtk(&vtu_path);
    let n_cells: u64 = particles
        .iter()
        .map(|p| p["segments"].as_array().unwrap().len() as u64)
        .sum();
    let file = format!("{domain} packing.vtu");
    assert_eq!(seen["points"], 2 * n_cells, "{file}");
    assert_eq!(seen["cells"], n_cells, "{file}");
    assert_eq!(
        seen["cell_types"],
        serde_json::json!([3]),
        "{file}: VTK_LINE"
    );
    let cell_points = seen["cell_points"].as_array().unwrap();
    for (c, pts) in cell_points.iter().enumerate() {
        let c = c as u64;
        assert_eq!(
            *pts,
            serde_json::json!([2 * c, 2 * c + 1]),
            "{file} cell {c}"
        );
    }
    check_arrays(&vtu, "PointData", &seen["point_data"], 2 * n_cells, &file);
    check_arrays(&vtu, "CellData", &seen["cell_data"], n_cells, &file);
    let names: Vec<&String> = seen["point_data"].as_object().unwrap().keys().collect();
    for name in ["radius", "particle_id", "velocity", "stress_invariant"] {
        assert!(names.iter().any(|n| *n == name), "{file}: no {name}");
    }
    let segment_points: Vec<f64> = particles
        .iter()
        .flat_map(|p| p["segments"].as_array().unwrap().iter())
        .flat_map(|s| s.as_array().unwrap().iter().flat_map(floats))
        .collect();
    assert_close(
        &floats(&seen["coordinates"]),
        &segment_points,
        &format!("{file} points"),
    );
    let radius: Vec<f64> = particles
        .iter()
        .flat_map(|p| {
            std::iter::repeat_n(
                p["element_radius"].as_f64().unwrap(),
                2 * p["segments"].as_array().unwrap().len(),
            )
        })
        .collect();
    assert_close(
        &floats(&seen["point_data"]["radius"]["values"]),
        &radius,
        &format!("{file} radius"),
    );

    // contacts.vtp: one line per contact.
    let vtp_path = dir.join("contacts.vtp");
    let vtp = std::fs::read_to_string(&vtp_path).unwrap();
    let seen = read_with_vtk(&vtp_path);
    let n_lines = contacts.len() as u64;
    let file = format!("{domain} contacts.vtp");
    assert_eq!(seen["points"], 2 * n_lines, "{file}");
    assert_eq!(seen["cells"], n_lines, "{file}");
    assert_eq!(
        seen["cell_types"],
        serde_json::json!([3]),
        "{file}: VTK_LINE"
    );
    check_arrays(&vtp, "CellData", &seen["cell_data"], n_lines, &file);
    let normal_force: Vec<f64> = contacts
        .iter()
        .map(|c| c["normal_force"].as_f64().unwrap())
        .collect();
    assert_close(
        &floats(&seen["cell_data"]["normal_force"]["values"]),
        &normal_force,
        &format!("{file} normal_force"),
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn vtk_reads_every_point_cell_and_array_of_2d_and_3d_runs() {
    if !vtk_available() {
        return;
    }
    check_run("2d", "0.754");
    check_run("3d", "0.75");
}

/// `--dump-every`: frames in series/ listed with increasing times in
/// packing.pvd, the final packing.vtu last; VTK reads every frame.
#[test]
fn vtk_reads_every_frame_of_a_time_series() {
    let dir = scratch("series");
    tiny_run("2d", "0.754", &dir, &["--dump-every", "0.02"]);
    let pvd = std::fs::read_to_string(dir.join("packing.pvd")).unwrap();
    let entries: Vec<(f64, String)> = pvd
        .lines()
        .filter(|l| l.contains("<DataSet"))
        .map(|l| {
            let attr = |name: &str| -> String {
                let at = l.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
                l[at..].split('"').next().unwrap().to_string()
            };
            (attr("timestep").parse().unwrap(), attr("file"))
        })
        .collect();
    assert!(entries.len() >= 4, "{pvd}");
    assert_eq!(entries[0].0, 0.0, "the initial state is frame 0: {pvd}");
    assert!(
        entries.windows(2).all(|w| w[0].0 < w[1].0),
        "times increase: {pvd}"
    );
    assert_eq!(entries.last().unwrap().1, "packing.vtu");
    let frames = std::fs::read_dir(dir.join("series")).unwrap().count();
    assert_eq!(frames, entries.len() - 1, "every frame is listed once");
    // Frames land within a chunk (200 steps of 2.5e-6 s) after their time.
    for (n, (t, _)) in entries[..entries.len() - 1].iter().enumerate() {
        let due = 0.02 * n as f64;
        assert!(
            *t >= due - 1e-9 && *t < due + 200.0 * 2.5e-6 + 1e-9,
            "{n}: {t}"
        );
    }
    if vtk_available() {
        // The drop fill inserts its batches as the run goes: a frame holds
        // two arms per cross inserted by then, never fewer than the frame
        // before, and the final packing all 16.
        let mut before = 0;
        for (_, file) in &entries {
            let cells = read_with_vtk(&dir.join(file))["cells"].as_u64().unwrap();
            assert!(
                cells.is_multiple_of(2) && cells >= before && cells <= 32,
                "{file}: {cells} cells after {before}"
            );
            before = cells;
        }
        assert_eq!(before, 32, "packing.vtu: 16 crosses of two arms");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
