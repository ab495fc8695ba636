//! Closest points, distances and angles between line segments: the geometric
//! kernel of the spherocylinder contact search.
//!
//! A spherocylinder is the set of points within its radius of a segment, so
//! every element–element contact reduces to the closest pair of points of two
//! segments ([`closest_points_segment_segment`]) and every element–point test
//! to [`closest_point_on_segment`]. All functions are allocation-free, total
//! (they accept zero-length segments and parallel axes) and never return NaN
//! for finite inputs. Lengths are in the units of the inputs (metres in the
//! simulator); parameters `s`, `t` are dimensionless fractions of a segment.

use nalgebra::Vector3;

/// Relative parallel test of [`closest_points_segment_segment`]: the axes are
/// treated as parallel when `|d1 × d2|² <= PARALLEL_EPS · |d1|² |d2|²`, that is
/// when `sin² θ <= 1e-12` (θ below about 1e-6 rad) [dimensionless].
const PARALLEL_EPS: f64 = 1e-12;

/// Result of the closest-point query between segments
/// `P(s) = p0 + s (p1 - p0)` and `Q(t) = q0 + t (q1 - q0)`, `s, t ∈ [0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPair {
    /// Parameter of the closest point on the first segment, in `[0, 1]` [-].
    pub s: f64,
    /// Parameter of the closest point on the second segment, in `[0, 1]` [-].
    pub t: f64,
    /// Closest point on the first segment, `P(s)` [m].
    pub point_a: Vector3<f64>,
    /// Closest point on the second segment, `Q(t)` [m].
    pub point_b: Vector3<f64>,
    /// `|P(s) - Q(t)|²` [m²].
    pub distance_squared: f64,
}

/// Clamps `x` to `[0, 1]`; a NaN becomes 0 (`f64::max` returns the non-NaN
/// operand), so no NaN can leave this module through a parameter.
#[inline]
#[allow(
    clippy::manual_clamp,
    reason = "f64::clamp keeps NaN; max/min maps it to 0"
)]
fn clamp01(x: f64) -> f64 {
    x.max(0.0).min(1.0)
}

/// Closest points between the segments `p0–p1` and `q0–q1` [m].
///
/// Algorithm after V. J. Lumelsky, "On fast computation of distance between
/// line segments", Inf. Process. Lett. 21, 55–61 (1985): solve the
/// unconstrained problem for the two lines, clamp `s` to `[0, 1]`, compute the
/// `t` closest to `P(s)` and clamp it; if `t` was clamped, recompute the `s`
/// closest to `Q(t)` and clamp it.
///
/// Special cases, all deterministic (same inputs → same bits):
/// - a zero-length segment (`|p1 - p0|² == 0`: `p0 == p1`, or a length
///   below ~1e-154 m whose square underflows) has `s = 0`; likewise `t = 0`
///   for `q0–q1`; both zero → the two points themselves;
/// - parallel or anti-parallel axes, detected by the relative test
///   `|d1 × d2|² <= 1e-12 |d1|² |d2|²` (`d1 = p1 - p0`, `d2 = q1 - q0`;
///   angles below about 1e-6 rad), have no unique minimiser when their
///   projections overlap (collinear overlap included): `s` is then the
///   **middle of the overlap** of the two projections on the first axis and
///   `t` the parameter of `Q` closest to `P(s)`. This choice is symmetric
///   (swapping the segments gives the same pair of points) and frame
///   independent. When the projections do not overlap the nearest endpoints
///   are returned. For axes treated as parallel but not exactly so, the
///   distance returned exceeds the true minimum by at most `sin θ` times the
///   length of the overlap (≤ 1e-6 of it).
///
/// Returns `s, t ∈ [0, 1]` and never NaN for finite inputs.
#[inline]
pub fn closest_points_segment_segment(
    p0: &Vector3<f64>,
    p1: &Vector3<f64>,
    q0: &Vector3<f64>,
    q1: &Vector3<f64>,
) -> SegmentPair {
    closest_points_of(p0, q0, &SegmentPairSetup::new(p0, p1, q0, q1))
}

/// The products of two segments `p0–p1`, `q0–q1` that the queries on the
/// pair start from, computed once when several queries share them (the
/// contact pass's line test, closest points and 2° rule).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPairSetup {
    /// `d1 = p1 − p0` [m].
    pub d1: Vector3<f64>,
    /// `d2 = q1 − q0` [m].
    pub d2: Vector3<f64>,
    /// `r = p0 − q0` [m].
    pub r: Vector3<f64>,
    /// `a = |d1|²`, `e = |d2|²`, `b = d1·d2`, `c = d1·r`, `f = d2·r` [m²].
    pub a: f64,
    pub e: f64,
    pub b: f64,
    pub c: f64,
    pub f: f64,
    /// `d1 × d2` [m²] and its square `|d1 × d2|²` [m⁴].
    pub cross: Vector3<f64>,
    pub cross_squared: f64,
}

impl SegmentPairSetup {
    #[inline]
    pub fn new(p0: &Vector3<f64>, p1: &Vector3<f64>, q0: &Vector3<f64>, q1: &Vector3<f64>) -> Self {
        let d1 = p1 - p0;
        let d2 = q1 - q0;
        let r = p0 - q0;
        let cross = d1.cross(&d2);
        SegmentPairSetup {
            d1,
            d2,
            r,
            a: d1.norm_squared(),
            e: d2.norm_squared(),
            b: d1.dot(&d2),
            c: d1.dot(&r),
            f: d2.dot(&r),
            cross,
            cross_squared: cross.norm_squared(),
        }
    }
}

/// [`closest_points_segment_segment`] of the segments that start at `p0`
/// and `q0`, from their [`SegmentPairSetup`].
#[inline]
pub fn closest_points_of(
    p0: &Vector3<f64>,
    q0: &Vector3<f64>,
    setup: &SegmentPairSetup,
) -> SegmentPair {
    let SegmentPairSetup {
        d1,
        d2,
        a,
        e,
        b,
        c,
        f,
        cross_squared,
        ..
    } = *setup;
    let (s, t) = if a <= 0.0 && e <= 0.0 {
        (0.0, 0.0)
    } else if a <= 0.0 {
        (0.0, clamp01(f / e))
    } else if e <= 0.0 {
        (clamp01(-c / a), 0.0)
    } else {
        let s = initial_s(a, b, c, e, f, cross_squared);
        refine_t_then_s(a, b, c, e, f, s)
    };
    segment_pair(p0, &d1, q0, &d2, s, t)
}

/// First, clamped estimate of `s` for two non-degenerate segments: the
/// line–line solution `(b f - c e) / |d1 × d2|²`, or, for (near-)parallel axes,
/// the middle of the overlap of the projections ([`parallel_s`]) [-].
///
/// `a = |d1|²`, `b = d1·d2`, `c = d1·r`, `e = |d2|²`, `f = d2·r` with
/// `r = p0 - q0` (all in m²); `cross_squared = |d1 × d2|²` [m⁴].
#[inline]
fn initial_s(a: f64, b: f64, c: f64, e: f64, f: f64, cross_squared: f64) -> f64 {
    if cross_squared > PARALLEL_EPS * a * e {
        clamp01((b * f - c * e) / cross_squared)
    } else {
        parallel_s(a, b, c)
    }
}

/// For parallel axes: the middle of the overlap of `[0, 1]` with the
/// projection `[-c/a, (b - c)/a]` of the second segment on the first axis,
/// clamped to `[0, 1]` (so the nearer endpoint when they do not overlap) [-].
#[inline]
fn parallel_s(a: f64, b: f64, c: f64) -> f64 {
    let s_q0 = -c / a;
    let s_q1 = (b - c) / a;
    let lo = s_q0.min(s_q1).max(0.0);
    let hi = s_q0.max(s_q1).min(1.0);
    clamp01(0.5 * (lo + hi))
}

/// Lumelsky's second and third steps: `t` closest to `P(s)`, clamped; if it
/// was clamped, `s` closest to `Q(t)`, clamped. Arguments as in
/// [`initial_s`]; returns `(s, t)` [-].
#[inline]
fn refine_t_then_s(a: f64, b: f64, c: f64, e: f64, f: f64, s: f64) -> (f64, f64) {
    let t_free = (b * s + f) / e;
    let t = clamp01(t_free);
    if t == t_free {
        (s, t)
    } else {
        (clamp01((b * t - c) / a), t)
    }
}

/// Assembles the [`SegmentPair`] for the parameters `s`, `t` of the segments
/// `p0 + s d1` and `q0 + t d2` [m].
#[inline]
fn segment_pair(
    p0: &Vector3<f64>,
    d1: &Vector3<f64>,
    q0: &Vector3<f64>,
    d2: &Vector3<f64>,
    s: f64,
    t: f64,
) -> SegmentPair {
    let point_a = p0 + d1 * s;
    let point_b = q0 + d2 * t;
    SegmentPair {
        s,
        t,
        point_a,
        point_b,
        distance_squared: (point_a - point_b).norm_squared(),
    }
}

/// Parameter `t ∈ [0, 1]` [-] and point [m] of the segment `a0–a1` closest to
/// `p`; a zero-length segment gives `t = 0` and the point `a0`.
#[inline]
pub fn closest_point_on_segment(
    p: &Vector3<f64>,
    a0: &Vector3<f64>,
    a1: &Vector3<f64>,
) -> (f64, Vector3<f64>) {
    let d = a1 - a0;
    let length_squared = d.norm_squared();
    let t = if length_squared > 0.0 {
        clamp01((p - a0).dot(&d) / length_squared)
    } else {
        0.0
    };
    (t, a0 + d * t)
}

/// Distance from the point `p` to the segment `a0–a1` [m].
#[inline]
pub fn distance_point_segment(p: &Vector3<f64>, a0: &Vector3<f64>, a1: &Vector3<f64>) -> f64 {
    let (_, closest) = closest_point_on_segment(p, a0, a1);
    (p - closest).norm()
}

/// Angle between the lines of the segments `p0–p1` and `q0–q1` [rad], in
/// `[0, π/2]` (the sign of the directions is ignored):
/// `atan2(|d1 × d2|, |d1 · d2|)`, accurate for small and right angles alike.
/// Returns 0 if either segment has zero length (`atan2(0, 0) = 0`).
#[inline]
pub fn axis_angle(
    p0: &Vector3<f64>,
    p1: &Vector3<f64>,
    q0: &Vector3<f64>,
    q1: &Vector3<f64>,
) -> f64 {
    let d1 = p1 - p0;
    let d2 = q1 - q0;
    d1.cross(&d2).norm().atan2(d1.dot(&d2).abs())
}

/// Overlap of the projections of two (near-)parallel segments on the
/// direction `u = (p1 - p0) / |p1 - p0|` of the first one.
///
/// Returns `Some((lo, hi))`, `lo <= hi`, the stretch common to both
/// projections as distances along `u` from `p0` [m] (so `0 <= lo <= hi <=
/// |p1 - p0|`); `lo == hi` when the projections only touch. Returns `None` if
/// they do not overlap or if either segment has zero length. The angle between
/// the axes is not checked: callers apply it to axes within 2° of parallel,
/// whose contact acts at the middle of this stretch, `(lo + hi) / 2`.
#[inline]
pub fn projection_overlap(
    p0: &Vector3<f64>,
    p1: &Vector3<f64>,
    q0: &Vector3<f64>,
    q1: &Vector3<f64>,
) -> Option<(f64, f64)> {
    let d1 = p1 - p0;
    let length_a = d1.norm();
    if length_a <= 0.0 || (q1 - q0).norm_squared() <= 0.0 {
        return None;
    }
    let u = d1 / length_a;
    let sigma0 = (q0 - p0).dot(&u);
    let sigma1 = (q1 - p0).dot(&u);
    let lo = sigma0.min(sigma1).max(0.0);
    let hi = sigma0.max(sigma1).min(length_a);
    (lo <= hi).then_some((lo, hi))
}

#[cfg(test)]
mod tests;
