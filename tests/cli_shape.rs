//! `campaign shape` end to end: the JSON contract and the refusals.

use assert_cmd::Command;
use serde_json::Value;

fn shape(args: &[&str]) -> assert_cmd::assert::Assert {
    Command::cargo_bin("campaign")
        .unwrap()
        .arg("shape")
        .args(args)
        .assert()
}

#[test]
fn json_has_the_contract_keys() {
    let out = shape(&["--shape", "cross", "--psi", "0.585", "--json"]).success();
    let v: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    for key in [
        "shape",
        "psi",
        "aspect_ratio",
        "length_m",
        "diameter_m",
        "volume_m3",
        "surface_area_m2",
        "mass_kg",
        "inertia_kg_m2",
        "interlock_distance_over_length",
        "psi_crit_geometric",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    assert_eq!(v["shape"], "cross");
    assert!((v["psi"].as_f64().unwrap() - 0.585).abs() < 1e-9);
    // Paper Table II: D1/L = 0.61 at Ψ = 0.585.
    assert!((v["interlock_distance_over_length"].as_f64().unwrap() - 0.61).abs() < 0.01);
    // d = 0.005 m and L = (L/d)·d.
    assert_eq!(v["diameter_m"], 0.005);
    let l = v["length_m"].as_f64().unwrap();
    assert!((l - 0.005 * v["aspect_ratio"].as_f64().unwrap()).abs() < 1e-15);
    // mass = ρ V with ρ = 1000.
    let (m, vol) = (
        v["mass_kg"].as_f64().unwrap(),
        v["volume_m3"].as_f64().unwrap(),
    );
    assert!((m - 1000.0 * vol).abs() < 1e-15);
    let inertia = v["inertia_kg_m2"].as_array().unwrap();
    assert_eq!(inertia.len(), 3);
    assert!(inertia.iter().all(|row| row.as_array().unwrap().len() == 3));
}

#[test]
fn diameter_and_density_change_mass_as_d3_and_rho() {
    let get = |args: &[&str]| -> f64 {
        let out = shape(args).success();
        let v: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
        v["mass_kg"].as_f64().unwrap()
    };
    let base = get(&["--shape", "star", "--aspect-ratio", "3", "--json"]);
    let scaled = get(&[
        "--shape",
        "star",
        "--aspect-ratio",
        "3",
        "--diameter",
        "0.01",
        "--density",
        "2000",
        "--json",
    ]);
    // (0.01/0.005)³ · 2 = 16.
    assert!((scaled / base - 16.0).abs() < 1e-9);
}

#[test]
fn sphere_has_psi_one_and_no_critical_psi() {
    let out = shape(&["--shape", "sphere", "--psi", "1", "--json"]).success();
    let v: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert_eq!(v["psi"], 1.0);
    assert!(v["psi_crit_geometric"].is_null());
}

#[test]
fn human_output_names_the_quantities() {
    let out = shape(&["--shape", "star", "--psi", "0.702"]).success();
    let text = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(text.contains("J1/L"), "{text}");
    assert!(text.contains("geometric Ψ_crit"), "{text}");
}

#[test]
fn bad_input_exits_2_with_the_valid_range() {
    let out = shape(&["--shape", "cross", "--psi", "1.2"]).code(2);
    let err = String::from_utf8(out.get_output().stderr.clone()).unwrap();
    assert!(err.contains("choose Ψ in ["), "{err}");
    let out = shape(&["--shape", "star", "--aspect-ratio", "-1"]).code(2);
    let err = String::from_utf8(out.get_output().stderr.clone()).unwrap();
    assert!(err.contains("choose L/d in [1,"), "{err}");
    let out = shape(&["--shape", "cube", "--psi", "0.5"]).code(2);
    let err = String::from_utf8(out.get_output().stderr.clone()).unwrap();
    assert!(err.contains("sphere, cross, star"), "{err}");
    shape(&["--shape", "star"]).code(2);
}
