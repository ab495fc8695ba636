//! Campaign-level tables: missing runs, runs without k, depth gradients,
//! runs below the height rule.

use super::*;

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
            m.domain.to_string(),
            m.shape.to_string(),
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

/// Runs whose compressed packing is less than two widths high.
pub fn below_height_rule_table(r: &Report) -> Table {
    let mut t = Table::new(&["domain", "shape", "Ψ", "seed", "N", "height / width"]);
    for s in &r.below_height_rule {
        t.row(vec![
            s.domain.to_string(),
            s.shape.to_string(),
            format!("{:.3}", s.psi),
            s.seed.to_string(),
            s.n_particles.to_string(),
            format!("{:.2}", s.height_over_width),
        ]);
    }
    t
}

/// `campaign refine` rounds: what each added, and Ψ_crit before and after.
pub fn refine_rounds_table(r: &Report) -> Table {
    let mut t = Table::new(&[
        "round",
        "domain",
        "shape",
        "target",
        "runs (finished)",
        "Ψ added",
        "Ψ_crit before [95 % CI]",
        "Ψ_crit after [95 % CI]",
    ]);
    let crit = |v: Option<f64>, ci: Option<[f64; 2]>| match v {
        Some(v) => format!("{v:.3} {}", interval(ci, 3)),
        None => "not fitted".to_string(),
    };
    for s in &r.refine_rounds {
        t.row(vec![
            s.round.to_string(),
            s.domain.to_string(),
            s.shape.to_string(),
            s.target.clone(),
            format!("{} ({})", s.runs, s.finished),
            s.psi
                .iter()
                .map(|p| format!("{p:.3}"))
                .collect::<Vec<_>>()
                .join(", "),
            crit(s.psi_crit_before, s.ci95_before),
            match (&s.after_note, s.psi_crit_after) {
                (Some(why), None) => format!("not fitted: {why}"),
                _ => crit(s.psi_crit_after, s.ci95_after),
            },
        ]);
    }
    t
}
