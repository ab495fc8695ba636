//! The runs' points of k(Ψ) grouped by their exact Ψ: all that the hinge
//! fit of [`crate::fits`] needs of them.
//!
//! For a fixed breakpoint Ψc every run at the same Ψ has the same design
//! row `(1, −(Ψc − Ψ)⁺)`, so the least-squares sums over runs collapse onto
//! the groups: with `m_g` runs of mean `k̄_g` at `Ψ_g`,
//!
//! `Σ_i (k_i − C + s x_i)² = W + Σ_g m_g (k̄_g − C + s x_g)²`,
//! `W = Σ_g Σ_{i ∈ g} (k_i − k̄_g)²`,
//!
//! where `W` does not depend on `(Ψc, C, s)`. A fit over a campaign of
//! 10,000 runs at 20 Ψ then costs 20 terms per candidate breakpoint, not
//! 10,000: the same least squares, summed in another order.

use super::fits::FitPoint;

/// Points grouped by exact Ψ (increasing): the counts, the mean k of each
/// group, and the sum of squares within the groups.
#[derive(Debug, Clone, PartialEq)]
pub struct PsiGroups {
    /// Distinct Ψ, increasing [-].
    pub psi: Vec<f64>,
    /// Runs at each Ψ.
    pub count: Vec<f64>,
    /// Mean k at each Ψ [-].
    pub mean_k: Vec<f64>,
    /// `W`, the squared deviations of k from its group's mean, summed.
    pub within_sse: f64,
}

/// Where each point belongs: the index of its exact-Ψ group, and the
/// groups' Ψ, increasing.
#[derive(Debug, Clone)]
pub struct GroupIndex {
    pub group_of: Vec<usize>,
    pub psi: Vec<f64>,
}

impl GroupIndex {
    pub fn of(points: &[FitPoint]) -> GroupIndex {
        let mut order: Vec<usize> = (0..points.len()).collect();
        order.sort_by(|&a, &b| points[a].psi.total_cmp(&points[b].psi));
        let mut group_of = vec![0; points.len()];
        let mut psi: Vec<f64> = Vec::new();
        for i in order {
            if psi
                .last()
                .is_none_or(|&last| last.to_bits() != points[i].psi.to_bits())
            {
                psi.push(points[i].psi);
            }
            group_of[i] = psi.len() - 1;
        }
        GroupIndex { group_of, psi }
    }
}

impl PsiGroups {
    /// The groups of `points`.
    pub fn of(points: &[FitPoint]) -> PsiGroups {
        let index = GroupIndex::of(points);
        let all: Vec<usize> = (0..points.len()).collect();
        PsiGroups::of_draws(points, &index, &all)
    }

    /// The groups of the data set `points[draws[0]], points[draws[1]], …`
    /// (a bootstrap resample draws indices with replacement).
    pub fn of_draws(points: &[FitPoint], index: &GroupIndex, draws: &[usize]) -> PsiGroups {
        let n = index.psi.len();
        let mut count = vec![0.0; n];
        let mut sum = vec![0.0; n];
        for &i in draws {
            let g = index.group_of[i];
            count[g] += 1.0;
            sum[g] += points[i].k;
        }
        let mean_k: Vec<f64> = sum
            .iter()
            .zip(&count)
            .map(|(s, &m)| if m > 0.0 { s / m } else { 0.0 })
            .collect();
        let within_sse = draws
            .iter()
            .map(|&i| (points[i].k - mean_k[index.group_of[i]]).powi(2))
            .sum();
        // Groups no draw reached carry no weight; drop them so that Ψ
        // ranges and counts are those of the data set.
        let keep: Vec<usize> = (0..n).filter(|&g| count[g] > 0.0).collect();
        PsiGroups {
            psi: keep.iter().map(|&g| index.psi[g]).collect(),
            count: keep.iter().map(|&g| count[g]).collect(),
            mean_k: keep.iter().map(|&g| mean_k[g]).collect(),
            within_sse,
        }
    }

    /// Smallest and largest Ψ.
    pub fn psi_range(&self) -> (f64, f64) {
        (
            self.psi.first().copied().unwrap_or(f64::INFINITY),
            self.psi.last().copied().unwrap_or(f64::NEG_INFINITY),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(psi: f64, k: f64) -> FitPoint {
        FitPoint { psi, k }
    }

    #[test]
    fn groups_hold_counts_means_and_the_scatter_within() {
        let points = [
            p(0.9, 1.0),
            p(0.5, 2.0),
            p(0.9, 1.4),
            p(0.5, 2.0),
            p(0.7, 3.0),
        ];
        let g = PsiGroups::of(&points);
        assert_eq!(g.psi, vec![0.5, 0.7, 0.9]);
        assert_eq!(g.count, vec![2.0, 1.0, 2.0]);
        assert!((g.mean_k[2] - 1.2).abs() < 1e-15);
        // (1.0 − 1.2)² + (1.4 − 1.2)²; the other groups have no scatter.
        assert!((g.within_sse - 0.08).abs() < 1e-15, "{}", g.within_sse);
    }

    #[test]
    fn a_resample_counts_each_draw_and_drops_groups_it_missed() {
        let points = [p(0.9, 1.0), p(0.5, 2.0), p(0.9, 1.4)];
        let index = GroupIndex::of(&points);
        let g = PsiGroups::of_draws(&points, &index, &[0, 0, 2]);
        assert_eq!(g.psi, vec![0.9]);
        assert_eq!(g.count, vec![3.0]);
        assert!((g.mean_k[0] - 3.4 / 3.0).abs() < 1e-15);
        assert_eq!(g.psi_range(), (0.9, 0.9));
    }
}
