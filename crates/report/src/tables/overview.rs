//! The tables report.html and report.md open with: k(Ψ) of every entry
//! beside the paper's value at that Ψ, and each entry's Ψ_crit and the fit
//! its figure draws.

use super::*;
use crate::fit_choice::chosen_fit;
use crate::fits::paper_form;
use crate::paper::{PaperValues, linear_data_implied};

/// Ψ within this of the paper's lowest-sphericity point counts as that
/// point [-].
const SAME_PSI: f64 = 0.01;

/// The paper's k at `psi` for an entry, with where it comes from, or "—".
fn paper_k_at(paper: &PaperValues, psi: f64) -> String {
    if paper.linear.is_some() {
        let (a, b) = linear_data_implied();
        return format!("{:.2} (2D line)", a * (1.0 - psi) + b);
    }
    if let Some([a, b, c]) = paper.paper_form {
        return format!("{:.2} (T = 2L curve)", paper_form(psi, a, b, c));
    }
    if let Some([lowest, k, pm]) = paper.k_lowest.filter(|l| (l[0] - psi).abs() <= SAME_PSI) {
        return format!("{k:.2} ± {pm:.2} (Ψ = {lowest})");
    }
    if let Some([k, pm]) = paper.k_plateau.filter(|_| psi > K_PLATEAU_PSI_MIN) {
        return format!("{k:.2} ± {pm:.2} (plateau, Ψ > {K_PLATEAU_PSI_MIN})");
    }
    "—".into()
}

/// k of a point with its interval: the pooled 95 % interval, or the
/// single run's own.
fn k_cell(p: &PsiPoint) -> String {
    match (p.k_pooled.or(p.k_mean), p.k_ci95) {
        (Some(k), Some(ci)) => format!("{k:.3} {}", interval(Some(ci), 3)),
        (k, _) => num(k, 3),
    }
}

/// One row per entry and Ψ: runs, k with its 95 % interval, k_eq2, the
/// paper's k at that Ψ.
pub fn overview_table(r: &Report) -> Table {
    let mut t = Table::new(&[
        "entry",
        "Ψ",
        "runs",
        "k [95 % CI]",
        "k_eq2",
        "paper's k at this Ψ",
    ]);
    for d in &r.domains {
        for p in &d.points {
            t.row(vec![
                format!("{} {}", d.domain, d.shape),
                format!("{:.3}", p.psi),
                p.n_runs.to_string(),
                k_cell(p),
                num(p.k_eq2_mean, 3),
                paper_k_at(&d.paper, p.psi),
            ]);
        }
    }
    t
}

/// One row per entry: its Ψ_crit with the interval (or why there is
/// none), the paper's and the geometric one, and the fit the figure draws.
pub fn psi_crit_overview_table(r: &Report) -> Table {
    let mut t = Table::new(&[
        "entry",
        "Ψ_crit [95 % CI]",
        "paper",
        "geometric",
        "fit drawn (lowest AICc)",
    ]);
    for d in &r.domains {
        let ours = match (d.psi_crit.value, d.psi_crit.ci95) {
            (Some(v), ci) => format!("{v:.3} {}", interval(ci, 3)),
            _ => d
                .fit_status
                .get("psi_crit")
                .map_or("not fitted".into(), FitStatus::describe),
        };
        t.row(vec![
            format!("{} {}", d.domain, d.shape),
            ours,
            num(d.paper.psi_crit, 2),
            num(d.psi_crit_geometric, 3),
            chosen_fit(d).map_or("none kept".into(), |f| f.label().to_string()),
        ]);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper::paper_values;
    use granular_physics::geometry::Domain;

    /// The paper's value at Ψ for each kind of entry: the 2D line
    /// `k = −0.19(1 − Ψ) + 1.42` at Ψ = 0.47 is 1.32 (the paper's own end
    /// point), the T = 2L curve `−2.03(1 − Ψ)^2.43 + 1.29` at Ψ = 0.995 is
    /// 1.29, 3D has the plateau above 0.7 and its point at 0.42.
    #[test]
    fn paper_values_at_psi() {
        let cross = paper_values(Domain::TwoD, ShapeKind::Cross);
        assert!(
            paper_k_at(&cross, 0.47).starts_with("1.32"),
            "{}",
            paper_k_at(&cross, 0.47)
        );
        let t2 = paper_values(Domain::Pseudo2dT2, ShapeKind::Star);
        assert!(paper_k_at(&t2, 0.995).starts_with("1.29"));
        let d3 = paper_values(Domain::ThreeD, ShapeKind::Star);
        assert!(paper_k_at(&d3, 0.86).starts_with("1.38 ± 0.14"));
        assert!(paper_k_at(&d3, 0.419).starts_with("0.87 ± 0.13"));
        assert_eq!(paper_k_at(&d3, 0.55), "—");
    }
}
