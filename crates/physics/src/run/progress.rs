//! `RunProgress`: where a running run is, as it writes it to
//! `progress.json` (at most every two seconds) and as workers read it for
//! the store and `campaign status`.

use serde::{Deserialize, Serialize};

use super::dir::RunDir;
use super::protocol::Phase;
use crate::atomic_file::write_bytes_atomically;

/// A run's progress.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunProgress {
    pub phase: Phase,
    /// Fraction of the current phase done, 0–1 (an estimate where the
    /// phase ends by a rule, not a fixed time) [-].
    pub fraction: f64,
    /// Simulated time [s].
    pub sim_time_s: f64,
    pub step: u64,
    /// Particles in the domain (the pour adds them).
    #[serde(default)]
    pub n_particles: Option<usize>,
    /// Particle-steps done so far, over all attempts (each step counts
    /// the particles that moved) [-]. Absent from older runs' files.
    #[serde(default)]
    pub particle_steps: Option<u64>,
    /// Of those, the fill's, once the fill is over [-].
    #[serde(default)]
    pub fill_particle_steps: Option<u64>,
    /// Wall time of the run so far, over all attempts [s].
    #[serde(default)]
    pub wall_time_s: Option<f64>,
    /// Step at which the current phase began [-].
    #[serde(default)]
    pub phase_start_step: Option<u64>,
    /// Threads the run steps on.
    #[serde(default)]
    pub threads: Option<usize>,
}

impl RunProgress {
    /// The progress in `dir`, if a run wrote a readable one.
    pub fn read(dir: &RunDir) -> Option<RunProgress> {
        let text = std::fs::read_to_string(dir.progress()).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Write `progress.json` atomically (readers never see half a file).
    pub fn write(&self, dir: &RunDir) -> std::io::Result<()> {
        let bytes = serde_json::to_vec_pretty(self).map_err(std::io::Error::other)?;
        write_bytes_atomically(&dir.progress(), &bytes)
    }
}
