//! `RunResult`: what a finished run reports, the content of its
//! `result.json`. Written by [`super::execute`], read by the worker, the
//! store, the report and the CLI. Fields added after the first release
//! carry `#[serde(default)]` (with the value that older runs had), so result
//! files and databases of earlier versions still read.

use serde::{Deserialize, Serialize};

use super::protocol::MeasureState;
use super::spec::{Domain, Fill, RunSpec};
use crate::analysis::Analysis;
use crate::dem::stage_timer::StageSeconds;
use crate::geometry::ShapeKind;

/// Steps of each phase of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseSteps {
    pub fill: u64,
    pub settle: u64,
    pub compress: u64,
    /// From the first step with the target force to the measurement (the
    /// equilibrium servo or the hold).
    pub measure: u64,
}

/// A finished run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The spec with every default resolved.
    pub spec: RunSpec,
    /// SHA-256 of the spec's canonical JSON (hex).
    pub spec_hash: String,
    pub code_version: String,
    pub domain: Domain,
    pub shape: ShapeKind,
    /// Sphericity Ψ of the particle template [-].
    pub psi: f64,
    /// Tip-to-tip length over element diameter L/d [-].
    pub aspect_ratio: f64,
    pub seed: u64,
    pub n_particles: usize,
    pub steps: u64,
    /// Sum over steps of the free particles present (the pour adds them
    /// and may hold the deep bed fixed) [-].
    #[serde(default)]
    pub particle_steps: u64,
    #[serde(default)]
    pub phase_steps: PhaseSteps,
    pub sim_time_s: f64,
    /// Wall time over all attempts [s].
    pub wall_time_s: f64,
    /// Particle-steps per second of the last attempt.
    pub particle_steps_per_s: f64,
    /// Wall time per stage of the DEM step in the last attempt (the one
    /// that finished the run; earlier attempts of a resumed run are not
    /// included) [s]; absent in results of earlier versions.
    #[serde(default)]
    pub stage_seconds: Option<StageSeconds>,
    pub threads: usize,
    /// Time step [s].
    #[serde(default)]
    pub dt_s: f64,
    /// How the domain was filled (runs before the pour existed: lattice).
    #[serde(default = "lattice")]
    pub fill: Fill,
    /// Height of the fill: the lattice, or the top of the highest pour slab
    /// [m].
    #[serde(default)]
    pub fill_height_m: f64,
    /// Initial lattice height h [m] (lattice fill only).
    #[serde(default)]
    pub lattice_height_m: Option<f64>,
    /// Batches of the pour.
    #[serde(default)]
    pub pour_batches: Option<u32>,
    /// Times the fill went on after settling because the settled bed was
    /// below the height rule (`n = "auto"`; earlier runs: none recorded).
    #[serde(default)]
    pub pour_top_ups: Option<u32>,
    /// Largest particle speed at its first contact during fill and settle
    /// [m/s].
    #[serde(default)]
    pub max_impact_speed_m_s: Option<f64>,
    pub settle_time_s: f64,
    /// Whether settling ended by a rest rule before the paper's time.
    pub settled_early: bool,
    pub compress_time_s: f64,
    /// `compression = "limited"`: time during which the top wall went
    /// slower than the compression speed because one of its contacts
    /// overlapped by more than 0.1 d (earlier runs: 0) [s].
    #[serde(default)]
    pub wall_slowed_time_s: f64,
    /// From the first step with the target force to the measurement [s].
    pub hold_time_s: f64,
    /// How the measured state was reached (earlier runs: first reach).
    #[serde(default = "first_reach")]
    pub measure_state: MeasureState,
    /// Yade's unbalanced-force ratio at the measurement [-].
    #[serde(default)]
    pub unbalanced_force_ratio: Option<f64>,
    /// Top-wall height at the measurement [m].
    pub final_height_m: f64,
    /// Box width or cylinder diameter [m].
    pub width_m: f64,
    pub height_over_width: f64,
    pub top_wall_force_n: f64,
    pub bottom_wall_force_n: f64,
    pub side_wall_force_n: f64,
    pub total_weight_n: f64,
    /// Total particle weight over the target force [-].
    #[serde(default)]
    pub weight_over_load: f64,
    /// Largest overlap over the element diameter [-].
    pub max_overlap_over_d: f64,
    pub overlap_exceeds_paper_bound: bool,
    pub kinetic_energy_j: f64,
    /// Particle–particle (element) contacts in the packing.
    pub n_contacts: usize,
    pub n_wall_contacts: usize,
    /// SHA-256 of the final state (hex): equal hashes, identical packings.
    pub final_state_hash: String,
    /// P(f), k, stress, RDF and structure (`analysis::analyze`).
    #[serde(flatten)]
    pub analysis: Analysis,
}

fn lattice() -> Fill {
    Fill::Lattice
}

fn first_reach() -> MeasureState {
    MeasureState::FirstReach
}

impl RunResult {
    /// Read a `result.json` text.
    pub fn from_json(text: &str) -> Result<RunResult, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// The JSON value written to `result.json`.
    pub fn to_value(&self) -> serde_json::Value {
        // Plain data with string keys: serialising cannot fail.
        serde_json::to_value(self).expect("RunResult serialises")
    }

    /// The tail exponent with its 95 % interval, as worker lines and
    /// `campaign show` print it: `k = 0.90 [0.85, 0.94]`, `k = 0.90` (no
    /// interval) or `k undefined (why)`.
    pub fn k_summary(&self) -> String {
        match (self.analysis.k, self.analysis.k_ci95) {
            (Some(k), Some([lo, hi])) => format!("k = {k:.2} [{lo:.2}, {hi:.2}]"),
            (Some(k), None) => format!("k = {k:.2}"),
            (None, _) => match self.analysis.notes.get("k") {
                Some(why) => format!("k undefined ({why})"),
                None => "k undefined".to_string(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A result.json written by the version before the pour fill (commit
    /// 1988239, a tiny 2D lattice run) still reads: the fields it lacks take
    /// the values that version had (lattice fill, first-reach measurement).
    #[test]
    fn a_result_of_the_previous_version_reads_with_its_protocol() {
        let text = include_str!("../../tests/snapshots/result-v1988239-2d.json");
        let r = RunResult::from_json(text).unwrap();
        assert_eq!(r.fill, Fill::Lattice);
        assert_eq!(r.measure_state, MeasureState::FirstReach);
        assert_eq!(r.n_particles, 16);
        assert_eq!(r.max_impact_speed_m_s, None);
        assert!(r.final_state_hash.starts_with("dad58a0d675094f7"));
        // And it writes back with every field it had.
        let again = r.to_value();
        let old: serde_json::Value = serde_json::from_str(text).unwrap();
        for (key, value) in old.as_object().unwrap() {
            if key == "spec" {
                continue; // gains the new fields, resolved
            }
            assert_eq!(&again[key], value, "{key}");
        }
    }
}
