//! granular-campaign: discrete element method (DEM) packings of non-convex
//! particles built from spherocylinders, after Conzelmann et al., Phys. Rev. E
//! 102, 062902 (2020), and the campaign machinery that sweeps them.
//!
//! Layers (each a plain-data seam; README.md, "Where things are"):
//! - [`geometry`]: segment closest points, union geometry of clusters, Ψ ↔ L/d;
//! - [`dem`]: the simulator;
//! - [`cli`]: the `campaign` command line.

pub mod analysis;
pub mod atomic_file;
pub mod campaign;
pub mod cli;
pub mod dem;
pub mod geometry;
pub mod run;
