//! The report's tables (markdown and HTML from one [`Table`]) and the
//! terminal summary. Numbers: k and Ψ to 3 decimals, φ and Z to 3, N to
//! whole particles; a null value prints as "—".

mod campaign;
mod entry;
mod fit_tables;
mod overview;
mod summary;

pub use campaign::{
    below_height_rule_table, depth_gradient_table, missing_table, refine_rounds_table,
    without_k_table,
};
pub use entry::{estimators_table, k_against_phi_table, points_table, rdf_table};
pub use fit_tables::{comparison_table, fits_table};
pub use overview::{overview_table, psi_crit_overview_table};
pub use summary::terminal_summary;

use super::aggregate::PsiPoint;
use super::fit_status::FitStatus;
use super::fits::Param;
use super::paper::{K_PLATEAU_PSI_MIN, LINEAR_PRINTED};
use super::{DomainReport, Report};
use granular_physics::geometry::ShapeKind;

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

    /// A header at `index`, before any row is added.
    fn insert_column(&mut self, index: usize, header: &str) {
        debug_assert!(self.rows.is_empty(), "columns go in before the rows");
        self.headers.insert(index, header.to_string());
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

/// "0.950 [0.804, 1.096]", "0.950" or "—".
fn with_interval(value: Option<f64>, ci: Option<[f64; 2]>) -> String {
    match (value, ci) {
        (Some(_), Some(_)) => format!("{} {}", num(value, 3), interval(ci, 3)),
        _ => num(value, 3),
    }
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
    let mut out = format!("## {}\n\n{}\n\n", entry_title(d), protocol_line(d));
    for (title, table) in entry_tables(d) {
        out.push_str(&format!("### {title}\n\n{}\n", table.to_markdown()));
    }
    out
}

/// "Protocol: pour fill, measured at equilibrium (6 runs); …": k depends
/// on how the packings were made.
pub fn protocol_line(d: &DomainReport) -> String {
    let parts: Vec<String> = d
        .protocols
        .iter()
        .map(|(p, n)| format!("{p} ({})", runs(*n)))
        .collect();
    format!(
        "Protocol: {}. k depends on the fill and the measured state, not only on Ψ (docs/physics.md, \"Protocol equivalence\").",
        parts.join("; ")
    )
}

/// An entry's titled tables, in order.
pub fn entry_tables(d: &DomainReport) -> Vec<(&'static str, Table)> {
    let mut tables = vec![("Per sphericity (mean over seeds)", points_table(d))];
    if d.protocols.len() > 1 {
        tables.push((
            "k against φ (the entry holds more than one protocol; its fits pool them)",
            k_against_phi_table(d),
        ));
    }
    tables.extend([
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
    ]);
    tables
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
    if !r.below_height_rule.is_empty() {
        out.push((
            format!(
                "Runs below the height rule ({}): the compressed packing is less than two widths high (paper Sec. II B); their k is that of a shallower packing",
                r.below_height_rule.len()
            ),
            below_height_rule_table(r),
        ));
    }
    if !r.refine_rounds.is_empty() {
        out.push((
            format!(
                "Refinement rounds ({}): runs added by campaign refine, and Ψ_crit refitted after each",
                r.refine_rounds.len()
            ),
            refine_rounds_table(r),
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

/// The summary tables the report opens with (none before the first
/// result).
pub fn overview_tables(r: &Report) -> Vec<(String, Table)> {
    if r.domains.is_empty() {
        return Vec::new();
    }
    vec![
        ("Summary: k(Ψ) against the paper".into(), overview_table(r)),
        (
            "Summary: Ψ_crit and the fit drawn".into(),
            psi_crit_overview_table(r),
        ),
    ]
}
