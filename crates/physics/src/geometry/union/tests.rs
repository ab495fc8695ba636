//! Tests of the union geometry against closed forms and sampling.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

use super::quadrature::integrate;
use super::surface::{cylinder_exposed, hidden_cap_cos};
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
