//! The pour fill (docs/physics.md, "Pour fill"): particles are inserted in
//! batches into a slab just above the current top of the bed, at random
//! positions and orientations with no overlap with each other, with the
//! bed or with the walls, so that no particle falls further than the slab
//! is high before it lands. This is the way LIGGGHTS `fix insert/pack`
//! (with `insert_every`) and LAMMPS `fix pour` fill a container; it replaces
//! the paper's single tall lattice (Sec. II B), whose particles would land
//! at 20–60 m/s in the paper's larger domains.
//!
//! Everything here is sequential and draws from its own random stream, so
//! where particles go depends on the seed alone (not on the thread count).

use std::collections::HashMap;

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use serde::{Deserialize, Serialize};

use super::domain::{
    DomainGeometry, InitialDraw, draw_particle, packing_fraction_estimate, particle_measure,
    random_orientation,
};
use super::spec::{Domain, Fill, ParticleCount, RunSpec};
use crate::dem::shape::ShapeTemplate;
use crate::dem::walls::Wall;
use crate::geometry::segment::closest_points_segment_segment;

/// Largest speed a particle may have when it reaches the bed [m/s]. The
/// slab height follows from it: a particle released at the top of the slab
/// with the largest drawn downward speed (0.25 m/s) reaches this speed
/// after a fall of `(v² − 0.25²)/(2g)`, and the slab, the gap below it and
/// two particle lengths of bed roughness must fit in that fall. The issue's
/// bound is 3 m/s; 2.5 m/s leaves room for bounces and avalanches.
pub const DESIGN_IMPACT_SPEED: f64 = 2.5;

/// Largest downward speed of the paper's velocity draw [m/s].
pub const LARGEST_DRAWN_SPEED: f64 = 0.25;

/// Gap between the top of the bed and the bottom of the slab, in element
/// diameters.
const SLAB_GAP: f64 = 0.5;

/// Clearance kept between inserted particles and anything else, in element
/// diameters: the particles start apart, never touching.
const CLEARANCE: f64 = 0.02;

/// Random positions tried for one particle before the slab counts as full.
const TRIES_PER_PARTICLE: usize = 300;

/// After this many tries with the drawn orientation, each further try also
/// draws a fresh uniform orientation (a thin pseudo-2D box does not hold
/// every orientation of its largest particles).
const TRIES_WITH_DRAWN_ORIENTATION: usize = 20;

/// Solid fraction at which a slab counts as full, relative to the domain's
/// packing-fraction estimate (a denser slab would start as a falling
/// block, a looser one costs batches).
pub const SLAB_FILL_FRACTION: f64 = 0.6;

/// Where one batch goes: the slab `bottom ≤ y ≤ top` [m] of the domain's
/// cross-section.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slab {
    pub bottom: f64,
    pub top: f64,
}

impl Slab {
    /// The slab above a bed whose highest point is `bed_top` [m], for
    /// particles of largest length `largest_length` and element diameter
    /// `d` under gravity `g` [m/s²].
    pub fn above(bed_top: f64, largest_length: f64, d: f64, g: f64) -> Slab {
        let bottom = bed_top + SLAB_GAP * d;
        Slab {
            bottom,
            top: bottom + slab_height(largest_length, d, g),
        }
    }

    /// Height of the slab [m].
    pub fn height(&self) -> f64 {
        self.top - self.bottom
    }
}

/// Slab height [m]: the fall budget of [`DESIGN_IMPACT_SPEED`] less the
/// gap and two particle lengths of bed roughness, but at least two
/// particle lengths (one particle must fit upright with room to spare).
pub fn slab_height(largest_length: f64, d: f64, g: f64) -> f64 {
    let budget = (DESIGN_IMPACT_SPEED.powi(2) - LARGEST_DRAWN_SPEED.powi(2)) / (2.0 * g);
    (budget - SLAB_GAP * d - 2.0 * largest_length).max(2.0 * largest_length)
}

/// Largest fall, from the top of a slab to the lowest point of the bed
/// surface below it, assuming a bed roughness of two particle lengths [m].
pub fn largest_fall(largest_length: f64, d: f64, g: f64) -> f64 {
    slab_height(largest_length, d, g) + SLAB_GAP * d + 2.0 * largest_length
}

/// Speed after falling `height` from the largest drawn downward speed
/// [m/s].
pub fn impact_speed(height: f64, g: f64) -> f64 {
    (LARGEST_DRAWN_SPEED.powi(2) + 2.0 * g * height).sqrt()
}

/// Drop fill: the downward speed [m/s] to add to a particle whose centre is
/// `fall` [m] above the bed top so that it reaches the bed at `drop_speed`:
/// `v₀² + 2 g h = v²` (0 once the fall alone is fast enough). The drawn
/// velocity (≤ 0.25 m/s a component) comes on top, as in the lattice.
pub fn throw_speed(drop_speed: f64, fall: f64, g: f64) -> f64 {
    (drop_speed * drop_speed - 2.0 * g * fall.max(0.0))
        .max(0.0)
        .sqrt()
}

/// A particle to place: its size factor and drawn orientation.
#[derive(Debug, Clone, Copy)]
pub struct ToPlace {
    pub scale: f64,
    pub orientation: UnitQuaternion<f64>,
}

/// A placed particle: where it goes and the orientation it got (the drawn
/// one, or a fresh one when the drawn one did not fit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placed {
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
}

/// A particle already in the domain: its centre, bounding radius and
/// world-frame elements (segment and radius) [m].
#[derive(Debug, Clone)]
pub struct Obstacle {
    pub centre: Vector3<f64>,
    pub reach: f64,
    pub segments: Vec<([Vector3<f64>; 2], f64)>,
}

/// The elements of one body in the world frame.
#[derive(Debug, Clone)]
struct Body {
    centre: Vector3<f64>,
    reach: f64,
    segments: Vec<([Vector3<f64>; 2], f64)>,
}

/// Places particles in a slab without overlaps: a hash grid of the bodies
/// already there (the bed's top layer and the batch so far).
pub struct Placer<'a> {
    geometry: &'a DomainGeometry,
    walls: &'a [Wall],
    template: &'a ShapeTemplate,
    planar: bool,
    slab: Slab,
    clearance: f64,
    cell: f64,
    grid: HashMap<[i64; 3], Vec<usize>>,
    bodies: Vec<Body>,
}

impl<'a> Placer<'a> {
    /// A placer for `slab`; `largest_reach` is the largest bounding radius
    /// of any particle [m].
    pub fn new(
        geometry: &'a DomainGeometry,
        walls: &'a [Wall],
        template: &'a ShapeTemplate,
        planar: bool,
        slab: Slab,
        largest_reach: f64,
    ) -> Self {
        Placer {
            geometry,
            walls,
            template,
            planar,
            slab,
            clearance: CLEARANCE * template.diameter,
            cell: (2.0 * largest_reach + template.diameter).max(1e-9),
            grid: HashMap::new(),
            bodies: Vec::new(),
        }
    }

    /// Add an obstacle (a particle already in the domain). Bodies that
    /// cannot reach the slab are ignored.
    pub fn add_obstacle(&mut self, o: &Obstacle) {
        if o.centre.y + o.reach + self.clearance < self.slab.bottom {
            return;
        }
        self.insert(Body {
            centre: o.centre,
            reach: o.reach,
            segments: o.segments.clone(),
        });
    }

    fn key(&self, p: &Vector3<f64>) -> [i64; 3] {
        [0, 1, 2].map(|k| (p[k] / self.cell).floor() as i64)
    }

    fn insert(&mut self, body: Body) {
        let key = self.key(&body.centre);
        self.grid.entry(key).or_default().push(self.bodies.len());
        self.bodies.push(body);
    }

    /// Try to place one particle; on success it becomes an obstacle for the
    /// next ones.
    pub fn place(&mut self, particle: &ToPlace, rng: &mut ChaCha8Rng) -> Option<Placed> {
        let reach = self.template.bounding_radius() * particle.scale;
        for attempt in 0..TRIES_PER_PARTICLE {
            let orientation = if attempt < TRIES_WITH_DRAWN_ORIENTATION {
                particle.orientation
            } else {
                random_orientation(rng, self.planar)
            };
            let centre = self.random_point(rng, reach);
            let body = self.body(centre, orientation, particle.scale, reach);
            if self.fits(&body) {
                self.insert(body);
                return Some(Placed {
                    position: centre,
                    orientation,
                });
            }
        }
        None
    }

    fn body(
        &self,
        centre: Vector3<f64>,
        orientation: UnitQuaternion<f64>,
        scale: f64,
        reach: f64,
    ) -> Body {
        let segments = self
            .template
            .elements
            .iter()
            .map(|e| {
                (
                    [
                        centre + orientation * (e.start_body * scale),
                        centre + orientation * (e.end_body * scale),
                    ],
                    e.radius * scale,
                )
            })
            .collect();
        Body {
            centre,
            reach,
            segments,
        }
    }

    /// A uniform point of the slab's cross-section where the bounding
    /// sphere's centre may lie (walls are checked element by element).
    fn random_point(&self, rng: &mut ChaCha8Rng, reach: f64) -> Vector3<f64> {
        let g = self.geometry;
        let lo = self.slab.bottom + reach.min(0.5 * self.slab.height());
        let hi = (self.slab.top - reach).max(lo);
        let y = rng.gen_range(lo..=hi);
        if g.domain.is_planar() {
            return Vector3::new(rng.gen_range(0.0..=g.width), y, 0.0);
        }
        match g.thickness {
            Some(t) => Vector3::new(rng.gen_range(0.0..=g.width), y, rng.gen_range(0.0..=t)),
            None => {
                // Uniform over the disc: radius by the square root.
                let radius = 0.5 * g.width * rng.r#gen::<f64>().sqrt();
                let angle = rng.gen_range(0.0..std::f64::consts::TAU);
                Vector3::new(radius * angle.cos(), y, radius * angle.sin())
            }
        }
    }

    /// No element reaches out of the slab or into a wall, and none comes
    /// within the clearance of an element of another body.
    fn fits(&self, body: &Body) -> bool {
        let c = self.clearance;
        let in_slab = body.segments.iter().all(|([a, b], r)| {
            a.y.min(b.y) - r >= self.slab.bottom && a.y.max(b.y) + r <= self.slab.top
        });
        let off_walls = body
            .segments
            .iter()
            .all(|([a, b], r)| self.walls.iter().all(|w| w.clearance(a, b) >= r + c));
        if !(in_slab && off_walls) {
            return false;
        }
        let key = self.key(&body.centre);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let cell = [key[0] + dx, key[1] + dy, key[2] + dz];
                    let Some(members) = self.grid.get(&cell) else {
                        continue;
                    };
                    if members.iter().any(|&k| overlaps(body, &self.bodies[k], c)) {
                        return false;
                    }
                }
            }
        }
        true
    }
}

/// Whether two bodies come closer than `clearance` anywhere.
fn overlaps(a: &Body, b: &Body, clearance: f64) -> bool {
    if (a.centre - b.centre).norm() > a.reach + b.reach + clearance {
        return false;
    }
    a.segments.iter().any(|([a0, a1], ra)| {
        b.segments.iter().any(|([b0, b1], rb)| {
            let gap = ra + rb + clearance;
            closest_points_segment_segment(a0, a1, b0, b1).distance_squared < gap * gap
        })
    })
}

/// Solid fraction a batch fills its slab to [-]: the pour's
/// [`SLAB_FILL_FRACTION`] of the domain's packing-fraction estimate; the
/// drop's, that of the paper's lattice (a dilute stream, so that the bed
/// is built by single impacts as under the lattice, not by a dense block
/// landing at once: docs/physics.md, "Drop fill").
pub fn slab_solid_fraction(
    spec: &RunSpec,
    template: &ShapeTemplate,
    geometry: &DomainGeometry,
) -> f64 {
    match spec.fill {
        Fill::Drop => {
            let p = spec.polydispersity();
            let mean_scale = if spec.domain.is_planar() {
                1.0 + p * p / 3.0
            } else {
                1.0 + p * p
            };
            geometry.lattice_solid_fraction(particle_measure(spec.domain, template) * mean_scale)
        }
        Fill::Pour | Fill::Lattice => {
            SLAB_FILL_FRACTION * packing_fraction_estimate(spec.domain, template.psi)
        }
    }
}

/// A particle drawn for the pour that did not fit into its batch: it goes
/// first into the next one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PendingDraw {
    pub scale: f64,
    pub orientation: UnitQuaternion<f64>,
    pub velocity: Vector3<f64>,
}

/// Where the pour fill stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PourState {
    /// Particles inserted so far (the k-th is the k-th draw of the seed).
    pub inserted: usize,
    /// Particles inserted by [`PackingRun::new`] (the first batch).
    pub first_batch: usize,
    /// First particle of the latest batch, and the step it came at.
    pub batch_start: usize,
    pub batch_step: u64,
    pub batches: u32,
    pub pending: Option<PendingDraw>,
    /// Positions of the two random streams (draws and placement).
    pub draws_word_pos: u128,
    pub placement_word_pos: u128,
    /// Top of the highest slab so far [m].
    pub slab_top: f64,
    /// Bed top at which an automatic N stops pouring [m].
    pub height_target: Option<f64>,
    /// Particles held fixed deep in the bed (`RunSpec::freeze_depth`).
    #[serde(default)]
    pub frozen: Vec<u32>,
    /// Times the fill went on after settling because the settled bed was
    /// below the height rule (`n = "auto"`).
    #[serde(default)]
    pub top_ups: u32,
}

/// One batch of the pour: draws (the pending one first) placed in `slab`
/// among `obstacles` (centre, bounding radius, elements) until the slab
/// holds its share of solid, the count is reached, or a particle does not
/// fit (it becomes pending).
#[allow(clippy::too_many_arguments)]
pub fn pour_batch(
    spec: &RunSpec,
    template: &ShapeTemplate,
    geometry: &DomainGeometry,
    walls: &[Wall],
    slab: Slab,
    obstacles: &[Obstacle],
    pour: &mut PourState,
    draws: &mut ChaCha8Rng,
    placement: &mut ChaCha8Rng,
) -> Vec<(Vector3<f64>, InitialDraw)> {
    let planar = spec.domain.is_planar();
    let p = spec.polydispersity();
    let largest_reach = (1.0 + p) * template.bounding_radius();
    let mut placer = Placer::new(geometry, walls, template, planar, slab, largest_reach);
    for o in obstacles {
        placer.add_obstacle(o);
    }
    let slab_measure = slab.height()
        * match geometry.domain {
            Domain::TwoD => geometry.width,
            _ => geometry.cross_section(),
        };
    let measure = particle_measure(spec.domain, template);
    let power = if planar { 2 } else { 3 };
    let solid_goal = slab_solid_fraction(spec, template, geometry) * slab_measure;
    let remaining = match spec.n {
        ParticleCount::Count(n) => (n as usize).saturating_sub(pour.inserted),
        ParticleCount::Auto => usize::MAX,
    };
    let mut out = Vec::new();
    let mut solid = 0.0;
    while out.len() < remaining && solid < solid_goal {
        let draw = match pour.pending.take() {
            Some(d) => InitialDraw {
                scale: d.scale,
                orientation: d.orientation,
                velocity: d.velocity,
            },
            None => draw_particle(draws, p, planar),
        };
        let wanted = ToPlace {
            scale: draw.scale,
            orientation: draw.orientation,
        };
        match placer.place(&wanted, placement) {
            Some(placed) => {
                solid += measure * draw.scale.powi(power);
                let mut velocity = draw.velocity;
                if let Some(v) = spec.drop_speed() {
                    let fall = placed.position.y - slab.bottom + SLAB_GAP * template.diameter;
                    velocity.y -= throw_speed(v, fall, crate::run::spec::GRAVITY);
                }
                out.push((
                    placed.position,
                    InitialDraw {
                        orientation: placed.orientation,
                        velocity,
                        ..draw
                    },
                ));
            }
            None => {
                pour.pending = Some(PendingDraw {
                    scale: draw.scale,
                    orientation: draw.orientation,
                    velocity: draw.velocity,
                });
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slab_keeps_the_fall_within_the_design_speed() {
        let g = crate::run::spec::GRAVITY;
        for length in [0.006, 0.02, 0.06] {
            let fall = largest_fall(length, 0.005, g);
            let v = impact_speed(fall, g);
            // Whenever the budget holds a slab of two lengths, the design
            // speed bounds the impact speed.
            if slab_height(length, 0.005, g) > 2.0 * length {
                assert!((v - DESIGN_IMPACT_SPEED).abs() < 1e-9, "{length}: {v}");
            }
            assert!(v <= 3.0, "{length}: {v}");
        }
    }

    #[test]
    fn a_thrown_particle_reaches_the_bed_at_the_drop_speed() {
        let g = crate::run::spec::GRAVITY;
        for (v, fall) in [(4.0, 0.1), (6.0, 0.3), (2.0, 0.05)] {
            let v0 = throw_speed(v, fall, g);
            // Free fall: v² = v₀² + 2 g h.
            let arrival = (v0 * v0 + 2.0 * g * fall).sqrt();
            assert!((arrival - v).abs() < 1e-12, "{v} {fall}: {arrival}");
        }
        // A fall that alone is faster than the drop speed adds nothing.
        assert_eq!(throw_speed(1.0, 1.0, g), 0.0);
    }
}
