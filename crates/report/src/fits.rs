//! Fits of the tail exponent k(Ψ) across sphericity (docs/spec.md §7).
//!
//! **Points.** Every fit takes one point per finished run, `(Ψ, k)`, all
//! equally weighted: the seed-to-seed scatter of k is the uncertainty that
//! matters, and it is usually larger than a run's own fit error (k_stderr),
//! so per-run errors as weights would overstate the precision. Parameter
//! standard errors come from the fit covariance `s² (JᵀJ)⁻¹` with the
//! residual variance `s² = SSE/(n − p)`; 95 % intervals are `± t_{0.975,
//! n−p} · se`.
//!
//! - [`fit_linear`]: `k = a(1 − Ψ) + b`, ordinary least squares.
//! - [`fit_paper_form`]: the paper's `k = −A(1 − Ψ)^B + C`, non-linear
//!   least squares: a profile over B (linear in A and C for fixed B) gives
//!   the start, Levenberg–Marquardt refines all three.
//! - [`fit_breakpoint`]: a continuous hinge, `k = C` for `Ψ ≥ Ψc` and
//!   `k = C − s(Ψc − Ψ)` below, least squares over a grid of candidate
//!   breakpoints in `(Ψ_min, Ψ_max]` (400 candidates, then 100 around the
//!   best); its 95 % interval is a percentile bootstrap over seeds (runs
//!   resampled with replacement within each Ψ, seeded RNG). When every Ψ
//!   has a single run there is no seed scatter to resample, and the
//!   bootstrap resamples the residuals of the best fit instead.
//!
//! Each fit needs at least its number of parameters + 2 distinct Ψ values
//! ([`EXTRA_DISTINCT_PSI`]: a fit through no more Ψ than parameters only
//! interpolates) and more points than parameters; otherwise it returns the
//! reason, never NaN.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use granular_physics::analysis::fit::t_975;
use granular_physics::analysis::lm::{Problem3, levenberg_marquardt};

use crate::psi_groups::{GroupIndex, PsiGroups};

/// Distinct Ψ values a fit across Ψ needs beyond its parameters.
pub const EXTRA_DISTINCT_PSI: usize = 2;
/// Ψ values closer than this are the same sphericity [-].
pub const PSI_TOLERANCE: f64 = 1e-6;
/// Bootstrap resamples of the breakpoint fit.
pub const BOOTSTRAP_RESAMPLES: usize = 1000;
/// Seed of the bootstrap RNG (reports are reproducible).
pub const BOOTSTRAP_SEED: u64 = 20_201_062;
/// Coarse and refining grid sizes of the breakpoint search.
const COARSE_GRID: usize = 400;
const FINE_GRID: usize = 100;
/// Range of the exponent B of the paper form.
const EXPONENT_RANGE: (f64, f64) = (0.05, 20.0);

/// One run's point of k(Ψ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitPoint {
    /// Sphericity Ψ [-].
    pub psi: f64,
    /// Tail exponent k [-].
    pub k: f64,
}

/// A fitted parameter with its standard error and 95 % interval (`None`
/// where the covariance is singular).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Param {
    pub value: f64,
    pub se: Option<f64>,
    pub ci95: Option<[f64; 2]>,
}

/// `k = a(1 − Ψ) + b`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinearFit {
    pub a: Param,
    pub b: Param,
    pub n_points: usize,
    pub dof: usize,
    /// Root-mean-square residual [-].
    pub rms_residual: f64,
}

impl LinearFit {
    /// k at Ψ [-].
    pub fn eval(&self, psi: f64) -> f64 {
        self.a.value * (1.0 - psi) + self.b.value
    }
}

/// `k = −A(1 − Ψ)^B + C`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperFormFit {
    #[serde(rename = "A")]
    pub a: Param,
    #[serde(rename = "B")]
    pub b: Param,
    #[serde(rename = "C")]
    pub c: Param,
    pub n_points: usize,
    pub dof: usize,
    pub rms_residual: f64,
}

/// `−A x^B + C` with `x = max(0, 1 − Ψ)`.
pub fn paper_form(psi: f64, a: f64, b: f64, c: f64) -> f64 {
    -a * (1.0 - psi).max(0.0).powf(b) + c
}

impl PaperFormFit {
    /// k at Ψ [-].
    pub fn eval(&self, psi: f64) -> f64 {
        paper_form(psi, self.a.value, self.b.value, self.c.value)
    }
}

/// The bootstrap of the breakpoint.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bootstrap {
    /// "runs within Ψ" or "residuals".
    pub method: String,
    pub resamples: usize,
    /// Resamples whose fit succeeded.
    pub valid: usize,
    pub seed: u64,
    /// 2.5 and 97.5 percentiles of the resampled Ψc [-].
    pub ci95: Option<[f64; 2]>,
}

/// The continuous hinge `k = C` (Ψ ≥ Ψc), `k = C − s(Ψc − Ψ)` (Ψ < Ψc).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BreakpointFit {
    /// Breakpoint Ψc [-].
    pub psi_crit: f64,
    /// Plateau C [-]; its error is conditional on Ψc.
    pub plateau: Param,
    /// Slope s below Ψc [-]; positive when k decreases below Ψc.
    pub slope: Param,
    pub n_points: usize,
    pub dof: usize,
    pub rms_residual: f64,
    /// Profile-likelihood 95 % interval of Ψc ([`profile_interval`]) [-].
    pub profile_ci95: Option<[f64; 2]>,
    pub bootstrap: Bootstrap,
}

impl BreakpointFit {
    /// k at Ψ [-].
    pub fn eval(&self, psi: f64) -> f64 {
        hinge(psi, self.psi_crit, self.plateau.value, self.slope.value)
    }
}

/// The hinge model at Ψ.
pub fn hinge(psi: f64, psi_crit: f64, plateau: f64, slope: f64) -> f64 {
    plateau - slope * (psi_crit - psi).max(0.0)
}

/// Number of distinct Ψ values (within [`PSI_TOLERANCE`]).
pub fn distinct_psi(psi: impl IntoIterator<Item = f64>) -> usize {
    let mut v: Vec<f64> = psi.into_iter().collect();
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() < PSI_TOLERANCE);
    v.len()
}

/// Refuse data a fit of `params` parameters cannot use.
fn check(points: &[FitPoint], params: usize) -> Result<(), String> {
    if points.is_empty() {
        return Err("no run has a tail exponent k".into());
    }
    let distinct = distinct_psi(points.iter().map(|p| p.psi));
    let needed = params + EXTRA_DISTINCT_PSI;
    if distinct < needed {
        return Err(format!(
            "k at {distinct} distinct Ψ (need {needed} for {params} parameters)"
        ));
    }
    if points.len() <= params {
        return Err(format!(
            "{} points for {params} parameters (need {})",
            points.len(),
            params + 1
        ));
    }
    Ok(())
}

/// A parameter from its value, its variance and the t quantile.
fn param(value: f64, variance: f64, t: Option<f64>) -> Param {
    let se = (variance.is_finite() && variance >= 0.0).then(|| variance.sqrt());
    let ci95 = se.zip(t).map(|(s, t)| [value - t * s, value + t * s]);
    Param { value, se, ci95 }
}

/// Least squares with two columns: `y ≈ p0 u + p1 v`. Returns the
/// parameters, the SSE and `(XᵀX)⁻¹`, or `None` when singular.
fn least_squares_2(rows: &[(f64, f64, f64)]) -> Option<(Vector2<f64>, f64, Matrix2<f64>)> {
    let mut m = Matrix2::zeros();
    let mut r = Vector2::zeros();
    for &(u, v, y) in rows {
        let x = Vector2::new(u, v);
        m += x * x.transpose();
        r += x * y;
    }
    let scale = m[(0, 0)] * m[(1, 1)];
    let det = m.determinant();
    if det.is_nan() || det <= 1e-12 * scale {
        return None;
    }
    let inv = m.try_inverse()?;
    let p = inv * r;
    let sse = rows
        .iter()
        .map(|&(u, v, y)| (y - p[0] * u - p[1] * v).powi(2))
        .sum();
    p.iter().all(|x| x.is_finite()).then_some((p, sse, inv))
}

/// `k = a(1 − Ψ) + b` by ordinary least squares over the runs' k.
pub fn fit_linear(points: &[FitPoint]) -> Result<LinearFit, String> {
    check(points, 2)?;
    let rows: Vec<_> = points.iter().map(|p| (1.0 - p.psi, 1.0, p.k)).collect();
    let (p, sse, inv) = least_squares_2(&rows).ok_or("singular design (all Ψ equal)")?;
    let n = points.len();
    let dof = n - 2;
    let s2 = sse / dof as f64;
    let t = t_975(dof);
    Ok(LinearFit {
        a: param(p[0], s2 * inv[(0, 0)], t),
        b: param(p[1], s2 * inv[(1, 1)], t),
        n_points: n,
        dof,
        rms_residual: (sse / n as f64).sqrt(),
    })
}

/// Sum of squared residuals of the paper form.
fn paper_form_sse(points: &[FitPoint], p: &Vector3<f64>) -> f64 {
    points
        .iter()
        .map(|q| (q.k - paper_form(q.psi, p[0], p[1], p[2])).powi(2))
        .sum()
}

/// Jacobian row of the paper form at a point: ∂/∂(A, B, C).
fn paper_form_gradient(psi: f64, p: &Vector3<f64>) -> Vector3<f64> {
    let x = (1.0 - psi).max(0.0);
    let xb = x.powf(p[1]);
    let dlog = if x > 0.0 { xb * x.ln() } else { 0.0 };
    Vector3::new(-xb, -p[0] * dlog, 1.0)
}

/// `JᵀJ` and `Jᵀr` of the paper form.
fn paper_form_normal(points: &[FitPoint], p: &Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    let mut jtj = Matrix3::zeros();
    let mut jtr = Vector3::zeros();
    for q in points {
        let g = paper_form_gradient(q.psi, p);
        let r = q.k - paper_form(q.psi, p[0], p[1], p[2]);
        jtj += g * g.transpose();
        jtr += g * r;
    }
    (jtj, jtr)
}

/// Start of the paper-form fit: the best B of a log-spaced profile, with
/// A and C by linear least squares.
fn paper_form_start(points: &[FitPoint]) -> Option<Vector3<f64>> {
    let (lo, hi) = EXPONENT_RANGE;
    let steps = 200;
    let mut best: Option<(f64, Vector3<f64>)> = None;
    for i in 0..=steps {
        let b = lo * (hi / lo).powf(i as f64 / steps as f64);
        let rows: Vec<_> = points
            .iter()
            .map(|q| (-(1.0 - q.psi).max(0.0).powf(b), 1.0, q.k))
            .collect();
        let Some((p, sse, _)) = least_squares_2(&rows) else {
            continue;
        };
        if best.as_ref().is_none_or(|(s, _)| sse < *s) {
            best = Some((sse, Vector3::new(p[0], b, p[1])));
        }
    }
    best.map(|(_, p)| p)
}

/// Levenberg–Marquardt refinement ([`granular_physics::analysis::lm`]) of the paper
/// form from `p`, B kept in [`EXPONENT_RANGE`].
fn paper_form_lm(points: &[FitPoint], p: Vector3<f64>) -> Vector3<f64> {
    let cost = |q: &Vector3<f64>| paper_form_sse(points, q);
    let normal = |q: &Vector3<f64>| paper_form_normal(points, q);
    let project = |mut q: Vector3<f64>| {
        q[1] = q[1].clamp(EXPONENT_RANGE.0, EXPONENT_RANGE.1);
        q
    };
    let problem = Problem3 {
        cost: &cost,
        normal: &normal,
        project: &project,
    };
    levenberg_marquardt(&problem, p, 1e-15).map_or(p, |(q, _)| q)
}

/// The paper's `k = −A(1 − Ψ)^B + C` by non-linear least squares.
pub fn fit_paper_form(points: &[FitPoint]) -> Result<PaperFormFit, String> {
    check(points, 3)?;
    let start = paper_form_start(points).ok_or("no exponent B gives a regular fit")?;
    let p = paper_form_lm(points, start);
    let sse = paper_form_sse(points, &p);
    if !(p.iter().all(|x| x.is_finite()) && sse.is_finite()) {
        return Err("the fit did not converge to finite values".into());
    }
    let n = points.len();
    let dof = n - 3;
    let s2 = sse / dof as f64;
    let (jtj, _) = paper_form_normal(points, &p);
    let cov = jtj.try_inverse().map(|m| m * s2);
    let var = |i: usize| cov.map_or(f64::NAN, |c| c[(i, i)]);
    let t = t_975(dof);
    Ok(PaperFormFit {
        a: param(p[0], var(0), t),
        b: param(p[1], var(1), t),
        c: param(p[2], var(2), t),
        n_points: n,
        dof,
        rms_residual: (sse / n as f64).sqrt(),
    })
}

/// Best `(C, s, SSE)` of the hinge at a fixed breakpoint, with `(JᵀJ)⁻¹`:
/// the least squares of [`least_squares_2`] over the runs, summed by Ψ
/// group ([`PsiGroups`]).
fn hinge_at(groups: &PsiGroups, psi_crit: f64) -> Option<(f64, f64, f64, Matrix2<f64>)> {
    let x_of = |psi: f64| -(psi_crit - psi).max(0.0);
    let mut m = Matrix2::zeros();
    let mut r = Vector2::zeros();
    for ((&psi, &count), &mean_k) in groups.psi.iter().zip(&groups.count).zip(&groups.mean_k) {
        let x = Vector2::new(1.0, x_of(psi));
        m += x * x.transpose() * count;
        r += x * (count * mean_k);
    }
    let scale = m[(0, 0)] * m[(1, 1)];
    let det = m.determinant();
    if det.is_nan() || det <= 1e-12 * scale {
        return None;
    }
    let inv = m.try_inverse()?;
    let p = inv * r;
    let between: f64 = groups
        .psi
        .iter()
        .zip(&groups.count)
        .zip(&groups.mean_k)
        .map(|((&psi, &count), &mean_k)| count * (mean_k - p[0] - p[1] * x_of(psi)).powi(2))
        .sum();
    let sse = groups.within_sse + between;
    p.iter()
        .all(|x| x.is_finite())
        .then_some((p[0], p[1], sse, inv))
}

/// Breakpoint with the least SSE on `n` steps of `(lo, hi]`.
fn grid_search(groups: &PsiGroups, lo: f64, hi: f64, n: usize) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64)> = None;
    for j in 1..=n {
        let psi_crit = lo + (hi - lo) * j as f64 / n as f64;
        let Some((_, _, sse, _)) = hinge_at(groups, psi_crit) else {
            continue;
        };
        if best.is_none_or(|(_, s)| sse < s) {
            best = Some((psi_crit, sse));
        }
    }
    best
}

/// Least-squares breakpoint in `(Ψ_min, Ψ_max]`: coarse grid, then a finer
/// one around the best candidate.
fn best_breakpoint(groups: &PsiGroups, lo: f64, hi: f64) -> Option<f64> {
    let (coarse, _) = grid_search(groups, lo, hi, COARSE_GRID)?;
    let step = (hi - lo) / COARSE_GRID as f64;
    let fine_lo = (coarse - step).max(lo);
    let fine_hi = (coarse + step).min(hi);
    // `grid_search` excludes `fine_lo` itself; it is the coarse neighbour.
    let (fine, fine_sse) = grid_search(groups, fine_lo, fine_hi, FINE_GRID)?;
    let coarse_sse = hinge_at(groups, coarse).map_or(f64::INFINITY, |h| h.2);
    Some(if fine_sse <= coarse_sse { fine } else { coarse })
}

/// Steps of the profile of SSE(Ψc) over `(Ψ_min, Ψ_max]`.
const PROFILE_GRID: usize = 2000;

/// Profile-likelihood 95 % interval of the breakpoint: the Ψc of
/// `(Ψ_min, Ψ_max]` whose hinge SSE (plateau and slope refitted) stays
/// within `SSE_min · (1 + F_{0.95}(1, n − 3)/(n − 3))` — the F test of
/// one parameter, `F_{0.95}(1, ν) = t²_{0.975, ν}`. The range spanned by
/// those Ψc (an interval even when the profile has two dips).
fn profile_interval(groups: &PsiGroups, sse_min: f64, dof: usize) -> Option<[f64; 2]> {
    let t = t_975(dof)?;
    let limit = sse_min * (1.0 + t * t / dof as f64);
    let (lo, hi) = groups.psi_range();
    let inside: Vec<f64> = (1..=PROFILE_GRID)
        .map(|j| lo + (hi - lo) * j as f64 / PROFILE_GRID as f64)
        .filter(|&c| hinge_at(groups, c).is_some_and(|h| h.2 <= limit))
        .collect();
    Some([*inside.first()?, *inside.last()?])
}

/// Range of Ψ over the points.
fn psi_range(points: &[FitPoint]) -> (f64, f64) {
    points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.psi), hi.max(p.psi))
        })
}

/// Percentile (linear interpolation) of sorted values, `q ∈ [0, 1]`.
fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let x = q * (n - 1) as f64;
    let (i, frac) = (x.floor() as usize, x - x.floor());
    let next = sorted[(i + 1).min(n - 1)];
    Some(sorted[i] + frac * (next - sorted[i]))
}

/// One bootstrap data set: runs resampled within each Ψ group, as
/// indices into the points (`draws` is overwritten).
fn resample_within(groups: &[Vec<usize>], rng: &mut ChaCha8Rng, draws: &mut Vec<usize>) {
    draws.clear();
    for g in groups {
        let n = g.len();
        draws.extend((0..n).map(|_| g[rng.gen_range(0..n)]));
    }
}

/// One bootstrap data set: fitted values plus resampled residuals.
fn resample_residuals(
    points: &[FitPoint],
    fitted: &[f64],
    residuals: &[f64],
    rng: &mut ChaCha8Rng,
) -> Vec<FitPoint> {
    points
        .iter()
        .zip(fitted)
        .map(|(p, f)| FitPoint {
            psi: p.psi,
            k: f + residuals[rng.gen_range(0..residuals.len())],
        })
        .collect()
}

/// The points' indices grouped by Ψ (within [`PSI_TOLERANCE`]), in
/// increasing Ψ (points of equal Ψ in their order).
fn groups_by_psi(points: &[FitPoint]) -> Vec<Vec<usize>> {
    let mut sorted: Vec<usize> = (0..points.len()).collect();
    sorted.sort_by(|&a, &b| points[a].psi.total_cmp(&points[b].psi));
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for i in sorted {
        match groups.last_mut() {
            Some(g) if (points[g[0]].psi - points[i].psi).abs() < PSI_TOLERANCE => g.push(i),
            _ => groups.push(vec![i]),
        }
    }
    groups
}

/// Percentile bootstrap of the breakpoint.
fn bootstrap_breakpoint(
    points: &[FitPoint],
    best: &BreakpointFit,
    resamples: usize,
    seed: u64,
) -> Bootstrap {
    let (lo, hi) = psi_range(points);
    let groups = groups_by_psi(points);
    let within = groups.iter().any(|g| g.len() >= 2);
    let fitted: Vec<f64> = points.iter().map(|p| best.eval(p.psi)).collect();
    let residuals: Vec<f64> = points.iter().zip(&fitted).map(|(p, f)| p.k - f).collect();
    let index = GroupIndex::of(points);
    let mut draws = Vec::with_capacity(points.len());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut values: Vec<f64> = (0..resamples)
        .filter_map(|_| {
            let data = if within {
                resample_within(&groups, &mut rng, &mut draws);
                PsiGroups::of_draws(points, &index, &draws)
            } else {
                PsiGroups::of(&resample_residuals(points, &fitted, &residuals, &mut rng))
            };
            best_breakpoint(&data, lo, hi)
        })
        .filter(|v| v.is_finite())
        .collect();
    values.sort_by(f64::total_cmp);
    let ci95 = percentile(&values, 0.025).zip(percentile(&values, 0.975));
    Bootstrap {
        method: if within {
            "runs within Ψ"
        } else {
            "residuals"
        }
        .to_string(),
        resamples,
        valid: values.len(),
        seed,
        ci95: ci95.map(|(a, b)| [a, b]),
    }
}

/// The hinge fit with a bootstrap of `resamples` resamples (seeded by
/// `seed`) for the breakpoint's 95 % interval.
pub fn fit_breakpoint(
    points: &[FitPoint],
    resamples: usize,
    seed: u64,
) -> Result<BreakpointFit, String> {
    check(points, 3)?;
    let (lo, hi) = psi_range(points);
    let groups = PsiGroups::of(points);
    let psi_crit = best_breakpoint(&groups, lo, hi).ok_or("no regular breakpoint candidate")?;
    let (plateau, slope, sse, inv) =
        hinge_at(&groups, psi_crit).ok_or("singular fit at the best breakpoint")?;
    let n = points.len();
    let dof = n - 3;
    let s2 = sse / dof as f64;
    let t = t_975(dof);
    let mut fit = BreakpointFit {
        psi_crit,
        plateau: param(plateau, s2 * inv[(0, 0)], t),
        slope: param(slope, s2 * inv[(1, 1)], t),
        n_points: n,
        dof,
        rms_residual: (sse / n as f64).sqrt(),
        profile_ci95: profile_interval(&groups, sse, dof),
        bootstrap: Bootstrap {
            method: String::new(),
            resamples: 0,
            valid: 0,
            seed,
            ci95: None,
        },
    };
    fit.bootstrap = bootstrap_breakpoint(points, &fit, resamples, seed);
    Ok(fit)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A normal deviate of standard deviation `sd`, by Box–Muller.
    pub(crate) fn gauss(rng: &mut impl Rng, sd: f64) -> f64 {
        let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
        let u2: f64 = rng.gen_range(0.0..1.0);
        sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn data(model: impl Fn(f64) -> f64, psis: &[f64], seeds: usize, sd: f64) -> Vec<FitPoint> {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        psis.iter()
            .flat_map(|&psi| (0..seeds).map(move |_| psi))
            .map(|psi| FitPoint {
                psi,
                k: model(psi) + gauss(&mut rng, sd),
            })
            .collect()
    }

    const PSIS: [f64; 9] = [0.42, 0.46, 0.53, 0.62, 0.70, 0.78, 0.86, 0.93, 0.995];

    fn within(p: &Param, truth: f64) -> bool {
        p.ci95.is_some_and(|[lo, hi]| lo <= truth && truth <= hi)
    }

    #[test]
    fn linear_fit_recovers_its_parameters() {
        let (a, b) = (-0.19, 1.42);
        let pts = data(|psi| a * (1.0 - psi) + b, &PSIS, 4, 0.02);
        let fit = fit_linear(&pts).unwrap();
        assert!(within(&fit.a, a), "{fit:?}");
        assert!(within(&fit.b, b), "{fit:?}");
        assert_eq!(fit.dof, pts.len() - 2);
    }

    #[test]
    fn paper_form_fit_recovers_its_parameters() {
        let (a, b, c) = (2.03, 2.43, 1.29);
        let pts = data(|psi| paper_form(psi, a, b, c), &PSIS, 5, 0.02);
        let fit = fit_paper_form(&pts).unwrap();
        assert!(within(&fit.a, a), "{fit:?}");
        assert!(within(&fit.b, b), "{fit:?}");
        assert!(within(&fit.c, c), "{fit:?}");
        // Exact data: the fit is exact.
        let exact = data(|psi| paper_form(psi, a, b, c), &PSIS, 1, 0.0);
        let fit = fit_paper_form(&exact).unwrap();
        assert!((fit.a.value - a).abs() < 1e-6 && (fit.b.value - b).abs() < 1e-6);
        assert!((fit.c.value - c).abs() < 1e-6);
    }

    #[test]
    fn breakpoint_recovered_within_bootstrap_interval() {
        let (psi_c, plateau, slope) = (0.72, 1.38, 2.0);
        let pts = data(|psi| hinge(psi, psi_c, plateau, slope), &PSIS, 5, 0.03);
        let fit = fit_breakpoint(&pts, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED).unwrap();
        let [lo, hi] = fit.bootstrap.ci95.unwrap();
        assert!(lo <= psi_c && psi_c <= hi, "{fit:?}");
        assert!(
            hi - lo < 0.15,
            "interval too wide to mean anything: {fit:?}"
        );
        assert!((fit.psi_crit - psi_c).abs() < 0.05, "{fit:?}");
        // The plateau's error is conditional on Ψc (narrower than the
        // truth): only check it is close.
        assert!((fit.plateau.value - plateau).abs() < 0.03, "{fit:?}");
        assert_eq!(fit.bootstrap.method, "runs within Ψ");
        assert!(fit.bootstrap.valid > 900);
    }

    #[test]
    fn breakpoint_with_single_runs_uses_residuals() {
        let pts = data(|psi| hinge(psi, 0.7, 1.4, 1.5), &PSIS, 1, 0.01);
        let fit = fit_breakpoint(&pts, 200, 1).unwrap();
        assert_eq!(fit.bootstrap.method, "residuals");
        let [lo, hi] = fit.bootstrap.ci95.unwrap();
        assert!(lo <= fit.psi_crit && fit.psi_crit <= hi);
    }

    #[test]
    fn degenerate_data_gives_reasons() {
        assert!(fit_linear(&[]).unwrap_err().contains("no run"));
        let two = data(|_| 1.4, &[0.5, 0.9], 5, 0.01);
        for err in [
            fit_linear(&two).err(),
            fit_paper_form(&two).err(),
            fit_breakpoint(&two, 10, 1).err(),
        ] {
            assert!(err.unwrap().contains("2 distinct Ψ"));
        }
        // Parameters + 2 distinct Ψ: a line needs 4, the paper form 5,
        // whatever the number of seeds.
        let three = data(|_| 1.4, &[0.5, 0.7, 0.9], 3, 0.01);
        assert!(
            fit_linear(&three)
                .unwrap_err()
                .contains("3 distinct Ψ (need 4 for 2 parameters)")
        );
        let four = data(|_| 1.4, &[0.5, 0.6, 0.7, 0.9], 1, 0.01);
        assert!(fit_linear(&four).is_ok());
        assert!(fit_paper_form(&four).unwrap_err().contains("need 5 for 3"));
        // Constant data: the paper form has no defined exponent, but no NaN.
        let flat = data(|_| 1.4, &PSIS, 2, 0.0);
        if let Ok(f) = fit_paper_form(&flat) {
            assert!(f.a.value.is_finite() && f.c.value.is_finite());
        }
    }

    /// Points of `model` at [`PSIS`], `seeds` runs each, noise seeded by
    /// `rng_seed`.
    fn noisy(model: impl Fn(f64) -> f64, seeds: usize, sd: f64, rng_seed: u64) -> Vec<FitPoint> {
        let mut rng = ChaCha8Rng::seed_from_u64(rng_seed);
        PSIS.iter()
            .flat_map(|&psi| std::iter::repeat_n(psi, seeds))
            .map(|psi| FitPoint {
                psi,
                k: model(psi) + gauss(&mut rng, sd),
            })
            .collect()
    }

    /// Over 20 noise realisations the 95 % intervals hold the truth at
    /// least 16 times (measured during development: about 90 % for the
    /// bootstrap of Ψc and for the linearised paper-form intervals).
    #[test]
    fn intervals_cover_the_truth_mostly() {
        let (a, b, c) = (2.03, 2.43, 1.29);
        let (mut form, mut crit, mut line) = ([0; 3], 0, [0; 2]);
        for seed in 0..20 {
            let f = fit_paper_form(&noisy(|p| paper_form(p, a, b, c), 5, 0.02, seed)).unwrap();
            for (n, (p, t)) in form.iter_mut().zip([(&f.a, a), (&f.b, b), (&f.c, c)]) {
                *n += within(p, t) as usize;
            }
            let l = fit_linear(&noisy(|p| -0.19 * (1.0 - p) + 1.42, 3, 0.02, seed)).unwrap();
            line[0] += within(&l.a, -0.19) as usize;
            line[1] += within(&l.b, 1.42) as usize;
            let h = fit_breakpoint(
                &noisy(|p| hinge(p, 0.72, 1.38, 2.0), 5, 0.03, seed),
                300,
                seed,
            )
            .unwrap();
            crit += h
                .bootstrap
                .ci95
                .is_some_and(|[lo, hi]| lo <= 0.72 && 0.72 <= hi) as usize;
        }
        assert!(
            form.iter().chain(&line).all(|&n| n >= 16),
            "{form:?} {line:?}"
        );
        assert!(crit >= 16, "{crit}");
    }

    /// Coverage of the Ψ_crit interval on campaigns shaped like
    /// campaigns/paper.toml (the paper's 3D Ψ grid, 3 seeds per Ψ): a
    /// hinge at Ψc = 0.70 with the paper's plateau 1.38 and k(0.42) = 0.87,
    /// seed scatter sd 0.05 (the scatter of the equivalence runs, 0.03–0.07),
    /// 200 campaigns, 1000 bootstrap resamples each. Prints the measured
    /// coverage; the nominal level is 95 %, and a percentile bootstrap of a
    /// breakpoint is known to under-cover, so the assertion is the honest
    /// bound the method is documented with (docs/physics.md, "Honest fits").
    #[test]
    fn psi_crit_interval_coverage_on_paper_shaped_campaigns() {
        let (psi_c, plateau) = (0.70, 1.38);
        let slope = (plateau - 0.87) / (psi_c - 0.42);
        let grid = [
            0.419, 0.461, 0.53, 0.585, 0.619, 0.702, 0.78, 0.86, 0.93, 0.995,
        ];
        let trials = 200;
        let (mut covered, mut covered_profile) = (0, 0);
        let (mut widths, mut widths_profile) = (Vec::new(), Vec::new());
        for seed in 0..trials {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
            let points: Vec<FitPoint> = grid
                .iter()
                .flat_map(|&psi| std::iter::repeat_n(psi, 3))
                .map(|psi| FitPoint {
                    psi,
                    k: hinge(psi, psi_c, plateau, slope) + gauss(&mut rng, 0.05),
                })
                .collect();
            let fit = fit_breakpoint(&points, 1000, seed).unwrap();
            let [lo, hi] = fit.bootstrap.ci95.unwrap();
            covered += (lo <= psi_c && psi_c <= hi) as usize;
            widths.push(hi - lo);
            let [plo, phi] = fit.profile_ci95.unwrap();
            covered_profile += (plo <= psi_c && psi_c <= phi) as usize;
            widths_profile.push(phi - plo);
        }
        let median = |w: &mut Vec<f64>| {
            w.sort_by(f64::total_cmp);
            w[w.len() / 2]
        };
        let coverage = covered as f64 / trials as f64;
        let coverage_profile = covered_profile as f64 / trials as f64;
        println!(
            "Ψ_crit 95 % interval over {trials} campaigns: bootstrap coverage {coverage:.3} (median width {:.3}), profile coverage {coverage_profile:.3} (median width {:.3})",
            median(&mut widths),
            median(&mut widths_profile)
        );
        assert!(
            coverage_profile >= 0.92,
            "profile coverage {coverage_profile}"
        );
    }
}
