//! The pour fill's side of the protocol (docs/physics.md, "Pour fill"):
//! when the latest batch has landed, the next batch or the end of the fill,
//! and the largest speed of particles at their first contact. The batches
//! themselves are built by [`crate::run::pour`].

use nalgebra::Vector3;

use super::{HEIGHT_RULE, PackingRun, Phase, bounds, largest_length, paper_settle_steps};
use crate::dem::scene::{ParticleInit, SimError};
use crate::dem::walls::Wall;
use crate::run::domain::{DomainGeometry, TOP};
use crate::run::pour::{self, Obstacle, Slab, pour_batch};
use crate::run::spec::{Domain, GRAVITY, ParticleCount};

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

/// The settled bed must stand this fraction above the height rule's
/// `2 W` (the load then shortened 3D stars by 3.6 %, docs/physics.md,
/// "Height rule").
const SETTLED_MARGIN: f64 = 0.04;

/// The columns of a domain's cross-section over which the bed's surface is
/// taken: squares of side `side` [m] (intervals in 2D); in the cylinder,
/// those whose centre lies inside it.
struct Columns {
    side: f64,
    /// Lower corner of the grid (x, z) [m].
    origin: (f64, f64),
    /// Cells along x and z.
    cells: (usize, usize),
    /// Cell (i, k) → column number, `None` outside the domain.
    number: Vec<Option<usize>>,
    count: usize,
}

impl Columns {
    fn of(g: &DomainGeometry, side: f64) -> Columns {
        let along = |extent: f64| ((extent / side).ceil() as usize).max(1);
        let (origin, cells) = match (g.domain, g.thickness) {
            (Domain::TwoD, _) => ((0.0, 0.0), (along(g.width), 1)),
            (Domain::ThreeD, _) => {
                let r = 0.5 * g.width;
                ((-r, -r), (along(g.width), along(g.width)))
            }
            (_, t) => ((0.0, 0.0), (along(g.width), along(t.unwrap_or(side)))),
        };
        let mut number = Vec::with_capacity(cells.0 * cells.1);
        let mut count = 0;
        for k in 0..cells.1 {
            for i in 0..cells.0 {
                let inside = g.domain != Domain::ThreeD || {
                    let x = origin.0 + (i as f64 + 0.5) * side;
                    let z = origin.1 + (k as f64 + 0.5) * side;
                    x.hypot(z) <= 0.5 * g.width
                };
                number.push(inside.then(|| {
                    count += 1;
                    count - 1
                }));
            }
        }
        if count == 0 {
            // A cylinder narrower than one cell: one column, the whole disc.
            number.iter_mut().for_each(|n| *n = Some(0));
            count = 1;
        }
        Columns {
            side,
            origin,
            cells,
            number,
            count,
        }
    }

    fn count(&self) -> usize {
        self.count
    }

    /// The column of a point, `None` outside the columns.
    fn index(&self, p: &Vector3<f64>) -> Option<usize> {
        let cell = |x: f64, origin: f64, n: usize| {
            (((x - origin) / self.side).floor().max(0.0) as usize).min(n - 1)
        };
        let i = cell(p.x, self.origin.0, self.cells.0);
        let k = cell(p.z, self.origin.1, self.cells.1);
        self.number[k * self.cells.0 + i]
    }
}

/// Median of `values` (the mean of the middle two for an even count).
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => 0.0,
        _ if n % 2 == 1 => values[n / 2],
        _ => 0.5 * (values[n / 2 - 1] + values[n / 2]),
    }
}

impl PackingRun {
    /// One step of the fill: every `FILL_CHECK_INTERVAL` steps, the next
    /// batch (or the end of the fill) once the latest batch has landed.
    pub(super) fn fill_step(&mut self, step: u64) -> Result<(), SimError> {
        if step.is_multiple_of(FILL_CHECK_INTERVAL) && self.batch_landed(step) {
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
        let fallen = (step - pour.batch_step) as f64 * self.dt >= self.batch_fall_time();
        timed_out || (fallen && all_touched && slow)
    }

    /// Time a particle released at the top of a slab takes to fall to the
    /// lowest point of the bed below it [s]: `h = v₀ t + ½ g t²` for the
    /// largest fall `h` and the drop's throw speed `v₀` (0 for the pour).
    /// Before it, a batch has not landed even if all its particles touch
    /// and are slow: in a dense slab they touch each other in mid-air at
    /// the start of their fall (that ended pours after one batch).
    fn batch_fall_time(&self) -> f64 {
        let length = largest_length(&self.spec, &self.template);
        let fall = pour::largest_fall(length, self.template.diameter, GRAVITY);
        let v0 = self
            .spec
            .drop_speed()
            .map_or(0.0, |v| pour::throw_speed(v, fall, GRAVITY));
        ((v0 * v0 + 2.0 * GRAVITY * fall).sqrt() - v0) / GRAVITY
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

    /// Height of the bed's surface [m]: the median over columns of the
    /// cross-section (squares of one largest particle length) of the
    /// highest point of the particles whose centre lies in the column; an
    /// empty column counts 0. One standing or bouncing particle moves one
    /// column, not the median, so this is the measure the height rule
    /// tests (the highest point decided it until December 2026, and a
    /// bouncing particle ended a pour after one batch at half the height).
    pub(super) fn bed_surface(&self) -> f64 {
        let columns = Columns::of(&self.geometry, largest_length(&self.spec, &self.template));
        let mut heights = vec![0.0_f64; columns.count()];
        for p in 0..self.sim.len() {
            let Some(c) = columns.index(&self.sim.bodies[p].position) else {
                continue;
            };
            for ([a, b], r) in self.sim.particle_elements(p) {
                heights[c] = heights[c].max(a.y.max(b.y) + r);
            }
        }
        median(&mut heights)
    }

    /// The height rule after settling (`n = "auto"`, batched fills): the
    /// settled surface must lie [`SETTLED_MARGIN`] above the rule's height,
    /// so that the compressed packing, which the load shortens by a few per
    /// cent, still meets it. Below, the fill goes on: more batches, then
    /// settling again. Returns whether the fill was resumed.
    pub(super) fn pour_more_if_short(&mut self, step: u64) -> Result<bool, SimError> {
        let rule = HEIGHT_RULE * self.geometry.width * (1.0 + SETTLED_MARGIN);
        let short = self.spec.n == ParticleCount::Auto
            && self.state.pour.is_some()
            && self.bed_surface() < rule;
        if !short {
            return Ok(false);
        }
        tracing::info!(
            "the settled bed's surface is {:.4} m, below {rule:.4} m ({} widths with the margin): pouring more",
            self.bed_surface(),
            HEIGHT_RULE * (1.0 + SETTLED_MARGIN)
        );
        if let Some(pour) = self.state.pour.as_mut() {
            pour.top_ups += 1;
        }
        self.state.phase = Phase::Fill;
        self.pour_next_batch(step)?;
        Ok(true)
    }

    /// Pour the next batch, or end the fill and start settling.
    fn next_batch_or_settle(&mut self, step: u64) -> Result<(), SimError> {
        let surface = self.bed_surface();
        let Some(pour) = self.state.pour.as_mut() else {
            return Ok(());
        };
        let done = match (self.spec.n, pour.height_target) {
            (ParticleCount::Count(n), _) => pour.inserted as u64 >= n,
            (ParticleCount::Auto, Some(target)) => surface >= target,
            (ParticleCount::Auto, None) => true,
        };
        if done {
            let frozen = std::mem::take(&mut pour.frozen);
            self.sim.set_fixed(&frozen, false);
            self.state.phase = Phase::Settle;
            self.state.settle_start = step;
            self.state.settle_steps = step + paper_settle_steps(pour.slab_top, self.dt);
            self.state.last_check = None;
            return Ok(());
        }
        self.pour_next_batch(step)
    }

    /// Insert the next batch in the slab above the bed's highest point.
    fn pour_next_batch(&mut self, step: u64) -> Result<(), SimError> {
        let bed_top = self.bed_top();
        let Some(pour) = self.state.pour.as_mut() else {
            return Ok(());
        };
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
        let depth = self.spec.freeze_depth() * largest_length(&self.spec, &self.template);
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
                - pour::slab_height(
                    largest_length(&self.spec, &self.template),
                    self.template.diameter,
                    GRAVITY,
                )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::spec::RunSpec;

    fn geometry(domain: Domain, w: f64) -> DomainGeometry {
        let mut spec = RunSpec::paper(domain, 0.702, 1);
        spec.width_over_length = Some(w);
        let t = spec.template().unwrap();
        DomainGeometry::of(&spec, &t)
    }

    #[test]
    fn one_tall_column_does_not_move_the_median_surface() {
        // Nine columns at 1.0 m and one particle standing at 5 m: the median
        // is 1.0 (the highest point would say 5).
        let mut heights = vec![1.0; 9];
        heights.push(5.0);
        assert_eq!(median(&mut heights), 1.0);
        assert_eq!(median(&mut [3.0, 1.0]), 2.0);
        assert_eq!(median(&mut []), 0.0);
    }

    #[test]
    fn columns_tile_each_cross_section_once() {
        // 2D box 6 L wide in columns of one L: 6 columns along x.
        let g = geometry(Domain::TwoD, 6.0);
        let c = Columns::of(&g, g.length);
        assert_eq!(c.count(), 6);
        let x = |x: f64| Vector3::new(x, 0.3, 0.0);
        assert_eq!(c.index(&x(0.5 * g.length)), Some(0));
        assert_eq!(c.index(&x(5.5 * g.length)), Some(5));
        // Just outside the walls counts in the outermost column.
        assert_eq!(c.index(&x(-1e-9)), Some(0));
        assert_eq!(c.index(&x(g.width + 1e-9)), Some(5));
        // Cylinder 6 L across in squares of one L: the 32 of the 6 × 6
        // grid whose centre lies in the disc (radius 3: a corner square's
        // centre is at √(2.5² + 2.5²) = 3.54, its neighbours' at
        // √(2.5² + 1.5²) = 2.92).
        let g = geometry(Domain::ThreeD, 6.0);
        let c = Columns::of(&g, g.length);
        assert_eq!(c.count(), 32);
        assert!(c.index(&Vector3::new(0.0, 0.1, 0.0)).is_some());
        let corner = 0.5 * g.width * 0.99;
        assert_eq!(c.index(&Vector3::new(corner, 0.1, corner)), None);
        // Pseudo-2D T = 2L in squares of (1 + p) L: two rows across T.
        let g = geometry(Domain::Pseudo2dT2, 6.0);
        let side = g.thickness.unwrap() / 2.0;
        let c = Columns::of(&g, side);
        assert_eq!(c.count(), 2 * (g.width / side).ceil() as usize);
    }
}
