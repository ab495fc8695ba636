//! k(Ψ) (paper Fig. 6): one panel per domain family — 2D crosses, and the
//! stars of the pseudo-2D and 3D domains — each with its entries' points,
//! the one fit per entry the data support best, Ψ_crit as a marker with its
//! 95 % interval, the paper's own curves in grey, and a legend below the
//! data.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Figure, GRID_BOLD, GRID_LIGHT, QUALITATIVE, de, font};
use crate::DomainReport;
use crate::aggregate::PsiPoint;
use crate::fit_choice::{ChosenFit, chosen_fit};
use crate::fits::{hinge, paper_form};
use crate::paper::{PaperValues, linear_data_implied};
use granular_physics::geometry::Domain;

/// k(Ψ) of every entry, in panels by domain family.
pub(super) struct KPsiFigure<'a> {
    pub(super) entries: Vec<&'a DomainReport>,
}

/// Figure size: two panels side by side, legends below.
pub(super) const K_PSI_SIZE: (u32, u32) = (1400, 800);

/// What the error bar of a point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ErrorKind {
    /// ± one standard deviation over the seeds.
    SeedSd,
    /// The single run's own 95 % interval.
    RunCi,
    /// No error bar (one run without an interval).
    None,
}

/// Marker and error bar of a point: `(Ψ, low, k, high, kind)`.
fn k_marker(p: &PsiPoint) -> Option<(f64, f64, f64, f64, ErrorKind)> {
    let k = p.k_mean?;
    Some(match (p.k_sd, p.k_ci95) {
        (Some(sd), _) if p.k_runs >= 2 => (p.psi, k - sd, k, k + sd, ErrorKind::SeedSd),
        (_, Some([lo, hi])) if p.k_runs == 1 => (p.psi, lo, k, hi, ErrorKind::RunCi),
        _ => (p.psi, k, k, k, ErrorKind::None),
    })
}

/// A legend line: what it draws and its text.
struct LegendItem {
    glyph: Glyph,
    colour: RGBColor,
    text: String,
}

#[derive(Clone, Copy)]
enum Glyph {
    Marker,
    MarkerLine,
    Line,
    Dashed,
    Triangle,
    Square,
    Text,
}

/// The panels: 2D (crosses and whatever else runs in 2D) and the stars'
/// domains (pseudo-2D and 3D), each with its entries and their colour
/// index.
fn panels<'a>(entries: &[&'a DomainReport]) -> Vec<(&'static str, Vec<(usize, &'a DomainReport)>)> {
    let indexed: Vec<(usize, &DomainReport)> = entries.iter().copied().enumerate().collect();
    let (planar, stars): (Vec<_>, Vec<_>) = indexed
        .into_iter()
        .partition(|(_, d)| d.domain == Domain::TwoD);
    let mut out = Vec::new();
    if !planar.is_empty() {
        out.push(("2D domain (paper Fig. 6a)", planar));
    }
    if !stars.is_empty() {
        out.push(("pseudo-2D and 3D domains (paper Fig. 6b)", stars));
    }
    if out.is_empty() {
        out.push(("no entries", Vec::new()));
    }
    out
}

/// `f` sampled on `[x0, x1]`.
fn curve(x0: f64, x1: f64, f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    (0..=200)
        .map(|i| x0 + (x1 - x0) * i as f64 / 200.0)
        .map(|x| (x, f(x)))
        .filter(|p| p.1.is_finite())
        .collect()
}

/// Axis ranges of a panel from its data (error bars, Ψ_crit intervals),
/// padded; room below the data for the Ψ_crit markers.
fn ranges(entries: &[(usize, &DomainReport)]) -> ((f64, f64), (f64, f64)) {
    let markers: Vec<_> = entries
        .iter()
        .flat_map(|(_, d)| d.points.iter().filter_map(k_marker))
        .collect();
    if markers.is_empty() {
        return ((0.4, 1.01), (0.6, 1.8));
    }
    let crit_lo = entries
        .iter()
        .filter_map(|(_, d)| d.psi_crit.ci95.map(|c| c[0]))
        .fold(f64::INFINITY, f64::min);
    let x0 = markers
        .iter()
        .map(|m| m.0)
        .fold(crit_lo, f64::min)
        .min(0.95);
    let y0 = markers.iter().map(|m| m.1).fold(f64::INFINITY, f64::min);
    let y1 = markers
        .iter()
        .map(|m| m.3)
        .fold(f64::NEG_INFINITY, f64::max);
    let span = (y1 - y0).max(0.1);
    ((x0 - 0.03, 1.01), (y0 - 0.25 * span, y1 + 0.1 * span))
}

type LinChart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

impl Figure for KPsiFigure<'_> {
    fn size(&self) -> (u32, u32) {
        K_PSI_SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (root_top, body) = root.split_vertically(50);
        root_top
            .titled("Tail exponent k(Ψ) of P(f) ∝ exp(−k f), f > 1", font(28))
            .map_err(de)?;
        let panels = panels(&self.entries);
        let areas = body.split_evenly((1, panels.len()));
        for ((title, entries), area) in panels.iter().zip(&areas) {
            let (w, h) = area.dim_in_pixel();
            let legend_height = (h as f64 * 0.3) as u32;
            let (plot, legend) = area.split_vertically(h - legend_height);
            let items = draw_panel(&plot, title, entries)?;
            draw_legend(&legend, &items, w)?;
        }
        Ok(())
    }
}

/// One panel's chart; returns its legend.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    entries: &[(usize, &DomainReport)],
) -> Result<Vec<LegendItem>, String> {
    let ((x0, x1), (y0, y1)) = ranges(entries);
    let mut chart = ChartBuilder::on(area)
        .caption(title, font(22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("Ψ, particle sphericity [-]")
        .y_desc("k [-]")
        .label_style(font(16))
        .axis_desc_style(font(20))
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .draw()
        .map_err(de)?;
    let mut legend = Vec::new();
    let clip = |pts: Vec<(f64, f64)>| -> Vec<(f64, f64)> {
        pts.into_iter().filter(|p| p.1 >= y0 && p.1 <= y1).collect()
    };
    let mut kinds = Vec::new();
    let mut drawn_paper = Vec::new();
    for (slot, &(i, d)) in entries.iter().enumerate() {
        let colour = QUALITATIVE[i % QUALITATIVE.len()];
        let name = format!("{} {}", d.domain, d.shape);
        let markers: Vec<_> = d.points.iter().filter_map(k_marker).collect();
        kinds.extend(markers.iter().map(|m| m.4));
        if !markers.is_empty() {
            chart
                .draw_series(markers.iter().filter(|m| m.4 != ErrorKind::None).map(
                    |&(x, lo, k, hi, _)| ErrorBar::new_vertical(x, lo, k, hi, colour.filled(), 10),
                ))
                .map_err(de)?;
            chart
                .draw_series(
                    markers
                        .iter()
                        .map(|&(x, _, k, _, _)| Circle::new((x, k), 5, colour.filled())),
                )
                .map_err(de)?;
        }
        let (f0, f1) = markers
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), m| {
                (a.min(m.0), b.max(m.0))
            });
        let fit = chosen_fit(d).filter(|_| f0 < f1);
        if !markers.is_empty() {
            legend.push(LegendItem {
                glyph: if fit.is_some() {
                    Glyph::MarkerLine
                } else {
                    Glyph::Marker
                },
                colour,
                text: match fit {
                    Some(f) => format!("{name}: k, {}", f.label()),
                    None => format!("{name}: k"),
                },
            });
        }
        if let Some(fit) = fit {
            let pts = match fit {
                ChosenFit::Linear => {
                    let f = d.linear_fit.as_ref().expect("chosen");
                    curve(f0, f1, |x| f.eval(x))
                }
                ChosenFit::PaperForm => {
                    let f = d.paper_form_fit.as_ref().expect("chosen");
                    curve(f0, f1, |x| f.eval(x))
                }
                ChosenFit::Breakpoint => {
                    let h = d.psi_crit.fit.as_ref().expect("chosen");
                    curve(f0, f1, |x| {
                        hinge(x, h.psi_crit, h.plateau.value, h.slope.value)
                    })
                }
            };
            chart
                .draw_series(LineSeries::new(clip(pts), colour.stroke_width(2)))
                .map_err(de)?;
        }
        // Ψ_crit: a triangle with its 95 % interval below the data.
        let y_mark = y0 + (y1 - y0) * (0.05 + 0.045 * slot as f64);
        match (d.psi_crit.value, d.psi_crit.ci95) {
            (Some(v), Some([lo, hi])) => {
                chart
                    .draw_series(std::iter::once(ErrorBar::new_horizontal(
                        y_mark,
                        lo.max(x0),
                        v,
                        hi.min(x1),
                        colour.stroke_width(2),
                        10,
                    )))
                    .map_err(de)?;
                chart
                    .draw_series(std::iter::once(TriangleMarker::new(
                        (v, y_mark),
                        8,
                        colour.filled(),
                    )))
                    .map_err(de)?;
                legend.push(LegendItem {
                    glyph: Glyph::Triangle,
                    colour,
                    text: format!("{name}: Ψ_crit = {v:.3} [{lo:.3}, {hi:.3}]"),
                });
            }
            _ => {
                if let Some(reason) = d
                    .fit_status
                    .get("psi_crit")
                    .and_then(|s| s.reason.as_deref())
                {
                    legend.push(LegendItem {
                        glyph: Glyph::Text,
                        colour,
                        text: format!("{name}: Ψ_crit not determined ({})", short(reason)),
                    });
                }
            }
        }
        let first_of_shape = entries[..slot].iter().all(|(_, e)| e.shape != d.shape);
        if let Some(g) = d
            .psi_crit_geometric
            .filter(|g| *g > x0 && *g < x1 && first_of_shape)
        {
            let grey = RGBColor(120, 120, 120).stroke_width(1);
            chart
                .draw_series(DashedLineSeries::new(vec![(g, y0), (g, y1)], 2, 6, grey))
                .map_err(de)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("geometric Ψ_crit, {}", d.shape),
                    (g + 0.004, y1 - (y1 - y0) * (0.04 + 0.04 * slot as f64)),
                    font(14).color(&RGBColor(90, 90, 90)),
                )))
                .map_err(de)?;
        }
        draw_paper_references(
            &mut chart,
            &d.paper,
            (x0, y0, y1),
            &mut drawn_paper,
            &mut legend,
        )?;
    }
    if entries
        .iter()
        .all(|(_, d)| d.points.iter().all(|p| p.k_mean.is_none()))
    {
        chart
            .draw_series(std::iter::once(Text::new(
                "no run with a tail exponent k yet",
                (x0 + 0.05, (y0 + y1) / 2.0),
                font(20),
            )))
            .map_err(de)?;
    }
    let bars = match (
        kinds.contains(&ErrorKind::SeedSd),
        kinds.contains(&ErrorKind::RunCi),
    ) {
        (true, true) => {
            Some("error bars: ± sd over seeds; a single-seed point: its run's 95 % interval")
        }
        (true, false) => Some("error bars: ± one standard deviation over seeds"),
        (false, true) => Some("error bars: each single run's 95 % interval of k"),
        (false, false) => None,
    };
    if let Some(text) = bars {
        legend.push(LegendItem {
            glyph: Glyph::Text,
            colour: BLACK,
            text: text.into(),
        });
    }
    Ok(legend)
}

/// A fit-status reason cut to legend length.
fn short(reason: &str) -> String {
    const MAX: usize = 60;
    if reason.chars().count() <= MAX {
        reason.to_string()
    } else {
        format!("{}…", reason.chars().take(MAX).collect::<String>())
    }
}

/// The paper's own results (grey), each drawn once per panel.
fn draw_paper_references<'a, DB: DrawingBackend + 'a>(
    chart: &mut LinChart<'a, DB>,
    paper: &PaperValues,
    (x0, y0, y1): (f64, f64, f64),
    drawn: &mut Vec<&'static str>,
    legend: &mut Vec<LegendItem>,
) -> Result<(), String> {
    let grey = RGBColor(140, 140, 140);
    let inside = |pts: Vec<(f64, f64)>| -> Vec<(f64, f64)> {
        pts.into_iter().filter(|p| p.1 >= y0 && p.1 <= y1).collect()
    };
    let mut once = |key: &'static str| {
        let fresh = !drawn.contains(&key);
        drawn.push(key);
        fresh
    };
    if paper.linear.is_some() && once("linear") {
        let (a, b) = linear_data_implied();
        let pts = inside(curve(x0.max(0.47), 0.995, |x| a * (1.0 - x) + b));
        chart
            .draw_series(DashedLineSeries::new(pts, 10, 6, grey.stroke_width(2)))
            .map_err(de)?;
        legend.push(LegendItem {
            glyph: Glyph::Dashed,
            colour: grey,
            text: format!("paper, 2D: k = {a:.2}(1 − Ψ) + {b:.2}"),
        });
    }
    if let Some([a, b, c]) = paper.paper_form.filter(|_| once("t2")) {
        let pts = inside(curve(x0.max(0.42), 0.995, |x| paper_form(x, a, b, c)));
        chart
            .draw_series(LineSeries::new(pts, grey.stroke_width(2)))
            .map_err(de)?;
        legend.push(LegendItem {
            glyph: Glyph::Line,
            colour: grey,
            text: format!("paper, T = 2L: k = −{a}(1 − Ψ)^{b} + {c}"),
        });
    }
    if let (Some([kp, dk]), Some([psi_low, k_low, dk_low])) = (paper.k_plateau, paper.k_lowest)
        && once("3d")
    {
        let from = paper.psi_crit.unwrap_or(0.7).max(x0);
        chart
            .draw_series(DashedLineSeries::new(
                inside(vec![(from, kp), (1.0, kp)]),
                4,
                4,
                grey.stroke_width(2),
            ))
            .map_err(de)?;
        let shown = psi_low >= x0;
        chart
            .draw_series(
                std::iter::once(ErrorBar::new_vertical(
                    psi_low,
                    k_low - dk_low,
                    k_low,
                    k_low + dk_low,
                    grey.stroke_width(2),
                    10,
                ))
                .filter(|_| shown),
            )
            .map_err(de)?;
        chart
            .draw_series(
                std::iter::once(Rectangle::new(
                    [
                        (psi_low - 0.004, k_low - 0.012),
                        (psi_low + 0.004, k_low + 0.012),
                    ],
                    grey.filled(),
                ))
                .filter(|_| shown),
            )
            .map_err(de)?;
        legend.push(LegendItem {
            glyph: Glyph::Square,
            colour: grey,
            text: format!(
                "paper, 3D: k = {kp} ± {dk} above Ψ_crit, {k_low} ± {dk_low} at Ψ = {psi_low}"
            ),
        });
    }
    Ok(())
}

/// The legend strip below a panel, in two columns when long.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    items: &[LegendItem],
    width: u32,
) -> Result<(), String> {
    let (_, h) = area.dim_in_pixel();
    let row = 20i32;
    let rows_fit = ((h as i32 - 10) / row).max(1) as usize;
    let columns = if items.len() > rows_fit { 2 } else { 1 };
    let column_width = (width as i32 - 90) / columns as i32;
    for (n, item) in items.iter().enumerate() {
        let (col, r) = (n / rows_fit, n % rows_fit);
        if col >= columns {
            break;
        }
        let x = 80 + col as i32 * column_width;
        let y = 10 + r as i32 * row + row / 2;
        let c = item.colour;
        match item.glyph {
            Glyph::Marker => area.draw(&Circle::new((x + 12, y), 5, c.filled())),
            Glyph::MarkerLine => area
                .draw(&PathElement::new(
                    vec![(x, y), (x + 24, y)],
                    c.stroke_width(2),
                ))
                .and_then(|_| area.draw(&Circle::new((x + 12, y), 5, c.filled()))),
            Glyph::Line => area.draw(&PathElement::new(
                vec![(x, y), (x + 24, y)],
                c.stroke_width(2),
            )),
            Glyph::Dashed => area
                .draw(&PathElement::new(
                    vec![(x, y), (x + 9, y)],
                    c.stroke_width(2),
                ))
                .and_then(|_| {
                    area.draw(&PathElement::new(
                        vec![(x + 15, y), (x + 24, y)],
                        c.stroke_width(2),
                    ))
                }),
            Glyph::Triangle => area.draw(&TriangleMarker::new((x + 12, y), 7, c.filled())),
            Glyph::Square => area.draw(&Rectangle::new(
                [(x + 8, y - 4), (x + 16, y + 4)],
                c.filled(),
            )),
            Glyph::Text => Ok(()),
        }
        .map_err(de)?;
        let text_colour = if matches!(item.glyph, Glyph::Text) {
            c
        } else {
            BLACK
        };
        area.draw(&Text::new(
            item.text.clone(),
            (x + 32, y - 8),
            font(14).color(&text_colour),
        ))
        .map_err(de)?;
    }
    Ok(())
}
