//! The figures of one run (`campaign plot RUN`): its P(f) of the element
//! contacts and of the particle pairs with their fits, its P(i), and its
//! packing seen along z coloured by the stress invariant.

use std::path::Path;

use super::distributions::single_pi_figure;
use super::pf_fits::{PanelData, pf_panels_figure};
use super::stress::{StressFigure, StressSnapshot};
use super::{FigureFile, figure_file, ramp};
use crate::aggregate::pool_histograms;
use granular_physics::analysis::fit::Mueth;
use granular_physics::analysis::rdf::RDF_WALL_MARGIN_OVER_L;
use granular_physics::analysis::{Histogram, Measured, force_histogram};
use granular_physics::dem::packing::Packing;
use granular_physics::geometry::Domain;
use granular_physics::run::result::RunResult;

fn params(m: Option<Mueth>) -> Option<(f64, f64, f64)> {
    m.map(|m| (m.a, m.b, m.beta))
}

/// Write `plot_pf`, `plot_pi` and (with the packing) `plot_packing` as PNG
/// and SVG into `dir`.
pub fn write_run_figures(
    result: &RunResult,
    packing: Option<&Packing>,
    dir: &Path,
) -> Result<Vec<FigureFile>, String> {
    let a = &result.analysis;
    let name = format!(
        "{} {} Ψ = {}, seed {}",
        result.domain,
        result.shape.name(),
        result.spec.psi,
        result.seed
    );
    let pooled =
        |h: &Measured<Histogram>| h.value().and_then(|h| pool_histograms(std::iter::once(h)));
    // The element contacts' P(f) is drawn even without forces (every bin
    // 0), as it always was; the pairs' and P(i) only when measured.
    let (elements, pairs) = (&a.contacts.forces, &a.pairs.forces);
    let empty = force_histogram(&[]);
    let elements_hist = pool_histograms(std::iter::once(elements.hist.value().unwrap_or(&empty)));
    let pairs_hist = pooled(&pairs.hist);
    // (what, colour, histogram, k, its interval, Mueth fit) per contact kind.
    let kinds = [
        (
            "element contacts",
            0.15,
            &elements_hist,
            elements.k(),
            elements.k_ci95(),
            elements.mueth.get(),
        ),
        (
            "particle pairs",
            0.6,
            &pairs_hist,
            pairs.k(),
            pairs.k_ci95(),
            pairs.mueth.get(),
        ),
    ];
    let panels = kinds
        .into_iter()
        .filter_map(|(what, tint, hist, k, k_ci95, mueth)| {
            hist.as_ref().map(|h| PanelData {
                label: format!("{what} ({})", h.total),
                colour: ramp(tint),
                hist: h,
                k,
                k_ci95,
                mueth: params(mueth),
            })
        })
        .collect();
    let pf = pf_panels_figure(format!("P(f), {name}"), panels);
    let mut out = vec![figure_file(
        &pf,
        dir,
        "plot_pf".into(),
        format!("P(f), {name}"),
        "The run's normal contact forces over their mean: element (arm-pair) contacts and \
         particle pairs (the vector sum of a pair's element contacts), with Poisson error \
         bars, the tail A e^{−k f} (f > 1) at the run's k and its Mueth et al. fit (paper Eq. 1).",
    )?];
    if let Some(h) = pooled(&a.stress.pi_hist) {
        out.push(figure_file(
            &single_pi_figure(format!("P(i), {name}"), &h),
            dir,
            "plot_pi".into(),
            format!("P(i), {name}"),
            "Distribution of the normalised first stress invariant i = I₁/⟨I₁⟩ (paper Eq. 8).",
        )?);
    }
    if let Some(packing) = packing {
        let invariant = granular_physics::analysis::forces::normalise_by_mean(
            &granular_physics::analysis::stress::first_invariants(packing),
        )
        .unwrap_or_else(|_| vec![0.0; packing.particles.len()]);
        let length = result.aspect_ratio * result.spec.material.diameter;
        let snapshot = StressSnapshot {
            packing: packing.clone(),
            invariant,
            label: name.clone(),
            reference_margin: if result.domain == Domain::ThreeD {
                0.0
            } else {
                RDF_WALL_MARGIN_OVER_L * length
            },
        };
        out.push(figure_file(
            &StressFigure {
                snapshot: &snapshot,
            },
            dir,
            "plot_packing".into(),
            format!("Packing, {name}"),
            "The packing seen along z, each particle coloured by i = I₁/⟨I₁⟩; walls grey, \
             the RDF's reference area dashed (2D and pseudo-2D).",
        )?);
    }
    Ok(out)
}
