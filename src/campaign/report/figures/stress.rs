//! Paper Fig. 4b: one 2D packing, each particle drawn as its elements
//! (spherocylinders seen from the side: thick lines with round caps) and
//! coloured by its normalised first stress invariant `i = I₁/⟨I₁⟩`.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Figure, de, font, ramp};
use crate::dem::packing::Packing;
use crate::dem::walls::Wall;

/// Values of `i` at and above this get the top colour.
const I_CLIP: f64 = 3.0;

/// A packing with one invariant per particle, and a label for the title.
pub struct StressSnapshot {
    pub packing: Packing,
    pub invariant: Vec<f64>,
    pub label: String,
}

pub(super) struct StressFigure<'a> {
    pub snapshot: &'a StressSnapshot,
}

/// Width and height of the box below the top wall [m], from the walls.
fn extent(packing: &Packing) -> (f64, f64) {
    let mut width: f64 = 0.0;
    let mut height: f64 = 0.0;
    for w in &packing.walls {
        if let Wall::Plane { point, normal, .. } = w {
            if normal.x < -0.5 {
                width = width.max(point.x);
            }
            if normal.y < -0.5 {
                height = height.max(point.y);
            }
        }
    }
    (width.max(1e-9), height.max(1e-9))
}

impl Figure for StressFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let snap = self.snapshot;
        let (width, height) = extent(&snap.packing);
        // Equal scales on both axes: widen the shorter range to the plot
        // area's aspect ratio (area ≈ figure minus label areas and margins).
        let (w_px, h_px) = root.dim_in_pixel();
        let aspect = (w_px as f64 - 95.0) / (h_px as f64 - 115.0);
        let (x_max, y_max) = if width / height > aspect {
            (width, width / aspect)
        } else {
            (height * aspect, height)
        };
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "{}: colour = i = I₁/⟨I₁⟩, dark blue 0 … ochre ≥ {I_CLIP} (cf. paper Fig. 4b)",
                    snap.label
                ),
                font(18),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(0.0..x_max, 0.0..y_max)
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
            w as f64 / x_max
        };
        for (p, particle) in snap.packing.particles.iter().enumerate() {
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
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::report::{build_report, files::write_report_with_packing};
    use crate::dem::packing::PackedParticle;
    use crate::geometry::ShapeKind;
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
            gravity: [0.0, -crate::dem::material::GRAVITY, 0.0],
        };
        let snapshot = StressSnapshot {
            packing,
            invariant: vec![0.5, 2.5],
            label: "test".into(),
        };
        let dir = std::env::temp_dir().join(format!("gc-stress-fig-{}", std::process::id()));
        let report = build_report("t", &[], &[]);
        let files = write_report_with_packing(&report, &[], &dir, Some(&snapshot)).unwrap();
        let png = dir.join("packing_stress_2d.png");
        assert!(files.figures.contains(&png));
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let svg = std::fs::read_to_string(dir.join("packing_stress_2d.svg")).unwrap();
        assert!(svg.contains("<svg") && svg.len() > 1000);
    }
}
