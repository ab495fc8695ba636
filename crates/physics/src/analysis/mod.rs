//! Analysis of a compressed packing (docs/spec.md §6; Conzelmann et al., Phys.
//! Rev. E 102, 062902, 2020): contact-force distribution `P(f)` and its
//! tail exponent k (Eq. 2) and Mueth form (Eq. 1), shape type A/B,
//! particle stresses (Eq. 8) and `P(i)`, the radial distribution function
//! (Eqs. 9–10), packing fraction, coordination number and rattlers.
//!
//! Pure computation: no I/O. Nothing is ever NaN: a quantity that cannot
//! be computed is `None` and [`Analysis::notes`] says why, under the
//! field's name.
//!
//! - [`forces`]: histograms and normalisation;
//! - [`fit`]: the fits of Eqs. 1 and 2 and the shape type;
//! - [`stress`]: Eq. 8;
//! - [`rdf`]: Eqs. 9–10;
//! - [`structure`]: domain extent, packing fraction, Z, rattlers.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::dem::packing::Packing;
use crate::geometry::Domain;

mod distribution;
pub mod eq2;
pub mod fit;
pub mod forces;
pub mod lm;
pub mod pairs;
pub mod rdf;
pub mod rdf_curve;
pub mod rdf_peaks;
pub mod stress;
pub mod structure;
#[cfg(test)]
pub(crate) mod test_support;

pub use distribution::{ForceDistribution, force_distribution};
pub use fit::{
    MleFit, Mueth, ShapeType, TailFit, fit_mueth, shape_type, tail_exponent, tail_exponent_mle,
};
pub use forces::{Histogram, force_histogram, normalise_by_mean};
pub use pairs::{PairForce, pair_forces};
pub use rdf::{Rdf, RdfGeometry, RdfResult, radial_distribution};
pub use rdf_peaks::{RdfPeak, rdf_peaks};
pub use stress::{first_invariant, first_invariants, particle_stress, principal_stresses};
pub use structure::{
    DomainExtent, coordination_number, cross_in_plane_area, domain_extent, packing_fraction,
    rattler_fraction,
};

/// Starts of the fit windows of [`Analysis::k_window`] [-].
pub const K_WINDOW_STARTS: [f64; 3] = [1.0, 1.5, 2.0];

/// k over one fit window.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct WindowK {
    /// The window is `f > f_min` [-].
    pub f_min: f64,
    pub k: Option<f64>,
    pub k_ci95: Option<[f64; 2]>,
}

/// What the analysis needs besides the packing.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct AnalysisInput {
    pub domain: Domain,
    /// Nominal particle length L [m] (d_p for spheres): unit of `r/L` and
    /// of the RDF wall margins.
    pub nominal_length: f64,
    /// Nominal element diameter d_p [m]; used only where a particle record
    /// lacks its element radius.
    pub diameter: f64,
}

/// Results of [`analyze`], ready for `result.json`.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Analysis {
    /// `P(f)`, `f = F_n/⟨F_n⟩` over particle–particle contacts with
    /// `F_n > 0`: 50 bins of 0.2 on [0, 10], probability density.
    pub pf_hist: Histogram,
    /// The same for wall contacts, normalised by their own mean.
    pub pf_wall_hist: Option<Histogram>,
    /// `P(i)`, `i = I_1/⟨I_1⟩` over all particles, same bins.
    pub pi_hist: Histogram,
    /// Tail exponent of Eq. 2 by weighted least squares [-].
    pub k: Option<f64>,
    /// 95 % confidence interval of `k` [-].
    pub k_ci95: Option<[f64; 2]>,
    /// Standard error of `k` [-].
    pub k_stderr: Option<f64>,
    /// Unbinned maximum-likelihood k of the exponential truncated to
    /// [1, 10] [-].
    pub k_mle: Option<f64>,
    /// Fit of Eq. 1.
    pub mueth: Option<Mueth>,
    /// Shape of `P(f)`: "A" or "B".
    pub shape_type: Option<ShapeType>,
    /// `G(r)` at `r/L` = 0.005, 0.015, …, 2.995; both vectors empty when
    /// no particle qualifies as a reference.
    pub rdf: Rdf,
    /// First (up to) three peak positions of the smoothed G, `r/L`
    /// ([`rdf_peaks`]) [-].
    pub rdf_peaks_over_l: Vec<f64>,
    /// Their uncertainties, `r/L` [-] (absent before they existed).
    #[serde(default)]
    pub rdf_peaks_sd_over_l: Vec<f64>,
    /// Number of RDF reference particles (`N_10L`, Eq. 10).
    pub n_rdf_reference: usize,
    /// Packing fraction φ [-].
    pub packing_fraction: Option<f64>,
    /// Mean number of distinct force-carrying particle neighbours [-].
    pub coordination_number: Option<f64>,
    /// Fraction of particles with fewer than D + 1 force-carrying
    /// partners (walls included) [-].
    pub rattler_fraction: Option<f64>,
    /// Largest `f` [-].
    pub f_max: Option<f64>,
    /// Largest `i` [-].
    pub i_max: Option<f64>,
    /// Particle–particle contacts with `F_n > 0`.
    pub n_force_contacts: usize,
    /// k as a reader of the paper fits Eq. 2: unweighted least squares of
    /// `A e^{−k f}` to the densities of the bins with `f > 1` ([`eq2`]),
    /// with its 95 % interval [-].
    #[serde(default)]
    pub k_eq2: Option<f64>,
    #[serde(default)]
    pub k_eq2_ci95: Option<[f64; 2]>,
    /// `k` over the bins with `f > f_min` for each of
    /// [`K_WINDOW_STARTS`]: how much the fit window moves it.
    #[serde(default)]
    pub k_window: Vec<WindowK>,
    /// `P(f)` per particle pair, `f = f_pair/⟨f_pair⟩` with `f_pair` the
    /// magnitude of the vector sum of the pair's element normal forces
    /// ([`pairs`]); same bins. Absent in results before it existed.
    #[serde(default)]
    pub pf_pairs_hist: Option<Histogram>,
    /// Tail exponent (Eq. 2, same estimator as `k`) of `pf_pairs_hist` [-].
    #[serde(default)]
    pub k_pairs: Option<f64>,
    #[serde(default)]
    pub k_pairs_ci95: Option<[f64; 2]>,
    #[serde(default)]
    pub k_pairs_stderr: Option<f64>,
    /// Mueth fit (Eq. 1) of `pf_pairs_hist`.
    #[serde(default)]
    pub mueth_pairs: Option<Mueth>,
    #[serde(default)]
    pub shape_type_pairs: Option<ShapeType>,
    /// Particle pairs with a net normal force.
    #[serde(default)]
    pub n_pair_contacts: usize,
    /// Element contacts per touching pair: mean and largest.
    #[serde(default)]
    pub elements_per_pair_mean: Option<f64>,
    #[serde(default)]
    pub elements_per_pair_max: usize,
    /// k (as `k`) of the element contacts above and below the packing's
    /// mid-height (midway between the lowest and highest particle centre),
    /// each normalised by its own mean: a run whose two halves differ
    /// beyond their intervals has a depth gradient in its P(f) [-].
    #[serde(default)]
    pub k_upper: Option<f64>,
    #[serde(default)]
    pub k_upper_ci95: Option<[f64; 2]>,
    #[serde(default)]
    pub k_lower: Option<f64>,
    #[serde(default)]
    pub k_lower_ci95: Option<[f64; 2]>,
    #[serde(default)]
    pub n_upper_contacts: usize,
    #[serde(default)]
    pub n_lower_contacts: usize,
    /// Why a field is null (or a histogram empty), keyed by the field's
    /// name, e.g. `{"k": "only 3 tail bins (f > 1) with counts (need 5)"}`.
    pub notes: BTreeMap<String, String>,
    /// Per-particle normalised first stress invariant `i` (for the VTK
    /// output), in particle order; empty when `⟨I_1⟩` vanishes. Not
    /// serialised.
    #[serde(skip)]
    pub stress_invariant: Vec<f64>,
}

/// The normal forces [N] of `contacts` whose contact point lies above
/// and below the mid-height of the particle centres (height along
/// `−gravity`).
fn depth_halves(
    packing: &Packing,
    contacts: &[&crate::dem::scene::ContactRecord],
) -> Result<(Vec<f64>, Vec<f64>), String> {
    let g = packing.gravity;
    let g_norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    if !(g_norm > 0.0 && g_norm.is_finite()) {
        return Err("no gravity: the packing has no up and down".into());
    }
    let height = |x: [f64; 3]| -(g[0] * x[0] + g[1] * x[1] + g[2] * x[2]) / g_norm;
    let heights: Vec<f64> = packing
        .particles
        .iter()
        .map(|p| height(p.position))
        .filter(|h| h.is_finite())
        .collect();
    let (Some(lo), Some(hi)) = (
        heights.iter().copied().reduce(f64::min),
        heights.iter().copied().reduce(f64::max),
    ) else {
        return Err("no particle".into());
    };
    let mid = 0.5 * (lo + hi);
    let (upper, lower): (Vec<_>, Vec<_>) = contacts
        .iter()
        .filter(|c| height(c.point).is_finite())
        .partition(|c| height(c.point) > mid);
    let forces = |v: Vec<&&crate::dem::scene::ContactRecord>| -> Vec<f64> {
        v.iter().map(|c| c.normal_force).collect()
    };
    Ok((forces(upper), forces(lower)))
}

/// Largest of finite values, if any.
fn max_of(values: &[f64]) -> Option<f64> {
    values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .reduce(f64::max)
}

/// Analyse a packing (docs/spec.md §6). Never panics and never produces NaN; each
/// quantity that cannot be computed is `None` with its reason in `notes`.
pub fn analyze(packing: &Packing, input: &AnalysisInput) -> Analysis {
    let mut notes = BTreeMap::new();
    let mut note = |key: &str, why: String| {
        notes.insert(key.to_string(), why);
    };

    // --- P(f) over particle–particle element contacts with Fn > 0
    // (docs/spec.md §6; the paper's P(f)).
    let carrying =
        |c: &&crate::dem::scene::ContactRecord| c.normal_force > 0.0 && c.normal_force.is_finite();
    let element_contacts: Vec<&crate::dem::scene::ContactRecord> = packing
        .contacts
        .iter()
        .filter(|c| c.j.is_some())
        .filter(carrying)
        .collect();
    let fn_particles: Vec<f64> = element_contacts.iter().map(|c| c.normal_force).collect();
    let fn_walls: Vec<f64> = packing
        .contacts
        .iter()
        .filter(|c| c.j.is_none())
        .filter(carrying)
        .map(|c| c.normal_force)
        .collect();
    let n_force_contacts = fn_particles.len();
    let elements = force_distribution(&fn_particles, "particle–particle contact");
    for (key, why) in &elements.notes {
        let keys: &[&str] = match *key {
            "hist" => &["pf_hist"],
            "k" => &["k", "k_ci95", "k_stderr"],
            other => &[other][..],
        };
        for k in keys {
            note(k, why.clone());
        }
    }
    // --- k as a reader of the paper fits Eq. 2, and the fit window.
    let eq2 = match eq2::k_eq2(&elements.hist) {
        Ok(fit) => Some(fit),
        Err(e) => {
            note("k_eq2", e);
            None
        }
    };
    let k_window: Vec<WindowK> = K_WINDOW_STARTS
        .iter()
        .map(|&f_min| {
            let fit = fit::tail_exponent_from(&elements.hist, f_min).ok();
            WindowK {
                f_min,
                k: fit.map(|t| t.k),
                k_ci95: fit.map(|t| t.ci95),
            }
        })
        .collect();
    let pf_wall_hist = match normalise_by_mean(&fn_walls) {
        Ok(fw) => Some(force_histogram(&fw)),
        Err(e) => {
            let why = if fn_walls.is_empty() {
                "no wall contact carries force (Fn > 0)".to_string()
            } else {
                e
            };
            note("pf_wall_hist", why);
            None
        }
    };

    // --- The same per particle pair (docs/physics.md, "Contacts per
    // particle pair").
    let pairs: Vec<PairForce> = pair_forces(&packing.contacts)
        .into_iter()
        .filter(|p| p.normal_force > 0.0)
        .collect();
    let pair_forces_n: Vec<f64> = pairs.iter().map(|p| p.normal_force).collect();
    let by_pair = force_distribution(&pair_forces_n, "particle pair");
    for (key, why) in &by_pair.notes {
        let keys: &[&str] = match *key {
            "hist" => &["pf_pairs_hist"],
            "k" => &["k_pairs", "k_pairs_ci95"],
            "mueth" => &["mueth_pairs"],
            "shape_type" => &["shape_type_pairs"],
            _ => &[],
        };
        for k in keys {
            note(k, why.clone());
        }
    }
    let elements_per_pair_mean = (!pairs.is_empty())
        .then(|| pairs.iter().map(|p| p.elements).sum::<usize>() as f64 / pairs.len() as f64);
    let elements_per_pair_max = pairs.iter().map(|p| p.elements).max().unwrap_or(0);

    // --- k of the upper and lower halves of the packing's height.
    let halves = depth_halves(packing, &element_contacts);
    let half_k = |forces: Option<&Vec<f64>>, name: &str, note: &mut dyn FnMut(&str, String)| {
        let forces = forces?;
        let d = force_distribution(forces, &format!("contact of the {name} half"));
        if let Some((_, why)) = d.notes.iter().find(|(k, _)| *k == "k") {
            note(&format!("k_{name}"), why.clone());
        }
        d.tail
    };
    if let Err(why) = &halves {
        note("k_upper", why.clone());
        note("k_lower", why.clone());
    }
    let (upper, lower) = match &halves {
        Ok((u, l)) => (Some(u), Some(l)),
        Err(_) => (None, None),
    };
    let k_upper_fit = half_k(upper, "upper", &mut note);
    let k_lower_fit = half_k(lower, "lower", &mut note);

    // --- Particle stresses (Eq. 8) and P(i).
    let i1 = first_invariants(packing);
    let stress_invariant = match normalise_by_mean(&i1) {
        Ok(i) => i,
        Err(e) => {
            let why = if i1.is_empty() {
                "no particle".to_string()
            } else {
                format!("first stress invariant: {e}")
            };
            note("pi_hist", why.clone());
            note("i_max", why);
            Vec::new()
        }
    };
    let pi_hist = force_histogram(&stress_invariant);
    let i_max = max_of(&stress_invariant);

    // --- Domain, RDF, packing fraction.
    let length_ok = input.nominal_length.is_finite() && input.nominal_length > 0.0;
    let extent = domain_extent(&packing.walls);
    let positions: Vec<[f64; 3]> = packing.particles.iter().map(|p| p.position).collect();
    let rdf_result = if !length_ok {
        Err(format!(
            "nominal length L = {} m must be positive",
            input.nominal_length
        ))
    } else {
        extent.clone().and_then(|e| {
            let geo = structure::rdf_geometry(input.domain, &e, input.nominal_length)?;
            radial_distribution(&positions, &geo, input.nominal_length)
        })
    };
    let (rdf, peaks, n_rdf_reference) = match rdf_result {
        Ok(r) => {
            if r.peaks.len() < rdf_peaks::PEAKS_REPORTED {
                note(
                    "rdf_peaks_over_l",
                    format!(
                        "only {} peaks of the smoothed G above {} with enough prominence (need {})",
                        r.peaks.len(),
                        rdf_peaks::PEAK_MIN_G,
                        rdf_peaks::PEAKS_REPORTED
                    ),
                );
            }
            (r.rdf, r.peaks, r.n_reference)
        }
        Err(e) => {
            note("rdf", e.clone());
            note("rdf_peaks_over_l", e);
            (Rdf::default(), Vec::new(), 0)
        }
    };
    let rdf_peaks_over_l: Vec<f64> = peaks.iter().map(|p| p.r_over_l).collect();
    let rdf_peaks_sd_over_l: Vec<f64> = peaks.iter().map(|p| p.sd_over_l).collect();
    let packing_fraction =
        match extent.and_then(|e| packing_fraction(packing, input.domain, &e, input.diameter)) {
            Ok(phi) => Some(phi),
            Err(e) => {
                note("packing_fraction", e);
                None
            }
        };
    let coordination_number = match coordination_number(packing) {
        Ok(z) => Some(z),
        Err(e) => {
            note("coordination_number", e);
            None
        }
    };
    let rattler_fraction = match rattler_fraction(packing, input.domain) {
        Ok(r) => Some(r),
        Err(e) => {
            note("rattler_fraction", e);
            None
        }
    };

    Analysis {
        pf_wall_hist,
        pi_hist,
        k: elements.tail.map(|t| t.k),
        k_ci95: elements.tail.map(|t| t.ci95),
        k_stderr: elements.tail.map(|t| t.stderr),
        k_mle: elements.mle.map(|m| m.k),
        mueth: elements.mueth,
        shape_type: elements.shape_type,
        f_max: elements.f_max,
        pf_hist: elements.hist,
        k_eq2: eq2.map(|f| f.k),
        k_eq2_ci95: eq2.map(|f| f.ci95),
        k_window,
        pf_pairs_hist: (!by_pair.f.is_empty()).then_some(by_pair.hist),
        k_pairs: by_pair.tail.map(|t| t.k),
        k_pairs_ci95: by_pair.tail.map(|t| t.ci95),
        k_pairs_stderr: by_pair.tail.map(|t| t.stderr),
        mueth_pairs: by_pair.mueth,
        shape_type_pairs: by_pair.shape_type,
        n_pair_contacts: pairs.len(),
        elements_per_pair_mean,
        elements_per_pair_max,
        k_upper: k_upper_fit.map(|t| t.k),
        k_upper_ci95: k_upper_fit.map(|t| t.ci95),
        k_lower: k_lower_fit.map(|t| t.k),
        k_lower_ci95: k_lower_fit.map(|t| t.ci95),
        n_upper_contacts: upper.map_or(0, Vec::len),
        n_lower_contacts: lower.map_or(0, Vec::len),
        rdf,
        rdf_peaks_over_l,
        rdf_peaks_sd_over_l,
        n_rdf_reference,
        packing_fraction,
        coordination_number,
        rattler_fraction,
        i_max,
        n_force_contacts,
        notes,
        stress_invariant,
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::{box_walls, packing, particle, particle_contact, wall_contact};
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn input(domain: Domain) -> AnalysisInput {
        AnalysisInput {
            domain,
            nominal_length: 0.005,
            diameter: 0.005,
        }
    }

    /// No float in the serialised analysis is NaN or infinite (serde_json
    /// writes those as null, so check the structure itself).
    fn assert_finite(a: &Analysis) {
        let mut all: Vec<f64> = Vec::new();
        for h in [Some(&a.pf_hist), a.pf_wall_hist.as_ref(), Some(&a.pi_hist)]
            .into_iter()
            .flatten()
        {
            all.extend(&h.bin_centres);
            all.extend(&h.densities);
        }
        all.extend(&a.rdf.g);
        all.extend(&a.rdf.r_over_l);
        all.extend(&a.rdf_peaks_over_l);
        all.extend(&a.stress_invariant);
        all.extend(
            [
                a.k,
                a.k_stderr,
                a.k_mle,
                a.packing_fraction,
                a.coordination_number,
                a.rattler_fraction,
                a.f_max,
                a.i_max,
            ]
            .into_iter()
            .flatten(),
        );
        all.extend(a.k_ci95.into_iter().flatten());
        if let Some(m) = &a.mueth {
            all.extend([m.a, m.b, m.beta, m.a_se, m.b_se, m.beta_se]);
        }
        assert!(all.iter().all(|v| v.is_finite()), "{a:?}");
        // And it round-trips through JSON (stress_invariant is skipped).
        let json = serde_json::to_string(a).unwrap();
        let back: Analysis = serde_json::from_str(&json).unwrap();
        // serde_json's default float parser may differ in the last ulp.
        assert_eq!(back.k.is_some(), a.k.is_some());
        if let (Some(x), Some(y)) = (back.k, a.k) {
            assert!((x - y).abs() <= 1e-12 * y.abs());
        }
        assert_eq!(back.notes, a.notes);
        assert_eq!(back.pf_hist.counts, a.pf_hist.counts);
        assert!(back.stress_invariant.is_empty());
    }

    #[test]
    fn empty_packing() {
        let a = analyze(&packing(vec![]), &input(Domain::TwoD));
        assert_finite(&a);
        assert_eq!(a.n_force_contacts, 0);
        for key in [
            "pf_hist",
            "pf_wall_hist",
            "pi_hist",
            "k",
            "k_mle",
            "mueth",
            "shape_type",
            "rdf",
            "packing_fraction",
            "coordination_number",
            "rattler_fraction",
            "f_max",
            "i_max",
        ] {
            assert!(
                a.notes.contains_key(key),
                "missing note {key}: {:?}",
                a.notes
            );
        }
        assert!(a.k.is_none() && a.mueth.is_none() && a.shape_type.is_none());
        assert!(a.rdf.g.is_empty() && a.rdf.r_over_l.is_empty());
    }

    /// One particle in a box, resting on the floor: no particle contact,
    /// no RDF reference (too close to the walls), everything that needs
    /// contacts is None with a reason.
    #[test]
    fn single_particle() {
        let mut p = packing(vec![particle([0.01, 0.0025, 0.0], 6.5e-8)]);
        p.walls = box_walls(0.15, 0.3, None);
        p.contacts
            .push(wall_contact(0, 0, [0.01, 0.0, 0.0], [0.0, 1.0, 0.0], 0.1));
        let a = analyze(&p, &input(Domain::TwoD));
        assert_finite(&a);
        assert!(a.notes["pf_hist"].contains("no particle–particle contact"));
        assert!(
            a.notes["rdf"].contains("no particle is 10.000 L"),
            "{}",
            a.notes["rdf"]
        );
        assert_eq!(a.n_rdf_reference, 0);
        assert!(a.pf_wall_hist.is_some());
        assert_eq!(a.coordination_number, Some(0.0));
        assert_eq!(a.rattler_fraction, Some(1.0));
        // One stressed particle: i = 1.
        assert_eq!(a.stress_invariant, vec![1.0]);
        assert_eq!(a.i_max, Some(1.0));
        // Disc area π d²/4 over 0.15 × 0.3 m².
        let phi = std::f64::consts::PI * 0.25 * 0.005f64.powi(2) / (0.15 * 0.3);
        assert!((a.packing_fraction.unwrap() - phi).abs() < 1e-15);
    }

    /// All forces equal: f ≡ 1, a single occupied bin: no tail fit, no MLE,
    /// no Mueth fit, each with its reason; the peak at f ≈ 1 is type A.
    #[test]
    fn all_forces_equal() {
        let n = 20;
        let parts: Vec<_> = (0..n)
            .map(|i| particle([0.01 * i as f64, 0.1, 0.0], 6.5e-8))
            .collect();
        let mut p = packing(parts);
        p.walls = box_walls(0.3, 0.3, None);
        for i in 0..n - 1 {
            let x = 0.01 * i as f64 + 0.005;
            p.contacts.push(particle_contact(
                i,
                i + 1,
                [x, 0.1, 0.0],
                [1.0, 0.0, 0.0],
                2.5,
            ));
        }
        let a = analyze(&p, &input(Domain::TwoD));
        assert_finite(&a);
        assert_eq!(a.n_force_contacts, n - 1);
        assert!(a.k.is_none() && a.k_ci95.is_none() && a.k_stderr.is_none());
        assert!(a.notes["k"].contains("tail bins"), "{}", a.notes["k"]);
        assert!(a.k_mle.is_none() && a.notes.contains_key("k_mle"));
        assert!(a.mueth.is_none() && a.notes.contains_key("mueth"));
        assert_eq!(a.f_max, Some(1.0));
        assert_eq!(a.pf_hist.counts.iter().sum::<u64>(), (n - 1) as u64);
    }

    /// A 2D packing on a hexagonal lattice (spacing L) filling a 30 L × 40 L
    /// box, with exponentially distributed contact forces (k = 1.3) on the
    /// lattice bonds: the RDF peaks at 1, √3, 2, k is recovered, P(f) is
    /// type B, Z counts the six neighbours of an interior site.
    #[test]
    fn synthetic_lattice_packing() {
        let l = 0.005;
        let (w, h) = (30.0 * l, 40.0 * l);
        let dy = l * 3f64.sqrt() / 2.0;
        let (nx, ny) = (30, (h / dy) as usize);
        let mut parts = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let shift = if j % 2 == 0 { 0.25 } else { 0.75 };
                parts.push(particle(
                    [(i as f64 + shift) * l, (j as f64 + 0.5) * dy, 0.0],
                    6.5e-8,
                ));
            }
        }
        let mut p = packing(parts);
        p.walls = box_walls(w, h, None);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let idx = |i: usize, j: usize| j * nx + i;
        for j in 0..ny {
            for i in 0..nx {
                // Right, and the two upper neighbours of the hexagonal lattice.
                let mut nb = vec![];
                if i + 1 < nx {
                    nb.push(idx(i + 1, j));
                }
                if j + 1 < ny {
                    let (left, right) = if j % 2 == 0 {
                        (i.checked_sub(1), Some(i))
                    } else {
                        (Some(i), Some(i + 1))
                    };
                    for q in [left, right].into_iter().flatten() {
                        if q < nx {
                            nb.push(idx(q, j + 1));
                        }
                    }
                }
                for k in nb {
                    let (a, b) = (p.particles[idx(i, j)].position, p.particles[k].position);
                    let d = [b[0] - a[0], b[1] - a[1], 0.0];
                    let norm = d[0].hypot(d[1]);
                    assert!((norm / l - 1.0).abs() < 1e-9);
                    let fn_ = -(1.0 - rng.r#gen::<f64>()).ln() / 1.3;
                    let mid = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.0];
                    p.contacts.push(particle_contact(
                        idx(i, j),
                        k,
                        mid,
                        [d[0] / norm, d[1] / norm, 0.0],
                        fn_,
                    ));
                }
            }
        }
        let a = analyze(&p, &input(Domain::TwoD));
        assert_finite(&a);
        assert_eq!(a.rdf_peaks_over_l.len(), 3);
        for (x, e) in a.rdf_peaks_over_l.iter().zip([1.0, 3f64.sqrt(), 2.0]) {
            assert!((x - e).abs() <= 0.01, "{:?}", a.rdf_peaks_over_l);
        }
        assert!(a.n_rdf_reference > 0);
        // f = Fn/⟨Fn⟩ of an exponential is again exponential, with k ≈ 1.
        let k = a.k.unwrap();
        let ci = a.k_ci95.unwrap();
        assert!(ci[0] < k && k < ci[1]);
        assert!((k - 1.0).abs() < 0.15, "k = {k}");
        assert!((a.k_mle.unwrap() - 1.0).abs() < 0.15);
        assert_eq!(a.shape_type, Some(ShapeType::B));
        // Z: 3 bonds per site minus the boundary ones, times 2 over N; < 6.
        let z = a.coordination_number.unwrap();
        assert!((z - 2.0 * a.n_force_contacts as f64 / p.particles.len() as f64).abs() < 1e-12);
        assert!(z > 5.0 && z < 6.0, "Z = {z}");
        // ⟨i⟩ = 1.
        let mean_i = a.stress_invariant.iter().sum::<f64>() / a.stress_invariant.len() as f64;
        assert!((mean_i - 1.0).abs() < 1e-12);
        assert!(a.packing_fraction.unwrap() > 0.0);
    }

    /// A 3D cylinder (R = 8 L, H = 30 L) filled with a simple cubic
    /// lattice of spacing L: `analyze` picks the cylinder geometry (10 L
    /// from bottom and top, 3 L from the wall), finds the peaks at 1, √2,
    /// √3 and φ = N V / (π R² H).
    #[test]
    fn cylinder_lattice_packing() {
        let l = 0.005;
        let (radius, height) = (8.0 * l, 30.0 * l);
        let v = 1e-8;
        let mut parts = Vec::new();
        for ix in -8..=8_i32 {
            for iz in -8..=8_i32 {
                let (x, z) = (ix as f64 * l, iz as f64 * l);
                if x.hypot(z) <= radius - 0.5 * l {
                    for iy in 0..30 {
                        parts.push(particle([x, (iy as f64 + 0.5) * l, z], v));
                    }
                }
            }
        }
        let n = parts.len();
        let mut p = packing(parts);
        p.walls = super::test_support::cylinder_walls(radius, height);
        let a = analyze(&p, &input(Domain::ThreeD));
        assert_finite(&a);
        assert_eq!(a.rdf_peaks_over_l.len(), 3, "{:?}", a.notes);
        for (x, e) in a
            .rdf_peaks_over_l
            .iter()
            .zip([1.0, 2f64.sqrt(), 3f64.sqrt()])
        {
            assert!((x - e).abs() <= 0.01, "{:?}", a.rdf_peaks_over_l);
        }
        // 10 layers (iy = 10..=19) of the columns within 5 L of the axis.
        let columns = (-5..=5_i32)
            .flat_map(|i| (-5..=5_i32).map(move |j| i * i + j * j))
            .filter(|&r2| r2 <= 25)
            .count();
        assert_eq!(a.n_rdf_reference, 10 * columns);
        let phi = n as f64 * v / (std::f64::consts::PI * radius * radius * height);
        assert!((a.packing_fraction.unwrap() - phi).abs() < 1e-12);
        // No contacts: no force statistics, every particle a rattler.
        assert_eq!(a.rattler_fraction, Some(1.0));
        assert!(a.notes.contains_key("k"));
    }

    #[test]
    fn bad_input_and_walls() {
        let mut p = packing(vec![particle([0.1, 0.1, 0.0], 6.5e-8)]);
        let mut inp = input(Domain::ThreeD);
        inp.nominal_length = f64::NAN;
        let a = analyze(&p, &inp);
        assert_finite(&a);
        assert!(a.notes["rdf"].contains("nominal length"));
        assert!(a.notes["packing_fraction"].contains("no bottom and top"));
        // A box where a 3D cylinder is expected.
        p.walls = box_walls(0.2, 0.2, None);
        let a = analyze(&p, &input(Domain::ThreeD));
        assert!(a.notes["rdf"].contains("cylinder"));
        assert!(a.notes["packing_fraction"].contains("cylinder"));
    }
}
