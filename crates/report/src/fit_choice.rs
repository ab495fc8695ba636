//! Which of an entry's k(Ψ) fits the data support best, for the figure
//! and the summary table: among the fits the report kept (each passed its
//! own checks in `fit_status`), the lowest small-sample Akaike criterion.

use super::DomainReport;

/// The fit drawn for an entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ChosenFit {
    Linear,
    PaperForm,
    Breakpoint,
}

impl ChosenFit {
    pub fn label(self) -> &'static str {
        match self {
            ChosenFit::Linear => "linear fit",
            ChosenFit::PaperForm => "−A(1 − Ψ)^B + C fit",
            ChosenFit::Breakpoint => "breakpoint fit",
        }
    }
}

/// Small-sample Akaike criterion of a least-squares fit with `p`
/// parameters, `n` points and root-mean-square residual `rms`:
/// `n ln(RSS/n) + 2p + 2p(p + 1)/(n − p − 1)`; `None` when `n ≤ p + 1`.
fn aicc(n: usize, p: usize, rms: f64) -> Option<f64> {
    if n <= p + 1 || !rms.is_finite() {
        return None;
    }
    let (n, p) = (n as f64, p as f64);
    let rss_over_n = (rms * rms).max(1e-300);
    Some(n * rss_over_n.ln() + 2.0 * p + 2.0 * p * (p + 1.0) / (n - p - 1.0))
}

/// The fit the data support best: of the fits the report kept (each one
/// passed its own checks, `fit_status`), the one with the lowest AICc
/// (the breakpoint fit counts Ψ_crit as a third parameter).
pub fn chosen_fit(d: &DomainReport) -> Option<ChosenFit> {
    let mut candidates: Vec<(ChosenFit, f64)> = Vec::new();
    if let Some(f) = &d.linear_fit {
        candidates.extend(aicc(f.n_points, 2, f.rms_residual).map(|a| (ChosenFit::Linear, a)));
    }
    if let Some(f) = &d.paper_form_fit {
        candidates.extend(aicc(f.n_points, 3, f.rms_residual).map(|a| (ChosenFit::PaperForm, a)));
    }
    if let Some(f) = &d.psi_crit.fit {
        candidates.extend(aicc(f.n_points, 3, f.rms_residual).map(|a| (ChosenFit::Breakpoint, a)));
    }
    candidates
        .into_iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(f, _)| f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aicc_prefers_the_simpler_fit_at_equal_residuals() {
        let two = aicc(12, 2, 0.05).unwrap();
        let three = aicc(12, 3, 0.05).unwrap();
        assert!(two < three);
        // A clearly better residual wins despite the extra parameter.
        assert!(aicc(12, 3, 0.02).unwrap() < two);
        assert!(aicc(3, 2, 0.05).is_none());
    }
}
