//! granular-physics: discrete element method (DEM) packings of non-convex
//! particles built from spherocylinders, after Conzelmann et al., Phys. Rev. E
//! 102, 062902 (2020): the simulator, the analysis of a packing, and one run
//! of the study from its spec to its result. No database, async runtime,
//! command line or plotting code: the campaign machinery lives in the crates
//! that import this one (ARCHITECTURE.md).
//!
//! Modules, each importing only those above it in this list (each a
//! plain-data seam):
//! - [`atomic_file`], [`digest`]: writing files atomically, SHA-256;
//! - [`geometry`]: segment closest points, union geometry of clusters, Ψ ↔ L/d;
//! - [`dem`]: the simulator (contacts, integration, walls, checkpoints);
//! - [`analysis`]: P(f) and its tail fit, stresses, the RDF, of a packing;
//! - [`run`]: one run of the study, from its spec to its result (fill,
//!   settle, compress, measure, analyse).

pub mod analysis;
pub mod atomic_file;
pub mod dem;
pub mod digest;
pub mod geometry;
pub mod run;
