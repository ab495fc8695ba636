//! Shared helpers of the `physics_*` integration tests: shape templates,
//! particle and scene builders, and a small deterministic random generator.

#![allow(dead_code)]

use std::sync::Arc;

use granular_physics::dem::material::Material;
use granular_physics::dem::scene::{ParticleInit, Settings, Simulation};
use granular_physics::dem::shape::{PAPER_DIAMETER, ShapeTemplate};
use granular_physics::dem::walls::Wall;
use granular_physics::geometry::ShapeKind;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Nominal element diameter d_p [m].
pub const D: f64 = PAPER_DIAMETER;

pub fn v3(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// A sphere of diameter `D`.
pub fn sphere() -> Arc<ShapeTemplate> {
    Arc::new(ShapeTemplate::from_aspect_ratio(ShapeKind::Sphere, 1.0, D).unwrap())
}

/// A cross of aspect ratio `a = L/d`.
pub fn cross(a: f64) -> Arc<ShapeTemplate> {
    Arc::new(ShapeTemplate::from_aspect_ratio(ShapeKind::Cross, a, D).unwrap())
}

/// A star of aspect ratio `a = L/d`.
pub fn star(a: f64) -> Arc<ShapeTemplate> {
    Arc::new(ShapeTemplate::from_aspect_ratio(ShapeKind::Star, a, D).unwrap())
}

/// A free particle of size factor 1 at rest, body frame = world frame.
pub fn particle(template: &Arc<ShapeTemplate>, position: Vector3<f64>) -> ParticleInit {
    ParticleInit {
        template: template.clone(),
        scale: 1.0,
        position,
        orientation: UnitQuaternion::identity(),
        velocity: Vector3::zeros(),
        angular_velocity: Vector3::zeros(),
        fixed: false,
    }
}

/// Settings without gravity, walls or bounds, on one thread.
pub fn settings(material: Material, dt: f64) -> Settings {
    Settings {
        material,
        gravity: Vector3::zeros(),
        dt,
        planar: false,
        walls: Vec::new(),
        bounds: None,
        skin: None,
        skin_lookahead_steps: None,
        threads: 1,
    }
}

pub fn plane(point: Vector3<f64>, normal: Vector3<f64>) -> Wall {
    Wall::Plane {
        point,
        normal: normal.normalize(),
        velocity: Vector3::zeros(),
    }
}

/// Six inward-facing planes bounding `[lo, hi]`.
pub fn box_walls(lo: Vector3<f64>, hi: Vector3<f64>) -> Vec<Wall> {
    (0..3)
        .flat_map(|k| {
            let mut n = Vector3::zeros();
            n[k] = 1.0;
            [plane(lo, n), plane(hi, -n)]
        })
        .collect()
}

pub fn build(settings: Settings, particles: Vec<ParticleInit>) -> Simulation {
    Simulation::new(settings, particles).unwrap_or_else(|e| panic!("bad scene: {e}"))
}

/// Pair (particle–particle) contact records of the current state.
pub fn pair_records(sim: &Simulation) -> Vec<granular_physics::dem::scene::ContactRecord> {
    sim.contact_records()
        .into_iter()
        .filter(|r| r.j.is_some())
        .collect()
}

/// SplitMix64 (Steele, Lea, Flood 2014): deterministic, dependency-free.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform on SO(3) (Shoemake 1992).
    pub fn rotation(&mut self) -> UnitQuaternion<f64> {
        let (u1, u2, u3) = (self.uniform(), self.uniform(), self.uniform());
        let tau = std::f64::consts::TAU;
        let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
        UnitQuaternion::from_quaternion(Quaternion::new(
            b * (tau * u3).cos(),
            a * (tau * u2).sin(),
            a * (tau * u2).cos(),
            b * (tau * u3).sin(),
        ))
    }

    /// Components uniform in [-amplitude, amplitude).
    pub fn vector(&mut self, amplitude: f64) -> Vector3<f64> {
        v3(
            self.range(-amplitude, amplitude),
            self.range(-amplitude, amplitude),
            self.range(-amplitude, amplitude),
        )
    }
}
