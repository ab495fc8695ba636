//! Levenberg–Marquardt for three parameters: the one solver of the
//! project's non-linear fits (the Mueth form, Eq. 1, in [`super::fit`]; the
//! paper's `k = −A(1 − Ψ)^B + C` across Ψ in the campaign report).
//!
//! Marquardt's scaling: the step solves `(JᵀJ + λ diag(JᵀJ)) δ = Jᵀr`
//! (Cholesky, else LU); a step that does not raise the cost is taken and λ
//! divided by 10, otherwise λ is multiplied by 10; it stops when an accepted
//! step lowers the cost by less than `rel_tol` of it, when λ exceeds 10¹²,
//! or after 500 iterations.

use nalgebra::{Matrix3, Vector3};

/// The normal equations `(JᵀJ, Jᵀr)` of a three-parameter problem.
pub type Normal3 = (Matrix3<f64>, Vector3<f64>);

/// A least-squares problem in three parameters.
pub struct Problem3<'a> {
    /// The cost (χ² or SSE) at `p`.
    pub cost: &'a dyn Fn(&Vector3<f64>) -> f64,
    /// The normal equations `(JᵀJ, Jᵀr)` at `p` (`r` the residuals).
    pub normal: &'a dyn Fn(&Vector3<f64>) -> Normal3,
    /// Maps a trial point into the allowed parameter set (bounds).
    pub project: &'a dyn Fn(Vector3<f64>) -> Vector3<f64>,
}

/// Minimise from `p`; the end point and its cost, or `None` when the cost
/// at the start is not finite.
pub fn levenberg_marquardt(
    problem: &Problem3<'_>,
    mut p: Vector3<f64>,
    rel_tol: f64,
) -> Option<(Vector3<f64>, f64)> {
    let mut cost = (problem.cost)(&p);
    if !cost.is_finite() {
        return None;
    }
    let mut lambda = 1e-3;
    for _ in 0..500 {
        let (jtj, jtr) = (problem.normal)(&p);
        let mut damped = jtj;
        for d in 0..3 {
            damped[(d, d)] += lambda * jtj[(d, d)].max(1e-300);
        }
        let step = damped
            .cholesky()
            .map(|ch| ch.solve(&jtr))
            .or_else(|| damped.lu().solve(&jtr));
        let accepted = step.and_then(|step| {
            let trial = (problem.project)(p + step);
            let trial_cost = (problem.cost)(&trial);
            (trial_cost.is_finite() && trial_cost <= cost).then_some((trial, trial_cost))
        });
        match accepted {
            Some((trial, trial_cost)) => {
                let converged = cost - trial_cost <= rel_tol * cost.max(1e-300);
                p = trial;
                cost = trial_cost;
                lambda = (lambda / 10.0).max(1e-12);
                if converged {
                    break;
                }
            }
            None => {
                lambda *= 10.0;
                if lambda > 1e12 {
                    break;
                }
            }
        }
    }
    Some((p, cost))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock-like valley in three parameters, minimum 0 at (1, 1, 1):
    /// residuals `r = (10 (p1 − p0²), 1 − p0, p2 − 1)`.
    #[test]
    fn finds_the_minimum_of_a_curved_valley() {
        let residuals =
            |p: &Vector3<f64>| Vector3::new(10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0], p[2] - 1.0);
        let cost = |p: &Vector3<f64>| residuals(p).norm_squared();
        let normal = |p: &Vector3<f64>| {
            // J of the model (−∂r/∂p), so that Jᵀr points downhill.
            let j = -Matrix3::new(-20.0 * p[0], 10.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
            (j.transpose() * j, j.transpose() * residuals(p))
        };
        let project = |p: Vector3<f64>| p;
        let problem = Problem3 {
            cost: &cost,
            normal: &normal,
            project: &project,
        };
        let (p, c) = levenberg_marquardt(&problem, Vector3::new(-1.2, 1.0, 3.0), 1e-15).unwrap();
        assert!((p - Vector3::new(1.0, 1.0, 1.0)).norm() < 1e-6, "{p}");
        assert!(c < 1e-12);
    }
}
