//! Throughput of the three standard scenes of `scripts/bench.sh`, in
//! particle-steps per second: `cargo run --release -p granular-bench --example bench_scenes --
//! SCENE THREADS REPEATS [STEPS] [stages]` with SCENE one of
//!
//! - `spheres`: 7,452 monodisperse spheres (d = 5 mm, paper Table I) on the
//!   simple-cubic lattice of pitch 5.2 mm inside x, z ∈ [3, 97] mm,
//!   y ∈ [3, 120] mm of a frictionless 0.1 × 0.5 × 0.1 m box, settled 60,000
//!   steps, then timed;
//! - `stars`: 2,000 stars of Ψ = 0.53 poured into a cylinder of 10 L and
//!   settled (the packing protocol with the early-stop rule);
//! - `crosses`: 2,000 crosses of Ψ = 0.585 settled in a 2D box of 30 L;
//! - `pour-stars`, `pour-crosses`: the pour fill of the default protocol
//!   (`campaign run`'s defaults: batches just above the bed, `dt = auto`,
//!   the deep bed held) of 2,000 stars of Ψ = 0.419 into the pseudo-2D box
//!   T = 2L of 15 L, or of 2,000 crosses of Ψ = 0.473 into the 2D box of
//!   30 L, timed from the first batch until the bed is released (STEPS is
//!   ignored). Their rate counts free particles only, as `campaign plan`
//!   counts the fill's particle-steps.
//!
//! (The cost of a whole campaign is `campaign plan CAMPAIGN.toml`.)
//!
//! The settled state is cached in `target/bench-cache/` so repeats and
//! thread counts time the same packing; the star and cross scenes start from
//! the states shipped in `crates/bench/fixtures/` (settling them again only
//! when this build cannot read them), so every build times the same packing
//! and a fresh checkout does not spend 13–26 min of CPU settling. Prints one line per repeat:
//! `SCENE THREADS N STEPS SECONDS RATE`, then the resident memory: `# bare
//! RSS` before anything is built (the program itself), `# peak RSS` (the
//! high-water mark, loading the checkpoint included) and `# final RSS` with
//! the last simulation alive, all in KiB. With `stages` the step's stage
//! timers are on (`dem::stage_timer`) and each repeat is followed by `#
//! stages integration 9.8% segments 3.1% …`, each stage's share of that
//! repeat's wall time.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use nalgebra::{UnitQuaternion, Vector3};

use granular_bench::walled_scene;
use granular_physics::dem::checkpoint::{read_checkpoint, spec_hash, write_checkpoint};
use granular_physics::dem::scene::{DynamicState, ParticleInit, Simulation};
use granular_physics::dem::shape::{PAPER_DIAMETER, ShapeTemplate};
use granular_physics::dem::stage_timer::StageSeconds;
use granular_physics::dem::walls::Wall;
use granular_physics::geometry::ShapeKind;
use granular_physics::run::protocol::{PackingRun, Phase};
use granular_physics::run::spec::{Domain, ParticleCount, RunSpec, SettleRule};

fn sphere_box(threads: usize) -> Simulation {
    let template =
        Arc::new(ShapeTemplate::from_aspect_ratio(ShapeKind::Sphere, 1.0, PAPER_DIAMETER).unwrap());
    let pitch = 0.0052;
    let sites = |lo: f64, hi: f64| -> Vec<f64> {
        (1..)
            .map(|k| k as f64 * pitch)
            .skip_while(|&x| x < lo)
            .take_while(|&x| x <= hi)
            .collect()
    };
    let (xs, ys) = (sites(0.003, 0.097), sites(0.003, 0.120));
    let mut particles = Vec::new();
    for &y in &ys {
        for &z in &xs {
            for &x in &xs {
                particles.push(ParticleInit {
                    template: template.clone(),
                    scale: 1.0,
                    position: Vector3::new(x, y, z),
                    orientation: UnitQuaternion::identity(),
                    velocity: Vector3::zeros(),
                    angular_velocity: Vector3::zeros(),
                    fixed: false,
                });
            }
        }
    }
    let plane = |p: [f64; 3], n: [f64; 3]| Wall::Plane {
        point: Vector3::from(p),
        normal: Vector3::from(n),
        velocity: Vector3::zeros(),
    };
    let walls = vec![
        plane([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        plane([0.0, 0.5, 0.0], [0.0, -1.0, 0.0]),
        plane([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        plane([0.1, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        plane([0.0, 0.0, 0.1], [0.0, 0.0, -1.0]),
    ];
    walled_scene(walls, particles, threads)
}

/// `# stages integration 9.8% …`: each stage's share of `seconds`.
fn print_stage_shares(t: &StageSeconds, seconds: f64) {
    let shares: Vec<String> = t
        .named()
        .iter()
        .map(|(name, s)| format!("{name} {:.1}%", 100.0 * s / seconds))
        .collect();
    println!("# stages {}", shares.join(" "));
}

/// The default protocol's pour of a `pour-*` scene.
fn pour_spec(scene: &str) -> RunSpec {
    let mut spec = match scene {
        "pour-stars" => {
            let mut spec = RunSpec::paper(Domain::Pseudo2dT2, 0.419, 1);
            spec.width_over_length = Some(15.0);
            spec
        }
        _ => RunSpec::paper(Domain::TwoD, 0.473, 1),
    };
    spec.n = ParticleCount::Count(2000);
    spec
}

/// Time one pour fill: (particles, fill steps, seconds, free particle-steps).
fn time_pour(scene: &str, threads: usize, stages: bool) -> (usize, u64, f64, u64) {
    let mut run = PackingRun::new(&pour_spec(scene), threads).unwrap();
    if !stages {
        run.sim.disable_stage_timers();
    }
    let start = Instant::now();
    while run.state.phase == Phase::Fill {
        run.advance(50).unwrap();
    }
    let seconds = start.elapsed().as_secs_f64();
    if let Some(t) = run.sim.stage_seconds() {
        print_stage_shares(&t, seconds);
    }
    (
        run.sim.len(),
        run.sim.step,
        seconds,
        run.state.particle_steps,
    )
}

fn packing_spec(scene: &str) -> RunSpec {
    let (domain, psi) = match scene {
        "stars" => (Domain::ThreeD, 0.53),
        _ => (Domain::TwoD, 0.585),
    };
    // The lattice fill and dt of the paper, as when these scenes were
    // first measured, so that rates stay comparable.
    let mut spec = RunSpec::paper_literal(domain, psi, 1);
    spec.n = ParticleCount::Count(2000);
    spec.settle = SettleRule::EarlyStop;
    spec.settle_tolerance = Some(1e-9);
    spec
}

/// The scene in its settled state, on `threads` threads.
fn settled(scene: &str, threads: usize) -> Simulation {
    let cache = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/bench-cache");
    std::fs::create_dir_all(&cache).unwrap();
    let path = cache.join(format!("{scene}.ckpt"));
    let key = spec_hash(format!("bench-{scene}-v1").as_bytes());
    let build = |t: usize| -> Simulation {
        match scene {
            "spheres" => sphere_box(t),
            _ => PackingRun::new(&packing_spec(scene), t).unwrap().sim,
        }
    };
    let mut sim = build(threads);
    // The packing protocol switches the stage timers on; the rates are
    // measured with them off (`stages` switches them back on).
    sim.disable_stage_timers();
    if !path.exists() {
        unpack_fixture(scene, &path);
    }
    match read_checkpoint::<DynamicState>(&path, &key) {
        Ok(state) => {
            sim.restore(state).unwrap();
            return sim;
        }
        Err(e) if path.exists() => eprintln!("{e}: settling {scene} again"),
        Err(_) => {}
    }
    eprintln!("settling {scene} once (cached in {})", path.display());
    match scene {
        "spheres" => sim.run(60_000).unwrap(),
        _ => {
            let mut run = PackingRun::new(&packing_spec(scene), 2).unwrap();
            while run.state.compress_start.is_none() {
                run.advance(1000).unwrap();
            }
            sim.restore(run.sim.dynamic_state()).unwrap();
        }
    }
    write_checkpoint(&path, &key, &sim.dynamic_state()).unwrap();
    sim
}

/// Copies the settled state shipped in `crates/bench/fixtures/SCENE.ckpt.gz`
/// (made once by this program's settling, see docs/performance.md) to the
/// cache `path`, when there is one: settling the star and cross scenes
/// costs 13–26 min of CPU, timing them a minute. A state that this build
/// cannot read (a newer checkpoint format) is settled again.
fn unpack_fixture(scene: &str, path: &Path) {
    let fixture =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("fixtures/{scene}.ckpt.gz"));
    let Ok(file) = std::fs::File::open(&fixture) else {
        return;
    };
    let mut bytes = Vec::new();
    if let Err(e) = flate2::read::GzDecoder::new(file).read_to_end(&mut bytes) {
        eprintln!("{}: {e}; settling instead", fixture.display());
        return;
    }
    std::fs::write(path, bytes).unwrap();
}

/// A `/proc/self/status` field in KiB (`VmHWM`: peak, `VmRSS`: now).
fn status_kib(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scene = args.first().map(String::as_str).unwrap_or("spheres");
    let threads: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(1);
    let repeats: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(5);
    let steps: u64 = args.get(3).and_then(|a| a.parse().ok()).unwrap_or(10_000);
    let stages = args.get(4).is_some_and(|a| a == "stages");
    let bare = status_kib("VmRSS:");
    if scene.starts_with("pour-") {
        for _ in 0..repeats {
            let (n, steps, seconds, particle_steps) = time_pour(scene, threads, stages);
            let rate = particle_steps as f64 / seconds;
            println!("{scene} {threads} {n} {steps} {seconds:.4} {rate:.0}");
        }
        for (name, kib) in [("bare", bare), ("peak", status_kib("VmHWM:"))] {
            if let Some(kib) = kib {
                println!("# {name} RSS {kib} KiB");
            }
        }
        return;
    }
    let mut last = None;
    for _ in 0..repeats {
        drop(last.take());
        let mut sim = settled(scene, threads);
        if stages {
            sim.enable_stage_timers();
        }
        let start = Instant::now();
        sim.run(steps).unwrap();
        let seconds = start.elapsed().as_secs_f64();
        let rate = sim.len() as f64 * steps as f64 / seconds;
        println!(
            "{scene} {threads} {} {steps} {seconds:.4} {rate:.0}",
            sim.len()
        );
        if let Some(t) = sim.stage_seconds() {
            print_stage_shares(&t, seconds);
        }
        let n = sim.len() as f64;
        println!(
            "# element pairs per particle: {:.2} candidates, {:.2} open",
            sim.candidate_pair_count() as f64 / n,
            sim.pair_contacts_active().count() as f64 / n
        );
        let held: Vec<String> = sim
            .heap_bytes()
            .iter()
            .map(|(name, bytes)| format!("{name} {:.0}", *bytes as f64 / n))
            .collect();
        println!("# heap bytes per particle: {}", held.join(", "));
        last = Some(sim);
    }
    for (name, kib) in [
        ("bare", bare),
        ("peak", status_kib("VmHWM:")),
        ("final", status_kib("VmRSS:")),
    ] {
        if let Some(kib) = kib {
            println!("# {name} RSS {kib} KiB");
        }
    }
}
