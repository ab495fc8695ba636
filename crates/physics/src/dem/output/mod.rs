//! Output files of a [`Packing`]: VTK XML files for ParaView (the particles
//! as line cells carrying their radius, the contact network as lines) and a
//! CSV table of the contacts.
//!
//! Every writer takes any [`std::io::Write`]; the `save_*` wrappers write to
//! a temporary file in the target's directory and rename it into place, so
//! a crash never leaves a half-written file under the final name.
//!
//! Floats in the VTK files are written with `{:e}` and in the CSV with `{}`;
//! both are Rust's shortest round-trip representations, so every value
//! re-parses to the same bits. Non-finite values come out as `NaN`, `inf`
//! and `-inf`, which Rust re-parses but VTK's ASCII reader may not.

mod csv;
mod vtk;

use std::io;
use std::path::Path;

use super::packing::Packing;
use crate::atomic_file::write_atomically;

pub use csv::{CONTACTS_CSV_HEADER, write_contacts_csv};
pub use vtk::{write_contacts_vtp, write_packing_vtu};

/// [`write_packing_vtu`] to `path`, atomically.
pub fn save_packing_vtu(
    packing: &Packing,
    stress_invariant: Option<&[f64]>,
    path: &Path,
) -> io::Result<()> {
    write_atomically(path, |w| write_packing_vtu(packing, stress_invariant, w))
}

/// [`write_contacts_vtp`] to `path`, atomically.
pub fn save_contacts_vtp(packing: &Packing, path: &Path) -> io::Result<()> {
    write_atomically(path, |w| write_contacts_vtp(packing, w))
}

/// [`write_contacts_csv`] to `path`, atomically.
pub fn save_contacts_csv(packing: &Packing, path: &Path) -> io::Result<()> {
    write_atomically(path, |w| write_contacts_csv(packing, w))
}

#[cfg(test)]
mod tests;
