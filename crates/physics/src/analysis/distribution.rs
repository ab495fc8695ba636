//! One force distribution and everything fitted to it: `P(f)` with
//! `f = F_n/⟨F_n⟩` (50 bins of 0.2 on [0, 10]), the tail exponent of Eq. 2
//! (weighted least squares and the unbinned maximum likelihood), the Mueth
//! form (Eq. 1) and the shape type. The analysis builds one for the
//! element contacts (the paper's P(f)), one for the particle pairs
//! ([`super::pairs`]) and one for each half of the packing's height.

use super::forces::{Histogram, force_histogram, normalise_by_mean};
use super::groups::{ForceStatistics, TailK};
use super::measured::Measured;
use super::{fit_mueth, shape_type, tail_exponent, tail_exponent_mle};

/// A force distribution: its statistics as `result.json` holds them, and
/// what later steps of the analysis read from it.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceDistribution {
    pub stats: ForceStatistics,
    /// `P(f)`; every bin 0 when no force could be normalised (then
    /// `stats.hist` is missing).
    pub hist: Histogram,
    /// The normalised forces `f` [-].
    pub f: Vec<f64>,
}

/// The distribution of the normal forces `forces` [N] (non-positive or
/// non-finite ones are the caller's to leave out). `what` names the
/// forces in the reason given when there are none ("particle–particle
/// contact", "particle pair").
pub fn force_distribution(forces: &[f64], what: &str) -> ForceDistribution {
    let f = match normalise_by_mean(forces) {
        Ok(f) => f,
        Err(e) => {
            let why = if forces.is_empty() {
                format!("no {what} carries force (Fn > 0)")
            } else {
                e
            };
            let mut stats = ForceStatistics::missing(&why);
            stats.n = forces.len();
            return ForceDistribution {
                stats,
                hist: force_histogram(&[]),
                f: Vec::new(),
            };
        }
    };
    let hist = force_histogram(&f);
    let stats = ForceStatistics {
        n: forces.len(),
        hist: Measured::from_result(Ok(hist.clone())),
        tail: Measured::from_result(tail_exponent(&hist).map(|t| TailK::from(&t))),
        k_mle: Measured::from_result(tail_exponent_mle(&f).map(|m| m.k)),
        mueth: Measured::from_result(fit_mueth(&hist)),
        shape_type: Measured::from_result(shape_type(&hist)),
        f_max: Measured::from_option(f.iter().copied().reduce(f64::max), || {
            format!("no {what} force")
        }),
    };
    ForceDistribution { stats, hist, f }
}
