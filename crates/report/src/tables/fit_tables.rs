//! Tables of the fits across Ψ and of the comparison with the paper.

use super::*;

/// The paper's value of a parameter, or "—".
pub(super) fn paper_cell(v: Option<f64>) -> String {
    num(v, 2)
}

pub(super) fn param_rows(t: &mut Table, fit: &str, rows: &[(&str, &Param, String)]) {
    for (i, (name, p, paper)) in rows.iter().enumerate() {
        t.row(vec![
            if i == 0 {
                fit.to_string()
            } else {
                String::new()
            },
            name.to_string(),
            param(p, 3),
            interval(p.ci95, 3),
            paper.clone(),
        ]);
    }
}

/// The row of a fit that is not ok: its status and reason, no number.
pub(super) fn not_fitted(t: &mut Table, fit: &str, status: Option<&FitStatus>) {
    let why = status.map_or("not fitted".to_string(), FitStatus::describe);
    t.row(vec![fit.into(), "—".into(), why, "—".into(), "—".into()]);
}

/// Fits across Ψ beside the paper's values.
pub fn fits_table(d: &DomainReport) -> Table {
    let mut t = Table::new(&["fit", "parameter", "ours (± se)", "95 % CI", "paper"]);
    let pv = &d.paper;
    const LINEAR: &str = "linear k = a(1 − Ψ) + b";
    match &d.linear_fit {
        Some(f) => {
            let a_paper = pv.linear.map_or("—".into(), |[a, _]| {
                format!("{a:.2} (data-implied; printed {:.2})", LINEAR_PRINTED.0)
            });
            let b_paper = pv.linear.map_or("—".into(), |[_, b]| {
                format!("{b:.2} (printed {:.2})", LINEAR_PRINTED.1)
            });
            param_rows(
                &mut t,
                LINEAR,
                &[("a", &f.a, a_paper), ("b", &f.b, b_paper)],
            );
        }
        None => not_fitted(&mut t, LINEAR, d.fit_status.get("linear_fit")),
    }
    const FORM: &str = "paper form k = −A(1 − Ψ)^B + C";
    match &d.paper_form_fit {
        Some(f) => {
            let p = |i: usize| paper_cell(pv.paper_form.map(|v| v[i]));
            param_rows(
                &mut t,
                FORM,
                &[("A", &f.a, p(0)), ("B", &f.b, p(1)), ("C", &f.c, p(2))],
            );
        }
        None => not_fitted(&mut t, FORM, d.fit_status.get("paper_form_fit")),
    }
    breakpoint_rows(&mut t, d);
    t
}

pub(super) fn breakpoint_rows(t: &mut Table, d: &DomainReport) {
    const HINGE: &str = "breakpoint (constant above Ψ_crit)";
    let pv = &d.paper;
    let psi_paper = match (pv.psi_crit, d.psi_crit_geometric) {
        (None, None) => "—".to_string(),
        (p, g) => format!("≈ {} (paper); {} (geometric)", paper_cell(p), num(g, 3)),
    };
    let Some(h) = &d.psi_crit.fit else {
        not_fitted(t, HINGE, d.fit_status.get("psi_crit"));
        t.row(vec![
            String::new(),
            "Ψ_crit".into(),
            "—".into(),
            "—".into(),
            psi_paper,
        ]);
        return;
    };
    t.row(vec![
        HINGE.into(),
        "Ψ_crit".into(),
        format!("{:.3}", h.psi_crit),
        format!(
            "{} (profile likelihood; bootstrap {})",
            interval(h.profile_ci95, 3),
            interval(h.bootstrap.ci95, 3)
        ),
        psi_paper,
    ]);
    let plateau_paper = pv.k_plateau.map_or("—".into(), |[k, pm]| {
        format!("{k:.2} ± {pm:.2} (Ψ > {K_PLATEAU_PSI_MIN})")
    });
    param_rows(
        t,
        "",
        &[
            ("plateau C", &h.plateau, plateau_paper),
            ("slope s", &h.slope, "—".into()),
        ],
    );
}

/// The point nearest to `psi`, within 0.05.
pub(super) fn nearest(d: &DomainReport, psi: f64) -> Option<&PsiPoint> {
    d.points
        .iter()
        .filter(|p| (p.psi - psi).abs() <= 0.05)
        .min_by(|a, b| (a.psi - psi).abs().total_cmp(&(b.psi - psi).abs()))
}

/// Our k near `psi`: "1.320 ± 0.010 (Ψ = 0.473)".
pub(super) fn k_near(d: &DomainReport, psi: f64) -> String {
    nearest(d, psi).map_or("— (no run near this Ψ)".into(), |p| {
        format!("{} (Ψ = {:.3})", mean_sd(p.k_mean, p.k_sd, 3), p.psi)
    })
}

/// Mean ± sd of the runs' k over the points selected.
pub(super) fn k_over(d: &DomainReport, keep: impl Fn(&PsiPoint) -> bool) -> String {
    let ks: Vec<f64> = d
        .points
        .iter()
        .filter(|p| keep(p))
        .flat_map(|p| p.k_values.iter().copied())
        .collect();
    let m = crate::aggregate::mean(&ks);
    let sd = crate::aggregate::sample_sd(&ks);
    if ks.is_empty() {
        "—".into()
    } else {
        format!("{} ({})", mean_sd(m, sd, 3), runs(ks.len()))
    }
}

/// Our values beside the paper's single numbers (docs/spec.md §7).
pub fn comparison_table(d: &DomainReport) -> Table {
    let mut t = Table::new(&["quantity", "ours", "paper"]);
    let pv = &d.paper;
    if let Some(ends) = pv.k_2d {
        for [psi, k] in ends {
            t.row(vec![
                format!("k at Ψ = {psi}"),
                k_near(d, psi),
                format!("{k:.2}"),
            ]);
        }
    }
    if let Some([k, pm]) = pv.k_plateau {
        t.row(vec![
            format!("k for Ψ > {K_PLATEAU_PSI_MIN}"),
            k_over(d, |p| p.psi > K_PLATEAU_PSI_MIN),
            format!("{k:.2} ± {pm:.2}"),
        ]);
    }
    if let Some([psi, k, pm]) = pv.k_lowest {
        t.row(vec![
            format!("k at Ψ = {psi}"),
            k_near(d, psi),
            format!("{k:.2} ± {pm:.2}"),
        ]);
    }
    if let Some([psi, lo, hi]) = pv.k_high_psi {
        t.row(vec![
            format!("k at Ψ = {psi} (range over the paper's domains)"),
            k_near(d, psi),
            format!("{lo:.2}–{hi:.2}"),
        ]);
    }
    if d.shape == ShapeKind::Sphere {
        t.row(vec![
            "k of spheres".into(),
            k_over(d, |_| true),
            "— (spheres appear in Fig. 5 without a k; Ψ = 0.995 clusters: 1.28–1.47)".into(),
        ]);
    }
    let betas: Vec<f64> = d
        .points
        .iter()
        .filter_map(|p| p.mueth.map(|m| m.beta))
        .collect();
    let (k_mueth_curve, k_eq2_mueth_curve) = crate::paper::estimators_on_mueth_curve();
    t.row(vec![
        "Mueth β (Eq. 1), mean over Ψ".into(),
        num(crate::aggregate::mean(&betas), 3),
        format!(
            "β = {:.1} (Mueth et al., 3D glass spheres); on their curve this report's k = {} and k_eq2 = {}",
            pv.k_mueth,
            num(k_mueth_curve, 2),
            num(k_eq2_mueth_curve, 2)
        ),
    ]);
    t
}
