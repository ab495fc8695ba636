//! One finished run as the report uses it: a projection of its typed
//! [`RunResult`] that carries the analysis groups whole (result.json
//! schema 2), with accessors for the quantities the report reads. A
//! quantity a run could not compute is `None` there (its reason stays in
//! the group), never NaN: a [`Measured`] value is finite by construction.

use granular_physics::analysis::fit::{Mueth, ShapeType};
use granular_physics::analysis::forces::Histogram;
use granular_physics::analysis::{
    DepthHalves, ElementContacts, Measured, ParticlePairs, RdfSummary, Stress, Structure, TailK,
};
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
    /// How the packing was made and measured: `fill = pour`, `measured
    /// at equilibrium` (k depends on it: docs/physics.md, "Protocol
    /// equivalence").
    pub protocol: String,
    /// Total particle weight over the target force (`None` in results
    /// before it was recorded) [-].
    pub weight_over_load: Option<f64>,
    /// Force on the top wall at the measurement [N].
    pub top_wall_force_n: f64,
    pub height_over_width: f64,
    /// Largest overlap over d_p [-].
    pub max_overlap_over_d: f64,
    /// Wall-clock time of the run over all its attempts [s].
    pub wall_time_s: f64,
    /// The paper's P(f) (element contacts), its fits, k_eq2, the windows.
    pub contacts: ElementContacts,
    /// P(f) per particle pair.
    pub pairs: ParticlePairs,
    /// P(f) of the upper and lower halves of the height.
    pub halves: DepthHalves,
    /// P(i) and i_max.
    pub stress: Stress,
    /// G(r), its peaks and reference particles.
    pub rdf: RdfSummary,
    /// φ, Z, rattlers.
    pub structure: Structure,
}

/// A histogram with a count, else `None` (a run without forces).
fn non_empty(h: &Measured<Histogram>) -> Option<&Histogram> {
    h.value()
        .filter(|h| h.counts.iter().any(|&c| c > 0) && h.bin_width > 0.0)
}

/// The standard error of a tail fit, where it is positive.
fn stderr(t: &Measured<TailK>) -> Option<f64> {
    t.value().and_then(|t| t.stderr.get()).filter(|s| *s > 0.0)
}

impl RunRecord {
    /// Whether the upper and lower halves' k differ beyond their 95 %
    /// intervals (a depth gradient in P(f)).
    pub fn has_depth_gradient(&self) -> bool {
        self.halves.has_gradient()
    }

    /// The record of run `key`'s result.
    pub fn of(key: &str, r: &RunResult) -> RunRecord {
        let a = &r.analysis;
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
            weight_over_load: (r.weight_over_load > 0.0).then_some(r.weight_over_load),
            protocol: format!(
                "{} fill, measured at {}",
                r.fill.name(),
                r.measure_state.name()
            ),
            top_wall_force_n: r.top_wall_force_n,
            height_over_width: r.height_over_width,
            max_overlap_over_d: r.max_overlap_over_d,
            wall_time_s: r.wall_time_s,
            contacts: a.contacts.clone(),
            pairs: a.pairs.clone(),
            halves: a.halves.clone(),
            stress: a.stress.clone(),
            rdf: a.rdf.clone(),
            structure: a.structure.clone(),
        }
    }

    /// Packing fraction φ [-].
    pub fn packing_fraction(&self) -> Option<f64> {
        self.structure.packing_fraction.get()
    }

    /// Mean coordination number Z [-].
    pub fn coordination_number(&self) -> Option<f64> {
        self.structure.coordination_number.get()
    }

    /// Tail exponent k of Eq. 2 (element contacts) [-].
    pub fn k(&self) -> Option<f64> {
        self.contacts.forces.k()
    }

    /// Its 95 % interval [-].
    pub fn k_ci95(&self) -> Option<[f64; 2]> {
        self.contacts.forces.k_ci95()
    }

    /// Its standard error, where positive [-].
    pub fn k_stderr(&self) -> Option<f64> {
        stderr(&self.contacts.forces.tail)
    }

    /// Why k is missing.
    pub fn k_missing_reason(&self) -> Option<&str> {
        self.contacts.forces.tail.reason()
    }

    /// Maximum-likelihood k [-].
    pub fn k_mle(&self) -> Option<f64> {
        self.contacts.forces.k_mle.get()
    }

    /// Mueth fit (Eq. 1) of the element contacts.
    pub fn mueth(&self) -> Option<Mueth> {
        self.contacts.forces.mueth.get()
    }

    /// Shape type of the element contacts' P(f).
    pub fn shape_type(&self) -> Option<ShapeType> {
        self.contacts.forces.shape_type.get()
    }

    /// k as a reader fits Eq. 2 (`analysis::eq2`) [-].
    pub fn k_eq2(&self) -> Option<f64> {
        self.contacts.k_eq2.value().map(|t| t.k)
    }

    /// k over the windows f > 1, 1.5, 2: `(f_min, k)` [-].
    pub fn k_window(&self) -> Vec<(f64, Option<f64>)> {
        self.contacts
            .k_window
            .iter()
            .map(|w| (w.f_min, w.tail.value().map(|t| t.k)))
            .collect()
    }

    /// k of the particle pairs' P(f) [-].
    pub fn k_pairs(&self) -> Option<f64> {
        self.pairs.forces.k()
    }

    /// Its 95 % interval [-].
    pub fn k_pairs_ci95(&self) -> Option<[f64; 2]> {
        self.pairs.forces.k_ci95()
    }

    /// Its standard error, where positive [-].
    pub fn k_pairs_stderr(&self) -> Option<f64> {
        stderr(&self.pairs.forces.tail)
    }

    /// Force-carrying particle pairs.
    pub fn n_pair_contacts(&self) -> usize {
        self.pairs.forces.n
    }

    /// Element contacts per pair, mean [-].
    pub fn elements_per_pair_mean(&self) -> Option<f64> {
        self.pairs.elements_per_pair_mean.get()
    }

    /// k of the upper and lower halves and their intervals [-].
    pub fn k_upper(&self) -> Option<f64> {
        self.halves.upper.k()
    }

    pub fn k_upper_ci95(&self) -> Option<[f64; 2]> {
        self.halves.upper.k_ci95()
    }

    pub fn k_lower(&self) -> Option<f64> {
        self.halves.lower.k()
    }

    pub fn k_lower_ci95(&self) -> Option<[f64; 2]> {
        self.halves.lower.k_ci95()
    }

    /// P(f) of the element contacts; `None` when no contact carried force.
    pub fn pf_hist(&self) -> Option<&Histogram> {
        non_empty(&self.contacts.forces.hist)
    }

    /// P(f) of the particle pairs.
    pub fn pf_pairs_hist(&self) -> Option<&Histogram> {
        non_empty(&self.pairs.forces.hist)
    }

    /// P(i).
    pub fn pi_hist(&self) -> Option<&Histogram> {
        non_empty(&self.stress.pi_hist)
    }

    /// `(r/L, G)`; `None` when the run had no RDF reference particle.
    pub fn rdf(&self) -> Option<(&[f64], &[f64])> {
        self.rdf
            .curve
            .value()
            .filter(|c| !c.r_over_l.is_empty() && c.r_over_l.len() == c.g.len())
            .map(|c| (c.r_over_l.as_slice(), c.g.as_slice()))
    }

    /// RDF reference particles (weights of the seed average).
    pub fn n_rdf_reference(&self) -> usize {
        self.rdf.n_reference
    }

    /// First peaks of G, `r/L` [-].
    pub fn rdf_peaks_over_l(&self) -> Vec<f64> {
        self.rdf.peaks_over_l()
    }

    /// Their uncertainties, `r/L` [-] (empty in results before they
    /// existed).
    pub fn rdf_peaks_sd_over_l(&self) -> Vec<f64> {
        self.rdf.peaks_sd_over_l()
    }

    /// Largest f (element contacts) [-].
    pub fn f_max(&self) -> Option<f64> {
        self.contacts.forces.f_max.get()
    }

    /// Largest i [-].
    pub fn i_max(&self) -> Option<f64> {
        self.stress.i_max.get()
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
