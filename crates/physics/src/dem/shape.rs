//! Particle templates: sphere, cross and star clusters of spherocylinders
//! (docs/spec.md §2) with the mass properties of their union.
//!
//! A template is built once per (shape, L/d, d) and describes the particle of
//! size factor `s = 1`; a particle of size factor `s` has its lengths scaled
//! by `s`, its mass by `s³` and its inertia by `s⁵`.

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::geometry::ShapeKind;
use crate::geometry::union::{
    MAX_ASPECT_RATIO, aspect_ratio_for_sphericity, sphericity, sphericity_range, union_geometry,
};

/// Nominal element diameter of the study, `d_p` [m] (docs/spec.md §2).
pub const PAPER_DIAMETER: f64 = 0.005;

/// Aspect ratio below which an arm's straight part can touch another
/// particle's straight part nowhere, for each shape (derived in
/// `docs/physics.md`, "Geometric Ψ_crit"): crosses in their plane need
/// `(L − d)/2 > d`, i.e. `L/d > 3`; stars need `(L − d)/2 > d/√2`, i.e.
/// `L/d > 1 + √2`. `None` for spheres, which have no straight part.
pub fn critical_aspect_ratio(kind: ShapeKind) -> Option<f64> {
    match kind {
        ShapeKind::Sphere => None,
        ShapeKind::Cross => Some(3.0),
        ShapeKind::Star => Some(1.0 + std::f64::consts::SQRT_2),
    }
}

/// Geometric Ψ_crit (docs/spec.md §7): the sphericity at [`critical_aspect_ratio`].
pub fn critical_sphericity(kind: ShapeKind) -> Option<f64> {
    critical_aspect_ratio(kind).map(|a| sphericity(kind, a))
}

/// One spherocylinder of a cluster: the segment `start`–`end` and the radius,
/// in the body frame [m].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Element {
    pub start_body: Vector3<f64>,
    pub end_body: Vector3<f64>,
    pub radius: f64,
}

/// Why a shape cannot be built from the requested parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    #[error("Ψ = {psi} is out of reach for a {kind}: choose Ψ in [{min:.4}, {max:.4}]")]
    SphericityOutOfRange {
        kind: ShapeKind,
        psi: f64,
        min: f64,
        max: f64,
    },
    #[error(
        "aspect ratio L/d = {aspect_ratio} is impossible for a {kind}: choose L/d in [1, {max}] (a sphere has exactly 1)"
    )]
    AspectRatioOutOfRange {
        kind: ShapeKind,
        aspect_ratio: f64,
        max: f64,
    },
    #[error("element diameter {0} m must be positive and finite")]
    BadDiameter(f64),
}

/// A particle shape of size factor 1: elements, union geometry and the mass
/// properties per unit density.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeTemplate {
    pub kind: ShapeKind,
    /// Sphericity Ψ of the union [-].
    pub psi: f64,
    /// Tip-to-tip arm length over element diameter, `L/d` [-].
    pub aspect_ratio: f64,
    /// Element diameter `d` [m].
    pub diameter: f64,
    /// Spherocylinders in the body frame (centre of mass at the origin).
    pub elements: Vec<Element>,
    /// Union volume [m³].
    pub volume: f64,
    /// Union surface area [m²].
    pub surface_area: f64,
    /// Inertia tensor per unit density about the centre of mass, body frame [m⁵].
    pub inertia_per_density: Matrix3<f64>,
}

impl ShapeTemplate {
    /// Build from the aspect ratio `L/d` (exactly 1 for a sphere).
    pub fn from_aspect_ratio(
        kind: ShapeKind,
        aspect_ratio: f64,
        diameter: f64,
    ) -> Result<Self, ShapeError> {
        check_diameter(diameter)?;
        let reachable = match kind {
            ShapeKind::Sphere => aspect_ratio == 1.0,
            _ => (1.0..=MAX_ASPECT_RATIO).contains(&aspect_ratio),
        };
        if !reachable {
            return Err(ShapeError::AspectRatioOutOfRange {
                kind,
                aspect_ratio,
                max: if kind == ShapeKind::Sphere {
                    1.0
                } else {
                    MAX_ASPECT_RATIO
                },
            });
        }
        Ok(Self::build(kind, aspect_ratio, diameter))
    }

    /// Build from the sphericity Ψ (inverting Ψ(L/d) of the union).
    pub fn from_sphericity(kind: ShapeKind, psi: f64, diameter: f64) -> Result<Self, ShapeError> {
        check_diameter(diameter)?;
        let (min, max) = sphericity_range(kind);
        let out_of_range = || ShapeError::SphericityOutOfRange {
            kind,
            psi,
            min,
            max,
        };
        let aspect_ratio = match kind {
            // Ψ = 1 is the only sphere; accept round-off of a written "1.0".
            ShapeKind::Sphere if (psi - 1.0).abs() <= 1e-12 => 1.0,
            ShapeKind::Sphere => return Err(out_of_range()),
            _ => aspect_ratio_for_sphericity(kind, psi).ok_or_else(out_of_range)?,
        };
        Ok(Self::build(kind, aspect_ratio, diameter))
    }

    fn build(kind: ShapeKind, aspect_ratio: f64, diameter: f64) -> Self {
        let unit = union_geometry(kind, aspect_ratio);
        let d = diameter;
        let [mx, my, mz] = unit.second_moments.map(|m| m * d.powi(5));
        // I_xx = ∫(y² + z²) dV etc.; off-diagonal terms vanish by the
        // reflection symmetries of every shape.
        let inertia_per_density = Matrix3::from_diagonal(&Vector3::new(my + mz, mx + mz, mx + my));
        ShapeTemplate {
            kind,
            psi: sphericity(kind, aspect_ratio),
            aspect_ratio,
            diameter,
            elements: arm_elements(kind, aspect_ratio, diameter),
            volume: unit.volume * d.powi(3),
            surface_area: unit.surface_area * d.powi(2),
            inertia_per_density,
        }
    }

    /// Tip-to-tip arm length `L` [m].
    pub fn length(&self) -> f64 {
        self.aspect_ratio * self.diameter
    }

    /// Mass of a particle of density `rho` [kg/m³] and size factor `s` [kg].
    pub fn mass(&self, rho: f64, s: f64) -> f64 {
        rho * self.volume * s.powi(3)
    }

    /// Body-frame inertia tensor about the centre of mass [kg m²].
    pub fn inertia(&self, rho: f64, s: f64) -> Matrix3<f64> {
        self.inertia_per_density * (rho * s.powi(5))
    }

    /// Radius of the smallest origin-centred sphere that holds the particle
    /// of size factor 1 [m]: half the tip-to-tip length.
    pub fn bounding_radius(&self) -> f64 {
        0.5 * self.length()
    }

    /// Interlocking distance over `L` (paper Table II): crosses
    /// `D1/L = sqrt(d² + ((L + d)/2)²)/L`, stars `J1/L = √3 d/L`, spheres 1.
    pub fn interlock_distance_over_length(&self) -> f64 {
        let (d, l) = (self.diameter, self.length());
        match self.kind {
            ShapeKind::Sphere => 1.0,
            ShapeKind::Cross => (d * d + (0.5 * (l + d)).powi(2)).sqrt() / l,
            ShapeKind::Star => 3f64.sqrt() * d / l,
        }
    }
}

fn check_diameter(diameter: f64) -> Result<(), ShapeError> {
    if diameter.is_finite() && diameter > 0.0 {
        Ok(())
    } else {
        Err(ShapeError::BadDiameter(diameter))
    }
}

/// Arms along the body axes `x`, `y` (cross) and `z` (star), each a segment of
/// half-length `(L − d)/2` centred on the origin.
fn arm_elements(kind: ShapeKind, aspect_ratio: f64, diameter: f64) -> Vec<Element> {
    let half = 0.5 * (aspect_ratio - 1.0) * diameter;
    (0..kind.element_count())
        .map(|axis| {
            let mut tip = Vector3::zeros();
            tip[axis] = half;
            Element {
                start_body: -tip,
                end_body: tip,
                radius: 0.5 * diameter,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn sphere_inertia_is_two_fifths_m_r_squared() {
        let s = ShapeTemplate::from_sphericity(ShapeKind::Sphere, 1.0, PAPER_DIAMETER).unwrap();
        let (rho, scale) = (1000.0, 1.3);
        let m = s.mass(rho, scale);
        let r = 0.5 * PAPER_DIAMETER * scale;
        // Ball of radius r: V = 4/3 π r³, I = 2/5 m r² about any axis.
        assert!((m - rho * 4.0 / 3.0 * PI * r.powi(3)).abs() / m < 1e-9);
        let expected = 0.4 * m * r * r;
        let i = s.inertia(rho, scale);
        for k in 0..3 {
            assert!((i[(k, k)] - expected).abs() / expected < 1e-6, "{i}");
        }
    }

    #[test]
    fn star_inertia_is_isotropic() {
        let s = ShapeTemplate::from_sphericity(ShapeKind::Star, 0.53, PAPER_DIAMETER).unwrap();
        let i = s.inertia(1000.0, 1.0);
        assert!((i[(0, 0)] - i[(1, 1)]).abs() / i[(0, 0)] < 1e-8);
        assert!((i[(0, 0)] - i[(2, 2)]).abs() / i[(0, 0)] < 1e-8);
        assert_eq!(i[(0, 1)], 0.0);
    }

    #[test]
    fn cross_is_a_symmetric_top_about_its_plane_normal() {
        let s = ShapeTemplate::from_sphericity(ShapeKind::Cross, 0.585, PAPER_DIAMETER).unwrap();
        let i = s.inertia(1000.0, 1.0);
        // In-plane axes equal; the plane normal z carries the sum of the two
        // in-plane second moments, so I_zz = I_xx + I_yy − 2∫z² > I_xx.
        assert!((i[(0, 0)] - i[(1, 1)]).abs() / i[(0, 0)] < 1e-8);
        assert!(i[(2, 2)] > 1.5 * i[(0, 0)]);
    }

    #[test]
    fn mass_and_inertia_scale_as_s3_and_s5() {
        let s = ShapeTemplate::from_aspect_ratio(ShapeKind::Cross, 4.0, PAPER_DIAMETER).unwrap();
        let ratio_m = s.mass(1000.0, 2.0) / s.mass(1000.0, 1.0);
        let ratio_i = s.inertia(1000.0, 2.0)[(2, 2)] / s.inertia(1000.0, 1.0)[(2, 2)];
        assert!((ratio_m - 8.0).abs() < 1e-12);
        assert!((ratio_i - 32.0).abs() < 1e-12);
    }

    #[test]
    fn arms_have_segment_length_l_minus_d() {
        let s = ShapeTemplate::from_aspect_ratio(ShapeKind::Star, 3.0, 0.005).unwrap();
        assert_eq!(s.elements.len(), 3);
        for e in &s.elements {
            assert!(((e.end_body - e.start_body).norm() - 0.010).abs() < 1e-15);
            assert_eq!(e.radius, 0.0025);
        }
    }

    #[test]
    fn refuses_unreachable_parameters_with_the_range() {
        let e = ShapeTemplate::from_sphericity(ShapeKind::Cross, 1.2, 0.005).unwrap_err();
        assert!(e.to_string().contains("choose Ψ in ["), "{e}");
        let e = ShapeTemplate::from_aspect_ratio(ShapeKind::Star, -1.0, 0.005).unwrap_err();
        assert!(e.to_string().contains("choose L/d in [1,"), "{e}");
        let e = ShapeTemplate::from_sphericity(ShapeKind::Sphere, 0.9, 0.005).unwrap_err();
        assert!(e.to_string().contains("sphere"), "{e}");
    }

    #[test]
    fn geometric_psi_crit_matches_the_papers_transition() {
        // Paper: Ψ_crit ≈ 0.75 for crosses (L/d = 3 is the Ψ = 0.754 particle).
        let cross = critical_sphericity(ShapeKind::Cross).unwrap();
        assert!((cross - 0.754).abs() < 0.005, "{cross}");
        // Stars: L/d = 1 + √2 lies between the paper's L/d = 2 (Ψ = 0.86) and 3 (Ψ = 0.702).
        let star = critical_sphericity(ShapeKind::Star).unwrap();
        assert!(star < 0.86 && star > 0.702, "{star}");
        assert_eq!(critical_sphericity(ShapeKind::Sphere), None);
    }
}
