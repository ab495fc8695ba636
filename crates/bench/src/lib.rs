//! Benchmarks of the simulator: `benches/dem.rs` (criterion: the segment kernel, the contact pass, a dense step),
//! `examples/bench_scenes.rs` (the standard scenes' particle-steps per
//! second, scripts/bench.sh) and `examples/fork_join_cost.rs` (the price
//! of one meeting of the step's threads). The library holds the scene
//! setup they share ([`walled_scene`]).

use granular_physics::dem::material::Material;
use granular_physics::dem::scene::{ParticleInit, Settings, Simulation};
use granular_physics::dem::walls::Wall;
use nalgebra::Vector3;

/// A benchmark scene: `particles` of the paper's material in `walls`,
/// under gravity along −y, at dt = 2 µs, on `threads` threads.
pub fn walled_scene(walls: Vec<Wall>, particles: Vec<ParticleInit>, threads: usize) -> Simulation {
    let settings = Settings {
        material: Material::paper(),
        gravity: Vector3::new(0.0, -9.81, 0.0),
        dt: 2e-6,
        planar: false,
        walls,
        bounds: None,
        skin: None,
        skin_lookahead_steps: None,
        threads,
    };
    Simulation::new(settings, particles).expect("a benchmark scene builds")
}
