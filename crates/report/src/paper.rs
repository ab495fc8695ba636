//! Reference values of Conzelmann et al., Phys. Rev. E 102, 062902 (2020),
//! as docs/spec.md §7 reads them, and the analytic distances and geometric Ψ_crit
//! the report prints beside the measured ones. All values dimensionless.

use serde::Serialize;

use granular_physics::dem::shape::critical_sphericity;
use granular_physics::geometry::Domain;
use granular_physics::geometry::ShapeKind;
use granular_physics::geometry::union::aspect_ratio_for_sphericity;

/// 2D crosses: k = 1.42 at Ψ = 0.995 (paper Sec. III A).
pub const K_2D_HIGH: (f64, f64) = (0.995, 1.42);
/// 2D crosses: k = 1.32 at Ψ = 0.47.
pub const K_2D_LOW: (f64, f64) = (0.47, 1.32);
/// The linear fit as printed in the paper's Fig. 6 caption, `(a, b)`; the
/// sign of `a` is a typo (docs/spec.md §7).
pub const LINEAR_PRINTED: (f64, f64) = (0.18, 1.43);
/// Pseudo-2D T = 2L: `k = −A(1 − Ψ)^B + C`, `(A, B, C)` (Fig. 6 caption).
pub const PAPER_FORM_T2: (f64, f64, f64) = (2.03, 2.43, 1.29);
/// k = 1.38 ± 0.14 for Ψ > 0.7 in pseudo-2D and 3D.
pub const K_PLATEAU: (f64, f64) = (1.38, 0.14);
/// Ψ above which the plateau holds.
pub const K_PLATEAU_PSI_MIN: f64 = 0.7;
/// k = 0.87 ± 0.13 at Ψ = 0.42: `(Ψ, k, ±)`.
pub const K_LOWEST: (f64, f64, f64) = (0.42, 0.87, 0.13);
/// k between 1.28 and 1.47 for the most spherical clusters, Ψ = 0.995,
/// over the domains (paper Sec. III A; not a value for spheres, which the
/// paper shows in Fig. 5 without a k).
pub const K_HIGH_PSI: (f64, f64, f64) = (0.995, 1.28, 1.47);
/// Mueth et al. (3D glass spheres): k = β = 1.5.
pub const K_MUETH: f64 = 1.5;
/// Mueth et al.'s P(f) = a (1 − b e^{−f²}) e^{−β f}: `(a, b, β)` =
/// (3, 0.75, 1.5) (Mueth, Jaeger & Nagel, PRE 57, 3164, 1998), the curve of
/// the paper's Fig. 5.
pub const MUETH_CURVE: (f64, f64, f64) = (3.0, 0.75, 1.5);
/// This project's two tail estimators on Mueth's curve (`MUETH_CURVE`):
/// `(k, k_eq2)`, from the curve's bin averages over the 50 bins of 0.2
/// with 10⁸ values (counts rounded), so that "β = 1.5" and our k can be
/// compared like for like.
pub fn estimators_on_mueth_curve() -> (Option<f64>, Option<f64>) {
    use granular_physics::analysis::fit::mueth_density;
    let (a, b, beta) = MUETH_CURVE;
    let mut h = granular_physics::analysis::forces::force_histogram(&[]);
    let total = 1e8;
    let width = h.bin_width;
    // Bin averages by the midpoint rule on 200 sub-intervals.
    let averages: Vec<f64> = h
        .bin_centres
        .iter()
        .map(|&c| {
            (0..200)
                .map(|i| {
                    let f = c - 0.5 * width + (i as f64 + 0.5) * width / 200.0;
                    mueth_density(f, a, b, beta)
                })
                .sum::<f64>()
                / 200.0
        })
        .collect();
    let mass: f64 = averages.iter().sum::<f64>() * width;
    h.counts = averages
        .iter()
        .map(|p| (total * p * width / mass).round() as u64)
        .collect();
    h.total = h.counts.iter().sum();
    let norm = h.total as f64 * width;
    h.densities = h.counts.iter().map(|&c| c as f64 / norm).collect();
    let k = granular_physics::analysis::tail_exponent(&h)
        .ok()
        .map(|t| t.k);
    let k_eq2 = granular_physics::analysis::eq2::k_eq2(&h).ok().map(|t| t.k);
    (k, k_eq2)
}

/// The paper's Ψ_crit: ≈ 0.75 for crosses, ≈ 0.7 for stars.
pub const PSI_CRIT_CROSS: f64 = 0.75;
pub const PSI_CRIT_STAR: f64 = 0.7;

/// The 2D line through the paper's own end points, `(a, b)` of
/// `k = a(1 − Ψ) + b` (a ≈ −0.19, b ≈ 1.42).
pub fn linear_data_implied() -> (f64, f64) {
    let (x_hi, k_hi) = (1.0 - K_2D_HIGH.0, K_2D_HIGH.1);
    let (x_lo, k_lo) = (1.0 - K_2D_LOW.0, K_2D_LOW.1);
    let a = (k_hi - k_lo) / (x_hi - x_lo);
    (a, k_hi - a * x_hi)
}

/// What the paper says for one (domain, shape) entry; `None` where it
/// says nothing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperValues {
    /// Linear fit `(a, b)` implied by the paper's 2D values.
    pub linear: Option<[f64; 2]>,
    /// The same as printed (sign typo of `a`).
    pub linear_printed: Option<[f64; 2]>,
    /// `(A, B, C)` of the exponential form.
    pub paper_form: Option<[f64; 3]>,
    /// Ψ_crit of the paper.
    pub psi_crit: Option<f64>,
    /// `(k, ±)` for Ψ > 0.7.
    pub k_plateau: Option<[f64; 2]>,
    /// `(Ψ, k, ±)` at the lowest sphericity.
    pub k_lowest: Option<[f64; 3]>,
    /// `(Ψ, k)` end points of the 2D series.
    pub k_2d: Option<[[f64; 2]; 2]>,
    /// `(Ψ, k_lo, k_hi)`: the range of k of the Ψ = 0.995 clusters.
    pub k_high_psi: Option<[f64; 3]>,
    /// Mueth et al.'s k.
    pub k_mueth: f64,
}

/// The paper's values for a domain and shape (docs/spec.md §7).
pub fn paper_values(domain: Domain, shape: ShapeKind) -> PaperValues {
    let (cross, star) = (shape == ShapeKind::Cross, shape == ShapeKind::Star);
    let two_d_crosses = cross && domain == Domain::TwoD;
    let stars_3d = star && domain != Domain::TwoD;
    let (a, b) = linear_data_implied();
    PaperValues {
        linear: two_d_crosses.then_some([a, b]),
        linear_printed: two_d_crosses.then_some([LINEAR_PRINTED.0, LINEAR_PRINTED.1]),
        paper_form: (star && domain == Domain::Pseudo2dT2).then_some([
            PAPER_FORM_T2.0,
            PAPER_FORM_T2.1,
            PAPER_FORM_T2.2,
        ]),
        psi_crit: if cross {
            Some(PSI_CRIT_CROSS)
        } else if star {
            Some(PSI_CRIT_STAR)
        } else {
            None
        },
        k_plateau: stars_3d.then_some([K_PLATEAU.0, K_PLATEAU.1]),
        k_lowest: stars_3d.then_some([K_LOWEST.0, K_LOWEST.1, K_LOWEST.2]),
        k_2d: two_d_crosses.then_some([[K_2D_HIGH.0, K_2D_HIGH.1], [K_2D_LOW.0, K_2D_LOW.1]]),
        k_high_psi: (cross || star).then_some([K_HIGH_PSI.0, K_HIGH_PSI.1, K_HIGH_PSI.2]),
        k_mueth: K_MUETH,
    }
}

/// Geometric Ψ_crit of a shape (`docs/physics.md`): crosses 0.754, stars
/// 0.7796, spheres and unknown shapes `None`.
pub fn geometric_psi_crit(shape: ShapeKind) -> Option<f64> {
    critical_sphericity(shape)
}

/// L/d of a shape at Ψ, from the run (`recorded`) or else from the union
/// geometry.
pub fn aspect_ratio(shape: ShapeKind, psi: f64, recorded: Option<f64>) -> Option<f64> {
    recorded.or_else(|| aspect_ratio_for_sphericity(shape, psi))
}

/// An analytic centre distance of interlocking particles, over L.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Interlock {
    /// "D1", "D2", "D3" (crosses, paper Eq. 11), "J1", "2J1" (stars,
    /// Eq. 12) or "d" (spheres in contact).
    pub label: String,
    /// Distance over the particle length, `r/L` [-].
    pub r_over_l: f64,
}

/// Closest centre distance of two planar crosses over `d`, for a cross of
/// aspect ratio `a = L/d`.
///
/// - `L/d ≥ 3` (paper Eq. 11): one particle's arm tip nested in the other's
///   notch, touching both its arms, `D1 = sqrt(d² + ((L + d)/2)²)`.
/// - `L/d < 3`: that configuration does not fit (it needs arms longer than
///   `d` beyond the core, `docs/physics.md`); the closest one is an arm tip
///   nested between the tips of a neighbour turned by 45° (docs/spec.md §2, the
///   paper's Table II row Ψ = 0.995): with `h = (L − d)/2`,
///   `D1 = h(1 + 1/√2) + sqrt(d² − h²/2)`, which gives `D1/L = 0.98` at
///   `L/d = 1.17`.
pub fn cross_contact_distance_over_d(a: f64) -> f64 {
    if a >= 3.0 {
        (1.0 + (0.5 * (a + 1.0)).powi(2)).sqrt()
    } else {
        let h = 0.5 * (a - 1.0).max(0.0);
        h * (1.0 + std::f64::consts::FRAC_1_SQRT_2) + (1.0 - 0.5 * h * h).sqrt()
    }
}

/// Interlocking distances over L for a shape of aspect ratio `a = L/d`:
/// crosses `D1` ([`cross_contact_distance_over_d`]), `D2 = 2 D1`,
/// `D3 = 3 D1` (paper Eq. 11); stars `J1/L = √3 d/L` (Eq. 12) and `2 J1`
/// (the paper's expected second peak); spheres `d/L = 1`. Empty for unknown
/// shapes or a non-positive `a`.
pub fn interlocking_distances(shape: ShapeKind, a: Option<f64>) -> Vec<Interlock> {
    let item = |label: &str, r: f64| Interlock {
        label: label.to_string(),
        r_over_l: r,
    };
    let Some(a) = a.filter(|a| a.is_finite() && *a >= 1.0) else {
        return Vec::new();
    };
    match shape {
        ShapeKind::Cross => {
            let d1 = cross_contact_distance_over_d(a) / a;
            vec![item("D1", d1), item("D2", 2.0 * d1), item("D3", 3.0 * d1)]
        }
        ShapeKind::Star => {
            let j1 = 3f64.sqrt() / a;
            vec![item("J1", j1), item("2J1", 2.0 * j1)]
        }
        ShapeKind::Sphere => vec![item("d", 1.0)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_implied_line_has_the_sign_spec_says() {
        let (a, b) = linear_data_implied();
        assert!((a + 0.1905).abs() < 1e-3, "{a}");
        assert!((b - 1.421).abs() < 1e-3, "{b}");
    }

    /// Paper Table II, Ψ = 0.754 (L/d = 3): D1/L = 0.75, D2/L = 1.49,
    /// D3/L = 2.24; stars at Ψ = 0.702 (L/d = 3): J1/L = 0.58.
    #[test]
    fn interlocking_distances_match_table_ii() {
        let d = interlocking_distances(ShapeKind::Cross, Some(3.0));
        let r: Vec<f64> = d.iter().map(|x| x.r_over_l).collect();
        assert!((r[0] - 0.745).abs() < 0.006 && (r[1] - 1.49).abs() < 0.01);
        assert!((r[2] - 2.24).abs() < 0.01);
        // Ψ = 0.995 (L/d = 1.17): 0.98, 1.95, 2.93 (Table II, docs/spec.md §2).
        let d = interlocking_distances(ShapeKind::Cross, Some(1.17));
        let want = [0.98, 1.95, 2.93];
        assert!(
            d.iter()
                .zip(want)
                .all(|(x, w)| (x.r_over_l - w).abs() < 0.01),
            "{d:?}"
        );
        // Table II's other rows: Ψ = 0.473, 0.518, 0.585 (L/d 11, 8.5, 6).
        for (a, d1) in [(11.0, 0.55), (8.5, 0.57), (6.0, 0.61)] {
            let r = interlocking_distances(ShapeKind::Cross, Some(a))[0].r_over_l;
            assert!((r - d1).abs() < 0.01, "L/d = {a}: {r}");
        }
        let j = interlocking_distances(ShapeKind::Star, Some(3.0));
        assert!((j[0].r_over_l - 0.577).abs() < 0.001);
        assert!(interlocking_distances(ShapeKind::Cross, None).is_empty());
        assert!((geometric_psi_crit(ShapeKind::Cross).unwrap_or(0.0) - 0.754).abs() < 1e-3);
        assert!(geometric_psi_crit(ShapeKind::Sphere).is_none());
    }
}
