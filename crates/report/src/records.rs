//! One finished run as the report uses it: a projection of its typed
//! [`RunResult`]. Analysis fields that a run could not compute are `None`
//! (with the reason in `notes`), never NaN.

use std::collections::BTreeMap;

use granular_physics::analysis::fit::{Mueth, ShapeType};
use granular_physics::analysis::forces::Histogram;
use granular_physics::geometry::{Domain, ShapeKind};
use granular_physics::run::result::RunResult;
use granular_queue::store::StoredResult;

/// The fields of one run's result that the report uses.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// Run key of the queue.
    pub key: String,
    pub domain: Domain,
    pub shape: ShapeKind,
    /// Sphericity Ψ as the campaign file gives it [-].
    pub psi: f64,
    pub seed: u64,
    /// Arm length over diameter L/d [-].
    pub aspect_ratio: f64,
    pub n_particles: usize,
    /// Packing fraction φ [-].
    pub packing_fraction: Option<f64>,
    /// Mean coordination number Z [-].
    pub coordination_number: Option<f64>,
    /// Tail exponent k of Eq. 2 [-].
    pub k: Option<f64>,
    pub k_ci95: Option<[f64; 2]>,
    pub k_stderr: Option<f64>,
    pub k_mle: Option<f64>,
    pub mueth: Option<Mueth>,
    pub shape_type: Option<ShapeType>,
    /// k as a reader fits Eq. 2 (`analysis::eq2`) [-].
    pub k_eq2: Option<f64>,
    /// k over the windows f > 1, 1.5, 2: `(f_min, k)` [-].
    pub k_window: Vec<(f64, Option<f64>)>,
    /// k of the particle pairs' P(f), its interval and error [-].
    pub k_pairs: Option<f64>,
    pub k_pairs_ci95: Option<[f64; 2]>,
    pub k_pairs_stderr: Option<f64>,
    /// Force-carrying particle pairs, and element contacts per pair.
    pub n_pair_contacts: usize,
    pub elements_per_pair_mean: Option<f64>,
    /// k of the upper and lower halves of the packing [-].
    pub k_upper: Option<f64>,
    pub k_upper_ci95: Option<[f64; 2]>,
    pub k_lower: Option<f64>,
    pub k_lower_ci95: Option<[f64; 2]>,
    /// How the packing was made and measured: `fill = pour`, `measured
    /// at equilibrium` (k depends on it: docs/physics.md, "Protocol
    /// equivalence").
    pub protocol: String,
    /// Total particle weight over the target force (`None` in results
    /// before it was recorded) [-].
    pub weight_over_load: Option<f64>,
    /// `None` when no contact carried force (an empty histogram).
    pub pf_hist: Option<Histogram>,
    pub pf_pairs_hist: Option<Histogram>,
    pub pi_hist: Option<Histogram>,
    /// `(r/L, G)` pairs; `None` when the run had no RDF reference particle.
    pub rdf: Option<(Vec<f64>, Vec<f64>)>,
    /// RDF reference particles (weights of the seed average).
    pub n_rdf_reference: usize,
    /// First peaks of G and their uncertainties, `r/L` [-].
    pub rdf_peaks_over_l: Vec<f64>,
    pub rdf_peaks_sd_over_l: Vec<f64>,
    /// Largest f and i [-].
    pub f_max: Option<f64>,
    pub i_max: Option<f64>,
    /// Force on the top wall at the measurement [N].
    pub top_wall_force_n: f64,
    pub height_over_width: f64,
    /// Largest overlap over d_p [-].
    pub max_overlap_over_d: f64,
    /// Wall-clock time of the run over all its attempts [s].
    pub wall_time_s: f64,
    /// Why analysis fields are null, keyed by field name.
    pub notes: BTreeMap<String, String>,
}

/// A finite value, else `None` (older results may hold NaN-free nulls
/// only, but a hand-edited file must not bring NaN into the report).
fn finite(x: Option<f64>) -> Option<f64> {
    x.filter(|v| v.is_finite())
}

fn finite_interval(c: Option<[f64; 2]>) -> Option<[f64; 2]> {
    c.filter(|c| c.iter().all(|v| v.is_finite()))
}

fn non_empty(h: &Histogram) -> Option<Histogram> {
    (h.counts.iter().any(|&c| c > 0) && h.bin_width > 0.0).then(|| h.clone())
}

impl RunRecord {
    /// Whether the upper and lower halves' k differ beyond their 95 %
    /// intervals (a depth gradient in P(f)).
    pub fn has_depth_gradient(&self) -> bool {
        match (self.k_upper_ci95, self.k_lower_ci95) {
            (Some([ulo, uhi]), Some([llo, lhi])) => uhi < llo || lhi < ulo,
            _ => false,
        }
    }

    /// The record of run `key`'s result.
    pub fn of(key: &str, r: &RunResult) -> RunRecord {
        let a = &r.analysis;
        let rdf = (!a.rdf.r_over_l.is_empty() && a.rdf.r_over_l.len() == a.rdf.g.len())
            .then(|| (a.rdf.r_over_l.clone(), a.rdf.g.clone()));
        RunRecord {
            key: key.to_string(),
            domain: r.domain,
            shape: r.shape,
            // Ψ as the campaign file gives it (the spec's), not the
            // particle template's recomputed Ψ, which carries float noise
            // (0.9600000000000116 for 0.96) and would defeat `psi == 0.96`.
            psi: r.spec.psi,
            seed: r.seed,
            aspect_ratio: r.aspect_ratio,
            n_particles: r.n_particles,
            packing_fraction: finite(a.packing_fraction),
            coordination_number: finite(a.coordination_number),
            k: finite(a.k),
            k_ci95: finite_interval(a.k_ci95),
            k_stderr: finite(a.k_stderr).filter(|s| *s > 0.0),
            k_mle: finite(a.k_mle),
            mueth: a.mueth,
            shape_type: a.shape_type,
            k_eq2: finite(a.k_eq2),
            k_window: a.k_window.iter().map(|w| (w.f_min, finite(w.k))).collect(),
            k_pairs: finite(a.k_pairs),
            k_pairs_ci95: finite_interval(a.k_pairs_ci95),
            k_pairs_stderr: finite(a.k_pairs_stderr).filter(|s| *s > 0.0),
            n_pair_contacts: a.n_pair_contacts,
            elements_per_pair_mean: finite(a.elements_per_pair_mean),
            k_upper: finite(a.k_upper),
            k_upper_ci95: finite_interval(a.k_upper_ci95),
            k_lower: finite(a.k_lower),
            k_lower_ci95: finite_interval(a.k_lower_ci95),
            weight_over_load: (r.weight_over_load > 0.0).then_some(r.weight_over_load),
            protocol: format!(
                "{} fill, measured at {}",
                r.fill.name(),
                r.measure_state.name()
            ),
            pf_hist: non_empty(&a.pf_hist),
            pf_pairs_hist: a.pf_pairs_hist.as_ref().and_then(non_empty),
            pi_hist: non_empty(&a.pi_hist),
            rdf,
            n_rdf_reference: a.n_rdf_reference,
            rdf_peaks_over_l: a.rdf_peaks_over_l.clone(),
            rdf_peaks_sd_over_l: a.rdf_peaks_sd_over_l.clone(),
            f_max: finite(a.f_max),
            i_max: finite(a.i_max),
            top_wall_force_n: r.top_wall_force_n,
            height_over_width: r.height_over_width,
            max_overlap_over_d: r.max_overlap_over_d,
            wall_time_s: r.wall_time_s,
            notes: a.notes.clone(),
        }
    }
}

/// Records of all readable results, and one line per stored result that
/// could not be read (its run key and why).
pub fn read_records(results: &[StoredResult]) -> (Vec<RunRecord>, Vec<String>) {
    let mut records = Vec::new();
    let mut skipped = Vec::new();
    for stored in results {
        match &stored.result {
            Ok(r) => records.push(RunRecord::of(&stored.run_key, r)),
            Err(why) => skipped.push(format!("run {}: {why}", stored.run_key)),
        }
    }
    (records, skipped)
}

/// Paper order of the domains.
pub fn domain_rank(domain: Domain) -> usize {
    Domain::ALL
        .iter()
        .position(|d| *d == domain)
        .unwrap_or(usize::MAX)
}

/// Crosses, stars, spheres.
pub fn shape_rank(shape: ShapeKind) -> usize {
    match shape {
        ShapeKind::Cross => 0,
        ShapeKind::Star => 1,
        ShapeKind::Sphere => 2,
    }
}
