//! The report's files: `report.md`, a self-contained `report.html` (SVG
//! figures inline), `summary.json`, tidy `runs.csv`, `pf.csv`, `pi.csv`,
//! `rdf.csv` (one observation per row; a null value is an empty field),
//! and the figures as PNG and SVG.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::Report;
use super::figures::{FigureFile, write_figures};
use super::records::{RunRecord, read_records};
use super::tables::{campaign_tables, counts_line, entry_tables, entry_title, html_escape};
use granular_physics::analysis::forces::Histogram;
use granular_queue::store::StoredResult;

/// Paths of everything [`write_report`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportFiles {
    pub markdown: PathBuf,
    pub html: PathBuf,
    pub summary_json: PathBuf,
    pub runs_csv: PathBuf,
    pub pf_csv: PathBuf,
    pub pi_csv: PathBuf,
    pub rdf_csv: PathBuf,
    /// PNG and SVG of every figure.
    pub figures: Vec<PathBuf>,
}

/// A CSV field: quoted when it holds a comma, quote or line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A number field (shortest round-trip form), empty when null.
fn csv_num(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| v.to_string())
}

fn csv_line(fields: &[String]) -> String {
    let f: Vec<String> = fields.iter().map(|s| csv_field(s)).collect();
    format!("{}\n", f.join(","))
}

/// The identifying columns of a run: domain, shape, psi, seed.
fn id_fields(r: &RunRecord) -> Vec<String> {
    vec![
        r.domain.to_string(),
        r.shape.name().to_string(),
        r.psi.to_string(),
        r.seed.to_string(),
    ]
}

/// The identifying columns of a run as the start of a CSV line, with the
/// comma after them: written once per run, not once per bin (10,000 runs
/// write 800,000 histogram lines).
fn id_prefix(r: &RunRecord) -> String {
    let mut line = csv_line(&id_fields(r));
    line.pop();
    line.push(',');
    line
}

/// `runs.csv`: one row per finished run.
pub fn runs_csv(records: &[RunRecord]) -> String {
    let header = [
        "domain",
        "shape",
        "psi",
        "seed",
        "run_key",
        "aspect_ratio",
        "n_particles",
        "packing_fraction",
        "coordination_number",
        "k",
        "k_ci95_lo",
        "k_ci95_hi",
        "k_stderr",
        "k_mle",
        "mueth_a",
        "mueth_b",
        "mueth_beta",
        "shape_type",
        "k_eq2",
        "k_f_gt_1_5",
        "k_f_gt_2",
        "k_pairs",
        "k_pairs_ci95_lo",
        "k_pairs_ci95_hi",
        "n_pair_contacts",
        "elements_per_pair_mean",
        "k_upper",
        "k_upper_ci95_lo",
        "k_upper_ci95_hi",
        "k_lower",
        "k_lower_ci95_lo",
        "k_lower_ci95_hi",
        "weight_over_load",
        "f_max",
        "i_max",
        "rdf_peak1_over_l",
        "rdf_peak2_over_l",
        "rdf_peak3_over_l",
        "top_wall_force_n",
        "height_over_width",
        "max_overlap_over_d",
        "wall_time_s",
    ];
    let mut out = format!("{}\n", header.join(","));
    for r in records {
        let mut row = id_fields(r);
        let peak = |i: usize| csv_num(r.rdf_peaks_over_l().get(i).copied());
        let window = |f_min: f64| {
            r.k_window()
                .iter()
                .find(|(f, _)| *f == f_min)
                .and_then(|(_, k)| *k)
        };
        row.extend([
            r.key.clone(),
            csv_num(Some(r.aspect_ratio)),
            r.n_particles.to_string(),
            csv_num(r.packing_fraction()),
            csv_num(r.coordination_number()),
            csv_num(r.k()),
            csv_num(r.k_ci95().map(|c| c[0])),
            csv_num(r.k_ci95().map(|c| c[1])),
            csv_num(r.k_stderr()),
            csv_num(r.k_mle()),
            csv_num(r.mueth().map(|m| m.a)),
            csv_num(r.mueth().map(|m| m.b)),
            csv_num(r.mueth().map(|m| m.beta)),
            r.shape_type().map_or("", |t| t.name()).to_string(),
            csv_num(r.k_eq2()),
            csv_num(window(1.5)),
            csv_num(window(2.0)),
            csv_num(r.k_pairs()),
            csv_num(r.k_pairs_ci95().map(|c| c[0])),
            csv_num(r.k_pairs_ci95().map(|c| c[1])),
            r.n_pair_contacts().to_string(),
            csv_num(r.elements_per_pair_mean()),
            csv_num(r.k_upper()),
            csv_num(r.k_upper_ci95().map(|c| c[0])),
            csv_num(r.k_upper_ci95().map(|c| c[1])),
            csv_num(r.k_lower()),
            csv_num(r.k_lower_ci95().map(|c| c[0])),
            csv_num(r.k_lower_ci95().map(|c| c[1])),
            csv_num(r.weight_over_load),
            csv_num(r.f_max()),
            csv_num(r.i_max()),
            peak(0),
            peak(1),
            peak(2),
            csv_num(Some(r.top_wall_force_n)),
            csv_num(Some(r.height_over_width)),
            csv_num(Some(r.max_overlap_over_d)),
            csv_num(Some(r.wall_time_s)),
        ]);
        out.push_str(&csv_line(&row));
    }
    out
}

/// `pf.csv` / `pi.csv`: one row per (run, bin), `x` named `variable`.
pub fn histogram_csv(
    records: &[RunRecord],
    variable: &str,
    pick: impl Fn(&RunRecord) -> Option<&Histogram>,
) -> String {
    let mut out = format!("domain,shape,psi,seed,{variable},density,count\n");
    for r in records {
        let Some(h) = pick(r) else { continue };
        let id = id_prefix(r);
        for ((x, d), c) in h.bin_centres.iter().zip(&h.densities).zip(&h.counts) {
            // Numbers need no quoting.
            let _ = writeln!(out, "{id}{x},{d},{c}");
        }
    }
    out
}

/// `rdf.csv`: one row per (run, r bin).
pub fn rdf_csv(records: &[RunRecord]) -> String {
    let mut out = String::from("domain,shape,psi,seed,r_over_l,g\n");
    for r in records {
        let Some((rs, gs)) = r.rdf() else { continue };
        let id = id_prefix(r);
        for (x, g) in rs.iter().zip(gs) {
            let _ = writeln!(out, "{id}{x},{g}");
        }
    }
    out
}

/// What the report says about its method, once.
const METHOD: &str = "Each point aggregates the finished runs (seeds) of one \
domain, shape and Ψ. k is the exponent of the exponential tail of P(f) \
(paper Eq. 2, weighted least squares per run) over the element contacts, \
one entry per touching arm pair, as the paper counts them (Sec. II C: a \
contact between two clusters is treated as contacts between their \
spherocylinders); this k is the one compared with the paper's. \"k pairs\" \
is the same estimator on one force per touching particle pair (the \
magnitude of the vector sum of its arm contacts' normal forces), the \
physical per-particle contact, shown beside it because two clusters \
often touch with several arm pairs at once (\"contacts/pair\"), which \
splits one force into parts. \"k mean ± sd\" is over \
seeds, \"k pooled\" the inverse-variance mean of the runs' k with their \
fit errors, its 95 % interval inflated by the Birge ratio when seeds \
scatter more than those errors. Fits across Ψ use one point per run, \
equally weighted; parameter errors are from the fit covariance, \
intervals Student-t. A fit needs its number of parameters + 2 distinct Ψ; \
one whose parameter error exceeds its value is \"not determined\" and shown \
without numbers. Ψ_crit is the breakpoint of a continuous hinge \
(constant above, linear below) fitted by least squares over a fine grid, \
with at least 2 Ψ groups on each side (else not determined); its 95 % \
interval is the profile likelihood's (the breakpoints whose SSE passes \
the F test of one parameter; 96 % coverage on 200 synthetic campaigns \
shaped like the paper's), a percentile bootstrap over the runs within \
each Ψ (88 % coverage there) beside it. The geometric Ψ_crit is the sphericity below which \
straight arm parts can touch (docs/physics.md); the paper's values are \
those of Conzelmann et al., Phys. Rev. E 102, 062902 (2020), Sec. III and Fig. 6a, as docs/spec.md §7 \
reads them (its printed 2D slope +0.18 has a sign typo).";

/// `report.md`: the tables, with the figures linked as PNG.
pub fn markdown(report: &Report, figures: &[FigureFile]) -> String {
    // The details (markdown_tables) open with the run counts.
    let mut out = format!("# Campaign report: {}\n\n", report.campaign);
    for (title, table) in super::tables::overview_tables(report) {
        out.push_str(&format!("## {title}\n\n{}\n", table.to_markdown()));
    }
    out.push_str("## Figures\n\n");
    for f in figures {
        let file = f
            .png
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned());
        out.push_str(&format!("![{}]({file})\n\n*{}*\n\n", f.title, f.caption));
    }
    out.push_str(&format!("## Method\n\n{METHOD}\n\n"));
    out.push_str(&super::tables::markdown_tables(report));
    out
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1100px;margin:2em auto;\
padding:0 1em;color:#222}table{border-collapse:collapse;margin:0.5em 0 1.5em}\
th,td{border:1px solid #bbb;padding:3px 7px;text-align:left;font-size:0.9em}\
th{background:#eee}figure{margin:1em 0 2em}figcaption{font-size:0.9em;color:#444}\
svg{max-width:100%;height:auto}";

/// The SVG document without an XML declaration, for inlining.
fn inline_svg(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

/// `report.html`: self-contained, figures as inline SVG.
pub fn html(report: &Report, figures: &[FigureFile]) -> String {
    let title = format!("Campaign report: {}", html_escape(&report.campaign));
    let mut out = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{title}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{title}</h1>\n<p>{}</p>\n",
        html_escape(&counts_line(report))
    );
    for (t, table) in super::tables::overview_tables(report) {
        let _ = write!(out, "<h2>{}</h2>\n{}", html_escape(&t), table.to_html());
    }
    out.push_str("<h2>Figures</h2>\n");
    for f in figures {
        let _ = write!(
            out,
            "<figure id=\"{}\">\n{}\n<figcaption><b>{}.</b> {}</figcaption>\n</figure>\n",
            html_escape(&f.name),
            inline_svg(&f.svg_text),
            html_escape(&f.title),
            html_escape(&f.caption)
        );
    }
    let _ = writeln!(out, "<h2>Method</h2>\n<p>{}</p>", html_escape(METHOD));
    for d in &report.domains {
        let _ = writeln!(
            out,
            "<h2>{}</h2>\n<p>{}</p>",
            html_escape(&entry_title(d)),
            html_escape(&super::tables::protocol_line(d))
        );
        for (t, table) in entry_tables(d) {
            let _ = write!(out, "<h3>{}</h3>\n{}", html_escape(t), table.to_html());
        }
    }
    if report.domains.is_empty() {
        out.push_str("<p>No finished run yet.</p>\n");
    }
    for (t, table) in campaign_tables(report) {
        let _ = write!(out, "<h2>{}</h2>\n{}", html_escape(&t), table.to_html());
    }
    out.push_str("</body>\n</html>\n");
    out
}

/// Write every file of the report into `out_dir` (created if needed).
/// `results` are the same results [`super::build_report`] was given; the
/// CSV files list each run from them.
pub fn write_report(
    report: &Report,
    results: &[StoredResult],
    out_dir: &Path,
) -> std::io::Result<ReportFiles> {
    write_report_with_packing(report, results, out_dir, None)
}

/// [`write_report`], plus paper Fig. 4b when a 2D packing with its stress
/// invariants is given.
pub fn write_report_with_packing(
    report: &Report,
    results: &[StoredResult],
    out_dir: &Path,
    stress: Option<&super::figures::StressSnapshot>,
) -> std::io::Result<ReportFiles> {
    std::fs::create_dir_all(out_dir)?;
    let (records, _) = read_records(results);
    let figures = write_figures(report, out_dir, stress).map_err(std::io::Error::other)?;
    let write = |name: &str, text: &str| -> std::io::Result<PathBuf> {
        let path = out_dir.join(name);
        std::fs::write(&path, text)?;
        Ok(path)
    };
    let summary = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
    Ok(ReportFiles {
        markdown: write("report.md", &markdown(report, &figures))?,
        html: write("report.html", &html(report, &figures))?,
        summary_json: write("summary.json", &summary)?,
        runs_csv: write("runs.csv", &runs_csv(&records))?,
        pf_csv: write("pf.csv", &histogram_csv(&records, "f", |r| r.pf_hist()))?,
        pi_csv: write("pi.csv", &histogram_csv(&records, "i", |r| r.pi_hist()))?,
        rdf_csv: write("rdf.csv", &rdf_csv(&records))?,
        figures: figures
            .iter()
            .flat_map(|f| [f.png.clone(), f.svg.clone()])
            .collect(),
    })
}
