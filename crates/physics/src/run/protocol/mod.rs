//! The protocol of docs/spec.md §5 on top of the simulator: fill (a single
//! lattice, or poured in batches), settle under gravity, compress with the
//! top wall to the target force, then measure: at that first instant, after
//! a hold, or once a force-controlled top wall has let the packing come to
//! rest under the load. Resumable from a checkpoint at any step.

use std::sync::Arc;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::domain::{BOTTOM, DomainGeometry, InitialDraw, TOP, auto_particle_count, draw_particle};
use super::pour::{PourState, Slab, pour_batch};
use super::spec::{
    Compression, Fill, GRAVITY, Measure, ParticleCount, REST_KINETIC_ENERGY, REST_UNBALANCED_FORCE,
    RunSpec, SettleRule, WALL_OVERLAP_SLOW, WALL_OVERLAP_STOP,
};
use crate::dem::scene::{Bounds, ParticleInit, Settings, SimError, Simulation};
use crate::dem::shape::ShapeTemplate;
use crate::dem::walls::Wall;

mod compression;
mod fill;
mod settle;
mod state;

pub use state::{ImpactState, MeasureState, Phase, ProtocolState, RunCheckpoint, SpecRefused};

/// Steps between two checks of the settling rules.
const SETTLE_CHECK_INTERVAL: u64 = 1000;

/// `n = "auto"` with the drop or pour fill: fill until the bed's surface
/// is this much above twice the width, relative to twice the width: the
/// compression and the relaxation under the load shorten the bed, and the
/// paper's rule asks for at least twice the width after them.
const HEIGHT_MARGIN: f64 = 0.08;

/// The paper's height rule: compressed packing at least this many widths
/// high (Sec. II B).
pub const HEIGHT_RULE: f64 = 2.0;

/// Steps between two checks of the equilibrium criteria.
const EQUILIBRIUM_CHECK_INTERVAL: u64 = 100;

/// Servo of the equilibrium measurement: the top wall moves at
/// `SERVO_GAIN · (F_target − F_top)/F_target` times the compression speed,
/// at most `SERVO_LIMIT` times it. The force error relaxes with the time
/// constant `F_target / (k · SERVO_GAIN · v)` for a top-wall stiffness `k`:
/// 2 ms for 1e6 N/m (some 20 contacts) at 500 N and 0.25 m/s, still 20
/// collision times; 0.2 s for a soft, rearranging 1e4 N/m. A gain of 0.1
/// (until December 2026) made that 2 s, longer than the 0.5 s cap: the
/// paper-width 2D run at Ψ = 0.754 ended cap-reached 2.4 % below the
/// target, and reaches equilibrium in 0.12 s with 1.0 (docs/physics.md).
const SERVO_GAIN: f64 = 1.0;
const SERVO_LIMIT: f64 = 0.1;

/// Equilibrium: the unbalanced-force ratio must fall below this value
/// (Yade's static criterion) …
pub const EQUILIBRIUM_UNBALANCED_FORCE: f64 = 0.01;
/// … the top force lie within this fraction of the target …
pub const EQUILIBRIUM_FORCE_TOLERANCE: f64 = 0.01;
/// … and the packing's vertical forces balance, `|F_bottom − F_top − Σ m g|`
/// within this fraction of `F_bottom`: the unbalanced-force ratio bounds
/// the mean net force per particle, not their sum, and a 40-cross packing
/// passed it at 0.004 with its walls 2.5 % out of balance.
pub const EQUILIBRIUM_BALANCE_TOLERANCE: f64 = 0.01;

/// `compression = "limited"`: a top wall that has moved at less than
/// `WALL_CREEP` times the compression speed for `WALL_STALL_TIME` [s] has
/// stalled (its speed tends to 0 as the overlap tends to the stop), and the
/// run ends with an error that says why.
const WALL_CREEP: f64 = 0.01;
const WALL_STALL_TIME: f64 = 0.5;

/// Gap between the highest particle and the top wall when compression
/// starts, in element diameters.
const TOP_WALL_GAP: f64 = 0.1;

/// One run of the protocol.
pub struct PackingRun {
    pub spec: RunSpec,
    pub geometry: DomainGeometry,
    pub template: Arc<ShapeTemplate>,
    pub sim: Simulation,
    pub state: ProtocolState,
    /// Initial lattice height h [m] (`None` for the pour).
    pub lattice_height: Option<f64>,
    /// The time step [s], `auto` resolved.
    pub dt: f64,
    /// The draws of docs/spec.md §5.1 (size, orientation, velocity), in particle
    /// order, and the pour's placements: two streams of the seed.
    pub(super) draws: ChaCha8Rng,
    pub(super) placement: ChaCha8Rng,
}

impl PackingRun {
    /// Validate the spec and build the filled domain (the lattice, or the
    /// pour's first batch).
    pub fn new(spec: &RunSpec, threads: usize) -> Result<Self, SpecRefused> {
        let problems = spec.problems();
        if !problems.is_empty() {
            return Err(SpecRefused(problems));
        }
        let template = Arc::new(spec.template().map_err(|e| SpecRefused(vec![e]))?);
        let geometry = DomainGeometry::of(spec, &template);
        let dt = spec.time_step();
        let planar = spec.domain.is_planar();
        let mut draws = ChaCha8Rng::seed_from_u64(spec.seed);
        let mut placement = ChaCha8Rng::seed_from_u64(spec.seed);
        placement.set_stream(1);
        let init = |position, draw: InitialDraw| ParticleInit {
            template: template.clone(),
            scale: draw.scale,
            position,
            orientation: draw.orientation,
            velocity: draw.velocity,
            angular_velocity: Vector3::zeros(),
            fixed: false,
        };
        let (particles, fill_height, lattice_height, pour) = match spec.fill {
            Fill::Lattice => {
                let n = match spec.n {
                    ParticleCount::Count(n) => n,
                    ParticleCount::Auto => auto_particle_count(spec, &template, &geometry),
                } as usize;
                let (sites, h) = geometry.lattice(n);
                let particles: Vec<_> = sites
                    .into_iter()
                    .map(|site| {
                        init(
                            site,
                            draw_particle(&mut draws, spec.polydispersity(), planar),
                        )
                    })
                    .collect();
                (particles, h, Some(h), None)
            }
            Fill::Pour | Fill::Drop => {
                let slab = Slab::above(
                    0.0,
                    largest_length(spec, &template),
                    template.diameter,
                    GRAVITY,
                );
                let walls = geometry.walls(slab.top);
                let mut pour = PourState {
                    inserted: 0,
                    first_batch: 0,
                    batch_start: 0,
                    batch_step: 0,
                    batches: 0,
                    pending: None,
                    draws_word_pos: 0,
                    placement_word_pos: 0,
                    slab_top: slab.top,
                    height_target: match spec.n {
                        ParticleCount::Auto => {
                            Some(HEIGHT_RULE * geometry.width * (1.0 + HEIGHT_MARGIN))
                        }
                        ParticleCount::Count(_) => None,
                    },
                    frozen: Vec::new(),
                    top_ups: 0,
                };
                let batch = pour_batch(
                    spec,
                    &template,
                    &geometry,
                    &walls,
                    slab,
                    &[],
                    &mut pour,
                    &mut draws,
                    &mut placement,
                );
                let particles: Vec<_> = batch
                    .into_iter()
                    .map(|(position, draw)| init(position, draw))
                    .collect();
                pour.inserted = particles.len();
                pour.first_batch = particles.len();
                pour.batches = 1;
                (particles, slab.top, None, Some(pour))
            }
        };
        let walls = geometry.walls(fill_height);
        let settings = Settings {
            material: spec.material,
            gravity: Vector3::new(0.0, -GRAVITY, 0.0),
            dt,
            planar,
            bounds: Some(bounds(&geometry, fill_height)),
            walls,
            skin: None,
            skin_lookahead_steps: None,
            threads,
        };
        let n = particles.len();
        let mut sim = Simulation::new(settings, particles).map_err(|e| SpecRefused(e.0))?;
        // A packing run's step is hundreds of microseconds: the stage
        // timers' clock reads cost well under 0.1 % of it.
        sim.enable_stage_timers();
        let (phase, settle_steps) = match pour {
            Some(_) => (Phase::Fill, u64::MAX),
            None => (Phase::Settle, paper_settle_steps(fill_height, dt)),
        };
        let state = ProtocolState {
            phase,
            settle_steps,
            settle_start: 0,
            compress_start: None,
            wall_slowed_steps: 0,
            wall_stopped_since: None,
            target_reached: None,
            last_check: None,
            settled_early: false,
            pour,
            impact: ImpactState {
                untouched: (0..n as u32).collect(),
                max_speed: 0.0,
            },
            fill_height,
            equilibrium_cap_step: None,
            measure_state: None,
            unbalanced_force_ratio: None,
            particle_steps: 0,
        };
        Ok(PackingRun {
            spec: spec.clone(),
            geometry,
            template,
            sim,
            state,
            lattice_height,
            dt,
            draws,
            placement,
        })
    }

    /// What the run will do, for its first log line: N, dt, the fill.
    pub fn describe(&self) -> String {
        let width = self.geometry.width;
        let n = match (&self.state.pour, self.spec.n) {
            (Some(pour), ParticleCount::Auto) => format!(
                "N = auto (fill until the bed's surface is {:.3} m = {:.2} widths high)",
                pour.height_target.unwrap_or(f64::NAN),
                pour.height_target.unwrap_or(f64::NAN) / width
            ),
            _ => format!(
                "N = {}",
                match self.spec.n {
                    ParticleCount::Count(n) => n as usize,
                    ParticleCount::Auto => self.sim.len(),
                }
            ),
        };
        let fill = match self.lattice_height {
            Some(h) => format!(
                "lattice {h:.3} m high (a fall from the top reaches {:.1} m/s)",
                (2.0 * GRAVITY * h).sqrt()
            ),
            None => {
                let length = largest_length(&self.spec, &self.template);
                let fall = super::pour::largest_fall(length, self.template.diameter, GRAVITY);
                let slab = super::pour::slab_height(length, self.template.diameter, GRAVITY);
                match self.spec.drop_speed() {
                    Some(v) => format!(
                        "drop in slabs of {slab:.3} m, each particle thrown down to reach the bed at {v:.1} m/s"
                    ),
                    None => format!(
                        "pour in slabs of {slab:.3} m (largest fall {fall:.3} m, {:.1} m/s)",
                        super::pour::impact_speed(fall, GRAVITY)
                    ),
                }
            }
        };
        let approach = match self.spec.compression {
            Compression::Limited => format!(
                "top wall at {} m/s (slower while a contact overlaps more than {WALL_OVERLAP_SLOW} d)",
                self.spec.compression_speed
            ),
            Compression::Constant => format!("top wall at {} m/s", self.spec.compression_speed),
        };
        format!(
            "{} Ψ = {} seed {}: {n}, dt = {:.3e} s, {fill}, {approach}, width {width:.3} m",
            self.spec.domain, self.spec.psi, self.spec.seed, self.dt
        )
    }

    /// Rebuild the run from its spec and continue from a checkpoint.
    pub fn resume(
        spec: &RunSpec,
        checkpoint: RunCheckpoint,
        threads: usize,
    ) -> Result<Self, SpecRefused> {
        let mut run = PackingRun::new(spec, threads)?;
        if let Some(pour) = &checkpoint.protocol.pour {
            // The particles poured after the first batch: the same draws in
            // the same order, wherever the checkpoint has them.
            let saved = &checkpoint.simulation.bodies;
            if pour.inserted > saved.len() || pour.first_batch != run.sim.len() {
                return Err(SpecRefused(vec![format!(
                    "checkpoint of {} poured particles ({} in the first batch) does not match this spec's first batch of {}",
                    pour.inserted,
                    pour.first_batch,
                    run.sim.len()
                )]));
            }
            let mut draws = ChaCha8Rng::seed_from_u64(spec.seed);
            let planar = spec.domain.is_planar();
            let p = spec.polydispersity();
            let rest: Vec<ParticleInit> = (0..pour.inserted)
                .map(|k| (k, draw_particle(&mut draws, p, planar)))
                .skip(pour.first_batch)
                .map(|(k, draw)| ParticleInit {
                    template: run.template.clone(),
                    scale: draw.scale,
                    position: saved[k].position,
                    orientation: draw.orientation,
                    velocity: Vector3::zeros(),
                    angular_velocity: Vector3::zeros(),
                    fixed: false,
                })
                .collect();
            run.sim.add_particles(&rest).map_err(|e| SpecRefused(e.0))?;
            run.sim.set_fixed(&pour.frozen, true);
            run.draws.set_word_pos(pour.draws_word_pos);
            run.placement.set_word_pos(pour.placement_word_pos);
            run.sim.settings.bounds = Some(bounds(&run.geometry, pour.slab_top));
        }
        run.sim
            .restore(checkpoint.simulation)
            .map_err(|e| SpecRefused(e.0))?;
        run.state = checkpoint.protocol;
        if run.state.phase != Phase::Fill {
            run.sim.settings.skin = None;
        }
        Ok(run)
    }

    /// The checkpoint of the current state.
    pub fn checkpoint(&self, wall_time_s: f64) -> RunCheckpoint {
        let mut protocol = self.state.clone();
        if let Some(pour) = &mut protocol.pour {
            pour.draws_word_pos = self.draws.get_word_pos();
            pour.placement_word_pos = self.placement.get_word_pos();
        }
        RunCheckpoint {
            protocol,
            simulation: self.sim.dynamic_state(),
            wall_time_s,
        }
    }

    /// Advance at most `max_steps` steps, stopping early when the run is
    /// done. Returns the phase reached.
    pub fn advance(&mut self, max_steps: u64) -> Result<Phase, SimError> {
        self.sim.pool().install(|| {
            for _ in 0..max_steps {
                if self.state.phase == Phase::Done {
                    break;
                }
                self.sim.step()?;
                self.state.particle_steps += self.free_particles() as u64;
                self.after_step()?;
            }
            Ok(self.state.phase)
        })
    }

    /// Run to the end.
    pub fn run_to_end(&mut self) -> Result<(), SimError> {
        while self.advance(10_000)? != Phase::Done {}
        Ok(())
    }

    fn after_step(&mut self) -> Result<(), SimError> {
        let step = self.sim.step;
        if matches!(self.state.phase, Phase::Fill | Phase::Settle) {
            self.track_impacts();
        }
        match self.state.phase {
            Phase::Fill => self.fill_step(step)?,
            Phase::Settle => {
                if (step >= self.state.settle_steps || self.settled_by_rule(step))
                    && !self.pour_more_if_short(step)?
                {
                    self.start_compression();
                }
            }
            Phase::Compress => {
                let speed = self.compression_wall_speed(step)?;
                self.set_top_wall_velocity(-speed);
                if self.top_wall_force() >= self.spec.target_force {
                    self.state.target_reached = Some(step);
                    self.set_top_wall_velocity(0.0);
                    self.state.phase = match self.spec.measure {
                        Measure::Equilibrium => {
                            let cap = (self.spec.equilibrium_cap / self.dt).ceil() as u64;
                            self.state.equilibrium_cap_step = Some(step + cap);
                            Phase::Equilibrate
                        }
                        Measure::FirstReach if self.hold_steps() > 0 => Phase::Hold,
                        Measure::FirstReach => self.finish(MeasureState::FirstReach),
                    };
                }
            }
            Phase::Equilibrate => self.servo(step)?,
            Phase::Hold => {
                if let Some(reached) = self.state.target_reached
                    && step >= reached + self.hold_steps()
                {
                    self.state.phase = self.finish(MeasureState::FirstReach);
                }
            }
            Phase::Done => {}
        }
        Ok(())
    }

    /// End the run in `how`: the wall stops, the unbalanced force is taken.
    fn finish(&mut self, how: MeasureState) -> Phase {
        self.set_top_wall_velocity(0.0);
        self.state.measure_state = Some(how);
        self.state.unbalanced_force_ratio = self.sim.unbalanced_force_ratio();
        Phase::Done
    }

    fn hold_steps(&self) -> u64 {
        (self.spec.hold_time / self.dt).round() as u64
    }

    /// Normal force the packing exerts on the top wall [N] (upwards).
    pub fn top_wall_force(&self) -> f64 {
        self.sim.wall_forces()[TOP].y
    }

    /// Normal force on the bottom wall [N] (downwards, positive).
    pub fn bottom_wall_force(&self) -> f64 {
        -self.sim.wall_forces()[BOTTOM].y
    }

    /// Height of the top wall above the bottom [m].
    pub fn top_wall_height(&self) -> f64 {
        match &self.sim.settings.walls[TOP] {
            Wall::Plane { point, .. } => point.y,
            Wall::Cylinder { .. } => f64::NAN,
        }
    }

    /// Particles not held fixed.
    pub fn free_particles(&self) -> usize {
        self.sim.len() - self.state.pour.as_ref().map_or(0, |p| p.frozen.len())
    }

    /// Downward speed of the top wall [m/s].
    pub fn top_wall_speed(&self) -> f64 {
        match &self.sim.settings.walls[TOP] {
            Wall::Plane { velocity, .. } => -velocity.y,
            Wall::Cylinder { .. } => f64::NAN,
        }
    }

    /// Total weight of the particles [N].
    pub fn weight(&self) -> f64 {
        self.sim.properties.iter().map(|p| p.mass * GRAVITY).sum()
    }

    /// Fraction of the run done, for progress displays: the fill by
    /// particles or bed height, settling by steps up to the paper's time,
    /// compression by the top-wall force, the equilibrium by its cap, the
    /// hold by steps.
    pub fn progress(&self) -> f64 {
        let step = self.sim.step as f64;
        let fraction = match self.state.phase {
            Phase::Fill => match (&self.state.pour, self.spec.n) {
                (Some(pour), ParticleCount::Count(n)) => pour.inserted as f64 / n.max(1) as f64,
                (Some(pour), ParticleCount::Auto) => {
                    self.bed_top_estimate() / pour.height_target.unwrap_or(1.0)
                }
                (None, _) => 1.0,
            },
            Phase::Settle => {
                let start = self.state.settle_start as f64;
                (step - start) / (self.state.settle_steps as f64 - start).max(1.0)
            }
            Phase::Compress => self.top_wall_force() / self.spec.target_force,
            Phase::Equilibrate => {
                let reached = self.state.target_reached.unwrap_or(0) as f64;
                let cap = self.state.equilibrium_cap_step.unwrap_or(0) as f64;
                (step - reached) / (cap - reached).max(1.0)
            }
            Phase::Hold => {
                let reached = self.state.target_reached.unwrap_or(0) as f64;
                (step - reached) / self.hold_steps().max(1) as f64
            }
            Phase::Done => 1.0,
        };
        fraction.clamp(0.0, 1.0)
    }
}

/// `3 sqrt(2h/g)` in steps of `dt` (the paper's settling time, Sec. II B).
pub(super) fn paper_settle_steps(h: f64, dt: f64) -> u64 {
    (3.0 * (2.0 * h / GRAVITY).sqrt() / dt).ceil() as u64
}

/// Tip-to-tip length of the largest particle, `(1 + p) L` [m].
pub(super) fn largest_length(spec: &RunSpec, t: &ShapeTemplate) -> f64 {
    (1.0 + spec.polydispersity()) * t.length()
}

/// Region particle centres must stay in: the domain, with a margin of one
/// particle length above the initial lattice.
pub(super) fn bounds(g: &DomainGeometry, h: f64) -> Bounds {
    let top = h + g.length;
    if g.domain == super::spec::Domain::ThreeD {
        let half = 0.5 * g.width;
        return Bounds {
            min: Vector3::new(-half, 0.0, -half),
            max: Vector3::new(half, top, half),
        };
    }
    Bounds {
        min: Vector3::zeros(),
        max: Vector3::new(g.width, top, g.thickness.unwrap_or(0.0)),
    }
}
