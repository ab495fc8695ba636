//! Fits to a normalised force distribution `P(f)` (Conzelmann et al., PRE
//! 2020; docs/spec.md §6):
//!
//! - the exponential tail `P(f) = A e^{−k f}` for `f > 1` (paper Eq. 2), by
//!   weighted least squares on `ln P` ([`tail_exponent`]) and, as a check, by
//!   unbinned maximum likelihood ([`tail_exponent_mle`]);
//! - the Mueth et al. form `P(f) = a (1 − b e^{−f²}) e^{−β f}` (paper Eq. 1),
//!   by weighted non-linear least squares ([`fit_mueth`]);
//! - the shape type A/B of the distribution ([`shape_type`]).
//!
//! Every function returns `Err(reason)` instead of a non-finite number.

use super::lm::{Problem3, levenberg_marquardt};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

use super::forces::Histogram;

/// Fewest tail bins the least-squares fit of Eq. 2 accepts.
pub const MIN_TAIL_BINS: usize = 5;
/// Smallest count a bin needs to enter the least-squares tail fit.
///
/// docs/spec.md §6 asks for the bins with a non-zero count. Bins with counts of a
/// few are both rare (so selected by upward fluctuations: a zero is
/// dropped, a one kept) and far out in f (high leverage); together they
/// bias k by about +0.3 standard errors at k = 1.8. Requiring 5 counts
/// removes that bias; the coverage of the 95 % interval is measured in the
/// module tests.
pub const TAIL_MIN_COUNT: u64 = 5;
/// Reweighting passes of the tail fit at most (it converges in about 3).
const TAIL_MAX_PASSES: usize = 50;
/// Lower end of the tail (paper Eq. 2: `f > 1`) [-].
pub const TAIL_START: f64 = 1.0;
/// Upper end of the truncated exponential of the maximum-likelihood fit [-].
pub const TAIL_END: f64 = 10.0;

/// Least-squares fit of the tail `P(f) = A e^{−k f}` (paper Eq. 2).
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct TailFit {
    /// Decay exponent k [-].
    pub k: f64,
    /// Standard error of k [-].
    pub stderr: f64,
    /// 95 % confidence interval of k: `k ± t_{0.975, n−2} · stderr` [-].
    pub ci95: [f64; 2],
    /// Amplitude A of `A e^{−k f}` (corrected for the bin average) [-].
    pub amplitude: f64,
    /// Bins used.
    pub n_bins: usize,
}

/// Unbinned maximum-likelihood estimate of k for the exponential truncated
/// to `[1, 10]`.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct MleFit {
    /// Decay exponent k [-].
    pub k: f64,
    /// Standard error from the Fisher information, `1/sqrt(n Var_k(f))` [-].
    pub stderr: f64,
    /// Values in `[1, 10]` used.
    pub n: usize,
}

/// Parameters of the Mueth et al. form `a (1 − b e^{−f²}) e^{−β f}`
/// (paper Eq. 1), with their standard errors. All dimensionless.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Mueth {
    pub a: f64,
    pub b: f64,
    pub beta: f64,
    pub a_se: f64,
    pub b_se: f64,
    pub beta_se: f64,
}

/// Shape of `P(f)` (paper Fig. 1): A peaked near `f ≈ 1`, B monotone
/// (maximum in the first bin).
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShapeType {
    A,
    B,
}

impl ShapeType {
    /// "A" or "B", as in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            ShapeType::A => "A",
            ShapeType::B => "B",
        }
    }
}

/// Two-sided 95 % Student-t quantile `t_{0.975, dof}` (`None` for no
/// degree of freedom). The one used by the analysis and the report.
pub fn t_975(dof: usize) -> Option<f64> {
    if dof == 0 {
        return None;
    }
    let q = StudentsT::new(0.0, 1.0, dof as f64)
        .ok()?
        .inverse_cdf(0.975);
    (q.is_finite() && q > 0.0).then_some(q)
}

/// Tail exponent k of paper Eq. 2 by weighted least squares on `ln P`.
///
/// Uses the bins of `hist` with centre `f > 1` and count ≥
/// [`TAIL_MIN_COUNT`]; the model is `ln P = ln A − k f`. Weights are the
/// Poisson counts of the bins, `var(ln P_b) ≈ 1/μ_b`, with `μ_b` the
/// *expected* count `N Δf A e^{−k f_b}` of the current fit, iterated from
/// the observed counts to convergence (iteratively reweighted least
/// squares). Weighting by the observed counts themselves, the plain
/// reading of docs/spec.md §6, correlates weight and noise (a bin that fluctuates
/// up gets more weight), which biases k low by about one standard error
/// and drops the coverage of the interval to ≈ 83 % at k = 1.3 (measured
/// in the module tests); the expected counts do not.
///
/// The standard error is that of weighted regression with the residual
/// variance estimated from the fit, `se(k)² = s² / Σ w (f − f̄)²`,
/// `s² = Σ w r² / (n_bins − 2)`, and the 95 % interval is
/// `k ± t_{0.975, n_bins−2} · se(k)` (Student t). At least
/// [`MIN_TAIL_BINS`] bins are needed.
pub fn tail_exponent(hist: &Histogram) -> Result<TailFit, String> {
    tail_exponent_opts(hist, TAIL_START, TAIL_MIN_COUNT, true)
}

/// [`tail_exponent`] over the bins with centre `f > f_start` (the fit
/// window's sensitivity: `f > 1.5`, `f > 2`).
pub fn tail_exponent_from(hist: &Histogram, f_start: f64) -> Result<TailFit, String> {
    tail_exponent_opts(hist, f_start, TAIL_MIN_COUNT, true)
}

/// [`tail_exponent`] with the window start, the minimum count and the
/// reweighting as options (`reweight = false`: weights are the observed
/// counts).
fn tail_exponent_opts(
    hist: &Histogram,
    f_start: f64,
    min_count: u64,
    reweight: bool,
) -> Result<TailFit, String> {
    let norm = hist.total as f64 * hist.bin_width;
    // (f, ln P, observed count); P = n / (N Δf).
    let pts: Vec<(f64, f64, f64)> = hist
        .bin_centres
        .iter()
        .zip(&hist.counts)
        .filter(|(f, c)| **f > f_start && **c >= min_count.max(1))
        .map(|(f, c)| (*f, (*c as f64 / norm).ln(), *c as f64))
        .collect();
    let n = pts.len();
    if n < MIN_TAIL_BINS {
        return Err(format!(
            "only {n} tail bins (f > {f_start}) with at least {} counts (need {MIN_TAIL_BINS})",
            min_count.max(1)
        ));
    }
    let mut w: Vec<f64> = pts.iter().map(|p| p.2).collect();
    let mut previous = f64::INFINITY;
    let (mut slope, mut intercept, mut chi2, mut sxx) = (0.0, 0.0, 0.0, 0.0);
    for _ in 0..TAIL_MAX_PASSES {
        let sw: f64 = w.iter().sum();
        let fbar = pts.iter().zip(&w).map(|(p, w)| w * p.0).sum::<f64>() / sw;
        let ybar = pts.iter().zip(&w).map(|(p, w)| w * p.1).sum::<f64>() / sw;
        sxx = pts
            .iter()
            .zip(&w)
            .map(|(p, w)| w * (p.0 - fbar).powi(2))
            .sum();
        let sxy: f64 = pts
            .iter()
            .zip(&w)
            .map(|(p, w)| w * (p.0 - fbar) * (p.1 - ybar))
            .sum();
        if !(sxx > 0.0 && sxx.is_finite()) {
            return Err("tail bins do not span a range of f".into());
        }
        slope = sxy / sxx;
        intercept = ybar - slope * fbar;
        chi2 = pts
            .iter()
            .zip(&w)
            .map(|(p, w)| w * (p.1 - intercept - slope * p.0).powi(2))
            .sum();
        if !reweight || (slope - previous).abs() <= 1e-12 * (1.0 + slope.abs()) {
            break;
        }
        previous = slope;
        w = pts
            .iter()
            .map(|p| norm * (intercept + slope * p.0).exp())
            .collect();
    }
    let dof = n - 2;
    let stderr = (chi2 / dof as f64 / sxx).sqrt();
    let t =
        t_975(dof).ok_or_else(|| format!("no Student-t quantile for {dof} degrees of freedom"))?;
    let k = -slope;
    // The bins hold averages of A e^{−k f}: A e^{−k f_b} sinh(k Δ/2)/(k Δ/2).
    let half = 0.5 * k * hist.bin_width;
    let bin_average = if half.abs() > 1e-8 {
        half.sinh() / half
    } else {
        1.0
    };
    let amplitude = intercept.exp() / bin_average;
    let fit = TailFit {
        k,
        stderr,
        ci95: [k - t * stderr, k + t * stderr],
        amplitude,
        n_bins: n,
    };
    if [k, stderr, fit.ci95[0], fit.ci95[1], amplitude]
        .iter()
        .all(|v| v.is_finite())
    {
        Ok(fit)
    } else {
        Err("tail fit is not finite".into())
    }
}

/// Mean of `x = f − 1` under the exponential `k e^{−k x}` truncated to
/// `[0, T]`: `1/k − T/(e^{kT} − 1)`, continuous through `k = 0` (`T/2`)
/// and valid for negative k (a rising density).
fn truncated_mean(k: f64, span: f64) -> f64 {
    let kt = k * span;
    if kt.abs() < 1e-4 {
        // Series: T/2 − k T²/12 + O(k³ T⁴).
        span / 2.0 - k * span * span / 12.0
    } else if kt > 700.0 {
        1.0 / k
    } else {
        1.0 / k - span / kt.exp_m1()
    }
}

/// Variance of `x` under the truncated exponential:
/// `1/k² − T² e^{kT}/(e^{kT} − 1)²` (`T²/12` at `k = 0`).
fn truncated_variance(k: f64, span: f64) -> f64 {
    let kt = k * span;
    if kt.abs() < 1e-4 {
        span * span / 12.0
    } else if kt.abs() > 700.0 {
        1.0 / (k * k)
    } else {
        let e = kt.exp_m1();
        1.0 / (k * k) - span * span * (e + 1.0) / (e * e)
    }
}

/// Unbinned maximum-likelihood k of the exponential truncated to `[1, 10]`.
///
/// For the values `f` with `1 ≤ f ≤ 10` (no binning), the density
/// `k e^{−k (f−1)} / (1 − e^{−9k})` has the likelihood equation
/// `mean(f − 1) = 1/k − 9 e^{−9k}/(1 − e^{−9k})`, whose right side falls
/// monotonically from 9 (k → −∞) through 4.5 (k = 0) to 0 (k → ∞); it is
/// solved by bisection on `[−100, 1000]`. The standard error is
/// `1/sqrt(n Var_k(f))` (Fisher information). `Err` when fewer than 2
/// values lie in the range or their mean sits at an end (all at `f = 1`,
/// say).
pub fn tail_exponent_mle(values: &[f64]) -> Result<MleFit, String> {
    let span = TAIL_END - TAIL_START;
    let xs: Vec<f64> = values
        .iter()
        .filter(|f| f.is_finite() && (TAIL_START..=TAIL_END).contains(*f))
        .map(|f| f - TAIL_START)
        .collect();
    let n = xs.len();
    if n < 2 {
        return Err(format!("only {n} values in [1, 10] (need 2)"));
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    let (mut lo, mut hi) = (-100.0_f64, 1000.0_f64);
    let (m_lo, m_hi) = (truncated_mean(lo, span), truncated_mean(hi, span));
    if !(mean < m_lo && mean > m_hi) {
        return Err(format!(
            "mean of f − 1 over [1, 10] is {mean:.3e}: outside the range a decay exponent in [{lo}, {hi}] can give"
        ));
    }
    // truncated_mean decreases in k: keep m(lo) > mean > m(hi).
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if truncated_mean(mid, span) > mean {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * (1.0 + mid.abs()) {
            break;
        }
    }
    let k = 0.5 * (lo + hi);
    let var = truncated_variance(k, span);
    if var.is_nan() || var <= 0.0 || !k.is_finite() {
        return Err("maximum-likelihood k has no finite Fisher information".into());
    }
    Ok(MleFit {
        k,
        stderr: 1.0 / (n as f64 * var).sqrt(),
        n,
    })
}

/// The Mueth form `a (1 − b e^{−f²}) e^{−β f}` (paper Eq. 1).
pub fn mueth_density(f: f64, a: f64, b: f64, beta: f64) -> f64 {
    a * (1.0 - b * (-f * f).exp()) * (-beta * f).exp()
}

/// Fewest non-empty bins [`fit_mueth`] accepts (3 parameters, 2 dof).
pub const MIN_MUETH_BINS: usize = 5;

/// Points of a weighted fit: `(f, P, 1/σ)`.
type Weighted = Vec<(f64, f64, f64)>;

/// Gauss–Legendre nodes and weights on [−1, 1] (5 points: exact for
/// polynomials of degree 9; the model varies smoothly over a bin).
const GAUSS5: [(f64, f64); 5] = [
    (0.0, 0.568_888_888_888_888_9),
    (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
    (0.906_179_845_938_664, 0.236_926_885_056_189_1),
];

/// Bin average of Eq. 1 over `[f − w/2, f + w/2]` and of its gradient in
/// `(a, b, β)`.
fn mueth_bin(f: f64, w: f64, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let mut m = 0.0;
    let mut g = Vector3::zeros();
    for (x, wt) in GAUSS5 {
        let q = (f + 0.5 * w * x).max(0.0);
        let ef = (-q * q).exp();
        let eb = (-p[2] * q).exp();
        let mq = p[0] * (1.0 - p[1] * ef) * eb;
        m += 0.5 * wt * mq;
        g += Vector3::new((1.0 - p[1] * ef) * eb, -p[0] * ef * eb, -q * mq) * (0.5 * wt);
    }
    (m, g)
}

fn mueth_chi2(pts: &Weighted, w: f64, p: &Vector3<f64>) -> f64 {
    pts.iter()
        .map(|&(f, y, s)| ((y - mueth_bin(f, w, p).0) * s).powi(2))
        .sum()
}

/// Normal equations `JᵀJ`, `Jᵀr` with `r = (y − m)/σ`, `J = ∂m/∂p / σ`.
fn mueth_normal(pts: &Weighted, w: f64, p: &Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    let mut jtj = Matrix3::zeros();
    let mut jtr = Vector3::zeros();
    for &(f, y, s) in pts {
        let (m, g) = mueth_bin(f, w, p);
        let g = g * s;
        jtj += g * g.transpose();
        jtr += g * ((y - m) * s);
    }
    (jtj, jtr)
}

/// Levenberg–Marquardt ([`super::lm`]) from `p`; the end point and its
/// χ², or `None` when the start is not finite.
fn mueth_lm(pts: &Weighted, w: f64, p: Vector3<f64>) -> Option<(Vector3<f64>, f64)> {
    let cost = |q: &Vector3<f64>| mueth_chi2(pts, w, q);
    let normal = |q: &Vector3<f64>| mueth_normal(pts, w, q);
    let project = |q: Vector3<f64>| q;
    let problem = Problem3 {
        cost: &cost,
        normal: &normal,
        project: &project,
    };
    levenberg_marquardt(&problem, p, 1e-12)
}

/// Fit of paper Eq. 1 to the densities of `hist` by Levenberg–Marquardt.
///
/// A histogram density is the *average* of P over its bin, so the model
/// of bin `b` is the bin average of `a (1 − b e^{−f²}) e^{−β f}`
/// (5-point Gauss–Legendre); at the centre instead, the curvature of the
/// form biases b and β by about half a standard error at 5·10⁴ contacts.
/// Bins with a non-zero count enter with the Poisson variance of their
/// density, `σ_b² = μ_b / (N Δf)²` (`N` = `hist.total`), and the fit
/// minimises `χ² = Σ (P_b − model_b)² / σ_b²`. As in [`tail_exponent`],
/// `μ_b` is first the observed count and then the expected count
/// `N Δf · model_b` of the current fit, iterated to convergence
/// (observed-count weights bias the fit where counts are small). The
/// first pass starts from several `(b, β)` guesses (with `a` solved
/// linearly) and keeps the lowest χ². Standard errors are the square roots
/// of the diagonal of `s² (JᵀJ)⁻¹`, `s² = χ²/(n_bins − 3)` (the covariance
/// scaled by the reduced χ², so that a misfitting form gets honest
/// errors). At least [`MIN_MUETH_BINS`] non-empty bins. The module tests
/// measure the errors: over 100 samples the standardised errors of
/// a, b, β have mean ≈ 0 and RMS ≈ 1.
pub fn fit_mueth(hist: &Histogram) -> Result<Mueth, String> {
    let width = hist.bin_width;
    let norm = hist.total as f64 * width;
    // (f, density, observed count) of the non-empty bins.
    let bins: Vec<(f64, f64, f64)> = hist
        .bin_centres
        .iter()
        .zip(&hist.densities)
        .zip(&hist.counts)
        .filter(|((f, d), c)| **c > 0 && f.is_finite() && d.is_finite())
        .map(|((f, d), c)| (*f, *d, *c as f64))
        .collect();
    let n = bins.len();
    if n < MIN_MUETH_BINS || norm.is_nan() || norm <= 0.0 {
        return Err(format!(
            "only {n} non-empty bins (need {MIN_MUETH_BINS} for 3 parameters)"
        ));
    }
    let mut pts: Weighted = bins
        .iter()
        .map(|&(f, y, c)| (f, y, norm / c.sqrt()))
        .collect();
    let linear_a = |b: f64, beta: f64| -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for &(f, y, s) in &pts {
            let g = mueth_bin(f, width, &Vector3::new(1.0, b, beta)).0;
            num += s * s * y * g;
            den += s * s * g * g;
        }
        if den > 0.0 { num / den } else { 0.0 }
    };
    let mut best: Option<(Vector3<f64>, f64)> = None;
    for &b0 in &[0.0, 0.5, 0.75, 0.9, -0.5] {
        for &beta0 in &[0.8, 1.5, 2.5] {
            let start = Vector3::new(linear_a(b0, beta0), b0, beta0);
            if let Some((p, c)) = mueth_lm(&pts, width, start)
                && best.as_ref().is_none_or(|(_, cb)| c < *cb)
            {
                best = Some((p, c));
            }
        }
    }
    let Some((mut p, mut c)) = best else {
        return Err("Mueth fit found no finite starting point".into());
    };
    // Reweight with the fit's expected counts until it settles.
    for _ in 0..50 {
        // Expected counts of the fit; a bin the fit puts at or below
        // zero keeps its observed count.
        pts = bins
            .iter()
            .map(|&(f, y, obs)| {
                let mu = norm * mueth_bin(f, width, &p).0;
                let mu = if mu.is_finite() && mu > 0.0 { mu } else { obs };
                (f, y, norm / mu.sqrt())
            })
            .collect();
        let Some((q, cq)) = mueth_lm(&pts, width, p) else {
            break;
        };
        let settled = (q - p).norm() <= 1e-10 * (1.0 + p.norm());
        p = q;
        c = cq;
        if settled {
            break;
        }
    }
    let (jtj, _) = mueth_normal(&pts, width, &p);
    let cov = jtj.try_inverse().ok_or_else(|| {
        "Mueth fit: singular normal matrix (parameters not determined)".to_string()
    })? * (c / (n - 3) as f64);
    let se = Vector3::new(cov[(0, 0)], cov[(1, 1)], cov[(2, 2)]).map(|v| v.sqrt());
    let out = Mueth {
        a: p[0],
        b: p[1],
        beta: p[2],
        a_se: se[0],
        b_se: se[1],
        beta_se: se[2],
    };
    if [out.a, out.b, out.beta, out.a_se, out.b_se, out.beta_se]
        .iter()
        .all(|v| v.is_finite())
    {
        Ok(out)
    } else {
        Err("Mueth fit did not converge to finite parameters and errors".into())
    }
}

/// Window of bin centres in which an interior maximum counts as "near
/// f ≈ 1" for type A [-].
pub const TYPE_A_WINDOW: [f64; 2] = [0.5, 1.5];

/// Shape type of `P(f)` (docs/spec.md §6, paper Fig. 1).
///
/// Let `m` be the bin of the largest density (the lowest-f bin among
/// ties). **B** when `m` is the first bin (monotone decay from `f = 0`;
/// a tie with the first bin is B). **A** when `m` is an interior bin whose
/// centre lies in [`TYPE_A_WINDOW`] = `[0.5, 1.5]` (then its density
/// exceeds the first bin's). Otherwise (maximum elsewhere, or an empty
/// histogram) `Err` with the reason.
pub fn shape_type(hist: &Histogram) -> Result<ShapeType, String> {
    if hist.is_empty() {
        return Err("empty histogram".into());
    }
    let mut m = 0;
    for (b, &d) in hist.densities.iter().enumerate() {
        if d > hist.densities[m] {
            m = b;
        }
    }
    let centre = hist.bin_centres.get(m).copied().unwrap_or(f64::INFINITY);
    if m == 0 {
        Ok(ShapeType::B)
    } else if (TYPE_A_WINDOW[0]..=TYPE_A_WINDOW[1]).contains(&centre) {
        Ok(ShapeType::A)
    } else {
        Err(format!(
            "maximum of P(f) at f = {centre:.2}: neither the first bin (type B) nor within [{}, {}] (type A)",
            TYPE_A_WINDOW[0], TYPE_A_WINDOW[1]
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::super::forces::force_histogram;
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `n` samples of the plain exponential `P(f) = k e^{−k f}`, `f ≥ 0`
    /// (inverse transform: `f = −ln U / k`).
    fn exponential(rng: &mut ChaCha8Rng, k: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| -(1.0 - rng.r#gen::<f64>()).ln() / k)
            .collect()
    }

    /// Coverage of the 95 % interval of [`tail_exponent`] and spread of
    /// [`tail_exponent_mle`] over 100 seeded trials of 20 000 samples.
    ///
    /// For a plain exponential `k e^{−k f}` the tail `f > 1` is itself an
    /// exponential with the same k, so `ln P` is exactly linear in `f` with
    /// slope −k. The fraction of the 100 intervals that cover the true k is
    /// binomial(100, 0.95) for a correct interval: mean 95, sd 2.2, so
    /// ≥ 90 fails a correct method with probability ≈ 2 %; the seeds are
    /// fixed, so the test is deterministic. The MLE's error, in units of
    /// its own standard error, must have |mean| < 0.5 (the mean of 100
    /// unit normals has sd 0.1) and an RMS within [0.75, 1.3].
    #[test]
    fn tail_fit_coverage_and_mle_spread() {
        for (ki, &k) in [0.8, 1.3, 1.8].iter().enumerate() {
            let mut covered = 0;
            let mut z_sum = 0.0;
            let mut z2_sum = 0.0;
            let trials = 100;
            for t in 0..trials {
                let mut rng = ChaCha8Rng::seed_from_u64(1000 * ki as u64 + t);
                let f = exponential(&mut rng, k, 20_000);
                let h = force_histogram(&f);
                let fit = tail_exponent(&h).expect("enough tail bins");
                if fit.ci95[0] <= k && k <= fit.ci95[1] {
                    covered += 1;
                }
                let mle = tail_exponent_mle(&f).expect("mle");
                let z = (mle.k - k) / mle.stderr;
                z_sum += z;
                z2_sum += z * z;
            }
            let z_mean = z_sum / trials as f64;
            let z_rms = (z2_sum / trials as f64).sqrt();
            eprintln!("k = {k}: CI coverage {covered}/100, MLE z mean {z_mean:.3}, rms {z_rms:.3}");
            assert!(covered >= 90, "k = {k}: coverage {covered}/100");
            assert!(z_mean.abs() < 0.5, "k = {k}: MLE bias {z_mean} se");
            assert!(
                (0.75..1.3).contains(&z_rms),
                "k = {k}: MLE spread {z_rms} se"
            );
        }
    }

    /// Same coverage check on a "bulk + tail" sample: a type-A-like bulk
    /// (uniform on [0, 1], 40 %) and an exponential tail `1 + Exp(k)`
    /// (60 %). Only the tail bins (centres > 1) enter the fit, and there
    /// the density is exactly `0.6 k e^{−k (f−1)}`.
    #[test]
    fn tail_fit_coverage_bulk_plus_tail() {
        let k = 1.3;
        let mut covered = 0;
        for t in 0..100 {
            let mut rng = ChaCha8Rng::seed_from_u64(77_000 + t);
            let f: Vec<f64> = (0..20_000)
                .map(|_| {
                    if rng.r#gen::<f64>() < 0.4 {
                        rng.r#gen::<f64>()
                    } else {
                        1.0 - (1.0 - rng.r#gen::<f64>()).ln() / k
                    }
                })
                .collect();
            let fit = tail_exponent(&force_histogram(&f)).expect("tail");
            if fit.ci95[0] <= k && k <= fit.ci95[1] {
                covered += 1;
            }
            // Amplitude: 0.6 k e^{k} · e^{−k f}, so A = 0.6 k e^{k} ≈ 2.87.
            let a = 0.6 * k * k.exp();
            assert!(
                (fit.amplitude / a - 1.0).abs() < 0.1,
                "A = {}",
                fit.amplitude
            );
        }
        eprintln!("bulk + tail, k = {k}: CI coverage {covered}/100");
        assert!(covered >= 90, "coverage {covered}/100");
    }

    /// Why the weights are the fitted counts: with the observed counts as
    /// weights (and every non-empty bin) the same trials at k = 1.3 give
    /// a biased k and too few covering intervals (measured: 85/100 here;
    /// 330/400 with other seeds), the reweighted fit does not.
    #[test]
    fn observed_count_weights_undercover() {
        let k = 1.3;
        let (mut plain, mut reweighted) = (0, 0);
        let (mut bias_plain, mut bias_rw) = (0.0, 0.0);
        for t in 0..100 {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + t);
            let h = force_histogram(&exponential(&mut rng, k, 20_000));
            let p = tail_exponent_opts(&h, TAIL_START, 1, false).unwrap();
            let r = tail_exponent(&h).unwrap();
            plain += usize::from(p.ci95[0] <= k && k <= p.ci95[1]);
            reweighted += usize::from(r.ci95[0] <= k && k <= r.ci95[1]);
            bias_plain += (p.k - k) / p.stderr / 100.0;
            bias_rw += (r.k - k) / r.stderr / 100.0;
        }
        eprintln!(
            "k = {k}: observed-count weights cover {plain}/100 (bias {bias_plain:.2} se), fitted-count weights {reweighted}/100 (bias {bias_rw:.2} se)"
        );
        assert!(plain < 90 && bias_plain < -0.5);
        assert!(reweighted >= 90 && bias_rw.abs() < 0.3);
    }

    #[test]
    fn tail_fit_exact_on_noiseless_histogram() {
        // Counts n_b = N Δf × (bin average of 2 e^{−1.5 f}), N = 1e15: ln P is
        // linear to ~1e-14, so k = 1.5, A = 2 and a (near) zero-width
        // interval; all 45 bins with centres > 1 enter.
        let mut h = force_histogram(&[]);
        h.total = 1_000_000_000_000_000;
        let norm = h.total as f64 * h.bin_width;
        for b in 0..h.counts.len() {
            let f = h.bin_centres[b];
            // Bin average of 2 e^{−1.5 f}: the centre value × sinh(0.15)/0.15.
            let avg = 2.0 * (-1.5 * f).exp() * 0.15f64.sinh() / 0.15;
            h.counts[b] = (norm * avg).round() as u64;
            h.densities[b] = h.counts[b] as f64 / norm;
        }
        let fit = tail_exponent(&h).unwrap();
        assert!((fit.k - 1.5).abs() < 1e-9, "k = {}", fit.k);
        assert!((fit.amplitude - 2.0).abs() < 1e-8);
        assert!(fit.stderr < 1e-9);
        assert_eq!(fit.n_bins, 45);
    }

    #[test]
    fn tail_fit_needs_five_bins() {
        // Ten values in each of four tail bins (centres 1.1 … 1.7).
        let mut f: Vec<f64> = [1.05, 1.25, 1.45, 1.65]
            .iter()
            .flat_map(|&v| std::iter::repeat_n(v, 10))
            .collect();
        let e = tail_exponent(&force_histogram(&f)).unwrap_err();
        assert!(e.contains("only 4 tail bins"), "{e}");
        // A fifth bin with 4 < TAIL_MIN_COUNT values does not count …
        f.extend([1.85; 4]);
        assert!(tail_exponent(&force_histogram(&f)).is_err());
        // … with 5 it does.
        f.push(1.85);
        assert!(tail_exponent(&force_histogram(&f)).is_ok());
        // All forces equal: f = 1 lands in the bin [1, 1.2) only.
        let e = tail_exponent(&force_histogram(&[1.0; 100])).unwrap_err();
        assert!(e.contains("only 1 tail bins"), "{e}");
        assert!(tail_exponent(&force_histogram(&[])).is_err());
    }

    #[test]
    fn mle_degenerate_inputs() {
        assert!(tail_exponent_mle(&[]).is_err());
        assert!(tail_exponent_mle(&[0.5, 2.0]).is_err());
        // All at f = 1: mean of f − 1 is 0, the k → ∞ limit.
        assert!(tail_exponent_mle(&[1.0; 50]).is_err());
        // Uniform on [1, 10]: k ≈ 0 (mean 4.5).
        let u: Vec<f64> = (0..=900).map(|i| 1.0 + i as f64 * 0.01).collect();
        let m = tail_exponent_mle(&u).unwrap();
        assert!(m.k.abs() < 1e-6, "k = {}", m.k);
        assert!(m.stderr.is_finite());
    }

    #[test]
    fn truncated_mean_is_continuous() {
        let t = 9.0;
        for &k in &[-1e-3, -1.1e-5, 0.0, 1.1e-5, 1e-3] {
            let series = t / 2.0 - k * t * t / 12.0;
            assert!((truncated_mean(k, t) - series).abs() < 1e-6, "k = {k}");
        }
        assert!((truncated_mean(1000.0, t) - 1e-3).abs() < 1e-12);
        assert!((truncated_mean(-100.0, t) - (t - 0.01)).abs() < 1e-9);
    }

    /// Samples of `∝ (1 − b e^{−f²}) e^{−β f}` by rejection from `Exp(β)`:
    /// accept `f` with probability `1 − b e^{−f²}` (in [0, 1] for
    /// 0 ≤ b ≤ 1).
    fn mueth_samples(rng: &mut ChaCha8Rng, b: f64, beta: f64, n: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            let f = -(1.0 - rng.r#gen::<f64>()).ln() / beta;
            if rng.r#gen::<f64>() < 1.0 - b * (-f * f).exp() {
                out.push(f);
            }
        }
        out
    }

    /// The normalisation of Eq. 1 on `[0, ∞)`:
    /// `1/a = 1/β − b (√π/2) e^{β²/4} erfc(β/2)`
    /// (from `∫₀^∞ e^{−f² − β f} df = (√π/2) e^{β²/4} erfc(β/2)`).
    /// For Mueth et al.'s `b = 0.75, β = 1.5`: `a ≈ 3.03` (they quote 3.0).
    fn mueth_a(b: f64, beta: f64) -> f64 {
        let i = 0.5
            * std::f64::consts::PI.sqrt()
            * (beta * beta / 4.0).exp()
            * statrs::function::erf::erfc(beta / 2.0);
        1.0 / (1.0 / beta - b * i)
    }

    #[test]
    fn mueth_fit_recovers_parameters() {
        assert!((mueth_a(0.75, 1.5) - 3.03).abs() < 0.01);
        for (seed, &(b, beta)) in [(0.75, 1.5), (0.5, 1.2), (0.9, 2.0)].iter().enumerate() {
            let a = mueth_a(b, beta);
            let mut rng = ChaCha8Rng::seed_from_u64(500 + seed as u64);
            let f = mueth_samples(&mut rng, b, beta, 50_000);
            let m = fit_mueth(&force_histogram(&f)).expect("fit");
            eprintln!("truth a {a:.3} b {b} β {beta}: fit {m:?}");
            assert!((m.a - a).abs() < 3.0 * m.a_se, "a: {} vs {a}", m.a);
            assert!((m.b - b).abs() < 3.0 * m.b_se, "b: {} vs {b}", m.b);
            assert!(
                (m.beta - beta).abs() < 3.0 * m.beta_se,
                "β: {} vs {beta}",
                m.beta
            );
            // The errors are informative, not huge.
            assert!(m.a_se < 0.2 * a && m.b_se < 0.2 && m.beta_se < 0.2 * beta);
        }
    }

    /// The standard errors of [`fit_mueth`] are calibrated: over 100
    /// samples of 50 000 values (b = 0.75, β = 1.5, Mueth et al.'s
    /// values) the standardised errors `(p̂ − p)/se` have |mean| < 0.3
    /// (sd of a mean of 100 unit normals: 0.1) and RMS in [0.8, 1.25].
    /// (Measured: means ≈ 0.01, RMS 0.98–1.03; with the model taken at the
    /// bin centres and observed-count weights the means were 0.5–0.7 and
    /// the RMS 1.2–1.3.)
    #[test]
    fn mueth_errors_are_calibrated() {
        let (b, beta) = (0.75, 1.5);
        let a = mueth_a(b, beta);
        let m = 100;
        let mut z = [0.0f64; 3];
        let mut z2 = [0.0f64; 3];
        for t in 0..m {
            let mut rng = ChaCha8Rng::seed_from_u64(9000 + t);
            let f = mueth_samples(&mut rng, b, beta, 50_000);
            let r = fit_mueth(&force_histogram(&f)).unwrap();
            let zz = [
                (r.a - a) / r.a_se,
                (r.b - b) / r.b_se,
                (r.beta - beta) / r.beta_se,
            ];
            for i in 0..3 {
                z[i] += zz[i] / m as f64;
                z2[i] += zz[i] * zz[i] / m as f64;
            }
        }
        let rms = z2.map(f64::sqrt);
        eprintln!("Mueth (a, b, β): mean z {z:.3?}, rms z {rms:.3?}");
        for i in 0..3 {
            assert!(z[i].abs() < 0.3, "mean z {z:?}");
            assert!((0.8..1.25).contains(&rms[i]), "rms z {rms:?}");
        }
    }

    #[test]
    fn mueth_fit_degenerate() {
        assert!(fit_mueth(&force_histogram(&[])).is_err());
        assert!(fit_mueth(&force_histogram(&[1.0; 1000])).is_err());
        let e = fit_mueth(&force_histogram(&[0.1, 0.3, 0.5, 0.7])).unwrap_err();
        assert!(e.contains("only 4"), "{e}");
    }

    #[test]
    fn shape_types() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // Type A: Gaussian-like bulk centred at f = 1 (sd 0.3, |·|) — the
        // densest bin is [0.8, 1.0) or [1.0, 1.2), centre 0.9 or 1.1.
        let a: Vec<f64> = (0..20_000)
            .map(|_| {
                let (u1, u2): (f64, f64) = (rng.r#gen(), rng.r#gen());
                let g = (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                (1.0 + 0.3 * g).abs()
            })
            .collect();
        assert_eq!(shape_type(&force_histogram(&a)), Ok(ShapeType::A));
        // Type B: plain exponential, monotone from the first bin.
        let b = exponential(&mut rng, 1.0, 20_000);
        assert_eq!(shape_type(&force_histogram(&b)), Ok(ShapeType::B));
        // Maximum at f ≈ 3: neither.
        let c: Vec<f64> = (0..1000).map(|i| 2.9 + 0.0001 * i as f64).collect();
        let e = shape_type(&force_histogram(&c)).unwrap_err();
        assert!(e.contains("f = 2.90"), "{e}");
        // Empty: neither.
        assert!(shape_type(&force_histogram(&[])).is_err());
        // Tie between the first bin and the peak bin: B.
        assert_eq!(shape_type(&force_histogram(&[0.1, 1.1])), Ok(ShapeType::B));
    }
}
