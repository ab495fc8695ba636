//! The one-dimensional root finder of the Ψ ↔ L/d map.

use super::PSI_TOL;

/// Illinois regula falsi for a root of `f` bracketed by `lo = (a, f(a) ≥ 0)`
/// and `hi = (b, f(b) < 0)`, `a < b`. Falls back to bisection whenever the
/// secant point leaves the bracket; always returns a point of the bracket.
pub(super) fn illinois(f: impl Fn(f64) -> f64, lo: (f64, f64), hi: (f64, f64)) -> f64 {
    let ((mut a, mut fa), (mut b, mut fb)) = (lo, hi);
    if fa.abs() < PSI_TOL {
        return a;
    }
    let mut last_side = 0i8;
    for _ in 0..200 {
        let secant = (a * fb - b * fa) / (fb - fa);
        let c = if secant > a && secant < b {
            secant
        } else {
            0.5 * (a + b)
        };
        let fc = f(c);
        if fc.abs() < PSI_TOL || b - a <= 4.0 * f64::EPSILON * b {
            return c;
        }
        if fc > 0.0 {
            (a, fa) = (c, fc);
            if last_side == 1 {
                fb *= 0.5;
            }
            last_side = 1;
        } else {
            (b, fb) = (c, fc);
            if last_side == -1 {
                fa *= 0.5;
            }
            last_side = -1;
        }
    }
    0.5 * (a + b)
}
