//! The domains of docs/spec.md §4 and the lattice fill of docs/spec.md §5.1.
//!
//! Frame: `y` up, the bottom wall at `y = 0`. Boxes span `x ∈ [0, W]` and
//! (pseudo-2D) `z ∈ [0, T]`; the cylinder's axis is the `y` axis. Walls are
//! listed bottom, top, then the side walls.

use std::f64::consts::PI;

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::spec::{Domain, RunSpec};
use crate::dem::shape::ShapeTemplate;
use crate::dem::walls::Wall;
use crate::geometry::ShapeKind;

/// Index of the bottom wall in [`DomainGeometry::walls`].
pub const BOTTOM: usize = 0;
/// Index of the moving top wall.
pub const TOP: usize = 1;

/// Sizes of a run's domain [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DomainGeometry {
    pub domain: Domain,
    /// Nominal particle length L (d for spheres).
    pub length: f64,
    /// Box width W or cylinder diameter D.
    pub width: f64,
    /// Pseudo-2D thickness T, measured in the largest particle's length.
    pub thickness: Option<f64>,
    /// Lattice pitch: largest bounding diameter plus 1.5 d.
    pub pitch: f64,
}

impl DomainGeometry {
    /// Geometry of the spec's domain for the template (size factor 1).
    pub fn of(spec: &RunSpec, template: &ShapeTemplate) -> Self {
        let length = template.length();
        let p = spec.polydispersity();
        let thickness = match spec.domain {
            Domain::Pseudo2dT1 => Some((1.0 + p) * length),
            Domain::Pseudo2dT2 => Some(2.0 * (1.0 + p) * length),
            _ => None,
        };
        DomainGeometry {
            domain: spec.domain,
            length,
            width: spec.width_over_length() * length,
            thickness,
            pitch: (1.0 + p) * length + 1.5 * template.diameter,
        }
    }

    /// Lattice sites of the cross-section, bottom layer (`y = pitch/2`).
    fn layer_sites(&self) -> Vec<Vector3<f64>> {
        let a = self.pitch;
        let row = |extent: f64| -> Vec<f64> {
            let n = ((extent / a).floor() as usize).max(1);
            let margin = 0.5 * (extent - n as f64 * a);
            (0..n).map(|i| margin + a * (i as f64 + 0.5)).collect()
        };
        let y = 0.5 * a;
        match self.domain {
            Domain::TwoD => row(self.width)
                .into_iter()
                .map(|x| Vector3::new(x, y, 0.0))
                .collect(),
            Domain::Pseudo2dT1 | Domain::Pseudo2dT2 => {
                let zs = row(self.thickness.unwrap_or(a));
                let xs = row(self.width);
                zs.iter()
                    .flat_map(|&z| xs.iter().map(move |&x| Vector3::new(x, y, z)))
                    .collect()
            }
            Domain::ThreeD => cylinder_sites(0.5 * self.width, a, y),
        }
    }

    /// Solid fraction of the paper's lattice [-]: one particle of mean
    /// measure `mean_measure` (area in 2D, volume otherwise) [m² or m³] per
    /// site, a layer of sites every pitch.
    pub fn lattice_solid_fraction(&self, mean_measure: f64) -> f64 {
        let per_layer = self.layer_sites().len() as f64 * mean_measure;
        per_layer / (self.cross_section() * self.pitch)
    }

    /// The first `n` lattice sites, layer by layer, and the lattice height
    /// `h` (whole layers) [m].
    pub fn lattice(&self, n: usize) -> (Vec<Vector3<f64>>, f64) {
        let layer = self.layer_sites();
        let layers = n.div_ceil(layer.len());
        let sites = (0..layers)
            .flat_map(|k| {
                layer
                    .iter()
                    .map(move |s| s + Vector3::new(0.0, k as f64 * self.pitch, 0.0))
            })
            .take(n)
            .collect();
        (sites, layers as f64 * self.pitch)
    }

    /// Walls with the top plane at height `top` [m]: bottom, top, sides.
    pub fn walls(&self, top: f64) -> Vec<Wall> {
        let plane = |point: Vector3<f64>, normal: Vector3<f64>| Wall::Plane {
            point,
            normal,
            velocity: Vector3::zeros(),
        };
        let mut walls = vec![
            plane(Vector3::zeros(), Vector3::y()),
            plane(Vector3::new(0.0, top, 0.0), -Vector3::y()),
        ];
        match self.domain {
            Domain::ThreeD => walls.push(Wall::Cylinder {
                point: Vector3::zeros(),
                axis: Vector3::y(),
                radius: 0.5 * self.width,
            }),
            _ => {
                walls.push(plane(Vector3::zeros(), Vector3::x()));
                walls.push(plane(Vector3::new(self.width, 0.0, 0.0), -Vector3::x()));
                if let Some(t) = self.thickness {
                    walls.push(plane(Vector3::zeros(), Vector3::z()));
                    walls.push(plane(Vector3::new(0.0, 0.0, t), -Vector3::z()));
                }
            }
        }
        walls
    }

    /// Area of the cross-section (2D: the width, a length) [m² or m].
    pub fn cross_section(&self) -> f64 {
        match self.domain {
            Domain::TwoD => self.width,
            Domain::ThreeD => PI * 0.25 * self.width * self.width,
            _ => self.width * self.thickness.unwrap_or(0.0),
        }
    }
}

/// Square-lattice sites of pitch `a` within radius `radius − a/2` of the
/// axis (at least the axis itself).
fn cylinder_sites(radius: f64, a: f64, y: f64) -> Vec<Vector3<f64>> {
    let reach = radius - 0.5 * a;
    let k = (reach / a).floor().max(0.0) as i64;
    let mut sites = Vec::new();
    for iz in -k..=k {
        for ix in -k..=k {
            let (x, z) = (ix as f64 * a, iz as f64 * a);
            if (x * x + z * z).sqrt() <= reach {
                sites.push(Vector3::new(x, y, z));
            }
        }
    }
    if sites.is_empty() {
        sites.push(Vector3::new(0.0, y, 0.0));
    }
    sites
}

/// Area of the particle in its plane (2D) or its volume (3D), at size
/// factor 1 [m² or m³].
pub fn particle_measure(domain: Domain, t: &ShapeTemplate) -> f64 {
    if domain != Domain::TwoD {
        return t.volume;
    }
    let d = t.diameter;
    let stadium = (t.length() - d) * d + PI * 0.25 * d * d;
    match t.kind {
        ShapeKind::Sphere => PI * 0.25 * d * d,
        // Two stadia crossing; for arms longer than they are wide they
        // share the d × d square at the centre.
        _ => (2.0 * stadium - d * d).max(stadium),
    }
}

/// Packing-fraction estimate for `auto` N, on the high side: a packing
/// denser than estimated comes out shorter than planned, so the estimate
/// must not undershoot for the height ≥ 2 × width rule to hold. Crosses at
/// Ψ = 0.754 pack at φ ≈ 0.79 in 2D (measured); low-sphericity stars pack
/// far looser than `0.64 sqrt(Ψ)`, which costs particles but keeps the rule.
pub fn packing_fraction_estimate(domain: Domain, psi: f64) -> f64 {
    match domain {
        Domain::TwoD => 0.85,
        Domain::ThreeD => 0.64 * psi.sqrt(),
        _ => 0.60 * psi.sqrt(),
    }
}

/// docs/spec.md §5.4: N such that the compressed packing is about twice as high as
/// the domain is wide, from a packing-fraction estimate. With size factors
/// uniform in `[1 − p, 1 + p]`, areas scale by `E[s²] = 1 + p²/3` and
/// volumes by `E[s³] = 1 + p²`.
pub fn auto_particle_count(spec: &RunSpec, t: &ShapeTemplate, g: &DomainGeometry) -> u64 {
    let p = spec.polydispersity();
    let mean_scale = if spec.domain == Domain::TwoD {
        1.0 + p * p / 3.0
    } else {
        1.0 + p * p
    };
    let target_measure = 2.0 * g.width * g.cross_section();
    let phi = packing_fraction_estimate(spec.domain, t.psi);
    ((phi * target_measure) / (particle_measure(spec.domain, t) * mean_scale))
        .ceil()
        .max(1.0) as u64
}

/// Draws of docs/spec.md §5.1 for one particle: size factor, orientation, velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialDraw {
    pub scale: f64,
    pub orientation: UnitQuaternion<f64>,
    pub velocity: Vector3<f64>,
}

/// A uniform orientation: on SO(3) by Shoemake's method (three uniform
/// draws), or, planar, a uniform angle about `z` (one draw).
pub fn random_orientation(rng: &mut ChaCha8Rng, planar: bool) -> UnitQuaternion<f64> {
    if planar {
        let angle = rng.gen_range(0.0..2.0 * PI);
        return UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle);
    }
    let (u1, u2, u3): (f64, f64, f64) = (rng.r#gen(), rng.r#gen(), rng.r#gen());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let q = nalgebra::Quaternion::new(
        b * (2.0 * PI * u3).cos(),
        a * (2.0 * PI * u2).sin(),
        a * (2.0 * PI * u2).cos(),
        b * (2.0 * PI * u3).sin(),
    );
    UnitQuaternion::from_quaternion(q)
}

/// Size factor uniform in `[1 − p, 1 + p]`; orientation uniform on SO(3)
/// (Shoemake's method) or, planar, uniform about `z`; each free velocity
/// component uniform in `[−0.25, 0.25]` m/s. Draw order is fixed.
pub fn draw_particle(rng: &mut ChaCha8Rng, p: f64, planar: bool) -> InitialDraw {
    let scale = if p > 0.0 {
        rng.gen_range(1.0 - p..=1.0 + p)
    } else {
        1.0
    };
    let orientation = random_orientation(rng, planar);
    let mut velocity = Vector3::zeros();
    let free = if planar { 2 } else { 3 };
    for k in 0..free {
        velocity[k] = rng.gen_range(-0.25..=0.25);
    }
    InitialDraw {
        scale,
        orientation,
        velocity,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::shape::PAPER_DIAMETER;

    fn geometry(domain: Domain, psi: f64, w: f64) -> (RunSpec, ShapeTemplate, DomainGeometry) {
        let mut spec = RunSpec::paper(domain, psi, 1);
        spec.width_over_length = Some(w);
        let t = spec.template().unwrap();
        let g = DomainGeometry::of(&spec, &t);
        (spec, t, g)
    }

    #[test]
    fn two_d_layers_hold_width_over_pitch_sites() {
        let (_, t, g) = geometry(Domain::TwoD, 0.585, 30.0);
        // p = 0 at Ψ = 0.585: pitch = L + 1.5 d; 30 L / (L + 1.5 d) sites per row.
        let per_row = (30.0 * t.length() / (t.length() + 1.5 * PAPER_DIAMETER)).floor() as usize;
        let (sites, h) = g.lattice(per_row + 1);
        assert_eq!(sites.len(), per_row + 1);
        assert!((h - 2.0 * g.pitch).abs() < 1e-15);
        assert!(
            sites
                .iter()
                .all(|s| s.z == 0.0 && s.x > 0.0 && s.x < g.width)
        );
    }

    #[test]
    fn cylinder_sites_stay_inside() {
        let (_, _, g) = geometry(Domain::ThreeD, 0.53, 10.0);
        let (sites, _) = g.lattice(200);
        for s in sites {
            assert!((s.x * s.x + s.z * s.z).sqrt() + 0.5 * g.pitch <= 0.5 * g.width + 1e-12);
        }
    }

    #[test]
    fn pseudo_2d_thickness_counts_the_largest_particle() {
        let (spec, t, g) = geometry(Domain::Pseudo2dT2, 0.995, 30.0);
        assert_eq!(spec.polydispersity(), 0.2);
        assert!((g.thickness.unwrap() - 2.0 * 1.2 * t.length()).abs() < 1e-15);
        assert_eq!(g.walls(1.0).len(), 6);
    }

    #[test]
    fn draws_are_in_range_and_planar_draws_stay_in_plane() {
        use rand::SeedableRng;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..1000 {
            let d = draw_particle(&mut rng, 0.3, true);
            assert!((0.7..=1.3).contains(&d.scale));
            assert_eq!(d.velocity.z, 0.0);
            assert!(d.velocity.x.abs() <= 0.25 && d.velocity.y.abs() <= 0.25);
            assert_eq!((d.orientation.i, d.orientation.j), (0.0, 0.0));
        }
    }
}
