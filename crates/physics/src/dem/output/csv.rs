//! The CSV table of the contacts (`contacts.csv`).

use std::io::{self, BufWriter, Write};

use crate::dem::packing::Packing;

/// The header line of [`write_contacts_csv`].
pub const CONTACTS_CSV_HEADER: &str =
    "i,a,j,b,wall,x,y,z,nx,ny,nz,normal_force,ft_x,ft_y,ft_z,overlap";

/// Writes the contacts as CSV: the header [`CONTACTS_CSV_HEADER`], then one
/// row per contact in the packing's order. `j`, `b` and `wall` are empty
/// where absent; `x,y,z` is the contact point, `nx,ny,nz` the normal,
/// `ft_*` the tangential force. Floats are written with `{}` (shortest
/// round-trip: each re-parses to the same bits).
pub fn write_contacts_csv(packing: &Packing, out: &mut impl Write) -> io::Result<()> {
    fn opt(v: Option<usize>) -> String {
        v.map(|v| v.to_string()).unwrap_or_default()
    }
    let mut w = BufWriter::new(out);
    writeln!(w, "{CONTACTS_CSV_HEADER}")?;
    for c in &packing.contacts {
        let [x, y, z] = c.point;
        let [nx, ny, nz] = c.normal;
        let [tx, ty, tz] = c.tangential_force;
        writeln!(
            w,
            "{},{},{},{},{},{x},{y},{z},{nx},{ny},{nz},{},{tx},{ty},{tz},{}",
            c.i,
            c.a,
            opt(c.j),
            opt(c.b),
            opt(c.wall),
            c.normal_force,
            c.overlap
        )?;
    }
    w.flush()
}
