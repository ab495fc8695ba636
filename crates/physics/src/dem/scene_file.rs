//! The scene format of `campaign simulate`: a JSON description of material,
//! walls and particles, and the JSON-lines trajectory it produces.

use std::collections::HashMap;
use std::io::Write;
use std::sync::Arc;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::material::Material;
use super::scene::{Bounds, ContactRecord, ParticleInit, Settings, SimError, Simulation};
use super::shape::ShapeTemplate;
use super::walls::Wall;
use crate::geometry::ShapeKind;

/// A scene as written in JSON. Every field but `duration` and `particles`
/// has a default (paper Table I for the material).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    #[serde(default)]
    pub material: Material,
    /// [m/s²]
    #[serde(default = "default_gravity")]
    pub gravity: Vector3<f64>,
    /// Time step [s].
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Simulated time [s].
    pub duration: f64,
    /// Write a frame every this many steps (and at the end).
    #[serde(default = "default_output_every")]
    pub output_every: u64,
    #[serde(default)]
    pub planar: bool,
    #[serde(default)]
    pub walls: Vec<Wall>,
    /// Optional region the particle centres must stay in.
    #[serde(default)]
    pub bounds: Option<Bounds>,
    /// Verlet skin [m] (default d/10).
    #[serde(default)]
    pub skin: Option<f64>,
    /// Steps of travel at its speed that a moving particle's share of the
    /// skin covers (default 100; 0: the same skin for every particle).
    #[serde(default)]
    pub skin_lookahead_steps: Option<u32>,
    pub particles: Vec<ParticleSpec>,
}

/// One particle of a scene.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleSpec {
    pub shape: ShapeKind,
    /// Sphericity Ψ (or give `aspect_ratio`).
    #[serde(default)]
    pub psi: Option<f64>,
    /// L/d (or give `psi`).
    #[serde(default)]
    pub aspect_ratio: Option<f64>,
    #[serde(default = "one")]
    pub scale: f64,
    pub position: Vector3<f64>,
    /// Unit quaternion `[w, x, y, z]`, body frame to world.
    #[serde(default = "identity")]
    pub orientation: [f64; 4],
    #[serde(default)]
    pub velocity: Vector3<f64>,
    #[serde(default)]
    pub angular_velocity: Vector3<f64>,
    #[serde(default)]
    pub fixed: bool,
}

fn default_gravity() -> Vector3<f64> {
    Vector3::new(0.0, -super::material::GRAVITY, 0.0)
}
fn default_dt() -> f64 {
    2e-6
}
fn default_output_every() -> u64 {
    50
}
fn one() -> f64 {
    1.0
}
fn identity() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

/// Why a scene cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("scene is not valid JSON for the scene format: {0}")]
    Parse(#[from] serde_json::Error),
    #[error("invalid scene: {}", .0.join("; "))]
    Invalid(Vec<String>),
    #[error(transparent)]
    Simulation(#[from] SimError),
    #[error("cannot write the trajectory: {0}")]
    Io(#[from] std::io::Error),
}

impl SceneSpec {
    /// Parse a scene from JSON text.
    pub fn from_json(text: &str) -> Result<Self, SceneError> {
        Ok(serde_json::from_str(text)?)
    }

    /// Number of steps that cover `duration`.
    pub fn steps(&self) -> u64 {
        (self.duration / self.dt).round() as u64
    }

    /// Build the simulation, naming every invalid field.
    pub fn build(&self, threads: usize) -> Result<Simulation, SceneError> {
        let mut problems = Vec::new();
        if !(self.duration.is_finite() && self.duration >= 0.0) {
            problems.push(format!("duration = {} s must be ≥ 0", self.duration));
        }
        if self.output_every == 0 {
            problems.push("output_every must be at least 1".into());
        }
        let mut templates = HashMap::new();
        let mut particles = Vec::with_capacity(self.particles.len());
        for (k, p) in self.particles.iter().enumerate() {
            match particle_init(k, p, self.material.diameter, &mut templates) {
                Ok(init) => particles.push(init),
                Err(e) => problems.push(e),
            }
        }
        if !problems.is_empty() {
            return Err(SceneError::Invalid(problems));
        }
        let settings = Settings {
            material: self.material,
            gravity: self.gravity,
            dt: self.dt,
            planar: self.planar,
            walls: self.walls.clone(),
            bounds: self.bounds,
            skin: self.skin,
            skin_lookahead_steps: self.skin_lookahead_steps,
            threads,
        };
        Simulation::new(settings, particles).map_err(|e| SceneError::Invalid(e.0))
    }

    /// Run the scene, writing a frame every `output_every` steps, at the
    /// start and at the end. Returns the simulation in its final state.
    pub fn run(&self, threads: usize, out: &mut dyn Write) -> Result<Simulation, SceneError> {
        let mut sim = self.build(threads)?;
        let steps = self.steps();
        write_frame(&sim, out)?;
        while sim.step < steps {
            let chunk = self.output_every.min(steps - sim.step);
            sim.run(chunk)?;
            write_frame(&sim, out)?;
        }
        out.flush()?;
        Ok(sim)
    }
}

type TemplateKey = (ShapeKind, Option<u64>, Option<u64>);

fn particle_init(
    k: usize,
    p: &ParticleSpec,
    diameter: f64,
    templates: &mut HashMap<TemplateKey, Arc<ShapeTemplate>>,
) -> Result<ParticleInit, String> {
    let key = (
        p.shape,
        p.psi.map(f64::to_bits),
        p.aspect_ratio.map(f64::to_bits),
    );
    let template = match templates.get(&key) {
        Some(t) => t.clone(),
        None => {
            let built = match (p.shape, p.psi, p.aspect_ratio) {
                (_, Some(_), Some(_)) => Err(format!(
                    "particles[{k}]: give psi or aspect_ratio, not both"
                )),
                (ShapeKind::Sphere, None, None) => {
                    ShapeTemplate::from_aspect_ratio(ShapeKind::Sphere, 1.0, diameter)
                        .map_err(|e| format!("particles[{k}]: {e}"))
                }
                (_, None, None) => Err(format!(
                    "particles[{k}]: a {} needs psi or aspect_ratio",
                    p.shape
                )),
                (kind, Some(psi), None) => ShapeTemplate::from_sphericity(kind, psi, diameter)
                    .map_err(|e| format!("particles[{k}].psi: {e}")),
                (kind, None, Some(a)) => ShapeTemplate::from_aspect_ratio(kind, a, diameter)
                    .map_err(|e| format!("particles[{k}].aspect_ratio: {e}")),
            }?;
            let t = Arc::new(built);
            templates.insert(key, t.clone());
            t
        }
    };
    let [w, x, y, z] = p.orientation;
    let q = Quaternion::new(w, x, y, z);
    if !(q.norm() - 1.0).abs().lt(&1e-6) {
        return Err(format!(
            "particles[{k}].orientation = {:?} must be a unit quaternion [w, x, y, z]",
            p.orientation
        ));
    }
    Ok(ParticleInit {
        template,
        scale: p.scale,
        position: p.position,
        orientation: UnitQuaternion::from_quaternion(q),
        velocity: p.velocity,
        angular_velocity: p.angular_velocity,
        fixed: p.fixed,
    })
}

/// One line of the trajectory.
#[derive(Debug, Serialize)]
pub struct Frame {
    pub step: u64,
    pub t: f64,
    pub kinetic_energy: f64,
    pub particles: Vec<ParticleFrame>,
    pub contacts: Vec<ContactRecord>,
    pub wall_forces: Vec<[f64; 3]>,
}

/// A particle's state in a frame (world frame, SI).
#[derive(Debug, Serialize)]
pub struct ParticleFrame {
    pub position: [f64; 3],
    /// `[w, x, y, z]`, body frame to world.
    pub orientation: [f64; 4],
    pub velocity: [f64; 3],
    pub angular_velocity: [f64; 3],
}

/// The simulation's current state as a trajectory frame.
pub fn frame(sim: &Simulation) -> Frame {
    let particles = (0..sim.len())
        .map(|p| {
            let b = &sim.bodies[p];
            let q = sim.body_orientation(p);
            ParticleFrame {
                position: b.position.into(),
                orientation: [q.w, q.i, q.j, q.k],
                velocity: b.velocity.into(),
                angular_velocity: b.angular_velocity.into(),
            }
        })
        .collect();
    Frame {
        step: sim.step,
        t: sim.time,
        kinetic_energy: sim.kinetic_energy(),
        particles,
        contacts: sim.contact_records(),
        wall_forces: sim.wall_forces().into_iter().map(Into::into).collect(),
    }
}

fn write_frame(sim: &Simulation, out: &mut dyn Write) -> Result<(), SceneError> {
    serde_json::to_writer(&mut *out, &frame(sim))?;
    out.write_all(b"\n")?;
    Ok(())
}
