//! The pour fill's side of the protocol (docs/physics.md, "Pour fill"):
//! when the latest batch has landed, the next batch or the end of the fill,
//! and the largest speed of particles at their first contact. The batches
//! themselves are built by [`super::pour`].

use nalgebra::Vector3;

use super::domain::TOP;
use super::pour::{Obstacle, Slab, pour_batch};
use super::protocol::{PackingRun, Phase, bounds, largest_length, paper_settle_steps};
use super::spec::{GRAVITY, ParticleCount};
use crate::dem::material::Material;
use crate::dem::scene::{ParticleInit, SimError};
use crate::dem::walls::Wall;

/// Steps between two looks at whether the latest poured batch has landed.
const FILL_CHECK_INTERVAL: u64 = 50;

/// A poured batch has landed when each of its particles has touched
/// something and none moves faster than this [m/s].
const LANDED_SPEED: f64 = 1.0;

/// The next batch comes at the latest this long after the previous one [s].
const BATCH_TIMEOUT: f64 = 1.0;

/// A particle below the freeze depth is held fixed only if it moves slower
/// than this [m/s] (a tenth of the landing speed: deep in a bed that new
/// batches land on, particles creep at millimetres per second).
const FREEZE_SPEED: f64 = 0.1;

/// Verlet skin of the fill, in element diameters (the simulation's default,
/// d/10, serves the dense phases after it). Falling batches are the fastest
/// particles of a run (up to 3 m/s, some 0.05 mm per step), so with d/10 the
/// neighbour list was rebuilt every few steps and the rebuilds took 45 % of
/// a pour's stepping time; a wider skin rebuilds less often for more
/// candidate pairs. Measured on a 2,000-star pseudo-2D pour (docs/performance.md,
/// "The fill's skin"): d/10, d/4 and 0.4 d took 153–158, 133 and 142 s.
/// Results do not depend on the skin (tests/physics_determinism.rs).
const FILL_SKIN_OVER_D: f64 = 0.25;

/// The fill's Verlet skin [m].
pub(super) fn fill_skin(material: &Material) -> f64 {
    FILL_SKIN_OVER_D * material.diameter
}

impl PackingRun {
    /// One step of the fill: every `FILL_CHECK_INTERVAL` steps, the next
    /// batch (or the end of the fill) once the latest batch has landed.
    pub(super) fn fill_step(&mut self, step: u64) -> Result<(), SimError> {
        if step % FILL_CHECK_INTERVAL == 0 && self.batch_landed(step) {
            self.next_batch_or_settle(step)?;
        }
        Ok(())
    }

    /// Record the speed of every particle at its first contact.
    pub(super) fn track_impacts(&mut self) {
        let sim = &self.sim;
        let impact = &mut self.state.impact;
        impact.untouched.retain(|&p| {
            let p = p as usize;
            if sim.in_contact(p) {
                impact.max_speed = impact.max_speed.max(sim.bodies[p].velocity.norm());
                false
            } else {
                true
            }
        });
    }

    /// Whether the latest batch has landed (or waited long enough).
    fn batch_landed(&self, step: u64) -> bool {
        let Some(pour) = &self.state.pour else {
            return false;
        };
        let timed_out = (step - pour.batch_step) as f64 * self.dt >= BATCH_TIMEOUT;
        let start = pour.batch_start as u32;
        let all_touched = self
            .state
            .impact
            .untouched
            .last()
            .is_none_or(|&p| p < start);
        let slow = self.sim.bodies[pour.batch_start..]
            .iter()
            .all(|b| b.velocity.norm() < LANDED_SPEED);
        timed_out || (all_touched && slow)
    }

    /// Highest point of any particle [m].
    pub(super) fn bed_top(&self) -> f64 {
        (0..self.sim.len())
            .flat_map(|p| {
                self.sim
                    .particle_elements(p)
                    .map(|([a, b], r)| a.y.max(b.y) + r)
                    .collect::<Vec<_>>()
            })
            .fold(0.0, f64::max)
    }

    /// Pour the next batch, or end the fill and start settling.
    fn next_batch_or_settle(&mut self, step: u64) -> Result<(), SimError> {
        let bed_top = self.bed_top();
        let Some(pour) = self.state.pour.as_mut() else {
            return Ok(());
        };
        let done = match (self.spec.n, pour.height_target) {
            (ParticleCount::Count(n), _) => pour.inserted as u64 >= n,
            (ParticleCount::Auto, Some(target)) => bed_top >= target,
            (ParticleCount::Auto, None) => true,
        };
        if done {
            let frozen = std::mem::take(&mut pour.frozen);
            self.sim.set_fixed(&frozen, false);
            self.sim.settings.skin = None;
            self.state.phase = Phase::Settle;
            self.state.settle_start = step;
            self.state.settle_steps = step + paper_settle_steps(pour.slab_top, self.dt);
            self.state.last_check = None;
            return Ok(());
        }
        let slab = Slab::above(
            bed_top,
            largest_length(&self.spec, &self.template),
            self.template.diameter,
            GRAVITY,
        );
        // The top wall moves above the slab, and the bounds with it.
        if let Wall::Plane { point, .. } = &mut self.sim.settings.walls[TOP] {
            point.y = point.y.max(slab.top);
        }
        pour.slab_top = pour.slab_top.max(slab.top);
        self.state.fill_height = pour.slab_top;
        self.sim.settings.bounds = Some(bounds(&self.geometry, pour.slab_top));
        let obstacles: Vec<Obstacle> = (0..self.sim.len())
            .map(|p| Obstacle {
                centre: self.sim.bodies[p].position,
                reach: self.sim.properties[p].bounding_radius,
                segments: self.sim.particle_elements(p).collect(),
            })
            .collect();
        let batch = pour_batch(
            &self.spec,
            &self.template,
            &self.geometry,
            &self.sim.settings.walls,
            slab,
            &obstacles,
            pour,
            &mut self.draws,
            &mut self.placement,
        );
        let particles: Vec<ParticleInit> = batch
            .into_iter()
            .map(|(position, draw)| ParticleInit {
                template: self.template.clone(),
                scale: draw.scale,
                position,
                orientation: draw.orientation,
                velocity: draw.velocity,
                angular_velocity: Vector3::zeros(),
                fixed: false,
            })
            .collect();
        if particles.is_empty() {
            return Err(SimError::Protocol(format!(
                "the pour cannot place particle {} anywhere in the slab {:.4}–{:.4} m (a domain too narrow for its largest particles?)",
                self.sim.len(),
                slab.bottom,
                slab.top
            )));
        }
        tracing::debug!(
            "pour batch {}: {} particles at t = {:.4} s into {:.4}–{:.4} m (bed top {bed_top:.4} m)",
            pour.batches + 1,
            particles.len(),
            self.sim.time,
            slab.bottom,
            slab.top
        );
        let first = self.sim.len();
        let freeze = self.deep_and_at_rest(bed_top);
        self.sim.set_fixed(&freeze, true);
        let Some(pour) = self.state.pour.as_mut() else {
            return Ok(());
        };
        pour.frozen.extend(freeze);
        self.sim
            .add_particles(&particles)
            .map_err(|e| SimError::Protocol(e.to_string()))?;
        pour.batch_start = first;
        pour.batch_step = step;
        pour.batches += 1;
        pour.inserted = self.sim.len();
        self.state
            .impact
            .untouched
            .extend(first as u32..self.sim.len() as u32);
        Ok(())
    }

    /// Free particles whose highest point lies more than
    /// `freeze_depth · (1 + p) L` below the bed top and that move slower
    /// than `FREEZE_SPEED`, ascending: they are held fixed while the next
    /// batch lands (docs/physics.md, "Freezing the deep bed").
    fn deep_and_at_rest(&self, bed_top: f64) -> Vec<u32> {
        let depth = self.spec.freeze_depth * largest_length(&self.spec, &self.template);
        if depth <= 0.0 {
            return Vec::new();
        }
        let line = bed_top - depth;
        (0..self.sim.len())
            .filter(|&p| {
                let (b, props) = (&self.sim.bodies[p], &self.sim.properties[p]);
                !props.fixed
                    && b.position.y + props.bounding_radius < line
                    && b.velocity.norm() < FREEZE_SPEED
            })
            .map(|p| p as u32)
            .collect()
    }

    /// The bed top as the highest slab bottom so far (cheap, for progress).
    pub(super) fn bed_top_estimate(&self) -> f64 {
        self.state.pour.as_ref().map_or(0.0, |p| {
            p.slab_top
                - super::pour::slab_height(
                    largest_length(&self.spec, &self.template),
                    self.template.diameter,
                    GRAVITY,
                )
        })
    }
}
