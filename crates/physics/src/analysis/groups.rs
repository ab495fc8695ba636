//! The parts of an [`super::Analysis`] as `result.json` (schema 2) holds
//! them: one group per counting of `P(f)` (element contacts, particle
//! pairs, the two halves of the packing's height), the stress, the radial
//! distribution function and the structure. Every quantity that can be
//! missing is a [`Measured`] (a value or its reason); all numbers are
//! dimensionless unless a unit is given.

use serde::{Deserialize, Serialize};

use super::eq2::Eq2Fit;
use super::fit::{Mueth, ShapeType, TailFit};
use super::forces::Histogram;
use super::measured::{Finite, Measured};
use super::rdf_curve::Rdf;

/// A tail exponent with its uncertainty: k of `P(f) = A e^{−k f}` for
/// `f > f_min` (paper Eq. 2).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct TailK {
    /// Decay exponent k [-].
    pub k: f64,
    /// 95 % confidence interval of k, `k ± t_{0.975, n−2} · stderr` [-].
    pub ci95: [f64; 2],
    /// Standard error of k [-]; missing in results converted from schema
    /// 1 where that schema did not keep it (the halves, the windows,
    /// `k_eq2`).
    pub stderr: Measured<f64>,
}

impl From<&TailFit> for TailK {
    fn from(t: &TailFit) -> TailK {
        TailK {
            k: t.k,
            ci95: t.ci95,
            stderr: Measured::from_result(Ok(t.stderr)),
        }
    }
}

impl From<&Eq2Fit> for TailK {
    fn from(t: &Eq2Fit) -> TailK {
        TailK {
            k: t.k,
            ci95: t.ci95,
            stderr: Measured::from_result(Ok(t.stderr)),
        }
    }
}

impl Finite for TailK {
    fn is_finite(&self) -> bool {
        self.k.is_finite() && self.ci95.is_finite() && self.stderr.is_finite()
    }
}

impl Finite for Mueth {
    fn is_finite(&self) -> bool {
        [
            self.a,
            self.b,
            self.beta,
            self.a_se,
            self.b_se,
            self.beta_se,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

impl Finite for ShapeType {
    fn is_finite(&self) -> bool {
        true
    }
}

impl Finite for Histogram {
    fn is_finite(&self) -> bool {
        self.bin_centres.is_finite() && self.densities.is_finite() && self.bin_width.is_finite()
    }
}

impl Finite for Rdf {
    fn is_finite(&self) -> bool {
        self.r_over_l.is_finite() && self.g.is_finite() && self.g_sd.is_finite()
    }
}

/// One counting of the normal forces: `P(f)` with `f = F_n/⟨F_n⟩` (50 bins
/// of 0.2 on [0, 10], probability density; docs/spec.md §6) and what is
/// fitted to it.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ForceStatistics {
    /// Forces counted (contacts or pairs with `F_n > 0`).
    pub n: usize,
    /// `P(f)`; missing when no force could be normalised.
    pub hist: Measured<Histogram>,
    /// Tail exponent of Eq. 2 by weighted least squares ([`super::fit`]).
    pub tail: Measured<TailK>,
    /// Unbinned maximum-likelihood k of the exponential truncated to
    /// [1, 10] [-].
    pub k_mle: Measured<f64>,
    /// Fit of the Mueth form, paper Eq. 1.
    pub mueth: Measured<Mueth>,
    /// Shape of `P(f)` (paper Fig. 1): "A" or "B".
    pub shape_type: Measured<ShapeType>,
    /// Largest `f` [-].
    pub f_max: Measured<f64>,
}

impl ForceStatistics {
    /// A counting of nothing: every quantity missing for `reason`.
    pub fn missing(reason: &str) -> ForceStatistics {
        ForceStatistics {
            n: 0,
            hist: Measured::missing(reason),
            tail: Measured::missing(reason),
            k_mle: Measured::missing(reason),
            mueth: Measured::missing(reason),
            shape_type: Measured::missing(reason),
            f_max: Measured::missing(reason),
        }
    }

    /// k, if measured [-].
    pub fn k(&self) -> Option<f64> {
        self.tail.value().map(|t| t.k)
    }

    /// The 95 % interval of k, if measured [-].
    pub fn k_ci95(&self) -> Option<[f64; 2]> {
        self.tail.value().map(|t| t.ci95)
    }

    /// The standard error of k, if measured and kept [-].
    pub fn k_stderr(&self) -> Option<f64> {
        self.tail.value().and_then(|t| t.stderr.get())
    }
}

/// k over one fit window `f > f_min`: how much the window moves it.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct WindowK {
    /// The window is `f > f_min` [-].
    pub f_min: f64,
    pub tail: Measured<TailK>,
}

/// `P(f)` over the particle–particle element contacts with `F_n > 0`: the
/// paper's P(f).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ElementContacts {
    pub forces: ForceStatistics,
    /// k as a reader of the paper fits Eq. 2: unweighted least squares of
    /// `A e^{−k f}` to the densities of the bins with `f > 1`
    /// ([`super::eq2`]).
    pub k_eq2: Measured<TailK>,
    /// k over the bins with `f > f_min` for each of
    /// [`super::K_WINDOW_STARTS`].
    pub k_window: Vec<WindowK>,
}

/// `P(f)` per particle pair: `f_pair` is the magnitude of the vector sum of
/// the pair's element normal forces ([`super::pairs`]; docs/physics.md,
/// "Contacts per particle pair").
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ParticlePairs {
    pub forces: ForceStatistics,
    /// Element contacts per touching pair, mean [-].
    pub elements_per_pair_mean: Measured<f64>,
    /// Element contacts per touching pair, largest (0 without a pair).
    pub elements_per_pair_max: usize,
}

/// The element contacts above and below the packing's mid-height (midway
/// between the lowest and highest particle centre, along `−gravity`),
/// each normalised by its own mean: two halves whose k differ beyond
/// their intervals show a depth gradient in P(f).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct DepthHalves {
    pub upper: ForceStatistics,
    pub lower: ForceStatistics,
}

impl DepthHalves {
    /// Whether both halves' k are measured and their 95 % intervals do
    /// not overlap.
    pub fn has_gradient(&self) -> bool {
        match (self.upper.k_ci95(), self.lower.k_ci95()) {
            (Some([ulo, uhi]), Some([llo, lhi])) => uhi < llo || lhi < ulo,
            _ => false,
        }
    }
}

/// Particle stresses (paper Eq. 8) and their distribution.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Stress {
    /// `P(i)`, `i = I_1/⟨I_1⟩` over all particles, the bins of `P(f)`.
    pub pi_hist: Measured<Histogram>,
    /// Largest `i` [-].
    pub i_max: Measured<f64>,
}

/// One peak of the smoothed `G` ([`super::rdf_peaks`]).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct PeakPosition {
    /// Position `r/L` [-].
    pub r_over_l: f64,
    /// Its uncertainty, `r/L` [-] (missing in results of versions before
    /// it existed).
    pub sd_over_l: Measured<f64>,
}

impl Finite for PeakPosition {
    fn is_finite(&self) -> bool {
        self.r_over_l.is_finite() && self.sd_over_l.is_finite()
    }
}

/// The radial distribution function, paper Eqs. 9–10.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct RdfSummary {
    /// `G(r)` at `r/L` = 0.005, 0.015, …, 2.995; missing when no particle
    /// qualifies as a reference.
    pub curve: Measured<Rdf>,
    /// The first [`super::rdf_peaks::PEAKS_REPORTED`] peaks in order of
    /// `r`; those not found are missing with the reason.
    pub peaks: Vec<Measured<PeakPosition>>,
    /// Number of RDF reference particles, `N_10L` of Eq. 10.
    pub n_reference: usize,
}

impl RdfSummary {
    /// The positions of the peaks found, `r/L` [-].
    pub fn peaks_over_l(&self) -> Vec<f64> {
        self.peaks
            .iter()
            .filter_map(|p| p.value().map(|p| p.r_over_l))
            .collect()
    }

    /// The uncertainties of the peaks found that have one, `r/L` [-].
    pub fn peaks_sd_over_l(&self) -> Vec<f64> {
        self.peaks
            .iter()
            .filter_map(|p| p.value().and_then(|p| p.sd_over_l.get()))
            .collect()
    }
}

/// Structure of the packing ([`super::structure`]).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Structure {
    /// Packing fraction φ [-].
    pub packing_fraction: Measured<f64>,
    /// Mean number of distinct force-carrying particle neighbours Z [-].
    pub coordination_number: Measured<f64>,
    /// Fraction of particles with fewer than D + 1 force-carrying partners
    /// (walls included) [-].
    pub rattler_fraction: Measured<f64>,
}
