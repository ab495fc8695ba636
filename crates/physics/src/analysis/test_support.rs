//! Hand-built packings for the analysis tests.

use nalgebra::Vector3;

use crate::dem::packing::{PackedParticle, Packing};
use crate::dem::scene::ContactRecord;
use crate::dem::walls::Wall;
use crate::geometry::ShapeKind;

/// A packing of `particles` with no walls and no contacts.
pub fn packing(particles: Vec<PackedParticle>) -> Packing {
    Packing {
        time: 0.0,
        step: 0,
        planar: false,
        walls: Vec::new(),
        particles,
        contacts: Vec::new(),
        wall_forces: Vec::new(),
        gravity: [0.0, -crate::dem::material::GRAVITY, 0.0],
    }
}

/// A sphere (d = 0.005 m) at `position` with the given volume [m³].
pub fn particle(position: [f64; 3], volume: f64) -> PackedParticle {
    PackedParticle {
        shape: ShapeKind::Sphere,
        aspect_ratio: 1.0,
        scale: 1.0,
        position,
        orientation: [1.0, 0.0, 0.0, 0.0],
        velocity: [0.0; 3],
        angular_velocity: [0.0; 3],
        mass: 1000.0 * volume,
        volume,
        segments: vec![[position, position]],
        element_radius: 0.0025,
    }
}

/// Particle–particle contact with normal force `fn_` [N], no tangential
/// force.
pub fn particle_contact(
    i: usize,
    j: usize,
    point: [f64; 3],
    normal: [f64; 3],
    fn_: f64,
) -> ContactRecord {
    ContactRecord {
        i,
        a: 0,
        j: Some(j),
        b: Some(0),
        wall: None,
        point,
        normal,
        normal_force: fn_,
        tangential_force: [0.0; 3],
        overlap: 1e-5,
    }
}

/// Contact of particle `i` with wall `wall`; `normal` points into the
/// domain.
pub fn wall_contact(
    i: usize,
    wall: usize,
    point: [f64; 3],
    normal: [f64; 3],
    fn_: f64,
) -> ContactRecord {
    ContactRecord {
        i,
        a: 0,
        j: None,
        b: None,
        wall: Some(wall),
        point,
        normal,
        normal_force: fn_,
        tangential_force: [0.0; 3],
        overlap: 1e-5,
    }
}

/// Walls of the run order: bottom (y = 0), top (y = h), x = 0, x = w, and
/// with a thickness t also z = 0, z = t.
pub fn box_walls(w: f64, h: f64, t: Option<f64>) -> Vec<Wall> {
    let plane = |point: Vector3<f64>, normal: Vector3<f64>| Wall::Plane {
        point,
        normal,
        velocity: Vector3::zeros(),
    };
    let mut walls = vec![
        plane(Vector3::zeros(), Vector3::y()),
        plane(Vector3::new(0.0, h, 0.0), -Vector3::y()),
        plane(Vector3::zeros(), Vector3::x()),
        plane(Vector3::new(w, 0.0, 0.0), -Vector3::x()),
    ];
    if let Some(t) = t {
        walls.push(plane(Vector3::zeros(), Vector3::z()));
        walls.push(plane(Vector3::new(0.0, 0.0, t), -Vector3::z()));
    }
    walls
}

/// Bottom (y = 0), top (y = h) and a cylinder of radius `r` about the y
/// axis.
pub fn cylinder_walls(r: f64, h: f64) -> Vec<Wall> {
    let mut walls = box_walls(1.0, h, None);
    walls.truncate(2);
    walls.push(Wall::Cylinder {
        point: Vector3::zeros(),
        axis: Vector3::y(),
        radius: r,
    });
    walls
}
