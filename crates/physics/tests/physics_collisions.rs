//! Binary collisions against the contact law of docs/spec.md §3.
//!
//! Normal law: `Fn = max(0, (kn/2) δ − ηn sqrt(2 m_ij kn) vn)`, `vn = −δ̇`.
//! Along the normal `m_ij δ̈ = −Fn`, so while the force is positive
//!
//!   δ̈ + 2 ηn ω0 δ̇ + ω0² δ = 0,   ω0² = kn / (2 m_ij),
//!
//! because `ηn sqrt(2 m_ij kn)/m_ij = 2 ηn sqrt(kn/(2 m_ij))`: the damping
//! ratio is exactly ηn. With δ(0) = 0, δ̇(0) = v0:
//! `δ = (v0/ωd) e^{−ηn ω0 t} sin(ωd t)`, `ωd = ω0 sqrt(1 − ηn²)`. Each time
//! derivative of `e^{−ζω0 t} sin(ωd t)` multiplies by ω0 and adds the phase
//! `φ = π/2 + arcsin ηn` (cos φ = −ηn, sin φ = sqrt(1 − ηn²)), so
//! `δ̈ ∝ sin(ωd t + π + 2 arcsin ηn)`. The force `−m_ij δ̈` first returns to
//! zero at
//!
//!   ωd t* = π − 2 arcsin ηn,
//!
//! where `δ̇(t*) = −v0 e^{−ηn ω0 t*}` (the phase there is `3π/2 − arcsin ηn`,
//! `sin = −sqrt(1 − ηn²)`). After t* the clipped force stays zero (δ keeps
//! shrinking at the constant rate, so `(kn/2) δ + c δ̇` stays negative) and the
//! surfaces separate with that speed:
//!
//!   e_clip = exp(−ηn (π − 2 arcsin ηn) / sqrt(1 − ηn²)) = 0.571 740 (ηn = 0.2),
//!
//! not the unclipped Eq. 7 value `exp(−π ηn / sqrt(1 − ηn²)) = 0.526 6`.
//!
//! Integration error: kick–drift–kick evaluates the damping with the
//! half-step velocity and the dashpot switches on at a step boundary; both
//! are first order in `ηn ω0 dt` (bound derived in `check_impact`), with a
//! sign that depends on where the step grid falls, so e is checked against
//! the bound at four resolutions and to 1e-3 at t_col/3200. (At t_col/200
//! the sphere pair is off by 1.3e-3.)

mod support;

use std::f64::consts::PI;

use granular_physics::dem::material::Material;
use granular_physics::dem::scene::Simulation;
use nalgebra::Vector3;
use support::{D, build, pair_records, particle, plane, settings, sphere, v3};

/// Clipped-law restitution coefficient (derivation at the top).
fn e_clip(eta: f64) -> f64 {
    (-eta * (PI - 2.0 * eta.asin()) / (1.0 - eta * eta).sqrt()).exp()
}

/// Duration of non-zero normal force, `t* = (π − 2 arcsin ηn)/ωd` [s].
fn force_duration(m: &Material, m_ij: f64) -> f64 {
    let omega0 = (m.kn / (2.0 * m_ij)).sqrt();
    let omega_d = omega0 * (1.0 - m.eta_n * m.eta_n).sqrt();
    (PI - 2.0 * m.eta_n.asin()) / omega_d
}

/// Outcome of one collision run.
struct Impact {
    /// Normal relative speed after / before.
    restitution: f64,
    /// Steps (after the step was taken) with a positive normal force.
    force_steps: u64,
    /// Steps with a positive overlap.
    contact_steps: u64,
    dt: f64,
}

/// Step until the contact has opened and stayed open for 10 steps.
/// `normal_speed` is the surfaces' separation speed along the normal
/// (negative while approaching).
fn run_impact(mut sim: Simulation, normal_speed: impl Fn(&Simulation) -> f64) -> Impact {
    let before = normal_speed(&sim);
    assert!(before < 0.0);
    let (mut force_steps, mut contact_steps, mut open_for) = (0u64, 0u64, 0u64);
    let mut touched = false;
    for _ in 0..1_000_000 {
        sim.step().unwrap();
        let records = sim.contact_records();
        if records.is_empty() {
            open_for += 1;
            if touched && open_for >= 10 {
                break;
            }
            continue;
        }
        assert_eq!(records.len(), 1);
        touched = true;
        open_for = 0;
        contact_steps += 1;
        if records[0].normal_force > 0.0 {
            force_steps += 1;
        }
    }
    assert!(touched && open_for >= 10, "the collision never ended");
    Impact {
        restitution: -normal_speed(&sim) / before,
        force_steps,
        contact_steps,
        dt: sim.settings.dt,
    }
}

/// Two equal spheres approaching along x at relative speed 1 m/s.
fn sphere_pair(steps_per_tcol: f64) -> (Impact, Material, f64) {
    let material = Material::paper();
    let s = sphere();
    let m = s.mass(material.density, 1.0);
    let m_ij = 0.5 * m;
    let dt = material.collision_time(m_ij) / steps_per_tcol;
    let r = 0.5 * D;
    let mut a = particle(&s, v3(-r - 1e-6, 0.0, 0.0));
    a.velocity = v3(0.5, 0.0, 0.0);
    let mut b = particle(&s, v3(r + 1e-6, 0.0, 0.0));
    b.velocity = v3(-0.5, 0.0, 0.0);
    let sim = build(settings(material, dt), vec![a, b]);
    let impact = run_impact(sim, |s| s.bodies[1].velocity.x - s.bodies[0].velocity.x);
    (impact, material, m_ij)
}

/// A sphere hitting the plane y = 0 at 1 m/s (wall: m_ij = m).
fn sphere_wall(steps_per_tcol: f64) -> (Impact, Material, f64) {
    let material = Material::paper();
    let s = sphere();
    let m = s.mass(material.density, 1.0);
    let dt = material.collision_time(m) / steps_per_tcol;
    let mut a = particle(&s, v3(0.0, 0.5 * D + 1e-6, 0.0));
    a.velocity = v3(0.0, -1.0, 0.0);
    let mut config = settings(material, dt);
    config.walls = vec![plane(Vector3::zeros(), v3(0.0, 1.0, 0.0))];
    let sim = build(config, vec![a]);
    let impact = run_impact(sim, |s| s.bodies[0].velocity.y);
    (impact, material, m)
}

fn check_impact(name: &str, run: fn(f64) -> (Impact, Material, f64)) {
    let material = Material::paper();
    let predicted = e_clip(material.eta_n);
    // 0.571 740 for ηn = 0.2; the unclipped Eq. 7 value would be 0.526 6.
    assert!((predicted - 0.571_740).abs() < 1e-6, "{predicted}");
    let unclipped = (-PI * material.eta_n / (1.0 - material.eta_n.powi(2)).sqrt()).exp();
    assert!((unclipped - 0.526_6).abs() < 1e-4, "{unclipped}");
    for steps_per_tcol in [400.0, 800.0, 1600.0, 3200.0] {
        let (impact, material, m_ij) = run(steps_per_tcol);
        let omega0 = (material.kn / (2.0 * m_ij)).sqrt();
        // First-order error bound, relative to the impulse m_ij v0 (c/m_ij =
        // 2 ηn ω0): the dashpot sees the half-step velocity, a lag of dt/2,
        // worth at most c (dt/2)(1 + e) v0 over the collision, i.e.
        // ηn ω0 dt (1 + e); it switches on (at c v0) at a step boundary, up
        // to dt late or early: 2 ηn ω0 dt. The force is continuous where it
        // clips to zero (second order). Total (3 + e) ηn ω0 dt.
        let bound = (3.0 + predicted) * material.eta_n * omega0 * impact.dt;
        let error = impact.restitution - predicted;
        eprintln!(
            "{name}: dt = t_col/{steps_per_tcol}: e = {:.7}, e_clip = {predicted:.7}, error {error:+.2e}, bound {bound:.2e}",
            impact.restitution
        );
        assert!(
            error.abs() <= bound,
            "{name}: e = {} vs e_clip = {predicted} at dt = t_col/{steps_per_tcol}",
            impact.restitution
        );
        if steps_per_tcol < 3200.0 {
            continue;
        }
        // At t_col/3200 the bound is 5e-4: e matches e_clip to better than
        // 1e-3, and is 0.045 away from the unclipped value.
        assert!(error.abs() < 1e-3);

        // Force duration t* against the count of steps with Fn > 0 (one
        // step of resolution at each end).
        let t_star = force_duration(&material, m_ij);
        let t_col = material.collision_time(m_ij);
        let measured = impact.force_steps as f64 * impact.dt;
        eprintln!(
            "{name}: force for {measured:.5e} s, t* = {t_star:.5e} s, t*/t_col = {:.4}, overlap for {:.5e} s",
            t_star / t_col,
            impact.contact_steps as f64 * impact.dt
        );
        assert!(
            (measured - t_star).abs() <= 2.0 * impact.dt,
            "{name}: force lasted {measured} s, t* = {t_star} s"
        );
        // The t_col of docs/spec.md §3 assumes the spring kn; the contact spring is kn/2, so
        // t*/t_col = √2 (π − 2 arcsin ηn)/π = 1.2329 for ηn = 0.2.
        let ratio = 2f64.sqrt() * (PI - 2.0 * material.eta_n.asin()) / PI;
        assert!((t_star / t_col - ratio).abs() < 1e-12);
        assert!((ratio - 1.2329).abs() < 1e-4, "{ratio}");
        // The overlap outlives the force: after t* the surfaces still
        // interpenetrate while the clipped force is zero. δ falls linearly
        // from δ(t*) at the separation speed e v0, and (kn/2) δ(t*) =
        // c e v0, so that stretch lasts c/(kn/2) = 2 ηn sqrt(2 m_ij/kn) =
        // 2 ηn/ω0.
        let open = (impact.contact_steps - impact.force_steps) as f64 * impact.dt;
        let expected_open = 2.0 * material.eta_n / omega0;
        eprintln!("{name}: zero-force overlap for {open:.4e} s, predicted {expected_open:.4e} s");
        assert!((open - expected_open).abs() <= 2.0 * impact.dt);
    }
}

#[test]
fn head_on_sphere_pair_restitution_is_e_clip() {
    check_impact("sphere–sphere", sphere_pair);
}

#[test]
fn sphere_on_plane_restitution_is_e_clip() {
    check_impact("sphere–wall", sphere_wall);
}

/// Per-step sums over the force evaluations of one contact: each step's
/// force enters two half kicks, so a particle's momentum changes by exactly
/// `Σ F dt` over a collision that starts and ends with zero force.
#[derive(Default)]
struct Impulses {
    /// Σ Fn dt along the (slowly turning) normal [N s].
    normal: f64,
    /// Σ Ft dt, tangential force on the moving sphere j [N s].
    tangential: Vector3<f64>,
    /// Σ |Ft| dt [N s].
    tangential_magnitude: f64,
    /// Σ (kn/2) δ dt, the spring part of the normal impulse [N s].
    spring: f64,
    /// Σ F dt, total contact force on j [N s].
    force: Vector3<f64>,
    /// Σ (contact point − centre of j) × F dt [N m s].
    angular: Vector3<f64>,
    /// Steps at the Coulomb cap |Ft| = μ (kn/2) δ, and steps in contact.
    capped_steps: u64,
    contact_steps: u64,
    /// Largest overlap [m] and turn of the normal [rad].
    max_overlap: f64,
    normal_turn: f64,
}

/// A sphere (index 1) grazing a fixed sphere (index 0) from above with
/// velocity `(tangential, −normal, 0)`; returns the impulses, the
/// simulation after the collision, and the initial velocity.
fn oblique_impact(tangential: f64, normal: f64) -> (Impulses, Simulation, Material) {
    let material = Material::paper();
    let s = sphere();
    let m = s.mass(material.density, 1.0);
    // A fixed partner has infinite mass: m_ij = m.
    let dt = material.collision_time(m) / 3200.0;
    let mut anchor = particle(&s, Vector3::zeros());
    anchor.fixed = true;
    let mut ball = particle(&s, v3(0.0, D + 1e-9, 0.0));
    ball.velocity = v3(tangential, -normal, 0.0);
    let mut sim = build(settings(material, dt), vec![anchor, ball]);
    let mut acc = Impulses::default();
    let mut touched = false;
    for _ in 0..1_000_000 {
        sim.step().unwrap();
        let records = pair_records(&sim);
        if records.is_empty() {
            if touched {
                break;
            }
            continue;
        }
        touched = true;
        let r = &records[0];
        assert_eq!((records.len(), r.i, r.j), (1, 0, Some(1)));
        let normal = Vector3::from(r.normal);
        let ft = Vector3::from(r.tangential_force);
        let cap = material.mu * 0.5 * material.kn * r.overlap;
        acc.contact_steps += 1;
        if (ft.norm() - cap).abs() <= 1e-12 * cap {
            acc.capped_steps += 1;
        }
        assert!(ft.norm() <= cap * (1.0 + 1e-12), "above the cap");
        assert!(ft.dot(&normal).abs() <= 1e-12 * ft.norm().max(1e-300));
        acc.normal += r.normal_force * dt;
        acc.tangential += ft * dt;
        acc.tangential_magnitude += ft.norm() * dt;
        acc.spring += 0.5 * material.kn * r.overlap * dt;
        let force = normal * r.normal_force + ft;
        acc.force += force * dt;
        acc.angular += (Vector3::from(r.point) - sim.bodies[1].position).cross(&force) * dt;
        acc.max_overlap = acc.max_overlap.max(r.overlap);
        acc.normal_turn = acc.normal_turn.max(normal.angle(&Vector3::y()));
    }
    assert!(touched && pair_records(&sim).is_empty());
    (acc, sim, material)
}

/// Gross sliding throughout. Contact-point slip speed of a sphere on a
/// fixed one changes by `J_t/m + R² J_t/I = 3.5 J_t/m`, and `J_t ≤ μ J_n =
/// μ (1 + e) m v_n`, so with `v_t = 5 v_n > 3.5 · 0.5 · 1.57 v_n = 2.75 v_n`
/// the slip never reverses: every step sits at the cap.
///
/// What holds exactly: `|Ft| = μ (kn/2) δ` every step, so `|J_t| = μ S`
/// with `S = ∫ (kn/2) δ dt` the spring impulse. The normal impulse differs
/// from S by the dashpot and the clipping: `J_n = ∫_0^{t*} ((kn/2) δ + c δ̇)
/// dt = S(0, t*) + c δ*`, δ* = δ(t*); after t* the force is zero while δ
/// falls linearly at the speed e v0 from δ*, adding `S(t*, end) = (kn/2)
/// δ*²/(2 e v0) = c δ*/2` (using `(kn/2) δ* = c e v0`, zero force at t*). So
/// `J_n − S = c δ*/2 = c² e v0/kn = 2 ηn² m_ij e v0`, and with `J_n = m_ij
/// (1 + e) v0`:
///
///   |J_t| / (μ J_n) = S / J_n = 1 − 2 ηn² e / (1 + e) = 0.970 9 (ηn = 0.2).
///
/// (The cap lets friction act while the clipped normal force is zero, so
/// locally |Ft| > μ Fn in the restitution phase; over the collision it
/// stays below μ J_n.)
#[test]
fn oblique_sliding_impact_tangential_impulse_and_spin() {
    // Small speeds keep the pair's relative path straight: the normal turns
    // by v_t t_c / (2R) ≈ 1e-4 rad, and the centripetal term v_t²/(2R) is
    // 2e-4 of the contact deceleration (ω0 v_n).
    let (v_t, v_n) = (5e-3, 1e-3);
    let (acc, sim, material) = oblique_impact(v_t, v_n);
    let ball = &sim.bodies[1];
    let m = sim.properties[1].mass;
    let r = 0.5 * D;

    assert_eq!(
        acc.capped_steps, acc.contact_steps,
        "not sliding throughout"
    );
    // Exact on the spring basis: Σ |Ft| dt = μ Σ (kn/2) δ dt.
    assert!((acc.tangential_magnitude - material.mu * acc.spring).abs() <= 1e-12 * acc.spring);
    // The slip direction (+x) is fixed, so the vector sum has the same size.
    assert!(
        (acc.tangential.norm() - acc.tangential_magnitude).abs() <= 1e-6 * acc.tangential_magnitude
    );
    assert!(acc.tangential.x < 0.0, "friction must oppose the slip");

    // The momentum change is the recorded impulse (round-off only).
    let dp = (ball.velocity - v3(v_t, -v_n, 0.0)) * m;
    assert!(
        (dp - acc.force).norm() <= 1e-9 * acc.force.norm(),
        "{dp} vs {}",
        acc.force
    );

    let e = ball.velocity.y / v_n;
    let predicted = 1.0 - 2.0 * material.eta_n.powi(2) * e / (1.0 + e);
    let ratio = acc.tangential.norm() / (material.mu * acc.normal);
    eprintln!(
        "sliding: e = {e:.6}, |J_t|/(μ J_n) = {ratio:.6}, predicted {predicted:.6}, δmax = {:.3e} m, normal turned {:.2e} rad",
        acc.max_overlap, acc.normal_turn
    );
    assert!((e - e_clip(material.eta_n)).abs() < 1e-3, "e = {e}");
    assert!((predicted - 0.9709).abs() < 1e-3);
    assert!(
        (ratio - predicted).abs() < 1e-3,
        "ratio {ratio} vs {predicted}"
    );

    // Spin: Δω = (−R n) × J_t / I, I = 2/5 m R² (the lever arm is R − δ/2,
    // a 1e-5 correction; the normal turned by 1e-4 rad).
    let inertia = 0.4 * m * r * r;
    let moments = sim.properties[1].moments;
    for k in 0..3 {
        assert!((moments[k] - inertia).abs() <= 1e-6 * inertia, "{moments}");
    }
    let predicted_spin = (-Vector3::y() * r).cross(&acc.tangential) / inertia;
    eprintln!(
        "sliding: ω = {:.6e} rad/s, predicted {:.6e}",
        ball.angular_velocity.z, predicted_spin.z
    );
    assert!(
        (ball.angular_velocity - predicted_spin).norm() <= 1e-3 * predicted_spin.norm(),
        "{} vs {predicted_spin}",
        ball.angular_velocity
    );
    // And the spin is exactly the recorded forces' moment about the centre.
    let from_torque = acc.angular / moments[2];
    assert!((ball.angular_velocity - from_torque).norm() <= 1e-9 * from_torque.norm());
    // Rolling forward: clockwise about z.
    assert!(ball.angular_velocity.z < 0.0);
}

/// Sticking: a slip speed far below the 2.75 v_n gross-sliding threshold
/// is stopped by the tangential spring, so the contact leaves the cap and
/// |J_t| < μ J_n (indeed < μ S).
#[test]
fn oblique_sticking_impact_stays_below_coulomb() {
    let (acc, sim, material) = oblique_impact(1e-4, 1e-3);
    let ratio = acc.tangential.norm() / (material.mu * acc.normal);
    eprintln!(
        "sticking: |J_t|/(μ J_n) = {ratio:.4}, capped {} of {} steps, ω = {:.3e}",
        acc.capped_steps, acc.contact_steps, sim.bodies[1].angular_velocity.z
    );
    assert!(acc.capped_steps < acc.contact_steps / 2, "mostly sliding");
    assert!(acc.tangential.norm() < material.mu * acc.spring);
    assert!(ratio < 1.0);
}
