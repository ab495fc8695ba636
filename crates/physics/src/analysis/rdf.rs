//! Radial distribution function of particle centres of mass (Conzelmann et
//! al., PRE 2020, Eqs. 9–10; docs/spec.md §6).
//!
//! `G(r) = N_pairs(r) / (shell(r) · N_ref · ρ_N)`, where `N_pairs(r)`
//! counts, over the `N_ref` reference particles, the particles (among all)
//! whose centre lies in the bin of width `Δr` at distance `r`;
//! `shell(r) = 2π r Δr` on the `(x, y)` positions in 2D and pseudo-2D
//! (`ρ_N` per area), `4π r² Δr` in 3D (`ρ_N` per volume), with `r` the bin
//! centre. (The paper's Eq. 9 prints `4 r² Δr`; docs/spec.md §6's `4π r² Δr` is
//! the shell volume.) Bins: `r/L` from 0 to 3 in steps of 0.01.
//!
//! Reference particles (Eq. 10, `N_10L`): centres at least the margin from
//! every confining wall of the region — 10 L from the side (x) walls,
//! bottom and top in 2D and pseudo-2D (no condition along the thin z
//! direction), 10 L from bottom and top and 3 L from the cylinder wall in
//! 3D. Their neighbours out to 3 L therefore all lie inside the domain.
//!
//! Pairs are found with a cell list (cells of edge 3 L, sorted by cell key
//! and looked up by binary search): `O(N log N)`, no all-pairs loop.

pub use super::rdf_curve::Rdf;
use super::rdf_peaks::{RdfPeak, rdf_peaks};

/// RDF bin width over L [-].
pub const RDF_BIN_OVER_L: f64 = 0.01;
/// Number of RDF bins (`r/L` from 0 to 3).
pub const RDF_BINS: usize = 300;
/// Largest `r/L` of the RDF [-].
pub const RDF_RANGE_OVER_L: f64 = RDF_BINS as f64 * RDF_BIN_OVER_L;
/// Reference margin from the walls in 2D / pseudo-2D, and from bottom and
/// top in 3D, over L [-] (paper Eq. 10).
pub const RDF_WALL_MARGIN_OVER_L: f64 = 10.0;
/// Reference margin from the cylinder wall in 3D, over L [-].
pub const RDF_CYLINDER_MARGIN_OVER_L: f64 = 3.0;

/// Where the packing is and which particles may be references [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RdfGeometry {
    /// 2D and pseudo-2D: distances on `(x, y)`; the box
    /// `[x0, x1] × [y0, y1]` (`ρ_N = N / (W H)`); references are at least
    /// `margin` from all four of its sides.
    Planar {
        x: [f64; 2],
        y: [f64; 2],
        margin: f64,
    },
    /// 3D: a cylinder about the vertical line through `(x, z) = axis`,
    /// from `y0` to `y1` (`ρ_N = N / (π R² H)`); references are at least
    /// `axial_margin` from bottom and top and `radial_margin` from the
    /// cylinder wall.
    Cylinder {
        axis: [f64; 2],
        radius: f64,
        y: [f64; 2],
        axial_margin: f64,
        radial_margin: f64,
    },
}

/// An RDF with its reference count and peaks.
#[derive(Debug, Clone, PartialEq)]
pub struct RdfResult {
    pub rdf: Rdf,
    /// First (up to three) peaks of G ([`super::rdf_peaks`]).
    pub peaks: Vec<RdfPeak>,
    /// `N_ref` of Eq. 10.
    pub n_reference: usize,
    /// `ρ_N` [m⁻² in 2D/pseudo-2D, m⁻³ in 3D].
    pub number_density: f64,
}

impl RdfGeometry {
    fn spatial(&self) -> bool {
        matches!(self, RdfGeometry::Cylinder { .. })
    }

    /// Area (planar) or volume (cylinder) of the region, or why it has
    /// none.
    fn measure(&self) -> Result<f64, String> {
        let m = match *self {
            RdfGeometry::Planar { x, y, margin } => {
                if !margin.is_finite() || margin < 0.0 {
                    return Err(format!("reference margin {margin} m is not valid"));
                }
                (x[1] - x[0]) * (y[1] - y[0])
            }
            RdfGeometry::Cylinder {
                radius,
                y,
                axial_margin,
                radial_margin,
                ..
            } => {
                if !(axial_margin.is_finite()
                    && axial_margin >= 0.0
                    && radial_margin.is_finite()
                    && radial_margin >= 0.0)
                {
                    return Err("reference margins are not valid".into());
                }
                std::f64::consts::PI * radius * radius * (y[1] - y[0])
            }
        };
        if m.is_finite() && m > 0.0 {
            Ok(m)
        } else {
            Err(format!(
                "the RDF region has no positive finite size ({m:e})"
            ))
        }
    }

    fn is_reference(&self, p: &[f64; 3]) -> bool {
        match *self {
            RdfGeometry::Planar { x, y, margin } => {
                p[0] - x[0] >= margin
                    && x[1] - p[0] >= margin
                    && p[1] - y[0] >= margin
                    && y[1] - p[1] >= margin
            }
            RdfGeometry::Cylinder {
                axis,
                radius,
                y,
                axial_margin,
                radial_margin,
            } => {
                let rho = (p[0] - axis[0]).hypot(p[2] - axis[1]);
                p[1] - y[0] >= axial_margin
                    && y[1] - p[1] >= axial_margin
                    && radius - rho >= radial_margin
            }
        }
    }

    fn describe_margins(&self, length: f64) -> String {
        match *self {
            RdfGeometry::Planar { margin, .. } => {
                format!(
                    "{:.3} L from the side walls, bottom and top",
                    margin / length
                )
            }
            RdfGeometry::Cylinder {
                axial_margin,
                radial_margin,
                ..
            } => format!(
                "{:.3} L from bottom and top and {:.3} L from the cylinder wall",
                axial_margin / length,
                radial_margin / length
            ),
        }
    }
}

/// Cell list over points (planar points have z = 0) with cubic cells of
/// edge `cell`, stored as (key, index) pairs sorted by key.
struct CellList {
    cell: f64,
    entries: Vec<([i64; 3], usize)>,
}

impl CellList {
    fn key(&self, p: &[f64; 3]) -> [i64; 3] {
        // `as i64` saturates for huge coordinates; points were checked finite.
        [
            (p[0] / self.cell).floor() as i64,
            (p[1] / self.cell).floor() as i64,
            (p[2] / self.cell).floor() as i64,
        ]
    }

    fn new(points: &[[f64; 3]], cell: f64) -> Self {
        let mut list = CellList {
            cell,
            entries: Vec::with_capacity(points.len()),
        };
        list.entries = points
            .iter()
            .enumerate()
            .map(|(i, p)| (list.key(p), i))
            .collect();
        list.entries.sort_unstable();
        list
    }

    /// Indices of the points in the cell `key`.
    fn cell_members(&self, key: [i64; 3]) -> impl Iterator<Item = usize> + '_ {
        let start = self.entries.partition_point(|(k, _)| *k < key);
        self.entries[start..]
            .iter()
            .take_while(move |(k, _)| *k == key)
            .map(|(_, i)| *i)
    }
}

/// `G(r)` of Eqs. 9–10 for the centres `positions` [m] in `geometry`, with
/// `r` in units of the nominal length `length` [m].
///
/// Non-finite positions are dropped (and not counted in `ρ_N`). `Err` with
/// the reason when the geometry or length is unusable, there is no
/// particle, or no particle qualifies as a reference ("no particle is
/// 10.000 L from …").
pub fn radial_distribution(
    positions: &[[f64; 3]],
    geometry: &RdfGeometry,
    length: f64,
) -> Result<RdfResult, String> {
    if !(length.is_finite() && length > 0.0) {
        return Err(format!("nominal length L = {length} m must be positive"));
    }
    let measure = geometry.measure()?;
    let spatial = geometry.spatial();
    // Points in the metric of the RDF: planar ones lose z.
    let points: Vec<[f64; 3]> = positions
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .map(|p| if spatial { *p } else { [p[0], p[1], 0.0] })
        .collect();
    if points.is_empty() {
        return Err("no particle".into());
    }
    let refs: Vec<usize> = positions
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .enumerate()
        .filter(|(_, p)| geometry.is_reference(p))
        .map(|(i, _)| i)
        .collect();
    if refs.is_empty() {
        return Err(format!(
            "no particle is {} (of {} particles)",
            geometry.describe_margins(length),
            points.len()
        ));
    }
    let number_density = points.len() as f64 / measure;
    let r_max = RDF_RANGE_OVER_L * length;
    let cells = CellList::new(&points, r_max);
    let mut counts = vec![0u64; RDF_BINS];
    let dz_range = if spatial { -1..=1 } else { 0..=0 };
    for &i in &refs {
        let pi = points[i];
        let k = cells.key(&pi);
        for dx in -1..=1_i64 {
            for dy in -1..=1_i64 {
                for dz in dz_range.clone() {
                    let key = [
                        k[0].saturating_add(dx),
                        k[1].saturating_add(dy),
                        k[2].saturating_add(dz),
                    ];
                    for j in cells.cell_members(key) {
                        if j == i {
                            continue;
                        }
                        let pj = points[j];
                        let r = ((pj[0] - pi[0]).powi(2)
                            + (pj[1] - pi[1]).powi(2)
                            + (pj[2] - pi[2]).powi(2))
                        .sqrt();
                        let b = (r / length / RDF_BIN_OVER_L).floor();
                        if b >= 0.0 && (b as usize) < RDF_BINS {
                            counts[b as usize] += 1;
                        }
                    }
                }
            }
        }
    }
    let dr = RDF_BIN_OVER_L * length;
    let n_ref = refs.len() as f64;
    let r_over_l: Vec<f64> = (0..RDF_BINS)
        .map(|b| (b as f64 + 0.5) * RDF_BIN_OVER_L)
        .collect();
    // Pairs expected in each bin for G = 1.
    let expected: Vec<f64> = r_over_l
        .iter()
        .map(|&x| {
            let r = x * length;
            let shell = if spatial {
                4.0 * std::f64::consts::PI * r * r * dr
            } else {
                2.0 * std::f64::consts::PI * r * dr
            };
            shell * n_ref * number_density
        })
        .collect();
    let finite_or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
    let g: Vec<f64> = counts
        .iter()
        .zip(&expected)
        .map(|(&c, &e)| finite_or_zero(c as f64 / e))
        .collect();
    let g_sd: Vec<f64> = counts
        .iter()
        .zip(&expected)
        .map(|(&c, &e)| finite_or_zero((c.max(1) as f64).sqrt() / e))
        .collect();
    let rdf = Rdf { r_over_l, g, g_sd };
    Ok(RdfResult {
        peaks: rdf_peaks(&rdf),
        rdf,
        n_reference: refs.len(),
        number_density,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn planar(w: f64, h: f64, margin: f64) -> RdfGeometry {
        RdfGeometry::Planar {
            x: [0.0, w],
            y: [0.0, h],
            margin,
        }
    }

    fn peak_positions(res: &RdfResult) -> Vec<f64> {
        res.peaks.iter().map(|p| p.r_over_l).collect()
    }

    /// Peaks must sit within one bin (0.01 L) of the expected distances.
    fn assert_peaks(peaks: &[f64], expected: &[f64]) {
        assert_eq!(peaks.len(), expected.len(), "peaks {peaks:?}");
        for (p, e) in peaks.iter().zip(expected) {
            assert!(
                (p - e).abs() <= RDF_BIN_OVER_L,
                "peak {p} vs {e}; {peaks:?}"
            );
        }
    }

    /// Square lattice of spacing a = L (= 2 m, so units matter): the
    /// neighbour shells are at 1, √2, 2 (then √5, …) spacings.
    #[test]
    fn square_lattice_peaks() {
        let a = 2.0;
        let n = 40;
        let pts: Vec<[f64; 3]> = (0..n)
            .flat_map(|i| (0..n).map(move |j| [(i as f64 + 0.5) * a, (j as f64 + 0.5) * a, 0.3]))
            .collect();
        let res =
            radial_distribution(&pts, &planar(n as f64 * a, n as f64 * a, 10.0 * a), a).unwrap();
        // References: centres ≥ 10 a from each side: i + 0.5 ∈ [10, 30] →
        // i = 10..=29, 20 per axis.
        assert_eq!(res.n_reference, 400);
        assert_peaks(&peak_positions(&res), &[1.0, 2f64.sqrt(), 2.0]);
        // Four neighbours at r = a fall into one bin: G = 4 / (2π r Δr ρ)
        // with ρ = 1/a², r = a (bin centre within half a bin): ≈ 63.7.
        let b = res.rdf.g.iter().cloned().fold(0.0, f64::max);
        assert!(
            (b - 4.0 / (2.0 * std::f64::consts::PI * 0.01)).abs() < 1.0,
            "{b}"
        );
    }

    /// Hexagonal lattice of spacing L: shells at 1, √3, 2.
    #[test]
    fn hexagonal_lattice_peaks() {
        let a = 1.0;
        let (nx, ny) = (40, 46);
        let dy = a * 3f64.sqrt() / 2.0;
        let pts: Vec<[f64; 3]> = (0..ny)
            .flat_map(|j| {
                (0..nx).map(move |i| {
                    let shift = if j % 2 == 0 { 0.25 } else { 0.75 };
                    [(i as f64 + shift) * a, (j as f64 + 0.5) * dy, 0.0]
                })
            })
            .collect();
        let geo = planar(nx as f64 * a, ny as f64 * dy, 10.0 * a);
        let res = radial_distribution(&pts, &geo, a).unwrap();
        assert!(res.n_reference > 100);
        assert_peaks(&peak_positions(&res), &[1.0, 3f64.sqrt(), 2.0]);
    }

    /// Simple cubic lattice of spacing L = 0.5 m in a cylinder: shells at
    /// 1, √2, √3.
    #[test]
    fn cubic_lattice_peaks() {
        let a = 0.5;
        let radius = 8.0 * a;
        let height = 30.0 * a;
        let k = 8;
        let mut pts = Vec::new();
        for ix in -k..=k {
            for iz in -k..=k {
                let (x, z) = (ix as f64 * a, iz as f64 * a);
                if x.hypot(z) <= radius - 0.1 * a {
                    for iy in 0..30 {
                        pts.push([x, (iy as f64 + 0.5) * a, z]);
                    }
                }
            }
        }
        let geo = RdfGeometry::Cylinder {
            axis: [0.0, 0.0],
            radius,
            y: [0.0, height],
            axial_margin: 10.0 * a,
            radial_margin: 3.0 * a,
        };
        let res = radial_distribution(&pts, &geo, a).unwrap();
        // References: |(x, z)| ≤ 5 a (21·… lattice columns) and y in [10a, 20a]
        // (iy + 0.5 ∈ [10, 20] → iy = 10..=19, 10 layers).
        let columns = (-5..=5_i32)
            .flat_map(|i| (-5..=5_i32).map(move |j| (i, j)))
            .filter(|(i, j)| ((i * i + j * j) as f64).sqrt() <= 5.0)
            .count();
        assert_eq!(res.n_reference, 10 * columns);
        assert_peaks(&peak_positions(&res), &[1.0, 2f64.sqrt(), 3f64.sqrt()]);
    }

    /// Uniform random (Poisson) points: G ≈ 1 for r/L > 0.5, bin by bin
    /// within 5 σ and on average within 0.01. A bin expects
    /// μ_b = N_ref ρ shell_b pairs (≈ 5000 at r = 0.5 L in 2D below); the
    /// count is Poisson, except that a pair of two references is counted
    /// from both ends, which at most doubles the variance: σ_b =
    /// sqrt(2/μ_b) (≈ 2 % at r = 0.5 L).
    #[test]
    fn poisson_points_2d() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (w, h, l) = (40.0, 40.0, 1.0);
        let n = 32_000;
        let pts: Vec<[f64; 3]> = (0..n)
            .map(|_| {
                [
                    rng.gen_range(0.0..w),
                    rng.gen_range(0.0..h),
                    rng.gen_range(0.0..1.0),
                ]
            })
            .collect();
        let res = radial_distribution(&pts, &planar(w, h, 10.0 * l), l).unwrap();
        check_poisson(&res, false, l);
    }

    #[test]
    fn poisson_points_3d() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let (radius, height, l) = (6.0, 30.0, 1.0);
        let mut pts = Vec::new();
        while pts.len() < 60_000 {
            let (x, z) = (
                rng.gen_range(-radius..radius),
                rng.gen_range(-radius..radius),
            );
            if f64::hypot(x, z) <= radius {
                pts.push([x, rng.gen_range(0.0..height), z]);
            }
        }
        let geo = RdfGeometry::Cylinder {
            axis: [0.0, 0.0],
            radius,
            y: [0.0, height],
            axial_margin: 10.0 * l,
            radial_margin: 3.0 * l,
        };
        let res = radial_distribution(&pts, &geo, l).unwrap();
        check_poisson(&res, true, l);
    }

    fn check_poisson(res: &RdfResult, spatial: bool, l: f64) {
        let mut sum = 0.0;
        let mut m = 0;
        for (x, g) in res.rdf.r_over_l.iter().zip(&res.rdf.g) {
            if *x <= 0.5 {
                continue;
            }
            let r = x * l;
            let shell = if spatial {
                4.0 * std::f64::consts::PI * r * r * 0.01 * l
            } else {
                2.0 * std::f64::consts::PI * r * 0.01 * l
            };
            let mu = res.n_reference as f64 * res.number_density * shell;
            let sigma = (2.0 / mu).sqrt();
            assert!((g - 1.0).abs() < 5.0 * sigma, "G({x}) = {g}, σ = {sigma}");
            sum += g;
            m += 1;
        }
        let mean = sum / m as f64;
        assert!((mean - 1.0).abs() < 0.01, "mean G = {mean}");
        assert!(res.peaks.len() <= 1, "noise peaks {:?}", res.peaks);
    }

    /// Wall exclusion: an interior square lattice of spacing L (the only
    /// reference candidates) surrounded, beyond a gap, by a dense lattice
    /// of spacing 0.7 L within 7 L of the walls. References see only the
    /// interior lattice (the band is > 3 L away), so the peaks are at 1,
    /// √2, 2; counting the band particles as references would add a peak
    /// at 0.7 first.
    #[test]
    fn wall_region_is_excluded() {
        let (w, l) = (40.0, 1.0);
        let mut pts = Vec::new();
        // Band: spacing 0.7 in x ∈ [0, 7) ∪ (33, 40], all y, and the same in y.
        let nb = (w / 0.7) as usize;
        for i in 0..nb {
            for j in 0..nb {
                let (x, y) = (0.35 + i as f64 * 0.7, 0.35 + j as f64 * 0.7);
                let in_band = x < 7.0 || x > w - 7.0 || y < 7.0 || y > w - 7.0;
                if in_band {
                    pts.push([x, y, 0.0]);
                }
            }
        }
        let n_band = pts.len();
        // Interior: spacing 1 on [10.5, 29.5]².
        for i in 0..20 {
            for j in 0..20 {
                pts.push([10.5 + i as f64, 10.5 + j as f64, 0.0]);
            }
        }
        let res = radial_distribution(&pts, &planar(w, w, 10.0 * l), l).unwrap();
        assert_eq!(res.n_reference, 400);
        assert_peaks(&peak_positions(&res), &[1.0, 2f64.sqrt(), 2.0]);
        // Without the exclusion (margin 0) every band particle is a
        // reference and the 0.7 L shell shows up first.
        let all = radial_distribution(&pts, &planar(w, w, 0.0), l).unwrap();
        assert_eq!(all.n_reference, n_band + 400);
        assert!(
            (all.peaks[0].r_over_l - 0.7).abs() <= 0.01,
            "{:?}",
            all.peaks
        );
    }

    #[test]
    fn degenerate_rdf_inputs() {
        let geo = planar(40.0, 40.0, 10.0);
        // No particle.
        assert!(radial_distribution(&[], &geo, 1.0).is_err());
        // A single particle near a wall: no reference, with a reason.
        let e = radial_distribution(&[[1.0, 1.0, 0.0]], &geo, 1.0).unwrap_err();
        assert!(e.contains("no particle is 10.000 L"), "{e}");
        // A single particle in the middle: G ≡ 0, no peaks, no NaN.
        let r = radial_distribution(&[[20.0, 20.0, 0.0]], &geo, 1.0).unwrap();
        assert_eq!(r.n_reference, 1);
        assert!(r.rdf.g.iter().all(|g| *g == 0.0));
        assert!(r.peaks.is_empty());
        // Coincident particles: distance 0 goes into the first bin, finite.
        let r = radial_distribution(&[[20.0, 20.0, 0.0]; 2], &geo, 1.0).unwrap();
        assert!(r.rdf.g.iter().all(|g| g.is_finite()));
        // Bad length, empty region, NaN position.
        assert!(radial_distribution(&[[20.0, 20.0, 0.0]], &geo, 0.0).is_err());
        assert!(radial_distribution(&[[20.0, 20.0, 0.0]], &planar(0.0, 40.0, 1.0), 1.0).is_err());
        let r = radial_distribution(&[[f64::NAN, 0.0, 0.0], [20.0, 20.0, 0.0]], &geo, 1.0).unwrap();
        assert_eq!(r.n_reference, 1);
    }
}
