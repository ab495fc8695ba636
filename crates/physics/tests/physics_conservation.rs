//! Conservation laws of the integrator (kick–drift–kick translation,
//! Dullweber–Leimkuhler–McLachlan splitting for rotation).

mod support;

use granular_physics::dem::material::Material;
use granular_physics::dem::scene::Simulation;
use nalgebra::Vector3;
use support::{D, Rng, box_walls, build, cross, particle, settings, star, v3};

/// Kinetic + gravitational (zero on the floor y = 0) + elastic energy [J].
fn total_energy(sim: &Simulation) -> f64 {
    sim.kinetic_energy() + sim.potential_energy() + sim.elastic_energy()
}

/// With ηn = ηt = 0 and μ = 0 the contact force is `(kn/2) δ n` at the
/// closest points: minus the gradient of `(kn/4) δ²` (the closest-point
/// distance is differentiable with the closest points held fixed, and the
/// point, halfway along n, gives the same torque as the closest point). The
/// walls are frictionless planes. So `E = K + U_g + Σ (kn/4) δ²` is
/// conserved up to the integrator error. Velocity Verlet is symplectic: its
/// energy error does not drift but oscillates, for a harmonic contact by
/// about `(ω0 dt)²/4` of the energy in the contact (the shadow Hamiltonian's
/// offset). The stiffest pair here is two crosses, `ω0 = sqrt(kn/(2 m_ij))
/// ≈ 1.3e4 rad/s`; at the default dt = 2e-6 s `(ω0 dt)²/4 ≈ 1.7e-4`, too
/// close to the 1e-4 target, so dt = 5e-7 s (1.1e-5), a quarter of the
/// default and 1/40 of the t_col/20 limit.
///
/// The 2° parallel rules (pairs and walls) move the contact point off the
/// closest point and are not conservative; the test counts such contacts
/// (none arise in this scene).
#[test]
fn elastic_frictionless_cluster_conserves_energy() {
    let mut material = Material::paper();
    material.eta_n = 0.0;
    material.eta_t = 0.0;
    material.mu = 0.0;
    let dt = 5e-7;
    let (star, cross) = (star(4.0), cross(4.0));
    let l = 4.0 * D;
    let pitch = 1.02 * l;
    let mut rng = Rng::new(2);
    // Eight particles (stars and crosses alternating) on a 2×2×2 lattice
    // whose bounding spheres nearly touch, in a box just around it, with
    // velocities up to 2 m/s and spins up to 200 rad/s.
    let particles = (0..8)
        .map(|k| {
            let index = v3((k % 2) as f64, ((k / 2) % 2) as f64, (k / 4) as f64);
            let template = if k % 2 == 0 { &star } else { &cross };
            let mut p = particle(template, Vector3::repeat(0.51 * l) + index * pitch);
            p.orientation = rng.rotation();
            p.velocity = rng.vector(2.0);
            p.angular_velocity = rng.vector(200.0);
            p
        })
        .collect();
    let mut config = settings(material, dt);
    config.gravity = v3(0.0, -9.81, 0.0);
    config.walls = box_walls(Vector3::zeros(), Vector3::repeat(2.0 * pitch + 0.03 * l));
    let mut sim = build(config, particles);

    // Design check of the dt choice above.
    let m_cross = sim.properties[1].mass;
    let omega0 = (material.kn / m_cross).sqrt(); // kn/(2 m_ij), m_ij = m/2
    assert!((omega0 * dt).powi(2) / 4.0 < 2e-5);

    let e0 = total_energy(&sim);
    let (mut worst, mut contact_samples, mut pair_onsets, mut multi) = (0.0f64, 0u64, 0u64, 0u64);
    let mut parallel = 0u64;
    let mut active_before = 0usize;
    let sin_2deg = 2f64.to_radians().sin();
    let steps = 100_000;
    for _ in 0..steps {
        sim.step().unwrap();
        worst = worst.max((total_energy(&sim) - e0).abs());
        let records = sim.contact_records();
        contact_samples += records.len() as u64;
        let pairs = records.iter().filter(|r| r.j.is_some()).count();
        pair_onsets += pairs.saturating_sub(active_before) as u64;
        active_before = pairs;
        multi += u64::from(records.len() >= 2);
        for r in &records {
            let (sa, _) = sim.particle_elements(r.i).nth(r.a).unwrap();
            let da = sa[1] - sa[0];
            let near_parallel = match (r.j, r.b) {
                (Some(j), Some(b)) => {
                    let (sb, _) = sim.particle_elements(j).nth(b).unwrap();
                    let db = sb[1] - sb[0];
                    da.cross(&db).norm() < sin_2deg * da.norm() * db.norm()
                }
                _ => da.dot(&Vector3::from(r.normal)).abs() < sin_2deg * da.norm(),
            };
            parallel += u64::from(near_parallel);
        }
    }
    let drift = (total_energy(&sim) - e0) / e0;
    eprintln!(
        "E0 = {e0:.4e} J (K0 = {:.4e}), drift after {steps} steps {drift:+.3e}, worst deviation {:.3e}; \
         {:.2} contacts per step, {pair_onsets} pair contact onsets, {multi} steps with ≥ 2 contacts, {parallel} near-parallel contact-steps",
        sim.kinetic_energy(),
        worst / e0,
        contact_samples as f64 / steps as f64
    );
    // The scene is busy: contacts most of the time, many collisions,
    // simultaneous contacts.
    assert!(contact_samples as f64 / steps as f64 > 0.5);
    assert!(pair_onsets >= 20, "{pair_onsets}");
    assert!(multi >= 1000, "{multi}");
    assert_eq!(
        parallel, 0,
        "a 2° parallel rule (not conservative) was active"
    );
    assert!(drift.abs() < 1e-4, "relative energy drift {drift}");
    assert!(
        worst / e0 < 1e-4,
        "relative energy deviation {}",
        worst / e0
    );
}

/// Precession angle of the figure axis about L [rad] and the largest
/// change of the nutation cosine, after `steps` steps of `dt`.
struct Precession {
    angle: f64,
    rate: f64,
    time: f64,
    nutation_change: f64,
    momentum_change: f64,
    omega: f64,
}

/// A free cross, a symmetric top: I1 = I2 (in-plane axes x, y) ≠ I3 (plane
/// normal z). Its body z axis is the figure axis.
fn spin_cross(dt: f64, steps: u64) -> Precession {
    let template = cross(3.0);
    let mut p = particle(&template, Vector3::zeros());
    p.orientation = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1);
    // ω with components along and across the figure axis.
    p.angular_velocity = p.orientation * v3(60.0, 0.0, 100.0);
    let mut sim = build(settings(Material::paper(), dt), vec![p]);
    let moments = sim.properties[0].moments;
    assert!((moments.x - moments.y).abs() <= 1e-8 * moments.x);
    assert!((moments.z - moments.x).abs() > 0.5 * moments.x);

    let l0 = sim.bodies[0].angular_momentum;
    let axis = l0.normalize();
    let figure = |sim: &Simulation| sim.body_orientation(0) * Vector3::z();
    let e3 = figure(&sim);
    let cos_nutation = e3.dot(&axis);
    // Basis of the plane normal to L.
    let b1 = (e3 - axis * cos_nutation).normalize();
    let b2 = axis.cross(&b1);
    let (mut angle, mut last, mut nutation_change) = (0.0f64, 0.0f64, 0.0f64);
    let omega = sim.bodies[0].angular_velocity.norm();
    for _ in 0..steps {
        sim.step().unwrap();
        let e3 = figure(&sim);
        nutation_change = nutation_change.max((e3.dot(&axis) - cos_nutation).abs());
        let phi = e3.dot(&b2).atan2(e3.dot(&b1));
        let mut delta = phi - last;
        delta -= std::f64::consts::TAU * (delta / std::f64::consts::TAU).round();
        angle += delta;
        last = phi;
    }
    let l = sim.bodies[0].angular_momentum;
    Precession {
        angle,
        // Symmetric top: ω = L/I1 + (1/I3 − 1/I1)(L·e3) e3, so
        // ė3 = ω × e3 = (L/I1) × e3: e3 turns about L at Ω = |L|/I1.
        rate: l0.norm() / moments.x,
        time: sim.time,
        nutation_change,
        momentum_change: (l - l0).norm() / l0.norm(),
        omega,
    }
}

/// Torque-free symmetric top: L is conserved in the world frame and the
/// figure axis precesses about it at Ω = |L|/I1, with a second-order error.
#[test]
fn torque_free_cross_precesses_at_l_over_i1() {
    let dt = 5e-6;
    let coarse = spin_cross(dt, 100_000);
    let fine = spin_cross(0.5 * dt, 200_000);
    for (name, run, h) in [("dt", &coarse, dt), ("dt/2", &fine, 0.5 * dt)] {
        let expected = run.rate * run.time;
        let error = run.angle - expected;
        // O(dt²) phase error of the splitting: a symmetric (Strang)
        // composition's phase error per radian turned is C (|ω| dt)² with C
        // of order 1/12; bound it with C = 1 (|ω| dt ≈ 6e-4 here).
        let bound = (run.omega * h).powi(2) * expected;
        eprintln!(
            "{name}: precession {:.9} rad over {:.3} s, Ω T = {expected:.9} rad, error {error:+.3e} (bound {bound:.2e}), \
             nutation cosine change {:.2e}, |ΔL|/|L| = {:.1e}",
            run.angle, run.time, run.nutation_change, run.momentum_change
        );
        assert!(
            run.momentum_change <= 1e-9,
            "L changed by {}",
            run.momentum_change
        );
        assert!(error.abs() <= bound, "precession error {error} rad");
        // The angle between the figure axis and L is a constant of motion.
        assert!(run.nutation_change < 1e-7, "{}", run.nutation_change);
    }
    // Second order: halving dt divides the error by 4.
    let ratio = (coarse.angle - coarse.rate * coarse.time) / (fine.angle - fine.rate * fine.time);
    eprintln!("error ratio dt : dt/2 = {ratio:.3}");
    assert!((3.5..4.5).contains(&ratio), "error ratio {ratio}");
}
