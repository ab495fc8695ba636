//! Contact force law between elements (docs/spec.md §3, paper Eqs. 3 and 5) and the
//! contact geometry of two spherocylinders, with the 2° parallel rule.

use nalgebra::Vector3;

use super::material::Material;
use crate::geometry::segment::{SegmentPairSetup, closest_points_of, projection_overlap};

/// Below this angle between two axes [rad] a contact acts at the middle of
/// the overlapping stretch of the segments (docs/spec.md §3: 2°).
pub const PARALLEL_ANGLE: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// Where and how deep two spherocylinders overlap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactGeometry {
    /// Overlap δ_n = r_a + r_b − |c_b − c_a| [m], positive in contact.
    pub overlap: f64,
    /// Unit normal from element a (particle i) to element b (particle j).
    pub normal: Vector3<f64>,
    /// Contact point [m] (world frame).
    pub point: Vector3<f64>,
}

/// Geometry of the contact between spherocylinder `a` (segment `a0`–`a1`,
/// radius `ra`) and `b`, or `None` when they do not overlap.
///
/// The overlap always comes from the closest points of the two segments, so
/// the spring part of the normal force is continuous when the 2° rule
/// switches on; the rule only moves the contact point to the middle of the
/// overlapping stretch (on the line halfway between the axes) and makes the
/// normal perpendicular to the axis of `a`. The damping part sees the
/// normal velocity at the moved point and can jump (measured in
/// `crates/physics/tests/physics_contacts.rs`: 13 % of Fn for a rolling cross). Coincident closest points fall back to a deterministic
/// normal ([`fallback_normal`]), never NaN.
pub fn contact_element_element(
    a0: &Vector3<f64>,
    a1: &Vector3<f64>,
    ra: f64,
    b0: &Vector3<f64>,
    b1: &Vector3<f64>,
    rb: f64,
) -> Option<ContactGeometry> {
    contact_of(
        a0,
        a1,
        ra,
        b0,
        b1,
        rb,
        &SegmentPairSetup::new(a0, a1, b0, b1),
    )
}

/// [`contact_element_element`] from the pair's [`SegmentPairSetup`]
/// (shared with [`lines_may_touch_of`] in the contact pass).
#[inline(always)]
pub fn contact_of(
    a0: &Vector3<f64>,
    a1: &Vector3<f64>,
    ra: f64,
    b0: &Vector3<f64>,
    b1: &Vector3<f64>,
    rb: f64,
    setup: &SegmentPairSetup,
) -> Option<ContactGeometry> {
    let closest = closest_points_of(a0, b0, setup);
    let reach = ra + rb;
    if closest.distance_squared >= reach * reach {
        return None;
    }
    let distance = closest.distance_squared.sqrt();
    let overlap = reach - distance;
    // A zero-length segment (a sphere) never takes the 2° rule: its axis
    // angle is 0 but `projection_overlap` refuses it. Testing the lengths
    // first saves spheres the angle.
    if setup.a > 0.0
        && setup.e > 0.0
        && parallel_within_angle(setup.cross_squared, setup.b.abs())
        && let Some((lo, hi)) = projection_overlap(a0, a1, b0, b1)
        && let Some(geometry) = parallel_contact(a0, a1, b0, b1, lo, hi, overlap)
    {
        return Some(geometry);
    }
    let gap = closest.point_b - closest.point_a;
    let normal = if distance > 1e-12 * reach {
        gap / distance
    } else {
        fallback_normal(a0, a1, b0, b1)
    };
    Some(ContactGeometry {
        overlap,
        normal,
        point: 0.5 * (closest.point_a + closest.point_b),
    })
}

/// `tan²` of [`PARALLEL_ANGLE`] (tan 2° = 0.034920769491747…); a unit test
/// checks it against `PARALLEL_ANGLE.tan()`.
const TAN_SQUARED_PARALLEL_ANGLE: f64 = 0.034_920_769_491_747_73 * 0.034_920_769_491_747_73;

/// Relative margin of the fast decision in [`within_parallel_angle`]: far
/// above the round-off of the squares (1e-15) and of `atan2` (1 ulp).
const PARALLEL_MARGIN: f64 = 1e-9;

/// Whether the axes `da`, `db` are within [`PARALLEL_ANGLE`] of each other,
/// exactly as `atan2(|da × db|, |da · db|) < PARALLEL_ANGLE`
/// ([`crate::geometry::segment::axis_angle`]) decides it, but without the
/// `atan2` unless `tan²` of the angle lies within a relative 1e-9 of
/// `tan² 2°` (or the magnitudes are extreme).
#[inline]
pub fn within_parallel_angle(da: &Vector3<f64>, db: &Vector3<f64>) -> bool {
    parallel_within_angle(da.cross(db).norm_squared(), da.dot(db).abs())
}

/// [`within_parallel_angle`] from `|da × db|²` and `|da · db|`.
#[inline]
fn parallel_within_angle(cross_squared: f64, dot: f64) -> bool {
    if dot > 1e-100 && dot < 1e100 {
        let bound = TAN_SQUARED_PARALLEL_ANGLE * (dot * dot);
        if cross_squared > bound * (1.0 + PARALLEL_MARGIN) {
            return false;
        }
        if cross_squared < bound * (1.0 - PARALLEL_MARGIN) {
            return true;
        }
    }
    cross_squared.sqrt().atan2(dot) < PARALLEL_ANGLE
}

/// Quick exact rejection for [`contact_element_element`]: `false` only when
/// the *lines* of the segments `a0`–`a1` and `b0`–`b1` are farther apart
/// than `reach` (with a relative margin of 1e-6), so the segments cannot
/// touch. The line distance is `|(a0 − b0)·n| / |n|` with `n = da × db`;
/// the test is skipped (`true`) for axes within about 1e-3 rad of parallel,
/// where the rounding of `n` could matter, and for degenerate segments.
/// Useless (always `true`) for coplanar segments, as in planar packings.
#[inline]
pub fn lines_may_touch(
    a0: &Vector3<f64>,
    a1: &Vector3<f64>,
    b0: &Vector3<f64>,
    b1: &Vector3<f64>,
    reach: f64,
) -> bool {
    lines_may_touch_of(&SegmentPairSetup::new(a0, a1, b0, b1), reach)
}

/// [`lines_may_touch`] from the pair's [`SegmentPairSetup`].
#[inline]
pub fn lines_may_touch_of(setup: &SegmentPairSetup, reach: f64) -> bool {
    let n2 = setup.cross_squared;
    if n2 > 1e-6 * setup.a * setup.e {
        let along = setup.r.dot(&setup.cross);
        return along * along <= reach * reach * n2 * (1.0 + 1e-6);
    }
    true
}

/// [`contact_element_element`] of two zero-length segments (spheres at
/// `a` and `b`), bit for bit, without the segment kernel: the closest points
/// are the centres themselves, the 2° rule never applies, and coincident
/// centres get the fallback normal `+y`.
#[inline]
pub fn contact_point_point(
    a: &Vector3<f64>,
    ra: f64,
    b: &Vector3<f64>,
    rb: f64,
) -> Option<ContactGeometry> {
    let distance_squared = (a - b).norm_squared();
    let reach = ra + rb;
    if distance_squared >= reach * reach {
        return None;
    }
    let distance = distance_squared.sqrt();
    let gap = b - a;
    let normal = if distance > 1e-12 * reach {
        gap / distance
    } else {
        Vector3::y()
    };
    Some(ContactGeometry {
        overlap: reach - distance,
        normal,
        point: 0.5 * (a + b),
    })
}

/// Contact of two near-parallel segments whose projections overlap on
/// `[lo, hi]` (metres along `a` from `a0`): point in the middle of the
/// stretch, halfway between the axes; normal perpendicular to `a`.
fn parallel_contact(
    a0: &Vector3<f64>,
    a1: &Vector3<f64>,
    b0: &Vector3<f64>,
    b1: &Vector3<f64>,
    lo: f64,
    hi: f64,
    overlap: f64,
) -> Option<ContactGeometry> {
    let axis = (a1 - a0).normalize();
    let on_a = a0 + axis * (0.5 * (lo + hi));
    let (_, on_b) = crate::geometry::segment::closest_point_on_segment(&on_a, b0, b1);
    let gap = on_b - on_a;
    let across = gap - axis * gap.dot(&axis);
    let length = across.norm();
    if length <= 1e-12 * (a1 - a0).norm() {
        return None;
    }
    Some(ContactGeometry {
        overlap,
        normal: across / length,
        point: on_a + 0.5 * gap,
    })
}

/// Deterministic normal for segments whose closest points coincide: the
/// direction perpendicular to both axes, else perpendicular to the one that
/// has length, else `+y`.
pub fn fallback_normal(
    a0: &Vector3<f64>,
    a1: &Vector3<f64>,
    b0: &Vector3<f64>,
    b1: &Vector3<f64>,
) -> Vector3<f64> {
    let (da, db) = (a1 - a0, b1 - b0);
    let cross = da.cross(&db);
    if cross.norm_squared() > 1e-24 * da.norm_squared() * db.norm_squared() && cross.norm() > 0.0 {
        return cross.normalize();
    }
    let axis = if da.norm_squared() >= db.norm_squared() {
        da
    } else {
        db
    };
    if axis.norm_squared() == 0.0 {
        return Vector3::y();
    }
    // Any perpendicular of `axis`, chosen from the coordinate axis least
    // aligned with it.
    let helper = if axis.x.abs() <= axis.y.abs() && axis.x.abs() <= axis.z.abs() {
        Vector3::x()
    } else if axis.y.abs() <= axis.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    axis.cross(&helper).normalize()
}

/// Normal force magnitude, paper Eq. 3:
/// `F_n = max(0, (k_n/2) δ_n − η_n sqrt(2 m_ij k_n) v_n)` [N], with `v_n`
/// [m/s] positive when the surfaces separate and `m_ij` [kg] the effective
/// mass of the pair.
#[inline]
pub fn normal_force(
    material: &Material,
    overlap: f64,
    normal_velocity: f64,
    effective_mass: f64,
) -> f64 {
    normal_force_damped(
        material,
        overlap,
        normal_velocity,
        normal_damping(material, effective_mass),
    )
}

/// Normal damping coefficient `η_n sqrt(2 m_ij k_n)` [N s/m] of a pair of
/// effective mass `m_ij` [kg].
#[inline]
pub fn normal_damping(material: &Material, effective_mass: f64) -> f64 {
    material.eta_n * (2.0 * effective_mass * material.kn).sqrt()
}

/// Tangential damping coefficient `η_t sqrt(2 m_ij k_t)` [N s/m].
#[inline]
pub fn tangential_damping(material: &Material, effective_mass: f64) -> f64 {
    material.eta_t * (2.0 * effective_mass * material.kt).sqrt()
}

/// [`normal_force`] with the damping coefficient of [`normal_damping`]
/// given (the same arithmetic: a pair's coefficient can be computed once).
#[inline]
pub fn normal_force_damped(
    material: &Material,
    overlap: f64,
    normal_velocity: f64,
    damping: f64,
) -> f64 {
    let spring = 0.5 * material.kn * overlap;
    (spring - damping * normal_velocity).max(0.0)
}

/// Outcome of one step of the tangential law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tangential {
    /// Tangential force on particle j [N].
    pub force: Vector3<f64>,
    /// Updated accumulated tangential displacement δ_t [m].
    pub displacement: Vector3<f64>,
    /// Whether the Coulomb cap was hit (gross sliding).
    pub sliding: bool,
}

/// One step of the tangential law, paper Eq. 5: the stored displacement is
/// re-projected into the tangent plane of `normal` (magnitude preserved),
/// advanced by `v_t dt`, and the force
/// `F_t = −((k_t/2) δ_t + η_t sqrt(2 m_ij k_t) v_t)` is capped at
/// `μ (k_n/2) δ_n`; when capped, δ_t is rescaled so the spring alone sits at
/// the cap. `tangential_velocity` [m/s] is `v_j(c) − v_i(c)` minus its normal
/// part.
#[inline]
pub fn tangential_force(
    material: &Material,
    history: &Vector3<f64>,
    normal: &Vector3<f64>,
    tangential_velocity: &Vector3<f64>,
    overlap: f64,
    effective_mass: f64,
    dt: f64,
) -> Tangential {
    tangential_force_damped(
        material,
        history,
        normal,
        tangential_velocity,
        overlap,
        tangential_damping(material, effective_mass),
        dt,
    )
}

/// [`tangential_force`] with the damping coefficient of
/// [`tangential_damping`] given.
#[inline]
pub fn tangential_force_damped(
    material: &Material,
    history: &Vector3<f64>,
    normal: &Vector3<f64>,
    tangential_velocity: &Vector3<f64>,
    overlap: f64,
    damping: f64,
    dt: f64,
) -> Tangential {
    let displacement = project_into_plane(history, normal) + tangential_velocity * dt;
    let spring = 0.5 * material.kt;
    let force = -(displacement * spring + tangential_velocity * damping);
    let cap = material.mu * 0.5 * material.kn * overlap;
    let magnitude = force.norm();
    if magnitude <= cap {
        return Tangential {
            force,
            displacement,
            sliding: false,
        };
    }
    let capped = force * (cap / magnitude);
    let stretch = displacement.norm();
    let displacement = if stretch > 0.0 {
        displacement * (cap / (spring * stretch))
    } else {
        displacement
    };
    Tangential {
        force: capped,
        displacement,
        sliding: true,
    }
}

/// `v` with its component along the unit vector `n` removed and its length
/// restored (zero stays zero).
#[inline]
fn project_into_plane(v: &Vector3<f64>, n: &Vector3<f64>) -> Vector3<f64> {
    let length = v.norm();
    if length == 0.0 {
        return *v;
    }
    let in_plane = v - n * v.dot(n);
    let projected = in_plane.norm();
    if projected > 1e-300 {
        in_plane * (length / projected)
    } else {
        Vector3::zeros()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    #[test]
    fn normal_force_is_clipped_at_zero() {
        let m = Material::paper();
        // Spring 0.5·1e5·1e-5 = 0.5 N; a fast separation makes the sum negative.
        assert_eq!(normal_force(&m, 1e-5, 10.0, 1e-4), 0.0);
        assert!((normal_force(&m, 1e-5, 0.0, 1e-4) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn tangential_force_is_capped_and_history_rescaled() {
        let m = Material::paper();
        let n = v(0.0, 1.0, 0.0);
        // δt = 1e-3 m: spring 0.5·5e4·1e-3 = 25 N ≫ cap μ (kn/2) δn = 0.5·0.5e5·1e-5 = 0.25 N.
        let t = tangential_force(
            &m,
            &v(1e-3, 0.0, 0.0),
            &n,
            &Vector3::zeros(),
            1e-5,
            1e-4,
            1e-6,
        );
        assert!(t.sliding);
        assert!((t.force.norm() - 0.25).abs() < 1e-12);
        assert!((t.displacement.norm() * 0.5 * m.kt - 0.25).abs() < 1e-12);
        assert!(t.force.x < 0.0);
    }

    #[test]
    fn history_is_reprojected_with_its_magnitude() {
        let n = v(0.0, 1.0, 0.0);
        let p = project_into_plane(&v(3.0, 4.0, 0.0), &n);
        assert!((p - v(5.0, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn parallel_test_agrees_with_the_angle() {
        use crate::geometry::segment::axis_angle;
        let t = PARALLEL_ANGLE.tan();
        assert!((TAN_SQUARED_PARALLEL_ANGLE - t * t).abs() <= 1e-15 * t * t);
        let mut state = 12_345_u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let zero = Vector3::zeros();
        for k in 0..200_000 {
            let da = v(uniform(), uniform(), uniform());
            // Directions spread around the 2° boundary, including right at it.
            let spread = [1.0, 0.1, 0.04, 0.035, 1e-3, 1e-9][k % 6];
            let db = (da + v(uniform(), uniform(), uniform()) * spread * da.norm())
                * if k % 2 == 0 { 1.0 } else { -3.0 };
            assert_eq!(
                within_parallel_angle(&da, &db),
                axis_angle(&zero, &da, &zero, &db) < PARALLEL_ANGLE,
                "{da} {db}"
            );
        }
        let axis = v(1.0, 0.0, 0.0);
        for angle in [
            PARALLEL_ANGLE,
            PARALLEL_ANGLE * (1.0 - 1e-15),
            PARALLEL_ANGLE * (1.0 + 1e-15),
        ] {
            let db = v(angle.cos(), angle.sin(), 0.0);
            assert_eq!(
                within_parallel_angle(&axis, &db),
                axis_angle(&zero, &axis, &zero, &db) < PARALLEL_ANGLE
            );
        }
    }

    #[test]
    fn line_rejection_never_drops_a_contact() {
        let mut state = 7_u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut rejected = 0;
        for k in 0..200_000 {
            let a0 = v(uniform(), uniform(), uniform()) * 0.02;
            let a1 = a0 + v(uniform(), uniform(), uniform()) * 0.02;
            let b0 = a0 + v(uniform(), uniform(), uniform()) * 0.02;
            let mut db = v(uniform(), uniform(), uniform()) * 0.02;
            if k % 3 == 0 {
                // Near-parallel axes.
                db = (a1 - a0) * uniform() + db * 1e-4;
            }
            let b1 = b0 + db;
            let reach = 0.005 * (1.0 + uniform().abs());
            if !lines_may_touch(&a0, &a1, &b0, &b1, reach) {
                rejected += 1;
                assert_eq!(
                    contact_element_element(&a0, &a1, 0.5 * reach, &b0, &b1, 0.5 * reach),
                    None
                );
            }
        }
        assert!(rejected > 10_000, "{rejected}");
    }

    #[test]
    fn point_contact_is_the_segment_contact_of_spheres() {
        let mut state = 99_u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for k in 0..100_000 {
            let a = v(uniform(), uniform(), uniform()) * 0.01;
            let b = if k % 1000 == 0 {
                a
            } else {
                a + v(uniform(), uniform(), uniform()) * 0.004
            };
            let (ra, rb) = (0.0025 * (1.0 + 0.2 * uniform()), 0.0025);
            assert_eq!(
                contact_point_point(&a, ra, &b, rb),
                contact_element_element(&a, &a, ra, &b, &b, rb)
            );
        }
    }

    #[test]
    fn crossing_elements_touch_at_the_crossing() {
        // Two perpendicular arms, axes 0.009 m apart, radii 0.005: overlap 0.001.
        let g = contact_element_element(
            &v(-1.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            0.005,
            &v(0.2, 0.009, -1.0),
            &v(0.2, 0.009, 1.0),
            0.005,
        )
        .unwrap();
        assert!((g.overlap - 0.001).abs() < 1e-12);
        assert!((g.normal - v(0.0, 1.0, 0.0)).norm() < 1e-12);
        assert!((g.point - v(0.2, 0.0045, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn parallel_rule_puts_the_point_mid_overlap() {
        // a on [0, 1] along x, b on [0.5, 2] at y = 0.009: overlap stretch [0.5, 1].
        let g = contact_element_element(
            &v(0.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            0.005,
            &v(0.5, 0.009, 0.0),
            &v(2.0, 0.009, 0.0),
            0.005,
        )
        .unwrap();
        assert!(
            (g.point - v(0.75, 0.0045, 0.0)).norm() < 1e-12,
            "{}",
            g.point
        );
        assert!((g.normal - v(0.0, 1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn coincident_segments_get_a_finite_normal() {
        let g = contact_element_element(
            &v(0.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            0.005,
            &v(0.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            0.005,
        )
        .unwrap();
        assert!(g.normal.iter().all(|c| c.is_finite()));
        assert!((g.normal.norm() - 1.0).abs() < 1e-12);
        let spheres = contact_element_element(
            &Vector3::zeros(),
            &Vector3::zeros(),
            0.005,
            &Vector3::zeros(),
            &Vector3::zeros(),
            0.005,
        )
        .unwrap();
        assert_eq!(spheres.normal, Vector3::y());
    }
}
