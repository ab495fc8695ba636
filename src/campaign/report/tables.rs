//! The report's tables (markdown and HTML from one [`Table`]) and the
//! terminal summary. Numbers: k and Ψ to 3 decimals, φ and Z to 3, N to
//! whole particles; a null value prints as "—".

use super::aggregate::PsiPoint;
use super::fit_status::FitStatus;
use super::fits::Param;
use super::paper::{K_PLATEAU_PSI_MIN, LINEAR_PRINTED};
use super::{DomainReport, Report};
use crate::geometry::ShapeKind;

/// A table of text cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub headers: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

/// Escape a markdown cell: pipes and line breaks.
fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

/// Escape HTML text.
pub fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

impl Table {
    fn new(headers: &[&str]) -> Self {
        Table {
            headers: headers.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }

    /// GitHub-flavoured markdown.
    pub fn to_markdown(&self) -> String {
        let line = |cells: &[String]| {
            let cells: Vec<String> = cells.iter().map(|c| md_cell(c)).collect();
            format!("| {} |\n", cells.join(" | "))
        };
        let mut out = line(&self.headers);
        out.push_str(&format!("|{}\n", "---|".repeat(self.headers.len())));
        for r in &self.rows {
            out.push_str(&line(r));
        }
        out
    }

    /// An HTML `<table>`.
    pub fn to_html(&self) -> String {
        let cells = |tag: &str, cells: &[String]| {
            let inner: String = cells
                .iter()
                .map(|c| format!("<{tag}>{}</{tag}>", html_escape(c)))
                .collect();
            format!("<tr>{inner}</tr>\n")
        };
        let mut out = String::from("<table>\n<thead>");
        out.push_str(&cells("th", &self.headers));
        out.push_str("</thead>\n<tbody>\n");
        for r in &self.rows {
            out.push_str(&cells("td", r));
        }
        out.push_str("</tbody>\n</table>\n");
        out
    }
}

/// "1 run", "3 runs".
pub fn runs(n: usize) -> String {
    if n == 1 {
        "1 run".into()
    } else {
        format!("{n} runs")
    }
}

/// A number to `digits` decimals, "—" when null.
pub fn num(x: Option<f64>, digits: usize) -> String {
    x.map_or("—".to_string(), |v| format!("{v:.digits$}"))
}

/// `mean ± sd` (or the mean alone).
fn mean_sd(mean: Option<f64>, sd: Option<f64>, digits: usize) -> String {
    match (mean, sd) {
        (Some(m), Some(s)) => format!("{m:.digits$} ± {s:.digits$}"),
        (m, _) => num(m, digits),
    }
}

/// `[lo, hi]` or "—".
fn interval(ci: Option<[f64; 2]>, digits: usize) -> String {
    ci.map_or("—".to_string(), |[a, b]| {
        format!("[{a:.digits$}, {b:.digits$}]")
    })
}

/// `value ± se`.
fn param(p: &Param, digits: usize) -> String {
    mean_sd(Some(p.value), p.se, digits)
}

/// Per-Ψ aggregates of one entry.
pub fn points_table(d: &DomainReport) -> Table {
    let mut t = Table::new(&[
        "Ψ",
        "L/d",
        "runs",
        "N",
        "φ",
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
    for p in &d.points {
        let mueth = p.mueth.map_or("—".into(), |m| {
            format!("{:.2}, {:.2}, {:.2}", m.a, m.b, m.beta)
        });
        t.row(vec![
            format!("{:.3}", p.psi),
            num(p.aspect_ratio, 2),
            runs_cell(p),
            num(p.n_particles, 0),
            num(p.packing_fraction, 3),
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
        ]);
    }
    t
}

/// "3" or "3 (k in 2)" when some runs have no k.
fn runs_cell(p: &PsiPoint) -> String {
    if p.k_runs == p.n_runs {
        p.n_runs.to_string()
    } else {
        format!("{} (k in {})", p.n_runs, p.k_runs)
    }
}

/// "A", "B", "mixed (2A/1B)" or "—".
fn type_cell(p: &PsiPoint) -> String {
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
        crate::analysis::K_WINDOW_STARTS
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

/// "0.950 [0.804, 1.096]", "0.950" or "—".
fn with_interval(value: Option<f64>, ci: Option<[f64; 2]>) -> String {
    match (value, ci) {
        (Some(_), Some(_)) => format!("{} {}", num(value, 3), interval(ci, 3)),
        _ => num(value, 3),
    }
}

/// "0.76 ± 0.01, 1.52 ± 0.02" or "—".
fn peaks_cell(positions: &[f64], sds: &[f64]) -> String {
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

/// The paper's value of a parameter, or "—".
fn paper_cell(v: Option<f64>) -> String {
    num(v, 2)
}

fn param_rows(t: &mut Table, fit: &str, rows: &[(&str, &Param, String)]) {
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
fn not_fitted(t: &mut Table, fit: &str, status: Option<&FitStatus>) {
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

fn breakpoint_rows(t: &mut Table, d: &DomainReport) {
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
fn nearest(d: &DomainReport, psi: f64) -> Option<&PsiPoint> {
    d.points
        .iter()
        .filter(|p| (p.psi - psi).abs() <= 0.05)
        .min_by(|a, b| (a.psi - psi).abs().total_cmp(&(b.psi - psi).abs()))
}

/// Our k near `psi`: "1.320 ± 0.010 (Ψ = 0.473)".
fn k_near(d: &DomainReport, psi: f64) -> String {
    nearest(d, psi).map_or("— (no run near this Ψ)".into(), |p| {
        format!("{} (Ψ = {:.3})", mean_sd(p.k_mean, p.k_sd, 3), p.psi)
    })
}

/// Mean ± sd of the runs' k over the points selected.
fn k_over(d: &DomainReport, keep: impl Fn(&PsiPoint) -> bool) -> String {
    let ks: Vec<f64> = d
        .points
        .iter()
        .filter(|p| keep(p))
        .flat_map(|p| p.k_values.iter().copied())
        .collect();
    let m = super::aggregate::mean(&ks);
    let sd = super::aggregate::sample_sd(&ks);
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
    let (k_mueth_curve, k_eq2_mueth_curve) = super::paper::estimators_on_mueth_curve();
    t.row(vec![
        "Mueth β (Eq. 1), mean over Ψ".into(),
        num(super::aggregate::mean(&betas), 3),
        format!(
            "β = {:.1} (Mueth et al., 3D glass spheres); on their curve this report's k = {} and k_eq2 = {}",
            pv.k_mueth,
            num(k_mueth_curve, 2),
            num(k_eq2_mueth_curve, 2)
        ),
    ]);
    t
}

/// Runs without a result.
pub fn missing_table(r: &Report) -> Table {
    let mut t = Table::new(&[
        "state",
        "domain",
        "shape",
        "Ψ",
        "seed",
        "attempts",
        "last error",
    ]);
    for m in &r.missing {
        t.row(vec![
            m.state.clone(),
            m.domain.clone(),
            m.shape.clone(),
            format!("{:.3}", m.psi),
            m.seed.to_string(),
            m.attempts.to_string(),
            m.last_error.clone().unwrap_or_else(|| "—".into()),
        ]);
    }
    t
}

/// Runs whose upper and lower halves' k differ beyond their intervals.
pub fn depth_gradient_table(r: &Report) -> Table {
    let mut t = Table::new(&["domain", "shape", "Ψ", "seed", "k upper", "k lower", "W/F"]);
    for g in &r.depth_gradient {
        t.row(vec![
            g.domain.to_string(),
            g.shape.to_string(),
            format!("{:.3}", g.psi),
            g.seed.to_string(),
            with_interval(g.k_upper, g.k_upper_ci95),
            with_interval(g.k_lower, g.k_lower_ci95),
            num(g.weight_over_load, 2),
        ]);
    }
    t
}

/// Finished runs whose k is null.
pub fn without_k_table(r: &Report) -> Table {
    let mut t = Table::new(&["domain", "shape", "Ψ", "seed", "why k is null"]);
    for w in &r.without_k {
        t.row(vec![
            w.domain.to_string(),
            w.shape.to_string(),
            format!("{:.3}", w.psi),
            w.seed.to_string(),
            w.reason.clone(),
        ]);
    }
    t
}

/// One line of run counts.
pub fn counts_line(r: &Report) -> String {
    let c = &r.counts;
    format!(
        "Runs: {} total — {} done, {} queued, {} running, {} failed, {} cancelled; {} results read.",
        c.total, c.done, c.queued, c.running, c.failed, c.cancelled, c.results
    )
}

/// Section title of an entry.
pub fn entry_title(d: &DomainReport) -> String {
    format!("{} — {}", d.domain, d.shape)
}

/// The tables of one entry, titled, in markdown.
fn entry_markdown(d: &DomainReport) -> String {
    let mut out = format!("## {}\n\n", entry_title(d));
    for (title, table) in entry_tables(d) {
        out.push_str(&format!("### {title}\n\n{}\n", table.to_markdown()));
    }
    out
}

/// An entry's titled tables, in order.
pub fn entry_tables(d: &DomainReport) -> Vec<(&'static str, Table)> {
    vec![
        ("Per sphericity (mean over seeds)", points_table(d)),
        (
            "Tail exponent by estimator and fit window (mean over seeds)",
            estimators_table(d),
        ),
        (
            "Structure: RDF peaks and interlocking distances",
            rdf_table(d),
        ),
        ("Fits of k(Ψ) across sphericity", fits_table(d)),
        ("Comparison with the paper", comparison_table(d)),
    ]
}

/// The campaign-level tables: missing runs, runs without k, skipped.
pub fn campaign_tables(r: &Report) -> Vec<(String, Table)> {
    let mut out = Vec::new();
    if !r.missing.is_empty() {
        out.push((
            format!("Missing runs ({})", r.missing.len()),
            missing_table(r),
        ));
    }
    if !r.without_k.is_empty() {
        out.push((
            format!("Runs without a tail exponent ({})", r.without_k.len()),
            without_k_table(r),
        ));
    }
    if !r.depth_gradient.is_empty() {
        out.push((
            format!(
                "Runs with a depth gradient in P(f) ({}): k of the upper and lower halves differ beyond their 95 % intervals",
                r.depth_gradient.len()
            ),
            depth_gradient_table(r),
        ));
    }
    if !r.skipped.is_empty() {
        let mut t = Table::new(&["unreadable result"]);
        for s in &r.skipped {
            t.row(vec![s.clone()]);
        }
        out.push((format!("Unreadable results ({})", r.skipped.len()), t));
    }
    out
}

/// Every table of the report in markdown, with section titles (no
/// figures, no prose): the body of `report.md`.
pub fn markdown_tables(r: &Report) -> String {
    let mut out = format!("{}\n\n", counts_line(r));
    if r.domains.is_empty() {
        out.push_str("No finished run yet.\n\n");
    }
    for d in &r.domains {
        out.push_str(&entry_markdown(d));
    }
    for (title, table) in campaign_tables(r) {
        out.push_str(&format!("## {title}\n\n{}\n", table.to_markdown()));
    }
    out
}

/// A short plain-text summary for the terminal.
pub fn terminal_summary(r: &Report) -> String {
    let mut out = format!("Campaign {}: {}\n", r.campaign, counts_line(r));
    for d in &r.domains {
        out.push_str(&format!("{}:\n", entry_title(d)));
        for p in &d.points {
            out.push_str(&format!(
                "  Ψ = {:.3}: k = {} ({}), type {}\n",
                p.psi,
                mean_sd(p.k_mean, p.k_sd, 3),
                runs(p.n_runs),
                type_cell(p)
            ));
        }
        out.push_str(&summary_fits(d));
    }
    if !r.missing.is_empty() {
        out.push_str(&format!("{} without a result:\n", runs(r.missing.len())));
        for m in r.missing.iter().take(10) {
            out.push_str(&format!(
                "  {} {} {} Ψ = {:.3} seed {}{}\n",
                m.state,
                m.domain,
                m.shape,
                m.psi,
                m.seed,
                m.last_error
                    .as_ref()
                    .map_or(String::new(), |e| format!(": {}", e.replace('\n', " ")))
            ));
        }
        if r.missing.len() > 10 {
            out.push_str(&format!("  … and {} more\n", r.missing.len() - 10));
        }
    }
    out
}

/// The fits of one entry, one line each.
fn summary_fits(d: &DomainReport) -> String {
    let why = |key: &str| {
        d.fit_status
            .get(key)
            .map_or("not fitted".into(), FitStatus::describe)
    };
    let linear = d.linear_fit.as_ref().map_or(why("linear_fit"), |f| {
        format!("a = {}, b = {}", param(&f.a, 3), param(&f.b, 3))
    });
    let form = d
        .paper_form_fit
        .as_ref()
        .map_or(why("paper_form_fit"), |f| {
            format!(
                "A = {}, B = {}, C = {}",
                param(&f.a, 3),
                param(&f.b, 3),
                param(&f.c, 3)
            )
        });
    let crit = match d.psi_crit.value {
        Some(v) => format!("{v:.3} {}", interval(d.psi_crit.ci95, 3)),
        None => why("psi_crit"),
    };
    let beside = match (d.psi_crit_geometric, d.paper.psi_crit) {
        (None, None) => String::new(),
        (g, p) => format!(" (geometric {}, paper ≈ {})", num(g, 3), num(p, 2)),
    };
    format!("  linear: {linear}\n  paper form: {form}\n  Ψ_crit: {crit}{beside}\n")
}
