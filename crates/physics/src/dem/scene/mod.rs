//! The state of a simulation and its time step.
//!
//! Particle state is kept as an array of small structs per particle
//! ([`BodyState`]): the contact pass reads the position and velocities of
//! both particles of a pair together, so keeping them adjacent in memory is
//! what the hot loop wants. Elements (spherocylinders) are refreshed into the
//! world frame once per step.
//!
//! Forces are *gathered*: each pair's contact is computed once (in parallel,
//! into its own slot), then every particle sums the slots of its own
//! contacts in the fixed order of the neighbour list. A candidate pair's
//! slot is split by who reads it: the tangential history (the only state
//! that outlives a step), the force record the gather reads, and the
//! overlap and force components (guards, energies, reports); the contact normal is
//! recomputed from the segments when a contact is reported. No atomics, no
//! scheduling-dependent sums: the same input gives bit-identical results on
//! any number of threads.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::contact::{
    ContactGeometry, contact_of, contact_point_point, lines_may_touch_of, normal_damping,
    normal_force, normal_force_damped, tangential_damping, tangential_force_damped,
};
use super::integrate::{PrincipalFrame, angular_momentum, angular_velocity};
use super::material::Material;
use super::neighbors::{
    ElementPair, NeighborList, PARTICLE_I, SearchInput, SkinSlack, WallCandidate, half_skins,
};
use super::shape::ShapeTemplate;
use super::stage_timer::{self, Stage, StageSeconds};
use super::team::{Team, split, split_mut};
use super::walls::{Wall, WallRecord};
use crate::geometry::segment::SegmentPairSetup;

mod guards;
mod observe;
mod shares;
mod state;
mod step;
mod validate;

pub use super::body::{BodyProperties, BodyState};
use super::body::{
    ElementBody, kick_drift_body, maybe_non_finite, non_finite, surface_velocity, world_segment,
};
use guards::out_of_bounds;
use shares::StepShares;
use state::for_matching_keys;
use validate::{check_settings, particle_problems, time_step_problem};

/// Smallest share of wall candidates one rayon task takes.
const MIN_WALL_CANDIDATES_PER_TASK: usize = 1024;

/// Steps of travel at its speed that a moving particle's share of the skin
/// covers by default ([`Settings::skin_lookahead_steps`]; measured in
/// docs/performance.md, "Skins by speed").
pub const DEFAULT_SKIN_LOOKAHEAD_STEPS: u32 = 100;

/// Why a simulation stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("particle {particle}: {quantity} became non-finite ({value}) at step {step}")]
    NonFinite {
        particle: usize,
        step: u64,
        quantity: &'static str,
        value: f64,
    },
    #[error(
        "particles {i} and {j}: overlap {overlap:.3e} m exceeds half an element diameter ({limit:.3e} m) at step {step}; reduce dt or the impact speed"
    )]
    ExcessiveOverlap {
        i: usize,
        j: usize,
        step: u64,
        overlap: f64,
        limit: f64,
    },
    #[error(
        "particle {particle} touches wall {wall} with overlap {overlap:.3e} m, more than half its element diameter ({limit:.3e} m), at step {step}"
    )]
    ExcessiveWallOverlap {
        particle: usize,
        wall: usize,
        step: u64,
        overlap: f64,
        limit: f64,
    },
    #[error("particle {particle} left the domain at step {step}: position {position:?} m")]
    LeftDomain {
        particle: usize,
        step: u64,
        position: [f64; 3],
    },
    /// The protocol cannot go on (the pour cannot place a particle, the
    /// top wall cannot advance).
    #[error("{0}")]
    Protocol(String),
}

/// Why a simulation cannot be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", .0.join("; "))]
pub struct ConfigError(pub Vec<String>);

/// Axis-aligned region particle centres must stay in [m].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    pub min: Vector3<f64>,
    pub max: Vector3<f64>,
}

/// Global settings of a simulation.
#[derive(Debug, Clone)]
pub struct Settings {
    pub material: Material,
    /// Gravitational acceleration [m/s²].
    pub gravity: Vector3<f64>,
    /// Time step [s].
    pub dt: f64,
    /// Planar mode: motion in `x, y`, rotation about `z` only.
    pub planar: bool,
    pub walls: Vec<Wall>,
    /// Where particles must stay, if anywhere.
    pub bounds: Option<Bounds>,
    /// Verlet skin [m]; `None` picks a tenth of the nominal diameter
    /// (measured in `docs/performance.md`: fewer candidate pairs outweigh
    /// the more frequent rebuilds).
    pub skin: Option<f64>,
    /// A moving particle's share of the skin also covers the distance it
    /// travels in this many steps at its speed at the build
    /// ([`crate::dem::neighbors::half_skins`]); `None` picks
    /// [`DEFAULT_SKIN_LOOKAHEAD_STEPS`], 0 gives every particle the same
    /// skin. Results do not depend on it, only how often the list is built.
    pub skin_lookahead_steps: Option<u32>,
    /// Threads of the step's team and of the simulation's own rayon pool.
    pub threads: usize,
}

/// Initial state of one particle.
#[derive(Debug, Clone)]
pub struct ParticleInit {
    pub template: Arc<ShapeTemplate>,
    /// Size factor s [-]: lengths scale by s.
    pub scale: f64,
    /// Centre of mass [m].
    pub position: Vector3<f64>,
    /// Rotation from the shape's body frame to the world.
    pub orientation: UnitQuaternion<f64>,
    /// [m/s], world frame.
    pub velocity: Vector3<f64>,
    /// [rad/s], world frame.
    pub angular_velocity: Vector3<f64>,
    /// A fixed particle never moves.
    pub fixed: bool,
}

/// One open element–element contact as reported and as saved in a
/// checkpoint (the simulation itself keeps its parts in separate arrays:
/// see [`Simulation`]). `history` (δ_t) is what carries over from step to
/// step.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairContact {
    pub active: bool,
    pub point: Vector3<f64>,
    /// From particle i to particle j.
    pub normal: Vector3<f64>,
    pub overlap: f64,
    pub normal_force: f64,
    /// Tangential force on j [N].
    pub tangential_force: Vector3<f64>,
    /// Accumulated tangential displacement δ_t [m].
    pub history: Vector3<f64>,
}

impl PairContact {
    /// Total force on particle j [N].
    pub fn force_on_j(&self) -> Vector3<f64> {
        self.normal * self.normal_force + self.tangential_force
    }
}

/// What an open element–element contact reports besides its force record
/// (the total force on j and the point) and its normal (recomputed from the
/// segments, see [`pair_geometry`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct PairDetail {
    /// Overlap δ_n [m].
    overlap: f64,
    /// Normal force F_n of paper Eq. 3 [N].
    normal_force: f64,
    /// Tangential force on j of paper Eq. 5 [N].
    tangential_force: Vector3<f64>,
}

/// Contact geometry of the candidate pair of elements `ea`, `eb` from the
/// world segments `segs` with radii `radii`: the point–point contact for
/// two spheres (`points`), else the segment contact, rejected first by the
/// line test in 3D. The pair pass and the contact reports both call it, so
/// a reported normal is the one the force was computed with, bit for bit.
/// Inlined into the pair pass: as a call it cost spheres 10 % more
/// instructions per step (callgrind).
#[inline(always)]
fn pair_geometry(
    segs: &[[Vector3<f64>; 2]],
    radii: &[f64],
    points: &[bool],
    planar: bool,
    ea: usize,
    eb: usize,
) -> Option<ContactGeometry> {
    let [a0, a1] = &segs[ea];
    let [b0, b1] = &segs[eb];
    if points[ea] && points[eb] {
        contact_point_point(a0, radii[ea], b0, radii[eb])
    } else {
        let setup = SegmentPairSetup::new(a0, a1, b0, b1);
        if !planar && !lines_may_touch_of(&setup, radii[ea] + radii[eb]) {
            return None;
        }
        contact_of(a0, a1, radii[ea], b0, b1, radii[eb], &setup)
    }
}

/// An element–wall contact slot.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WallContact {
    pub active: bool,
    pub point: Vector3<f64>,
    /// From the wall into the domain.
    pub normal: Vector3<f64>,
    pub overlap: f64,
    pub normal_force: f64,
}

/// A contact as reported to users.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactRecord {
    pub i: usize,
    pub a: usize,
    /// `None` for a wall contact.
    pub j: Option<usize>,
    pub b: Option<usize>,
    pub wall: Option<usize>,
    pub point: [f64; 3],
    pub normal: [f64; 3],
    pub normal_force: f64,
    pub tangential_force: [f64; 3],
    pub overlap: f64,
}

/// Everything that changes during a simulation: with the same settings and
/// particles, restoring it continues bit-identically (the contact slots that
/// are open carry the tangential history; closed ones hold nothing, so the
/// neighbour list itself need not be saved).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DynamicState {
    pub step: u64,
    pub time: f64,
    pub bodies: Vec<BodyState>,
    pub walls: Vec<WallRecord>,
    pub open_pairs: Vec<(ElementPair, PairContact)>,
    pub open_wall_contacts: Vec<(WallCandidate, WallContact)>,
}

/// A running simulation.
pub struct Simulation {
    pub settings: Settings,
    pub bodies: Vec<BodyState>,
    pub properties: Vec<BodyProperties>,
    /// `properties[p].fixed`, packed: the passes skip a held particle
    /// reading one byte, not its properties and state (most of the bed is
    /// held during a deep pour).
    held: Vec<bool>,
    /// Whether some held particle has not yet been through the guards since
    /// it was held, added or restored: a held particle's state never
    /// changes, so it is checked once, at the next force evaluation.
    unchecked_held: bool,
    element_offsets: Vec<u32>,
    element_owner: Vec<u32>,
    elements_body: Vec<ElementBody>,
    element_radii: Vec<f64>,
    /// Bounding-sphere radius of each particle [m].
    bounding_radii: Vec<f64>,
    /// Largest distance of a segment point from each particle's centre [m]
    /// (0 for a sphere).
    segment_reach: Vec<f64>,
    segments: Vec<[Vector3<f64>; 2]>,
    neighbors: NeighborList,
    /// Per candidate pair: whether it was in contact at the last force
    /// evaluation.
    pair_active: Vec<bool>,
    /// Per candidate pair: the accumulated tangential displacement δ_t [m]
    /// (paper Eq. 5), zero while the pair is apart.
    pair_history: Vec<Vector3<f64>>,
    /// Per candidate pair, written for open contacts: what the contact
    /// reports beyond its force record.
    pair_detail: Vec<PairDetail>,
    /// Per candidate pair: the normal and tangential damping coefficients
    /// of [`normal_damping`] and [`tangential_damping`] (constant per pair).
    pair_damping: Vec<[f64; 2]>,
    /// Per candidate pair, written for open contacts: the force on particle
    /// j [N] and the contact point [m], all the gather reads.
    pair_force: Vec<[Vector3<f64>; 2]>,
    /// Elements whose two world endpoints coincide (spheres): their pairs
    /// take the point–point contact.
    point_elements: Vec<bool>,
    wall_contacts: Vec<WallContact>,
    /// Steps taken.
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    /// Seconds per stage of the step, when switched on (observation only:
    /// neither checkpointed nor hashed).
    stage_timers: Option<StageSeconds>,
    /// The rayon pool of the rare parallel work (neighbour rebuilds,
    /// guards, reports).
    pool: Arc<rayon::ThreadPool>,
    /// The threads of the step's passes ([`crate::dem::team`]).
    team: Arc<Team>,
    /// How the step's passes are cut among `team`.
    shares: StepShares,
    /// Least work of a share ([`shares::MIN_SHARE_WEIGHT`]; the tests lower
    /// it to split small scenes).
    min_share_weight: u64,
}

impl Simulation {
    /// Set up a simulation, refusing impossible settings with every problem
    /// named.
    pub fn new(settings: Settings, particles: Vec<ParticleInit>) -> Result<Self, ConfigError> {
        check_settings(&settings, &particles)?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(settings.threads)
            .build()
            .map_err(|e| {
                ConfigError(vec![format!(
                    "cannot start {} threads: {e}",
                    settings.threads
                )])
            })?;
        let team = Team::new(settings.threads).map_err(|e| {
            ConfigError(vec![format!(
                "cannot start {} threads: {e}",
                settings.threads
            )])
        })?;
        let mut sim = Simulation {
            segments: Vec::new(),
            settings,
            bodies: Vec::with_capacity(particles.len()),
            properties: Vec::with_capacity(particles.len()),
            held: Vec::with_capacity(particles.len()),
            unchecked_held: true,
            element_offsets: vec![0u32],
            element_owner: Vec::new(),
            elements_body: Vec::new(),
            element_radii: Vec::new(),
            bounding_radii: Vec::new(),
            segment_reach: Vec::new(),
            neighbors: NeighborList::default(),
            pair_active: Vec::new(),
            pair_history: Vec::new(),
            pair_detail: Vec::new(),
            pair_damping: Vec::new(),
            pair_force: Vec::new(),
            point_elements: Vec::new(),
            wall_contacts: Vec::new(),
            step: 0,
            time: 0.0,
            stage_timers: None,
            pool: Arc::new(pool),
            team: Arc::new(team),
            shares: StepShares::default(),
            min_share_weight: shares::MIN_SHARE_WEIGHT,
        };
        sim.append(&particles);
        let pool = sim.pool.clone();
        pool.install(|| {
            sim.refresh_segments();
            sim.rebuild_neighbors();
            sim.evaluate_forces(0.0);
        });
        Ok(sim)
    }
}

impl Simulation {
    /// Append particles to the per-particle and per-element arrays (their
    /// segments are not refreshed here).
    fn append(&mut self, particles: &[ParticleInit]) {
        let rho = self.settings.material.density;
        for p in particles {
            let frame = PrincipalFrame::of(&p.template.inertia(rho, p.scale));
            let mass = p.template.mass(rho, p.scale);
            let orientation = p.orientation * frame.body_from_principal;
            let (velocity, omega) = if p.fixed {
                (Vector3::zeros(), Vector3::zeros())
            } else {
                (p.velocity, p.angular_velocity)
            };
            let l = angular_momentum(&orientation, &omega, &frame.moments);
            self.bodies.push(BodyState {
                position: p.position,
                velocity,
                orientation,
                angular_momentum: l,
                angular_velocity: angular_velocity(&orientation, &l, &frame.moments),
                force: Vector3::zeros(),
                torque: Vector3::zeros(),
            });
            let to_principal = frame.body_from_principal.inverse();
            let owner = self.properties.len() as u32;
            let mut reach: f64 = 0.0;
            for e in &p.template.elements {
                let start = to_principal * (e.start_body * p.scale);
                let end = to_principal * (e.end_body * p.scale);
                self.elements_body.push(ElementBody {
                    start,
                    end,
                    symmetric: start == -end,
                    centred_point: start == Vector3::zeros() && end == Vector3::zeros(),
                });
                self.element_radii.push(e.radius * p.scale);
                self.element_owner.push(owner);
                self.point_elements.push(start == end);
                self.segments.push([Vector3::zeros(); 2]);
                // How far the segments reach from the centre: what a
                // rotation moves.
                reach = reach.max(start.norm().max(end.norm()));
            }
            self.element_offsets.push(self.elements_body.len() as u32);
            self.segment_reach.push(reach);
            let bounding_radius = p.template.bounding_radius() * p.scale;
            self.bounding_radii.push(bounding_radius);
            self.held.push(p.fixed);
            self.unchecked_held |= p.fixed;
            self.properties.push(BodyProperties {
                mass,
                inverse_mass: if p.fixed { 0.0 } else { 1.0 / mass },
                moments: frame.moments,
                body_from_principal: frame.body_from_principal,
                fixed: p.fixed,
                bounding_radius,
                template: p.template.clone(),
                scale: p.scale,
            });
        }
    }

    /// Add particles during a run (the pour fill's batches). They come after
    /// the existing ones, so every particle and element index in use stays
    /// valid. They must touch nothing: their force starts as their weight,
    /// as [`Simulation::new`] would compute it, and the neighbour list,
    /// which no longer covers every particle, is rebuilt at the next step.
    pub fn add_particles(&mut self, particles: &[ParticleInit]) -> Result<(), ConfigError> {
        let mut problems: Vec<String> = Vec::new();
        for (k, p) in particles.iter().enumerate() {
            problems.extend(particle_problems(self.len() + k, p, self.settings.planar));
        }
        if problems.is_empty() {
            problems.extend(time_step_problem(&self.settings, particles));
        }
        if !problems.is_empty() {
            return Err(ConfigError(problems));
        }
        let first = self.len();
        let first_element = self.elements_body.len();
        self.append(particles);
        let gravity = self.settings.gravity;
        let planar = self.settings.planar;
        for (b, p) in self.bodies[first..]
            .iter_mut()
            .zip(&self.properties[first..])
        {
            if !p.fixed {
                b.force = gravity * p.mass;
                if planar {
                    b.force.z = 0.0;
                }
            }
        }
        let (bodies, owner, elements) = (&self.bodies, &self.element_owner, &self.elements_body);
        for e in first_element..elements.len() {
            self.segments[e] = world_segment(&bodies[owner[e] as usize], &elements[e]);
        }
        self.refresh_shares();
        Ok(())
    }

    /// Hold particles in place (`fixed = true`) or release them. A held
    /// particle stops where it is; a released one starts at rest with its
    /// weight as its force (its contact forces come at the next force
    /// evaluation). Pairs of two held particles leave the neighbour list
    /// (their tangential history is dropped), so the list is rebuilt at the
    /// next step.
    pub fn set_fixed(&mut self, particles: &[u32], fixed: bool) {
        let gravity = self.settings.gravity;
        let planar = self.settings.planar;
        for &p in particles {
            let (b, props) = (
                &mut self.bodies[p as usize],
                &mut self.properties[p as usize],
            );
            if props.fixed == fixed {
                continue;
            }
            props.fixed = fixed;
            self.held[p as usize] = fixed;
            self.unchecked_held |= fixed;
            props.inverse_mass = if fixed { 0.0 } else { 1.0 / props.mass };
            b.velocity = Vector3::zeros();
            b.angular_momentum = Vector3::zeros();
            b.angular_velocity = Vector3::zeros();
            b.torque = Vector3::zeros();
            b.force = if fixed {
                Vector3::zeros()
            } else {
                let mut weight = gravity * props.mass;
                if planar {
                    weight.z = 0.0;
                }
                weight
            };
        }
        self.neighbors.invalidate();
        self.refresh_shares();
    }
}
