//! Surface area of the union (module `union`, "Method").

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use super::Arms;
use super::quadrature::integrate;

/// Surface area of the union: `n_arms × (cylinder + 2 caps)` exposed on one
/// arm (all arms are equivalent under the shape's symmetries).
pub(super) fn surface_area_hr(arms: Arms, h: f64, r: f64, tol: f64) -> f64 {
    let arm = cylinder_exposed(arms, h, r) + 2.0 * cap_exposed(arms, h, r, tol);
    arms.count() as f64 * arm
}

/// Exposed side area of the arm along `x` (both halves `x ∈ [−h, h]`):
/// `2 ∫₀^{2π} r max(h − r m(θ), 0) dθ` with `m = |cos θ|` (cross) or
/// `max(|cos θ|, |sin θ|)` (star), reduced by symmetry to
/// `8r J(π/2)` resp. `16r J(π/4)` with `J` from [`exposed_length_integral`].
/// For `h ≥ r` this is `4πrh − 8r²` (cross) and `4πrh − 8√2 r²` (star).
pub(super) fn cylinder_exposed(arms: Arms, h: f64, r: f64) -> f64 {
    match (arms.y, arms.z) {
        (false, _) => 4.0 * PI * r * h,
        (true, false) => 8.0 * r * exposed_length_integral(h, r, FRAC_PI_2),
        (true, true) => 16.0 * r * exposed_length_integral(h, r, FRAC_PI_4),
    }
}

/// `J = ∫₀^{θmax} max(h − r cos θ, 0) dθ = h(θmax − θ₀) − r(sin θmax − sin θ₀)`
/// with `θ₀ = acos(min(h/r, 1))` (0 when `θ₀ ≥ θmax`), `θmax ≤ π/2`.
pub(super) fn exposed_length_integral(h: f64, r: f64, theta_max: f64) -> f64 {
    let theta0 = (h / r).min(1.0).acos();
    if theta0 >= theta_max {
        return 0.0;
    }
    let j = h * (theta_max - theta0) - r * (theta_max.sin() - theta0.sin());
    j.max(0.0)
}

/// Exposed area of one end cap of the arm along `x`:
/// `r² ∫₀^{2π} (1 − cos α*(φ)) dφ = 4r² ∫₀^{π/2} (…) dφ`, where the polar
/// angles `α ∈ (α*, π/2]` are hidden (see [`hidden_cap_cos`]).
pub(super) fn cap_exposed(arms: Arms, h: f64, r: f64, tol: f64) -> f64 {
    let eta = h / r;
    if !arms.y || eta >= 1.0 {
        return 2.0 * PI * r * r; // caps of long arms are never occluded
    }
    let mut breaks = vec![0.0, FRAC_PI_2, eta.acos()];
    if arms.z {
        breaks.extend([eta.asin(), FRAC_PI_4]);
    }
    breaks.sort_by(f64::total_cmp);
    let integrand = |phi: f64| {
        let (s, c) = phi.sin_cos();
        let hidden = if arms.z {
            hidden_cap_cos(c, eta).max(hidden_cap_cos(s, eta))
        } else {
            hidden_cap_cos(c, eta)
        };
        [1.0 - hidden]
    };
    let [j] = integrate(integrand, &breaks, tol);
    4.0 * r * r * j
}

/// `cos α*` of the first hidden polar angle on the cap meridian at azimuth
/// `φ`, where `k = |n_y| / sin α = |cos φ|` for the arm along `y` (`|n_z| /
/// sin α = |sin φ|` for the arm along `z`) and `η = h/r`. The point at polar angle `α` is hidden iff
/// `k sin α − cos α > η`; the left side increases on `[0, π/2]`, so the hidden
/// set is `(α*, π/2]` with `cos α* = (k sqrt(1 + k² − η²) − η)/(1 + k²)` when
/// `k > η`, and empty (`cos α* = 0`, `α* = π/2`) otherwise.
pub(super) fn hidden_cap_cos(k: f64, eta: f64) -> f64 {
    let k = k.abs();
    if k <= eta {
        return 0.0;
    }
    let v = (k * (1.0 + k * k - eta * eta).max(0.0).sqrt() - eta) / (1.0 + k * k);
    v.clamp(0.0, 1.0)
}
