//! Material parameters of the contact law (docs/spec.md §3, paper Table I).

use serde::{Deserialize, Serialize};

/// Gravitational acceleration [m/s²] (the paper's `g`; the study's runs
/// pull along `−y`).
pub const GRAVITY: f64 = 9.81;

/// Contact-law and particle parameters, SI units. Defaults are the paper's
/// Table I ([`Material::paper`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Material {
    /// Particle density ρ [kg/m³].
    pub density: f64,
    /// Normal stiffness k_n [N/m]; the spring acting in a contact is k_n/2.
    pub kn: f64,
    /// Tangential stiffness k_t [N/m]; the spring acting in a contact is k_t/2.
    pub kt: f64,
    /// Normal damping factor η_n [-] (the damping ratio of the contact).
    pub eta_n: f64,
    /// Tangential damping factor η_t [-].
    pub eta_t: f64,
    /// Particle–particle friction coefficient μ [-].
    pub mu: f64,
    /// Particle–wall friction coefficient μ_w [-]; walls are frictionless
    /// (docs/spec.md §3), so only 0 is accepted.
    pub mu_wall: f64,
    /// Nominal element diameter d_p [m].
    pub diameter: f64,
}

impl Material {
    /// The paper's Table I.
    pub const fn paper() -> Self {
        Material {
            density: 1000.0,
            kn: 1e5,
            kt: 5e4,
            eta_n: 0.2,
            eta_t: 0.2,
            mu: 0.5,
            mu_wall: 0.0,
            diameter: 0.005,
        }
    }

    /// Every problem with the parameters, one message each (empty if valid).
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        let positive = [
            ("density", self.density),
            ("kn", self.kn),
            ("kt", self.kt),
            ("diameter", self.diameter),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                out.push(format!(
                    "material.{name} = {value} must be positive and finite"
                ));
            }
        }
        for (name, value) in [("eta_n", self.eta_n), ("eta_t", self.eta_t)] {
            if !(value.is_finite() && (0.0..1.0).contains(&value)) {
                out.push(format!(
                    "material.{name} = {value} must lie in [0, 1) (an underdamped contact)"
                ));
            }
        }
        if !(self.mu.is_finite() && self.mu >= 0.0) {
            out.push(format!("material.mu = {} must be ≥ 0", self.mu));
        }
        if self.mu_wall != 0.0 {
            out.push(format!(
                "material.mu_wall = {} is not supported: walls are frictionless (docs/spec.md §3), set it to 0",
                self.mu_wall
            ));
        }
        out
    }

    /// The collision time of docs/spec.md §3 (paper Eq. 6),
    /// `t_col = π / sqrt((k_n/m_ij)(1 − η_n²))` [s] for
    /// a pair of effective mass `m_ij` [kg]. Note that the contact spring is
    /// `k_n/2`, so the force of a real collision lasts about `√2 · t_col`
    /// (see `docs/physics.md`); the rule `dt ≤ t_col/20` is therefore
    /// conservative by that factor.
    pub fn collision_time(&self, effective_mass: f64) -> f64 {
        std::f64::consts::PI / ((self.kn / effective_mass) * (1.0 - self.eta_n * self.eta_n)).sqrt()
    }
}

impl Default for Material {
    fn default() -> Self {
        Material::paper()
    }
}
