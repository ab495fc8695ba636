//! Structure of a packing: the domain read back from its walls, packing
//! fraction, coordination number and rattlers (docs/spec.md §6 "Also"), and the
//! RDF region of paper Eq. 10.

use std::collections::BTreeSet;
use std::f64::consts::PI;

use crate::dem::packing::{PackedParticle, Packing};
use crate::dem::walls::Wall;
use crate::geometry::Domain;
use crate::geometry::ShapeKind;

use super::rdf::{RDF_CYLINDER_MARGIN_OVER_L, RDF_WALL_MARGIN_OVER_L, RdfGeometry};

/// Tolerance on a wall normal or axis being a coordinate direction.
const AXIS_TOLERANCE: f64 = 1e-6;

/// The box or cylinder bounded by a packing's walls [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DomainExtent {
    /// Bottom (`+y` normal) and top (`−y` normal) plane heights.
    pub y: [f64; 2],
    /// Left and right plane positions, if there are `±x` planes.
    pub x: Option<[f64; 2]>,
    /// Front and back plane positions, if there are `±z` planes.
    pub z: Option<[f64; 2]>,
    /// Axis `(x, z)` and radius of a vertical cylinder, if any.
    pub cylinder: Option<([f64; 2], f64)>,
}

impl DomainExtent {
    /// Height `H` from bottom to top [m].
    pub fn height(&self) -> f64 {
        self.y[1] - self.y[0]
    }
}

fn along(v: &nalgebra::Vector3<f64>, axis: usize, sign: f64) -> bool {
    let mut e = nalgebra::Vector3::zeros();
    e[axis] = sign;
    (v - e).norm() < AXIS_TOLERANCE
}

/// Reads the domain from the walls by their normals (not their order):
/// planes with normal `+y`/`−y` are bottom/top, `±x` the side walls, `±z`
/// the pseudo-2D front and back, and a cylinder with axis `±y` the 3D
/// wall. With several walls of one kind the innermost counts. `Err` when
/// there is no bottom or top, or a pair of side walls is incomplete, or an
/// extent is not positive.
pub fn domain_extent(walls: &[Wall]) -> Result<DomainExtent, String> {
    let mut lo = [f64::NEG_INFINITY; 3];
    let mut hi = [f64::INFINITY; 3];
    let mut cylinder: Option<([f64; 2], f64)> = None;
    for w in walls {
        match *w {
            Wall::Plane { point, normal, .. } => {
                for axis in 0..3 {
                    if along(&normal, axis, 1.0) {
                        lo[axis] = lo[axis].max(point[axis]);
                    } else if along(&normal, axis, -1.0) {
                        hi[axis] = hi[axis].min(point[axis]);
                    }
                }
            }
            Wall::Cylinder {
                point,
                axis,
                radius,
            } => {
                if along(&axis, 1, 1.0) || along(&axis, 1, -1.0) {
                    let inner = cylinder.is_none_or(|(_, r)| radius < r);
                    if inner {
                        cylinder = Some(([point[0], point[2]], radius));
                    }
                }
            }
        }
    }
    let pair = |axis: usize, name: &str| -> Result<Option<[f64; 2]>, String> {
        match (lo[axis].is_finite(), hi[axis].is_finite()) {
            (false, false) => Ok(None),
            (true, true) if hi[axis] > lo[axis] => Ok(Some([lo[axis], hi[axis]])),
            (true, true) => Err(format!(
                "{name} walls at {} and {} m enclose nothing",
                lo[axis], hi[axis]
            )),
            _ => Err(format!("only one of the two {name} walls is present")),
        }
    };
    let y = pair(1, "bottom/top")?.ok_or("no bottom and top walls")?;
    let x = pair(0, "x side")?;
    let z = pair(2, "z side")?;
    if let Some((_, r)) = cylinder
        && !(r.is_finite() && r > 0.0)
    {
        return Err(format!("cylinder radius {r} m is not positive"));
    }
    Ok(DomainExtent { y, x, z, cylinder })
}

/// The RDF region of paper Eq. 10 for `domain`: 2D and pseudo-2D use the
/// `x` and `y` walls with a 10 L margin; 3D the cylinder with 10 L from
/// bottom and top and 3 L from the cylinder wall.
pub fn rdf_geometry(
    domain: Domain,
    extent: &DomainExtent,
    length: f64,
) -> Result<RdfGeometry, String> {
    match domain {
        Domain::TwoD | Domain::Pseudo2dT1 | Domain::Pseudo2dT2 => {
            let x = extent
                .x
                .ok_or_else(|| format!("{domain} packing has no x side walls"))?;
            Ok(RdfGeometry::Planar {
                x,
                y: extent.y,
                margin: RDF_WALL_MARGIN_OVER_L * length,
            })
        }
        Domain::ThreeD => {
            let (axis, radius) = extent
                .cylinder
                .ok_or("3d packing has no vertical cylinder wall")?;
            Ok(RdfGeometry::Cylinder {
                axis,
                radius,
                y: extent.y,
                axial_margin: RDF_WALL_MARGIN_OVER_L * length,
                radial_margin: RDF_CYLINDER_MARGIN_OVER_L * length,
            })
        }
    }
}

/// Area of the union of two perpendicular stadia crossing at their
/// centres, each of tip-to-tip length `length` and width `diameter` [m²]:
/// the in-plane area of a planar cross.
///
/// A stadium has area `(L − d) d + π d²/4`. With half-segment `h = (L −
/// d)/2` and radius `r = d/2`, both stadia lie in the central square
/// `|x|, |y| ≤ r` where they overlap; when `h ≥ r` each covers that square,
/// so the intersection is `d²` and the union `2 · stadium − d²`. When
/// `h < r` the intersection is, per quadrant, `∫₀^r min(w₁, w₂) dx` with
/// `w₁ = r` (x ≤ h), `sqrt(r² − (x − h)²)` (x > h) and `w₂ = h + sqrt(r² −
/// x²)`; `w₁ − w₂` increases through zero at `x_c = (h + sqrt(2r² −
/// h²))/2`, the diagonal point where the two end circles meet, so
/// `I/4 = r h + F(x_c − h) + h (r − x_c) + F(r) − F(x_c)` with
/// `F(u) = (u sqrt(r² − u²) + r² asin(u/r))/2` — exact (and continuous:
/// `π r²` at `h = 0`, `d²` at `h = r`). A length below the diameter is
/// taken as the diameter (a disc).
pub fn cross_in_plane_area(length: f64, diameter: f64) -> f64 {
    let d = diameter.max(0.0);
    let r = 0.5 * d;
    let h = 0.5 * (length - d).max(0.0);
    let stadium = 2.0 * h * d + PI * r * r;
    let intersection = if h >= r {
        d * d
    } else {
        let f = |u: f64| {
            let s = (r * r - u * u).max(0.0).sqrt();
            0.5 * (u * s + r * r * (u / r).clamp(-1.0, 1.0).asin())
        };
        let xc = 0.5 * (h + (2.0 * r * r - h * h).sqrt());
        4.0 * (r * h + f(xc - h) + h * (r - xc) + f(r) - f(xc))
    };
    if r > 0.0 {
        2.0 * stadium - intersection
    } else {
        0.0
    }
}

/// Area of a particle in the plane of a 2D packing [m²]: a sphere is a
/// disc `π (d s)²/4`, a cross the union of two stadia of length `L s`
/// and width `d s` ([`cross_in_plane_area`]). The element diameter is
/// `2 · element_radius` (already scaled), or `fallback_diameter · scale`
/// when the record has no radius. Stars have no defined in-plane area.
pub fn in_plane_area(p: &PackedParticle, fallback_diameter: f64) -> Result<f64, String> {
    let d = if p.element_radius > 0.0 {
        2.0 * p.element_radius
    } else {
        fallback_diameter * p.scale
    };
    if !(d.is_finite() && d > 0.0) {
        return Err(format!("particle diameter {d} m is not positive"));
    }
    match p.shape {
        ShapeKind::Sphere => Ok(0.25 * PI * d * d),
        ShapeKind::Cross => Ok(cross_in_plane_area(p.aspect_ratio * d, d)),
        ShapeKind::Star => Err("a star has no in-plane area in a 2d packing".into()),
    }
}

/// Packing fraction φ [-].
///
/// 3D: `Σ V_p / (π R² H)`; pseudo-2D: `Σ V_p / (W H T)`; 2D:
/// `Σ A_p / (W H)` with the in-plane areas of [`in_plane_area`]. `H` is the
/// height from the bottom to the (compressed) top wall, `W` and `T` the
/// distances between the `x` and `z` walls.
pub fn packing_fraction(
    packing: &Packing,
    domain: Domain,
    extent: &DomainExtent,
    diameter: f64,
) -> Result<f64, String> {
    if packing.particles.is_empty() {
        return Err("no particle".into());
    }
    let h = extent.height();
    let width = |e: Option<[f64; 2]>, name: &str| {
        e.map(|v| v[1] - v[0])
            .ok_or_else(|| format!("{domain} packing has no {name} walls"))
    };
    let volumes = || -> Result<f64, String> {
        let s: f64 = packing.particles.iter().map(|p| p.volume).sum();
        if s.is_finite() && s >= 0.0 {
            Ok(s)
        } else {
            Err("particle volumes are not finite".into())
        }
    };
    let (filled, space) = match domain {
        Domain::TwoD => {
            let mut a = 0.0;
            for p in &packing.particles {
                a += in_plane_area(p, diameter)?;
            }
            (a, width(extent.x, "x side")? * h)
        }
        Domain::Pseudo2dT1 | Domain::Pseudo2dT2 => (
            volumes()?,
            width(extent.x, "x side")? * width(extent.z, "z side")? * h,
        ),
        Domain::ThreeD => {
            let (_, r) = extent
                .cylinder
                .ok_or("3d packing has no vertical cylinder wall")?;
            (volumes()?, PI * r * r * h)
        }
    };
    let phi = filled / space;
    if phi.is_finite() && space > 0.0 {
        Ok(phi)
    } else {
        Err(format!(
            "packing fraction {filled:e} / {space:e} is not finite"
        ))
    }
}

/// Distinct particle pairs `(min, max)` with a contact carrying force
/// (`F_n > 0`, finite) at any of their element pairs.
fn force_pairs(packing: &Packing) -> BTreeSet<(usize, usize)> {
    let n = packing.particles.len();
    packing
        .contacts
        .iter()
        .filter(|c| c.normal_force > 0.0 && c.normal_force.is_finite())
        .filter_map(|c| c.j.map(|j| (c.i, j)))
        .filter(|&(i, j)| i != j && i < n && j < n)
        .map(|(i, j)| (i.min(j), i.max(j)))
        .collect()
}

/// Mean coordination number Z [-]: the number of distinct particles a
/// particle touches with `F_n > 0`, averaged over all particles (rattlers
/// included; walls not counted). Several element contacts with one
/// neighbour count once. `Err` for an empty packing.
pub fn coordination_number(packing: &Packing) -> Result<f64, String> {
    let n = packing.particles.len();
    if n == 0 {
        return Err("no particle".into());
    }
    Ok(2.0 * force_pairs(packing).len() as f64 / n as f64)
}

/// Fraction of rattlers [-]: particles held by fewer than `D + 1`
/// force-carrying partners, `D = 2` in 2D and 3 otherwise. A partner is a
/// distinct particle or a distinct wall touching with `F_n > 0` (several
/// element contacts with one partner count once: forces from a single
/// partner cannot balance each other). `Err` for an empty packing.
pub fn rattler_fraction(packing: &Packing, domain: Domain) -> Result<f64, String> {
    let n = packing.particles.len();
    if n == 0 {
        return Err("no particle".into());
    }
    let needed = if domain == Domain::TwoD { 3 } else { 4 };
    let mut partners = vec![0usize; n];
    for (i, j) in force_pairs(packing) {
        partners[i] += 1;
        partners[j] += 1;
    }
    let wall_pairs: BTreeSet<(usize, usize)> = packing
        .contacts
        .iter()
        .filter(|c| c.j.is_none() && c.normal_force > 0.0 && c.normal_force.is_finite())
        .filter_map(|c| c.wall.map(|w| (c.i, w)))
        .filter(|&(i, _)| i < n)
        .collect();
    for (i, _) in wall_pairs {
        partners[i] += 1;
    }
    let rattlers = partners.iter().filter(|&&k| k < needed).count();
    Ok(rattlers as f64 / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::test_support::{
        box_walls, cylinder_walls, packing, particle, particle_contact, wall_contact,
    };

    /// Area of the union of the two stadia by a midpoint grid of
    /// 4000² cells over the bounding square (error ~1e-4 relative).
    fn grid_area(length: f64, d: f64) -> f64 {
        let (r, h) = (0.5 * d, 0.5 * (length - d));
        let half = 0.5 * length;
        let m = 4000;
        let cell = 2.0 * half / m as f64;
        let inside = |x: f64, y: f64| {
            let s1 = (x.abs() - h).max(0.0).hypot(y) <= r;
            let s2 = (y.abs() - h).max(0.0).hypot(x) <= r;
            s1 || s2
        };
        let mut count = 0u64;
        for i in 0..m {
            for j in 0..m {
                let x = -half + (i as f64 + 0.5) * cell;
                let y = -half + (j as f64 + 0.5) * cell;
                if inside(x, y) {
                    count += 1;
                }
            }
        }
        count as f64 * cell * cell
    }

    #[test]
    fn cross_area() {
        let d = 1.0;
        // L = d: two coincident discs, π/4.
        assert!((cross_in_plane_area(1.0, d) - PI / 4.0).abs() < 1e-12);
        // L = 2d: h = r, both formulas: 2 (d² + π/4) − d² = 1 + π/2.
        assert!((cross_in_plane_area(2.0, d) - (1.0 + PI / 2.0)).abs() < 1e-12);
        assert!((cross_in_plane_area(2.0 - 1e-12, d) - (1.0 + PI / 2.0)).abs() < 1e-9);
        // L = 6d: 2 (5 + π/4) − 1 = 9 + π/2.
        assert!((cross_in_plane_area(6.0, d) - (9.0 + PI / 2.0)).abs() < 1e-12);
        // The short-arm branch (the paper's Ψ = 0.995 crosses have L/d ≈
        // 1.17) against a brute-force grid.
        for &l in &[1.17, 1.5, 1.9] {
            let exact = cross_in_plane_area(l, d);
            let grid = grid_area(l, d);
            assert!(
                (exact / grid - 1.0).abs() < 5e-4,
                "L = {l}: {exact} vs {grid}"
            );
        }
        // Scaling: area ∝ d².
        assert!(
            (cross_in_plane_area(0.0117, 0.01) - 1e-4 * cross_in_plane_area(1.17, 1.0)).abs()
                < 1e-15
        );
        assert_eq!(cross_in_plane_area(1.0, 0.0), 0.0);
    }

    #[test]
    fn extent_from_walls() {
        let e = domain_extent(&box_walls(2.0, 3.0, Some(0.5))).unwrap();
        assert_eq!(e.y, [0.0, 3.0]);
        assert_eq!(e.x, Some([0.0, 2.0]));
        assert_eq!(e.z, Some([0.0, 0.5]));
        assert!(e.cylinder.is_none());
        assert!(domain_extent(&[]).is_err());
        // Only a bottom.
        assert!(domain_extent(&box_walls(1.0, 1.0, None)[..1]).is_err());
    }

    #[test]
    fn packing_fraction_pseudo2d_and_2d() {
        // Pseudo-2D box 2 × 3 × 0.5 m³ with two particles of 0.3 m³: φ = 0.2.
        let mut p = packing(vec![
            particle([0.5, 1.0, 0.25], 0.3),
            particle([1.5, 1.0, 0.25], 0.3),
        ]);
        p.walls = box_walls(2.0, 3.0, Some(0.5));
        let e = domain_extent(&p.walls).unwrap();
        let phi = packing_fraction(&p, Domain::Pseudo2dT1, &e, 0.1).unwrap();
        assert!((phi - 0.2).abs() < 1e-12);
        // 2D: the same particles as crosses with L/d = 6, d = 0.2 (radius 0.1):
        // area (9 + π/2) · 0.04 each, over 2 × 3.
        p.walls = box_walls(2.0, 3.0, None);
        for q in &mut p.particles {
            q.shape = ShapeKind::Cross;
            q.aspect_ratio = 6.0;
            q.element_radius = 0.1;
        }
        let e = domain_extent(&p.walls).unwrap();
        let phi = packing_fraction(&p, Domain::TwoD, &e, 0.1).unwrap();
        assert!((phi - 2.0 * 0.04 * (9.0 + PI / 2.0) / 6.0).abs() < 1e-12);
        // Pseudo-2D needs z walls; 3D needs a cylinder.
        assert!(packing_fraction(&p, Domain::Pseudo2dT2, &e, 0.1).is_err());
        assert!(packing_fraction(&p, Domain::ThreeD, &e, 0.1).is_err());
        // Stars have no in-plane area.
        p.particles[0].shape = ShapeKind::Star;
        assert!(packing_fraction(&p, Domain::TwoD, &e, 0.1).is_err());
    }

    #[test]
    fn packing_fraction_3d() {
        let mut p = packing(vec![particle([0.0, 1.0, 0.0], 0.5)]);
        p.walls = cylinder_walls(1.0, 2.0);
        let e = domain_extent(&p.walls).unwrap();
        assert_eq!(e.cylinder, Some(([0.0, 0.0], 1.0)));
        let phi = packing_fraction(&p, Domain::ThreeD, &e, 0.1).unwrap();
        assert!((phi - 0.5 / (2.0 * PI)).abs() < 1e-12);
    }

    /// A 2D triangle of three particles on the floor: 0–1 touch twice
    /// (two element pairs, one partner), 1–2 once, 0–2 with zero force;
    /// 0 and 2 also touch the bottom wall, 1 nothing else.
    /// Distinct force partners: 0 → {1, wall} = 2, 1 → {0, 2} = 2,
    /// 2 → {1, wall} = 2: all below D + 1 = 3, rattler fraction 1.
    /// Z = 2 · 2 pairs / 3 = 4/3.
    #[test]
    fn coordination_and_rattlers() {
        let mut p = packing(vec![
            particle([0.0, 0.0, 0.0], 1.0),
            particle([1.0, 0.0, 0.0], 1.0),
            particle([0.5, 1.0, 0.0], 1.0),
        ]);
        let n = [1.0, 0.0, 0.0];
        p.contacts
            .push(particle_contact(0, 1, [0.5, 0.0, 0.0], n, 1.0));
        p.contacts
            .push(particle_contact(0, 1, [0.5, 0.1, 0.0], n, 2.0));
        p.contacts
            .push(particle_contact(1, 2, [0.7, 0.5, 0.0], n, 1.0));
        p.contacts
            .push(particle_contact(0, 2, [0.3, 0.5, 0.0], n, 0.0));
        p.contacts
            .push(wall_contact(0, 0, [0.0, -0.5, 0.0], [0.0, 1.0, 0.0], 1.0));
        p.contacts
            .push(wall_contact(2, 0, [0.5, 0.5, 0.0], [0.0, 1.0, 0.0], 1.0));
        assert!((coordination_number(&p).unwrap() - 4.0 / 3.0).abs() < 1e-12);
        assert_eq!(rattler_fraction(&p, Domain::TwoD).unwrap(), 1.0);
        // Give particle 0 a second wall (partner count 3 = D + 1 in 2D):
        // one rattler fewer; in 3D (D + 1 = 4) it is still a rattler.
        p.contacts
            .push(wall_contact(0, 2, [-0.5, 0.0, 0.0], [1.0, 0.0, 0.0], 1.0));
        assert!((rattler_fraction(&p, Domain::TwoD).unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(rattler_fraction(&p, Domain::ThreeD).unwrap(), 1.0);
        let empty = packing(vec![]);
        assert!(coordination_number(&empty).is_err());
        assert!(rattler_fraction(&empty, Domain::TwoD).is_err());
    }
}
