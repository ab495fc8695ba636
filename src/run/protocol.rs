//! The protocol of SPEC §5 on top of the simulator: fill, settle under
//! gravity, compress with the top wall to the target force, optionally
//! hold; resumable from a checkpoint at any step.

use std::sync::Arc;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::domain::{BOTTOM, DomainGeometry, TOP, auto_particle_count, draw_particle};
use super::spec::{ParticleCount, RunSpec, SettleRule};
use crate::dem::scene::{Bounds, DynamicState, ParticleInit, Settings, SimError, Simulation};
use crate::dem::shape::ShapeTemplate;
use crate::dem::walls::Wall;

/// Steps between two early-stop checks of the mean displacement.
const SETTLE_CHECK_INTERVAL: u64 = 1000;

/// Gap between the highest particle and the top wall when compression
/// starts, in element diameters.
const TOP_WALL_GAP: f64 = 0.1;

/// Phase of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    Settle,
    Compress,
    Hold,
    Done,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Settle => "settle",
            Phase::Compress => "compress",
            Phase::Hold => "hold",
            Phase::Done => "done",
        }
    }
}

/// Where the protocol stands: everything besides the simulator state that
/// a resumed run needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProtocolState {
    pub phase: Phase,
    /// Length of the paper's settling time in steps.
    pub settle_steps: u64,
    /// Step at which settling ended (compression started).
    pub compress_start: Option<u64>,
    /// Step at which the top wall reached the target force.
    pub target_reached: Option<u64>,
    /// Early stop: positions at the last check, and that check's step.
    pub last_check: Option<(u64, Vec<Vector3<f64>>)>,
    /// Whether settling ended by the early-stop rule.
    pub settled_early: bool,
}

/// A checkpoint of a run: the protocol and the simulator state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunCheckpoint {
    pub protocol: ProtocolState,
    pub simulation: DynamicState,
    /// Wall time spent before this checkpoint, over all attempts [s].
    pub wall_time_s: f64,
}

/// Why a run cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("run spec refused: {}", .0.join("; "))]
pub struct SpecRefused(pub Vec<String>);

/// One run of the protocol.
pub struct PackingRun {
    pub spec: RunSpec,
    pub geometry: DomainGeometry,
    pub template: Arc<ShapeTemplate>,
    pub sim: Simulation,
    pub state: ProtocolState,
    /// Initial lattice height h [m].
    pub lattice_height: f64,
}

impl PackingRun {
    /// Validate the spec and build the filled domain.
    pub fn new(spec: &RunSpec, threads: usize) -> Result<Self, SpecRefused> {
        let problems = spec.problems();
        if !problems.is_empty() {
            return Err(SpecRefused(problems));
        }
        let template = Arc::new(spec.template().map_err(|e| SpecRefused(vec![e]))?);
        let geometry = DomainGeometry::of(spec, &template);
        let n = match spec.n {
            ParticleCount::Count(n) => n,
            ParticleCount::Auto => auto_particle_count(spec, &template, &geometry),
        } as usize;
        let (sites, h) = geometry.lattice(n);
        let planar = spec.domain.is_planar();
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        let particles = sites
            .into_iter()
            .map(|position| {
                let draw = draw_particle(&mut rng, spec.polydispersity(), planar);
                ParticleInit {
                    template: template.clone(),
                    scale: draw.scale,
                    position,
                    orientation: draw.orientation,
                    velocity: draw.velocity,
                    angular_velocity: Vector3::zeros(),
                    fixed: false,
                }
            })
            .collect();
        let walls = geometry.walls(h);
        let settings = Settings {
            material: spec.material,
            gravity: Vector3::new(0.0, -9.81, 0.0),
            dt: spec.dt,
            planar,
            bounds: Some(bounds(&geometry, h)),
            walls,
            skin: None,
            threads,
        };
        let sim = Simulation::new(settings, particles).map_err(|e| SpecRefused(e.0))?;
        let settle_time = 3.0 * (2.0 * h / 9.81).sqrt();
        let state = ProtocolState {
            phase: Phase::Settle,
            settle_steps: (settle_time / spec.dt).ceil() as u64,
            compress_start: None,
            target_reached: None,
            last_check: None,
            settled_early: false,
        };
        Ok(PackingRun {
            spec: spec.clone(),
            geometry,
            template,
            sim,
            state,
            lattice_height: h,
        })
    }

    /// Rebuild the run from its spec and continue from a checkpoint.
    pub fn resume(
        spec: &RunSpec,
        checkpoint: RunCheckpoint,
        threads: usize,
    ) -> Result<Self, SpecRefused> {
        let mut run = PackingRun::new(spec, threads)?;
        run.sim
            .restore(checkpoint.simulation)
            .map_err(|e| SpecRefused(e.0))?;
        run.state = checkpoint.protocol;
        Ok(run)
    }

    /// The checkpoint of the current state.
    pub fn checkpoint(&self, wall_time_s: f64) -> RunCheckpoint {
        RunCheckpoint {
            protocol: self.state.clone(),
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
                self.after_step();
            }
            Ok(self.state.phase)
        })
    }

    /// Run to the end.
    pub fn run_to_end(&mut self) -> Result<(), SimError> {
        while self.advance(10_000)? != Phase::Done {}
        Ok(())
    }

    fn after_step(&mut self) {
        let step = self.sim.step;
        match self.state.phase {
            Phase::Settle => {
                if step >= self.state.settle_steps || self.settled_by_tolerance(step) {
                    self.start_compression();
                }
            }
            Phase::Compress => {
                if self.top_wall_force() >= self.spec.target_force {
                    self.state.target_reached = Some(step);
                    self.set_top_wall_velocity(0.0);
                    self.state.phase = if self.hold_steps() > 0 {
                        Phase::Hold
                    } else {
                        Phase::Done
                    };
                }
            }
            Phase::Hold => {
                if let Some(reached) = self.state.target_reached
                    && step >= reached + self.hold_steps()
                {
                    self.state.phase = Phase::Done;
                }
            }
            Phase::Done => {}
        }
    }

    fn hold_steps(&self) -> u64 {
        (self.spec.hold_time / self.spec.dt).round() as u64
    }

    /// Early stop (SPEC §5.2): the mean displacement per step over the last
    /// check interval is below the tolerance.
    fn settled_by_tolerance(&mut self, step: u64) -> bool {
        if self.spec.settle != SettleRule::EarlyStop || step % SETTLE_CHECK_INTERVAL != 0 {
            return false;
        }
        let now: Vec<Vector3<f64>> = self.sim.bodies.iter().map(|b| b.position).collect();
        let settled = self
            .state
            .last_check
            .as_ref()
            .is_some_and(|(then, before)| {
                let mean = now
                    .iter()
                    .zip(before)
                    .map(|(a, b)| (a - b).norm())
                    .sum::<f64>()
                    / now.len().max(1) as f64;
                mean / ((step - then) as f64) < self.spec.settle_tolerance
            });
        self.state.last_check = Some((step, now));
        if settled {
            self.state.settled_early = true;
        }
        settled
    }

    /// Put the top wall just above the highest particle and start it moving.
    fn start_compression(&mut self) {
        let top = (0..self.sim.len())
            .flat_map(|p| {
                self.sim
                    .particle_elements(p)
                    .map(|([a, b], r)| a.y.max(b.y) + r)
                    .collect::<Vec<_>>()
            })
            .fold(0.0, f64::max);
        let y = top + TOP_WALL_GAP * self.spec.material.diameter;
        if let Wall::Plane { point, .. } = &mut self.sim.settings.walls[TOP] {
            point.y = y;
        }
        self.set_top_wall_velocity(-self.spec.compression_speed);
        self.state.compress_start = Some(self.sim.step);
        self.state.last_check = None;
        self.state.phase = Phase::Compress;
    }

    fn set_top_wall_velocity(&mut self, vy: f64) {
        if let Wall::Plane { velocity, .. } = &mut self.sim.settings.walls[TOP] {
            *velocity = Vector3::new(0.0, vy, 0.0);
        }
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

    /// Fraction of the run done, for progress displays: settling by steps,
    /// compression by the top-wall force, hold by steps.
    pub fn progress(&self) -> f64 {
        let step = self.sim.step as f64;
        match self.state.phase {
            Phase::Settle => step / self.state.settle_steps.max(1) as f64,
            Phase::Compress => (self.top_wall_force() / self.spec.target_force).clamp(0.0, 1.0),
            Phase::Hold => {
                let reached = self.state.target_reached.unwrap_or(0) as f64;
                ((step - reached) / self.hold_steps().max(1) as f64).clamp(0.0, 1.0)
            }
            Phase::Done => 1.0,
        }
    }
}

/// Region particle centres must stay in: the domain, with a margin of one
/// particle length above the initial lattice.
fn bounds(g: &DomainGeometry, h: f64) -> Bounds {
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
