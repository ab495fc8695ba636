//! Whether a fit across Ψ says something (docs/physics.md, "Honest fits").
//!
//! - **not-fitted**: fewer distinct Ψ than the fit's parameters + 2 (a fit
//!   with no more data than parameters only interpolates), or no run with k;
//! - **not-determined**: fitted, but a parameter's standard error exceeds
//!   its magnitude (or cannot be computed), or — for Ψ_crit — the
//!   breakpoint has fewer than [`MIN_GROUPS_EACH_SIDE`] Ψ groups on either
//!   side (a break at the edge of the data is no transition the data show),
//!   or k does not decrease below it;
//! - **ok** otherwise.
//!
//! A fit that is not ok is reported by its status and reason only: no
//! number in the tables, no curve or marker in the figures.

use serde::Serialize;

use super::fits::{BreakpointFit, LinearFit, PSI_TOLERANCE, PaperFormFit, Param};

/// Ψ groups Ψ_crit needs below and at-or-above it.
pub const MIN_GROUPS_EACH_SIDE: usize = 2;

/// What became of a fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FitState {
    Ok,
    NotFitted,
    NotDetermined,
}

/// A fit's state and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitStatus {
    pub status: FitState,
    pub reason: Option<String>,
}

impl FitStatus {
    pub fn ok() -> FitStatus {
        FitStatus {
            status: FitState::Ok,
            reason: None,
        }
    }

    pub fn not_fitted(why: impl Into<String>) -> FitStatus {
        FitStatus {
            status: FitState::NotFitted,
            reason: Some(why.into()),
        }
    }

    pub fn not_determined(why: impl Into<String>) -> FitStatus {
        FitStatus {
            status: FitState::NotDetermined,
            reason: Some(why.into()),
        }
    }

    pub fn is_ok(&self) -> bool {
        self.status == FitState::Ok
    }

    /// "not fitted: …" or "not determined: …" for a table cell.
    pub fn describe(&self) -> String {
        let what = match self.status {
            FitState::Ok => "ok",
            FitState::NotFitted => "not fitted",
            FitState::NotDetermined => "not determined",
        };
        match &self.reason {
            Some(why) => format!("{what}: {why}"),
            None => what.to_string(),
        }
    }
}

/// The first of `params` whose standard error is missing or exceeds its
/// magnitude, as a reason.
fn undetermined(params: &[(&str, &Param)]) -> Option<String> {
    params.iter().find_map(|(name, p)| match p.se {
        None => Some(format!(
            "{name} = {:.3} has no standard error (singular covariance)",
            p.value
        )),
        Some(se) if se > p.value.abs() => Some(format!(
            "{name} = {:.3} ± {se:.3}: the error exceeds the value",
            p.value
        )),
        _ => None,
    })
}

pub fn linear_status(fit: &LinearFit) -> FitStatus {
    undetermined(&[("a", &fit.a), ("b", &fit.b)])
        .map_or_else(FitStatus::ok, FitStatus::not_determined)
}

pub fn paper_form_status(fit: &PaperFormFit) -> FitStatus {
    undetermined(&[("A", &fit.a), ("B", &fit.b), ("C", &fit.c)])
        .map_or_else(FitStatus::ok, FitStatus::not_determined)
}

/// Ψ_crit's status given the distinct Ψ of the data.
pub fn breakpoint_status(fit: &BreakpointFit, psis: &[f64]) -> FitStatus {
    let below = psis
        .iter()
        .filter(|&&p| p < fit.psi_crit - PSI_TOLERANCE)
        .count();
    let above = psis.len() - below;
    if below < MIN_GROUPS_EACH_SIDE || above < MIN_GROUPS_EACH_SIDE {
        return FitStatus::not_determined(format!(
            "Ψ_crit = {:.3} has {below} Ψ group(s) below and {above} at or above it (need {MIN_GROUPS_EACH_SIDE} on each side): a break at the edge of the data",
            fit.psi_crit
        ));
    }
    if fit.slope.value <= 0.0 {
        return FitStatus::not_determined(
            "k does not decrease below the breakpoint (slope ≤ 0): no transition",
        );
    }
    undetermined(&[("slope s", &fit.slope)]).map_or_else(FitStatus::ok, FitStatus::not_determined)
}
