//! Histograms of normalised quantities: the contact-force distribution
//! `P(f)`, `f = F_n/⟨F_n⟩` (Conzelmann et al., PRE 2020, Sec. II E), and the
//! stress-invariant distribution `P(i)`, `i = I_1/⟨I_1⟩` (same binning).
//!
//! Binning (docs/spec.md §6): 50 bins of width 0.2 on `[0, 10]`. A value equal to
//! the upper edge 10 goes into the last bin. Densities are normalised by the
//! number of *all* finite values, including those outside `[0, 10]`, so that
//! `densities[b]` estimates the probability density of the whole
//! distribution at the bin (`Σ densities · width` is the fraction of values
//! inside the range, ≤ 1). Non-finite values are dropped and not counted.

use serde::{Deserialize, Serialize};

/// Number of bins of a force or stress histogram (docs/spec.md §6).
pub const FORCE_BINS: usize = 50;
/// Bin width of a force or stress histogram, in units of the mean [-].
pub const FORCE_BIN_WIDTH: f64 = 0.2;
/// Upper edge of the histogram range, in units of the mean [-].
pub const FORCE_RANGE: f64 = FORCE_BINS as f64 * FORCE_BIN_WIDTH;

/// A histogram of a normalised (dimensionless) quantity.
///
/// Besides the bin centres and densities of the result files, it keeps the
/// raw counts and the number of values, which the fits need for their
/// Poisson weights and which let a campaign report pool histograms.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Histogram {
    /// Bin centres [-].
    pub bin_centres: Vec<f64>,
    /// Probability density per bin, `counts / (total · bin_width)` [-].
    pub densities: Vec<f64>,
    /// Number of values in each bin.
    pub counts: Vec<u64>,
    /// Number of finite values histogrammed, in or out of range.
    pub total: u64,
    /// Bin width [-].
    pub bin_width: f64,
}

impl Histogram {
    /// Histogram of `values` in `bins` bins of width `width` starting at 0
    /// (values outside `[0, bins · width]` count in `total` only; the upper
    /// edge itself belongs to the last bin). With no finite value every
    /// density is 0 (never NaN).
    pub fn of(values: &[f64], bins: usize, width: f64) -> Self {
        let mut counts = vec![0u64; bins];
        let mut total = 0u64;
        let upper = bins as f64 * width;
        for &v in values.iter().filter(|v| v.is_finite()) {
            total += 1;
            if !(0.0..=upper).contains(&v) || bins == 0 {
                continue;
            }
            // floor(v / width) ≥ 0 here; the upper edge maps to `bins`, so clamp.
            let b = ((v / width).floor() as usize).min(bins - 1);
            counts[b] += 1;
        }
        let norm = total as f64 * width;
        let densities = counts
            .iter()
            .map(|&c| if norm > 0.0 { c as f64 / norm } else { 0.0 })
            .collect();
        let bin_centres = (0..bins).map(|b| (b as f64 + 0.5) * width).collect();
        Histogram {
            bin_centres,
            densities,
            counts,
            total,
            bin_width: width,
        }
    }

    /// Whether no value fell into any bin.
    pub fn is_empty(&self) -> bool {
        self.counts.iter().all(|&c| c == 0)
    }
}

/// `P(f)` (or `P(i)`) histogram of already normalised values: 50 bins of 0.2
/// on `[0, 10]`, density-normalised (docs/spec.md §6; paper Sec. II E).
pub fn force_histogram(values: &[f64]) -> Histogram {
    Histogram::of(values, FORCE_BINS, FORCE_BIN_WIDTH)
}

/// `values / mean(values)` over the finite values (non-finite ones are
/// dropped). `Err` with a reason when there is no finite value or the mean
/// is zero or too small against the values' magnitudes to divide by.
pub fn normalise_by_mean(values: &[f64]) -> Result<Vec<f64>, String> {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return Err("no finite value to normalise".into());
    }
    let n = finite.len() as f64;
    let mean = finite.iter().sum::<f64>() / n;
    let mean_abs = finite.iter().map(|v| v.abs()).sum::<f64>() / n;
    if !mean.is_finite() || mean_abs == 0.0 || mean.abs() <= 1e-12 * mean_abs {
        return Err(format!(
            "the mean ({mean:e}) vanishes against the values' magnitudes ({mean_abs:e}); cannot normalise"
        ));
    }
    let out: Vec<f64> = finite.iter().map(|v| v / mean).collect();
    if out.iter().all(|v| v.is_finite()) {
        Ok(out)
    } else {
        Err("normalised values overflow".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_bins_and_normalisation() {
        // 0.1 → bin 0, 1.0 → bin 5 (edge belongs to the upper bin), 10 → last bin,
        // 11 and −1 count in the total only, NaN is dropped: total 5.
        let h = force_histogram(&[0.1, 1.0, 10.0, 11.0, -1.0, f64::NAN]);
        assert_eq!(h.total, 5);
        assert_eq!(h.counts.len(), 50);
        assert_eq!(h.counts[0], 1);
        assert_eq!(h.counts[5], 1);
        assert_eq!(h.counts[49], 1);
        assert_eq!(h.counts.iter().sum::<u64>(), 3);
        assert!((h.bin_centres[0] - 0.1).abs() < 1e-12);
        assert!((h.bin_centres[49] - 9.9).abs() < 1e-12);
        // density = 1 / (5 · 0.2) = 1.
        assert!((h.densities[0] - 1.0).abs() < 1e-12);
        // Σ density · width = 3/5 (two values out of range).
        let mass: f64 = h.densities.iter().sum::<f64>() * h.bin_width;
        assert!((mass - 0.6).abs() < 1e-12);
    }

    #[test]
    fn empty_histogram_has_no_nan() {
        let h = force_histogram(&[]);
        assert_eq!(h.total, 0);
        assert!(h.is_empty());
        assert!(h.densities.iter().all(|d| *d == 0.0));
    }

    #[test]
    fn normalisation_by_mean() {
        let f = normalise_by_mean(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(f, vec![0.5, 1.0, 1.5]);
        assert!(normalise_by_mean(&[]).is_err());
        assert!(normalise_by_mean(&[0.0, 0.0]).is_err());
        assert!(normalise_by_mean(&[1.0, -1.0]).is_err());
        assert!(normalise_by_mean(&[f64::NAN]).is_err());
    }
}
