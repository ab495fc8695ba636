//! Tables of one (domain, shape) entry per Ψ: aggregates, tail estimators, RDF peaks.

use super::*;

/// Per-Ψ aggregates of one entry.
pub fn points_table(d: &DomainReport) -> Table {
    let mut t = Table::new(&[
        "Ψ",
        "L/d",
        "runs",
        "N",
        "φ mean ± sd",
        "Z",
        "k mean ± sd",
        "k pooled",
        "k 95 % CI",
        "k_MLE",
        "k pairs (95 % CI)",
        "contacts/pair",
        "W/F",
        "Mueth a, b, β",
        "type",
        "f_max",
        "i_max",
    ]);
    let mixed = d.protocols.len() > 1;
    if mixed {
        t.insert_column(1, "protocol");
    }
    for p in &d.points {
        let mueth = p.mueth.map_or("—".into(), |m| {
            format!("{:.2}, {:.2}, {:.2}", m.a, m.b, m.beta)
        });
        let mut row = vec![
            format!("{:.3}", p.psi),
            num(p.aspect_ratio, 2),
            runs_cell(p),
            num(p.n_particles, 0),
            mean_sd(p.packing_fraction, p.packing_fraction_sd, 3),
            num(p.coordination_number, 2),
            mean_sd(p.k_mean, p.k_sd, 3),
            num(p.k_pooled, 3),
            interval(p.k_ci95, 3),
            num(p.k_mle_mean, 3),
            with_interval(p.k_pairs_pooled, p.k_pairs_ci95),
            num(p.elements_per_pair_mean, 2),
            num(p.weight_over_load, 2),
            mueth,
            type_cell(p),
            num(p.f_max, 2),
            num(p.i_max, 2),
        ];
        if mixed {
            row.insert(1, p.protocol.clone());
        }
        t.row(row);
    }
    t
}

/// k against φ, one row per (Ψ, protocol), by increasing φ: for an entry
/// whose runs were made by more than one protocol, where k follows the
/// packing as much as Ψ (docs/physics.md, "Protocol equivalence").
pub fn k_against_phi_table(d: &DomainReport) -> Table {
    let mut t = Table::new(&[
        "φ mean ± sd",
        "Ψ",
        "protocol",
        "runs",
        "k mean ± sd",
        "k 95 % CI",
    ]);
    let mut points: Vec<&PsiPoint> = d.points.iter().collect();
    points.sort_by(|a, b| {
        a.packing_fraction
            .unwrap_or(f64::NAN)
            .total_cmp(&b.packing_fraction.unwrap_or(f64::NAN))
    });
    for p in points {
        t.row(vec![
            mean_sd(p.packing_fraction, p.packing_fraction_sd, 3),
            format!("{:.3}", p.psi),
            p.protocol.clone(),
            runs_cell(p),
            mean_sd(p.k_mean, p.k_sd, 3),
            interval(p.k_ci95, 3),
        ]);
    }
    t
}

/// "3" or "3 (k in 2)" when some runs have no k.
pub(super) fn runs_cell(p: &PsiPoint) -> String {
    let runs = if p.k_runs == p.n_runs {
        p.n_runs.to_string()
    } else {
        format!("{} (k in {})", p.n_runs, p.k_runs)
    };
    if p.refined_runs > 0 {
        format!("{runs}, {} refined", p.refined_runs)
    } else {
        runs
    }
}

/// "A", "B", "mixed (2A/1B)" or "—".
pub(super) fn type_cell(p: &PsiPoint) -> String {
    match p.shape_type.as_deref() {
        Some("mixed") => format!(
            "mixed ({}A/{}B)",
            p.shape_type_counts.a, p.shape_type_counts.b
        ),
        Some(t) => t.to_string(),
        None => "—".into(),
    }
}

/// The tail exponent by estimator and fit window, mean over seeds.
pub fn estimators_table(d: &DomainReport) -> Table {
    let mut headers = vec!["Ψ".to_string()];
    headers.extend(
        granular_physics::analysis::K_WINDOW_STARTS
            .iter()
            .map(|f| format!("k, f > {f}")),
    );
    headers.push("k_eq2 (Eq. 2 as printed: unweighted, f > 1)".into());
    headers.push("k pairs".into());
    let refs: Vec<&str> = headers.iter().map(String::as_str).collect();
    let mut t = Table::new(&refs);
    for p in &d.points {
        let mut row = vec![format!("{:.3}", p.psi)];
        row.extend(p.k_window_mean.iter().map(|(_, k)| num(*k, 3)));
        row.push(num(p.k_eq2_mean, 3));
        row.push(num(p.k_pairs_pooled, 3));
        t.row(row);
    }
    t
}

/// "0.76 ± 0.01, 1.52 ± 0.02" or "—".
pub(super) fn peaks_cell(positions: &[f64], sds: &[f64]) -> String {
    if positions.is_empty() {
        return "—".into();
    }
    positions
        .iter()
        .enumerate()
        .map(|(i, x)| match sds.get(i) {
            Some(sd) if *sd > 0.0 => format!("{x:.2} ± {sd:.2}"),
            _ => format!("{x:.2}"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// RDF peaks beside the analytic interlocking distances.
pub fn rdf_table(d: &DomainReport) -> Table {
    let mut t = Table::new(&["Ψ", "RDF peaks r/L (mean ± uncertainty)", "analytic r/L"]);
    for p in &d.points {
        let analytic: Vec<String> = p
            .interlocking
            .iter()
            .map(|i| format!("{} {:.2}", i.label, i.r_over_l))
            .collect();
        let analytic = if analytic.is_empty() {
            "—".into()
        } else {
            analytic.join(", ")
        };
        t.row(vec![
            format!("{:.3}", p.psi),
            peaks_cell(&p.rdf_peaks_over_l, &p.rdf_peaks_sd_over_l),
            analytic,
        ]);
    }
    t
}
