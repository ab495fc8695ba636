//! A plain snapshot of a packing: what the analysis and the output files
//! need, with no reference to the simulator's internals. Saved next to a
//! run's results so that analysis can be repeated without re-simulating.

use serde::{Deserialize, Serialize};

use super::scene::{ContactRecord, Simulation};
use super::walls::Wall;
use crate::geometry::ShapeKind;

/// One particle of a packing (world frame, SI).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PackedParticle {
    pub shape: ShapeKind,
    /// L/d of the template [-].
    pub aspect_ratio: f64,
    /// Size factor s [-].
    pub scale: f64,
    /// Centre of mass [m].
    pub position: [f64; 3],
    /// `[w, x, y, z]`, body frame to world.
    pub orientation: [f64; 4],
    /// [m/s]
    pub velocity: [f64; 3],
    /// [rad/s]
    pub angular_velocity: [f64; 3],
    /// [kg]
    pub mass: f64,
    /// Union volume [m³].
    pub volume: f64,
    /// Element segments `[start, end]` in the world frame [m].
    pub segments: Vec<[[f64; 3]; 2]>,
    /// Element radius [m].
    pub element_radius: f64,
}

/// A packing at one instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Packing {
    /// Simulated time [s].
    pub time: f64,
    pub step: u64,
    pub planar: bool,
    pub walls: Vec<Wall>,
    pub particles: Vec<PackedParticle>,
    /// Particle–particle contacts first (`j` set), then wall contacts.
    pub contacts: Vec<ContactRecord>,
    /// Force the particles exert on each wall [N].
    pub wall_forces: Vec<[f64; 3]>,
    /// Gravitational acceleration [m/s²].
    pub gravity: [f64; 3],
}

impl Packing {
    /// Snapshot of the simulation's current state.
    pub fn of(sim: &Simulation) -> Self {
        let particles = (0..sim.len())
            .map(|p| {
                let b = &sim.bodies[p];
                let props = &sim.properties[p];
                let q = sim.body_orientation(p);
                let segments: Vec<[[f64; 3]; 2]> = sim
                    .particle_elements(p)
                    .map(|([s0, s1], _)| [s0.into(), s1.into()])
                    .collect();
                let element_radius = sim
                    .particle_elements(p)
                    .map(|(_, r)| r)
                    .next()
                    .unwrap_or(0.0);
                PackedParticle {
                    shape: props.template.kind,
                    aspect_ratio: props.template.aspect_ratio,
                    scale: props.scale,
                    position: b.position.into(),
                    orientation: [q.w, q.i, q.j, q.k],
                    velocity: b.velocity.into(),
                    angular_velocity: b.angular_velocity.into(),
                    mass: props.mass,
                    volume: props.template.volume * props.scale.powi(3),
                    segments,
                    element_radius,
                }
            })
            .collect();
        Packing {
            time: sim.time,
            step: sim.step,
            planar: sim.settings.planar,
            walls: sim.settings.walls.clone(),
            particles,
            contacts: sim.contact_records(),
            wall_forces: sim.wall_forces().into_iter().map(Into::into).collect(),
            gravity: sim.settings.gravity.into(),
        }
    }
}
