//! The engine's results do not depend on the thread count or on the run:
//! forces are gathered per particle in the fixed neighbour-list order.

mod support;

use granular_physics::dem::scene_file::SceneSpec;
use granular_physics::geometry::segment::closest_points_segment_segment;
use nalgebra::{UnitQuaternion, Vector3};
use serde_json::json;
use support::{D, Rng};

/// A star already placed: centre, segments, element radius.
type Placed = (Vector3<f64>, [[Vector3<f64>; 2]; 3], f64);

/// Segments of a star of half-segment `h` at `x` with orientation `q`.
fn star_segments(x: &Vector3<f64>, q: &UnitQuaternion<f64>, h: f64) -> [[Vector3<f64>; 2]; 3] {
    [Vector3::x(), Vector3::y(), Vector3::z()].map(|axis| {
        let tip = q * (axis * h);
        [x - tip, x + tip]
    })
}

/// A dense scene of 200 stars (Ψ = 0.53, L/d ≈ 6) with size factors in
/// [0.8, 1.2]: sites of a 7×7×7 lattice of pitch 0.5 L (closer than their
/// span, so arms interleave), taken in order, each with an orientation drawn
/// until every element overlap with the stars already placed and with the
/// box walls is below 0.3 r (sites where none fits are skipped). Velocities
/// are random plus 0.5 m/s towards the centre; gravity is on. Hundreds of
/// contacts at the start, tens throughout.
const PITCH: f64 = 0.5;
const TRIES: usize = 500;
const MAX_OVERLAP: f64 = 0.3;

fn dense_scene() -> String {
    let psi = 0.53;
    let template = granular_physics::dem::shape::ShapeTemplate::from_sphericity(
        granular_physics::geometry::ShapeKind::Star,
        psi,
        D,
    )
    .unwrap();
    let l = template.length();
    let h = 0.5 * (l - D);
    let pitch = PITCH * l;
    let mut rng = Rng::new(20_240_601);
    let mut placed: Vec<Placed> = Vec::new();
    let mut particles = Vec::new();
    let margin = 0.45 * l;
    let hi = 6.0 * pitch + 2.0 * margin;
    for site in 0..343 {
        if particles.len() == 200 {
            break;
        }
        let (i, j, k) = (site % 7, (site / 7) % 7, site / 49);
        let x = Vector3::new(i as f64, j as f64, k as f64) * pitch + Vector3::repeat(margin);
        let scale = rng.range(0.8, 1.2);
        let r = 0.5 * D * scale;
        let accepted = (0..TRIES).find_map(|_| {
            let q = rng.rotation();
            let segments = star_segments(&x, &q, h * scale);
            let clear = placed.iter().all(|(y, other, r_other)| {
                (x - y).norm() > 1.2 * l + D
                    || segments.iter().all(|[a0, a1]| {
                        other.iter().all(|[b0, b1]| {
                            let d = closest_points_segment_segment(a0, a1, b0, b1)
                                .distance_squared
                                .sqrt();
                            r + r_other - d < MAX_OVERLAP * r.min(*r_other)
                        })
                    })
            });
            // Walls too: every tip clear of the box faces to within the same
            // overlap.
            let inside = segments
                .iter()
                .flatten()
                .all(|tip| (0..3).all(|c| r - tip[c].min(hi - tip[c]) < MAX_OVERLAP * r));
            (clear && inside).then_some((q, segments))
        });
        let Some((q, segments)) = accepted else {
            continue;
        };
        placed.push((x, segments, r));
        // Random, plus 0.5 m/s towards the centre: the packing compresses.
        let v = rng.vector(0.5)
            + (Vector3::repeat(0.5 * hi) - x)
                .try_normalize(1e-12)
                .unwrap_or_default()
                * 0.5;
        let w = rng.vector(50.0);
        particles.push(json!({
            "shape": "star",
            "psi": psi,
            "scale": scale,
            "position": [x.x, x.y, x.z],
            "orientation": [q.w, q.i, q.j, q.k],
            "velocity": [v.x, v.y, v.z],
            "angular_velocity": [w.x, w.y, w.z],
        }));
    }
    assert_eq!(particles.len(), 200, "could not place 200 stars");
    let walls: Vec<_> = (0..3)
        .flat_map(|k| {
            let mut n = [0.0; 3];
            n[k] = 1.0;
            let mut m = [0.0; 3];
            m[k] = -1.0;
            [
                json!({"type": "plane", "point": [0.0, 0.0, 0.0], "normal": n}),
                json!({"type": "plane", "point": [hi, hi, hi], "normal": m}),
            ]
        })
        .collect();
    json!({
        "dt": 4e-6,
        "duration": 400.0 * 4e-6,
        "output_every": 50,
        "walls": walls,
        "particles": particles,
    })
    .to_string()
}

fn run(scene: &SceneSpec, threads: usize) -> Vec<u8> {
    let mut out = Vec::new();
    scene.run(threads, &mut out).unwrap();
    out
}

#[test]
fn one_and_two_threads_give_identical_trajectories() {
    let scene = SceneSpec::from_json(&dense_scene()).unwrap();
    assert_eq!(scene.steps(), 400);
    let serial = run(&scene, 1);
    let parallel = run(&scene, 2);
    let again = run(&scene, 2);

    // The scene is busy: many contacts in every frame.
    let frames: Vec<serde_json::Value> = std::str::from_utf8(&serial)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(frames.len(), 9);
    let counts: Vec<usize> = frames
        .iter()
        .map(|f| f["contacts"].as_array().unwrap().len())
        .collect();
    // Most contacts a single particle sums, over all frames.
    let busiest = frames
        .iter()
        .map(|f| {
            let mut per = vec![0usize; 200];
            for c in f["contacts"].as_array().unwrap() {
                per[c["i"].as_u64().unwrap() as usize] += 1;
                if let Some(j) = c["j"].as_u64() {
                    per[j as usize] += 1;
                }
            }
            per.into_iter().max().unwrap()
        })
        .max()
        .unwrap();
    eprintln!(
        "contacts per frame: {counts:?}; at most {busiest} on one particle; trajectory {} bytes",
        serial.len()
    );
    assert!(
        counts[0] >= 200 && counts.iter().all(|&c| c >= 50),
        "{counts:?}"
    );
    assert!(busiest >= 4, "{busiest}");

    // JSON floats are written shortest-round-trip, so equal bytes mean
    // equal bits of every position, velocity, orientation and contact.
    assert!(serial == parallel, "1 thread and 2 threads differ");
    assert!(parallel == again, "two runs on 2 threads differ");
}

/// The stage timers observe the step and change nothing: the same scene
/// with them on and off ends in the same bits, and the stages they charge
/// add up to no more than the time spent stepping.
#[test]
fn stage_timers_change_no_bit_and_account_for_the_step() {
    let scene = SceneSpec::from_json(&dense_scene()).unwrap();
    let mut off = scene.build(2).unwrap();
    let mut on = scene.build(2).unwrap();
    on.enable_stage_timers();
    assert!(off.stage_seconds().is_none());
    off.run(scene.steps()).unwrap();
    let started = std::time::Instant::now();
    on.run(scene.steps()).unwrap();
    let stepping = started.elapsed().as_secs_f64();
    let off_state = bincode::serialize(&off.dynamic_state()).unwrap();
    let on_state = bincode::serialize(&on.dynamic_state()).unwrap();
    assert!(off_state == on_state, "timers changed the trajectory");
    let t = on.stage_seconds().unwrap();
    eprintln!("stages over {stepping:.4} s: {t:?}");
    assert!(t.total() <= stepping, "{} > {stepping}", t.total());
    // A busy scene: the contact pass, the gather and the integration all
    // take measurable time, and the first step builds the neighbour list.
    for (name, s) in t.named() {
        if name != "guards" {
            assert!(s > 0.0, "{name} not timed: {t:?}");
        }
    }
}

/// The dense scene run to its end on two threads, with the scene-file
/// field `key` set to `value` if given: its final state's bytes and the
/// number of neighbour-list builds.
fn dense_scene_end(setting: Option<(&str, serde_json::Value)>) -> (Vec<u8>, u64) {
    let mut spec: serde_json::Value = serde_json::from_str(&dense_scene()).unwrap();
    if let Some((key, value)) = setting {
        spec[key] = value;
    }
    let scene = SceneSpec::from_json(&spec.to_string()).unwrap();
    let mut sim = scene.build(2).unwrap();
    sim.run(scene.steps()).unwrap();
    (
        bincode::serialize(&sim.dynamic_state()).unwrap(),
        sim.neighbor_builds(),
    )
}

/// The Verlet skin decides only which pairs are tested each step, never a
/// force: the dense scene ends in the same bits with skins of d/10 (the
/// default), d/4 (the batch fills' until the skins by speed) and 0.6 d,
/// although the lists are rebuilt at different steps.
#[test]
fn results_do_not_depend_on_the_skin() {
    let (default, builds_default) = dense_scene_end(None);
    let (fill, builds_fill) = dense_scene_end(Some(("skin", json!(0.25 * D))));
    let (wide, builds_wide) = dense_scene_end(Some(("skin", json!(0.6 * D))));
    eprintln!(
        "neighbour-list builds: d/10 {builds_default}, d/4 {builds_fill}, 0.6 d {builds_wide}"
    );
    assert!(builds_default > builds_fill && builds_fill > builds_wide);
    assert!(default == fill, "skin d/4 changed the trajectory");
    assert!(default == wide, "skin 0.6 d changed the trajectory");
}

/// A moving particle's share of the skin that grows with its speed
/// (`skin_lookahead_steps`, docs/performance.md "Skins by speed") changes
/// only when the list is rebuilt, never a force: the falling dense scene
/// ends in the same bits with one skin for all (0), the default look-ahead
/// and a far one, and the look-ahead rebuilds less often than one skin.
#[test]
fn skins_by_speed_change_the_rebuilds_not_the_trajectory() {
    let (uniform, builds_uniform) = dense_scene_end(Some(("skin_lookahead_steps", json!(0))));
    let (default, builds_default) = dense_scene_end(None);
    let (far, builds_far) = dense_scene_end(Some(("skin_lookahead_steps", json!(2000))));
    eprintln!(
        "neighbour-list builds: one skin {builds_uniform}, default look-ahead {builds_default}, 2000 steps {builds_far}"
    );
    assert!(
        builds_default < builds_uniform,
        "{builds_default} builds with the look-ahead, {builds_uniform} without"
    );
    assert!(
        uniform == default,
        "the default look-ahead changed the trajectory"
    );
    assert!(
        uniform == far,
        "a look-ahead of 2000 steps changed the trajectory"
    );
}
