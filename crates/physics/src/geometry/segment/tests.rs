//! Tests of the segment kernel: properties over random segments (proptest)
//! and worked cases (parallel, crossing, collinear, zero-length, extreme
//! magnitudes).

use super::*;
use approx::assert_relative_eq;
use nalgebra::{Quaternion, UnitQuaternion};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// Component-wise `|a - b| <= tol` [m] (nalgebra's `approx` is another
/// major version than the dev-dependency's, so no `assert_relative_eq!`).
#[track_caller]
fn assert_vec_close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) {
    assert!((a - b).amax() <= tol, "{a:?} vs {b:?} (tolerance {tol})");
}

type Segments = [Vector3<f64>; 4];

fn closest(seg: &Segments) -> SegmentPair {
    closest_points_segment_segment(&seg[0], &seg[1], &seg[2], &seg[3])
}

/// `|P(s) - Q(t)|` evaluated directly [m].
fn distance_at(seg: &Segments, s: f64, t: f64) -> f64 {
    let pa = seg[0] + (seg[1] - seg[0]) * s;
    let pb = seg[2] + (seg[3] - seg[2]) * t;
    (pa - pb).norm()
}

/// Brute force over a 201 × 201 grid of (s, t), endpoints included:
/// `(distance, s, t)` of the best node.
fn grid_minimum(seg: &Segments) -> (f64, f64, f64) {
    const N: usize = 200;
    let mut best = (f64::INFINITY, 0.0, 0.0);
    for i in 0..=N {
        let s = i as f64 / N as f64;
        for j in 0..=N {
            let t = j as f64 / N as f64;
            let d = distance_at(seg, s, t);
            if d < best.0 {
                best = (d, s, t);
            }
        }
    }
    best
}

/// Local refinement of the grid minimum by a shrinking 5 × 5 pattern
/// search inside `[0, 1]²` (the objective is convex).
fn refined_minimum(seg: &Segments) -> f64 {
    let (mut best, mut s0, mut t0) = grid_minimum(seg);
    let mut h = 1.0 / 200.0;
    while h > 1e-15 {
        let mut moved = false;
        for i in -2..=2 {
            for j in -2..=2 {
                let s = clamp01(s0 + f64::from(i) * h);
                let t = clamp01(t0 + f64::from(j) * h);
                let d = distance_at(seg, s, t);
                if d < best {
                    best = d;
                    s0 = s;
                    t0 = t;
                    moved = true;
                }
            }
        }
        if !moved {
            h *= 0.5;
        }
    }
    best
}

/// Independent exact minimum: the interior stationary point (if inside
/// the square) and the four endpoint–segment distances.
fn analytic_minimum(seg: &Segments) -> f64 {
    let [p0, p1, q0, q1] = *seg;
    let mut best = distance_point_segment(&p0, &q0, &q1)
        .min(distance_point_segment(&p1, &q0, &q1))
        .min(distance_point_segment(&q0, &p0, &p1))
        .min(distance_point_segment(&q1, &p0, &p1));
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, b, c, e, f) = (
        d1.dot(&d1),
        d1.dot(&d2),
        d1.dot(&r),
        d2.dot(&d2),
        d2.dot(&r),
    );
    let det = a * e - b * b;
    if det > 1e-9 * a * e && a > 0.0 && e > 0.0 {
        let s = (b * f - c * e) / det;
        let t = (a * f - b * c) / det;
        if (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t) {
            best = best.min(distance_at(seg, s, t));
        }
    }
    best
}

fn sin_squared(seg: &Segments) -> f64 {
    let (d1, d2) = (seg[1] - seg[0], seg[3] - seg[2]);
    let denominator = d1.norm_squared() * d2.norm_squared();
    if denominator > 0.0 {
        d1.cross(&d2).norm_squared() / denominator
    } else {
        0.0
    }
}

fn coordinate() -> impl Strategy<Value = f64> {
    -1.0..=1.0f64
}

fn point() -> impl Strategy<Value = Vector3<f64>> {
    (coordinate(), coordinate(), coordinate()).prop_map(|(x, y, z)| v(x, y, z))
}

/// Random segment pairs in `[-1, 1]³`, with the degenerate families
/// generated on purpose: zero-length (either, both), exactly parallel,
/// anti-parallel, collinear, crossing and sharing an endpoint.
fn segments() -> impl Strategy<Value = Segments> {
    let generic = (point(), point(), point(), point()).prop_map(|(a, b, c, d)| [a, b, c, d]);
    let zero_a = (point(), point(), point()).prop_map(|(a, c, d)| [a, a, c, d]);
    let zero_b = (point(), point(), point()).prop_map(|(a, b, c)| [a, b, c, c]);
    let zero_both = (point(), point()).prop_map(|(a, c)| [a, a, c, c]);
    let parallel = (point(), point(), point(), -1.5..1.5f64)
        .prop_map(|(a, b, c, k)| [a, b, c, c + (b - a) * k]);
    let collinear = (point(), point(), -1.5..2.5f64, -1.5..2.5f64).prop_map(|(a, b, x, y)| {
        let d = b - a;
        [a, b, a + d * x, a + d * y]
    });
    let crossing =
        (point(), point(), point(), 0.0..=1.0f64, 0.0..=1.0f64).prop_map(|(a, b, w, s, lambda)| {
            let x = a + (b - a) * s;
            [a, b, x - w * lambda, x + w * (1.0 - lambda)]
        });
    let shared_end = (point(), point(), point()).prop_map(|(a, b, d)| [a, b, b, d]);
    prop_oneof![
        4 => generic,
        1 => zero_a,
        1 => zero_b,
        1 => zero_both,
        2 => parallel,
        2 => collinear,
        2 => crossing,
        1 => shared_end,
    ]
}

/// A random rigid motion: rotation by a random unit quaternion, then a
/// translation in `[-10, 10]³`.
fn rigid_motion() -> impl Strategy<Value = (UnitQuaternion<f64>, Vector3<f64>)> {
    (point(), coordinate(), point())
        .prop_filter("quaternion too short to normalise", |(xyz, w, _)| {
            xyz.norm_squared() + w * w > 0.01
        })
        .prop_map(|(xyz, w, shift)| {
            let q = Quaternion::new(w, xyz.x, xyz.y, xyz.z);
            (UnitQuaternion::from_quaternion(q), shift * 10.0)
        })
}

fn assert_consistent(seg: &Segments, pair: &SegmentPair) {
    assert!((0.0..=1.0).contains(&pair.s), "s = {}", pair.s);
    assert!((0.0..=1.0).contains(&pair.t), "t = {}", pair.t);
    assert!(pair.distance_squared.is_finite());
    assert!(
        pair.point_a
            .iter()
            .chain(pair.point_b.iter())
            .all(|x| x.is_finite())
    );
    let pa = seg[0] + (seg[1] - seg[0]) * pair.s;
    let pb = seg[2] + (seg[3] - seg[2]) * pair.t;
    assert_vec_close(&pair.point_a, &pa, 1e-15);
    assert_vec_close(&pair.point_b, &pb, 1e-15);
    assert_relative_eq!(
        pair.distance_squared,
        (pa - pb).norm_squared(),
        epsilon = 1e-15
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn distance_is_the_minimum_over_both_segments(seg in segments()) {
        let pair = closest(&seg);
        assert_consistent(&seg, &pair);
        let d = pair.distance_squared.sqrt();
        let (grid, _, _) = grid_minimum(&seg);
        prop_assert!(d <= grid + 1e-12, "d = {d}, grid = {grid}");
        let reference = refined_minimum(&seg).min(analytic_minimum(&seg));
        prop_assert!((d - reference).abs() <= 1e-9, "d = {d}, reference = {reference}");
    }

    #[test]
    fn swapping_the_segments_swaps_the_points(seg in segments()) {
        let pair = closest(&seg);
        let swapped = closest(&[seg[2], seg[3], seg[0], seg[1]]);
        let (d, d_swapped) = (pair.distance_squared.sqrt(), swapped.distance_squared.sqrt());
        prop_assert!((d - d_swapped).abs() <= 1e-12, "{d} vs {d_swapped}");
        prop_assert!((pair.point_a - swapped.point_b).norm() <= 1e-9);
        prop_assert!((pair.point_b - swapped.point_a).norm() <= 1e-9);
    }

    #[test]
    fn rigid_motion_leaves_the_result_unchanged(
        seg in segments(),
        (rotation, shift) in rigid_motion(),
    ) {
        let moved = seg.map(|p| rotation * p + shift);
        let pair = closest(&seg);
        let pair_moved = closest(&moved);
        assert_consistent(&moved, &pair_moved);
        let (d, d_moved) = (pair.distance_squared.sqrt(), pair_moved.distance_squared.sqrt());
        prop_assert!((d - d_moved).abs() <= 1e-12 * d.max(1.0), "{d} vs {d_moved}");
        // s, t are compared where the minimiser is unique and well
        // conditioned (clearly skew axes), and where the conventions fix
        // it (zero length: parameter 0; exactly parallel: middle of the
        // overlap, a frame-independent choice). A parameter on a segment
        // of length ℓ is the foot of a point at distance up to D + ℓ (D the
        // segments' distance) divided by ℓ²; moving the points rounds them
        // by ε·|x| (|x| the largest moved coordinate), which shifts that
        // parameter by about ε·|x|·(D + ℓ)/ℓ². It is compared only where
        // that is below 1e-10 (proptest found a 1e-4 m segment 1.6 m from
        // its partner, shifted by 9 m: t moved by 1.3e-7, as this predicts).
        let sin2 = sin_squared(&seg);
        let extent = moved.iter().map(|p| p.norm()).fold(1.0, f64::max);
        let conditioned = |length: f64| {
            length == 0.0 || f64::EPSILON * extent * (d + length) <= 1e-10 * length * length
        };
        if !(1e-24..=1e-6).contains(&sin2) {
            if conditioned((seg[1] - seg[0]).norm()) {
                prop_assert!((pair.s - pair_moved.s).abs() <= 1e-8, "{} vs {}", pair.s, pair_moved.s);
            }
            if conditioned((seg[3] - seg[2]).norm()) {
                prop_assert!((pair.t - pair_moved.t).abs() <= 1e-8, "{} vs {}", pair.t, pair_moved.t);
            }
        }
    }

    #[test]
    fn same_inputs_give_the_same_bits(seg in segments()) {
        let (x, y) = (closest(&seg), closest(&seg));
        prop_assert_eq!(x.s.to_bits(), y.s.to_bits());
        prop_assert_eq!(x.t.to_bits(), y.t.to_bits());
        prop_assert_eq!(x.distance_squared.to_bits(), y.distance_squared.to_bits());
    }

    #[test]
    fn point_segment_matches_brute_force(p in point(), a0 in point(), a1 in point()) {
        let (t, q) = closest_point_on_segment(&p, &a0, &a1);
        prop_assert!((0.0..=1.0).contains(&t));
        let d = distance_point_segment(&p, &a0, &a1);
        prop_assert!((d - (p - q).norm()).abs() <= 1e-15);
        let brute = (0..=1000)
            .map(|i| (p - (a0 + (a1 - a0) * (f64::from(i) / 1000.0))).norm())
            .fold(f64::INFINITY, f64::min);
        prop_assert!(d <= brute + 1e-12);
    }

    #[test]
    fn axis_angle_is_within_zero_and_right_angle(seg in segments()) {
        let angle = axis_angle(&seg[0], &seg[1], &seg[2], &seg[3]);
        prop_assert!((0.0..=FRAC_PI_2).contains(&angle));
    }
}

#[test]
fn parallel_offset_segments() {
    let pair = closest_points_segment_segment(
        &v(0., 0., 0.),
        &v(1., 0., 0.),
        &v(0., 1., 0.),
        &v(1., 1., 0.),
    );
    assert_relative_eq!(pair.distance_squared.sqrt(), 1.0, epsilon = 1e-15);
    // Full overlap: the middle of the overlap.
    assert_relative_eq!(pair.s, 0.5, epsilon = 1e-15);
    assert_relative_eq!(pair.t, 0.5, epsilon = 1e-15);
    assert_vec_close(&pair.point_a, &v(0.5, 0., 0.), 1e-15);
    assert_vec_close(&pair.point_b, &v(0.5, 1., 0.), 1e-15);
}

#[test]
fn anti_parallel_partly_overlapping_segments() {
    // A along x from 0 to 2, B from x = 3 back to x = 1, 0.5 above:
    // overlap x ∈ [1, 2], middle x = 1.5.
    let pair = closest_points_segment_segment(
        &v(0., 0., 0.),
        &v(2., 0., 0.),
        &v(3., 0., 0.5),
        &v(1., 0., 0.5),
    );
    assert_relative_eq!(pair.distance_squared.sqrt(), 0.5, epsilon = 1e-15);
    assert_relative_eq!(pair.s, 0.75, epsilon = 1e-15);
    assert_relative_eq!(pair.t, 0.75, epsilon = 1e-15);
    assert_vec_close(&pair.point_b, &v(1.5, 0., 0.5), 1e-15);
}

#[test]
fn crossing_segments_meet_at_the_crossing() {
    let pair = closest_points_segment_segment(
        &v(-1., 0., 0.),
        &v(1., 0., 0.),
        &v(0.5, -1., 0.),
        &v(0.5, 1., 0.),
    );
    assert_eq!(pair.distance_squared, 0.0);
    assert_relative_eq!(pair.s, 0.75, epsilon = 1e-15);
    assert_relative_eq!(pair.t, 0.5, epsilon = 1e-15);
    assert_vec_close(&pair.point_a, &v(0.5, 0., 0.), 1e-15);
    assert_vec_close(&pair.point_b, &v(0.5, 0., 0.), 1e-15);
}

#[test]
fn skew_perpendicular_segments() {
    // Interior closest points: common perpendicular of length 2.
    let pair = closest_points_segment_segment(
        &v(-1., 0., 0.),
        &v(1., 0., 0.),
        &v(0.2, -1., 2.),
        &v(0.2, 1., 2.),
    );
    assert_relative_eq!(pair.distance_squared.sqrt(), 2.0, epsilon = 1e-15);
    assert_vec_close(&pair.point_a, &v(0.2, 0., 0.), 1e-15);
    assert_vec_close(&pair.point_b, &v(0.2, 0., 2.), 1e-15);
    // Beyond the end of A: endpoint (1, 0, 0) against the middle of B.
    let pair = closest_points_segment_segment(
        &v(0., 0., 0.),
        &v(1., 0., 0.),
        &v(2., -1., 1.),
        &v(2., 1., 1.),
    );
    assert_relative_eq!(pair.distance_squared, 2.0, epsilon = 1e-15);
    assert_eq!(pair.s, 1.0);
    assert_relative_eq!(pair.t, 0.5, epsilon = 1e-15);
}

#[test]
fn collinear_overlapping_segments() {
    // Overlap x ∈ [1, 2]; middle x = 1.5.
    let pair = closest_points_segment_segment(
        &v(0., 0., 0.),
        &v(2., 0., 0.),
        &v(1., 0., 0.),
        &v(3., 0., 0.),
    );
    assert_eq!(pair.distance_squared, 0.0);
    assert_relative_eq!(pair.s, 0.75, epsilon = 1e-15);
    assert_relative_eq!(pair.t, 0.25, epsilon = 1e-15);
    // One inside the other: the middle of the shorter one.
    let pair = closest_points_segment_segment(
        &v(0., 0., 0.),
        &v(4., 0., 0.),
        &v(3., 0., 0.),
        &v(1., 0., 0.),
    );
    assert_eq!(pair.distance_squared, 0.0);
    assert_vec_close(&pair.point_a, &v(2., 0., 0.), 1e-15);
}

#[test]
fn collinear_disjoint_segments_give_the_gap() {
    let pair = closest_points_segment_segment(
        &v(0., 0., 0.),
        &v(1., 0., 0.),
        &v(2.5, 0., 0.),
        &v(4., 0., 0.),
    );
    assert_relative_eq!(pair.distance_squared.sqrt(), 1.5, epsilon = 1e-15);
    assert_eq!((pair.s, pair.t), (1.0, 0.0));
    // Reversed B, and B before A.
    let pair = closest_points_segment_segment(
        &v(0., 0., 0.),
        &v(1., 0., 0.),
        &v(4., 0., 0.),
        &v(2.5, 0., 0.),
    );
    assert_eq!((pair.s, pair.t), (1.0, 1.0));
    let pair = closest_points_segment_segment(
        &v(0., 0., 0.),
        &v(1., 0., 0.),
        &v(-3., 0., 0.),
        &v(-0.5, 0., 0.),
    );
    assert_relative_eq!(pair.distance_squared.sqrt(), 0.5, epsilon = 1e-15);
    assert_eq!((pair.s, pair.t), (0.0, 1.0));
}

#[test]
fn both_zero_length_give_the_point_distance() {
    let (p, q) = (v(1., 2., 3.), v(-1., 2., 3.5));
    let pair = closest_points_segment_segment(&p, &p, &q, &q);
    assert_relative_eq!(pair.distance_squared, 4.25, epsilon = 1e-15);
    assert_eq!((pair.s, pair.t), (0.0, 0.0));
    assert_eq!((pair.point_a, pair.point_b), (p, q));
}

#[test]
fn one_zero_length_gives_the_point_segment_distance() {
    let (p, a0, a1) = (v(0.5, 1., 0.), v(0., 0., 0.), v(1., 0., 0.));
    let pair = closest_points_segment_segment(&p, &p, &a0, &a1);
    assert_relative_eq!(pair.distance_squared.sqrt(), 1.0, epsilon = 1e-15);
    assert_eq!(pair.s, 0.0);
    assert_relative_eq!(pair.t, 0.5, epsilon = 1e-15);
    let pair = closest_points_segment_segment(&a0, &a1, &p, &p);
    assert_relative_eq!(pair.s, 0.5, epsilon = 1e-15);
    assert_eq!(pair.t, 0.0);
    // Beyond the end.
    let far = v(3., 0., 4.);
    let pair = closest_points_segment_segment(&a0, &a1, &far, &far);
    assert_relative_eq!(pair.distance_squared.sqrt(), 20f64.sqrt(), epsilon = 1e-15);
    assert_eq!(pair.s, 1.0);
    assert_relative_eq!(
        pair.distance_squared.sqrt(),
        distance_point_segment(&far, &a0, &a1),
        epsilon = 1e-15
    );
}

#[test]
fn nearly_parallel_is_continuous_with_exactly_parallel() {
    let (p0, p1) = (v(0., 0., 0.), v(1., 0., 0.));
    let centre = v(0.5, 0., 1.);
    let parallel = closest_points_segment_segment(
        &p0,
        &p1,
        &(centre - v(0.5, 0., 0.)),
        &(centre + v(0.5, 0., 0.)),
    );
    for angle in [1e-15_f64, 1e-12, 1e-9, 1e-7, 1e-6, 1e-5, 1e-3] {
        // Twist about the common perpendicular (z): skew lines, distance
        // exactly 1 at every angle.
        let half = 0.5 * v(angle.cos(), angle.sin(), 0.);
        let twisted = closest_points_segment_segment(&p0, &p1, &(centre - half), &(centre + half));
        assert_relative_eq!(twisted.distance_squared.sqrt(), 1.0, epsilon = 1e-12);
        // Tilt in the plane of the axes: the true minimum is 1 - sin(angle)/2,
        // and the result stays within angle × length of the parallel answer.
        let half = 0.5 * v(angle.cos(), 0., angle.sin());
        let tilted = closest_points_segment_segment(&p0, &p1, &(centre - half), &(centre + half));
        // Below the parallel threshold (sin² θ <= 1e-12) the middle of the
        // overlap is kept, which costs at most sin θ × overlap length.
        let d = tilted.distance_squared.sqrt();
        let exact = 1.0 - 0.5 * angle.sin();
        assert!(
            d >= exact - 1e-15 && d <= exact + angle.sin(),
            "{angle}: {d}"
        );
        if angle >= 1e-5 || angle <= 1e-9 {
            assert_relative_eq!(d, exact, epsilon = 1e-9);
        }
        assert!((d - parallel.distance_squared.sqrt()).abs() <= angle);
        if angle <= 1e-9 {
            // Same branch as exactly parallel: the same contact point.
            assert_relative_eq!(tilted.s, parallel.s, epsilon = 2.0 * angle);
            assert_relative_eq!(tilted.t, parallel.t, epsilon = 2.0 * angle);
        }
    }
}

#[test]
fn tiny_and_large_inputs_never_give_nan() {
    let cases = [
        [
            v(0., 0., 0.),
            v(1e-200, 0., 0.),
            v(0., 1., 0.),
            v(1., 1., 0.),
        ],
        [
            v(0., 0., 0.),
            v(1e-160, 1e-160, 0.),
            v(1e-160, 0., 0.),
            v(0., 1e-160, 0.),
        ],
        [
            v(1e150, 0., 0.),
            v(-1e150, 0., 0.),
            v(0., 1e150, 1.),
            v(0., -1e150, 1.),
        ],
        [
            v(0., 0., 0.),
            v(1., 0., 0.),
            v(1e-300, 1e-300, 0.),
            v(2e-300, 1e-300, 0.),
        ],
    ];
    for seg in &cases {
        let pair = closest(seg);
        assert!((0.0..=1.0).contains(&pair.s) && (0.0..=1.0).contains(&pair.t));
        assert!(pair.distance_squared.is_finite(), "{pair:?}");
        let angle = axis_angle(&seg[0], &seg[1], &seg[2], &seg[3]);
        assert!(angle.is_finite());
    }
}

#[test]
fn closest_point_on_segment_cases() {
    let (a0, a1) = (v(0., 0., 0.), v(2., 0., 0.));
    let (t, q) = closest_point_on_segment(&v(0.5, 1., 0.), &a0, &a1);
    assert_relative_eq!(t, 0.25, epsilon = 1e-15);
    assert_vec_close(&q, &v(0.5, 0., 0.), 1e-15);
    assert_eq!(
        closest_point_on_segment(&v(-1., 1., 0.), &a0, &a1),
        (0.0, a0)
    );
    assert_eq!(closest_point_on_segment(&v(5., 1., 0.), &a0, &a1).0, 1.0);
    assert_eq!(
        closest_point_on_segment(&v(5., 1., 0.), &a1, &a1),
        (0.0, a1)
    );
    assert_relative_eq!(
        distance_point_segment(&v(5., 4., 0.), &a0, &a1),
        5.0,
        epsilon = 1e-15
    );
    assert_relative_eq!(
        distance_point_segment(&v(1., 0., 3.), &a0, &a1),
        3.0,
        epsilon = 1e-15
    );
    assert_relative_eq!(
        distance_point_segment(&v(3., 4., 0.), &a0, &a0),
        5.0,
        epsilon = 1e-15
    );
}

#[test]
fn projection_overlap_cases() {
    let (p0, p1) = (v(0., 0., 0.), v(2., 0., 0.));
    // Overlapping, offset sideways: parameters are metres along A.
    let overlap = projection_overlap(&p0, &p1, &v(1., 0.3, 0.), &v(3., 0.3, 0.));
    assert_eq!(overlap, Some((1.0, 2.0)));
    // Anti-parallel: the same stretch.
    let overlap = projection_overlap(&p0, &p1, &v(3., 0., 0.3), &v(1., 0., 0.3));
    assert_eq!(overlap, Some((1.0, 2.0)));
    // B inside A, and A inside B.
    assert_eq!(
        projection_overlap(&p0, &p1, &v(0.5, 1., 0.), &v(1.5, 1., 0.)),
        Some((0.5, 1.5))
    );
    assert_eq!(
        projection_overlap(&p0, &p1, &v(-1., 1., 0.), &v(5., 1., 0.)),
        Some((0.0, 2.0))
    );
    // Touching end to end: a single point.
    assert_eq!(
        projection_overlap(&p0, &p1, &v(2., 0.1, 0.), &v(4., 0.1, 0.)),
        Some((2.0, 2.0))
    );
    // Disjoint, on either side.
    assert_eq!(
        projection_overlap(&p0, &p1, &v(2.5, 0., 0.), &v(4., 0., 0.)),
        None
    );
    assert_eq!(
        projection_overlap(&p0, &p1, &v(-3., 0., 0.), &v(-0.1, 0., 0.)),
        None
    );
    // Oriented along A: reversing A measures from the other end.
    assert_eq!(
        projection_overlap(&p1, &p0, &v(1., 0.3, 0.), &v(3., 0.3, 0.)),
        Some((0.0, 1.0))
    );
    // Zero length.
    assert_eq!(
        projection_overlap(&p0, &p0, &v(0., 0., 0.), &v(1., 0., 0.)),
        None
    );
    assert_eq!(
        projection_overlap(&p0, &p1, &v(1., 0., 0.), &v(1., 0., 0.)),
        None
    );
}

#[test]
fn axis_angle_cases() {
    let (o, x, y) = (v(0., 0., 0.), v(1., 0., 0.), v(0., 1., 0.));
    assert_relative_eq!(axis_angle(&o, &x, &o, &y), FRAC_PI_2, epsilon = 1e-15);
    assert_eq!(axis_angle(&o, &x, &y, &(y + x * 3.0)), 0.0);
    assert_eq!(axis_angle(&o, &x, &(y + x), &y), 0.0);
    assert_relative_eq!(
        axis_angle(&o, &x, &o, &v(1., 1., 0.)),
        FRAC_PI_4,
        epsilon = 1e-15
    );
    assert_relative_eq!(
        axis_angle(&o, &x, &o, &v(-1., 1., 0.)),
        FRAC_PI_4,
        epsilon = 1e-15
    );
    assert_relative_eq!(
        axis_angle(&o, &x, &o, &v(1., 1e-9, 0.)),
        1e-9,
        max_relative = 1e-12
    );
    assert_eq!(axis_angle(&o, &o, &o, &y), 0.0);
    assert_eq!(axis_angle(&o, &x, &y, &y), 0.0);
}
