//! P(f) one Ψ per panel, with what was fitted to it: the pooled histogram
//! with Poisson error bars, the exponential tail `A e^{−k f}` with the
//! reported k, and the Mueth et al. form (paper Eq. 1) with the runs' mean
//! parameters. The overlay of all Ψ (paper Fig. 5) is `distributions.rs`.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Figure, GRID_BOLD, GRID_LIGHT, de, font, ramp};
use crate::DomainReport;
use crate::aggregate::{PooledHistogram, PsiPoint};
use granular_physics::analysis::fit::{TAIL_MIN_COUNT, mueth_density};
use granular_physics::geometry::ShapeKind;

/// Panels per row at most.
const COLUMNS: usize = 4;
/// Panel size [px].
const PANEL: (u32, u32) = (350, 330);
/// Height of the title strip [px].
const TITLE: u32 = 50;

/// One panel: a Ψ of one shape.
struct Panel {
    label: String,
    colour: RGBColor,
    /// `(f, P, P_low, P_high)` of the bins with counts.
    bins: Vec<(f64, f64, f64, f64)>,
    /// The tail line `(k, A)` and the interval of k for the label.
    tail: Option<(f64, f64, Option<[f64; 2]>)>,
    /// Mean Mueth parameters `(a, b, β)`.
    mueth: Option<(f64, f64, f64)>,
}

/// P(f) per Ψ of one domain, with its fits.
pub(super) struct PfFitsFigure {
    title: String,
    panels: Vec<Panel>,
}

/// `(f, P, P − σ, P + σ)` per bin with a count, σ the Poisson error
/// `sqrt(n)/(N Δf)` of the density; the bin width from the centres.
fn poisson_bins(h: &PooledHistogram) -> Vec<(f64, f64, f64, f64)> {
    let width = match h.bin_centres.as_slice() {
        [a, b, ..] => b - a,
        _ => return Vec::new(),
    };
    if h.total == 0 || width <= 0.0 {
        return Vec::new();
    }
    let norm = h.total as f64 * width;
    h.bin_centres
        .iter()
        .zip(&h.counts)
        .filter(|(_, n)| **n > 0)
        .map(|(&f, &n)| {
            let p = n as f64 / norm;
            let s = (n as f64).sqrt() / norm;
            (f, p, p - s, p + s)
        })
        .collect()
}

/// Amplitude A of `A e^{−k f}` at a given k, fitted to the tail bins
/// (`f > 1`, at least [`TAIL_MIN_COUNT`] counts) by count-weighted least
/// squares on `ln P`: `ln A = Σ n_b (ln P_b + k f_b) / Σ n_b`.
pub(super) fn tail_amplitude(h: &PooledHistogram, k: f64) -> Option<f64> {
    let (mut sw, mut swy) = (0.0, 0.0);
    for ((&f, &p), &n) in h.bin_centres.iter().zip(&h.densities).zip(&h.counts) {
        if f > 1.0 && n >= TAIL_MIN_COUNT && p > 0.0 {
            sw += n as f64;
            swy += n as f64 * (p.ln() + k * f);
        }
    }
    (sw > 0.0).then(|| (swy / sw).exp())
}

/// What a panel shows: a histogram with its k (and interval) and Mueth
/// parameters `(a, b, β)`.
pub(super) struct PanelData<'a> {
    pub label: String,
    pub colour: RGBColor,
    pub hist: &'a PooledHistogram,
    pub k: Option<f64>,
    pub k_ci95: Option<[f64; 2]>,
    pub mueth: Option<(f64, f64, f64)>,
}

impl Panel {
    fn of(data: PanelData<'_>) -> Option<Panel> {
        let h = data.hist;
        if h.total == 0 {
            return None;
        }
        let tail = data
            .k
            .and_then(|k| tail_amplitude(h, k).map(|a| (k, a, data.k_ci95)));
        Some(Panel {
            label: data.label,
            colour: data.colour,
            bins: poisson_bins(h),
            tail,
            mueth: data.mueth,
        })
    }
}

fn panel_of(shape: ShapeKind, p: &PsiPoint, colour: RGBColor) -> Option<Panel> {
    let h = p.pf.as_ref()?;
    Panel::of(PanelData {
        label: format!(
            "{shape} Ψ = {:.3}, {} runs, {} contacts",
            p.psi, h.n_runs, h.total
        ),
        colour,
        hist: h,
        k: p.k_pooled.or(p.k_mean),
        k_ci95: p.k_ci95,
        mueth: p.mueth.as_ref().map(|m| (m.a, m.b, m.beta)),
    })
}

/// Panels given directly (one run's element and pair contacts).
pub(super) fn pf_panels_figure(title: String, panels: Vec<PanelData<'_>>) -> PfFitsFigure {
    PfFitsFigure {
        title,
        panels: panels.into_iter().filter_map(Panel::of).collect(),
    }
}

pub(super) fn pf_fits_figure(domain: &str, entries: &[&DomainReport]) -> PfFitsFigure {
    let mut items: Vec<(ShapeKind, &PsiPoint)> = entries
        .iter()
        .flat_map(|d| d.points.iter().map(move |p| (d.shape, p)))
        .collect();
    items.sort_by(|a, b| a.1.psi.total_cmp(&b.1.psi));
    let n = items.len().max(2) - 1;
    let panels = items
        .iter()
        .enumerate()
        .filter_map(|(i, (shape, p))| {
            let colour = if *shape == ShapeKind::Sphere {
                BLACK
            } else {
                ramp(i as f64 / n as f64)
            };
            panel_of(*shape, p, colour)
        })
        .collect();
    PfFitsFigure {
        title: format!("P(f) per Ψ, domain {domain}: tail fit black, Mueth red, bars Poisson"),
        panels,
    }
}

impl PfFitsFigure {
    fn columns(&self) -> usize {
        self.panels.len().clamp(2, COLUMNS)
    }

    fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.columns()).max(1)
    }

    /// Shared axes: f up to the largest bin with a count (at least 3),
    /// P over the bins' range.
    fn ranges(&self) -> (f64, (f64, f64)) {
        let bins = self.panels.iter().flat_map(|p| p.bins.iter());
        let (f_max, lo, hi) = bins.fold((3.0f64, f64::INFINITY, 0.0f64), |(f, l, h), b| {
            (f.max(b.0), l.min(b.1), h.max(b.3))
        });
        if hi <= 0.0 {
            return (10.0, (1e-4, 10.0));
        }
        (f_max.ceil() + 0.5, ((lo * 0.3).max(1e-7), hi * 2.0))
    }
}

impl Figure for PfFitsFigure {
    fn size(&self) -> (u32, u32) {
        (
            PANEL.0 * self.columns() as u32,
            TITLE + PANEL.1 * self.rows() as u32,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (top, body) = root.split_vertically(TITLE);
        top.titled(&self.title, font(18)).map_err(de)?;
        if self.panels.is_empty() {
            body.draw(&Text::new(
                "no run with contact forces yet",
                (40, 40),
                font(22),
            ))
            .map_err(de)?;
            return Ok(());
        }
        let (f_max, (y0, y1)) = self.ranges();
        let areas = body.split_evenly((self.rows(), self.columns()));
        for (panel, area) in self.panels.iter().zip(&areas) {
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.label, font(14))
                .margin(8)
                .x_label_area_size(38)
                .y_label_area_size(52)
                .build_cartesian_2d(0f64..f_max, (y0..y1).log_scale())
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_desc("f = Fn/⟨Fn⟩")
                .y_desc("P(f)")
                .label_style(font(12))
                .axis_desc_style(font(13))
                .bold_line_style(GRID_BOLD)
                .light_line_style(GRID_LIGHT)
                .y_label_formatter(&|y| format!("{y:.0e}"))
                .draw()
                .map_err(de)?;
            let c = panel.colour;
            chart
                .draw_series(panel.bins.iter().map(|&(f, p, lo, hi)| {
                    ErrorBar::new_vertical(f, lo.max(y0), p, hi.min(y1), c.stroke_width(1), 4)
                }))
                .map_err(de)?;
            chart
                .draw_series(
                    panel
                        .bins
                        .iter()
                        .map(|&(f, p, _, _)| Circle::new((f, p), 2, c.filled())),
                )
                .map_err(de)?;
            let sample = |g: &dyn Fn(f64) -> f64, from: f64| -> Vec<(f64, f64)> {
                (0..=200)
                    .map(|i| from + (f_max - from) * i as f64 / 200.0)
                    .map(|f| (f, g(f)))
                    .filter(|&(_, p)| p >= y0 && p <= y1)
                    .collect()
            };
            let mut text = Vec::new();
            if let Some((k, a, ci)) = panel.tail {
                let line = sample(&|f| a * (-k * f).exp(), 1.0);
                chart
                    .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
                    .map_err(de)?;
                text.push(match ci {
                    Some([lo, hi]) => format!("k = {k:.2} [{lo:.2}, {hi:.2}]"),
                    None => format!("k = {k:.2}"),
                });
            }
            if let Some((a, b, beta)) = panel.mueth {
                let line = sample(&|f| mueth_density(f, a, b, beta), 0.0);
                chart
                    .draw_series(DashedLineSeries::new(
                        line,
                        6,
                        4,
                        RGBColor(200, 60, 40).stroke_width(2),
                    ))
                    .map_err(de)?;
                text.push(format!("Mueth: a {a:.2}, b {b:.2}, β {beta:.2}"));
            }
            for (n, t) in text.iter().enumerate() {
                area.draw(&Text::new(t.clone(), (150, 40 + 16 * n as i32), font(13)))
                    .map_err(de)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hist(k: f64) -> PooledHistogram {
        let width = 0.1;
        let centres: Vec<f64> = (0..60).map(|i| (i as f64 + 0.5) * width).collect();
        let total = 100_000u64;
        let counts: Vec<u64> = centres
            .iter()
            .map(|f| (total as f64 * width * 2.0 * (-k * f).exp()).round() as u64)
            .collect();
        let sum: u64 = counts.iter().sum();
        let densities = counts
            .iter()
            .map(|&n| n as f64 / (sum as f64 * width))
            .collect();
        PooledHistogram {
            bin_centres: centres,
            densities,
            counts,
            total: sum,
            n_runs: 1,
        }
    }

    /// A pure exponential `A e^{−k f}` gives back its amplitude
    /// (normalised by the histogram's own total), and each bin's Poisson
    /// bar is `sqrt(n)/(N Δf)` around its density.
    #[test]
    fn tail_amplitude_and_poisson_bars_of_an_exponential() {
        let h = hist(1.4);
        let a = tail_amplitude(&h, 1.4).unwrap();
        // Normalised: the density at f is a e^{−k f}; compare at f = 1.55.
        let i = 15;
        let expected = h.densities[i] / (-1.4 * h.bin_centres[i]).exp();
        assert!((a / expected - 1.0).abs() < 0.02, "{a} vs {expected}");
        let bins = poisson_bins(&h);
        let (f, p, lo, hi) = bins[i];
        assert_eq!(f, h.bin_centres[i]);
        let sigma = (h.counts[i] as f64).sqrt() / (h.total as f64 * 0.1);
        assert!((hi - p - sigma).abs() < 1e-12 && (p - lo - sigma).abs() < 1e-12);
    }
}
