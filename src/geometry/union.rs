//! Volume, surface area and second moments of the union of mutually
//! perpendicular spherocylinders crossing at their common centre, and the
//! sphericity Ψ ↔ aspect ratio `a = L/d` map built on them.
//!
//! All results are for unit element diameter `d = 1` (radius `r = 1/2`); an
//! arm of tip-to-tip length `L = a d` has a segment from `−h` to `h` along its
//! axis, `h = (a − 1)/2` [d]. Scale volumes by `d³`, areas by `d²` and second
//! moments by `d⁵`.
//!
//! # Method
//!
//! **Volume and second moments.** Every shape is symmetric under `x → −x`,
//! `y → −y`, `z → −z`, so the integrals run over the octant `x, z ≥ 0` and are
//! multiplied by 8 (the factor 2 in `y` is already in the half-length below).
//! At fixed `(x, z)` each arm occupies a symmetric interval `|y| < a_i(x, z)`:
//!
//! - arm along `x`: `a_x = sqrt(r² − z² − max(x − h, 0)²)`;
//! - arm along `y`: `a_y = h + sqrt(r² − x² − z²)` for `x² + z² < r²`;
//! - arm along `z`: `a_z = sqrt(r² − x² − max(z − h, 0)²)`,
//!
//! so the union occupies `|y| < A = max_i a_i`. At fixed `z` every `a_i` is a
//! constant or the upper half `c + sqrt(ρ² − (x − x₀)²)` of a circle, so the
//! inner integrals `∫A dx`, `∫x²A dx`, `∫A³/3 dx` are **exact**: the maximum
//! only switches where two circles (or a circle and a line) intersect, and
//! those points are solved in closed form; between them the winning piece is
//! integrated with its antiderivative. The outer integral over `z` uses
//! global adaptive Gauss–Kronrod (7/15) quadrature with breakpoints at the
//! kinks; on `[0, r]` it substitutes `z = r sin t`, which removes the
//! square-root singularity of `sqrt(r² − z²)` at `z = r`.
//!
//! **Surface area.** By symmetry `A = n_arms ×` (exposed area of the arm
//! along `x`). A point `(x, r cos θ, r sin θ)` of its cylinder (`0 ≤ x ≤ h`)
//! is inside the arm along `y` iff `x < min(h, r|cos θ|)` (and `h ≤ r|cos θ|`
//! makes the whole generator hidden), so the exposed length at angle `θ` is
//! `max(h − r|cos θ|, 0)` for the cross and `max(h − r max(|cos θ|, |sin θ|), 0)`
//! for the star — integrated over `θ` in closed form. A point
//! `(h, 0, 0) + r n` of the end cap (`n_x ≥ 0`) is inside the arm along `y`
//! iff `|n_y| − n_x > h/r` (expand `|p|²`-type distance to the `y` segment:
//! `2h² + 2hr(n_x − |n_y|) < 0`), a linear condition on `n`; at fixed azimuth
//! `φ` the hidden polar angles form one interval `(α*(φ), π/2]` with a closed
//! form `cos α*`, and the remaining 1D integral over `φ` is smooth between
//! known breakpoints.
//!
//! Nothing here allocates per evaluation except the adaptive quadrature's
//! interval list; `union_geometry` takes well under a millisecond.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use super::ShapeKind;

/// Element radius for unit diameter, `r = d/2` [d].
const RADIUS: f64 = 0.5;

/// Largest aspect ratio `L/d` searched by [`aspect_ratio_for_sphericity`] and
/// covered by [`sphericity_range`] [-]. At `L/d = 50` a cross has
/// `Ψ ≈ 0.283` and a star `Ψ ≈ 0.248`, far below the study's range.
pub const MAX_ASPECT_RATIO: f64 = 50.0;

/// Largest aspect ratio [`union_geometry`] accepts; larger inputs are clamped
/// to it so that nothing overflows [-].
const MAX_INPUT_ASPECT_RATIO: f64 = 1e12;

/// Relative tolerance of the outer adaptive quadratures [-].
const DEFAULT_TOL: f64 = 1e-12;

/// Root-search target: stop when `|Ψ(a) − Ψ_target| < PSI_TOL` [-].
const PSI_TOL: f64 = 1e-12;

/// Union geometry for unit diameter; scale volume by d^3, area by d^2, second moments by d^5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnionGeometry {
    /// Volume of the union [d³].
    pub volume: f64,
    /// Surface area of the union (the boundary of the union, internal
    /// surfaces excluded) [d²].
    pub surface_area: f64,
    /// ∫x² dV, ∫y² dV, ∫z² dV over the union [d^5] (body frame; products of inertia vanish by the reflection symmetries; centre of mass at origin)
    pub second_moments: [f64; 3],
}

/// Union geometry of `kind` at aspect ratio `aspect_ratio = L/d` for unit
/// diameter (see [`UnionGeometry`] for units).
///
/// A sphere ignores the aspect ratio (`h = 0`). For crosses and stars
/// `aspect_ratio` below 1 or NaN is treated as 1 (a sphere) and values above
/// `1e12` are clamped to `1e12`, so the result is always finite.
pub fn union_geometry(kind: ShapeKind, aspect_ratio: f64) -> UnionGeometry {
    let arms = Arms::of(kind);
    let h = half_length(kind, aspect_ratio);
    geometry_hr(arms, h, RADIUS, DEFAULT_TOL)
}

/// Ψ = π^{1/3} (6V)^{2/3} / A of the union.
///
/// Dimensionless; equal to 1 for a sphere (and for any shape at
/// `aspect_ratio <= 1`), decreasing with `aspect_ratio` for crosses and stars.
pub fn sphericity(kind: ShapeKind, aspect_ratio: f64) -> f64 {
    let g = union_geometry(kind, aspect_ratio);
    sphericity_of(g.volume, g.surface_area)
}

/// Reachable Ψ range [min, max] of the shape for a in [1, MAX_ASPECT_RATIO] (sphere: [1,1]).
///
/// The maximum is exactly 1 (the sphere at `a = 1`), the minimum is
/// `Ψ(MAX_ASPECT_RATIO)` because Ψ decreases monotonically with `a`.
pub fn sphericity_range(kind: ShapeKind) -> (f64, f64) {
    match kind {
        ShapeKind::Sphere => (1.0, 1.0),
        ShapeKind::Cross | ShapeKind::Star => (sphericity(kind, MAX_ASPECT_RATIO), 1.0),
    }
}

/// Inverse of [`sphericity`]: the aspect ratio `a = L/d ∈ [1,
/// MAX_ASPECT_RATIO]` with `Ψ(a) = psi`, or `None` when `psi` lies outside
/// [`sphericity_range`] (or is NaN).
///
/// Ψ decreases monotonically with `a` (tested on a grid), so the root is
/// unique; it is found with the Illinois variant of regula falsi on the
/// bracket `[1, MAX_ASPECT_RATIO]`, to `|Ψ(a) − psi| < 1e-12`. A sphere
/// answers `Some(1.0)` for `psi = 1` (within 1e-12) and `None` otherwise.
pub fn aspect_ratio_for_sphericity(kind: ShapeKind, psi: f64) -> Option<f64> {
    if !psi.is_finite() || psi > 1.0 + PSI_TOL {
        return None;
    }
    if kind == ShapeKind::Sphere {
        return ((psi - 1.0).abs() <= PSI_TOL).then_some(1.0);
    }
    if psi >= 1.0 {
        return Some(1.0);
    }
    let f = |a: f64| sphericity(kind, a) - psi;
    let f_max = f(MAX_ASPECT_RATIO);
    if f_max > PSI_TOL {
        return None; // psi below the reachable range
    }
    if f_max >= 0.0 {
        return Some(MAX_ASPECT_RATIO);
    }
    Some(illinois(f, (1.0, f(1.0)), (MAX_ASPECT_RATIO, f_max)))
}

/// Illinois regula falsi for a root of `f` bracketed by `lo = (a, f(a) ≥ 0)`
/// and `hi = (b, f(b) < 0)`, `a < b`. Falls back to bisection whenever the
/// secant point leaves the bracket; always returns a point of the bracket.
fn illinois(f: impl Fn(f64) -> f64, lo: (f64, f64), hi: (f64, f64)) -> f64 {
    let ((mut a, mut fa), (mut b, mut fb)) = (lo, hi);
    if fa.abs() < PSI_TOL {
        return a;
    }
    let mut last_side = 0i8;
    for _ in 0..200 {
        let secant = (a * fb - b * fa) / (fb - fa);
        let c = if secant > a && secant < b {
            secant
        } else {
            0.5 * (a + b)
        };
        let fc = f(c);
        if fc.abs() < PSI_TOL || b - a <= 4.0 * f64::EPSILON * b {
            return c;
        }
        if fc > 0.0 {
            (a, fa) = (c, fc);
            if last_side == 1 {
                fb *= 0.5;
            }
            last_side = 1;
        } else {
            (b, fb) = (c, fc);
            if last_side == -1 {
                fa *= 0.5;
            }
            last_side = -1;
        }
    }
    0.5 * (a + b)
}

/// Ψ from volume [d³] and area [d²]; 1 for the degenerate `A = 0` (never NaN).
fn sphericity_of(volume: f64, area: f64) -> f64 {
    if area > 0.0 {
        PI.cbrt() * (6.0 * volume).powf(2.0 / 3.0) / area
    } else {
        1.0
    }
}

/// Segment half-length `h = (a − 1)/2` [d] of `kind` at aspect ratio `a`
/// (sanitised: NaN or `a < 1` → 1, `a > 1e12` → 1e12; sphere → 0).
fn half_length(kind: ShapeKind, aspect_ratio: f64) -> f64 {
    if kind == ShapeKind::Sphere || aspect_ratio.is_nan() {
        return 0.0;
    }
    0.5 * (aspect_ratio.clamp(1.0, MAX_INPUT_ASPECT_RATIO) - 1.0)
}

/// Which arms the shape has besides the one along `x`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Arms {
    y: bool,
    z: bool,
}

impl Arms {
    fn of(kind: ShapeKind) -> Self {
        match kind {
            ShapeKind::Sphere => Arms { y: false, z: false },
            ShapeKind::Cross => Arms { y: true, z: false },
            ShapeKind::Star => Arms { y: true, z: true },
        }
    }

    fn count(self) -> usize {
        1 + usize::from(self.y) + usize::from(self.z)
    }
}

/// Full geometry for segment half-length `h` and radius `r` (any units;
/// `tol` is the relative tolerance of the adaptive quadratures).
fn geometry_hr(arms: Arms, h: f64, r: f64, tol: f64) -> UnionGeometry {
    let [volume, ix, iy, iz] = body_moments(arms, h, r, tol);
    UnionGeometry {
        volume,
        surface_area: surface_area_hr(arms, h, r, tol),
        second_moments: [ix, iy, iz],
    }
}

// ---------------------------------------------------------------------------
// Volume and second moments
// ---------------------------------------------------------------------------

/// `[V, ∫x² dV, ∫y² dV, ∫z² dV]` of the union.
fn body_moments(arms: Arms, h: f64, r: f64, tol: f64) -> [f64; 4] {
    let mut m = core_moments(arms, h, r, tol);
    if arms.z && h > 0.0 {
        let tail = tail_moments(arms, h, r, tol);
        for (mi, ti) in m.iter_mut().zip(tail) {
            *mi += ti;
        }
    }
    m.map(|v| 8.0 * v)
}

/// Octant integrals over `0 ≤ z ≤ r` with `z = r sin t`, `t ∈ [0, π/2]`.
fn core_moments(arms: Arms, h: f64, r: f64, tol: f64) -> [f64; 4] {
    let mut breaks = vec![0.0, FRAC_PI_2];
    if h > 0.0 && h < r {
        // z = h: arm z changes form; q = sqrt(r² − z²) = h: arms x, y swap order.
        breaks.push((h / r).asin());
        breaks.push((h / r).acos());
    }
    breaks.sort_by(f64::total_cmp);
    let integrand = |t: f64| {
        let (st, ct) = t.sin_cos();
        let z = r * st;
        let jac = r * ct;
        let [m0, m2, m3] = slice_moments(&slice_pieces(arms, h, r, z));
        [m0 * jac, m2 * jac, m3 * jac, z * z * m0 * jac]
    };
    integrate(integrand, &breaks, tol)
}

/// Octant integrals over `r ≤ z ≤ h + r` (only the arm along `z` reaches
/// there; the integrand is piecewise polynomial in `z`).
fn tail_moments(arms: Arms, h: f64, r: f64, tol: f64) -> [f64; 4] {
    let mut breaks = vec![r, h + r];
    if h > r {
        breaks.push(h);
    }
    breaks.sort_by(f64::total_cmp);
    let integrand = |z: f64| {
        let [m0, m2, m3] = slice_moments(&slice_pieces(arms, h, r, z));
        [m0, m2, m3, z * z * m0]
    };
    integrate(integrand, &breaks, tol)
}

/// One arm's half-extent in `y` as a function of `x` at fixed `z`, on
/// `lo ≤ x ≤ hi`: a constant or the upper half of a circle.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Piece {
    /// `A(x) = c` [d].
    Flat { c: f64, lo: f64, hi: f64 },
    /// `A(x) = c + sqrt(rr − (x − x0)²)`: circle of radius `sqrt(rr)` centred
    /// at `(x0, c)` [d].
    Arc {
        c: f64,
        x0: f64,
        rr: f64,
        lo: f64,
        hi: f64,
    },
}

/// Pieces at height `z` in the octant, at most four.
type Pieces = ([Piece; 4], usize);

impl Piece {
    fn range(&self) -> (f64, f64) {
        match *self {
            Piece::Flat { lo, hi, .. } | Piece::Arc { lo, hi, .. } => (lo, hi),
        }
    }

    fn contains(&self, x: f64) -> bool {
        let (lo, hi) = self.range();
        lo <= x && x <= hi
    }

    fn value(&self, x: f64) -> f64 {
        match *self {
            Piece::Flat { c, .. } => c,
            Piece::Arc { c, x0, rr, .. } => c + (rr - (x - x0) * (x - x0)).max(0.0).sqrt(),
        }
    }

    /// `[∫A dx, ∫x²A dx, ∫A³/3 dx]` over `[x1, x2]` (inside the range).
    fn moments(&self, x1: f64, x2: f64) -> [f64; 3] {
        match *self {
            Piece::Flat { c, .. } => {
                let dx = x2 - x1;
                [
                    c * dx,
                    c * (x2.powi(3) - x1.powi(3)) / 3.0,
                    c.powi(3) * dx / 3.0,
                ]
            }
            Piece::Arc { c, x0, rr, .. } => arc_moments(c, x0, rr, x1, x2),
        }
    }
}

/// Exact moments of `A = c + w`, `w = sqrt(rr − (x − x0)²)`, over `[x1, x2]`:
/// with `u = x − x0`, `∫A = cΔx + ΔS1`, `∫x²A = cΔ(x³)/3 + ΔT2 + 2x0ΔT1 +
/// x0²ΔS1`, `∫A³ = c³Δx + 3c²ΔS1 + 3cΔS2 + ΔS3` (antiderivatives in
/// [`arc_antiderivatives`]).
fn arc_moments(c: f64, x0: f64, rr: f64, x1: f64, x2: f64) -> [f64; 3] {
    let rho = rr.max(0.0).sqrt();
    let f1 = arc_antiderivatives(local_coordinate(x1, x0, rho), rr);
    let f2 = arc_antiderivatives(local_coordinate(x2, x0, rho), rr);
    let [s1, s2, s3, t1, t2] = std::array::from_fn(|i| f2[i] - f1[i]);
    let dx = x2 - x1;
    let m0 = c * dx + s1;
    let m2 = c * (x2.powi(3) - x1.powi(3)) / 3.0 + t2 + 2.0 * x0 * t1 + x0 * x0 * s1;
    let m3 = c.powi(3) * dx + 3.0 * c * c * s1 + 3.0 * c * s2 + s3;
    [m0, m2, m3 / 3.0]
}

/// `u = x − x0` clamped to `[−ρ, ρ]`, snapped to `±ρ` when within the
/// rounding error of the subtraction: `w = sqrt(ρ² − u²)` has infinite slope
/// at the circle's end, so a one-ulp miss there would cost `~sqrt(ε)` in `w`.
fn local_coordinate(x: f64, x0: f64, rho: f64) -> f64 {
    let u = x - x0;
    let slack = 4.0 * f64::EPSILON * (x.abs() + x0.abs() + rho);
    if rho - u.abs() <= slack {
        rho.copysign(u)
    } else {
        u
    }
}

/// Antiderivatives in `u` of `w, w², w³, u w, u² w` with `w = sqrt(rr − u²)`
/// (`u` clamped to `[−√rr, √rr]`):
/// `S1 = (u w + rr asin(u/√rr))/2`, `S2 = rr u − u³/3`,
/// `S3 = u(5rr − 2u²) w/8 + 3rr² asin/8`, `T1 = −w³/3`,
/// `T2 = u(2u² − rr) w/8 + rr² asin/8`.
fn arc_antiderivatives(u: f64, rr: f64) -> [f64; 5] {
    let rho = rr.max(0.0).sqrt();
    let u = u.clamp(-rho, rho);
    let w = ((rho - u.abs()) * (rho + u.abs())).max(0.0).sqrt();
    let asin = if rho > 0.0 {
        (u / rho).clamp(-1.0, 1.0).asin()
    } else {
        0.0
    };
    [
        0.5 * (u * w + rr * asin),
        rr * u - u.powi(3) / 3.0,
        u * (5.0 * rr - 2.0 * u * u) * w / 8.0 + 3.0 * rr * rr * asin / 8.0,
        -w.powi(3) / 3.0,
        u * (2.0 * u * u - rr) * w / 8.0 + rr * rr * asin / 8.0,
    ]
}

/// The arms' half-extents in `y` at height `z ≥ 0`, as functions of `x ≥ 0`.
fn slice_pieces(arms: Arms, h: f64, r: f64, z: f64) -> Pieces {
    let mut out = [Piece::Flat {
        c: 0.0,
        lo: 0.0,
        hi: 0.0,
    }; 4];
    let mut n = 0;
    let mut push = |p: Piece| {
        out[n] = p;
        n += 1;
    };
    let s = r * r - z * z;
    if s > 0.0 {
        let q = s.sqrt();
        if h > 0.0 {
            push(Piece::Flat {
                c: q,
                lo: 0.0,
                hi: h,
            });
        }
        let (lo, hi) = (h, h + q);
        push(Piece::Arc {
            c: 0.0,
            x0: h,
            rr: s,
            lo,
            hi,
        });
        if arms.y {
            push(Piece::Arc {
                c: h,
                x0: 0.0,
                rr: s,
                lo: 0.0,
                hi: q,
            });
        }
    }
    if arms.z {
        let dz = (z - h).max(0.0);
        let rr = r * r - dz * dz;
        if rr > 0.0 {
            let hi = rr.sqrt();
            push(Piece::Arc {
                c: 0.0,
                x0: 0.0,
                rr,
                lo: 0.0,
                hi,
            });
        }
    }
    (out, n)
}

/// `[∫A dx, ∫x²A dx, ∫A³/3 dx]` over `x ≥ 0` of `A = max(0, pieces)`, exact:
/// between consecutive breakpoints (piece ends and pairwise intersections)
/// one piece is the maximum throughout; it is found at the midpoint.
fn slice_moments(pieces: &Pieces) -> [f64; 3] {
    let pieces = &pieces.0[..pieces.1];
    let mut breaks = [0.0f64; 32];
    let mut nb = 0;
    let x_max = pieces.iter().map(|p| p.range().1).fold(0.0, f64::max);
    let mut push = |x: f64| {
        // At most 4 pieces: 8 ends + 6 pairs × 2 intersections = 20 < 32.
        if nb < breaks.len() && x > 0.0 && x < x_max {
            breaks[nb] = x;
            nb += 1;
        }
    };
    for (i, p) in pieces.iter().enumerate() {
        let (lo, hi) = p.range();
        push(lo);
        push(hi);
        for other in &pieces[i + 1..] {
            for x in intersections(p, other).into_iter().flatten() {
                push(x);
            }
        }
    }
    let breaks = &mut breaks[..nb];
    breaks.sort_unstable_by(f64::total_cmp);
    let mut total = [0.0; 3];
    let mut x1 = 0.0;
    for &x2 in breaks.iter().chain(std::iter::once(&x_max)) {
        if x2 > x1 {
            add_winner(pieces, x1, x2, &mut total);
        }
        x1 = x2;
    }
    total
}

/// Adds the moments over `[x1, x2]` of the piece that is largest there.
fn add_winner(pieces: &[Piece], x1: f64, x2: f64, total: &mut [f64; 3]) {
    let mid = 0.5 * (x1 + x2);
    let winner = pieces
        .iter()
        .filter(|p| p.contains(mid))
        .max_by(|a, b| a.value(mid).total_cmp(&b.value(mid)));
    if let Some(p) = winner {
        for (t, m) in total.iter_mut().zip(p.moments(x1, x2)) {
            *t += m;
        }
    }
}

/// `x` coordinates where the full curves of two pieces meet (superset of the
/// points where the pieces as functions cross; extra points are harmless).
fn intersections(p: &Piece, q: &Piece) -> [Option<f64>; 2] {
    match (*p, *q) {
        (Piece::Flat { .. }, Piece::Flat { .. }) => [None, None],
        (Piece::Flat { c, .. }, Piece::Arc { c: ca, x0, rr, .. })
        | (Piece::Arc { c: ca, x0, rr, .. }, Piece::Flat { c, .. }) => line_circle(c - ca, x0, rr),
        (
            Piece::Arc {
                c: c1,
                x0: x1,
                rr: r1,
                ..
            },
            Piece::Arc {
                c: c2,
                x0: x2,
                rr: r2,
                ..
            },
        ) => circle_circle((x1, c1, r1), (x2, c2, r2)),
    }
}

/// `x` where `sqrt(rr − (x − x0)²) = d`, i.e. `x0 ± sqrt(rr − d²)` for `d ≥ 0`.
fn line_circle(d: f64, x0: f64, rr: f64) -> [Option<f64>; 2] {
    let disc = rr - d * d;
    if d < 0.0 || disc < 0.0 {
        return [None, None];
    }
    let s = disc.sqrt();
    [Some(x0 - s), Some(x0 + s)]
}

/// `x` coordinates of the intersections of two circles given as
/// `(centre x, centre y, radius²)`.
fn circle_circle(a: (f64, f64, f64), b: (f64, f64, f64)) -> [Option<f64>; 2] {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let d2 = dx * dx + dy * dy;
    if d2 <= 0.0 {
        return [None, None];
    }
    let d = d2.sqrt();
    let along = (a.2 - b.2 + d2) / (2.0 * d);
    let h2 = a.2 - along * along;
    if h2 < 0.0 {
        return [None, None];
    }
    let (base, off) = (a.0 + along * dx / d, h2.sqrt() * dy / d);
    [Some(base - off), Some(base + off)]
}

// ---------------------------------------------------------------------------
// Surface area
// ---------------------------------------------------------------------------

/// Surface area of the union: `n_arms × (cylinder + 2 caps)` exposed on one
/// arm (all arms are equivalent under the shape's symmetries).
fn surface_area_hr(arms: Arms, h: f64, r: f64, tol: f64) -> f64 {
    let arm = cylinder_exposed(arms, h, r) + 2.0 * cap_exposed(arms, h, r, tol);
    arms.count() as f64 * arm
}

/// Exposed side area of the arm along `x` (both halves `x ∈ [−h, h]`):
/// `2 ∫₀^{2π} r max(h − r m(θ), 0) dθ` with `m = |cos θ|` (cross) or
/// `max(|cos θ|, |sin θ|)` (star), reduced by symmetry to
/// `8r J(π/2)` resp. `16r J(π/4)` with `J` from [`exposed_length_integral`].
/// For `h ≥ r` this is `4πrh − 8r²` (cross) and `4πrh − 8√2 r²` (star).
fn cylinder_exposed(arms: Arms, h: f64, r: f64) -> f64 {
    match (arms.y, arms.z) {
        (false, _) => 4.0 * PI * r * h,
        (true, false) => 8.0 * r * exposed_length_integral(h, r, FRAC_PI_2),
        (true, true) => 16.0 * r * exposed_length_integral(h, r, FRAC_PI_4),
    }
}

/// `J = ∫₀^{θmax} max(h − r cos θ, 0) dθ = h(θmax − θ₀) − r(sin θmax − sin θ₀)`
/// with `θ₀ = acos(min(h/r, 1))` (0 when `θ₀ ≥ θmax`), `θmax ≤ π/2`.
fn exposed_length_integral(h: f64, r: f64, theta_max: f64) -> f64 {
    let theta0 = (h / r).min(1.0).acos();
    if theta0 >= theta_max {
        return 0.0;
    }
    let j = h * (theta_max - theta0) - r * (theta_max.sin() - theta0.sin());
    j.max(0.0)
}

/// Exposed area of one end cap of the arm along `x`:
/// `r² ∫₀^{2π} (1 − cos α*(φ)) dφ = 4r² ∫₀^{π/2} (…) dφ`, where the polar
/// angles `α ∈ (α*, π/2]` are hidden (see [`hidden_cap_cos`]).
fn cap_exposed(arms: Arms, h: f64, r: f64, tol: f64) -> f64 {
    let eta = h / r;
    if !arms.y || eta >= 1.0 {
        return 2.0 * PI * r * r; // caps of long arms are never occluded
    }
    let mut breaks = vec![0.0, FRAC_PI_2, eta.acos()];
    if arms.z {
        breaks.extend([eta.asin(), FRAC_PI_4]);
    }
    breaks.sort_by(f64::total_cmp);
    let integrand = |phi: f64| {
        let (s, c) = phi.sin_cos();
        let hidden = if arms.z {
            hidden_cap_cos(c, eta).max(hidden_cap_cos(s, eta))
        } else {
            hidden_cap_cos(c, eta)
        };
        [1.0 - hidden]
    };
    let [j] = integrate(integrand, &breaks, tol);
    4.0 * r * r * j
}

/// `cos α*` of the first hidden polar angle on the cap meridian at azimuth
/// `φ`, where `k = |n_y| / sin α = |cos φ|` for the arm along `y` (`|n_z| /
/// sin α = |sin φ|` for the arm along `z`) and `η = h/r`. The point at polar angle `α` is hidden iff
/// `k sin α − cos α > η`; the left side increases on `[0, π/2]`, so the hidden
/// set is `(α*, π/2]` with `cos α* = (k sqrt(1 + k² − η²) − η)/(1 + k²)` when
/// `k > η`, and empty (`cos α* = 0`, `α* = π/2`) otherwise.
fn hidden_cap_cos(k: f64, eta: f64) -> f64 {
    let k = k.abs();
    if k <= eta {
        return 0.0;
    }
    let v = (k * (1.0 + k * k - eta * eta).max(0.0).sqrt() - eta) / (1.0 + k * k);
    v.clamp(0.0, 1.0)
}

// ---------------------------------------------------------------------------
// Adaptive Gauss–Kronrod quadrature
// ---------------------------------------------------------------------------

/// Kronrod 15-point abscissae on `[−1, 1]` (non-negative half, descending;
/// odd indices are the Gauss 7-point nodes), from QUADPACK `qk15`.
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
/// Kronrod 15-point weights matching [`XGK`].
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_18,
    0.140_653_259_715_525_92,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_83,
];
/// Gauss 7-point weights for `XGK[1], XGK[3], XGK[5]` and the centre.
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// Most bisections one adaptive integral may perform.
const MAX_SPLITS: usize = 4000;

/// One subinterval of the adaptive quadrature.
#[derive(Debug, Clone, Copy)]
struct Segment<const N: usize> {
    a: f64,
    b: f64,
    value: [f64; N],
    error: [f64; N],
}

/// Kronrod 15-point estimate on `[a, b]` with error `|K15 − G7|`.
fn gk15<const N: usize>(f: &impl Fn(f64) -> [f64; N], a: f64, b: f64) -> Segment<N> {
    let (centre, half) = (0.5 * (a + b), 0.5 * (b - a));
    let fc = f(centre);
    let mut k = fc.map(|v| v * WGK[7]);
    let mut g = fc.map(|v| v * WG[3]);
    for j in 0..7 {
        let (f1, f2) = (f(centre - half * XGK[j]), f(centre + half * XGK[j]));
        for i in 0..N {
            let sum = f1[i] + f2[i];
            k[i] += WGK[j] * sum;
            if j % 2 == 1 {
                g[i] += WG[j / 2] * sum;
            }
        }
    }
    Segment {
        a,
        b,
        value: k.map(|v| v * half),
        error: std::array::from_fn(|i| ((k[i] - g[i]) * half).abs()),
    }
}

/// Global adaptive integral of a vector-valued `f` over `[breaks[0],
/// breaks[last]]` (sorted breakpoints; the integrand may have kinks or jumps
/// there). Bisects the interval with the largest relative error until every
/// component's error estimate is below `rel_tol × |integral|`.
fn integrate<const N: usize>(
    f: impl Fn(f64) -> [f64; N],
    breaks: &[f64],
    rel_tol: f64,
) -> [f64; N] {
    let mut segs: Vec<Segment<N>> = breaks
        .windows(2)
        .filter(|w| w[1] > w[0])
        .map(|w| gk15(&f, w[0], w[1]))
        .collect();
    for _ in 0..MAX_SPLITS {
        let (total, error) = totals(&segs);
        let scale = total.map(|v| v.abs().max(1e-300));
        if (0..N).all(|i| error[i] <= rel_tol * scale[i]) {
            break;
        }
        let weight = |s: &Segment<N>| (0..N).map(|i| s.error[i] / scale[i]).sum::<f64>();
        let Some(worst) =
            (0..segs.len()).max_by(|&i, &j| weight(&segs[i]).total_cmp(&weight(&segs[j])))
        else {
            break;
        };
        let Segment { a, b, .. } = segs[worst];
        let mid = 0.5 * (a + b);
        if !(mid > a && mid < b) {
            break; // interval at floating-point resolution
        }
        segs[worst] = gk15(&f, a, mid);
        segs.push(gk15(&f, mid, b));
    }
    totals(&segs).0
}

/// Sums of values and error estimates over all segments.
fn totals<const N: usize>(segs: &[Segment<N>]) -> ([f64; N], [f64; N]) {
    let mut total = [0.0; N];
    let mut error = [0.0; N];
    for s in segs {
        for i in 0..N {
            total[i] += s.value[i];
            error[i] += s.error[i];
        }
    }
    (total, error)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    const R: f64 = RADIUS;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    /// Ball of radius r: V = 4/3 π r³ = π/6 for r = 1/2; A = 4π r² = π;
    /// ∫x² dV = ∫₀^r ρ²/3 · 4πρ² dρ = (4π/15) r⁵ = π/120 (by isotropy
    /// ∫x² = ∫|p|²/3).
    #[test]
    fn aspect_ratio_one_is_the_ball() {
        for kind in [ShapeKind::Sphere, ShapeKind::Cross, ShapeKind::Star] {
            let g = union_geometry(kind, 1.0);
            assert_relative_eq!(g.volume, PI / 6.0, max_relative = 1e-12);
            assert_relative_eq!(g.surface_area, PI, max_relative = 1e-12);
            for m in g.second_moments {
                assert_relative_eq!(m, 4.0 * PI / 15.0 * R.powi(5), max_relative = 1e-12);
            }
            assert_relative_eq!(sphericity(kind, 1.0), 1.0, max_relative = 1e-12);
        }
        // The sphere ignores its aspect ratio.
        assert_eq!(
            union_geometry(ShapeKind::Sphere, 7.0),
            union_geometry(ShapeKind::Sphere, 1.0)
        );
    }

    /// Single spherocylinder (half-length h, radius r) along x:
    /// V1 = 2πr²h + 4/3 πr³;
    /// ∫y² = ∫z² = cylinder 2h·πr⁴/4 + two hemispheres = ball (4π/15)r⁵;
    /// ∫x² = cylinder πr²·(2h)³/12 + 2·[∫u² + 2h∫u + h² V] over a hemisphere
    /// u ≥ 0, with ∫u² dV = (2π/15)r⁵, ∫u dV = πr⁴/4, V = 2πr³/3.
    #[test]
    fn single_spherocylinder_moments() {
        let none = Arms { y: false, z: false };
        for h in [0.0, 0.3, 1.0, 7.5] {
            let [v, ix, iy, iz] = body_moments(none, h, R, DEFAULT_TOL);
            let v1 = 2.0 * PI * R * R * h + 4.0 / 3.0 * PI * R.powi(3);
            let iyz = 2.0 * h * PI * R.powi(4) / 4.0 + 4.0 * PI / 15.0 * R.powi(5);
            let ixx = PI * R * R * (2.0 * h).powi(3) / 12.0
                + 2.0
                    * (2.0 * PI / 15.0 * R.powi(5)
                        + 2.0 * h * PI * R.powi(4) / 4.0
                        + h * h * 2.0 * PI * R.powi(3) / 3.0);
            assert_relative_eq!(v, v1, max_relative = 1e-12);
            assert_relative_eq!(iy, iyz, max_relative = 1e-12);
            assert_relative_eq!(iz, iyz, max_relative = 1e-12);
            assert_relative_eq!(ix, ixx, max_relative = 1e-12);
            // Area of a lone spherocylinder: 4πrh + 4πr².
            let a = surface_area_hr(none, h, R, DEFAULT_TOL);
            assert_relative_eq!(a, 4.0 * PI * R * h + 4.0 * PI * R * R, max_relative = 1e-13);
        }
    }

    /// Long arms (h ≥ r), inclusion–exclusion:
    /// V1 = 2πr²h + 4/3 πr³ (one spherocylinder);
    /// cross: two arms share a Steinmetz bicylinder 16r³/3 (for h ≥ r the
    /// intersection lies within |x|, |y| ≤ r ≤ h, i.e. in the cylindrical
    /// parts), V = 2V1 − 16r³/3;
    /// star: pairwise bicylinders, all three share the tricylinder
    /// 8(2 − √2)r³: V = 3V1 − 3·16r³/3 + 8(2 − √2)r³.
    /// Areas A = ∂V/∂r at fixed h (the union is the r-parallel body of the
    /// segments): one arm 4πrh + 4πr²; cross 2(4πrh + 4πr²) − 16r²; star
    /// 3(4πrh + 4πr²) − 48r² + 24(2 − √2)r². Directly: a cylinder at angle θ
    /// hides its generator over |x| < r|cos θ| inside the other cylinder, and
    /// 2∫₀^{2π} r·r|cos θ| dθ = 8r² (cross). For the star the hidden length is
    /// r·max(|cos θ|, |sin θ|): 2∫₀^{2π} r² max(…) dθ = 16r² ∫₀^{π/4} cos θ dθ
    /// = 8√2 r² per arm, and 3·(−8√2) r² = (−48 + 24(2 − √2)) r². ✓
    #[test]
    fn long_arms_match_closed_forms() {
        for a in [2.0, 3.0, 6.0, 11.0, 40.0] {
            let h = (a - 1.0) / 2.0;
            let r = R;
            let v1 = 2.0 * PI * r * r * h + 4.0 / 3.0 * PI * r.powi(3);
            let a1 = 4.0 * PI * r * h + 4.0 * PI * r * r;
            let bicyl = 16.0 * r.powi(3) / 3.0;
            let tricyl = 8.0 * (2.0 - 2f64.sqrt()) * r.powi(3);
            let cross = union_geometry(ShapeKind::Cross, a);
            assert_relative_eq!(cross.volume, 2.0 * v1 - bicyl, max_relative = 1e-10);
            assert_relative_eq!(
                cross.surface_area,
                2.0 * a1 - 16.0 * r * r,
                max_relative = 1e-10
            );
            let star = union_geometry(ShapeKind::Star, a);
            assert_relative_eq!(
                star.volume,
                3.0 * v1 - 3.0 * bicyl + tricyl,
                max_relative = 1e-10
            );
            let star_area = 3.0 * a1 - 48.0 * r * r + 24.0 * (2.0 - 2f64.sqrt()) * r * r;
            assert_relative_eq!(star.surface_area, star_area, max_relative = 1e-10);
        }
    }

    /// Steiner: the union is the set within distance r of the segments, so
    /// A = ∂V/∂r at fixed h. Central difference, step 1e-4: truncation
    /// ~δ²V'''/6 and rounding ~1e-12·V/δ, both ≪ 1e-6.
    #[test]
    fn area_is_derivative_of_volume() {
        let dr = 1e-4;
        for arms in [Arms { y: true, z: false }, Arms { y: true, z: true }] {
            for a in [1.05, 1.3, 1.5, 1.8, 2.5, 4.0, 9.0] {
                let h = (a - 1.0) / 2.0;
                let vp = body_moments(arms, h, R + dr, DEFAULT_TOL)[0];
                let vm = body_moments(arms, h, R - dr, DEFAULT_TOL)[0];
                let area = surface_area_hr(arms, h, R, DEFAULT_TOL);
                let fd = (vp - vm) / (2.0 * dr);
                assert!(rel(area, fd) < 1e-6, "{arms:?} a={a}: A={area} dV/dr={fd}");
            }
        }
    }

    /// Brute force: nested adaptive quadrature of A(x, z) = max_i a_i taken
    /// straight from the definitions (no piece logic, no exact inner integral).
    fn brute_moments(arms: Arms, h: f64, r: f64) -> [f64; 4] {
        let big_a = |x: f64, z: f64| {
            let dx = (x - h).max(0.0);
            let mut a = (r * r - z * z - dx * dx).max(0.0).sqrt();
            if arms.y && x * x + z * z < r * r {
                a = a.max(h + (r * r - x * x - z * z).sqrt());
            }
            if arms.z {
                let dz = (z - h).max(0.0);
                a = a.max((r * r - x * x - dz * dz).max(0.0).sqrt());
            }
            a
        };
        let inner = |z: f64| {
            let s = (r * r - z * z).max(0.0);
            let dz = (z - h).max(0.0);
            let x_end = if s > 0.0 { h + s.sqrt() } else { 0.0 }.max(if arms.z {
                (r * r - dz * dz).max(0.0).sqrt()
            } else {
                0.0
            });
            let mut br = vec![0.0, x_end];
            for x in [h, s.sqrt(), (r * r - dz * dz).max(0.0).sqrt()] {
                if x > 0.0 && x < x_end {
                    br.push(x);
                }
            }
            br.sort_by(f64::total_cmp);
            integrate(
                |x| {
                    let a = big_a(x, z);
                    [a, x * x * a, a.powi(3) / 3.0]
                },
                &br,
                1e-11,
            )
        };
        let mut tb = vec![0.0, FRAC_PI_2];
        if h < r {
            tb.push((h / r).asin());
            tb.push((h / r).acos());
        }
        tb.sort_by(f64::total_cmp);
        let core = integrate(
            |t| {
                let (st, ct) = t.sin_cos();
                let z = r * st;
                let [m0, m2, m3] = inner(z);
                [m0, m2, m3, z * z * m0].map(|v| v * r * ct)
            },
            &tb,
            1e-10,
        );
        let mut m = core;
        if arms.z && h > 0.0 {
            let tail = integrate(
                |z| {
                    let [m0, m2, m3] = inner(z);
                    [m0, m2, m3, z * z * m0]
                },
                &[r, h.max(r), h + r],
                1e-10,
            );
            for (mi, ti) in m.iter_mut().zip(tail) {
                *mi += ti;
            }
        }
        m.map(|v| 8.0 * v)
    }

    #[test]
    fn exact_inner_integral_matches_brute_force() {
        for arms in [Arms { y: true, z: false }, Arms { y: true, z: true }] {
            for a in [1.1, 1.4, 1.7, 2.0, 2.3, 3.0, 6.0] {
                let h = (a - 1.0) / 2.0;
                let exact = body_moments(arms, h, R, DEFAULT_TOL);
                let brute = brute_moments(arms, h, R);
                for i in 0..4 {
                    assert!(
                        rel(exact[i], brute[i]) < 1e-8,
                        "{arms:?} a={a} component {i}: {} vs {}",
                        exact[i],
                        brute[i]
                    );
                }
            }
        }
    }

    /// Independent check of the whole pipeline: midpoint rule on a cubic grid
    /// over the octant with the point-in-union test taken from the
    /// definition (distance to some arm's segment below r). The grid error
    /// is ~1e-4 relative, so 2e-3 is a loose but meaningful bound.
    #[test]
    fn grid_midpoint_rule_agrees() {
        for kind in [ShapeKind::Cross, ShapeKind::Star] {
            for a in [1.3, 1.8, 2.6] {
                let h = half_length(kind, a);
                let arms = Arms::of(kind);
                let inside = |p: [f64; 3]| {
                    let d2 = |k: usize| -> f64 {
                        (0..3)
                            .map(|j| {
                                if j == k {
                                    (p[j] - h).max(0.0).powi(2)
                                } else {
                                    p[j] * p[j]
                                }
                            })
                            .sum()
                    };
                    d2(0) < R * R || (arms.y && d2(1) < R * R) || (arms.z && d2(2) < R * R)
                };
                let n = 240;
                let cell = (h + R) / n as f64;
                let mut m = [0.0f64; 4];
                for i in 0..n {
                    for j in 0..n {
                        for k in 0..n {
                            let p = [i, j, k].map(|v| (v as f64 + 0.5) * cell);
                            if inside(p) {
                                m[0] += 1.0;
                                m[1] += p[0] * p[0];
                                m[2] += p[1] * p[1];
                                m[3] += p[2] * p[2];
                            }
                        }
                    }
                }
                let grid = m.map(|v| 8.0 * v * cell.powi(3));
                let g = union_geometry(kind, a);
                let exact = [
                    g.volume,
                    g.second_moments[0],
                    g.second_moments[1],
                    g.second_moments[2],
                ];
                for i in 0..4 {
                    assert!(
                        rel(grid[i], exact[i]) < 2e-3,
                        "{kind} a={a} [{i}]: grid {} vs {}",
                        grid[i],
                        exact[i]
                    );
                }
            }
        }
    }

    /// Tolerances 1e-9 and 1e-12 agree to 1e-8 relative (convergence).
    #[test]
    fn converged_in_tolerance() {
        for kind in [ShapeKind::Cross, ShapeKind::Star] {
            for a in [1.02, 1.17, 1.5, 1.9, 2.0, 2.1, 3.0, 8.5, 50.0] {
                let arms = Arms::of(kind);
                let h = half_length(kind, a);
                let coarse = geometry_hr(arms, h, R, 1e-9);
                let fine = geometry_hr(arms, h, R, 1e-12);
                let pairs = [
                    (coarse.volume, fine.volume),
                    (coarse.surface_area, fine.surface_area),
                ]
                .into_iter()
                .chain(coarse.second_moments.into_iter().zip(fine.second_moments));
                for (c, f) in pairs {
                    assert!(rel(c, f) < 1e-8, "{kind} a={a}: {c} vs {f}");
                }
            }
        }
    }

    /// Cylinder side, numerically from the brief's occlusion test: the point
    /// (x, r cos θ, r sin θ) is inside arm y iff x² < c_y(θ) =
    /// r² cos²θ − max(r|cos θ| − h, 0)² (arm z: cos ↔ sin); exposed length
    /// h − min(h, max(√c_y, √c_z)), area 2∫₀^{2π} r (...) dθ.
    #[test]
    fn cylinder_side_matches_occlusion_integral() {
        for arms in [Arms { y: true, z: false }, Arms { y: true, z: true }] {
            for a in [1.1, 1.5, 1.9, 2.0, 2.6, 5.0] {
                let h = (a - 1.0) / 2.0;
                let cfun = |t: f64| {
                    (R * R * t * t - (R * t.abs() - h).max(0.0).powi(2))
                        .max(0.0)
                        .sqrt()
                };
                let f = |th: f64| {
                    let (s, c) = th.sin_cos();
                    let hide = if arms.z {
                        cfun(c).max(cfun(s))
                    } else {
                        cfun(c)
                    };
                    [2.0 * R * (h - h.min(hide))]
                };
                let mut br: Vec<f64> = (0..=8).map(|k| k as f64 * FRAC_PI_4).collect();
                let th0 = (h / R).min(1.0).acos();
                for k in 0..4 {
                    let base = k as f64 * FRAC_PI_2;
                    br.extend([
                        base + th0,
                        base + FRAC_PI_2 - th0,
                        base + th0.min(FRAC_PI_2),
                    ]);
                }
                br.retain(|x| (0.0..=2.0 * PI).contains(x));
                br.sort_by(f64::total_cmp);
                let [num] = integrate(f, &br, 1e-13);
                assert_relative_eq!(
                    cylinder_exposed(arms, h, R),
                    num,
                    max_relative = 1e-11,
                    epsilon = 1e-14
                );
            }
        }
    }

    /// Cap occlusion: the brute condition (distance² of the cap point to the
    /// y segment < r²) equals the linear criterion |n_y| − n_x > h/r, and the
    /// first hidden polar angle α* from bisection equals the closed form.
    #[test]
    fn cap_occlusion_closed_form_matches_bisection() {
        let inside_y = |h: f64, al: f64, phi: f64| {
            let p = [
                h + R * al.cos(),
                R * al.sin() * phi.cos(),
                R * al.sin() * phi.sin(),
            ];
            p[0] * p[0] + p[2] * p[2] + (p[1].abs() - h).max(0.0).powi(2) < R * R
        };
        for h in [0.01, 0.1, 0.25, 0.4, 0.49] {
            for phi in [0.0f64, 0.2, 0.5, 0.9, 1.2] {
                let cos_star = hidden_cap_cos(phi.cos(), h / R);
                if cos_star == 0.0 {
                    assert!(!inside_y(h, FRAC_PI_2 - 1e-9, phi));
                    continue;
                }
                let (mut lo, mut hi) = (0.0, FRAC_PI_2); // visible at lo, hidden at hi
                for _ in 0..100 {
                    let mid = 0.5 * (lo + hi);
                    if inside_y(h, mid, phi) {
                        hi = mid
                    } else {
                        lo = mid
                    }
                }
                assert!((lo.cos() - cos_star).abs() < 1e-12, "h={h} φ={phi}");
            }
        }
    }

    proptest! {
        #[test]
        fn cap_criterion_is_linear(h in 0.001f64..0.499, al in 0.0f64..FRAC_PI_2, phi in 0.0f64..(2.0 * PI)) {
            let n = [al.cos(), al.sin() * phi.cos(), al.sin() * phi.sin()];
            let p = n.map(|v| R * v);
            let px = h + p[0];
            let d2 = px * px + p[2] * p[2] + (p[1].abs() - h).max(0.0).powi(2) - R * R;
            let lin = n[1].abs() - n[0] - h / R;
            // Same sign (skip points within rounding of the boundary).
            prop_assume!(d2.abs() > 1e-12 && lin.abs() > 1e-12);
            prop_assert_eq!(d2 < 0.0, lin > 0.0);
        }
    }

    #[test]
    fn second_moment_symmetries() {
        for a in [1.0, 1.3, 2.0, 3.0, 11.0] {
            let s = union_geometry(ShapeKind::Star, a).second_moments;
            // Star: invariant under permutations of the axes.
            assert_relative_eq!(s[0], s[1], max_relative = 1e-10);
            assert_relative_eq!(s[0], s[2], max_relative = 1e-10);
            let c = union_geometry(ShapeKind::Cross, a).second_moments;
            // Cross: x ↔ y symmetric; z (normal to the plane) differs for h > 0.
            assert_relative_eq!(c[0], c[1], max_relative = 1e-10);
            if a > 1.0 {
                assert!(c[2] < 0.99 * c[0], "a={a}: {c:?}");
            }
        }
    }

    #[test]
    fn sphericity_decreases_monotonically() {
        for kind in [ShapeKind::Cross, ShapeKind::Star] {
            let mut prev = sphericity(kind, 1.0);
            let mut a = 1.0;
            while a < MAX_ASPECT_RATIO {
                a = (a + if a < 3.0 { 0.01 } else { 0.25 }).min(MAX_ASPECT_RATIO);
                let psi = sphericity(kind, a);
                assert!(psi < prev, "{kind}: Ψ({a}) = {psi} ≥ {prev}");
                prev = psi;
            }
            let (lo, hi) = sphericity_range(kind);
            assert_eq!(hi, 1.0);
            assert_eq!(lo, prev);
        }
        assert_eq!(sphericity_range(ShapeKind::Sphere), (1.0, 1.0));
    }

    #[test]
    fn inverse_round_trips() {
        for kind in [ShapeKind::Cross, ShapeKind::Star] {
            for a in [1.001, 1.17, 1.5, 2.0, 3.0, 4.7, 8.5, 11.0, 30.0, 49.9] {
                let psi = sphericity(kind, a);
                let back = aspect_ratio_for_sphericity(kind, psi).expect("in range");
                assert!((back - a).abs() < 1e-9 * a, "{kind}: {a} → {psi} → {back}");
                assert!((sphericity(kind, back) - psi).abs() < 1e-10);
            }
            let (lo, hi) = sphericity_range(kind);
            assert_eq!(aspect_ratio_for_sphericity(kind, hi), Some(1.0));
            let at_lo = aspect_ratio_for_sphericity(kind, lo).expect("edge");
            assert!((at_lo - MAX_ASPECT_RATIO).abs() < 1e-9);
            assert_eq!(aspect_ratio_for_sphericity(kind, lo - 1e-6), None);
            assert_eq!(aspect_ratio_for_sphericity(kind, 1.0 + 1e-6), None);
            assert_eq!(aspect_ratio_for_sphericity(kind, f64::NAN), None);
        }
        assert_eq!(
            aspect_ratio_for_sphericity(ShapeKind::Sphere, 1.0),
            Some(1.0)
        );
        assert_eq!(aspect_ratio_for_sphericity(ShapeKind::Sphere, 0.9), None);
    }

    #[test]
    fn degenerate_inputs_never_nan() {
        for kind in [ShapeKind::Sphere, ShapeKind::Cross, ShapeKind::Star] {
            for a in [
                f64::NAN,
                -3.0,
                0.0,
                0.5,
                1.0,
                1.0 + 1e-15,
                f64::INFINITY,
                1e300,
            ] {
                let g = union_geometry(kind, a);
                let all = [
                    g.volume,
                    g.surface_area,
                    g.second_moments[0],
                    g.second_moments[1],
                    g.second_moments[2],
                ];
                assert!(
                    all.iter().all(|v| v.is_finite() && *v > 0.0),
                    "{kind} {a}: {g:?}"
                );
                assert!(sphericity(kind, a).is_finite());
            }
        }
    }

    /// Conzelmann et al. (2020): Ψ of crosses and stars at their
    /// aspect ratios, quoted to about ±0.005.
    #[test]
    fn paper_reference_sphericities() {
        let cross = [
            (1.17, 0.995),
            (1.5, 0.96),
            (3.0, 0.754),
            (6.0, 0.585),
            (8.5, 0.518),
            (11.0, 0.473),
        ];
        let star = [
            (1.19, 0.995),
            (2.0, 0.86),
            (3.0, 0.702),
            (4.0, 0.619),
            (6.0, 0.53),
            (8.5, 0.461),
            (11.0, 0.419),
        ];
        for (kind, table) in [(ShapeKind::Cross, &cross[..]), (ShapeKind::Star, &star[..])] {
            for &(a, psi) in table {
                let got = sphericity(kind, a);
                println!("{kind} a={a}: Ψ={got:.6} (paper {psi})");
                assert!(
                    (got - psi).abs() <= 0.005,
                    "{kind} a={a}: Ψ={got} vs paper {psi}"
                );
            }
        }
    }

    /// Paper Table II. D1 is the centre distance of two crosses with one's
    /// arm tip nested in the other's notch (centre offset (d, (L + d)/2) in
    /// the plane), so D1/L = sqrt(d² + ((L + d)/2)²)/L depends on Ψ only
    /// through L/d: the table checks our Ψ → L/d inverse. With d = 1, L = a:
    /// Ψ: 0.473 → 0.55, 0.518 → 0.57, 0.585 → 0.61, 0.754 → 0.75.
    /// (The Ψ = 0.995 row is not of this configuration: see docs/spec.md §2.)
    /// Star: J1/L = √3/a (J1 = √3 d) at Ψ = 0.702 → 0.58.
    #[test]
    fn paper_length_ratios_via_inverse() {
        for (psi, want) in [(0.473, 0.55), (0.518, 0.57), (0.585, 0.61), (0.754, 0.75)] {
            let a = aspect_ratio_for_sphericity(ShapeKind::Cross, psi).expect("in range");
            let d1 = (1.0 + (0.5 * (a + 1.0)).powi(2)).sqrt();
            println!("cross Ψ={psi}: a={a:.4}, D1/L={:.4}", d1 / a);
            assert!(
                (d1 / a - want).abs() <= 0.01,
                "Ψ={psi}: a={a}, D1/L={}",
                d1 / a
            );
        }
        let a = aspect_ratio_for_sphericity(ShapeKind::Star, 0.702).expect("in range");
        println!("star Ψ=0.702: a={a:.4}, J1/L={:.4}", 3f64.sqrt() / a);
        assert!((3f64.sqrt() / a - 0.58).abs() <= 0.01, "a={a}");
    }

    /// Gauss–Kronrod rule: K15 integrates x^20 exactly, and the adaptive
    /// driver resolves a sqrt endpoint singularity: ∫₀¹ √x dx = 2/3.
    #[test]
    fn quadrature_helper() {
        let [v] = integrate(|x: f64| [x.powi(20)], &[-1.0, 1.0], 1e-14);
        assert_relative_eq!(v, 2.0 / 21.0, max_relative = 1e-14);
        let [w] = integrate(|x: f64| [x.sqrt()], &[0.0, 1.0], 1e-12);
        assert_relative_eq!(w, 2.0 / 3.0, max_relative = 1e-11);
    }
}
