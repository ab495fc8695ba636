//! Analysis of a compressed packing (docs/spec.md §6; Conzelmann et al., Phys.
//! Rev. E 102, 062902, 2020): contact-force distribution `P(f)` and its
//! tail exponent k (Eq. 2) and Mueth form (Eq. 1), shape type A/B,
//! particle stresses (Eq. 8) and `P(i)`, the radial distribution function
//! (Eqs. 9–10), packing fraction, coordination number and rattlers.
//!
//! Pure computation: no I/O. Nothing is ever NaN: a quantity that cannot
//! be computed is a [`Measured::Missing`] that says why, where it is made.
//! The result is grouped ([`groups`]) as `result.json` schema 2 holds it.
//!
//! - [`forces`]: histograms and normalisation;
//! - [`fit`]: the fits of Eqs. 1 and 2 and the shape type;
//! - [`stress`]: Eq. 8;
//! - [`rdf`]: Eqs. 9–10;
//! - [`structure`]: domain extent, packing fraction, Z, rattlers.

use serde::{Deserialize, Serialize};

use crate::dem::packing::Packing;
use crate::geometry::Domain;

mod distribution;
pub mod eq2;
pub mod fit;
pub mod forces;
pub mod groups;
pub mod lm;
pub mod measured;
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
pub use groups::{
    DepthHalves, ElementContacts, ForceStatistics, ParticlePairs, PeakPosition, RdfSummary, Stress,
    Structure, TailK, WindowK,
};
pub use measured::{Finite, Measured};
pub use pairs::{PairForce, pair_forces};
pub use rdf::{Rdf, RdfGeometry, RdfResult, radial_distribution};
pub use rdf_peaks::{RdfPeak, rdf_peaks};
pub use stress::{first_invariant, first_invariants, particle_stress, principal_stresses};
pub use structure::{
    DomainExtent, coordination_number, cross_in_plane_area, domain_extent, packing_fraction,
    rattler_fraction,
};

/// Starts of the fit windows of [`ElementContacts::k_window`] [-].
pub const K_WINDOW_STARTS: [f64; 3] = [1.0, 1.5, 2.0];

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

/// Results of [`analyze`], the `analysis` object of `result.json`
/// (schema 2), one group per part of docs/spec.md §6.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Analysis {
    /// `P(f)` of the particle–particle element contacts (the paper's).
    pub contacts: ElementContacts,
    /// `P(f)` of the wall contacts with `F_n > 0`, normalised by their own
    /// mean.
    pub wall_hist: Measured<Histogram>,
    /// `P(f)` per particle pair.
    pub pairs: ParticlePairs,
    /// `P(f)` of the upper and lower halves of the packing's height.
    pub halves: DepthHalves,
    /// Particle stresses (Eq. 8) and `P(i)`.
    pub stress: Stress,
    /// The radial distribution function (Eqs. 9–10).
    pub rdf: RdfSummary,
    /// Packing fraction, coordination number, rattlers.
    pub structure: Structure,
    /// Per-particle normalised first stress invariant `i` (for the VTK
    /// output), in particle order; empty when `⟨I_1⟩` vanishes. Not
    /// serialised.
    #[serde(skip)]
    pub stress_invariant: Vec<f64>,
}

impl Analysis {
    /// An analysis of nothing: every quantity missing for `reason`, every
    /// count zero.
    pub fn unmeasured(reason: &str) -> Analysis {
        let forces = || ForceStatistics::missing(reason);
        Analysis {
            contacts: ElementContacts {
                forces: forces(),
                k_eq2: Measured::missing(reason),
                k_window: Vec::new(),
            },
            wall_hist: Measured::missing(reason),
            pairs: ParticlePairs {
                forces: forces(),
                elements_per_pair_mean: Measured::missing(reason),
                elements_per_pair_max: 0,
            },
            halves: DepthHalves {
                upper: forces(),
                lower: forces(),
            },
            stress: Stress {
                pi_hist: Measured::missing(reason),
                i_max: Measured::missing(reason),
            },
            rdf: RdfSummary {
                curve: Measured::missing(reason),
                peaks: Vec::new(),
                n_reference: 0,
            },
            structure: Structure {
                packing_fraction: Measured::missing(reason),
                coordination_number: Measured::missing(reason),
                rattler_fraction: Measured::missing(reason),
            },
            stress_invariant: Vec::new(),
        }
    }

    /// Every missing quantity with its reason, keyed by its path in the
    /// `analysis` object (`contacts.forces.tail`, `structure.packing_fraction`,
    /// `rdf.peaks[2]`), for messages and `campaign show`.
    pub fn missing(&self) -> Vec<(String, String)> {
        let mut out = Vec::new();
        let mut add = |path: String, reason: Option<&str>| {
            if let Some(r) = reason {
                out.push((path, r.to_string()));
            }
        };
        let forces = |add: &mut dyn FnMut(String, Option<&str>), at: &str, s: &ForceStatistics| {
            add(format!("{at}.hist"), s.hist.reason());
            add(format!("{at}.tail"), s.tail.reason());
            add(format!("{at}.k_mle"), s.k_mle.reason());
            add(format!("{at}.mueth"), s.mueth.reason());
            add(format!("{at}.shape_type"), s.shape_type.reason());
            add(format!("{at}.f_max"), s.f_max.reason());
        };
        forces(&mut add, "contacts.forces", &self.contacts.forces);
        add("contacts.k_eq2".into(), self.contacts.k_eq2.reason());
        for (i, w) in self.contacts.k_window.iter().enumerate() {
            add(format!("contacts.k_window[{i}]"), w.tail.reason());
        }
        add("wall_hist".into(), self.wall_hist.reason());
        forces(&mut add, "pairs.forces", &self.pairs.forces);
        forces(&mut add, "halves.upper", &self.halves.upper);
        forces(&mut add, "halves.lower", &self.halves.lower);
        add("stress.pi_hist".into(), self.stress.pi_hist.reason());
        add("stress.i_max".into(), self.stress.i_max.reason());
        add("rdf.curve".into(), self.rdf.curve.reason());
        for (i, p) in self.rdf.peaks.iter().enumerate() {
            add(format!("rdf.peaks[{i}]"), p.reason());
        }
        let s = &self.structure;
        add(
            "structure.packing_fraction".into(),
            s.packing_fraction.reason(),
        );
        add(
            "structure.coordination_number".into(),
            s.coordination_number.reason(),
        );
        add(
            "structure.rattler_fraction".into(),
            s.rattler_fraction.reason(),
        );
        out
    }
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

/// The RDF of the packing with its peaks: the curve, the first
/// [`rdf_peaks::PEAKS_REPORTED`] peaks (those not found missing with the
/// reason) and the number of reference particles.
fn rdf_summary(packing: &Packing, input: &AnalysisInput) -> RdfSummary {
    let length_ok = input.nominal_length.is_finite() && input.nominal_length > 0.0;
    let positions: Vec<[f64; 3]> = packing.particles.iter().map(|p| p.position).collect();
    let rdf_result = if !length_ok {
        Err(format!(
            "nominal length L = {} m must be positive",
            input.nominal_length
        ))
    } else {
        domain_extent(&packing.walls).and_then(|e| {
            let geo = structure::rdf_geometry(input.domain, &e, input.nominal_length)?;
            radial_distribution(&positions, &geo, input.nominal_length)
        })
    };
    match rdf_result {
        Ok(r) => {
            let mut peaks: Vec<Measured<PeakPosition>> = r
                .peaks
                .iter()
                .map(|p| {
                    Measured::from_result(Ok(PeakPosition {
                        r_over_l: p.r_over_l,
                        sd_over_l: Measured::from_result(Ok(p.sd_over_l)),
                    }))
                })
                .collect();
            let why = format!(
                "only {} peaks of the smoothed G above {} with enough prominence (need {})",
                r.peaks.len(),
                rdf_peaks::PEAK_MIN_G,
                rdf_peaks::PEAKS_REPORTED
            );
            peaks.resize(
                rdf_peaks::PEAKS_REPORTED.max(peaks.len()),
                Measured::missing(why),
            );
            RdfSummary {
                curve: Measured::from_result(Ok(r.rdf)),
                peaks,
                n_reference: r.n_reference,
            }
        }
        Err(e) => RdfSummary {
            curve: Measured::missing(e.clone()),
            peaks: vec![Measured::missing(e); rdf_peaks::PEAKS_REPORTED],
            n_reference: 0,
        },
    }
}

/// Analyse a packing (docs/spec.md §6). Never panics and never produces
/// NaN; each quantity that cannot be computed is missing with its reason.
pub fn analyze(packing: &Packing, input: &AnalysisInput) -> Analysis {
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
    let elements = force_distribution(&fn_particles, "particle–particle contact");
    // --- k as a reader of the paper fits Eq. 2, and the fit window.
    let k_eq2 = Measured::from_result(eq2::k_eq2(&elements.hist).map(|f| TailK::from(&f)));
    let k_window: Vec<WindowK> = K_WINDOW_STARTS
        .iter()
        .map(|&f_min| WindowK {
            f_min,
            tail: Measured::from_result(
                fit::tail_exponent_from(&elements.hist, f_min).map(|t| TailK::from(&t)),
            ),
        })
        .collect();
    let wall_hist = Measured::from_result(match normalise_by_mean(&fn_walls) {
        Ok(fw) => Ok(force_histogram(&fw)),
        Err(_) if fn_walls.is_empty() => Err("no wall contact carries force (Fn > 0)".into()),
        Err(e) => Err(e),
    });

    // --- The same per particle pair (docs/physics.md, "Contacts per
    // particle pair").
    let pairs: Vec<PairForce> = pair_forces(&packing.contacts)
        .into_iter()
        .filter(|p| p.normal_force > 0.0)
        .collect();
    let pair_forces_n: Vec<f64> = pairs.iter().map(|p| p.normal_force).collect();
    let by_pair = force_distribution(&pair_forces_n, "particle pair");
    let elements_per_pair_mean = Measured::from_option(
        (!pairs.is_empty())
            .then(|| pairs.iter().map(|p| p.elements).sum::<usize>() as f64 / pairs.len() as f64),
        || "no particle pair carries force (Fn > 0)".into(),
    );
    let elements_per_pair_max = pairs.iter().map(|p| p.elements).max().unwrap_or(0);

    // --- k of the upper and lower halves of the packing's height.
    let halves = match depth_halves(packing, &element_contacts) {
        Ok((upper, lower)) => DepthHalves {
            upper: force_distribution(&upper, "contact of the upper half").stats,
            lower: force_distribution(&lower, "contact of the lower half").stats,
        },
        Err(why) => DepthHalves {
            upper: ForceStatistics::missing(&why),
            lower: ForceStatistics::missing(&why),
        },
    };

    // --- Particle stresses (Eq. 8) and P(i).
    let i1 = first_invariants(packing);
    let (stress_invariant, stress) = match normalise_by_mean(&i1) {
        Ok(i) => {
            let stress = Stress {
                pi_hist: Measured::from_result(Ok(force_histogram(&i))),
                i_max: Measured::from_option(max_of(&i), || "no finite invariant".into()),
            };
            (i, stress)
        }
        Err(e) => {
            let why = if i1.is_empty() {
                "no particle".to_string()
            } else {
                format!("first stress invariant: {e}")
            };
            let stress = Stress {
                pi_hist: Measured::missing(why.clone()),
                i_max: Measured::missing(why),
            };
            (Vec::new(), stress)
        }
    };

    // --- Domain, RDF, packing fraction.
    let rdf = rdf_summary(packing, input);
    let structure = Structure {
        packing_fraction: Measured::from_result(
            domain_extent(&packing.walls)
                .and_then(|e| packing_fraction(packing, input.domain, &e, input.diameter)),
        ),
        coordination_number: Measured::from_result(coordination_number(packing)),
        rattler_fraction: Measured::from_result(rattler_fraction(packing, input.domain)),
    };

    Analysis {
        contacts: ElementContacts {
            forces: elements.stats,
            k_eq2,
            k_window,
        },
        wall_hist,
        pairs: ParticlePairs {
            forces: by_pair.stats,
            elements_per_pair_mean,
            elements_per_pair_max,
        },
        halves,
        stress,
        rdf,
        structure,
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

    /// No float in the analysis is NaN or infinite (serde_json writes
    /// those as null, so check the structure itself).
    fn assert_finite(a: &Analysis) {
        let forces = |s: &ForceStatistics| {
            s.hist.is_finite()
                && s.tail.is_finite()
                && s.k_mle.is_finite()
                && s.mueth.is_finite()
                && s.f_max.is_finite()
        };
        assert!(forces(&a.contacts.forces), "{a:?}");
        assert!(forces(&a.pairs.forces) && forces(&a.halves.upper) && forces(&a.halves.lower));
        assert!(a.contacts.k_eq2.is_finite() && a.wall_hist.is_finite());
        assert!(a.contacts.k_window.iter().all(|w| w.tail.is_finite()));
        assert!(a.pairs.elements_per_pair_mean.is_finite());
        assert!(a.stress.pi_hist.is_finite() && a.stress.i_max.is_finite());
        assert!(a.rdf.curve.is_finite() && a.rdf.peaks.is_finite());
        let s = &a.structure;
        assert!(s.packing_fraction.is_finite() && s.coordination_number.is_finite());
        assert!(s.rattler_fraction.is_finite() && a.stress_invariant.is_finite());
        // And it round-trips through JSON (stress_invariant is skipped).
        let json = serde_json::to_string(a).unwrap();
        let back: Analysis = serde_json::from_str(&json).unwrap();
        assert!(back.stress_invariant.is_empty());
        assert_eq!(
            back,
            Analysis {
                stress_invariant: Vec::new(),
                ..a.clone()
            }
        );
    }

    /// The reason of the missing quantity at `path` ([`Analysis::missing`]).
    fn reason<'a>(missing: &'a [(String, String)], path: &str) -> Option<&'a str> {
        missing
            .iter()
            .find(|(p, _)| p == path)
            .map(|(_, r)| r.as_str())
    }

    #[test]
    fn empty_packing() {
        let a = analyze(&packing(vec![]), &input(Domain::TwoD));
        assert_finite(&a);
        assert_eq!(a.contacts.forces.n, 0);
        let missing = a.missing();
        for key in [
            "contacts.forces.hist",
            "wall_hist",
            "stress.pi_hist",
            "contacts.forces.tail",
            "contacts.forces.k_mle",
            "contacts.forces.mueth",
            "contacts.forces.shape_type",
            "rdf.curve",
            "structure.packing_fraction",
            "structure.coordination_number",
            "structure.rattler_fraction",
            "contacts.forces.f_max",
            "stress.i_max",
        ] {
            assert!(
                reason(&missing, key).is_some(),
                "missing reason {key}: {missing:?}"
            );
        }
        let c = &a.contacts.forces;
        assert!(c.k().is_none() && !c.mueth.is_value() && !c.shape_type.is_value());
        assert!(!a.rdf.curve.is_value());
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
        let hist = a.contacts.forces.hist.reason().unwrap();
        assert!(hist.contains("no particle–particle contact"));
        let rdf = a.rdf.curve.reason().unwrap();
        assert!(rdf.contains("no particle is 10.000 L"), "{rdf}");
        assert_eq!(a.rdf.n_reference, 0);
        assert!(a.wall_hist.is_value());
        assert_eq!(a.structure.coordination_number.get(), Some(0.0));
        assert_eq!(a.structure.rattler_fraction.get(), Some(1.0));
        // One stressed particle: i = 1.
        assert_eq!(a.stress_invariant, vec![1.0]);
        assert_eq!(a.stress.i_max.get(), Some(1.0));
        // Disc area π d²/4 over 0.15 × 0.3 m².
        let phi = std::f64::consts::PI * 0.25 * 0.005f64.powi(2) / (0.15 * 0.3);
        assert!((a.structure.packing_fraction.get().unwrap() - phi).abs() < 1e-15);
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
        let c = &a.contacts.forces;
        assert_eq!(c.n, n - 1);
        assert!(c.k().is_none() && c.k_ci95().is_none() && c.k_stderr().is_none());
        let why = c.tail.reason().unwrap();
        assert!(why.contains("tail bins"), "{why}");
        assert!(c.k_mle.reason().is_some());
        assert!(c.mueth.reason().is_some());
        assert_eq!(c.f_max.get(), Some(1.0));
        let hist = c.hist.value().unwrap();
        assert_eq!(hist.counts.iter().sum::<u64>(), (n - 1) as u64);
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
        let peaks = a.rdf.peaks_over_l();
        assert_eq!(peaks.len(), 3);
        for (x, e) in peaks.iter().zip([1.0, 3f64.sqrt(), 2.0]) {
            assert!((x - e).abs() <= 0.01, "{peaks:?}");
        }
        assert!(a.rdf.n_reference > 0);
        // f = Fn/⟨Fn⟩ of an exponential is again exponential, with k ≈ 1.
        let c = &a.contacts.forces;
        let k = c.k().unwrap();
        let ci = c.k_ci95().unwrap();
        assert!(ci[0] < k && k < ci[1]);
        assert!((k - 1.0).abs() < 0.15, "k = {k}");
        assert!((c.k_mle.get().unwrap() - 1.0).abs() < 0.15);
        assert_eq!(c.shape_type.get(), Some(ShapeType::B));
        // Z: 3 bonds per site minus the boundary ones, times 2 over N; < 6.
        let z = a.structure.coordination_number.get().unwrap();
        assert!((z - 2.0 * c.n as f64 / p.particles.len() as f64).abs() < 1e-12);
        assert!(z > 5.0 && z < 6.0, "Z = {z}");
        // ⟨i⟩ = 1.
        let mean_i = a.stress_invariant.iter().sum::<f64>() / a.stress_invariant.len() as f64;
        assert!((mean_i - 1.0).abs() < 1e-12);
        assert!(a.structure.packing_fraction.get().unwrap() > 0.0);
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
        let peaks = a.rdf.peaks_over_l();
        assert_eq!(peaks.len(), 3, "{:?}", a.missing());
        for (x, e) in peaks.iter().zip([1.0, 2f64.sqrt(), 3f64.sqrt()]) {
            assert!((x - e).abs() <= 0.01, "{peaks:?}");
        }
        // 10 layers (iy = 10..=19) of the columns within 5 L of the axis.
        let columns = (-5..=5_i32)
            .flat_map(|i| (-5..=5_i32).map(move |j| i * i + j * j))
            .filter(|&r2| r2 <= 25)
            .count();
        assert_eq!(a.rdf.n_reference, 10 * columns);
        let phi = n as f64 * v / (std::f64::consts::PI * radius * radius * height);
        assert!((a.structure.packing_fraction.get().unwrap() - phi).abs() < 1e-12);
        // No contacts: no force statistics, every particle a rattler.
        assert_eq!(a.structure.rattler_fraction.get(), Some(1.0));
        assert!(a.contacts.forces.tail.reason().is_some());
    }

    #[test]
    fn bad_input_and_walls() {
        let mut p = packing(vec![particle([0.1, 0.1, 0.0], 6.5e-8)]);
        let mut inp = input(Domain::ThreeD);
        inp.nominal_length = f64::NAN;
        let a = analyze(&p, &inp);
        assert_finite(&a);
        let phi = |a: &Analysis| a.structure.packing_fraction.reason().unwrap().to_string();
        assert!(a.rdf.curve.reason().unwrap().contains("nominal length"));
        assert!(phi(&a).contains("no bottom and top"));
        // A box where a 3D cylinder is expected.
        p.walls = box_walls(0.2, 0.2, None);
        let a = analyze(&p, &input(Domain::ThreeD));
        assert!(a.rdf.curve.reason().unwrap().contains("cylinder"));
        assert!(phi(&a).contains("cylinder"));
    }
}
