//! Volume, surface area and second moments of the union of mutually
//! perpendicular spherocylinders crossing at their common centre, and the
//! sphericity Ψ ↔ aspect ratio `a = L/d` map built on them.
//!
//! All results are for unit element diameter `d = 1` (radius `r = 1/2`); an
//! arm of tip-to-tip length `L = a d` has a segment from `−h` to `h` along its
//! axis, `h = (a − 1)/2` [d]. Scale volumes by `d³`, areas by `d²` and second
//! moments by `d⁵`.
//!
//! # Method
//!
//! **Volume and second moments.** Every shape is symmetric under `x → −x`,
//! `y → −y`, `z → −z`, so the integrals run over the octant `x, z ≥ 0` and are
//! multiplied by 8 (the factor 2 in `y` is already in the half-length below).
//! At fixed `(x, z)` each arm occupies a symmetric interval `|y| < a_i(x, z)`:
//!
//! - arm along `x`: `a_x = sqrt(r² − z² − max(x − h, 0)²)`;
//! - arm along `y`: `a_y = h + sqrt(r² − x² − z²)` for `x² + z² < r²`;
//! - arm along `z`: `a_z = sqrt(r² − x² − max(z − h, 0)²)`,
//!
//! so the union occupies `|y| < A = max_i a_i`. At fixed `z` every `a_i` is a
//! constant or the upper half `c + sqrt(ρ² − (x − x₀)²)` of a circle, so the
//! inner integrals `∫A dx`, `∫x²A dx`, `∫A³/3 dx` are **exact**: the maximum
//! only switches where two circles (or a circle and a line) intersect, and
//! those points are solved in closed form; between them the winning piece is
//! integrated with its antiderivative. The outer integral over `z` uses
//! global adaptive Gauss–Kronrod (7/15) quadrature with breakpoints at the
//! kinks; on `[0, r]` it substitutes `z = r sin t`, which removes the
//! square-root singularity of `sqrt(r² − z²)` at `z = r`.
//!
//! **Surface area.** By symmetry `A = n_arms ×` (exposed area of the arm
//! along `x`). A point `(x, r cos θ, r sin θ)` of its cylinder (`0 ≤ x ≤ h`)
//! is inside the arm along `y` iff `x < min(h, r|cos θ|)` (and `h ≤ r|cos θ|`
//! makes the whole generator hidden), so the exposed length at angle `θ` is
//! `max(h − r|cos θ|, 0)` for the cross and `max(h − r max(|cos θ|, |sin θ|), 0)`
//! for the star — integrated over `θ` in closed form. A point
//! `(h, 0, 0) + r n` of the end cap (`n_x ≥ 0`) is inside the arm along `y`
//! iff `|n_y| − n_x > h/r` (expand `|p|²`-type distance to the `y` segment:
//! `2h² + 2hr(n_x − |n_y|) < 0`), a linear condition on `n`; at fixed azimuth
//! `φ` the hidden polar angles form one interval `(α*(φ), π/2]` with a closed
//! form `cos α*`, and the remaining 1D integral over `φ` is smooth between
//! known breakpoints.
//!
//! Nothing here allocates per evaluation except the adaptive quadrature's
//! interval list; `union_geometry` takes well under a millisecond.

use std::f64::consts::PI;

mod quadrature;
mod root;
mod surface;
#[cfg(test)]
mod tests;
mod volume;

use super::ShapeKind;
use root::illinois;
use surface::surface_area_hr;
use volume::body_moments;

/// Element radius for unit diameter, `r = d/2` [d].
const RADIUS: f64 = 0.5;

/// Largest aspect ratio `L/d` searched by [`aspect_ratio_for_sphericity`] and
/// covered by [`sphericity_range`] [-]. At `L/d = 50` a cross has
/// `Ψ ≈ 0.283` and a star `Ψ ≈ 0.248`, far below the study's range.
pub const MAX_ASPECT_RATIO: f64 = 50.0;

/// Largest aspect ratio [`union_geometry`] accepts; larger inputs are clamped
/// to it so that nothing overflows [-].
const MAX_INPUT_ASPECT_RATIO: f64 = 1e12;

/// Relative tolerance of the outer adaptive quadratures [-].
const DEFAULT_TOL: f64 = 1e-12;

/// Root-search target: stop when `|Ψ(a) − Ψ_target| < PSI_TOL` [-].
const PSI_TOL: f64 = 1e-12;

/// Union geometry for unit diameter; scale volume by d^3, area by d^2, second moments by d^5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnionGeometry {
    /// Volume of the union [d³].
    pub volume: f64,
    /// Surface area of the union (the boundary of the union, internal
    /// surfaces excluded) [d²].
    pub surface_area: f64,
    /// ∫x² dV, ∫y² dV, ∫z² dV over the union [d^5] (body frame; products of inertia vanish by the reflection symmetries; centre of mass at origin)
    pub second_moments: [f64; 3],
}

/// Union geometry of `kind` at aspect ratio `aspect_ratio = L/d` for unit
/// diameter (see [`UnionGeometry`] for units).
///
/// A sphere ignores the aspect ratio (`h = 0`). For crosses and stars
/// `aspect_ratio` below 1 or NaN is treated as 1 (a sphere) and values above
/// `1e12` are clamped to `1e12`, so the result is always finite.
pub fn union_geometry(kind: ShapeKind, aspect_ratio: f64) -> UnionGeometry {
    let arms = Arms::of(kind);
    let h = half_length(kind, aspect_ratio);
    geometry_hr(arms, h, RADIUS, DEFAULT_TOL)
}

/// Ψ = π^{1/3} (6V)^{2/3} / A of the union.
///
/// Dimensionless; exactly 1 for a sphere (the formula would give 1 − 1e-16
/// from rounding), 1 to rounding for any shape at `aspect_ratio <= 1`
/// (kept as computed: the root search of
/// [`aspect_ratio_for_sphericity`] starts there, and every cross and star
/// template depends on it bit for bit), decreasing with `aspect_ratio`
/// for crosses and stars.
pub fn sphericity(kind: ShapeKind, aspect_ratio: f64) -> f64 {
    if kind == ShapeKind::Sphere {
        return 1.0;
    }
    let g = union_geometry(kind, aspect_ratio);
    sphericity_of(g.volume, g.surface_area)
}

/// Reachable Ψ range [min, max] of the shape for a in [1, MAX_ASPECT_RATIO] (sphere: [1,1]).
///
/// The maximum is exactly 1 (the sphere at `a = 1`), the minimum is
/// `Ψ(MAX_ASPECT_RATIO)` because Ψ decreases monotonically with `a`.
pub fn sphericity_range(kind: ShapeKind) -> (f64, f64) {
    match kind {
        ShapeKind::Sphere => (1.0, 1.0),
        ShapeKind::Cross | ShapeKind::Star => (sphericity(kind, MAX_ASPECT_RATIO), 1.0),
    }
}

/// Inverse of [`sphericity`]: the aspect ratio `a = L/d ∈ [1,
/// MAX_ASPECT_RATIO]` with `Ψ(a) = psi`, or `None` when `psi` lies outside
/// [`sphericity_range`] (or is NaN).
///
/// Ψ decreases monotonically with `a` (tested on a grid), so the root is
/// unique; it is found with the Illinois variant of regula falsi on the
/// bracket `[1, MAX_ASPECT_RATIO]`, to `|Ψ(a) − psi| < 1e-12`. A sphere
/// answers `Some(1.0)` for `psi = 1` (within 1e-12) and `None` otherwise.
pub fn aspect_ratio_for_sphericity(kind: ShapeKind, psi: f64) -> Option<f64> {
    if !psi.is_finite() || psi > 1.0 + PSI_TOL {
        return None;
    }
    if kind == ShapeKind::Sphere {
        return ((psi - 1.0).abs() <= PSI_TOL).then_some(1.0);
    }
    if psi >= 1.0 {
        return Some(1.0);
    }
    let f = |a: f64| sphericity(kind, a) - psi;
    let f_max = f(MAX_ASPECT_RATIO);
    if f_max > PSI_TOL {
        return None; // psi below the reachable range
    }
    if f_max >= 0.0 {
        return Some(MAX_ASPECT_RATIO);
    }
    Some(illinois(f, (1.0, f(1.0)), (MAX_ASPECT_RATIO, f_max)))
}

/// Ψ from volume [d³] and area [d²]; 1 for the degenerate `A = 0` (never NaN).
fn sphericity_of(volume: f64, area: f64) -> f64 {
    if area > 0.0 {
        PI.cbrt() * (6.0 * volume).powf(2.0 / 3.0) / area
    } else {
        1.0
    }
}

/// Segment half-length `h = (a − 1)/2` [d] of `kind` at aspect ratio `a`
/// (sanitised: NaN or `a < 1` → 1, `a > 1e12` → 1e12; sphere → 0).
fn half_length(kind: ShapeKind, aspect_ratio: f64) -> f64 {
    if kind == ShapeKind::Sphere || aspect_ratio.is_nan() {
        return 0.0;
    }
    0.5 * (aspect_ratio.clamp(1.0, MAX_INPUT_ASPECT_RATIO) - 1.0)
}

/// Which arms the shape has besides the one along `x`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Arms {
    y: bool,
    z: bool,
}

impl Arms {
    fn of(kind: ShapeKind) -> Self {
        match kind {
            ShapeKind::Sphere => Arms { y: false, z: false },
            ShapeKind::Cross => Arms { y: true, z: false },
            ShapeKind::Star => Arms { y: true, z: true },
        }
    }

    fn count(self) -> usize {
        1 + usize::from(self.y) + usize::from(self.z)
    }
}

/// Full geometry for segment half-length `h` and radius `r` (any units;
/// `tol` is the relative tolerance of the adaptive quadratures).
fn geometry_hr(arms: Arms, h: f64, r: f64, tol: f64) -> UnionGeometry {
    let [volume, ix, iy, iz] = body_moments(arms, h, r, tol);
    UnionGeometry {
        volume,
        surface_area: surface_area_hr(arms, h, r, tol),
        second_moments: [ix, iy, iz],
    }
}
