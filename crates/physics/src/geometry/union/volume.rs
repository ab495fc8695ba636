//! Volume and second moments of the union (module `union`, "Method").

use std::f64::consts::FRAC_PI_2;

use super::Arms;
use super::quadrature::integrate;

/// `[V, ∫x² dV, ∫y² dV, ∫z² dV]` of the union.
pub(super) fn body_moments(arms: Arms, h: f64, r: f64, tol: f64) -> [f64; 4] {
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
pub(super) fn core_moments(arms: Arms, h: f64, r: f64, tol: f64) -> [f64; 4] {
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
pub(super) fn tail_moments(arms: Arms, h: f64, r: f64, tol: f64) -> [f64; 4] {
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
pub(super) enum Piece {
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
pub(super) fn arc_moments(c: f64, x0: f64, rr: f64, x1: f64, x2: f64) -> [f64; 3] {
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
pub(super) fn local_coordinate(x: f64, x0: f64, rho: f64) -> f64 {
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
pub(super) fn arc_antiderivatives(u: f64, rr: f64) -> [f64; 5] {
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
pub(super) fn slice_pieces(arms: Arms, h: f64, r: f64, z: f64) -> Pieces {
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
pub(super) fn slice_moments(pieces: &Pieces) -> [f64; 3] {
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
pub(super) fn add_winner(pieces: &[Piece], x1: f64, x2: f64, total: &mut [f64; 3]) {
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
pub(super) fn intersections(p: &Piece, q: &Piece) -> [Option<f64>; 2] {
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
pub(super) fn line_circle(d: f64, x0: f64, rr: f64) -> [Option<f64>; 2] {
    let disc = rr - d * d;
    if d < 0.0 || disc < 0.0 {
        return [None, None];
    }
    let s = disc.sqrt();
    [Some(x0 - s), Some(x0 + s)]
}

/// `x` coordinates of the intersections of two circles given as
/// `(centre x, centre y, radius²)`.
pub(super) fn circle_circle(a: (f64, f64, f64), b: (f64, f64, f64)) -> [Option<f64>; 2] {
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
