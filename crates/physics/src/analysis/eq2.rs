//! `k_eq2`: the tail exponent as a reader of the paper would fit its Eq. 2
//! (docs/physics.md, "k comparable with the paper").
//!
//! The paper obtains k "by fitting the exponential tail (f > 1) of the
//! different P(f)'s with Eq. (2)" and quotes 95 % confidence bounds of
//! about ±0.025, which is what a curve-fitting tool reports for an
//! unweighted nonlinear least-squares fit of `P(f) = A e^{−k f}` to the
//! histogram. So `k_eq2` is exactly that: every bin of the 50-bin histogram
//! with centre `f > 1` (empty ones included, as a histogram handed to a
//! fitting tool has them), its density `P_b` against `A e^{−k f_b}`,
//! unweighted; `A` is solved in closed form for each k (variable
//! projection: `A(k) = Σ P_b g_b / Σ g_b²`, `g_b = e^{−k f_b}`) and the
//! residual is minimised over k by golden-section search on [0.05, 10]
//! after a coarse scan. The 95 % interval is `k ± t_{0.975, n−2} se(k)`,
//! `se` from the Gauss–Newton covariance `s² (JᵀJ)⁻¹`,
//! `s² = Σ r² / (n − 2)`.
//!
//! Unweighted, the few bins just above f = 1 decide the fit and the tail
//! hardly counts, so on the same histogram `k_eq2` differs from `k` (which
//! weights every bin by its Poisson information): on Mueth's own curve
//! (a, b, β = 3, 0.75, 1.5) the two give the values the report prints
//! beside "Mueth β = 1.5".

use super::fit::t_975;
use super::forces::Histogram;

/// Bins must have centre `f >` this [-].
const EQ2_START: f64 = 1.0;
/// Search range of k [-].
const K_RANGE: (f64, f64) = (0.05, 10.0);

/// A fit of `A e^{−k f}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eq2Fit {
    pub k: f64,
    pub stderr: f64,
    pub ci95: [f64; 2],
    pub amplitude: f64,
    pub n_bins: usize,
}

/// Residual sum of squares and `A` at `k`.
fn residual(points: &[(f64, f64)], k: f64) -> (f64, f64) {
    let (mut num, mut den) = (0.0, 0.0);
    for &(f, p) in points {
        let g = (-k * f).exp();
        num += p * g;
        den += g * g;
    }
    let a = if den > 0.0 { num / den } else { 0.0 };
    let rss = points
        .iter()
        .map(|&(f, p)| (p - a * (-k * f).exp()).powi(2))
        .sum();
    (rss, a)
}

/// `k_eq2` of `hist` (module doc).
pub fn k_eq2(hist: &Histogram) -> Result<Eq2Fit, String> {
    let points: Vec<(f64, f64)> = hist
        .bin_centres
        .iter()
        .zip(&hist.densities)
        .filter(|(f, p)| **f > EQ2_START && f.is_finite() && p.is_finite())
        .map(|(f, p)| (*f, *p))
        .collect();
    let n = points.len();
    if n < 3 || points.iter().all(|&(_, p)| p <= 0.0) {
        return Err(format!(
            "{n} bins with f > 1, none with a count, or fewer than 3: no fit of Eq. 2"
        ));
    }
    // Coarse scan, then golden section around the best grid point.
    let grid: Vec<f64> = (0..=200)
        .map(|i| K_RANGE.0 * (K_RANGE.1 / K_RANGE.0).powf(i as f64 / 200.0))
        .collect();
    let best = (0..grid.len())
        .min_by(|&i, &j| {
            residual(&points, grid[i])
                .0
                .total_cmp(&residual(&points, grid[j]).0)
        })
        .unwrap_or(0);
    let (mut lo, mut hi) = (
        grid[best.saturating_sub(1)],
        grid[(best + 1).min(grid.len() - 1)],
    );
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..100 {
        let (x1, x2) = (hi - ratio * (hi - lo), lo + ratio * (hi - lo));
        if residual(&points, x1).0 < residual(&points, x2).0 {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    let k = 0.5 * (lo + hi);
    let (rss, a) = residual(&points, k);
    // JᵀJ with J = [∂/∂A, ∂/∂k] = [g, −A f g].
    let (mut jaa, mut jak, mut jkk) = (0.0, 0.0, 0.0);
    for &(f, _) in &points {
        let g = (-k * f).exp();
        let dk = -a * f * g;
        jaa += g * g;
        jak += g * dk;
        jkk += dk * dk;
    }
    let det = jaa * jkk - jak * jak;
    let dof = n - 2;
    let s2 = rss / dof as f64;
    if !(det > 0.0 && det.is_finite()) {
        return Err("singular fit of Eq. 2".into());
    }
    let stderr = (s2 * jaa / det).sqrt();
    let t = t_975(dof).ok_or("no Student-t quantile")?;
    Ok(Eq2Fit {
        k,
        stderr,
        ci95: [k - t * stderr, k + t * stderr],
        amplitude: a,
        n_bins: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::forces::force_histogram;

    /// Densities exactly `A e^{−k f}` on the bin centres: the fit returns
    /// k to 1e-6 and a vanishing error.
    #[test]
    fn an_exact_exponential_gives_its_k() {
        for k in [0.8, 1.3, 1.8] {
            let mut h = force_histogram(&[]);
            h.densities = h.bin_centres.iter().map(|f| 2.0 * (-k * f).exp()).collect();
            let fit = k_eq2(&h).unwrap();
            assert!((fit.k - k).abs() < 1e-6, "{k}: {fit:?}");
            assert!((fit.amplitude - 2.0).abs() < 1e-5, "{fit:?}");
            assert!(fit.stderr < 1e-6, "{fit:?}");
            assert_eq!(fit.n_bins, 45);
        }
    }

    /// Two exponentials (a steep one near f = 1, a slow one in the tail):
    /// the unweighted fit follows the large densities near f = 1, so it
    /// lands near the steep exponent (within 0.15 of 2.0), far from the
    /// slow tail's 0.8 — the behaviour the module doc warns about.
    #[test]
    fn the_unweighted_fit_follows_the_bins_near_f_1() {
        let mut h = force_histogram(&[]);
        h.densities = h
            .bin_centres
            .iter()
            .map(|f| (-2.0 * f).exp() + 0.01 * (-0.8 * f).exp())
            .collect();
        let fit = k_eq2(&h).unwrap();
        assert!((fit.k - 2.0).abs() < 0.15, "{fit:?}");
    }

    #[test]
    fn an_empty_histogram_is_refused() {
        assert!(k_eq2(&force_histogram(&[])).is_err());
    }
}
