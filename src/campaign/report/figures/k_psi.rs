//! k(Ψ) of every entry with error bars, the fits, the Ψ_crit band and the
//! paper's own fits (paper Fig. 6a).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Figure, GRID_BOLD, GRID_LIGHT, QUALITATIVE, de, font};
use crate::campaign::report::DomainReport;
use crate::campaign::report::aggregate::PsiPoint;
use crate::campaign::report::fits::{hinge, paper_form};
use crate::campaign::report::paper::linear_data_implied;

/// k(Ψ) of every entry, with fits and the Ψ_crit band.
pub(super) struct KPsiFigure<'a> {
    pub(super) entries: Vec<&'a DomainReport>,
}

/// Marker and error bar of a point: mean, and ± sd over seeds (or the
/// single run's own 95 % interval).
fn k_marker(p: &PsiPoint) -> Option<(f64, f64, f64, f64)> {
    let k = p.k_mean?;
    let (lo, hi) = match (p.k_sd, p.k_ci95) {
        (Some(sd), _) => (k - sd, k + sd),
        (None, Some([lo, hi])) if p.k_runs == 1 => (lo, hi),
        _ => (k, k),
    };
    Some((p.psi, lo, k, hi))
}

impl KPsiFigure<'_> {
    /// Axis ranges from the data (error bars included), padded.
    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let markers: Vec<_> = self
            .entries
            .iter()
            .flat_map(|d| d.points.iter().filter_map(k_marker))
            .collect();
        if markers.is_empty() {
            return ((0.4, 1.01), (0.6, 1.8));
        }
        let x0 = markers.iter().map(|m| m.0).fold(f64::INFINITY, f64::min);
        let y0 = markers.iter().map(|m| m.1).fold(f64::INFINITY, f64::min);
        let y1 = markers
            .iter()
            .map(|m| m.3)
            .fold(f64::NEG_INFINITY, f64::max);
        let pad = ((y1 - y0) * 0.15).max(0.05);
        (((x0 - 0.03).min(0.95), 1.01), (y0 - pad, y1 + pad))
    }

    /// `f` sampled on `[x0, x1]`.
    fn curve(x0: f64, x1: f64, f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
        (0..=200)
            .map(|i| x0 + (x1 - x0) * i as f64 / 200.0)
            .map(|x| (x, f(x)))
            .filter(|p| p.1.is_finite())
            .collect()
    }
}

impl Figure for KPsiFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let ((x0, x1), (y0, y1)) = self.ranges();
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Tail exponent k(Ψ): mean ± sd over seeds (cf. paper Fig. 6a)",
                font(26),
            )
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("Ψ, particle sphericity [-]")
            .y_desc("k, exponent of P(f) ∝ exp(−k f) for f > 1 [-]")
            .label_style(font(18))
            .axis_desc_style(font(22))
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .draw()
            .map_err(de)?;
        let clip = |pts: Vec<(f64, f64)>| -> Vec<(f64, f64)> {
            pts.into_iter().filter(|p| p.1 >= y0 && p.1 <= y1).collect()
        };
        for (i, d) in self.entries.iter().enumerate() {
            let colour = QUALITATIVE[i % QUALITATIVE.len()];
            let name = format!("{} {}", d.domain, d.shape);
            if let (Some(v), Some([lo, hi])) = (d.psi_crit.value, d.psi_crit.ci95) {
                let band = colour.mix(0.12).filled();
                chart
                    .draw_series(std::iter::once(Rectangle::new([(lo, y0), (hi, y1)], band)))
                    .map_err(de)?
                    .label(format!("{name}: Ψ_crit = {v:.3}, 95 % band"))
                    .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 24, y + 5)], band));
                let line = vec![(v, y0), (v, y1)];
                chart
                    .draw_series(DashedLineSeries::new(line, 3, 3, colour.stroke_width(1)))
                    .map_err(de)?;
            }
            if let Some(g) = d.psi_crit_geometric.filter(|g| *g > x0 && *g < x1) {
                let grey = RGBColor(120, 120, 120).stroke_width(1);
                chart
                    .draw_series(DashedLineSeries::new(vec![(g, y0), (g, y1)], 2, 6, grey))
                    .map_err(de)?;
                chart
                    .draw_series(std::iter::once(Text::new(
                        format!("geometric Ψ_crit {}", d.shape),
                        (g + 0.003, y1 - (y1 - y0) * (0.04 + 0.04 * i as f64)),
                        font(14).color(&RGBColor(90, 90, 90)),
                    )))
                    .map_err(de)?;
            }
            let style = colour.stroke_width(2);
            let markers: Vec<_> = d.points.iter().filter_map(k_marker).collect();
            // Fits are drawn over the entry's own Ψ range.
            let (f0, f1) = markers
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), m| {
                    (a.min(m.0), b.max(m.0))
                });
            if markers.is_empty() {
                continue;
            }
            chart
                .draw_series(markers.iter().map(|&(x, lo, k, hi)| {
                    ErrorBar::new_vertical(x, lo, k, hi, colour.filled(), 10)
                }))
                .map_err(de)?
                .label(format!("{name}: k (mean ± sd)"))
                .legend(move |(x, y)| Circle::new((x + 12, y), 4, colour.filled()));
            chart
                .draw_series(
                    markers
                        .iter()
                        .map(|&(x, _, k, _)| Circle::new((x, k), 5, colour.filled())),
                )
                .map_err(de)?;
            if let Some(f) = &d.linear_fit {
                chart
                    .draw_series(DashedLineSeries::new(
                        clip(Self::curve(f0, f1, |x| f.eval(x))),
                        10,
                        6,
                        style,
                    ))
                    .map_err(de)?
                    .label(format!("{name}: linear fit"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 10, y)], style));
            }
            if let Some(f) = &d.paper_form_fit {
                chart
                    .draw_series(LineSeries::new(
                        clip(Self::curve(f0, f1, |x| f.eval(x))),
                        style,
                    ))
                    .map_err(de)?
                    .label(format!("{name}: −A(1 − Ψ)^B + C fit"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            }
            if let Some(h) = &d.psi_crit.fit {
                let thick = colour.mix(0.45).stroke_width(5);
                let (c, s, pc) = (h.plateau.value, h.slope.value, h.psi_crit);
                chart
                    .draw_series(LineSeries::new(
                        clip(Self::curve(f0, f1, |x| hinge(x, pc, c, s))),
                        thick,
                    ))
                    .map_err(de)?
                    .label(format!("{name}: breakpoint fit"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], thick));
            }
            draw_paper_references(&mut chart, d, (x0, y0, y1))?;
        }
        if self
            .entries
            .iter()
            .all(|d| d.points.iter().all(|p| p.k_mean.is_none()))
        {
            chart
                .draw_series(std::iter::once(Text::new(
                    "no run with a tail exponent k yet",
                    (x0 + 0.05, (y0 + y1) / 2.0),
                    font(22),
                )))
                .map_err(de)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(font(14))
            .draw()
            .map_err(de)
    }
}

type LinChart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The paper's own fits (grey) where they apply to the entry.
fn draw_paper_references<'a, DB: DrawingBackend + 'a>(
    chart: &mut LinChart<'a, DB>,
    d: &DomainReport,
    (x0, y0, y1): (f64, f64, f64),
) -> Result<(), String> {
    let grey = RGBColor(150, 150, 150).stroke_width(2);
    let inside = |pts: Vec<(f64, f64)>| -> Vec<(f64, f64)> {
        pts.into_iter().filter(|p| p.1 >= y0 && p.1 <= y1).collect()
    };
    if d.paper.linear.is_some() {
        let (a, b) = linear_data_implied();
        let pts = inside(KPsiFigure::curve(x0.max(0.47), 0.995, |x| {
            a * (1.0 - x) + b
        }));
        chart
            .draw_series(DashedLineSeries::new(pts, 10, 6, grey))
            .map_err(de)?
            .label(format!(
                "paper, 2D: k = {a:.2}(1 − Ψ) + {b:.2} (data-implied)"
            ))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 10, y)], grey));
    }
    if let Some([a, b, c]) = d.paper.paper_form {
        let pts = inside(KPsiFigure::curve(x0.max(0.42), 0.995, |x| {
            paper_form(x, a, b, c)
        }));
        chart
            .draw_series(LineSeries::new(pts, grey))
            .map_err(de)?
            .label(format!("paper, T = 2L: k = −{a}(1 − Ψ)^{b} + {c}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], grey));
    }
    Ok(())
}
