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
    /// The step at which the current phase ends at the latest, where a
    /// rule ends it early and a time caps it (settling: the paper's
    /// time; the equilibrium measurement: its cap) [-].
    #[serde(default)]
    pub phase_cap_step: Option<u64>,
    /// The run's wall time and particle-steps when its current phase
    /// began, or when this attempt took it up if that was later: the
    /// phase's own rate is the difference to now. Absent from older runs'
    /// files.
    #[serde(default)]
    pub phase_mark: Option<RateMark>,
    /// The same for the dense phases together (from the end of the fill,
    /// or from this attempt's start if later); absent during the fill.
    #[serde(default)]
    pub dense_mark: Option<RateMark>,
}

/// A point of a run's clock and work, from which a rate is measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RateMark {
    /// Wall time of the run then, over all attempts [s].
    pub wall_time_s: f64,
    /// Particle-steps done by then, over all attempts [-].
    pub particle_steps: u64,
}

impl RateMark {
    /// Particle-steps per second from this mark to `wall_time_s` and
    /// `particle_steps` now, and the seconds it spans; `None` where no
    /// time has passed [1/s, s].
    pub fn rate_to(&self, wall_time_s: f64, particle_steps: u64) -> Option<(f64, f64)> {
        let span = wall_time_s - self.wall_time_s;
        (span.is_finite() && span > 0.0).then(|| {
            (
                particle_steps.saturating_sub(self.particle_steps) as f64 / span,
                span,
            )
        })
    }
}

/// The marks of one attempt of a run: where its current phase and its
/// dense phases began on its clock ([`RateMark`]), kept by the run's loop
/// as the phases change. An attempt that resumes a run starts both at its
/// own start, since the checkpoint does not carry them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseMarks {
    phase: Phase,
    phase_mark: RateMark,
    dense_mark: Option<RateMark>,
}

impl PhaseMarks {
    /// An attempt that starts in `phase` at `mark`.
    pub fn new(phase: Phase, mark: RateMark) -> Self {
        PhaseMarks {
            phase,
            phase_mark: mark,
            dense_mark: (phase != Phase::Fill).then_some(mark),
        }
    }

    /// The run is in `phase` at `mark`: a new phase starts its mark here,
    /// the end of the fill the dense phases' mark.
    pub fn observe(&mut self, phase: Phase, mark: RateMark) {
        if phase != self.phase {
            self.phase = phase;
            self.phase_mark = mark;
            if phase != Phase::Fill && self.dense_mark.is_none() {
                self.dense_mark = Some(mark);
            }
        }
    }

    /// The current phase's mark and the dense phases' mark.
    pub fn marks(&self) -> (RateMark, Option<RateMark>) {
        (self.phase_mark, self.dense_mark)
    }
}

impl RunProgress {
    /// The dense phases' rate in this attempt and the seconds it spans
    /// ([`RateMark::rate_to`]).
    pub fn dense_rate(&self) -> Option<(f64, f64)> {
        self.dense_mark?
            .rate_to(self.wall_time_s?, self.particle_steps?)
    }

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

#[cfg(test)]
mod tests {
    use super::*;

    fn mark(wall_time_s: f64, particle_steps: u64) -> RateMark {
        RateMark {
            wall_time_s,
            particle_steps,
        }
    }

    /// A phase's mark moves with each new phase; the dense mark is set
    /// once, where the fill ends (or where a resumed attempt starts after
    /// it).
    #[test]
    fn the_marks_follow_the_phases() {
        let mut m = PhaseMarks::new(Phase::Fill, mark(5.0, 100));
        assert_eq!(m.marks(), (mark(5.0, 100), None));
        m.observe(Phase::Fill, mark(9.0, 400));
        assert_eq!(m.marks(), (mark(5.0, 100), None));
        m.observe(Phase::Settle, mark(10.0, 500));
        assert_eq!(m.marks(), (mark(10.0, 500), Some(mark(10.0, 500))));
        m.observe(Phase::Compress, mark(20.0, 900));
        assert_eq!(m.marks(), (mark(20.0, 900), Some(mark(10.0, 500))));
        let resumed = PhaseMarks::new(Phase::Compress, mark(30.0, 1000));
        assert_eq!(resumed.marks(), (mark(30.0, 1000), Some(mark(30.0, 1000))));
        // 400 particle-steps in 10 s; nothing where no time has passed.
        assert_eq!(mark(10.0, 500).rate_to(20.0, 900), Some((40.0, 10.0)));
        assert_eq!(mark(10.0, 500).rate_to(10.0, 900), None);
    }
}
