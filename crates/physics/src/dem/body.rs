//! One rigid particle: its dynamic state, its constant properties, its
//! elements in the principal frame, and the per-body steps of the
//! integrator (kick–drift, world segments, the non-finite test).

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};

use super::integrate::{angular_velocity, drift_rotation};
use super::shape::ShapeTemplate;

/// Dynamic state of one particle (world frame, SI).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyState {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    /// Rotation from the principal frame to the world.
    pub orientation: UnitQuaternion<f64>,
    /// Angular momentum [kg m²/s].
    pub angular_momentum: Vector3<f64>,
    /// Angular velocity [rad/s], derived from the momentum.
    pub angular_velocity: Vector3<f64>,
    /// Total force of the last force evaluation [N].
    pub force: Vector3<f64>,
    /// Total torque about the centre of mass [N m].
    pub torque: Vector3<f64>,
}

/// Constant properties of one particle.
#[derive(Debug, Clone)]
pub struct BodyProperties {
    pub mass: f64,
    /// 0 for a fixed particle.
    pub inverse_mass: f64,
    /// Principal moments [kg m²].
    pub moments: Vector3<f64>,
    /// Rotation from the principal frame to the shape's body frame.
    pub body_from_principal: UnitQuaternion<f64>,
    pub fixed: bool,
    /// Radius of the bounding sphere about the centre [m].
    pub bounding_radius: f64,
    pub template: Arc<ShapeTemplate>,
    pub scale: f64,
}

/// One element, in the principal frame of its particle.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ElementBody {
    pub(crate) start: Vector3<f64>,
    pub(crate) end: Vector3<f64>,
    /// `start == -end` (arms centred on the centre of mass, and spheres):
    /// one rotation gives both world endpoints, because rotating `-v` gives
    /// exactly the negated rotation of `v`.
    pub(crate) symmetric: bool,
    /// `start == end == 0` (a sphere): both world endpoints are the centre.
    pub(crate) centred_point: bool,
}

/// First half kick and drift of one free particle.
#[inline]
pub(crate) fn kick_drift_body(b: &mut BodyState, p: &BodyProperties, dt: f64, planar: bool) {
    b.velocity += b.force * (0.5 * dt * p.inverse_mass);
    b.angular_momentum += b.torque * (0.5 * dt);
    b.position += b.velocity * dt;
    b.orientation = drift_rotation(&b.orientation, &b.angular_momentum, &p.moments, dt, planar);
    b.angular_velocity = angular_velocity(&b.orientation, &b.angular_momentum, &p.moments);
}

/// World-frame endpoints of element `el` of body `b`.
#[inline]
pub(crate) fn world_segment(b: &BodyState, el: &ElementBody) -> [Vector3<f64>; 2] {
    if el.centred_point {
        // A rotated zero vector is ±0: the endpoints are the centre.
        [b.position, b.position]
    } else if el.symmetric {
        let end = b.orientation * el.end;
        [b.position - end, b.position + end]
    } else {
        [
            b.position + b.orientation * el.start,
            b.position + b.orientation * el.end,
        ]
    }
}

/// Velocity of the material point of body `b` at `point` [m/s].
#[inline]
pub(crate) fn surface_velocity(b: &BodyState, point: &Vector3<f64>) -> Vector3<f64> {
    b.velocity + b.angular_velocity.cross(&(point - b.position))
}

/// `true` whenever [`non_finite`] finds something (and, rarely, when a sum
/// of huge finite values overflows): one sum instead of nine tests.
#[inline]
pub(crate) fn maybe_non_finite(b: &BodyState) -> bool {
    !(b.position.sum() + b.velocity.sum() + b.angular_momentum.sum()).is_finite()
}

pub(crate) fn non_finite(b: &BodyState) -> Option<(&'static str, f64)> {
    let checks: [(&'static str, &Vector3<f64>); 3] = [
        ("position", &b.position),
        ("velocity", &b.velocity),
        ("angular momentum", &b.angular_momentum),
    ];
    checks
        .into_iter()
        .find_map(|(name, v)| v.iter().find(|c| !c.is_finite()).map(|c| (name, *c)))
}
