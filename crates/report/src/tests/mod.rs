//! Report tests over synthetic campaigns: `result.json` values made here
//! with known k(Ψ), and queue run lists with failed and queued runs.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

use super::fits::{hinge, paper_form};
use super::*;
use granular_physics::analysis::{Measured, TailK};
use granular_physics::geometry::ShapeKind;
use granular_queue::store::{RunStatus, StoredResult};

mod drawn_figures;

/// A normal deviate of standard deviation `sd` (Box–Muller).
fn gauss(rng: &mut ChaCha8Rng, sd: f64) -> f64 {
    use rand::Rng;
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A stored histogram of 50 bins of 0.2 from a type-A density with tail
/// exponent `k`, `n` values.
fn histogram(k: f64, n: u64) -> Value {
    let centres: Vec<f64> = (0..50).map(|b| (b as f64 + 0.5) * 0.2).collect();
    let shape: Vec<f64> = centres
        .iter()
        .map(|f| (1.0 - 0.75 * (-f * f).exp()) * (-k * f).exp())
        .collect();
    let sum: f64 = shape.iter().sum();
    let counts: Vec<u64> = shape
        .iter()
        .map(|s| (s / sum * n as f64).round() as u64)
        .collect();
    let densities: Vec<f64> = counts
        .iter()
        .map(|&c| c as f64 / (n as f64 * 0.2))
        .collect();
    json!({"bin_centres": centres, "densities": densities, "counts": counts, "total": n, "bin_width": 0.2})
}

/// G(r) with peaks at `d1` and `2 d1` (r/L), 300 bins of 0.01.
fn rdf(d1: f64) -> Value {
    let r: Vec<f64> = (0..300).map(|b| (b as f64 + 0.5) * 0.01).collect();
    let g: Vec<f64> = r
        .iter()
        .map(|&x| {
            if x < 0.8 * d1 {
                0.0
            } else {
                1.0 + 3.0 * (-((x - d1) / 0.03).powi(2)).exp()
                    + 1.5 * (-((x - 2.0 * d1) / 0.05).powi(2)).exp()
            }
        })
        .collect();
    json!({"r_over_l": r, "g": g})
}

/// A complete result to build on: a tiny 2D run's `result.json` of an
/// earlier version (every field the report reads is overwritten).
fn base_result() -> Value {
    serde_json::from_str(include_str!(
        "../../../physics/tests/snapshots/result-v1988239-2d.json"
    ))
    .unwrap()
}

/// `overlay`'s fields over `base`'s (the `spec` object merged field by
/// field).
fn overlaid(mut base: Value, overlay: Value) -> Value {
    for (key, value) in overlay.as_object().unwrap() {
        match (base.get_mut(key), value) {
            (Some(Value::Object(b)), Value::Object(o)) if key == "spec" => {
                b.extend(o.clone());
            }
            _ => {
                base[key] = value.clone();
            }
        }
    }
    base
}

/// One run's result with tail exponent `k` (null when `None`), run key
/// `{domain}-{shape}-{psi}-{seed}` as [`status`] names it.
fn result(
    domain: &str,
    shape: &str,
    psi: f64,
    seed: u64,
    k: Option<f64>,
    ratio: f64,
) -> StoredResult {
    let se = 0.02;
    let kk = k.unwrap_or(1.3);
    let kind: ShapeKind = serde_json::from_value(json!(shape)).unwrap();
    let d1 = paper::interlocking_distances(kind, Some(ratio))
        .first()
        .map_or(1.0, |i| i.r_over_l);
    let mut v = json!({
        "spec": {"domain": domain, "psi": psi, "seed": seed},
        "spec_hash": format!("{domain}-{shape}-{psi}-{seed}"),
        "domain": domain,
        "shape": shape,
        "psi": psi,
        "aspect_ratio": ratio,
        "seed": seed,
        "n_particles": 400 + seed,
        "packing_fraction": 0.85 - 0.2 * (1.0 - psi),
        "coordination_number": 3.0 + psi,
        "k": k,
        "k_ci95": k.map(|k| [k - 1.96 * se, k + 1.96 * se]),
        "k_stderr": k.map(|_| se),
        "k_mle": k.map(|k| k + 0.01),
        "mueth": {"a": 3.0, "b": 0.75, "beta": kk, "a_se": 0.1, "b_se": 0.05, "beta_se": 0.05},
        "shape_type": if psi > 0.7 { "A" } else { "B" },
        "pf_hist": histogram(kk, 5000),
        "pi_hist": histogram(kk * 1.2, 400),
        "rdf": rdf(d1),
        "rdf_peaks_over_l": [d1, 2.0 * d1],
        "n_rdf_reference": 40,
        "f_max": 5.0 + seed as f64,
        "i_max": 4.0 + seed as f64,
        "top_wall_force_n": 500.0,
        "height_over_width": 2.1,
        "max_overlap_over_d": 0.01,
        "wall_time_s": 60.0,
        "notes": {},
    });
    if k.is_none() {
        v["notes"] = json!({"k": "only 3 tail bins (f > 1) with counts (need 5)"});
    }
    StoredResult {
        run_key: format!("{domain}-{shape}-{psi}-{seed}"),
        result: Ok(serde_json::from_value(overlaid(base_result(), v)).unwrap()),
    }
}

/// A run of the queue.
fn status(
    domain: &str,
    shape: &str,
    psi: f64,
    seed: i64,
    state: &str,
    error: Option<&str>,
) -> RunStatus {
    RunStatus {
        id: seed,
        run_key: format!("{domain}-{shape}-{psi}-{seed}"),
        domain: domain.parse().unwrap(),
        shape: shape.parse().unwrap(),
        psi,
        seed,
        state: granular_queue::queue::RunState::parse(state).unwrap(),
        attempts: if state == "queued" { 0 } else { 1 },
        max_attempts: 2,
        phase: None,
        fraction: None,
        sim_time_s: None,
        eta_s: None,
        lease_owner: None,
        host: None,
        slurm_job: None,
        last_error: error.map(str::to_string),
    }
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("report-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

const PSIS: [f64; 9] = [0.419, 0.461, 0.53, 0.619, 0.702, 0.78, 0.86, 0.93, 0.995];

/// Stars in `domain`, `seeds` per Ψ, k = model(Ψ) + noise of sd `sd`
/// (RNG seeded by `rng_seed`).
fn star_campaign(
    domain: &str,
    seeds: u64,
    sd: f64,
    rng_seed: u64,
    model: impl Fn(f64) -> f64,
) -> Vec<StoredResult> {
    let mut rng = ChaCha8Rng::seed_from_u64(rng_seed);
    PSIS.iter()
        .flat_map(|&psi| (1..=seeds).map(move |s| (psi, s)))
        .map(|(psi, s)| {
            let k = model(psi) + gauss(&mut rng, sd);
            result(domain, "star", psi, s, Some(k), 2.0)
        })
        .collect()
}

#[test]
fn breakpoint_campaign_recovers_psi_crit_within_bootstrap_interval() {
    let (psi_c, plateau, slope) = (0.74, 1.38, 1.8);
    let results = star_campaign("3d", 5, 0.03, 11, |psi| hinge(psi, psi_c, plateau, slope));
    let report = build_report("hinge", &results, &[]);
    assert_eq!(report.domains.len(), 1);
    let d = &report.domains[0];
    assert_eq!(d.points.len(), PSIS.len());
    assert!(d.points.iter().all(|p| p.n_runs == 5 && p.k_runs == 5));
    let [lo, hi] = d.psi_crit.ci95.expect("bootstrap interval");
    assert!(lo <= psi_c && psi_c <= hi, "{:?}", d.psi_crit);
    assert!(hi - lo < 0.15, "{:?}", d.psi_crit);
    let fit = d.psi_crit.fit.as_ref().expect("hinge fit");
    assert!((fit.plateau.value - plateau).abs() < 0.03, "{fit:?}");
    assert_eq!(fit.bootstrap.resamples, 1000);
    assert!((d.psi_crit_geometric.unwrap_or(0.0) - 0.7796).abs() < 1e-3);
    assert_eq!(d.paper.psi_crit, Some(0.7));
}

/// One noise realisation each; how often the intervals cover the truth
/// over many realisations is `fits::tests::intervals_cover_the_truth_mostly`.
#[test]
fn linear_and_paper_form_campaigns_recover_their_parameters() {
    let inside = |p: &Param, truth: f64| p.ci95.is_some_and(|[a, b]| a <= truth && truth <= b);
    let (a, b) = (-0.19, 1.42);
    let linear = star_campaign("2d", 4, 0.02, 11, |psi| a * (1.0 - psi) + b);
    let report = build_report("linear", &linear, &[]);
    let fit = report.domains[0].linear_fit.as_ref().expect("linear fit");
    assert!(inside(&fit.a, a) && inside(&fit.b, b), "{fit:?}");

    let (pa, pb, pc) = (2.03, 2.43, 1.29);
    let form = star_campaign("pseudo2d-T2", 5, 0.02, 12, |psi| {
        paper_form(psi, pa, pb, pc)
    });
    let report = build_report("form", &form, &[]);
    let d = &report.domains[0];
    let fit = d.paper_form_fit.as_ref().expect("paper-form fit");
    assert!(
        inside(&fit.a, pa) && inside(&fit.b, pb) && inside(&fit.c, pc),
        "{fit:?}"
    );
    assert_eq!(d.paper.paper_form, Some([2.03, 2.43, 1.29]));
}

/// The small fixed campaign of the snapshot: 2D crosses at three Ψ, two
/// seeds each, two sphere runs; one failed and one queued run.
fn small_campaign() -> (Vec<StoredResult>, Vec<RunStatus>) {
    let crosses = [
        (0.518, 8.5, [1.30, 1.34]),
        (0.754, 3.0, [1.36, 1.38]),
        (0.995, 1.17, [1.41, 1.43]),
    ];
    let mut results = Vec::new();
    let mut runs = Vec::new();
    for (psi, ratio, ks) in crosses {
        for (i, k) in ks.into_iter().enumerate() {
            let seed = i as u64 + 1;
            results.push(result("2d", "cross", psi, seed, Some(k), ratio));
            runs.push(status("2d", "cross", psi, seed as i64, "done", None));
        }
    }
    for (seed, k) in [(1, 1.40), (2, 1.44)] {
        results.push(result("2d", "sphere", 1.0, seed, Some(k), 1.0));
        runs.push(status("2d", "sphere", 1.0, seed as i64, "done", None));
    }
    runs.push(status(
        "2d",
        "cross",
        0.585,
        1,
        "failed",
        Some("simulation failed: non-finite velocity | particle 3"),
    ));
    runs.push(status("2d", "cross", 0.585, 2, "queued", None));
    (results, runs)
}

/// `markdown_tables` of [`small_campaign`].
const SNAPSHOT: &str = r#"Runs: 10 total — 8 done, 1 queued, 0 running, 1 failed, 0 cancelled; 8 results read.

## 2d — cross

Protocol: lattice fill, measured at first-reach (6 runs). k depends on the fill and the measured state, not only on Ψ (docs/physics.md, "Protocol equivalence").

### Per sphericity (mean over seeds)

| Ψ | L/d | runs | N | φ mean ± sd | Z | k mean ± sd | k pooled | k 95 % CI | k_MLE | k pairs (95 % CI) | contacts/pair | W/F | Mueth a, b, β | type | f_max | i_max |
|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|
| 0.518 | 8.50 | 2 | 402 | 0.754 ± 0.000 | 3.52 | 1.320 ± 0.028 | 1.320 | [1.066, 1.574] | 1.330 | — | — | — | 3.00, 0.75, 1.32 | B | 7.00 | 6.00 |
| 0.754 | 3.00 | 2 | 402 | 0.801 ± 0.000 | 3.75 | 1.370 ± 0.014 | 1.370 | [1.342, 1.398] | 1.380 | — | — | — | 3.00, 0.75, 1.37 | A | 7.00 | 6.00 |
| 0.995 | 1.17 | 2 | 402 | 0.849 ± 0.000 | 4.00 | 1.420 ± 0.014 | 1.420 | [1.392, 1.448] | 1.430 | — | — | — | 3.00, 0.75, 1.42 | A | 7.00 | 6.00 |

### Tail exponent by estimator and fit window (mean over seeds)

| Ψ | k, f > 1 | k, f > 1.5 | k, f > 2 | k_eq2 (Eq. 2 as printed: unweighted, f > 1) | k pairs |
|---|---|---|---|---|---|
| 0.518 | — | — | — | — | — |
| 0.754 | — | — | — | — | — |
| 0.995 | — | — | — | — | — |

### Structure: RDF peaks and interlocking distances

| Ψ | RDF peaks r/L (mean ± uncertainty) | analytic r/L |
|---|---|---|
| 0.518 | 0.57, 1.14 | D1 0.57, D2 1.14, D3 1.71 |
| 0.754 | 0.75, 1.49 | D1 0.75, D2 1.49, D3 2.24 |
| 0.995 | 0.98, 1.95 | D1 0.98, D2 1.95, D3 2.93 |

### Fits of k(Ψ) across sphericity

| fit | parameter | ours (± se) | 95 % CI | paper |
|---|---|---|---|---|
| linear k = a(1 − Ψ) + b | — | not fitted: k at 3 distinct Ψ (need 4 for 2 parameters) | — | — |
| paper form k = −A(1 − Ψ)^B + C | — | not fitted: k at 3 distinct Ψ (need 5 for 3 parameters) | — | — |
| breakpoint (constant above Ψ_crit) | — | not fitted: k at 3 distinct Ψ (need 5 for 3 parameters) | — | — |
|  | Ψ_crit | — | — | ≈ 0.75 (paper); 0.754 (geometric) |

### Comparison with the paper

| quantity | ours | paper |
|---|---|---|
| k at Ψ = 0.995 | 1.420 ± 0.014 (Ψ = 0.995) | 1.42 |
| k at Ψ = 0.47 | 1.320 ± 0.028 (Ψ = 0.518) | 1.32 |
| k at Ψ = 0.995 (range over the paper's domains) | 1.420 ± 0.014 (Ψ = 0.995) | 1.28–1.47 |
| Mueth β (Eq. 1), mean over Ψ | 1.370 | β = 1.5 (Mueth et al., 3D glass spheres); on their curve this report's k = 1.40 and k_eq2 = 1.29 |

## 2d — sphere

Protocol: lattice fill, measured at first-reach (2 runs). k depends on the fill and the measured state, not only on Ψ (docs/physics.md, "Protocol equivalence").

### Per sphericity (mean over seeds)

| Ψ | L/d | runs | N | φ mean ± sd | Z | k mean ± sd | k pooled | k 95 % CI | k_MLE | k pairs (95 % CI) | contacts/pair | W/F | Mueth a, b, β | type | f_max | i_max |
|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|
| 1.000 | 1.00 | 2 | 402 | 0.850 ± 0.000 | 4.00 | 1.420 ± 0.028 | 1.420 | [1.166, 1.674] | 1.430 | — | — | — | 3.00, 0.75, 1.42 | A | 7.00 | 6.00 |

### Tail exponent by estimator and fit window (mean over seeds)

| Ψ | k, f > 1 | k, f > 1.5 | k, f > 2 | k_eq2 (Eq. 2 as printed: unweighted, f > 1) | k pairs |
|---|---|---|---|---|---|
| 1.000 | — | — | — | — | — |

### Structure: RDF peaks and interlocking distances

| Ψ | RDF peaks r/L (mean ± uncertainty) | analytic r/L |
|---|---|---|
| 1.000 | 1.00, 2.00 | d 1.00 |

### Fits of k(Ψ) across sphericity

| fit | parameter | ours (± se) | 95 % CI | paper |
|---|---|---|---|---|
| linear k = a(1 − Ψ) + b | — | not fitted: k at 1 distinct Ψ (need 4 for 2 parameters) | — | — |
| paper form k = −A(1 − Ψ)^B + C | — | not fitted: k at 1 distinct Ψ (need 5 for 3 parameters) | — | — |
| breakpoint (constant above Ψ_crit) | — | not fitted: k at 1 distinct Ψ (need 5 for 3 parameters) | — | — |
|  | Ψ_crit | — | — | — |

### Comparison with the paper

| quantity | ours | paper |
|---|---|---|
| k of spheres | 1.420 ± 0.028 (2 runs) | — (spheres appear in Fig. 5 without a k; Ψ = 0.995 clusters: 1.28–1.47) |
| Mueth β (Eq. 1), mean over Ψ | 1.420 | β = 1.5 (Mueth et al., 3D glass spheres); on their curve this report's k = 1.40 and k_eq2 = 1.29 |

## Missing runs (2)

| state | domain | shape | Ψ | seed | attempts | last error |
|---|---|---|---|---|---|---|
| failed | 2d | cross | 0.585 | 1 | 1 | simulation failed: non-finite velocity \| particle 3 |
| queued | 2d | cross | 0.585 | 2 | 0 | — |

"#;

#[test]
fn markdown_tables_snapshot() {
    let (results, runs) = small_campaign();
    let report = build_report("small", &results, &runs);
    let md = markdown_tables(&report);
    assert_eq!(md, SNAPSHOT, "\n--- got ---\n{md}");
}

/// Whether `svg` is a well-formed XML document with an `<svg>` root:
/// every start tag closed in order, one root element.
#[test]
fn summary_json_and_csv_files_have_their_contract_shape() {
    let (results, runs) = small_campaign();
    let report = build_report("small", &results, &runs);
    let dir = temp_dir("summary");
    let files = write_report(&report, &results, &dir).unwrap();
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(&files.summary_json).unwrap()).unwrap();
    assert_eq!(summary["campaign"], "small");
    let domains = summary["domains"].as_array().unwrap();
    assert_eq!(domains.len(), 2);
    let cross = &domains[0];
    assert_eq!(
        (cross["domain"].as_str(), cross["shape"].as_str()),
        (Some("2d"), Some("cross"))
    );
    for key in [
        "linear_fit",
        "paper_form_fit",
        "psi_crit",
        "psi_crit_geometric",
        "points",
    ] {
        assert!(cross.get(key).is_some(), "missing {key}");
    }
    assert!(cross["psi_crit"].get("value").is_some() && cross["psi_crit"].get("ci95").is_some());
    let point = &cross["points"][0];
    for key in ["psi", "n_runs", "k_mean", "k_sd", "k_ci95", "shape_type"] {
        assert!(point.get(key).is_some(), "missing points[].{key}");
    }
    assert_eq!(point["n_runs"], 2);
    // Spheres: one Ψ, so no fit, with the reason.
    let sphere = &domains[1];
    assert_eq!(sphere["shape"], "sphere");
    assert!(sphere["linear_fit"].is_null() && sphere["psi_crit"]["value"].is_null());
    assert_eq!(sphere["fit_status"]["linear_fit"]["status"], "not-fitted");
    assert!(
        sphere["fit_status"]["linear_fit"]["reason"]
            .as_str()
            .unwrap()
            .contains("1 distinct Ψ")
    );
    assert!(
        !std::fs::read_to_string(&files.summary_json)
            .unwrap()
            .contains("NaN")
    );

    let runs_csv = std::fs::read_to_string(&files.runs_csv).unwrap();
    assert_eq!(runs_csv.lines().count(), 1 + results.len());
    assert!(runs_csv.starts_with("domain,shape,psi,seed,"));
    let pf = std::fs::read_to_string(&files.pf_csv).unwrap();
    assert!(pf.starts_with("domain,shape,psi,seed,f,density,count\n"));
    assert_eq!(pf.lines().count(), 1 + 50 * results.len());
    let rdf = std::fs::read_to_string(&files.rdf_csv).unwrap();
    assert_eq!(rdf.lines().count(), 1 + 300 * results.len());
    assert!(
        rdf.lines()
            .nth(1)
            .unwrap()
            .starts_with("2d,cross,0.518,1,0.005,")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn partial_campaign_reports_and_lists_what_is_missing() {
    let (results, mut runs) = small_campaign();
    runs.push(status("2d", "cross", 0.473, 1, "running", None));
    runs.push(status("2d", "cross", 0.473, 2, "cancelled", None));
    // A done run whose result is absent, and a result whose k is null.
    runs.push(status("2d", "cross", 0.96, 1, "done", None));
    let mut results = results;
    results.push(result("2d", "cross", 0.96, 2, None, 1.5));
    runs.push(status("2d", "cross", 0.96, 2, "done", None));
    results.push(StoredResult {
        run_key: "unreadable".into(),
        result: Err("its stored result does not read (missing field `spec`)".into()),
    });
    let report = build_report("partial", &results, &runs);
    let states: Vec<&str> = report.missing.iter().map(|m| m.state.as_str()).collect();
    assert_eq!(
        states,
        [
            "failed",
            "queued",
            "running",
            "cancelled",
            "done (no result)"
        ]
    );
    assert_eq!(report.counts.failed, 1);
    assert_eq!(report.counts.queued, 1);
    assert_eq!(report.without_k.len(), 1);
    assert!(report.without_k[0].reason.contains("tail bins"));
    assert_eq!(
        report.skipped,
        ["run unreadable: its stored result does not read (missing field `spec`)"]
    );
    let md = markdown_tables(&report);
    assert!(md.contains("## Missing runs (5)"), "{md}");
    assert!(md.contains("non-finite velocity \\| particle 3"), "{md}");
    assert!(md.contains("## Runs without a tail exponent (1)"));
    let text = terminal_summary(&report);
    assert!(text.contains("5 runs without a result"), "{text}");
    let dir = temp_dir("partial");
    write_report(&report, &results, &dir).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn empty_and_degenerate_campaigns_report_without_error() {
    let runs = vec![
        status("3d", "star", 0.702, 1, "queued", None),
        status(
            "3d",
            "star",
            0.86,
            1,
            "failed",
            Some("refused: dt too large"),
        ),
    ];
    let report = build_report("empty", &[], &runs);
    assert!(report.domains.is_empty());
    assert_eq!(report.missing.len(), 2);
    let dir = temp_dir("empty");
    let files = write_report(&report, &[], &dir).unwrap();
    assert_eq!(files.figures.len(), 2, "k_psi only");
    assert!(terminal_summary(&report).contains("refused: dt too large"));
    std::fs::remove_dir_all(&dir).unwrap();

    // All k null, and two Ψ only: fits null with reasons, no NaN.
    let results: Vec<StoredResult> = [0.702, 0.86]
        .iter()
        .flat_map(|&psi| (1..=2).map(move |s| result("3d", "star", psi, s, None, 3.0)))
        .collect();
    let report = build_report("nulls", &results, &[]);
    let d = &report.domains[0];
    assert!(d.linear_fit.is_none() && d.paper_form_fit.is_none() && d.psi_crit.value.is_none());
    assert_eq!(
        d.fit_status["linear_fit"].describe(),
        "not fitted: no run has a tail exponent k"
    );
    assert!(
        d.points
            .iter()
            .all(|p| p.k_mean.is_none() && p.k_ci95.is_none())
    );
    let json = serde_json::to_string(&report).unwrap();
    assert!(!json.contains("NaN"));
    // k rising as Ψ falls: a breakpoint exists but is no transition: not
    // determined, said so, and no number shown.
    let rising = star_campaign("3d", 2, 0.01, 5, |psi| 1.8 - 0.5 * psi.min(0.8));
    let d = &build_report("rising", &rising, &[]).domains[0];
    assert!(d.psi_crit.value.is_none());
    assert!(
        d.fit_status["psi_crit"]
            .describe()
            .contains("not determined: k does not decrease"),
        "{:?}",
        d.fit_status
    );
    assert!(
        tables::fits_table(d)
            .to_markdown()
            .contains("| — | not determined: k does not decrease")
    );
    let dir = temp_dir("nulls");
    write_report(&report, &results, &dir).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn pooled_k_and_histograms() {
    let results: Vec<StoredResult> = [(1, 1.30), (2, 1.40), (3, 1.50)]
        .iter()
        .map(|&(s, k)| result("3d", "star", 0.702, s, Some(k), 3.0))
        .collect();
    let report = build_report("pool", &results, &[]);
    let p = &report.domains[0].points[0];
    assert_eq!(p.seeds, [1, 2, 3]);
    assert!((p.k_mean.unwrap() - 1.40).abs() < 1e-12);
    assert!((p.k_sd.unwrap() - 0.1).abs() < 1e-12);
    // Equal errors: the pooled k is the mean; the seeds scatter (χ²/dof =
    // 25) so the error is Birge-inflated to sd/√n.
    assert!((p.k_pooled.unwrap() - 1.40).abs() < 1e-12);
    assert!((p.k_pooled_se.unwrap() - 0.1 / 3f64.sqrt()).abs() < 1e-9);
    assert_eq!(
        p.k_ci95_method.as_deref(),
        Some("inverse-variance, Birge-inflated")
    );
    let pf = p.pf.as_ref().unwrap();
    assert_eq!(pf.n_runs, 3);
    assert_eq!(pf.total, 15_000);
    let integral: f64 = pf.densities.iter().sum::<f64>() * 0.2;
    assert!((integral - 1.0).abs() < 0.01, "{integral}");
    assert_eq!(p.shape_type.as_deref(), Some("A"));
    assert_eq!(p.f_max, Some(8.0));
    assert_eq!(p.interlocking[0].label, "J1");
}

/// End to end through the store: submit, claim, finish some runs (one
/// failed), report.
#[tokio::test]
async fn report_campaign_from_the_store() {
    use granular_queue::queue::Outcome;
    use granular_queue::spec::parse_campaign;
    use granular_queue::store::{Store, WorkerIdentity};
    let dir = temp_dir("store");
    std::fs::create_dir_all(&dir).unwrap();
    let text = "name = \"rep\"\nseeds = 2\nmax_attempts = 1\n[defaults]\nn = 16\n[[domain]]\ndomain = \"2d\"\nshape = \"cross\"\npsi = [0.96, 0.754, 0.585]\n";
    let campaign = parse_campaign(text, Path::new("rep.toml")).unwrap();
    let store = Store::open_for_writing(&dir.join("c.db").as_path().into())
        .await
        .unwrap();
    store.submit(&campaign, "rep").await.unwrap();
    let worker = WorkerIdentity {
        id: "w".into(),
        host: "h".into(),
        pid: 1,
        slurm_job: None,
    };
    let claimed = store.claim(&worker, 5, 60_000, Some("rep")).await.unwrap();
    for (i, c) in claimed.iter().enumerate() {
        let spec = &c.spec;
        if i == 4 {
            let outcome = Outcome::Failed("diverged".into());
            store
                .finish(c.id, &c.lease_token, &outcome, None, 0)
                .await
                .unwrap();
            continue;
        }
        let stored = result(
            "2d",
            "cross",
            spec.psi,
            spec.seed,
            Some(1.3 + 0.1 * spec.psi),
            2.0,
        );
        let r = stored.result.unwrap();
        store
            .finish(c.id, &c.lease_token, &Outcome::Done, Some(&r), 0)
            .await
            .unwrap();
    }
    let out = dir.join("report");
    let report = report_campaign(&store, "rep", &out).await.unwrap();
    store.close().await;
    assert_eq!(report.counts.total, 6);
    assert_eq!(report.counts.results, 4);
    let states: Vec<&str> = report.missing.iter().map(|m| m.state.as_str()).collect();
    assert_eq!(states, ["failed", "queued"]);
    assert_eq!(report.missing[0].last_error.as_deref(), Some("diverged"));
    assert!(out.join("report.html").exists() && out.join("k_psi.png").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The particle-pair k is pooled beside the element k, and a run whose
/// upper and lower halves' k differ beyond their intervals is listed with
/// its weight over load; one whose halves agree is not.
#[test]
fn pair_k_is_pooled_and_a_depth_gradient_is_flagged() {
    let with = |seed: u64, k_pairs: f64, upper: [f64; 2], lower: [f64; 2]| {
        let mut stored = result("3d", "star", 0.53, seed, Some(1.1), 2.2);
        let r = stored.result.as_mut().unwrap();
        let tail = |k: f64, ci95: [f64; 2], stderr: Measured<f64>| {
            Measured::Value(TailK { k, ci95, stderr })
        };
        let no_stderr = || Measured::missing("not recorded");
        let a = &mut r.analysis;
        a.pairs.forces.tail = tail(
            k_pairs,
            [k_pairs - 0.1, k_pairs + 0.1],
            Measured::Value(0.05),
        );
        a.pairs.elements_per_pair_mean = Measured::Value(1.5);
        a.halves.upper.tail = tail(0.5 * (upper[0] + upper[1]), upper, no_stderr());
        a.halves.lower.tail = tail(0.5 * (lower[0] + lower[1]), lower, no_stderr());
        r.weight_over_load = 1.8;
        stored
    };
    let results = vec![
        with(1, 0.9, [0.8, 0.9], [1.2, 1.3]),
        with(2, 1.0, [1.0, 1.2], [1.1, 1.3]),
    ];
    let report = build_report("pairs", &results, &[]);
    let p = &report.domains[0].points[0];
    assert!((p.k_pairs_pooled.unwrap() - 0.95).abs() < 1e-12, "{p:?}");
    assert_eq!(p.elements_per_pair_mean, Some(1.5));
    assert_eq!(p.weight_over_load, Some(1.8));
    assert_eq!(p.depth_gradient_runs, 1);
    assert_eq!(report.depth_gradient.len(), 1);
    assert_eq!(report.depth_gradient[0].seed, 1);
    let md = markdown_tables(&report);
    assert!(
        md.contains("Runs with a depth gradient in P(f) (1)"),
        "{md}"
    );
    // Two seeds scatter beyond their errors (χ² = 2): Birge-inflated, t(1).
    assert!(
        md.contains("| 0.950 [0.315, 1.585] | 1.50 | 1.80 |"),
        "{md}"
    );
}

#[test]
fn two_protocols_at_one_psi_are_two_points_and_k_is_shown_against_phi() {
    // 2D crosses at Ψ = 0.754: two poured seeds (φ 0.750, k 1.30) and two
    // dropped ones (φ 0.770, k 1.40). One mean of the four would hide why
    // they differ.
    let made = |fill: &str, seed: u64, phi: f64, k: f64| {
        let mut r = result("2d", "cross", 0.754, seed, Some(k), 3.0);
        let mut value = serde_json::to_value(r.result.as_ref().unwrap()).unwrap();
        value["fill"] = json!(fill);
        value["analysis"]["structure"]["packing_fraction"] = json!(phi);
        r.run_key = format!("{fill}-{seed}");
        r.result = Ok(serde_json::from_value(value).unwrap());
        r
    };
    let results = vec![
        made("pour", 1, 0.749, 1.29),
        made("pour", 2, 0.751, 1.31),
        made("drop", 1, 0.769, 1.39),
        made("drop", 2, 0.771, 1.41),
    ];
    let report = build_report("mixed", &results, &[]);
    let entry = &report.domains[0];
    assert_eq!(entry.points.len(), 2, "one point per protocol");
    let by_protocol: Vec<(&str, f64, f64)> = entry
        .points
        .iter()
        .map(|p| {
            (
                p.protocol.as_str(),
                p.packing_fraction.unwrap(),
                p.k_mean.unwrap(),
            )
        })
        .collect();
    assert!(by_protocol[0].0.starts_with("drop fill"), "{by_protocol:?}");
    assert!((by_protocol[0].1 - 0.770).abs() < 1e-12);
    assert!((by_protocol[0].2 - 1.40).abs() < 1e-12);
    assert!(by_protocol[1].0.starts_with("pour fill"), "{by_protocol:?}");
    assert!((by_protocol[1].2 - 1.30).abs() < 1e-12);
    let md = markdown_tables(&report);
    let table = md
        .split("### k against φ")
        .nth(1)
        .expect("a k-against-φ table");
    // Rows by increasing φ: the poured point first.
    let pour_row = table.find("| 0.750 ± 0.001 | 0.754 | pour fill").unwrap();
    let drop_row = table.find("| 0.770 ± 0.001 | 0.754 | drop fill").unwrap();
    assert!(pour_row < drop_row, "{table}");
    // The points table names each row's protocol.
    assert!(md.contains("| Ψ | protocol | L/d |"), "{md}");
    // A single-protocol campaign has neither.
    let (results, runs) = small_campaign();
    let md = markdown_tables(&build_report("small", &results, &runs));
    assert!(!md.contains("k against φ") && !md.contains("| protocol |"));
}

#[test]
fn a_run_below_the_height_rule_is_listed_with_its_height() {
    let mut short = result("3d", "star", 0.702, 2, Some(1.17), 2.0);
    let mut value = serde_json::to_value(short.result.as_ref().unwrap()).unwrap();
    value["height_over_width"] = json!(1.04);
    short.result = Ok(serde_json::from_value(value).unwrap());
    let results = vec![result("3d", "star", 0.702, 1, Some(1.2), 2.0), short];
    let report = build_report("short", &results, &[]);
    assert_eq!(report.below_height_rule.len(), 1);
    assert_eq!(report.below_height_rule[0].seed, 2);
    let md = markdown_tables(&report);
    assert!(md.contains("Runs below the height rule (1)"), "{md}");
    assert!(
        md.contains("| 3d | star | 0.702 | 2 | 402 | 1.04 |"),
        "{md}"
    );
}
