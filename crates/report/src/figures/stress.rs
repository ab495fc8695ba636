//! Paper Fig. 4b: one front-view packing (pseudo-2D or 2D), each particle
//! drawn as its elements projected on the x–y plane (spherocylinders seen
//! from the side: thick lines with round caps) and coloured by its
//! normalised first stress invariant `i = I₁/⟨I₁⟩`, with the walls, the
//! area of the RDF's reference particles (dashed) and a colour bar.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Figure, de, font, ramp};
use granular_physics::dem::packing::Packing;
use granular_physics::dem::walls::Wall;

/// Values of `i` at and above this get the top colour.
const I_CLIP: f64 = 3.0;
/// Largest plot area [px]: the figure takes the packing's aspect ratio.
const PLOT_MAX: (f64, f64) = (1000.0, 1150.0);
/// Label areas and margins around the plot, and the colour bar's strip
/// [px].
const LEFT: u32 = 80;
const BOTTOM: u32 = 55;
const TOP: u32 = 50;
const MARGIN: u32 = 15;
const BAR: u32 = 130;

/// A packing with one invariant per particle, and a label for the title.
pub struct StressSnapshot {
    pub packing: Packing,
    pub invariant: Vec<f64>,
    pub label: String,
    /// Distance of the RDF's reference particles from the walls [m]
    /// (paper Eq. 10: 10 L; 0 draws no reference area).
    pub reference_margin: f64,
}

pub(super) struct StressFigure<'a> {
    pub snapshot: &'a StressSnapshot,
}

/// The domain seen along z, from the walls [m]: `(x_left, x_right,
/// y_bottom, y_top)`. Side planes and a vertical cylinder give the x range
/// (a cylinder of radius R about x = c: `c ± R`), the bottom and top planes
/// the y range (the top where the compression ended).
fn extent(packing: &Packing) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
    for w in &packing.walls {
        match w {
            Wall::Plane { point, normal, .. } => {
                if normal.x > 0.5 {
                    x0 = x0.min(point.x);
                } else if normal.x < -0.5 {
                    x1 = x1.max(point.x);
                } else if normal.y > 0.5 {
                    y0 = y0.min(point.y);
                } else if normal.y < -0.5 {
                    y1 = y1.max(point.y);
                }
            }
            Wall::Cylinder { point, radius, .. } => {
                x0 = x0.min(point.x - radius);
                x1 = x1.max(point.x + radius);
            }
        }
    }
    let finite = |a: f64, b: f64| a.is_finite() && b.is_finite() && b > a;
    if !finite(x0, x1) {
        (x0, x1) = (0.0, 1e-9);
    }
    if !finite(y0, y1) {
        (y0, y1) = (0.0, 1e-9);
    }
    (x0, x1, y0, y1)
}

impl StressFigure<'_> {
    /// Plot area [px] with the packing's aspect ratio (equal scales).
    fn plot_size(&self) -> (u32, u32) {
        let (x0, x1, y0, y1) = extent(&self.snapshot.packing);
        let (w, h) = (x1 - x0, y1 - y0);
        let pad = 0.02 * w.max(h);
        let (w, h) = (w + 2.0 * pad, h + 2.0 * pad);
        let scale = (PLOT_MAX.0 / w).min(PLOT_MAX.1 / h);
        ((w * scale).round() as u32, (h * scale).round() as u32)
    }
}

impl Figure for StressFigure<'_> {
    fn size(&self) -> (u32, u32) {
        let (pw, ph) = self.plot_size();
        (LEFT + pw + 2 * MARGIN + BAR, TOP + ph + BOTTOM + 2 * MARGIN)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let snap = self.snapshot;
        let (left, right, bottom, top) = extent(&snap.packing);
        let pad = 0.02 * (right - left).max(top - bottom);
        let (w_px, _) = root.dim_in_pixel();
        let (main, bar) = root.split_horizontally(w_px - BAR);
        let mut chart = ChartBuilder::on(&main)
            .caption(
                format!("{}: first stress invariant (cf. paper Fig. 4b)", snap.label),
                font(20),
            )
            .margin(MARGIN)
            .x_label_area_size(BOTTOM)
            .y_label_area_size(LEFT)
            .build_cartesian_2d(left - pad..right + pad, bottom - pad..top + pad)
            .map_err(de)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .label_style(font(14))
            .axis_desc_style(font(16))
            .draw()
            .map_err(de)?;
        let plot = chart.plotting_area();
        let pixels_per_metre = {
            let (w, _) = plot.dim_in_pixel();
            w as f64 / (right - left + 2.0 * pad)
        };
        // Back to front along z (pseudo-2D); all at z = 0 in 2D.
        let mut order: Vec<usize> = (0..snap.packing.particles.len()).collect();
        order.sort_by(|&a, &b| {
            let z = |p: usize| snap.packing.particles[p].position[2];
            z(a).total_cmp(&z(b))
        });
        for p in order {
            let particle = &snap.packing.particles[p];
            let i = snap.invariant.get(p).copied().unwrap_or(0.0);
            let colour = ramp(i / I_CLIP);
            let stroke = ((2.0 * particle.element_radius * pixels_per_metre).round() as u32).max(1);
            for [a, b] in &particle.segments {
                let style = ShapeStyle::from(&colour).stroke_width(stroke);
                plot.draw(&PathElement::new(vec![(a[0], a[1]), (b[0], b[1])], style))
                    .map_err(de)?;
                // Round caps: a disc of the element's radius at each end.
                let r = (0.5 * stroke as f64).round() as i32;
                for end in [a, b] {
                    plot.draw(&Circle::new((end[0], end[1]), r, colour.filled()))
                        .map_err(de)?;
                }
            }
        }
        // The walls: bottom, sides, and the top wall where it stopped.
        let wall = RGBColor(60, 60, 60).stroke_width(3);
        let outline = vec![
            (left, top),
            (left, bottom),
            (right, bottom),
            (right, top),
            (left, top),
        ];
        plot.draw(&PathElement::new(outline, wall)).map_err(de)?;
        // The RDF's reference area (paper Fig. 4b, dashed); not for a
        // cylinder, whose radial margin is another (3 L).
        let m = snap.reference_margin;
        if m > 0.0 && right - left > 2.0 * m && top - bottom > 2.0 * m {
            let area = vec![
                (left + m, bottom + m),
                (right - m, bottom + m),
                (right - m, top - m),
                (left + m, top - m),
                (left + m, bottom + m),
            ];
            chart
                .draw_series(DashedLineSeries::new(area, 8, 6, BLACK.stroke_width(2)))
                .map_err(de)?;
        }
        draw_colour_bar(&bar)
    }
}

/// A vertical colour bar of `i` from 0 to [`I_CLIP`] with ticks.
fn draw_colour_bar<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> Result<(), String> {
    let (_, h) = area.dim_in_pixel();
    let (top, bottom) = (TOP as i32 + 40, h as i32 - BOTTOM as i32 - 40);
    let (x0, x1) = (15, 45);
    let steps = 100;
    for s in 0..steps {
        let t0 = s as f64 / steps as f64;
        let t1 = (s + 1) as f64 / steps as f64;
        let y = |t: f64| bottom - ((bottom - top) as f64 * t).round() as i32;
        area.draw(&Rectangle::new(
            [(x0, y(t1)), (x1, y(t0))],
            ramp(t0).filled(),
        ))
        .map_err(de)?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        BLACK.stroke_width(1),
    ))
    .map_err(de)?;
    for tick in 0..=I_CLIP as i32 {
        let y = bottom - ((bottom - top) as f64 * tick as f64 / I_CLIP).round() as i32;
        area.draw(&PathElement::new(
            vec![(x1, y), (x1 + 6, y)],
            BLACK.stroke_width(1),
        ))
        .map_err(de)?;
        let label = if tick == I_CLIP as i32 {
            format!("≥ {tick}")
        } else {
            tick.to_string()
        };
        area.draw(&Text::new(label, (x1 + 9, y - 8), font(15)))
            .map_err(de)?;
    }
    area.draw(&Text::new("i = I₁/⟨I₁⟩", (5, top - 30), font(16)))
        .map_err(de)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{build_report, files::write_report_with_packing};
    use granular_physics::dem::packing::PackedParticle;
    use granular_physics::geometry::ShapeKind;
    use nalgebra::Vector3;

    fn cross(x: f64, y: f64) -> PackedParticle {
        PackedParticle {
            shape: ShapeKind::Cross,
            aspect_ratio: 3.0,
            scale: 1.0,
            position: [x, y, 0.0],
            orientation: [1.0, 0.0, 0.0, 0.0],
            velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
            mass: 1e-3,
            volume: 1e-6,
            segments: vec![
                [[x - 0.005, y, 0.0], [x + 0.005, y, 0.0]],
                [[x, y - 0.005, 0.0], [x, y + 0.005, 0.0]],
            ],
            element_radius: 0.0025,
        }
    }

    #[test]
    fn stress_figure_is_written_as_png_and_svg() {
        let plane = |p: [f64; 3], n: [f64; 3]| Wall::Plane {
            point: Vector3::from(p),
            normal: Vector3::from(n),
            velocity: Vector3::zeros(),
        };
        let packing = Packing {
            time: 0.0,
            step: 0,
            planar: true,
            walls: vec![
                plane([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
                plane([0.0, 0.03, 0.0], [0.0, -1.0, 0.0]),
                plane([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
                plane([0.05, 0.0, 0.0], [-1.0, 0.0, 0.0]),
            ],
            particles: vec![cross(0.01, 0.01), cross(0.03, 0.01)],
            contacts: vec![],
            wall_forces: vec![],
            gravity: [0.0, -granular_physics::dem::material::GRAVITY, 0.0],
        };
        let snapshot = StressSnapshot {
            packing,
            invariant: vec![0.5, 2.5],
            label: "test".into(),
            reference_margin: 0.01,
        };
        let dir = std::env::temp_dir().join(format!("gc-stress-fig-{}", std::process::id()));
        let report = build_report("t", &[], &[]);
        let files = write_report_with_packing(&report, &[], &dir, Some(&snapshot)).unwrap();
        let png = dir.join("packing_stress.png");
        assert!(files.figures.contains(&png));
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let svg = std::fs::read_to_string(dir.join("packing_stress.svg")).unwrap();
        assert!(svg.contains("<svg") && svg.len() > 1000);
    }
}
