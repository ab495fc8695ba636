//! Checks of a simulation's settings and particles before anything runs:
//! one message per problem, with the numbers.

use super::{ConfigError, ParticleInit, Settings};

/// Every problem with the settings and particles, one message each.
pub(super) fn check_settings(
    settings: &Settings,
    particles: &[ParticleInit],
) -> Result<(), ConfigError> {
    let mut problems = settings.material.problems();
    let dt = settings.dt;
    if !(dt.is_finite() && dt > 0.0) {
        problems.push(format!("dt = {dt} s must be positive"));
    }
    if !settings.gravity.iter().all(|g| g.is_finite()) {
        problems.push("gravity must be finite".into());
    }
    if settings.threads == 0 {
        problems.push("threads must be at least 1".into());
    }
    if let Some(skin) = settings.skin
        && !(skin.is_finite() && skin > 0.0)
    {
        problems.push(format!("skin = {skin} m must be positive"));
    }
    for (k, w) in settings.walls.iter().enumerate() {
        problems.extend(w.problems(k));
    }
    for (k, p) in particles.iter().enumerate() {
        problems.extend(particle_problems(k, p, settings.planar));
    }
    if problems.is_empty() {
        problems.extend(time_step_problem(settings, particles));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(ConfigError(problems))
    }
}

pub(super) fn particle_problems(k: usize, p: &ParticleInit, planar: bool) -> Vec<String> {
    let mut out = Vec::new();
    if !(p.scale.is_finite() && p.scale > 0.0) {
        out.push(format!(
            "particles[{k}].scale = {} must be positive",
            p.scale
        ));
    }
    let vectors = [
        ("position", &p.position),
        ("velocity", &p.velocity),
        ("angular_velocity", &p.angular_velocity),
    ];
    for (name, v) in vectors {
        if !v.iter().all(|c| c.is_finite()) {
            out.push(format!("particles[{k}].{name} must be finite"));
        }
    }
    if planar {
        let q = p.orientation.quaternion();
        if q.i != 0.0 || q.j != 0.0 {
            out.push(format!(
                "particles[{k}].orientation must be a rotation about z in planar mode ([w, 0, 0, z])"
            ));
        }
        if p.velocity.z != 0.0 || p.angular_velocity.x != 0.0 || p.angular_velocity.y != 0.0 {
            out.push(format!(
                "particles[{k}]: planar mode needs velocity z = 0 and angular_velocity x = y = 0"
            ));
        }
    }
    out
}

/// docs/spec.md §3: `dt ≤ t_col/20` for the lightest pair (two of the lightest
/// particles: `m_ij = m_min/2`).
pub(super) fn time_step_problem(settings: &Settings, particles: &[ParticleInit]) -> Option<String> {
    let rho = settings.material.density;
    let lightest = particles
        .iter()
        .map(|p| p.template.mass(rho, p.scale))
        .fold(f64::INFINITY, f64::min);
    if !lightest.is_finite() {
        return None;
    }
    let m_ij = 0.5 * lightest;
    let t_col = settings.material.collision_time(m_ij);
    let limit = t_col / 20.0;
    (settings.dt > limit).then(|| {
        format!(
            "dt = {:.3e} s exceeds t_col/20 = {limit:.3e} s (t_col = π/sqrt((kn/m_ij)(1 − η_n²)) = {t_col:.3e} s for the lightest pair, m_ij = {m_ij:.3e} kg): use dt ≤ {limit:.3e} s",
            settings.dt
        )
    })
}
