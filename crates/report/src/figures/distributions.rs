//! P(f) and P(i) on log axes (paper Figs. 5 and 8) and G(r) offset per
//! curve with the interlocking distances (Fig. 7).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Figure, GRID_BOLD, GRID_LIGHT, RDF_OFFSET, de, font, ramp};
use crate::DomainReport;
use crate::aggregate::{PooledHistogram, PsiPoint};
use crate::paper::MUETH_CURVE;
use granular_physics::analysis::fit::mueth_density;
use granular_physics::analysis::rdf::{RDF_CYLINDER_MARGIN_OVER_L, RDF_WALL_MARGIN_OVER_L};
use granular_physics::geometry::{Domain, ShapeKind};

/// One curve of a distribution figure.
struct Curve {
    label: String,
    colour: RGBColor,
    points: Vec<(f64, f64)>,
    /// Dashed (spheres, references).
    dashed: bool,
}

/// Curves of a domain, one per (shape, Ψ), coloured by Ψ; spheres black.
fn curves_of(
    entries: &[&DomainReport],
    pick: impl Fn(&PsiPoint) -> Option<Vec<(f64, f64)>>,
) -> Vec<Curve> {
    let mut items: Vec<(ShapeKind, &PsiPoint)> = entries
        .iter()
        .flat_map(|d| d.points.iter().map(move |p| (d.shape, p)))
        .collect();
    items.sort_by(|a, b| a.1.psi.total_cmp(&b.1.psi));
    let n = items.len().max(2) - 1;
    items
        .iter()
        .enumerate()
        .filter_map(|(i, (shape, p))| {
            let points = pick(p)?;
            let sphere = *shape == ShapeKind::Sphere;
            Some(Curve {
                label: format!("{shape} Ψ = {:.3} ({} runs)", p.psi, p.n_runs),
                colour: if sphere {
                    BLACK
                } else {
                    ramp(i as f64 / n as f64)
                },
                points,
                dashed: sphere,
            })
        })
        .collect()
}

/// Positive-density bins of a pooled histogram as `(x, P)`.
fn histogram_points(h: &Option<PooledHistogram>) -> Option<Vec<(f64, f64)>> {
    let h = h.as_ref().filter(|h| h.total > 0)?;
    Some(
        h.bin_centres
            .iter()
            .zip(&h.densities)
            .map(|(&x, &y)| (x, y))
            .collect(),
    )
}

/// Maximal runs of consecutive points with positive y (for log axes).
fn positive_segments(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for &(x, y) in points {
        if y > 0.0 && y.is_finite() {
            if let Some(last) = out.last_mut() {
                last.push((x, y));
            }
        } else if out.last().is_some_and(|s| !s.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// A log-y distribution figure: P(f) or P(i).
pub(super) struct Distribution {
    title: String,
    x_desc: String,
    y_desc: String,
    curves: Vec<Curve>,
    /// The Mueth et al. curve (P(f) only).
    mueth: bool,
    empty_message: String,
}

impl Distribution {
    /// y range of the log axis: the data's positive range, padded.
    fn y_range(&self) -> (f64, f64) {
        let ys = self
            .curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.1))
            .filter(|y| *y > 0.0 && y.is_finite());
        let (lo, hi) = ys.fold((f64::INFINITY, 0.0f64), |(l, h), y| (l.min(y), h.max(y)));
        if hi <= 0.0 {
            return (1e-4, 10.0);
        }
        ((lo * 0.5).max(1e-7), hi * 2.0)
    }

    /// x range: to the largest bin with a positive density (at least 3),
    /// rounded up; 10 when there is no data.
    fn x_max(&self) -> f64 {
        let x = self
            .curves
            .iter()
            .flat_map(|c| c.points.iter().filter(|p| p.1 > 0.0).map(|p| p.0))
            .fold(f64::NEG_INFINITY, f64::max);
        if x.is_finite() {
            x.max(3.0).ceil() + 0.5
        } else {
            10.0
        }
    }
}

impl Figure for Distribution {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (y0, y1) = self.y_range();
        let x1 = self.x_max();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, font(26))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .build_cartesian_2d(0f64..x1, (y0..y1).log_scale())
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_desc)
            .y_desc(&self.y_desc)
            .label_style(font(18))
            .axis_desc_style(font(22))
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .y_label_formatter(&|y| format!("{y:.0e}"))
            .draw()
            .map_err(de)?;
        for c in &self.curves {
            draw_curve_log(&mut chart, c)?;
        }
        if self.mueth {
            let (a, b, beta) = MUETH_CURVE;
            let pts: Vec<(f64, f64)> = (1..=500)
                .map(|i| i as f64 * x1 / 500.0)
                .map(|f| (f, mueth_density(f, a, b, beta)))
                .filter(|&(_, p)| p >= y0 && p <= y1)
                .collect();
            let style = BLACK.stroke_width(2);
            chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, style))
                .map_err(de)?
                .label(format!(
                    "Mueth et al., Eq. 1 (a = {a}, b = {b}, β = {beta})"
                ))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
        if self.curves.is_empty() {
            let at = (1.0, (y0 * y1).sqrt());
            chart
                .draw_series(std::iter::once(Text::new(
                    self.empty_message.clone(),
                    at,
                    font(22),
                )))
                .map_err(de)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(font(15))
            .draw()
            .map_err(de)
    }
}

type LogChart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, LogCoord<f64>>>;

/// One distribution curve: lines over positive bins, a marker per bin.
fn draw_curve_log<'a, DB: DrawingBackend + 'a>(
    chart: &mut LogChart<'a, DB>,
    c: &Curve,
) -> Result<(), String> {
    let style = c.colour.stroke_width(2);
    let positive: Vec<(f64, f64)> = c.points.iter().copied().filter(|p| p.1 > 0.0).collect();
    let colour = c.colour;
    let dashed = c.dashed;
    chart
        .draw_series(positive.iter().map(|&p| Circle::new(p, 3, colour.filled())))
        .map_err(de)?
        .label(c.label.clone())
        .legend(move |(x, y)| {
            let line = PathElement::new(vec![(x, y), (x + 24, y)], style);
            let dot = Circle::new((x + 12, y), 3, colour.filled());
            EmptyElement::at((0, 0)) + line + dot
        });
    for seg in positive_segments(&c.points) {
        if dashed {
            chart
                .draw_series(DashedLineSeries::new(seg, 6, 4, style))
                .map_err(de)?;
        } else {
            chart.draw_series(LineSeries::new(seg, style)).map_err(de)?;
        }
    }
    Ok(())
}

pub(super) fn pf_figure(domain: &str, entries: &[&DomainReport]) -> Distribution {
    Distribution {
        title: format!("P(f), domain {domain}: seeds pooled (cf. paper Fig. 5)"),
        x_desc: "f = Fn / ⟨Fn⟩ (normal contact force over its mean) [-]".into(),
        y_desc: "P(f), probability density [-]".into(),
        curves: curves_of(entries, |p| histogram_points(&p.pf)),
        mueth: true,
        empty_message: "no run with contact forces yet".into(),
    }
}

pub(super) fn pi_figure(domain: &str, entries: &[&DomainReport]) -> Distribution {
    Distribution {
        title: format!("P(i), domain {domain}: seeds pooled (cf. paper Fig. 8)"),
        x_desc: "i = I1 / ⟨I1⟩ (first stress invariant over its mean) [-]".into(),
        y_desc: "P(i), probability density [-]".into(),
        curves: curves_of(entries, |p| histogram_points(&p.pi)),
        mueth: false,
        empty_message: "no run with particle stresses yet".into(),
    }
}

/// P(i) of one run (`campaign plot`).
pub(super) fn single_pi_figure(title: String, hist: &PooledHistogram) -> Distribution {
    Distribution {
        title,
        x_desc: "i = I1 / ⟨I1⟩ (first stress invariant over its mean) [-]".into(),
        y_desc: "P(i), probability density [-]".into(),
        curves: histogram_points(&Some(hist.clone()))
            .map(|points| Curve {
                label: format!("{} particles", hist.total),
                colour: ramp(0.3),
                points,
                dashed: false,
            })
            .into_iter()
            .collect(),
        mueth: false,
        empty_message: "no particle stresses in this run".into(),
    }
}

/// G(r) curves offset by [`RDF_OFFSET`], with interlocking distances.
pub(super) struct RdfFigure {
    title: String,
    curves: Vec<(Curve, Vec<(String, f64)>)>,
    /// What an empty figure says: which domain would give reference
    /// particles.
    empty_hint: [String; 2],
}

/// Why a domain's runs may have no reference particle, and which size
/// would give some (the margins of paper Eq. 10, `analysis::rdf`).
pub(super) fn rdf_domain_hint(domain: Domain) -> [String; 2] {
    let wall = RDF_WALL_MARGIN_OVER_L;
    if domain == Domain::ThreeD {
        [
            format!(
                "no run with an RDF yet: references lie {wall} L from bottom and top and {} L from the wall,",
                RDF_CYLINDER_MARGIN_OVER_L
            ),
            format!(
                "so the cylinder needs D > {} L (the paper's 10 L) and a packing over {} L high",
                2.0 * RDF_CYLINDER_MARGIN_OVER_L,
                2.0 * wall
            ),
        ]
    } else {
        [
            format!("no run with an RDF yet: references lie {wall} L from every wall,"),
            format!(
                "so the box needs W > {} L (the paper's 30 L) and a packing over {} L high",
                2.0 * wall,
                2.0 * wall
            ),
        ]
    }
}

pub(super) fn rdf_figure(domain: Domain, entries: &[&DomainReport]) -> RdfFigure {
    let marks = |p: &PsiPoint| -> Vec<(String, f64)> {
        p.interlocking
            .iter()
            .map(|i| (i.label.clone(), i.r_over_l))
            .collect()
    };
    let mut items: Vec<(ShapeKind, &PsiPoint)> = entries
        .iter()
        .flat_map(|d| d.points.iter().map(move |p| (d.shape, p)))
        .filter(|(_, p)| p.rdf.is_some())
        .collect();
    items.sort_by(|a, b| a.1.psi.total_cmp(&b.1.psi));
    let n = items.len().max(2) - 1;
    let curves = items
        .iter()
        .enumerate()
        .filter_map(|(i, (shape, p))| {
            let rdf = p.rdf.as_ref()?;
            let offset = RDF_OFFSET * i as f64;
            let points = rdf
                .r_over_l
                .iter()
                .zip(&rdf.g)
                .map(|(&r, &g)| (r, g + offset));
            let sphere = *shape == ShapeKind::Sphere;
            let curve = Curve {
                label: format!("{shape} Ψ = {:.3} (+{offset:.0})", p.psi),
                colour: if sphere {
                    BLACK
                } else {
                    ramp(i as f64 / n as f64)
                },
                points: points.collect(),
                dashed: false,
            };
            Some((curve, marks(p)))
        })
        .collect();
    RdfFigure {
        title: format!("G(r), domain {domain}: curves offset by 5 (cf. paper Fig. 7)"),
        curves,
        empty_hint: rdf_domain_hint(domain),
    }
}

impl Figure for RdfFigure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let top = self
            .curves
            .iter()
            .flat_map(|(c, _)| c.points.iter().map(|p| p.1))
            .filter(|y| y.is_finite())
            .fold(RDF_OFFSET, f64::max);
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, font(26))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(80)
            .build_cartesian_2d(0f64..3f64, 0f64..(top * 1.05 + 0.5))
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("r / L (centre distance over particle length) [-]")
            .y_desc("G(r) + offset [-]")
            .label_style(font(18))
            .axis_desc_style(font(22))
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .draw()
            .map_err(de)?;
        for (i, (c, marks)) in self.curves.iter().enumerate() {
            let offset = RDF_OFFSET * i as f64;
            let style = c.colour.stroke_width(2);
            chart
                .draw_series(LineSeries::new(c.points.clone(), style))
                .map_err(de)?;
            let label_at = (2.3, offset + 2.2);
            chart
                .draw_series(std::iter::once(Text::new(
                    c.label.clone(),
                    label_at,
                    font(16).color(&c.colour),
                )))
                .map_err(de)?;
            for (name, r) in marks.iter().filter(|(_, r)| *r < 3.0) {
                let tick = vec![(*r, offset), (*r, offset + 4.2)];
                chart
                    .draw_series(DashedLineSeries::new(tick, 4, 3, c.colour.stroke_width(1)))
                    .map_err(de)?;
                chart
                    .draw_series(std::iter::once(Text::new(
                        name.clone(),
                        (*r + 0.015, offset + 4.6),
                        font(14).color(&c.colour),
                    )))
                    .map_err(de)?;
            }
        }
        if self.curves.is_empty() {
            for (n, line) in self.empty_hint.iter().enumerate() {
                chart
                    .draw_series(std::iter::once(Text::new(
                        line.clone(),
                        (0.1, 3.5 - 0.6 * n as f64),
                        font(18),
                    )))
                    .map_err(de)?;
            }
        }
        Ok(())
    }
}
