//! The report's figures, each as PNG and SVG (plotters): P(f) per domain
//! (paper Fig. 5), k(Ψ) of all domains with fits and Ψ_crit (Fig. 6a),
//! G(r) per domain offset by 5 per curve with the interlocking distances
//! (Fig. 7), P(i) per domain (Fig. 8).
//!
//! Text in the PNGs is drawn with the bundled DejaVu Sans
//! (`assets/fonts/DejaVuSans.ttf`, Bitstream Vera licence, see
//! `assets/fonts/LICENSE-DejaVu.txt`), registered with plotters at first
//! use, so nothing has to be installed; the SVGs name `sans-serif`.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use super::{DomainReport, Report};
use granular_physics::geometry::Domain;

mod distributions;
mod k_psi;
mod pf_fits;
mod run_plots;
mod stress;

use distributions::{pf_figure, pi_figure, rdf_figure};
use k_psi::KPsiFigure;
use pf_fits::pf_fits_figure;
pub use run_plots::write_run_figures;
use stress::StressFigure;
pub use stress::StressSnapshot;

/// Figure size in pixels (PNG) and user units (SVG).
pub const FIGURE_SIZE: (u32, u32) = (1000, 700);
/// Vertical offset between successive G(r) curves (paper Fig. 7).
pub const RDF_OFFSET: f64 = 5.0;

static FONT: &[u8] = include_bytes!("../../../../assets/fonts/DejaVuSans.ttf");
const FONT_NAME: &str = "sans-serif";

/// A figure written to disk.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureFile {
    /// File stem, e.g. `pf_2d`.
    pub name: String,
    pub title: String,
    /// One sentence on what is drawn.
    pub caption: String,
    pub png: PathBuf,
    pub svg: PathBuf,
    /// The SVG document (for inlining in the HTML report).
    pub svg_text: String,
}

/// Register the bundled font once.
fn ensure_font() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        register_font(FONT_NAME, FontStyle::Normal, FONT)
            .map_err(|_| "the bundled DejaVuSans.ttf is not a readable font".to_string())
    })
    .clone()
}

/// A plotting error as text.
fn de<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> String {
    e.to_string()
}

/// Something that draws itself on any plotters backend.
trait Figure {
    /// Size in pixels (PNG) and user units (SVG).
    fn size(&self) -> (u32, u32) {
        FIGURE_SIZE
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

const STRESS_CAPTION: &str = "The lowest-Ψ front-view packing of the campaign (pseudo-2D \
T = L as in the paper, else 2D, else T = 2L) seen along z, each particle drawn as its arms and \
coloured by its normalised first stress invariant i = I₁/⟨I₁⟩ (paper Eq. 8); grey: the walls, \
the top wall where the compression ended; dashed: the area of the RDF's reference particles \
(10 L from every wall, paper Eq. 10).";

/// Draw `fig` to `<dir>/<name>.png` and `.svg`.
fn render(fig: &impl Figure, dir: &Path, name: &str) -> Result<(PathBuf, PathBuf, String), String> {
    ensure_font()?;
    let png = dir.join(format!("{name}.png"));
    let (width, height) = fig.size();
    let mut rgb = vec![0u8; 3 * width as usize * height as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, fig.size()).into_drawing_area();
        root.fill(&WHITE).map_err(de)?;
        fig.draw(&root)?;
        root.present().map_err(de)?;
    }
    write_png(&png, fig.size(), &rgb).map_err(|e| format!("{}: {e}", png.display()))?;
    let mut svg_text = String::new();
    {
        let root = SVGBackend::with_string(&mut svg_text, fig.size()).into_drawing_area();
        root.fill(&WHITE).map_err(de)?;
        fig.draw(&root)?;
        root.present().map_err(de)?;
    }
    let svg = dir.join(format!("{name}.svg"));
    std::fs::write(&svg, &svg_text).map_err(|e| format!("{}: {e}", svg.display()))?;
    Ok((png, svg, svg_text))
}

/// Write 8-bit RGB pixels, row by row, as a PNG file: fast compression and
/// the adaptive filter choice per row, as plotters' own encoder (through
/// the image crate) wrote them, so the files keep their bytes.
fn write_png(path: &Path, (width, height): (u32, u32), rgb: &[u8]) -> Result<(), String> {
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder.set_filter(png::FilterType::Sub);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(rgb).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())
}

fn font(size: u32) -> TextStyle<'static> {
    (FONT_NAME, size).into_font().into()
}

/// A colour along a viridis-like ramp, `t ∈ [0, 1]` (dark blue → green →
/// ochre; the light yellow end is left out for contrast on white).
fn ramp(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (200.0, 160.0, 20.0),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + f * (y - x)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Grid lines: major and minor.
const GRID_BOLD: RGBColor = RGBColor(215, 215, 215);
const GRID_LIGHT: RGBColor = RGBColor(243, 243, 243);

/// Distinct colours for the domains of the k(Ψ) figure.
const QUALITATIVE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// The entries of each domain, in report order.
fn by_domain(report: &Report) -> Vec<(Domain, Vec<&DomainReport>)> {
    let mut out: Vec<(Domain, Vec<&DomainReport>)> = Vec::new();
    for d in &report.domains {
        match out.iter_mut().find(|(name, _)| *name == d.domain) {
            Some((_, list)) => list.push(d),
            None => out.push((d.domain, vec![d])),
        }
    }
    out
}

/// A name safe as a file stem: ASCII letters, digits, `-`, `_`.
fn file_stem(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Render `fig` as `<dir>/<name>.{png,svg}` and describe it.
fn figure_file(
    fig: &impl Figure,
    dir: &Path,
    name: String,
    title: String,
    caption: &str,
) -> Result<FigureFile, String> {
    let (png, svg, svg_text) = render(fig, dir, &name)?;
    Ok(FigureFile {
        name,
        title,
        caption: caption.to_string(),
        png,
        svg,
        svg_text,
    })
}

const K_PSI_CAPTION: &str = "Left: 2D crosses, right: stars in the pseudo-2D and 3D \
domains. Markers: mean k over seeds, error bars ± one standard deviation over seeds (a \
single-seed point shows its run's own 95 % interval); line: per entry the one fit with the \
lowest AICc among those the report kept (a fit that failed its checks is not drawn); \
triangles below the data: Ψ_crit of the breakpoint fit with its profile-likelihood 95 % \
interval; grey dotted: \
geometric Ψ_crit; grey: the paper's results (2D line, T = 2L curve, 3D plateau and \
lowest-Ψ point).";
const PF_CAPTION: &str = "Contact-force distribution, histogram counts pooled over seeds, \
log scale; dashed black: Mueth et al.'s Eq. 1 (a = 3, b = 0.75, β = 1.5).";
const PF_FITS_CAPTION: &str = "One panel per Ψ: the pooled histogram of the element \
contacts' normal forces with Poisson error bars (± √n per bin), the exponential tail \
A e^{−k f} for f > 1 with the k of the tables (A fitted at that k, count-weighted), and \
Mueth et al.'s form (paper Eq. 1) with the runs' mean fitted parameters (dashed).";
const RDF_CAPTION: &str = "Radial distribution function averaged over seeds, each curve \
shifted up by 5; dashed ticks: analytic interlocking distances D1–D3 (crosses), J1 and \
2·J1 (stars).";
const PI_CAPTION: &str = "Distribution of the normalised first stress invariant, counts \
pooled over seeds, log scale.";

/// Write every figure of the report into `dir`: `k_psi`, then `pf_`,
/// `rdf_` and `pi_<domain>` per domain.
pub fn write_figures(
    report: &Report,
    dir: &Path,
    stress: Option<&StressSnapshot>,
) -> Result<Vec<FigureFile>, String> {
    let k_fig = KPsiFigure {
        entries: report.domains.iter().collect(),
    };
    let mut out = vec![figure_file(
        &k_fig,
        dir,
        "k_psi".into(),
        "Tail exponent k(Ψ)".into(),
        K_PSI_CAPTION,
    )?];
    for (domain, entries) in by_domain(report) {
        let stem = file_stem(domain.name());
        let pf = pf_figure(domain.name(), &entries);
        out.push(figure_file(
            &pf,
            dir,
            format!("pf_{stem}"),
            format!("P(f), {domain}"),
            PF_CAPTION,
        )?);
        let fits = pf_fits_figure(domain.name(), &entries);
        out.push(figure_file(
            &fits,
            dir,
            format!("pf_fits_{stem}"),
            format!("P(f) per Ψ with its fits, {domain}"),
            PF_FITS_CAPTION,
        )?);
        let rdf = rdf_figure(domain, &entries);
        out.push(figure_file(
            &rdf,
            dir,
            format!("rdf_{stem}"),
            format!("G(r), {domain}"),
            RDF_CAPTION,
        )?);
        let pi = pi_figure(domain.name(), &entries);
        out.push(figure_file(
            &pi,
            dir,
            format!("pi_{stem}"),
            format!("P(i), {domain}"),
            PI_CAPTION,
        )?);
    }
    if let Some(snapshot) = stress {
        out.push(figure_file(
            &StressFigure { snapshot },
            dir,
            "packing_stress".into(),
            format!("Stress invariant, {}", snapshot.label),
            STRESS_CAPTION,
        )?);
    }
    Ok(out)
}
