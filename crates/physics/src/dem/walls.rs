//! Frictionless walls: planes (optionally moving) and the inner surface of a
//! cylinder (docs/spec.md §3–4).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::contact::{ContactGeometry, PARALLEL_ANGLE};

/// A wall. Plane normals point into the domain; particles live inside a
/// cylinder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Wall {
    Plane {
        /// A point of the plane [m].
        point: Vector3<f64>,
        /// Unit normal pointing into the domain.
        normal: Vector3<f64>,
        /// Prescribed velocity [m/s] (the moving top wall).
        #[serde(default)]
        velocity: Vector3<f64>,
    },
    Cylinder {
        /// A point on the axis [m].
        point: Vector3<f64>,
        /// Unit axis direction.
        axis: Vector3<f64>,
        /// Inner radius [m].
        radius: f64,
    },
}

/// [`Wall`] in a form for compact binary codecs (externally tagged, so
/// formats that are not self-describing can decode it), for checkpoints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum WallRecord {
    Plane([Vector3<f64>; 3]),
    Cylinder(Vector3<f64>, Vector3<f64>, f64),
}

impl From<&Wall> for WallRecord {
    fn from(w: &Wall) -> Self {
        match *w {
            Wall::Plane {
                point,
                normal,
                velocity,
            } => WallRecord::Plane([point, normal, velocity]),
            Wall::Cylinder {
                point,
                axis,
                radius,
            } => WallRecord::Cylinder(point, axis, radius),
        }
    }
}

impl From<&WallRecord> for Wall {
    fn from(w: &WallRecord) -> Self {
        match *w {
            WallRecord::Plane([point, normal, velocity]) => Wall::Plane {
                point,
                normal,
                velocity,
            },
            WallRecord::Cylinder(point, axis, radius) => Wall::Cylinder {
                point,
                axis,
                radius,
            },
        }
    }
}

impl Wall {
    /// Problems with the wall's parameters, each naming the field.
    pub fn problems(&self, index: usize) -> Vec<String> {
        let mut out = Vec::new();
        let unit = |name: &str, v: &Vector3<f64>, out: &mut Vec<String>| {
            if !v.iter().all(|c| c.is_finite()) || (v.norm() - 1.0).abs() > 1e-9 {
                out.push(format!(
                    "walls[{index}].{name} = {v:?} must be a unit vector"
                ));
            }
        };
        match self {
            Wall::Plane {
                point,
                normal,
                velocity,
            } => {
                unit("normal", normal, &mut out);
                if !point.iter().chain(velocity.iter()).all(|c| c.is_finite()) {
                    out.push(format!("walls[{index}]: point and velocity must be finite"));
                }
            }
            Wall::Cylinder {
                point,
                axis,
                radius,
            } => {
                unit("axis", axis, &mut out);
                if !point.iter().all(|c| c.is_finite()) {
                    out.push(format!("walls[{index}].point must be finite"));
                }
                if !(radius.is_finite() && *radius > 0.0) {
                    out.push(format!("walls[{index}].radius = {radius} must be positive"));
                }
            }
        }
        out
    }

    /// Velocity of the wall's surface [m/s].
    pub fn velocity(&self) -> Vector3<f64> {
        match self {
            Wall::Plane { velocity, .. } => *velocity,
            Wall::Cylinder { .. } => Vector3::zeros(),
        }
    }

    /// Advance a moving wall by `dt` [s].
    pub fn advance(&mut self, dt: f64) {
        if let Wall::Plane {
            point, velocity, ..
        } = self
        {
            *point += *velocity * dt;
        }
    }

    /// Distance from the wall's surface into the domain of the point of the
    /// segment `s0`–`s1` deepest into the wall [m] (negative when that point
    /// is beyond the wall).
    pub fn clearance(&self, s0: &Vector3<f64>, s1: &Vector3<f64>) -> f64 {
        match self {
            Wall::Plane { point, normal, .. } => {
                (s0 - point).dot(normal).min((s1 - point).dot(normal))
            }
            Wall::Cylinder {
                point,
                axis,
                radius,
            } => {
                let radial = |p: &Vector3<f64>| {
                    let rel = p - point;
                    (rel - axis * rel.dot(axis)).norm()
                };
                radius - radial(s0).max(radial(s1))
            }
        }
    }

    /// Contact of the spherocylinder `s0`–`s1` of radius `r` with the wall,
    /// or `None`. The normal points from the wall into the domain (the wall
    /// plays particle i, the element particle j). The element touches at the
    /// point of its segment deepest into the wall, or at the segment's
    /// midpoint when within 2° of parallel to the plane or the cylinder axis
    /// (docs/spec.md §3). The contact point is halfway between the wall surface and
    /// the deepest point of the element's surface.
    pub fn contact(&self, s0: &Vector3<f64>, s1: &Vector3<f64>, r: f64) -> Option<ContactGeometry> {
        match self {
            Wall::Plane { point, normal, .. } => {
                let d0 = (s0 - point).dot(normal);
                let d1 = (s1 - point).dot(normal);
                let overlap = r - d0.min(d1);
                if overlap <= 0.0 {
                    return None;
                }
                let axis = s1 - s0;
                let length = axis.norm();
                let parallel =
                    length == 0.0 || axis.dot(normal).abs() < PARALLEL_ANGLE.sin() * length;
                let deepest = if parallel {
                    0.5 * (s0 + s1)
                } else if d0 <= d1 {
                    *s0
                } else {
                    *s1
                };
                let depth = deepest_depth(parallel, d0, d1);
                Some(ContactGeometry {
                    overlap,
                    normal: *normal,
                    point: deepest - normal * (depth + 0.5 * (r - depth)),
                })
            }
            Wall::Cylinder {
                point,
                axis,
                radius,
            } => cylinder_contact(point, axis, *radius, s0, s1, r),
        }
    }
}

/// Distance from the plane of the point the contact acts through.
fn deepest_depth(parallel: bool, d0: f64, d1: f64) -> f64 {
    if parallel {
        0.5 * (d0 + d1)
    } else {
        d0.min(d1)
    }
}

fn cylinder_contact(
    centre: &Vector3<f64>,
    axis: &Vector3<f64>,
    radius: f64,
    s0: &Vector3<f64>,
    s1: &Vector3<f64>,
    r: f64,
) -> Option<ContactGeometry> {
    let radial = |p: &Vector3<f64>| {
        let rel = p - centre;
        rel - axis * rel.dot(axis)
    };
    let (r0, r1) = (radial(s0), radial(s1));
    let (n0, n1) = (r0.norm(), r1.norm());
    let overlap = n0.max(n1) + r - radius;
    if overlap <= 0.0 {
        return None;
    }
    let segment = s1 - s0;
    let length = segment.norm();
    let parallel = length == 0.0 || segment.cross(axis).norm() < PARALLEL_ANGLE.sin() * length;
    let (deepest, outward) = if parallel {
        (0.5 * (s0 + s1), 0.5 * (r0 + r1))
    } else if n0 >= n1 {
        (*s0, r0)
    } else {
        (*s1, r1)
    };
    let reach = outward.norm();
    // On the axis any direction is as deep; pick one deterministically.
    let out_dir = if reach > 1e-12 * radius {
        outward / reach
    } else {
        super::contact::fallback_normal(
            &Vector3::zeros(),
            axis,
            &Vector3::zeros(),
            &Vector3::zeros(),
        )
    };
    let normal = -out_dir;
    // The overlap is that of the deepest endpoint even under the 2° rule, so
    // the force stays continuous when the rule switches on.
    Some(ContactGeometry {
        overlap,
        normal,
        point: deepest + out_dir * (0.5 * (radius + r + reach) - reach),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    fn floor() -> Wall {
        Wall::Plane {
            point: Vector3::zeros(),
            normal: v(0.0, 1.0, 0.0),
            velocity: Vector3::zeros(),
        }
    }

    #[test]
    fn tilted_segment_touches_a_plane_at_its_low_end() {
        let c = floor()
            .contact(&v(0.0, 0.004, 0.0), &v(0.01, 0.02, 0.0), 0.005)
            .unwrap();
        assert!((c.overlap - 0.001).abs() < 1e-15);
        // Halfway between the surface y = 0 and the element's lowest point y = −0.001.
        assert!((c.point - v(0.0, -0.0005, 0.0)).norm() < 1e-15);
        assert_eq!(c.normal, v(0.0, 1.0, 0.0));
    }

    #[test]
    fn flat_segment_touches_a_plane_at_its_midpoint() {
        let c = floor()
            .contact(&v(0.0, 0.004, 0.0), &v(0.02, 0.00401, 0.0), 0.005)
            .unwrap();
        assert!((c.point.x - 0.01).abs() < 1e-15);
    }

    #[test]
    fn cylinder_pushes_inwards() {
        let w = Wall::Cylinder {
            point: Vector3::zeros(),
            axis: v(0.0, 1.0, 0.0),
            radius: 0.05,
        };
        let c = w
            .contact(&v(0.046, 0.1, 0.0), &v(0.03, 0.12, 0.0), 0.005)
            .unwrap();
        assert!((c.overlap - 0.001).abs() < 1e-15);
        assert!((c.normal - v(-1.0, 0.0, 0.0)).norm() < 1e-15);
        assert!((c.point - v(0.0505, 0.1, 0.0)).norm() < 1e-15);
        assert!(
            w.contact(&v(0.0, 0.1, 0.0), &v(0.01, 0.1, 0.0), 0.005)
                .is_none()
        );
    }
}
