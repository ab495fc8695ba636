//! The short plain-text summary for the terminal.

use super::entry::type_cell;
use super::*;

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
pub(super) fn summary_fits(d: &DomainReport) -> String {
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
