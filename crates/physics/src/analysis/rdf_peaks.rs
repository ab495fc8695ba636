//! Peaks of the radial distribution function (docs/physics.md, "RDF
//! peaks"; compared with the interlocking distances of the paper's
//! Table II).
//!
//! A single run's `G(r)` in bins of 0.01 L is noisy: a rule on raw bins
//! (a local maximum within ±5 bins) picks shoulders and noise spikes
//! (a 2D run at W = 30 L, Ψ = 0.754 gave 0.795, 0.975, 1.435 L where the
//! curve, smoothed, has its maxima at 0.75–0.80, 1.53–1.57 and 2.2–2.35 L).
//! The rule here:
//!
//! 1. **Smooth** `G` with a Gaussian kernel of σ = [`SMOOTHING_SIGMA_BINS`]
//!    bins (0.02 L), truncated at ±4σ and renormalised at the ends.
//! 2. **Noise**: the counting error of each bin ([`Rdf::g_sd`]) carried
//!    through the smoothing, `σ_s(b) = sqrt(Σ_k w_k² σ_G(b+k)²) / Σ_k w_k`.
//! 3. **Peaks** are local maxima of `G_smooth` above [`PEAK_MIN_G`] whose
//!    topographic prominence (height above the higher of the two lowest
//!    points that separate it from higher ground or the ends) is at least
//!    `max(`[`PEAK_MIN_PROMINENCE`]`, 5 σ_s)` at the peak (the prominence
//!    is a difference of two smoothed values, of sd `√2 σ_s`: 5 σ_s is a
//!    3.5-sd rule, which about 60 independent noise bumps over 3 L pass
//!    with a chance of ~1 %).
//! 4. **Position**: the vertex of the parabola through the smoothed
//!    maximum and its two neighbours. **Uncertainty**: half the width of
//!    the contiguous range around the maximum where `G_smooth` stays within
//!    `2 σ_s` of it (a flat, noisy top is uncertain; a sharp one is not),
//!    at least half a bin.

use super::rdf_curve::Rdf;

/// A peak must exceed this value of the smoothed G [-].
pub const PEAK_MIN_G: f64 = 1.1;
/// Smallest prominence of a peak of the smoothed G [-].
pub const PEAK_MIN_PROMINENCE: f64 = 0.05;
/// Number of peaks reported.
pub const PEAKS_REPORTED: usize = 3;
/// Smallest prominence of a peak in units of the smoothed curve's noise.
pub const PROMINENCE_IN_NOISE_SD: f64 = 5.0;
/// Width of the smoothing kernel, in bins.
pub const SMOOTHING_SIGMA_BINS: f64 = 2.0;

/// One peak of G.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RdfPeak {
    /// Position `r/L` [-].
    pub r_over_l: f64,
    /// Uncertainty of the position (item 4 of the module doc), `r/L` [-].
    pub sd_over_l: f64,
    /// Smoothed G at the peak [-].
    pub g: f64,
    pub prominence: f64,
}

/// Unnormalised Gaussian weights of `sigma` bins on offsets
/// `−reach..=reach`, truncated at 4σ; returns `(reach, weights)`.
fn gaussian_kernel(sigma: f64) -> (isize, Vec<f64>) {
    let reach = (4.0 * sigma).ceil() as isize;
    let kernel = (-reach..=reach)
        .map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp())
        .collect();
    (reach, kernel)
}

/// `g` smoothed by a Gaussian of `sigma` bins (module doc, step 1).
pub fn smoothed(g: &[f64], sigma: f64) -> Vec<f64> {
    let (reach, kernel) = gaussian_kernel(sigma);
    let n = g.len() as isize;
    (0..n)
        .map(|b| {
            let (mut sum, mut weight) = (0.0, 0.0);
            for (k, w) in (-reach..=reach).zip(&kernel) {
                let i = b + k;
                if (0..n).contains(&i) && g[i as usize].is_finite() {
                    sum += w * g[i as usize];
                    weight += w;
                }
            }
            if weight > 0.0 { sum / weight } else { 0.0 }
        })
        .collect()
}

/// Noise of the smoothed curve, `σ_s` per bin (module doc, step 2);
/// zero where `sd` is missing.
pub fn smoothed_noise(sd: &[f64], n: usize, sigma: f64) -> Vec<f64> {
    let (reach, kernel) = gaussian_kernel(sigma);
    let n = n as isize;
    (0..n)
        .map(|b| {
            let (mut var, mut weight) = (0.0, 0.0);
            for (k, w) in (-reach..=reach).zip(&kernel) {
                let i = b + k;
                if (0..n).contains(&i) {
                    let e = sd.get(i as usize).copied().filter(|e| e.is_finite());
                    var += (w * e.unwrap_or(0.0)).powi(2);
                    weight += w;
                }
            }
            if weight > 0.0 {
                var.sqrt() / weight
            } else {
                0.0
            }
        })
        .collect()
}

/// Topographic prominence of the local maximum at `b` of `s`.
fn prominence(s: &[f64], b: usize) -> f64 {
    let peak = s[b];
    // Lowest point on each side before higher ground (or the end).
    let mut left_min = peak;
    for &v in s[..b].iter().rev() {
        if v > peak {
            break;
        }
        left_min = left_min.min(v);
    }
    let mut right_min = peak;
    for &v in &s[b + 1..] {
        if v > peak {
            break;
        }
        right_min = right_min.min(v);
    }
    peak - left_min.max(right_min)
}

/// The first (up to) [`PEAKS_REPORTED`] peaks of `rdf`, in increasing `r`
/// (module doc). Empty for an empty or flat curve.
pub fn rdf_peaks(rdf: &Rdf) -> Vec<RdfPeak> {
    let g = &rdf.g;
    let n = g.len().min(rdf.r_over_l.len());
    if n < 3 {
        return Vec::new();
    }
    let bin = rdf.r_over_l[1] - rdf.r_over_l[0];
    let s = smoothed(&g[..n], SMOOTHING_SIGMA_BINS);
    let noise = smoothed_noise(&rdf.g_sd, n, SMOOTHING_SIGMA_BINS);
    let mut out = Vec::new();
    for b in 1..n - 1 {
        if out.len() == PEAKS_REPORTED {
            break;
        }
        // A local maximum; a flat top counts once, at its first bin.
        let is_max = s[b] > s[b - 1] && s[b] >= s[b + 1];
        if !is_max || s[b] <= PEAK_MIN_G {
            continue;
        }
        let p = prominence(&s, b);
        if p < PEAK_MIN_PROMINENCE.max(PROMINENCE_IN_NOISE_SD * noise[b]) {
            continue;
        }
        let (y0, y1, y2) = (s[b - 1], s[b], s[b + 1]);
        let curvature = y0 - 2.0 * y1 + y2;
        let offset = if curvature < 0.0 {
            (0.5 * (y0 - y2) / curvature).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let within = |v: f64| v >= y1 - 2.0 * noise[b];
        let lo = (0..b).rev().take_while(|&i| within(s[i])).count();
        let hi = (b + 1..n).take_while(|&i| within(s[i])).count();
        out.push(RdfPeak {
            r_over_l: rdf.r_over_l[b] + offset * bin,
            sd_over_l: (0.5 * (lo + hi) as f64 * bin).max(0.5 * bin),
            g: y1,
            prominence: p,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A G(r) like a 2D cross packing at Ψ = 0.754 (peaks of Table II at
    /// D1 = 0.76, D2 = 1.5, D3 = 2.23 L, broad, the third weak; zero below
    /// the closest approach), 300 bins of 0.01 L, with the counting noise
    /// of a single run scaled by `noise` (1: the paper-width 2D run, W =
    /// 30 L, N = 2,990, 686 references, ρ_N ≈ 1.66 / L²: a bin expects
    /// `2π r Δr · 686 · 1.66` pairs at G = 1, 54 at r = 0.76 L, so
    /// σ_G ≈ 0.14 there and 0.08 at 2.23 L).
    fn cross_like(noise: f64, seed: u64) -> Rdf {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let r_over_l: Vec<f64> = (0..300).map(|b| (b as f64 + 0.5) * 0.01).collect();
        let expected = |r: f64| std::f64::consts::TAU * r * 0.01 * 686.0 * 1.66;
        let mut g = Vec::new();
        let mut g_sd = Vec::new();
        for &r in &r_over_l {
            let bump = |c: f64, w: f64, a: f64| a * (-((r - c) / w).powi(2)).exp();
            let clean = if r < 0.55 {
                0.0
            } else {
                1.0 + bump(0.76, 0.06, 1.4) + bump(1.5, 0.08, 0.45) + bump(2.23, 0.08, 0.3)
                    - bump(1.12, 0.12, 0.35)
            };
            let sd = noise * (clean.max(1.0 / expected(r)) / expected(r)).sqrt();
            // Box–Muller deviate.
            let (u1, u2): (f64, f64) = (rng.gen_range(f64::EPSILON..1.0), rng.r#gen());
            let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            g.push(clean + sd * z);
            g_sd.push(sd);
        }
        Rdf { r_over_l, g, g_sd }
    }

    /// With a single paper-width run's counting noise the three peaks come
    /// out, each
    /// within 3 of its own uncertainty of D1–D3, the strong first one
    /// within 0.02 L, for every one of 20 noise realisations; the raw-bin
    /// rule this replaces found noise spikes instead.
    #[test]
    fn peaks_of_a_noisy_cross_like_curve_are_the_interlocking_distances() {
        let truth = [0.76, 1.5, 2.23];
        for seed in 0..20 {
            let peaks = rdf_peaks(&cross_like(1.0, seed));
            assert_eq!(peaks.len(), 3, "seed {seed}: {peaks:?}");
            for (p, t) in peaks.iter().zip(truth) {
                let miss = (p.r_over_l - t).abs();
                assert!(
                    miss < 3.0 * p.sd_over_l + 0.005,
                    "seed {seed}: {p:?} against {t}"
                );
            }
            assert!(
                (peaks[0].r_over_l - 0.76).abs() < 0.02,
                "seed {seed}: {peaks:?}"
            );
        }
    }

    /// A noiseless curve: peaks on the bin grid's parabola vertex, with the
    /// least uncertainty (half a bin).
    #[test]
    fn a_clean_curve_gives_sharp_peaks() {
        let peaks = rdf_peaks(&cross_like(0.0, 0));
        assert_eq!(peaks.len(), 3, "{peaks:?}");
        for (p, t) in peaks.iter().zip([0.76, 1.5, 2.23]) {
            assert!((p.r_over_l - t).abs() < 0.005, "{p:?}");
            assert!(p.sd_over_l <= 0.005 + 1e-12, "{p:?}");
        }
    }

    /// Pure noise around 1 has no peak; nor has an empty curve.
    #[test]
    fn noise_alone_has_no_peak() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let r_over_l: Vec<f64> = (0..300).map(|b| (b as f64 + 0.5) * 0.01).collect();
        // Uniform on ±0.25: sd 0.25/√3.
        let g = (0..300).map(|_| 1.0 + rng.gen_range(-0.25..0.25)).collect();
        let g_sd = vec![0.25 / 3f64.sqrt(); 300];
        assert!(rdf_peaks(&Rdf { r_over_l, g, g_sd }).is_empty());
        assert!(rdf_peaks(&Rdf::default()).is_empty());
    }
}
