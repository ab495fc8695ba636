//! Criterion benchmarks of the hot loops: the segment kernel, the contact
//! pass and a full time step of a dense scene of stars (Ψ = 0.53).
//! Throughput is reported per element pair (kernel) and per particle
//! (contact pass, step), so criterion's "elem/s" reads as
//! particle-steps per second for the step benchmarks.

use std::sync::Arc;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use granular_bench::walled_scene;
use granular_physics::dem::scene::{ParticleInit, Simulation};
use granular_physics::dem::shape::{PAPER_DIAMETER, ShapeTemplate};
use granular_physics::dem::walls::Wall;
use granular_physics::geometry::ShapeKind;
use granular_physics::geometry::segment::closest_points_segment_segment;
use granular_physics::geometry::union::{aspect_ratio_for_sphericity, union_geometry};

fn random_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    )
}

fn segment_kernel(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let segments: Vec<[Vector3<f64>; 4]> = (0..1024)
        .map(|_| [(); 4].map(|_| random_vector(&mut rng)))
        .collect();
    let mut group = c.benchmark_group("segment_kernel");
    group.throughput(Throughput::Elements(segments.len() as u64));
    group.bench_function("closest_points_segment_segment", |b| {
        b.iter(|| {
            segments
                .iter()
                .map(|[p0, p1, q0, q1]| {
                    closest_points_segment_segment(p0, p1, q0, q1).distance_squared
                })
                .sum::<f64>()
        })
    });
    group.finish();
}

fn shape_geometry(c: &mut Criterion) {
    let mut group = c.benchmark_group("union_geometry");
    group.bench_function("star_a3", |b| {
        b.iter(|| union_geometry(ShapeKind::Star, 3.0))
    });
    group.bench_function("cross_a1.5", |b| {
        b.iter(|| union_geometry(ShapeKind::Cross, 1.5))
    });
    group.bench_function("star_inverse_psi0.702", |b| {
        b.iter(|| aspect_ratio_for_sphericity(ShapeKind::Star, 0.702))
    });
    group.finish();
}

/// 1024 stars on a loose lattice in a box `side × 2 side × side` (8 × 16 × 8
/// sites), not yet settled.
fn star_lattice(threads: usize) -> Simulation {
    let template =
        Arc::new(ShapeTemplate::from_sphericity(ShapeKind::Star, 0.53, PAPER_DIAMETER).unwrap());
    let pitch = template.length() * 1.05;
    let n_side = 8;
    let side = pitch * n_side as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut particles = Vec::new();
    for iy in 0..2 * n_side {
        for iz in 0..n_side {
            for ix in 0..n_side {
                let position =
                    Vector3::new(ix as f64 + 0.5, iy as f64 + 0.5, iz as f64 + 0.5) * pitch;
                let axis = random_vector(&mut rng);
                particles.push(ParticleInit {
                    template: template.clone(),
                    scale: 1.0,
                    position,
                    orientation: UnitQuaternion::from_scaled_axis(axis * 3.0),
                    velocity: random_vector(&mut rng) * 0.25,
                    angular_velocity: Vector3::zeros(),
                    fixed: false,
                });
            }
        }
    }
    let plane = |point: Vector3<f64>, normal: Vector3<f64>| Wall::Plane {
        point,
        normal,
        velocity: Vector3::zeros(),
    };
    let walls = vec![
        plane(Vector3::zeros(), Vector3::y()),
        plane(Vector3::zeros(), Vector3::x()),
        plane(Vector3::new(side, 0.0, 0.0), -Vector3::x()),
        plane(Vector3::zeros(), Vector3::z()),
        plane(Vector3::new(0.0, 0.0, side), -Vector3::z()),
    ];
    walled_scene(walls, particles, threads)
}

/// The lattice poured under ten-fold gravity (to fall quickly), then
/// relaxed under normal gravity: a dense, contact-rich packing, returned
/// as a simulation on `threads` threads.
fn settled_stars(threads: &[usize]) -> Vec<Simulation> {
    let mut pour = star_lattice(2);
    pour.settings.gravity = Vector3::new(0.0, -98.1, 0.0);
    pour.run(60_000).unwrap();
    pour.settings.gravity = Vector3::new(0.0, -9.81, 0.0);
    pour.run(20_000).unwrap();
    let state = pour.dynamic_state();
    threads
        .iter()
        .map(|&t| {
            let mut sim = star_lattice(t);
            sim.restore(state.clone()).unwrap();
            sim
        })
        .collect()
}

fn dense_stars(c: &mut Criterion) {
    let mut group = c.benchmark_group("dense_stars");
    group.sample_size(10);
    let sims = settled_stars(&[1, 2]);
    let contacts = sims[0].pair_contacts_active().count();
    eprintln!(
        "dense_stars: {} stars, {contacts} element contacts",
        sims[0].len()
    );
    for (mut sim, threads) in sims.into_iter().zip([1, 2]) {
        group.throughput(Throughput::Elements(sim.len() as u64));
        group.bench_with_input(
            BenchmarkId::new("contact_pass", threads),
            &threads,
            |b, _| b.iter(|| sim.recompute_contacts()),
        );
        let pool = sim.pool();
        group.bench_with_input(BenchmarkId::new("step", threads), &threads, |b, _| {
            pool.install(|| b.iter(|| sim.step().unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, segment_kernel, shape_geometry, dense_stars);
criterion_main!(benches);
