//! Contact geometry and force bookkeeping of clusters (docs/spec.md §3): the 2°
//! parallel rule, several contacts per particle pair, resting on walls, and
//! the planar mode.

mod support;

use std::f64::consts::PI;

use granular_physics::dem::contact::PARALLEL_ANGLE;
use granular_physics::dem::material::Material;
use granular_physics::dem::scene::{BodyState, ContactRecord, Simulation};
use granular_physics::dem::walls::Wall;
use granular_physics::geometry::segment::closest_points_segment_segment;
use nalgebra::{UnitQuaternion, Vector3};
use support::{D, Rng, build, cross, pair_records, particle, plane, settings, star, v3};

/// Angle between the axes of element `a` of particle `i` and element `b` of
/// particle `j` [rad].
fn axis_angle(sim: &Simulation, i: usize, a: usize, j: usize, b: usize) -> f64 {
    let (sa, _) = sim.particle_elements(i).nth(a).unwrap();
    let (sb, _) = sim.particle_elements(j).nth(b).unwrap();
    let (da, db) = (sa[1] - sa[0], sb[1] - sb[0]);
    da.cross(&db).norm().atan2(da.dot(&db).abs())
}

/// Overlap from the closest points of the two segments [m].
fn closest_point_overlap(sim: &Simulation, i: usize, a: usize, j: usize, b: usize) -> f64 {
    let (sa, ra) = sim.particle_elements(i).nth(a).unwrap();
    let (sb, rb) = sim.particle_elements(j).nth(b).unwrap();
    ra + rb
        - closest_points_segment_segment(&sa[0], &sa[1], &sb[0], &sb[1])
            .distance_squared
            .sqrt()
}

/// Velocity of body `b`'s material point at `p` [m/s].
fn point_velocity(b: &BodyState, p: &Vector3<f64>) -> Vector3<f64> {
    b.velocity + b.angular_velocity.cross(&(p - b.position))
}

/// One step's contact and the moving body's state after that step.
struct Sample {
    record: ContactRecord,
    body: BodyState,
    angle: f64,
}

/// The 2° rule switching on during a collision.
///
/// A fixed cross A (L/d = 8, arms along x and y) and a free cross B (L/d =
/// 6) whose arm B1 lies nearly along A's x arm A1, a diameter below it in
/// y, turned by θ about y, B's other arm along z. B's centre is 2 mm beyond
/// A1's tip, so for θ > 2° the closest points are A1's tip and the point of
/// B1 next to it, and every other element pair stays apart. B approaches
/// at 0.5 m/s while spinning about y (its symmetry axis) so that θ falls
/// through 2° near the deepest compression.
///
/// What docs/spec.md §3 implies at the switch: the overlap is that of the closest
/// points on both sides, so the spring part (kn/2) δ is continuous; the
/// contact point jumps from the tip to the middle of the overlapping
/// stretch and the normal turns to the perpendicular of A1. The damping
/// part `c vn`, `c = ηn sqrt(2 m_B kn)`, uses the relative velocity at the
/// new point along the new normal, so Fn can jump by
///
///   |ΔFn| ≤ (kn/2)|Δδ| + c (|ω_B| |Δp| + |u(p_old)| |Δn|) + (one step's
///   smooth change),
///
/// `u` the velocity of B's material point (A is fixed). The jump is in fact
/// `(kn/2) Δδ − c (u(p_new)·n_new − u(p_old)·n_old)` up to the one-step
/// smooth change (the engine's half-step velocities differ from the
/// stored full-step ones by F dt/(2m)).
#[test]
fn parallel_rule_moves_the_point_and_keeps_the_overlap() {
    let material = Material::paper();
    let (ta, tb) = (cross(8.0), cross(6.0));
    let half_a = 0.5 * 7.0 * D; // (L − d)/2 of A
    let r = 0.5 * D;
    let x_b = half_a + 2e-3;
    let m_b = tb.mass(material.density, 1.0);
    let c = material.eta_n * (2.0 * m_b * material.kn).sqrt();
    let omega0 = (material.kn / (2.0 * m_b)).sqrt();
    let eta = material.eta_n;
    // Deepest compression of the damped contact: tan(ωd t) = sqrt(1 − η²)/η.
    let t_deep = ((1.0 - eta * eta).sqrt() / eta).atan() / (omega0 * (1.0 - eta * eta).sqrt());
    let speed = 0.5;
    let t_reach = 2e-6 / speed; // B starts 2 µm from contact
    let spin = -(1f64.to_radians()) / (t_deep + t_reach);
    let theta0 = PARALLEL_ANGLE - spin * (t_deep + t_reach); // 3°
    // Closest distance between the segments: tip of A1 to the line of B1.
    let depth = ((2.0 * r + 2e-6).powi(2) - (2e-3 * theta0.sin()).powi(2)).sqrt();
    let mut a = particle(&ta, Vector3::zeros());
    a.fixed = true;
    let mut b = particle(&tb, v3(x_b, -depth, 0.0));
    b.orientation = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), theta0)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.5 * PI);
    b.velocity = v3(0.0, speed, 0.0);
    b.angular_velocity = v3(0.0, spin, 0.0);
    let dt = material.collision_time(m_b) / 400.0;
    let mut sim = build(settings(material, dt), vec![a, b]);

    let mut history: Vec<Sample> = Vec::new();
    let mut switch = None;
    for _ in 0..5000 {
        sim.step().unwrap();
        let records = sim.contact_records();
        if records.is_empty() {
            if history.is_empty() {
                continue;
            }
            break;
        }
        assert_eq!(records.len(), 1, "{records:?}");
        let record = records[0].clone();
        assert_eq!(
            (record.i, record.a, record.j, record.b),
            (0, 0, Some(1), Some(0))
        );
        // Overlap from the closest points, whatever the rule.
        let expected = closest_point_overlap(&sim, 0, 0, 1, 0);
        assert!((record.overlap - expected).abs() <= 1e-15, "{record:?}");
        let angle = axis_angle(&sim, 0, 0, 1, 0);
        if switch.is_none()
            && angle < PARALLEL_ANGLE
            && history.last().is_some_and(|s| s.angle >= PARALLEL_ANGLE)
        {
            switch = Some(history.len());
        }
        history.push(Sample {
            record,
            body: sim.bodies[1],
            angle,
        });
    }
    let k = switch.expect("the axes never passed 2° during the contact");
    assert!(k >= 12 && k + 1 < history.len());
    let (old, new) = (&history[k - 1], &history[k]);
    let (ro, rn) = (&old.record, &new.record);
    assert!(rn.normal_force > 0.0 && ro.normal_force > 0.0);

    // Before: the midpoint of the closest points, A1's tip (x = half_a) and
    // the nearest point of B1 (the gap ⊥ B1 has an axial part ≤ 2r sin θ),
    // so within r sin θ of the tip along x.
    let p_old = Vector3::from(ro.point);
    assert!((p_old.x - half_a).abs() <= r * old.angle.sin(), "{p_old}");
    // After: the middle of the overlap of the projections on A1 (x axis),
    // [B1's start, A1's tip], displaced along x by half the gap's axial part,
    // at most |gap| sin θ / 2 with |gap| ≤ 2r + (stretch) sin θ.
    let p_new = Vector3::from(rn.point);
    let n_new = Vector3::from(rn.normal);
    assert!(n_new.x.abs() <= 1e-12, "normal not ⊥ A1: {n_new}");
    // B1's start at step k, recovered from B's pose then.
    let b1_start = {
        let q = new.body.orientation * sim.properties[1].body_from_principal.inverse();
        new.body.position + q * tb.elements[0].start_body
    };
    let lo = b1_start.x.max(-half_a);
    let middle = 0.5 * (lo + half_a);
    let sin = new.angle.sin();
    let tolerance = 0.5 * (2.0 * r + (half_a - lo) * sin) * sin;
    eprintln!(
        "switch at contact step {k}: angle {:.4}° → {:.4}°, point x {:.5} mm → {:.5} mm (stretch middle {:.5} mm)",
        old.angle.to_degrees(),
        new.angle.to_degrees(),
        p_old.x * 1e3,
        p_new.x * 1e3,
        middle * 1e3
    );
    assert!(
        (p_new.x - middle).abs() <= tolerance,
        "{} vs {middle}",
        p_new.x
    );
    assert!(half_a - middle > 4e-3, "the point must really move");

    // Overlap continuous: the step's change matches its neighbours'.
    let d_overlap = |i: usize| history[i].record.overlap - history[i - 1].record.overlap;
    let smooth_overlap = (k - 10..k)
        .map(d_overlap)
        .fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(
        d_overlap(k).abs() <= 2.0 * smooth_overlap,
        "overlap jumped by {} (neighbouring steps ≤ {smooth_overlap})",
        d_overlap(k)
    );

    // Normal force: the jump is the damping term at the moved point.
    let explained = |i: usize| {
        let (a, b) = (&history[i - 1], &history[i]);
        let (pa, na) = (
            Vector3::from(a.record.point),
            Vector3::from(a.record.normal),
        );
        let (pb, nb) = (
            Vector3::from(b.record.point),
            Vector3::from(b.record.normal),
        );
        let u = &a.body;
        0.5 * material.kn * (b.record.overlap - a.record.overlap)
            - c * (point_velocity(u, &pb).dot(&nb) - point_velocity(u, &pa).dot(&na))
    };
    let jump = |i: usize| history[i].record.normal_force - history[i - 1].record.normal_force;
    let smooth_residual = (k - 10..k)
        .map(|i| (jump(i) - explained(i)).abs())
        .fold(0.0f64, f64::max);
    let smooth_jump = (k - 10..k).map(|i| jump(i).abs()).fold(0.0f64, f64::max);
    let n_old = Vector3::from(ro.normal);
    let bound = 0.5 * material.kn * d_overlap(k).abs()
        + c * (old.body.angular_velocity.norm() * (p_new - p_old).norm()
            + point_velocity(&old.body, &p_old).norm() * (n_new - n_old).norm())
        + smooth_jump;
    eprintln!(
        "Fn {:.5} N → {:.5} N: jump {:+.4e} N (ordinary steps ≤ {smooth_jump:.2e}), explained {:+.4e} N, bound {bound:.3e} N; spring part {:.5} → {:.5} N",
        ro.normal_force,
        rn.normal_force,
        jump(k),
        explained(k),
        0.5 * material.kn * ro.overlap,
        0.5 * material.kn * rn.overlap
    );
    assert!(jump(k).abs() <= bound);
    assert!(
        (jump(k) - explained(k)).abs() <= 2.0 * smooth_residual,
        "jump {} not explained by the moved point ({}), residual of ordinary steps {smooth_residual}",
        jump(k),
        explained(k)
    );
    // Below 2° the rule holds on every later contact step.
    for s in &history[k..] {
        if s.angle < PARALLEL_ANGLE {
            assert!(Vector3::from(s.record.normal).x.abs() <= 1e-12);
        }
    }
}

/// Two crosses in parallel planes, B shifted diagonally by (s, s) and a
/// diameter (less δ) above A: A's x arm crosses B's y arm and A's y arm
/// crosses B's x arm; the parallel pairs are sqrt(s² + h²) > 2r apart.
/// Two independent contacts, each with overlap δ, normal +z, force
/// (kn/2) δ, at the crossings halfway up.
#[test]
fn two_crosses_touch_at_two_element_pairs() {
    let material = Material::paper();
    let t = cross(4.0);
    let (s, delta) = (4e-3, 1e-5);
    let h = D - delta;
    let a = particle(&t, Vector3::zeros());
    let b = particle(&t, v3(s, s, h));
    let mut sim = build(settings(material, 1e-6), vec![a, b]);
    let records = pair_records(&sim);
    assert_eq!(records.len(), 2, "{records:?}");
    let keys: Vec<_> = records.iter().map(|r| (r.i, r.a, r.j, r.b)).collect();
    assert_eq!(
        keys,
        vec![(0, 0, Some(1), Some(1)), (0, 1, Some(1), Some(0))]
    );
    let fn_expected = 0.5 * material.kn * delta;
    let points = [v3(s, 0.0, 0.5 * h), v3(0.0, s, 0.5 * h)];
    for (r, p) in records.iter().zip(points) {
        assert!((r.overlap - delta).abs() <= 1e-15);
        assert!((Vector3::from(r.normal) - Vector3::z()).norm() <= 1e-12);
        assert!((Vector3::from(r.point) - p).norm() <= 1e-15, "{r:?}");
        assert!((r.normal_force - fn_expected).abs() <= 1e-9 * fn_expected);
    }
    // Both act on B: force 2 (kn/2) δ up; torque Σ (p − x_B) × F ẑ =
    // (−s F, s F, 0).
    let f = fn_expected;
    let b_state = &sim.bodies[1];
    assert!((b_state.force - v3(0.0, 0.0, 2.0 * f)).norm() <= 1e-9 * f);
    assert!((b_state.torque - v3(-s * f, s * f, 0.0)).norm() <= 1e-9 * s * f);
    assert!((sim.bodies[0].force + b_state.force).norm() <= 1e-12 * f);
    // They stay two separate contacts while the crosses push apart.
    sim.run(20).unwrap();
    assert_eq!(pair_records(&sim).len(), 2);
}

/// Lowest point of a particle of template `t` and orientation `q` centred at
/// the origin [m].
fn lowest(t: &granular_physics::dem::shape::ShapeTemplate, q: &UnitQuaternion<f64>) -> f64 {
    t.elements
        .iter()
        .flat_map(|e| [e.start_body, e.end_body])
        .map(|p| (q * p).y)
        .fold(f64::INFINITY, f64::min)
        - 0.5 * D
}

/// A star with its body diagonal (1, 1, 1) vertical (three lower tips at
/// 120°), the lower x tip pointing to −x, tilted by `tilt` about z.
fn tripod(tilt: f64) -> UnitQuaternion<f64> {
    let up = UnitQuaternion::rotation_between(&v3(-1.0, -1.0, -1.0), &v3(0.0, -1.0, 0.0)).unwrap();
    let tip = up * v3(-1.0, 0.0, 0.0);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tip.z.atan2(tip.x) - PI);
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), tilt) * turn * up
}

/// Run a single star dropped from 10 µm above the floor y = 0 until the
/// contact oscillations have died out; returns the simulation.
fn settle_star(walls: Vec<Wall>, gravity: Vector3<f64>, x: f64, tilt: f64) -> Simulation {
    let template = star(6.0);
    let q = tripod(tilt);
    let mut p = particle(&template, v3(x, 1e-5 - lowest(&template, &q), 0.0));
    p.orientation = q;
    let mut config = settings(Material::paper(), 2e-6);
    config.gravity = gravity;
    config.walls = walls;
    let mut sim = build(config, vec![p]);
    // The contacts ring at ω ≈ sqrt(3 kn/(2 m)) ≈ 1e4 rad/s with a decay
    // rate ≈ √3 ηn · that ≈ 3.5e3 /s: 1e-6 needs ~4 ms; the rocking from the
    // tilt takes longer. 30 000 steps = 60 ms.
    sim.run(30_000).unwrap();
    sim
}

/// Frictionless floor: at rest the wall carries exactly the weight.
#[test]
fn star_resting_on_a_plane_carries_its_weight() {
    let g = v3(0.0, -9.81, 0.0);
    let floor = plane(Vector3::zeros(), Vector3::y());
    let sim = settle_star(vec![floor], g, 0.0, 0.08);
    let weight = g * sim.properties[0].mass;
    let on_walls: Vector3<f64> = sim.wall_forces().iter().sum();
    let error = (on_walls - weight).norm() / weight.norm();
    let records = sim.contact_records();
    eprintln!(
        "star on plane: {} wall contacts, |ΣF − mg|/mg = {error:.2e}",
        records.len()
    );
    assert_eq!(records.len(), 3, "a tripod rests on three tips");
    assert!(error < 1e-6, "|ΣF − mg|/mg = {error}");
}

/// A tilted cylindrical container (bottom plane y = 0, wall of radius
/// 15 mm about the y axis; equivalently gravity tilted by 20° towards −x):
/// the star stands on the bottom leaning against the wall. Frictionless
/// walls push along their normals, so at rest the bottom carries the
/// weight's component along y and the cylinder its component along x. The
/// scene is mirror-symmetric in z, which keeps the undamped mode (sliding
/// round the frictionless cylinder) unexcited.
#[test]
fn star_leaning_in_a_cylinder_carries_its_weight() {
    let alpha = 20f64.to_radians();
    let g = 9.81 * v3(-alpha.sin(), -alpha.cos(), 0.0);
    let floor = plane(Vector3::zeros(), Vector3::y());
    let wall = Wall::Cylinder {
        point: Vector3::zeros(),
        axis: Vector3::y(),
        radius: 0.015,
    };
    let sim = settle_star(vec![floor, wall], g, -2e-3, 0.0);
    let weight = g * sim.properties[0].mass;
    let forces = sim.wall_forces();
    let on_walls: Vector3<f64> = forces.iter().sum();
    let error = (on_walls - weight).norm() / weight.norm();
    let records = sim.contact_records();
    let on_cylinder = records.iter().filter(|r| r.wall == Some(1)).count();
    eprintln!(
        "star in cylinder: {} contacts ({on_cylinder} on the cylinder), |ΣF − mg|/mg = {error:.2e}, bottom {:?}, cylinder {:?}",
        records.len(),
        forces[0].as_slice(),
        forces[1].as_slice()
    );
    assert!(on_cylinder >= 1, "the star must lean on the cylinder");
    assert!(error < 1e-6, "|ΣF − mg|/mg = {error}");
    let floor_error = (forces[0] - v3(0.0, weight.y, 0.0)).norm() / weight.norm();
    let wall_error = (forces[1] - v3(weight.x, 0.0, weight.z)).norm() / weight.norm();
    assert!(
        floor_error < 1e-6 && wall_error < 1e-6,
        "{floor_error} {wall_error}"
    );
}

/// Planar mode: crosses in the xy plane, rotated about z, moving in-plane,
/// colliding in a box under gravity: every out-of-plane quantity stays
/// exactly zero.
#[test]
fn planar_mode_stays_exactly_planar() {
    let t = cross(4.0);
    let l = 4.0 * D;
    let mut rng = Rng::new(7);
    let particles = (0..6)
        .map(|k| {
            let mut p = particle(
                &t,
                v3(
                    0.6 * l + (k % 3) as f64 * 1.05 * l,
                    0.6 * l + (k / 3) as f64 * 1.05 * l,
                    0.0,
                ),
            );
            p.orientation =
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.range(0.0, 2.0 * PI));
            p.velocity = v3(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 0.0);
            p.angular_velocity = v3(0.0, 0.0, rng.range(-100.0, 100.0));
            p
        })
        .collect();
    let mut config = settings(Material::paper(), 2e-6);
    config.planar = true;
    config.gravity = v3(0.0, -9.81, 0.0);
    let (w, h) = (3.3 * l, 2.4 * l);
    config.walls = vec![
        plane(Vector3::zeros(), Vector3::x()),
        plane(v3(w, 0.0, 0.0), -Vector3::x()),
        plane(Vector3::zeros(), Vector3::y()),
        plane(v3(0.0, h, 0.0), -Vector3::y()),
    ];
    let mut sim = build(config, particles);
    let (mut pair_steps, mut wall_steps) = (0u64, 0u64);
    for _ in 0..20_000 {
        sim.step().unwrap();
        let records = sim.contact_records();
        pair_steps += u64::from(records.iter().any(|r| r.j.is_some()));
        wall_steps += u64::from(records.iter().any(|r| r.wall.is_some()));
        for p in 0..sim.len() {
            let b = &sim.bodies[p];
            assert_eq!(b.position.z, 0.0);
            assert_eq!(b.velocity.z, 0.0);
            assert_eq!((b.angular_velocity.x, b.angular_velocity.y), (0.0, 0.0));
            assert_eq!((b.angular_momentum.x, b.angular_momentum.y), (0.0, 0.0));
            assert_eq!((b.force.z, b.torque.x, b.torque.y), (0.0, 0.0, 0.0));
            for q in [b.orientation, sim.body_orientation(p)] {
                assert_eq!((q.i, q.j), (0.0, 0.0), "particle {p}: {q:?}");
            }
        }
    }
    eprintln!("planar: {pair_steps} steps with pair contacts, {wall_steps} with wall contacts");
    assert!(pair_steps > 500 && wall_steps > 500);
}
