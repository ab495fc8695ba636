//! Aggregation of the runs of one (domain, shape, Ψ) over their seeds.
//!
//! - Scalars (N, φ, Z, k, k_MLE, Mueth a, b, β, RDF peaks): mean over the
//!   runs that have them, and the sample standard deviation (n − 1) where
//!   the report shows a spread.
//! - **Pooled k and its 95 % interval**: inverse-variance weighting of the
//!   runs' k with their fit standard errors, `k̂ = Σ w k / Σ w`,
//!   `w = 1/se²`, `se(k̂) = (Σ w)^{-1/2}`. Seeds scatter more than the
//!   per-run errors say, so the error is inflated by the Birge ratio
//!   `R = sqrt(χ²/(n − 1))` when `R > 1` (then the quantile is Student-t
//!   with n − 1 dof, the scale having been estimated; else 1.96). Without
//!   per-run errors: mean ± `t_{0.975,n−1}` sd/√n; a single run keeps its
//!   own interval.
//! - Shape type: the strict majority of the runs' A/B, else "mixed".
//! - `f_max`, `i_max`: the largest over the runs.
//! - P(f), P(i): the runs' histogram counts summed (same bins), densities
//!   `counts / (total · width)`; G(r): the runs' curves averaged with
//!   weights `N_ref` (RDF reference particles), which pools the pair
//!   counts when the number densities agree.

use std::collections::BTreeMap;

use serde::Serialize;

use super::fits::PSI_TOLERANCE;
use super::paper::{Interlock, aspect_ratio, interlocking_distances};
use super::records::{RunRecord, domain_rank, shape_rank};
use granular_physics::analysis::fit::ShapeType;
use granular_physics::analysis::fit::t_975;
use granular_physics::analysis::forces::Histogram;
use granular_physics::geometry::{Domain, ShapeKind};

/// A histogram pooled over seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct PooledHistogram {
    /// Bin centres [-].
    pub bin_centres: Vec<f64>,
    /// Probability density [-].
    pub densities: Vec<f64>,
    pub counts: Vec<u64>,
    pub total: u64,
    /// Runs pooled.
    pub n_runs: usize,
}

/// G(r) averaged over seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanRdf {
    /// `r/L` [-].
    pub r_over_l: Vec<f64>,
    pub g: Vec<f64>,
    pub n_runs: usize,
}

/// Counts of the runs' P(f) shape types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct TypeCounts {
    #[serde(rename = "A")]
    pub a: usize,
    #[serde(rename = "B")]
    pub b: usize,
}

/// Mean Mueth parameters (Eq. 1) [-].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MuethMean {
    pub a: f64,
    pub b: f64,
    pub beta: f64,
    pub n_runs: usize,
}

/// One sphericity of one (domain, shape): its runs, aggregated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PsiPoint {
    /// Sphericity Ψ [-].
    pub psi: f64,
    /// How its packings were made and measured (`RunRecord::protocol`);
    /// all its runs share it.
    pub protocol: String,
    /// L/d [-].
    pub aspect_ratio: Option<f64>,
    /// Finished runs (results) at this Ψ.
    pub n_runs: usize,
    /// Of them, runs added by `campaign refine` rounds.
    pub refined_runs: usize,
    pub seeds: Vec<u64>,
    /// Mean number of particles.
    pub n_particles: Option<f64>,
    /// Packing fraction φ, mean and sd [-].
    pub packing_fraction: Option<f64>,
    pub packing_fraction_sd: Option<f64>,
    /// Coordination number Z, mean and sd [-].
    pub coordination_number: Option<f64>,
    pub coordination_number_sd: Option<f64>,
    /// Runs with a tail exponent.
    pub k_runs: usize,
    /// The runs' k, in seed order [-].
    pub k_values: Vec<f64>,
    /// Mean and sd of k over seeds [-].
    pub k_mean: Option<f64>,
    pub k_sd: Option<f64>,
    /// Pooled k, its standard error and 95 % interval [-].
    pub k_pooled: Option<f64>,
    pub k_pooled_se: Option<f64>,
    pub k_ci95: Option<[f64; 2]>,
    /// How `k_ci95` was obtained.
    pub k_ci95_method: Option<String>,
    /// Mean unbinned maximum-likelihood k [-].
    pub k_mle_mean: Option<f64>,
    /// Mean k_eq2 over seeds [-].
    pub k_eq2_mean: Option<f64>,
    /// Mean k over each fit window `f > f_min`: `(f_min, k)` [-].
    pub k_window_mean: Vec<(f64, Option<f64>)>,
    /// Pooled k of the particle pairs' P(f) and its 95 % interval (same
    /// method as `k_pooled`) [-].
    pub k_pairs_pooled: Option<f64>,
    pub k_pairs_ci95: Option<[f64; 2]>,
    /// Mean element contacts per force-carrying particle pair.
    pub elements_per_pair_mean: Option<f64>,
    /// Mean total weight over the target force [-].
    pub weight_over_load: Option<f64>,
    /// Runs whose upper and lower halves' k differ beyond their intervals.
    pub depth_gradient_runs: usize,
    pub mueth: Option<MuethMean>,
    /// "A", "B", "mixed" or null.
    pub shape_type: Option<String>,
    pub shape_type_counts: TypeCounts,
    /// Mean positions of the first RDF peaks and their uncertainties
    /// (`mean_peaks`), `r/L` [-].
    pub rdf_peaks_over_l: Vec<f64>,
    pub rdf_peaks_sd_over_l: Vec<f64>,
    /// Analytic interlocking distances over L.
    pub interlocking: Vec<Interlock>,
    /// Largest f and i over the runs [-].
    pub f_max: Option<f64>,
    pub i_max: Option<f64>,
    /// Pooled P(f), P(i) and mean G(r) (figures and CSV, not the JSON).
    #[serde(skip)]
    pub pf: Option<PooledHistogram>,
    #[serde(skip)]
    pub pf_pairs: Option<PooledHistogram>,
    #[serde(skip)]
    pub pi: Option<PooledHistogram>,
    #[serde(skip)]
    pub rdf: Option<MeanRdf>,
}

/// Mean of the values, if any.
pub fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Sample standard deviation (n − 1), for two or more values.
pub fn sample_sd(values: &[f64]) -> Option<f64> {
    let m = mean(values)?;
    let n = values.len();
    (n >= 2).then(|| (values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt())
}

fn collect(runs: &[&RunRecord], f: impl Fn(&RunRecord) -> Option<f64>) -> Vec<f64> {
    runs.iter().filter_map(|r| f(r)).collect()
}

/// One run's tail exponent with its standard error and interval.
type KOfRun = fn(&RunRecord) -> (Option<f64>, Option<f64>, Option<[f64; 2]>);

/// The element-contact k (the paper's).
fn k_of_elements(r: &RunRecord) -> (Option<f64>, Option<f64>, Option<[f64; 2]>) {
    (r.k(), r.k_stderr(), r.k_ci95())
}

/// The particle-pair k.
fn k_of_pairs(r: &RunRecord) -> (Option<f64>, Option<f64>, Option<[f64; 2]>) {
    (r.k_pairs(), r.k_pairs_stderr(), r.k_pairs_ci95())
}

/// Pooled k, its standard error, 95 % interval and method (module doc).
fn pooled_k(
    runs: &[&RunRecord],
    of: KOfRun,
) -> (Option<f64>, Option<f64>, Option<[f64; 2]>, Option<String>) {
    let weighted: Vec<(f64, f64)> = runs
        .iter()
        .filter_map(|r| of(r).0.zip(of(r).1))
        .map(|(k, se)| (k, 1.0 / (se * se)))
        .filter(|(_, w)| w.is_finite() && *w > 0.0)
        .collect();
    let ks = collect(runs, |r| of(r).0);
    if !weighted.is_empty() {
        let sw: f64 = weighted.iter().map(|(_, w)| w).sum();
        let k = weighted.iter().map(|(k, w)| k * w).sum::<f64>() / sw;
        let n = weighted.len();
        let chi2: f64 = weighted.iter().map(|(x, w)| w * (x - k).powi(2)).sum();
        let birge = if n >= 2 {
            (chi2 / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let (se, q, method) = if birge > 1.0 {
            let t = t_975(n - 1).unwrap_or(1.959964);
            (sw.powf(-0.5) * birge, t, "inverse-variance, Birge-inflated")
        } else {
            (sw.powf(-0.5), 1.959964, "inverse-variance")
        };
        return (
            Some(k),
            Some(se),
            Some([k - q * se, k + q * se]),
            Some(method.into()),
        );
    }
    match ks.len() {
        0 => (None, None, None, None),
        1 => {
            let ci = runs.iter().find_map(|r| of(r).0.and(of(r).2));
            (
                Some(ks[0]),
                None,
                ci,
                ci.map(|_| "the run's own fit".into()),
            )
        }
        n => {
            let (m, sd) = (mean(&ks), sample_sd(&ks));
            let se = sd.map(|s| s / (n as f64).sqrt());
            let ci = m
                .zip(se)
                .zip(t_975(n - 1))
                .map(|((m, se), t)| [m - t * se, m + t * se]);
            (m, se, ci, Some("mean ± t·sd/√n".into()))
        }
    }
}

/// Majority shape type ("mixed" without a strict majority) and counts.
fn majority_type(runs: &[&RunRecord]) -> (Option<String>, TypeCounts) {
    let counts = TypeCounts {
        a: runs
            .iter()
            .filter(|r| r.shape_type() == Some(ShapeType::A))
            .count(),
        b: runs
            .iter()
            .filter(|r| r.shape_type() == Some(ShapeType::B))
            .count(),
    };
    let label = match (counts.a, counts.b) {
        (0, 0) => None,
        (a, b) if a > b => Some("A"),
        (a, b) if b > a => Some("B"),
        _ => Some("mixed"),
    };
    (label.map(str::to_string), counts)
}

/// Sum of the histograms' counts over the runs (those with the first
/// run's bins; others are left out).
pub fn pool_histograms<'a>(hists: impl Iterator<Item = &'a Histogram>) -> Option<PooledHistogram> {
    let mut pooled: Option<PooledHistogram> = None;
    let mut width = 0.0;
    for h in hists {
        let p = pooled.get_or_insert_with(|| {
            width = h.bin_width;
            PooledHistogram {
                bin_centres: h.bin_centres.clone(),
                densities: Vec::new(),
                counts: vec![0; h.counts.len()],
                total: 0,
                n_runs: 0,
            }
        });
        let same_bins = p.bin_centres.len() == h.bin_centres.len()
            && (h.bin_width - width).abs() <= 1e-12 * width;
        if !same_bins {
            continue;
        }
        p.counts
            .iter_mut()
            .zip(&h.counts)
            .for_each(|(c, x)| *c += x);
        p.total += h.total;
        p.n_runs += 1;
    }
    let mut p = pooled?;
    let norm = p.total as f64 * width;
    p.densities = p
        .counts
        .iter()
        .map(|&c| if norm > 0.0 { c as f64 / norm } else { 0.0 })
        .collect();
    Some(p)
}

/// G(r) averaged over the runs with an RDF, weighted by their number of
/// reference particles.
fn mean_rdf(runs: &[&RunRecord]) -> Option<MeanRdf> {
    let weight = |r: &RunRecord| r.n_rdf_reference() as f64;
    let with_rdf: Vec<&RunRecord> = runs
        .iter()
        .copied()
        .filter(|r| r.rdf().is_some() && weight(r) > 0.0)
        .collect();
    let (r0, _) = with_rdf.first()?.rdf()?;
    let mut g = vec![0.0; r0.len()];
    let (mut wsum, mut n_runs) = (0.0, 0);
    for run in &with_rdf {
        let Some((r, gr)) = run.rdf() else { continue };
        if r.len() != r0.len() {
            continue;
        }
        let w = weight(run);
        g.iter_mut().zip(gr).for_each(|(acc, x)| *acc += w * x);
        wsum += w;
        n_runs += 1;
    }
    g.iter_mut().for_each(|x| *x /= wsum);
    Some(MeanRdf {
        r_over_l: r0.to_vec(),
        g,
        n_runs,
    })
}

/// Mean position of each of the first RDF peaks over the runs that have
/// it, and its uncertainty: the larger of the seeds' standard error and
/// the runs' mean own uncertainty over √n.
fn mean_peaks(runs: &[&RunRecord]) -> (Vec<f64>, Vec<f64>) {
    let most = runs
        .iter()
        .map(|r| r.rdf_peaks_over_l().len())
        .max()
        .unwrap_or(0);
    let mut positions = Vec::new();
    let mut sds = Vec::new();
    for i in 0..most {
        let at = collect(runs, |r| r.rdf_peaks_over_l().get(i).copied());
        let Some(m) = mean(&at) else { continue };
        let own = mean(&collect(runs, |r| {
            r.rdf_peaks_over_l()
                .get(i)
                .and(r.rdf_peaks_sd_over_l().get(i).copied())
        }));
        let root_n = (at.len() as f64).sqrt();
        let seeds = sample_sd(&at).map(|sd| sd / root_n);
        positions.push(m);
        sds.push(seeds.unwrap_or(0.0).max(own.unwrap_or(0.0) / root_n));
    }
    (positions, sds)
}

fn mueth_mean(runs: &[&RunRecord]) -> Option<MuethMean> {
    let fits: Vec<_> = runs.iter().filter_map(|r| r.mueth()).collect();
    let n = fits.len() as f64;
    (!fits.is_empty()).then(|| MuethMean {
        a: fits.iter().map(|m| m.a).sum::<f64>() / n,
        b: fits.iter().map(|m| m.b).sum::<f64>() / n,
        beta: fits.iter().map(|m| m.beta).sum::<f64>() / n,
        n_runs: fits.len(),
    })
}

fn largest(values: Vec<f64>) -> Option<f64> {
    values.into_iter().reduce(f64::max)
}

/// Aggregate the runs of one (domain, shape, Ψ, protocol); `runs` is not
/// empty.
pub fn aggregate_point(shape: ShapeKind, runs: &[&RunRecord]) -> PsiPoint {
    // Runs are grouped within 1e-6 in Ψ; their mean is their Ψ.
    let psi = mean(&collect(runs, |r| Some(r.psi))).unwrap_or_default();
    let ks = collect(runs, |r| r.k());
    let phi = collect(runs, |r| r.packing_fraction());
    let z = collect(runs, |r| r.coordination_number());
    let (k_pooled, k_pooled_se, k_ci95, k_ci95_method) = pooled_k(runs, k_of_elements);
    let (k_pairs_pooled, _, k_pairs_ci95, _) = pooled_k(runs, k_of_pairs);
    let (shape_type, shape_type_counts) = majority_type(runs);
    let (rdf_peaks_over_l, rdf_peaks_sd_over_l) = mean_peaks(runs);
    let recorded_ratio = runs.first().map(|r| r.aspect_ratio);
    let ratio = aspect_ratio(shape, psi, recorded_ratio);
    let mut seeds: Vec<u64> = runs.iter().map(|r| r.seed).collect();
    seeds.sort_unstable();
    PsiPoint {
        psi,
        protocol: runs.first().map(|r| r.protocol.clone()).unwrap_or_default(),
        aspect_ratio: ratio,
        n_runs: runs.len(),
        refined_runs: 0,
        seeds,
        n_particles: mean(&collect(runs, |r| Some(r.n_particles as f64))),
        packing_fraction: mean(&phi),
        packing_fraction_sd: sample_sd(&phi),
        coordination_number: mean(&z),
        coordination_number_sd: sample_sd(&z),
        k_runs: ks.len(),
        k_values: ks.clone(),
        k_mean: mean(&ks),
        k_sd: sample_sd(&ks),
        k_pooled,
        k_pooled_se,
        k_ci95,
        k_ci95_method,
        k_mle_mean: mean(&collect(runs, |r| r.k_mle())),
        k_eq2_mean: mean(&collect(runs, |r| r.k_eq2())),
        k_window_mean: granular_physics::analysis::K_WINDOW_STARTS
            .iter()
            .map(|&f_min| {
                let ks = collect(runs, |r| {
                    r.k_window()
                        .iter()
                        .find(|(f, _)| *f == f_min)
                        .and_then(|(_, k)| *k)
                });
                (f_min, mean(&ks))
            })
            .collect(),
        k_pairs_pooled,
        k_pairs_ci95,
        elements_per_pair_mean: mean(&collect(runs, |r| r.elements_per_pair_mean())),
        weight_over_load: mean(&collect(runs, |r| r.weight_over_load)),
        depth_gradient_runs: runs.iter().filter(|r| r.has_depth_gradient()).count(),
        mueth: mueth_mean(runs),
        shape_type,
        shape_type_counts,
        rdf_peaks_over_l,
        rdf_peaks_sd_over_l,
        interlocking: interlocking_distances(shape, ratio),
        f_max: largest(collect(runs, |r| r.f_max())),
        i_max: largest(collect(runs, |r| r.i_max())),
        pf: pool_histograms(runs.iter().filter_map(|r| r.pf_hist())),
        pf_pairs: pool_histograms(runs.iter().filter_map(|r| r.pf_pairs_hist())),
        pi: pool_histograms(runs.iter().filter_map(|r| r.pi_hist())),
        rdf: mean_rdf(runs),
    }
}

/// Runs of one (domain, shape), split by Ψ (increasing) and protocol.
pub struct Series<'a> {
    pub domain: Domain,
    pub shape: ShapeKind,
    pub by_psi: Vec<Vec<&'a RunRecord>>,
}

/// Sort key of an entry: ranked domain, ranked shape.
type EntryKey = ((usize, Domain), (usize, ShapeKind));

/// Group records by (domain, shape) in the paper's order, then by Ψ
/// (within [`PSI_TOLERANCE`]) and protocol: runs made by two protocols at
/// one Ψ are two points, never one mean.
pub fn group_series(records: &[RunRecord]) -> Vec<Series<'_>> {
    let mut by_entry: BTreeMap<EntryKey, Vec<&RunRecord>> = BTreeMap::new();
    for r in records {
        by_entry
            .entry((
                (domain_rank(r.domain), r.domain),
                (shape_rank(r.shape), r.shape),
            ))
            .or_default()
            .push(r);
    }
    by_entry
        .into_iter()
        .map(|(((_, domain), (_, shape)), mut runs)| {
            runs.sort_by(|a, b| {
                a.psi
                    .total_cmp(&b.psi)
                    .then(a.protocol.cmp(&b.protocol))
                    .then(a.seed.cmp(&b.seed))
            });
            let mut by_psi: Vec<Vec<&RunRecord>> = Vec::new();
            for r in runs {
                match by_psi.last_mut() {
                    Some(g)
                        if (g[0].psi - r.psi).abs() < PSI_TOLERANCE
                            && g[0].protocol == r.protocol =>
                    {
                        g.push(r)
                    }
                    _ => by_psi.push(vec![r]),
                }
            }
            Series {
                domain,
                shape,
                by_psi,
            }
        })
        .collect()
}
