//! The radial distribution function as a curve, `G(r)` at the bin
//! centres with its counting error: what [`super::rdf`] measures and
//! [`super::rdf_peaks`] reads, in a module of its own so that neither of
//! the two imports the other.

use serde::{Deserialize, Serialize};

/// `G(r)` at the bin centres.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
pub struct Rdf {
    /// Bin centres `r/L` [-].
    pub r_over_l: Vec<f64>,
    /// `G` [-].
    pub g: Vec<f64>,
    /// Counting error of `G`, `sqrt(max(n, 1)) / (shell · N_ref · ρ_N)`
    /// with `n` the bin's pair count (Poisson; pairs are not independent,
    /// so it is a lower bound) [-]. Empty in results before it existed
    /// (and then not written).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub g_sd: Vec<f64>,
}
