//! The VTK XML writers: the particles as an UnstructuredGrid (`.vtu`) and
//! the contact network as PolyData (`.vtp`), ASCII, for ParaView.

use std::fmt::Display;
use std::io::{self, BufWriter, Write};

use crate::dem::packing::Packing;

/// VTK cell type of a two-point line.
const VTK_LINE: u8 = 3;

/// The XML declaration and the opening `VTKFile` tag of a file of `kind`.
fn vtk_header(out: &mut impl Write, kind: &str) -> io::Result<()> {
    writeln!(out, "<?xml version=\"1.0\"?>")?;
    writeln!(
        out,
        "<VTKFile type=\"{kind}\" version=\"1.0\" byte_order=\"LittleEndian\" \
         header_type=\"UInt64\">"
    )
}

/// One ASCII `DataArray` of `components`-tuples, one tuple a line.
fn data_array<T: Display>(
    out: &mut impl Write,
    ty: &str,
    name: &str,
    components: usize,
    values: impl IntoIterator<Item = T>,
) -> io::Result<()> {
    data_array_lines(out, ty, name, components, components, values)
}

/// The two point indices of each line cell: a one-component `connectivity`
/// array (VTK refuses any other component count there: "the connectivity
/// array could not be created with one component", and then reads no
/// cells), laid out one cell a line for the human reader.
fn connectivity(out: &mut impl Write, n_points: usize) -> io::Result<()> {
    data_array_lines(out, "Int64", "connectivity", 1, 2, 0..n_points)
}

/// One ASCII `DataArray` of `components`-tuples, `per_line` values a line.
fn data_array_lines<T: Display>(
    out: &mut impl Write,
    ty: &str,
    name: &str,
    components: usize,
    per_line: usize,
    values: impl IntoIterator<Item = T>,
) -> io::Result<()> {
    write!(out, "<DataArray type=\"{ty}\" Name=\"{name}\"")?;
    if components != 1 {
        write!(out, " NumberOfComponents=\"{components}\"")?;
    }
    writeln!(out, " format=\"ascii\">")?;
    let mut in_line = 0;
    for v in values {
        if in_line > 0 {
            write!(out, " ")?;
        }
        write!(out, "{v}")?;
        in_line += 1;
        if in_line == per_line {
            writeln!(out)?;
            in_line = 0;
        }
    }
    if in_line > 0 {
        writeln!(out)?;
    }
    writeln!(out, "</DataArray>")
}

/// A float formatted for VTK: shortest round-trip, scientific notation.
struct Sci(f64);

impl Display for Sci {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:e}", self.0)
    }
}

fn sci3(v: [f64; 3]) -> impl Iterator<Item = Sci> {
    v.into_iter().map(Sci)
}

fn invalid_input(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, message)
}

/// Writes the particles as a VTK XML UnstructuredGrid (`.vtu`, ASCII): one
/// line cell (`VTK_LINE`) per spherocylinder element, from the segment's
/// start to its end. A sphere's zero-length segment still gets a line cell,
/// with two coincident points.
///
/// Point data: `radius` (element radius [m]), `particle_id` (Int64),
/// `velocity` (the particle's velocity [m/s], 3 components) and, when
/// `stress_invariant` is given, `stress_invariant` (the particle's
/// normalised first stress invariant, repeated on every point of its
/// elements). Cell data: `particle_id`.
///
/// Viewing in ParaView: open `packing.vtu`, apply the *Tube* filter with
/// "Vary Radius: By Absolute Scalar" on `radius` (radius factor 1) to see
/// the spherocylinders (the tube ends are open: no caps at the hemispheres);
/// for spheres, apply *Glyph* with glyph type *Sphere*, scale array
/// `radius` and scale factor 2 (the glyph's radius is 0.5).
///
/// # Errors
/// `InvalidInput` (before anything is written) if `stress_invariant` does
/// not have one value per particle; otherwise any error of `out`.
pub fn write_packing_vtu(
    packing: &Packing,
    stress_invariant: Option<&[f64]>,
    out: &mut impl Write,
) -> io::Result<()> {
    let particles = &packing.particles;
    if let Some(s) = stress_invariant
        && s.len() != particles.len()
    {
        return Err(invalid_input(format!(
            "stress_invariant has {} values but the packing has {} particles",
            s.len(),
            particles.len()
        )));
    }
    let n_cells: usize = particles.iter().map(|p| p.segments.len()).sum();
    let n_points = 2 * n_cells;
    // Per point, the particle it belongs to.
    let point_owner = || {
        particles
            .iter()
            .enumerate()
            .flat_map(|(id, p)| std::iter::repeat_n(id, 2 * p.segments.len()))
    };
    let cell_owner = || {
        particles
            .iter()
            .enumerate()
            .flat_map(|(id, p)| std::iter::repeat_n(id, p.segments.len()))
    };

    let mut w = BufWriter::new(out);
    vtk_header(&mut w, "UnstructuredGrid")?;
    writeln!(w, "<UnstructuredGrid>")?;
    writeln!(
        w,
        "<Piece NumberOfPoints=\"{n_points}\" NumberOfCells=\"{n_cells}\">"
    )?;

    writeln!(w, "<PointData Scalars=\"radius\" Vectors=\"velocity\">")?;
    data_array(
        &mut w,
        "Float64",
        "radius",
        1,
        point_owner().map(|p| Sci(particles[p].element_radius)),
    )?;
    data_array(&mut w, "Int64", "particle_id", 1, point_owner())?;
    data_array(
        &mut w,
        "Float64",
        "velocity",
        3,
        point_owner().flat_map(|p| sci3(particles[p].velocity)),
    )?;
    if let Some(s) = stress_invariant {
        data_array(
            &mut w,
            "Float64",
            "stress_invariant",
            1,
            point_owner().map(|p| Sci(s[p])),
        )?;
    }
    writeln!(w, "</PointData>")?;

    writeln!(w, "<CellData Scalars=\"particle_id\">")?;
    data_array(&mut w, "Int64", "particle_id", 1, cell_owner())?;
    writeln!(w, "</CellData>")?;

    writeln!(w, "<Points>")?;
    data_array(
        &mut w,
        "Float64",
        "Points",
        3,
        particles
            .iter()
            .flat_map(|p| p.segments.iter())
            .flat_map(|[s0, s1]| sci3(*s0).chain(sci3(*s1))),
    )?;
    writeln!(w, "</Points>")?;

    writeln!(w, "<Cells>")?;
    connectivity(&mut w, n_points)?;
    data_array(&mut w, "Int64", "offsets", 1, (1..=n_cells).map(|c| 2 * c))?;
    data_array(
        &mut w,
        "UInt8",
        "types",
        1,
        std::iter::repeat_n(VTK_LINE, n_cells),
    )?;
    writeln!(w, "</Cells>")?;

    writeln!(w, "</Piece>")?;
    writeln!(w, "</UnstructuredGrid>")?;
    writeln!(w, "</VTKFile>")?;
    w.flush()
}

/// Writes the contact network as a VTK XML PolyData (`.vtp`, ASCII): one
/// line per contact, in the packing's order. A particle–particle contact
/// runs from the centre of particle `i` to the centre of particle `j`; a
/// wall contact from the centre of particle `i` to the contact point.
///
/// Cell data: `normal_force` [N], `overlap` [m], `tangential_force` [N] and
/// `normal` (3 components each), and `wall` (Int64: the wall's index, −1
/// for a particle–particle contact). With no contacts the file is still
/// valid, with `NumberOfLines="0"`.
///
/// Viewing in ParaView: open `contacts.vtp`, colour by `normal_force`; the
/// *Tube* filter with "Vary Radius: By Scalar" on `normal_force` draws the
/// force chains.
///
/// # Errors
/// `InvalidInput` (before anything is written) if a contact names a
/// particle that is not in the packing; otherwise any error of `out`.
pub fn write_contacts_vtp(packing: &Packing, out: &mut impl Write) -> io::Result<()> {
    let particles = &packing.particles;
    let n = particles.len();
    for (k, c) in packing.contacts.iter().enumerate() {
        if c.i >= n || c.j.is_some_and(|j| j >= n) {
            return Err(invalid_input(format!(
                "contact {k} ({} – {:?}) names a particle outside the packing's {n}",
                c.i, c.j
            )));
        }
    }
    let contacts = &packing.contacts;
    let n_lines = contacts.len();

    let mut w = BufWriter::new(out);
    vtk_header(&mut w, "PolyData")?;
    writeln!(w, "<PolyData>")?;
    writeln!(
        w,
        "<Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"{n_lines}\" \
         NumberOfStrips=\"0\" NumberOfPolys=\"0\">",
        2 * n_lines
    )?;

    writeln!(
        w,
        "<CellData Scalars=\"normal_force\" Vectors=\"tangential_force\">"
    )?;
    data_array(
        &mut w,
        "Float64",
        "normal_force",
        1,
        contacts.iter().map(|c| Sci(c.normal_force)),
    )?;
    data_array(
        &mut w,
        "Float64",
        "overlap",
        1,
        contacts.iter().map(|c| Sci(c.overlap)),
    )?;
    data_array(
        &mut w,
        "Float64",
        "tangential_force",
        3,
        contacts.iter().flat_map(|c| sci3(c.tangential_force)),
    )?;
    data_array(
        &mut w,
        "Float64",
        "normal",
        3,
        contacts.iter().flat_map(|c| sci3(c.normal)),
    )?;
    data_array(
        &mut w,
        "Int64",
        "wall",
        1,
        contacts
            .iter()
            .map(|c| c.wall.map_or(-1, |k| i64::try_from(k).unwrap_or(i64::MAX))),
    )?;
    writeln!(w, "</CellData>")?;

    writeln!(w, "<Points>")?;
    data_array(
        &mut w,
        "Float64",
        "Points",
        3,
        contacts.iter().flat_map(|c| {
            let end = match c.j {
                Some(j) => particles[j].position,
                None => c.point,
            };
            sci3(particles[c.i].position).chain(sci3(end))
        }),
    )?;
    writeln!(w, "</Points>")?;

    writeln!(w, "<Lines>")?;
    connectivity(&mut w, 2 * n_lines)?;
    data_array(&mut w, "Int64", "offsets", 1, (1..=n_lines).map(|c| 2 * c))?;
    writeln!(w, "</Lines>")?;

    writeln!(w, "</Piece>")?;
    writeln!(w, "</PolyData>")?;
    writeln!(w, "</VTKFile>")?;
    w.flush()
}
