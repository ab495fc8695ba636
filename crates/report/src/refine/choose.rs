//! Which runs a refinement round adds (docs/operations.md, "Refining a
//! campaign"). Pure functions of the current results, so that the choice
//! can be tested on synthetic k(Ψ) without any simulation.
//!
//! **Ψ_crit** ([`psi_crit_picks`]). With a breakpoint fit whose status is
//! ok, each pick is the candidate Ψ (a grid over Ψ_crit's current 95 %
//! profile interval, and the Ψ values already run inside it) whose run is
//! expected to narrow that interval most per planned hour: the candidate's
//! run is added at the fitted value `k(Ψ)` (the expectation of the next
//! result under the current fit), the hinge is refitted, and the gain is
//! the interval's width before minus after, over the run's planned hours.
//! Picks are greedy: the next one sees the expected points of the earlier
//! ones. Without a usable fit, the picks are midpoints between the
//! neighbouring Ψ values whose mean k differ most, largest change first.
//!
//! **k** ([`k_picks`]): further seeds where k's 95 % interval over the
//! runs at a Ψ is widest (no interval yet counts as widest); after each
//! pick that Ψ's expected width shrinks by `sqrt(m / (m + 1))`.

use crate::fit_status::breakpoint_status;
use crate::fits::{FitPoint, PSI_TOLERANCE, distinct_psi, fit_breakpoint};

/// Candidate Ψ values across Ψ_crit's interval, ends included.
pub const CANDIDATES_ACROSS_INTERVAL: usize = 9;
/// New Ψ values are rounded to this step [-].
pub const PSI_STEP: f64 = 1e-3;
/// Seed of the refits (their bootstrap is not used: only the profile
/// interval, which is deterministic).
const REFIT_SEED: u64 = 1;

/// One run a round adds: where, and why in words.
#[derive(Debug, Clone, PartialEq)]
pub struct Pick {
    /// Sphericity of the new run [-].
    pub psi: f64,
    /// Why this Ψ, for the round's record and the dry run.
    pub reason: String,
    /// Expected width of Ψ_crit's interval after this and the earlier
    /// picks (Ψ_crit target with a fit only) [-].
    pub expected_width: Option<f64>,
}

/// Ψ_crit and its 95 % profile interval where the breakpoint fit of
/// `points` is usable (the report's rule: enough points, Ψ groups on both
/// sides, a positive slope), else why not.
pub fn psi_crit_interval(points: &[FitPoint]) -> Result<(f64, [f64; 2]), String> {
    let fit = fit_breakpoint(points, 0, REFIT_SEED)?;
    let psis = distinct_values(points);
    let status = breakpoint_status(&fit, &psis);
    if !status.is_ok() {
        return Err(status.describe());
    }
    let ci = fit
        .profile_ci95
        .ok_or("the breakpoint's profile interval is undefined")?;
    Ok((fit.psi_crit, ci))
}

/// Up to `n` runs that narrow Ψ_crit's interval most per planned hour;
/// `hours(Ψ)` is the planned cost of one run at Ψ, `None` where no run can
/// be built there (outside the shape's range), and such Ψ are skipped.
pub fn psi_crit_picks(
    points: &[FitPoint],
    hours: &dyn Fn(f64) -> Option<f64>,
    n: usize,
) -> Result<Vec<Pick>, String> {
    if distinct_psi(points.iter().map(|p| p.psi)) < 2 {
        return Err(format!(
            "k is known at {} distinct Ψ: refining needs at least 2",
            distinct_psi(points.iter().map(|p| p.psi))
        ));
    }
    match psi_crit_interval(points) {
        Ok((psi_crit, ci)) => Ok(narrowing_picks(points, psi_crit, ci, hours, n)),
        Err(why) => Ok(bracketing_picks(points, hours, n, &why)),
    }
}

/// Greedy picks over the interval `ci` of a usable fit.
fn narrowing_picks(
    points: &[FitPoint],
    psi_crit: f64,
    ci: [f64; 2],
    hours: &dyn Fn(f64) -> Option<f64>,
    n: usize,
) -> Vec<Pick> {
    let mut candidates: Vec<f64> = (0..CANDIDATES_ACROSS_INTERVAL)
        .map(|j| {
            let t = j as f64 / (CANDIDATES_ACROSS_INTERVAL - 1) as f64;
            round_psi(ci[0] + t * (ci[1] - ci[0]))
        })
        .chain(
            distinct_values(points)
                .into_iter()
                .filter(|&p| p >= ci[0] && p <= ci[1]),
        )
        .filter(|&p| hours(p).is_some_and(|h| h > 0.0 && h.is_finite()))
        .collect();
    candidates.sort_by(f64::total_cmp);
    candidates.dedup_by(|a, b| (*a - *b).abs() < PSI_TOLERANCE);
    let mut data = points.to_vec();
    let mut width = ci[1] - ci[0];
    let mut picks = Vec::new();
    for _ in 0..n {
        let Ok(fit) = fit_breakpoint(&data, 0, REFIT_SEED) else {
            break;
        };
        // (gain per hour, distance to Ψ_crit, Ψ, width after).
        let mut best: Option<(f64, f64, f64, f64)> = None;
        for &psi in &candidates {
            let mut trial = data.clone();
            trial.push(FitPoint {
                psi,
                k: fit.eval(psi),
            });
            let Some(after) = fit_breakpoint(&trial, 0, REFIT_SEED)
                .ok()
                .and_then(|f| f.profile_ci95)
                .map(|c| c[1] - c[0])
            else {
                continue;
            };
            let Some(h) = hours(psi) else { continue };
            let gain = (width - after) / h;
            let distance = (psi - psi_crit).abs();
            let better = best.is_none_or(|(g, d, _, _)| {
                gain > g + 1e-12 || ((gain - g).abs() <= 1e-12 && distance < d)
            });
            if better {
                best = Some((gain, distance, psi, after));
            }
        }
        let Some((gain, _, psi, after)) = best else {
            break;
        };
        picks.push(Pick {
            psi,
            reason: format!(
                "inside Ψ_crit's interval [{:.3}, {:.3}] (Ψ_crit = {psi_crit:.3}): expected to narrow it from {width:.3} to {after:.3} ({:.3} per planned hour)",
                ci[0],
                ci[1],
                gain.max(0.0)
            ),
            expected_width: Some(after),
        });
        data.push(FitPoint {
            psi,
            k: fit.eval(psi),
        });
        width = after;
    }
    picks
}

/// Midpoints between the neighbouring Ψ whose mean k differ most, when
/// the breakpoint cannot be fitted yet (`why`).
fn bracketing_picks(
    points: &[FitPoint],
    hours: &dyn Fn(f64) -> Option<f64>,
    n: usize,
    why: &str,
) -> Vec<Pick> {
    let means = mean_k_by_psi(points);
    let mut gaps: Vec<(f64, f64, f64)> = means
        .windows(2)
        .map(|w| ((w[1].1 - w[0].1).abs(), w[0].0, w[1].0))
        .collect();
    // Largest change of k first; equal changes: the lower Ψ first.
    gaps.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)));
    let mut picks: Vec<Pick> = Vec::new();
    for (dk, lo, hi) in gaps {
        if picks.len() == n {
            break;
        }
        let mid = round_psi(0.5 * (lo + hi));
        let new = (mid - lo).abs() > PSI_TOLERANCE && (hi - mid).abs() > PSI_TOLERANCE;
        if !new || hours(mid).is_none() {
            continue;
        }
        picks.push(Pick {
            psi: mid,
            reason: format!(
                "Ψ_crit not fitted ({why}): between Ψ = {lo:.3} and {hi:.3}, where mean k changes most ({dk:.3})"
            ),
            expected_width: None,
        });
    }
    picks
}

/// Up to `n` further seeds at the Ψ whose k interval is widest;
/// `widths` holds each Ψ with its number of runs and the width of its 95 %
/// interval of k (`None`: no interval yet).
pub fn k_picks(widths: &[(f64, usize, Option<f64>)], n: usize) -> Vec<Pick> {
    let mut state: Vec<(f64, usize, f64)> = widths
        .iter()
        .map(|&(psi, m, w)| (psi, m, w.filter(|w| w.is_finite()).unwrap_or(f64::INFINITY)))
        .collect();
    let mut picks = Vec::new();
    for _ in 0..n {
        // Widest first; equal widths (e.g. none yet): fewer runs, then lower Ψ.
        let Some(i) = (0..state.len()).max_by(|&a, &b| {
            let (pa, ma, wa) = state[a];
            let (pb, mb, wb) = state[b];
            wa.total_cmp(&wb).then(mb.cmp(&ma)).then(pb.total_cmp(&pa))
        }) else {
            break;
        };
        let (psi, m, w) = state[i];
        picks.push(Pick {
            psi,
            reason: if w.is_finite() {
                format!("k's 95 % interval at Ψ = {psi:.3} is the widest ({w:.3}, {m} runs)")
            } else {
                format!("k at Ψ = {psi:.3} has no interval yet ({m} runs)")
            },
            expected_width: None,
        });
        let shrink = if m == 0 {
            1.0
        } else {
            (m as f64 / (m + 1) as f64).sqrt()
        };
        state[i] = (psi, m + 1, w * shrink);
    }
    picks
}

/// Ψ rounded to [`PSI_STEP`], as the nearest double to the decimal (0.474,
/// not 474 × 0.001 = 0.47400000000000003), so that a new Ψ reads in run
/// labels and campaign files as it was chosen.
pub fn round_psi(psi: f64) -> f64 {
    let per_unit = (1.0 / PSI_STEP).round();
    (psi * per_unit).round() / per_unit
}

/// Distinct Ψ of the points, increasing.
fn distinct_values(points: &[FitPoint]) -> Vec<f64> {
    mean_k_by_psi(points).into_iter().map(|(p, _)| p).collect()
}

/// (Ψ, mean k) per distinct Ψ, increasing.
fn mean_k_by_psi(points: &[FitPoint]) -> Vec<(f64, f64)> {
    let mut sorted = points.to_vec();
    sorted.sort_by(|a, b| a.psi.total_cmp(&b.psi));
    let mut out: Vec<(f64, f64, usize)> = Vec::new();
    for p in sorted {
        match out.last_mut() {
            Some((psi, sum, m)) if (*psi - p.psi).abs() < PSI_TOLERANCE => {
                *sum += p.k;
                *m += 1;
            }
            _ => out.push((p.psi, p.k, 1)),
        }
    }
    out.into_iter()
        .map(|(psi, sum, m)| (psi, sum / m as f64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fits::hinge;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The paper's stars: plateau 1.38 above Ψ_crit = 0.70, falling to
    /// 0.87 at Ψ = 0.42 (slope 0.51 / 0.28).
    fn paper_like(psi: f64) -> f64 {
        hinge(psi, 0.70, 1.38, 0.51 / 0.28)
    }

    fn gauss(rng: &mut ChaCha8Rng, sd: f64) -> f64 {
        let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
        let u2: f64 = rng.gen_range(0.0..1.0);
        sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Planned hours of a run at Ψ: long stars cost more (as the plan
    /// says: N and steps grow as Ψ falls).
    fn hours(psi: f64) -> Option<f64> {
        (0.40..=1.0).contains(&psi).then(|| 0.2 / psi.powi(3))
    }

    const GRID: [f64; 7] = [0.995, 0.86, 0.702, 0.619, 0.53, 0.461, 0.419];

    fn measured(psis: &[f64], seeds: usize, rng: &mut ChaCha8Rng, sd: f64) -> Vec<FitPoint> {
        psis.iter()
            .flat_map(|&psi| std::iter::repeat_n(psi, seeds))
            .map(|psi| FitPoint {
                psi,
                k: paper_like(psi) + gauss(rng, sd),
            })
            .collect()
    }

    /// Rounds of 4 runs on the paper's grid with one seed per Ψ (as the
    /// demo) and noise of sd 0.05 in k (about the seed scatter of the
    /// equivalence runs): Ψ_crit's interval narrows below 0.05 and holds
    /// the true 0.70 within a budget of 32 runs, for each of 4 noise
    /// realisations (starting widths 0.06–0.35); every pick lies inside the
    /// interval it was chosen from.
    #[test]
    fn rounds_converge_on_a_known_breakpoint_within_the_budget() {
        for realisation in 0..4 {
            let mut rng = ChaCha8Rng::seed_from_u64(100 + realisation);
            let mut points = measured(&GRID, 1, &mut rng, 0.05);
            let (_, start) = psi_crit_interval(&points).unwrap();
            let mut added = 0;
            let (psi_crit, ci) = loop {
                let (psi_crit, ci) = psi_crit_interval(&points).unwrap();
                if ci[1] - ci[0] < 0.05 || added >= 32 {
                    break (psi_crit, ci);
                }
                let picks = psi_crit_picks(&points, &hours, 4).unwrap();
                assert_eq!(picks.len(), 4);
                for p in &picks {
                    assert!(
                        p.psi >= ci[0] - PSI_STEP && p.psi <= ci[1] + PSI_STEP,
                        "{p:?} outside {ci:?}"
                    );
                }
                added += picks.len();
                points.extend(measured(
                    &picks.iter().map(|p| p.psi).collect::<Vec<_>>(),
                    1,
                    &mut rng,
                    0.05,
                ));
            };
            assert!(
                ci[1] - ci[0] < 0.05,
                "realisation {realisation}: width {:.3} after {added} runs (start {start:?})",
                ci[1] - ci[0]
            );
            assert!(
                ci[0] <= 0.70 && 0.70 <= ci[1],
                "realisation {realisation}: {ci:?} misses 0.70 (Ψ_crit {psi_crit:.3})"
            );
            assert!(added > 0 && start[1] - start[0] > ci[1] - ci[0]);
        }
    }

    /// A rounded Ψ is the decimal it names.
    #[test]
    fn rounded_psi_reads_as_its_decimal() {
        assert_eq!(round_psi(0.4741).to_string(), "0.474");
        assert_eq!(round_psi(0.6155).to_string(), "0.616");
        assert_eq!(round_psi(0.419 + 0.055).to_string(), "0.474");
    }

    /// The picks spend at most the round's size.
    #[test]
    fn a_round_never_adds_more_than_asked() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let points = measured(&GRID, 3, &mut rng, 0.05);
        for n in [0, 1, 3] {
            assert!(psi_crit_picks(&points, &hours, n).unwrap().len() <= n);
            assert_eq!(psi_crit_picks(&points, &hours, n).unwrap().len(), n);
        }
    }

    /// Without a usable fit (three Ψ: the hinge needs Ψ groups on both
    /// sides), the pick is halfway across the largest change of k.
    #[test]
    fn without_a_fit_the_largest_change_of_k_is_bracketed() {
        let points: Vec<FitPoint> = [(0.5, 0.9), (0.8, 1.38), (0.95, 1.37)]
            .iter()
            .map(|&(psi, k)| FitPoint { psi, k })
            .collect();
        assert!(psi_crit_interval(&points).is_err());
        let picks = psi_crit_picks(&points, &hours, 2).unwrap();
        assert_eq!(picks.len(), 2);
        assert!((picks[0].psi - 0.65).abs() < 1e-9, "{picks:?}");
        assert!((picks[1].psi - 0.875).abs() < 1e-9, "{picks:?}");
        assert!(
            picks[0].reason.contains("not fitted"),
            "{}",
            picks[0].reason
        );
    }

    /// One Ψ is not enough to refine anything.
    #[test]
    fn a_single_psi_is_refused_with_the_reason() {
        let points = vec![FitPoint { psi: 0.7, k: 1.3 }, FitPoint { psi: 0.7, k: 1.2 }];
        let e = psi_crit_picks(&points, &hours, 2).unwrap_err();
        assert!(e.contains("1 distinct Ψ"), "{e}");
    }

    /// Ψ values where no run can be built are never proposed.
    #[test]
    fn unbuildable_psi_are_skipped() {
        let points: Vec<FitPoint> = [(0.5, 0.9), (0.8, 1.38), (0.95, 1.37)]
            .iter()
            .map(|&(psi, k)| FitPoint { psi, k })
            .collect();
        let only_high = |psi: f64| (psi > 0.7).then_some(1.0);
        let picks = psi_crit_picks(&points, &only_high, 2).unwrap();
        assert_eq!(picks.len(), 1, "{picks:?}");
        assert!((picks[0].psi - 0.875).abs() < 1e-9);
    }

    /// Seeds go first where there is no interval, then to the widest,
    /// whose width then shrinks with the added run.
    #[test]
    fn k_target_fills_the_widest_intervals_first() {
        let widths = [(0.5, 3, Some(0.30)), (0.7, 1, None), (0.86, 3, Some(0.10))];
        let picks = k_picks(&widths, 4);
        let psis: Vec<f64> = picks.iter().map(|p| p.psi).collect();
        // 0.7 has no interval: it stays the widest until its new runs'
        // results give it one.
        assert_eq!(psis[0], 0.7);
        assert_eq!(psis[1], 0.7);
        let widths = [(0.5, 3, Some(0.30)), (0.86, 3, Some(0.10))];
        let psis: Vec<f64> = k_picks(&widths, 4).iter().map(|p| p.psi).collect();
        // 0.30 → 0.26 → 0.232 → 0.212: still wider than 0.10.
        assert_eq!(psis, vec![0.5, 0.5, 0.5, 0.5]);
        let widths = [(0.5, 1, Some(0.12)), (0.86, 3, Some(0.10))];
        let psis: Vec<f64> = k_picks(&widths, 2).iter().map(|p| p.psi).collect();
        // 0.12 → 0.085 < 0.10.
        assert_eq!(psis, vec![0.5, 0.86]);
    }
}
