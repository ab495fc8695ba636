//! One force distribution and everything fitted to it: `P(f)` with
//! `f = F_n/⟨F_n⟩` (50 bins of 0.2 on [0, 10]), the tail exponent of Eq. 2
//! (weighted least squares and the unbinned maximum likelihood), the Mueth
//! form (Eq. 1) and the shape type. The analysis builds one for the
//! element contacts (the paper's P(f)), one for the particle pairs
//! ([`super::pairs`]) and one for each half of the packing's height.

use super::fit::{MleFit, Mueth, ShapeType, TailFit};
use super::forces::{Histogram, force_histogram, normalise_by_mean};
use super::{fit_mueth, shape_type, tail_exponent, tail_exponent_mle};

/// A force distribution; what could not be computed is `None` with its
/// reason in `notes`.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceDistribution {
    /// `P(f)`; every bin 0 when no force could be normalised.
    pub hist: Histogram,
    /// The normalised forces `f` [-].
    pub f: Vec<f64>,
    pub tail: Option<TailFit>,
    pub mle: Option<MleFit>,
    pub mueth: Option<Mueth>,
    pub shape_type: Option<ShapeType>,
    /// Largest `f` [-].
    pub f_max: Option<f64>,
    /// Why a quantity is missing, keyed by its name: `hist`, `k`, `k_mle`,
    /// `mueth`, `shape_type`, `f_max`.
    pub notes: Vec<(&'static str, String)>,
}

/// The distribution of the normal forces `forces` [N] (non-positive or
/// non-finite ones are the caller's to leave out). `what` names the
/// forces in the reason given when there are none ("particle–particle
/// contact", "particle pair").
pub fn force_distribution(forces: &[f64], what: &str) -> ForceDistribution {
    let mut notes = Vec::new();
    let f = match normalise_by_mean(forces) {
        Ok(f) => f,
        Err(e) => {
            let why = if forces.is_empty() {
                format!("no {what} carries force (Fn > 0)")
            } else {
                e
            };
            for key in ["hist", "k", "k_mle", "mueth", "shape_type", "f_max"] {
                notes.push((key, why.clone()));
            }
            Vec::new()
        }
    };
    let hist = force_histogram(&f);
    let mut d = ForceDistribution {
        hist,
        f_max: f.iter().copied().reduce(f64::max),
        f,
        tail: None,
        mle: None,
        mueth: None,
        shape_type: None,
        notes,
    };
    if d.f.is_empty() {
        return d;
    }
    match tail_exponent(&d.hist) {
        Ok(t) => d.tail = Some(t),
        Err(e) => d.notes.push(("k", e)),
    }
    match tail_exponent_mle(&d.f) {
        Ok(m) => d.mle = Some(m),
        Err(e) => d.notes.push(("k_mle", e)),
    }
    match fit_mueth(&d.hist) {
        Ok(m) => d.mueth = Some(m),
        Err(e) => d.notes.push(("mueth", e)),
    }
    match shape_type(&d.hist) {
        Ok(s) => d.shape_type = Some(s),
        Err(e) => d.notes.push(("shape_type", e)),
    }
    d
}
