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
//! contacts in the fixed order of the neighbour list. No atomics, no
//! scheduling-dependent sums: the same input gives bit-identical results on
//! any number of threads.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::contact::{
    contact_element_element, contact_point_point, lines_may_touch, normal_damping, normal_force,
    normal_force_damped, tangential_damping, tangential_force_damped,
};
use super::integrate::{
    PrincipalFrame, angular_momentum, angular_velocity, drift_rotation, rotational_energy,
};
use super::material::Material;
use super::neighbors::{
    ElementPair, MIN_PARTICLES_PER_TASK, NeighborList, PARTICLE_I, SearchInput, WallCandidate,
};
use super::shape::ShapeTemplate;
use super::walls::{Wall, WallRecord};

/// Smallest share of wall candidates one rayon task takes.
const MIN_WALL_CANDIDATES_PER_TASK: usize = 1024;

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
    /// Worker threads of the simulation's own rayon pool.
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
struct ElementBody {
    start: Vector3<f64>,
    end: Vector3<f64>,
    /// `start == -end` (arms centred on the centre of mass, and spheres):
    /// one rotation gives both world endpoints, because rotating `-v` gives
    /// exactly the negated rotation of `v`.
    symmetric: bool,
    /// `start == end == 0` (a sphere): both world endpoints are the centre.
    centred_point: bool,
}

/// One element–element contact slot of the neighbour list, rewritten every
/// step; `history` (δ_t) persists while the contact is closed.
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
    contacts: Vec<PairContact>,
    /// `contacts[k].active`, packed: the gather and the closing test read
    /// one byte per candidate instead of its slot.
    pair_active: Vec<bool>,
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
    pool: Arc<rayon::ThreadPool>,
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
        let mut sim = Simulation {
            segments: Vec::new(),
            settings,
            bodies: Vec::with_capacity(particles.len()),
            properties: Vec::with_capacity(particles.len()),
            element_offsets: vec![0u32],
            element_owner: Vec::new(),
            elements_body: Vec::new(),
            element_radii: Vec::new(),
            bounding_radii: Vec::new(),
            segment_reach: Vec::new(),
            neighbors: NeighborList::default(),
            contacts: Vec::new(),
            pair_active: Vec::new(),
            pair_damping: Vec::new(),
            pair_force: Vec::new(),
            point_elements: Vec::new(),
            wall_contacts: Vec::new(),
            step: 0,
            time: 0.0,
            pool: Arc::new(pool),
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
    }
}

impl Simulation {
    /// Advance one time step `dt` (kick–drift–kick, see [`super::integrate`]).
    pub fn step(&mut self) -> Result<(), SimError> {
        let pool = self.pool.clone();
        pool.install(|| {
            let moved = self.kick_and_drift();
            let dt = self.settings.dt;
            self.settings.walls.iter_mut().for_each(|w| w.advance(dt));
            self.refresh_segments();
            if self.neighbors.stale(moved, &self.settings.walls) {
                self.rebuild_neighbors();
            }
            let suspect = self.evaluate_forces(dt);
            self.step += 1;
            self.time = self.step as f64 * dt;
            if suspect { self.check_guards() } else { Ok(()) }
        })
    }

    /// Advance `n` steps, stopping at the first error.
    pub fn run(&mut self, n: u64) -> Result<(), SimError> {
        self.pool().install(|| (0..n).try_for_each(|_| self.step()))
    }

    /// The simulation's thread pool. Running a loop of [`Simulation::step`]
    /// inside `pool().install(..)` saves a hand-over to the pool per step.
    pub fn pool(&self) -> Arc<rayon::ThreadPool> {
        self.pool.clone()
    }

    /// First half kick and drift of every free particle. Returns the bound
    /// of [`NeighborList::displacement_bound`] over all particles (infinite
    /// when the list is not built for them), for the rebuild test.
    fn kick_and_drift(&mut self) -> f64 {
        let (dt, planar) = (self.settings.dt, self.settings.planar);
        let nl = &self.neighbors;
        let covered = nl.covers(self.bodies.len());
        let moved = self
            .bodies
            .par_iter_mut()
            .with_min_len(MIN_PARTICLES_PER_TASK)
            .zip(self.properties.par_iter())
            .zip(self.segment_reach.par_iter())
            .enumerate()
            .map(|(k, ((b, p), &reach))| {
                if p.fixed {
                    return 0.0;
                }
                kick_drift_body(b, p, dt, planar);
                if covered {
                    nl.displacement_bound(k, b, reach)
                } else {
                    0.0
                }
            })
            .reduce(|| 0.0, f64::max);
        if covered { moved } else { f64::INFINITY }
    }

    /// World-frame segments of all elements from the particles' poses.
    fn refresh_segments(&mut self) {
        let (bodies, owner, elements) = (&self.bodies, &self.element_owner, &self.elements_body);
        self.segments
            .par_iter_mut()
            .enumerate()
            .for_each(|(e, seg)| {
                *seg = world_segment(&bodies[owner[e] as usize], &elements[e]);
            });
    }

    /// Rebuild the neighbour list, carrying each surviving pair's tangential
    /// history over by key.
    fn rebuild_neighbors(&mut self) {
        let positions: Vec<_> = self.bodies.iter().map(|b| b.position).collect();
        let orientations: Vec<_> = self.bodies.iter().map(|b| b.orientation).collect();
        let radii = &self.bounding_radii;
        let fixed: Vec<_> = self.properties.iter().map(|p| p.fixed).collect();
        let input = SearchInput {
            positions: &positions,
            bounding_radii: radii,
            element_offsets: &self.element_offsets,
            segments: &self.segments,
            radii: &self.element_radii,
            fixed: &fixed,
            walls: &self.settings.walls,
        };
        let skin = self.skin();
        let fresh = NeighborList::build(&input, &orientations, skin, self.neighbors.builds);
        // Closed slots hold the default, so carrying the open ones is enough.
        let carried: Vec<(ElementPair, PairContact)> = self
            .neighbors
            .pairs
            .iter()
            .zip(&self.contacts)
            .filter(|(_, c)| c.active)
            .map(|(p, c)| (*p, *c))
            .collect();
        self.contacts.clear();
        self.contacts
            .resize(fresh.pairs.len(), PairContact::default());
        fill_by_key(&fresh.pairs, &mut self.contacts, &carried);
        self.sync_pair_active();
        let (material, props, owner) = (
            &self.settings.material,
            &self.properties,
            &self.element_owner,
        );
        self.pair_damping.clear();
        self.pair_damping.extend(fresh.pairs.iter().map(|pair| {
            let i = owner[pair.element_a as usize] as usize;
            let j = owner[pair.element_b as usize] as usize;
            let m_ij = 1.0 / (props[i].inverse_mass + props[j].inverse_mass);
            [
                normal_damping(material, m_ij),
                tangential_damping(material, m_ij),
            ]
        }));
        self.pair_force.clear();
        self.pair_force
            .resize(fresh.pairs.len(), [Vector3::zeros(); 2]);
        self.wall_contacts = vec![WallContact::default(); fresh.wall_candidates.len()];
        self.neighbors = fresh;
    }

    /// `pair_active` from the slots.
    fn sync_pair_active(&mut self) {
        self.pair_active.clear();
        self.pair_active
            .extend(self.contacts.iter().map(|c| c.active));
    }

    /// Re-evaluate all contact forces at the current state without advancing
    /// time or the tangential springs (the contact pass alone, for
    /// diagnostics and benchmarks).
    pub fn recompute_contacts(&mut self) {
        let pool = self.pool.clone();
        pool.install(|| {
            self.pair_contacts(0.0);
            self.element_wall_contacts();
        });
    }

    /// Verlet skin [m].
    pub fn skin(&self) -> f64 {
        self.settings
            .skin
            .unwrap_or(0.1 * self.settings.material.diameter)
    }

    /// Number of neighbour-list builds so far.
    pub fn neighbor_builds(&self) -> u64 {
        self.neighbors.builds
    }

    /// Contact forces at the current positions (velocities as they stand:
    /// the half-step ones inside a step), gathered per particle, then the
    /// second half kick. `history_dt` advances the tangential springs (0 for
    /// the initial evaluation, where contacts have no history yet).
    ///
    /// Returns whether some guard of [`Simulation::check_guards`] may fire:
    /// the passes flag every state the guards refuse (non-finite, excessive
    /// overlap, out of bounds), so the full, ordered check runs only then.
    fn evaluate_forces(&mut self, history_dt: f64) -> bool {
        let pairs = self.pair_contacts(history_dt);
        let walls = self.element_wall_contacts();
        let bodies = self.gather_and_kick(history_dt);
        pairs || walls || bodies
    }

    /// Contact of every candidate pair into its slot; returns whether some
    /// overlap exceeds the smaller element radius.
    fn pair_contacts(&mut self, dt: f64) -> bool {
        let deep = AtomicBool::new(false);
        let material = self.settings.material;
        let planar = self.settings.planar;
        let (bodies, owner, segs, radii, points) = (
            &self.bodies,
            &self.element_owner,
            &self.segments,
            &self.element_radii,
            &self.point_elements,
        );
        self.contacts
            .par_iter_mut()
            .with_min_len(MIN_PARTICLES_PER_TASK)
            .zip(self.pair_active.par_iter_mut())
            .zip(self.pair_force.par_iter_mut())
            .zip(
                self.neighbors
                    .pairs
                    .par_iter()
                    .zip(self.pair_damping.par_iter()),
            )
            .for_each(|(((slot, active), force), (pair, &[gamma_n, gamma_t]))| {
                let (ea, eb) = (pair.element_a as usize, pair.element_b as usize);
                let [a0, a1] = &segs[ea];
                let [b0, b1] = &segs[eb];
                let geometry = if points[ea] && points[eb] {
                    contact_point_point(a0, radii[ea], b0, radii[eb])
                } else if !planar && !lines_may_touch(a0, a1, b0, b1, radii[ea] + radii[eb]) {
                    None
                } else {
                    contact_element_element(a0, a1, radii[ea], b0, b1, radii[eb])
                };
                let Some(g) = geometry else {
                    // Closed slots are always the default: most candidates
                    // stay closed, so skip rewriting them.
                    if *active {
                        *slot = PairContact::default();
                        *active = false;
                    }
                    return;
                };
                *active = true;
                if g.overlap > radii[ea].min(radii[eb]) {
                    deep.store(true, Ordering::Relaxed);
                }
                let (i, j) = (owner[ea] as usize, owner[eb] as usize);
                let (bi, bj) = (&bodies[i], &bodies[j]);
                let velocity = surface_velocity(bj, &g.point) - surface_velocity(bi, &g.point);
                let vn = velocity.dot(&g.normal);
                let vt = velocity - g.normal * vn;
                let fn_ = normal_force_damped(&material, g.overlap, vn, gamma_n);
                let t = tangential_force_damped(
                    &material,
                    &slot.history,
                    &g.normal,
                    &vt,
                    g.overlap,
                    gamma_t,
                    dt,
                );
                *force = [g.normal * fn_ + t.force, g.point];
                *slot = PairContact {
                    active: true,
                    point: g.point,
                    normal: g.normal,
                    overlap: g.overlap,
                    normal_force: fn_,
                    tangential_force: t.force,
                    history: t.displacement,
                };
            });
        deep.into_inner()
    }

    /// Element–wall contacts into their slots; returns whether some overlap
    /// exceeds the element radius.
    fn element_wall_contacts(&mut self) -> bool {
        let deep = AtomicBool::new(false);
        let material = self.settings.material;
        let (bodies, props, owner, segs, radii, walls) = (
            &self.bodies,
            &self.properties,
            &self.element_owner,
            &self.segments,
            &self.element_radii,
            &self.settings.walls,
        );
        // Wall candidates are few (the particles along the walls): split
        // them only when there are thousands, fork-joins cost more.
        self.wall_contacts
            .par_iter_mut()
            .with_min_len(MIN_WALL_CANDIDATES_PER_TASK)
            .zip(self.neighbors.wall_candidates.par_iter())
            .for_each(|(slot, cand)| {
                let e = cand.element as usize;
                let wall = &walls[cand.wall as usize];
                let [s0, s1] = &segs[e];
                let Some(g) = wall.contact(s0, s1, radii[e]) else {
                    if slot.active {
                        *slot = WallContact::default();
                    }
                    return;
                };
                if g.overlap > radii[e] {
                    deep.store(true, Ordering::Relaxed);
                }
                let p = owner[e] as usize;
                let velocity = surface_velocity(&bodies[p], &g.point) - wall.velocity();
                let vn = velocity.dot(&g.normal);
                *slot = WallContact {
                    active: true,
                    point: g.point,
                    normal: g.normal,
                    overlap: g.overlap,
                    normal_force: normal_force(&material, g.overlap, vn, props[p].mass),
                };
            });
        deep.into_inner()
    }

    /// Each particle sums its own contacts in neighbour-list order, adds
    /// gravity, and takes the second half kick. Returns whether some
    /// particle became non-finite or left the bounds.
    fn gather_and_kick(&mut self, dt: f64) -> bool {
        let (gravity, planar) = (self.settings.gravity, self.settings.planar);
        let bounds = self.settings.bounds;
        let (nl, forces, active, walls) = (
            &self.neighbors,
            &self.pair_force,
            &self.pair_active,
            &self.wall_contacts,
        );
        let bad = AtomicBool::new(false);
        self.bodies
            .par_iter_mut()
            .with_min_len(MIN_PARTICLES_PER_TASK)
            .zip(self.properties.par_iter())
            .enumerate()
            .for_each(|(p, (b, props))| {
                if props.fixed {
                    if non_finite(b).is_some() || out_of_bounds(&bounds, b) {
                        bad.store(true, Ordering::Relaxed);
                    }
                    return;
                }
                let mut force = gravity * props.mass;
                let mut torque = Vector3::zeros();
                let pairs =
                    &nl.pair_index[nl.pair_offsets[p] as usize..nl.pair_offsets[p + 1] as usize];
                for &entry in pairs {
                    let k = (entry & !PARTICLE_I) as usize;
                    if !active[k] {
                        continue;
                    }
                    let [on_j, point] = &forces[k];
                    let f = if entry & PARTICLE_I != 0 {
                        -on_j
                    } else {
                        *on_j
                    };
                    force += f;
                    torque += (point - b.position).cross(&f);
                }
                for c in &walls[nl.wall_offsets[p] as usize..nl.wall_offsets[p + 1] as usize] {
                    if c.active {
                        let f = c.normal * c.normal_force;
                        force += f;
                        torque += (c.point - b.position).cross(&f);
                    }
                }
                if planar {
                    force.z = 0.0;
                    torque.x = 0.0;
                    torque.y = 0.0;
                }
                b.force = force;
                b.torque = torque;
                b.velocity += force * (0.5 * dt * props.inverse_mass);
                b.angular_momentum += torque * (0.5 * dt);
                b.angular_velocity =
                    angular_velocity(&b.orientation, &b.angular_momentum, &props.moments);
                if maybe_non_finite(b) || out_of_bounds(&bounds, b) {
                    bad.store(true, Ordering::Relaxed);
                }
            });
        bad.into_inner()
    }
}

/// Whether the centre of `b` lies outside `bounds` (as [`Simulation::check_guards`] tests it).
#[inline]
fn out_of_bounds(bounds: &Option<Bounds>, b: &BodyState) -> bool {
    bounds.as_ref().is_some_and(|bounds| {
        (0..3).any(|k| b.position[k] < bounds.min[k] || b.position[k] > bounds.max[k])
    })
}

/// First half kick and drift of one free particle.
#[inline]
fn kick_drift_body(b: &mut BodyState, p: &BodyProperties, dt: f64, planar: bool) {
    b.velocity += b.force * (0.5 * dt * p.inverse_mass);
    b.angular_momentum += b.torque * (0.5 * dt);
    b.position += b.velocity * dt;
    b.orientation = drift_rotation(&b.orientation, &b.angular_momentum, &p.moments, dt, planar);
    b.angular_velocity = angular_velocity(&b.orientation, &b.angular_momentum, &p.moments);
}

/// World-frame endpoints of element `el` of body `b`.
#[inline]
fn world_segment(b: &BodyState, el: &ElementBody) -> [Vector3<f64>; 2] {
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
fn surface_velocity(b: &BodyState, point: &Vector3<f64>) -> Vector3<f64> {
    b.velocity + b.angular_velocity.cross(&(point - b.position))
}

impl Simulation {
    /// Stop on a non-finite state, an overlap beyond half an element
    /// diameter, or a particle outside the bounds; the first offender (in
    /// index order) is named.
    fn check_guards(&self) -> Result<(), SimError> {
        let step = self.step;
        if let Some((p, quantity, value)) = self
            .bodies
            .par_iter()
            .enumerate()
            .find_map_first(|(p, b)| non_finite(b).map(|(q, v)| (p, q, v)))
        {
            return Err(SimError::NonFinite {
                particle: p,
                step,
                quantity,
                value,
            });
        }
        let radii = &self.element_radii;
        if let Some((pair, c)) = self
            .neighbors
            .pairs
            .par_iter()
            .zip(self.contacts.par_iter())
            .find_first(|(pair, c)| {
                c.active
                    && c.overlap
                        > radii[pair.element_a as usize].min(radii[pair.element_b as usize])
            })
        {
            let (ea, eb) = (pair.element_a as usize, pair.element_b as usize);
            return Err(SimError::ExcessiveOverlap {
                i: self.element_owner[ea] as usize,
                j: self.element_owner[eb] as usize,
                step,
                overlap: c.overlap,
                limit: radii[ea].min(radii[eb]),
            });
        }
        if let Some((cand, c)) = self
            .neighbors
            .wall_candidates
            .iter()
            .zip(&self.wall_contacts)
            .find(|(cand, c)| c.active && c.overlap > radii[cand.element as usize])
        {
            return Err(SimError::ExcessiveWallOverlap {
                particle: self.element_owner[cand.element as usize] as usize,
                wall: cand.wall as usize,
                step,
                overlap: c.overlap,
                limit: radii[cand.element as usize],
            });
        }
        if let Some(bounds) = &self.settings.bounds
            && let Some(p) = self.bodies.iter().position(|b| {
                (0..3).any(|k| b.position[k] < bounds.min[k] || b.position[k] > bounds.max[k])
            })
        {
            return Err(SimError::LeftDomain {
                particle: p,
                step,
                position: self.bodies[p].position.into(),
            });
        }
        Ok(())
    }

    /// The state to save in a checkpoint.
    pub fn dynamic_state(&self) -> DynamicState {
        DynamicState {
            step: self.step,
            time: self.time,
            bodies: self.bodies.clone(),
            walls: self.settings.walls.iter().map(WallRecord::from).collect(),
            open_pairs: self
                .neighbors
                .pairs
                .iter()
                .zip(&self.contacts)
                .filter(|(_, c)| c.active)
                .map(|(p, c)| (*p, *c))
                .collect(),
            open_wall_contacts: self
                .neighbors
                .wall_candidates
                .iter()
                .zip(&self.wall_contacts)
                .filter(|(_, c)| c.active)
                .map(|(w, c)| (*w, *c))
                .collect(),
        }
    }

    /// Continue from a saved state of a simulation built from the same
    /// settings and particles. Refuses a state of another particle count.
    pub fn restore(&mut self, state: DynamicState) -> Result<(), ConfigError> {
        if state.bodies.len() != self.bodies.len() || state.walls.len() != self.settings.walls.len()
        {
            return Err(ConfigError(vec![format!(
                "saved state has {} particles and {} walls, the simulation {} and {}",
                state.bodies.len(),
                state.walls.len(),
                self.bodies.len(),
                self.settings.walls.len()
            )]));
        }
        self.step = state.step;
        self.time = state.time;
        self.bodies = state.bodies;
        self.settings.walls = state.walls.iter().map(Wall::from).collect();
        let pool = self.pool.clone();
        pool.install(|| {
            self.refresh_segments();
            self.neighbors = NeighborList::default();
            self.contacts.clear();
            self.rebuild_neighbors();
        });
        fill_by_key(&self.neighbors.pairs, &mut self.contacts, &state.open_pairs);
        self.sync_pair_active();
        fill_by_key(
            &self.neighbors.wall_candidates,
            &mut self.wall_contacts,
            &state.open_wall_contacts,
        );
        Ok(())
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// Rotation from particle `p`'s shape body frame to the world.
    pub fn body_orientation(&self, p: usize) -> UnitQuaternion<f64> {
        self.bodies[p].orientation * self.properties[p].body_from_principal.inverse()
    }

    /// Translational plus rotational kinetic energy [J], summed in particle
    /// order.
    pub fn kinetic_energy(&self) -> f64 {
        self.bodies
            .iter()
            .zip(&self.properties)
            .filter(|(_, p)| !p.fixed)
            .map(|(b, p)| {
                0.5 * p.mass * b.velocity.norm_squared()
                    + rotational_energy(&b.orientation, &b.angular_momentum, &p.moments)
            })
            .sum()
    }

    /// Whether free particle `p` felt a contact force in the last force
    /// evaluation (its net force is not exactly its weight).
    pub fn in_contact(&self, p: usize) -> bool {
        let props = &self.properties[p];
        !props.fixed && self.bodies[p].force != self.settings.gravity * props.mass
    }

    /// Yade's unbalanced-force ratio [-]: the mean over free particles of
    /// the magnitude of the net force (contacts and gravity) over the mean
    /// magnitude of the contact forces (particle pairs and walls); `None`
    /// when no contact carries force. A packing at static equilibrium has
    /// ratio 0; Yade takes below 0.01 as static.
    pub fn unbalanced_force_ratio(&self) -> Option<f64> {
        let (mut net, mut free) = (0.0, 0usize);
        for (b, p) in self.bodies.iter().zip(&self.properties) {
            if !p.fixed {
                net += b.force.norm();
                free += 1;
            }
        }
        let (mut contact, mut contacts) = (0.0, 0usize);
        for c in self.contacts.iter().filter(|c| c.active) {
            contact += (c.normal * c.normal_force + c.tangential_force).norm();
            contacts += 1;
        }
        for c in self.wall_contacts.iter().filter(|c| c.active) {
            contact += c.normal_force.abs();
            contacts += 1;
        }
        if free == 0 || contacts == 0 || contact <= 0.0 {
            return None;
        }
        Some((net / free as f64) / (contact / contacts as f64))
    }

    /// Gravitational potential energy `−Σ m g·x` [J].
    pub fn potential_energy(&self) -> f64 {
        let g = self.settings.gravity;
        self.bodies
            .iter()
            .zip(&self.properties)
            .filter(|(_, p)| !p.fixed)
            .map(|(b, p)| -p.mass * g.dot(&b.position))
            .sum()
    }

    /// Elastic energy stored in the normal springs, `Σ (k_n/4) δ_n²` [J].
    pub fn elastic_energy(&self) -> f64 {
        let k = 0.25 * self.settings.material.kn;
        let pairs: f64 = self
            .contacts
            .iter()
            .filter(|c| c.active)
            .map(|c| k * c.overlap * c.overlap)
            .sum();
        let walls: f64 = self
            .wall_contacts
            .iter()
            .filter(|c| c.active)
            .map(|c| k * c.overlap * c.overlap)
            .sum();
        pairs + walls
    }

    /// Force the particles exert on each wall [N], in wall order.
    /// Largest overlap of any element with wall `wall`, over that
    /// element's diameter [-] (0 without contacts).
    pub fn largest_wall_overlap(&self, wall: usize) -> f64 {
        self.neighbors
            .wall_candidates
            .iter()
            .zip(&self.wall_contacts)
            .filter(|(cand, c)| c.active && cand.wall as usize == wall)
            .map(|(cand, c)| c.overlap / (2.0 * self.element_radii[cand.element as usize]))
            .fold(0.0, f64::max)
    }

    pub fn wall_forces(&self) -> Vec<Vector3<f64>> {
        let mut out = vec![Vector3::zeros(); self.settings.walls.len()];
        for (cand, c) in self
            .neighbors
            .wall_candidates
            .iter()
            .zip(&self.wall_contacts)
        {
            if c.active {
                out[cand.wall as usize] -= c.normal * c.normal_force;
            }
        }
        out
    }

    /// Active element–element contacts (with their slots) in canonical order.
    pub fn pair_contacts_active(
        &self,
    ) -> impl Iterator<Item = (usize, usize, usize, usize, &PairContact)> + '_ {
        self.neighbors
            .pairs
            .iter()
            .zip(&self.contacts)
            .filter(|(_, c)| c.active)
            .map(|(pair, c)| {
                let (ea, eb) = (pair.element_a as usize, pair.element_b as usize);
                let (i, j) = (
                    self.element_owner[ea] as usize,
                    self.element_owner[eb] as usize,
                );
                (
                    i,
                    ea - self.element_offsets[i] as usize,
                    j,
                    eb - self.element_offsets[j] as usize,
                    c,
                )
            })
    }

    /// Every active contact, particle pairs first, then walls.
    pub fn contact_records(&self) -> Vec<ContactRecord> {
        let mut out: Vec<ContactRecord> = self
            .pair_contacts_active()
            .map(|(i, a, j, b, c)| ContactRecord {
                i,
                a,
                j: Some(j),
                b: Some(b),
                wall: None,
                point: c.point.into(),
                normal: c.normal.into(),
                normal_force: c.normal_force,
                tangential_force: c.tangential_force.into(),
                overlap: c.overlap,
            })
            .collect();
        for (cand, c) in self
            .neighbors
            .wall_candidates
            .iter()
            .zip(&self.wall_contacts)
        {
            if c.active {
                let e = cand.element as usize;
                let i = self.element_owner[e] as usize;
                out.push(ContactRecord {
                    i,
                    a: e - self.element_offsets[i] as usize,
                    j: None,
                    b: None,
                    wall: Some(cand.wall as usize),
                    point: c.point.into(),
                    normal: c.normal.into(),
                    normal_force: c.normal_force,
                    tangential_force: [0.0; 3],
                    overlap: c.overlap,
                });
            }
        }
        out
    }

    /// World-frame segments of particle `p`'s elements with their radii.
    pub fn particle_elements(
        &self,
        p: usize,
    ) -> impl Iterator<Item = ([Vector3<f64>; 2], f64)> + '_ {
        (self.element_offsets[p]..self.element_offsets[p + 1])
            .map(|e| (self.segments[e as usize], self.element_radii[e as usize]))
    }
}

/// Copy saved slots into the slots of the same keys (both lists sorted).
fn fill_by_key<K: Ord + Copy, V: Copy>(keys: &[K], slots: &mut [V], saved: &[(K, V)]) {
    let mut saved = saved.iter().peekable();
    for (key, slot) in keys.iter().zip(slots.iter_mut()) {
        while saved.peek().is_some_and(|(k, _)| k < key) {
            saved.next();
        }
        if let Some((k, v)) = saved.peek()
            && k == key
        {
            *slot = *v;
        }
    }
}

/// `true` whenever [`non_finite`] finds something (and, rarely, when a sum
/// of huge finite values overflows): one sum instead of nine tests.
#[inline]
fn maybe_non_finite(b: &BodyState) -> bool {
    !(b.position.sum() + b.velocity.sum() + b.angular_momentum.sum()).is_finite()
}

fn non_finite(b: &BodyState) -> Option<(&'static str, f64)> {
    let checks: [(&'static str, &Vector3<f64>); 3] = [
        ("position", &b.position),
        ("velocity", &b.velocity),
        ("angular momentum", &b.angular_momentum),
    ];
    checks
        .into_iter()
        .find_map(|(name, v)| v.iter().find(|c| !c.is_finite()).map(|c| (name, *c)))
}

/// Every problem with the settings and particles, one message each.
fn check_settings(settings: &Settings, particles: &[ParticleInit]) -> Result<(), ConfigError> {
    let mut problems = settings.material.problems();
    let dt = settings.dt;
    if !(dt.is_finite() && dt > 0.0) {
        problems.push(format!("dt = {dt} s must be positive"));
    }
    if !settings.gravity.iter().all(|g| g.is_finite()) {
        problems.push("gravity must be finite".into());
    }
    if settings.threads == 0 {
        problems.push("threads must be at least 1".into());
    }
    if let Some(skin) = settings.skin
        && !(skin.is_finite() && skin > 0.0)
    {
        problems.push(format!("skin = {skin} m must be positive"));
    }
    for (k, w) in settings.walls.iter().enumerate() {
        problems.extend(w.problems(k));
    }
    for (k, p) in particles.iter().enumerate() {
        problems.extend(particle_problems(k, p, settings.planar));
    }
    if problems.is_empty() {
        problems.extend(time_step_problem(settings, particles));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(ConfigError(problems))
    }
}

fn particle_problems(k: usize, p: &ParticleInit, planar: bool) -> Vec<String> {
    let mut out = Vec::new();
    if !(p.scale.is_finite() && p.scale > 0.0) {
        out.push(format!(
            "particles[{k}].scale = {} must be positive",
            p.scale
        ));
    }
    let vectors = [
        ("position", &p.position),
        ("velocity", &p.velocity),
        ("angular_velocity", &p.angular_velocity),
    ];
    for (name, v) in vectors {
        if !v.iter().all(|c| c.is_finite()) {
            out.push(format!("particles[{k}].{name} must be finite"));
        }
    }
    if planar {
        let q = p.orientation.quaternion();
        if q.i != 0.0 || q.j != 0.0 {
            out.push(format!(
                "particles[{k}].orientation must be a rotation about z in planar mode ([w, 0, 0, z])"
            ));
        }
        if p.velocity.z != 0.0 || p.angular_velocity.x != 0.0 || p.angular_velocity.y != 0.0 {
            out.push(format!(
                "particles[{k}]: planar mode needs velocity z = 0 and angular_velocity x = y = 0"
            ));
        }
    }
    out
}

/// docs/spec.md §3: `dt ≤ t_col/20` for the lightest pair (two of the lightest
/// particles: `m_ij = m_min/2`).
fn time_step_problem(settings: &Settings, particles: &[ParticleInit]) -> Option<String> {
    let rho = settings.material.density;
    let lightest = particles
        .iter()
        .map(|p| p.template.mass(rho, p.scale))
        .fold(f64::INFINITY, f64::min);
    if !lightest.is_finite() {
        return None;
    }
    let m_ij = 0.5 * lightest;
    let t_col = settings.material.collision_time(m_ij);
    let limit = t_col / 20.0;
    (settings.dt > limit).then(|| {
        format!(
            "dt = {:.3e} s exceeds t_col/20 = {limit:.3e} s (t_col = π/sqrt((kn/m_ij)(1 − η_n²)) = {t_col:.3e} s for the lightest pair, m_ij = {m_ij:.3e} kg): use dt ≤ {limit:.3e} s",
            settings.dt
        )
    })
}
