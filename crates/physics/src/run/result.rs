//! `RunResult`: what a finished run reports, the content of its
//! `result.json`. Written by [`super::execute`], read by the worker, the
//! store, the report and the CLI.
//!
//! The file is schema [`SCHEMA_VERSION`] (docs/operations.md, "result.json
//! schema 2"): the run's fields at the top level, the analysis in its
//! groups under `analysis`. Every reader goes through the one
//! `Deserialize` of [`RunResult`], which reads a file without
//! `schema_version` as schema 1 and converts it ([`super::schema1`]), so
//! result files, stored results and archives of earlier versions still
//! read. Run fields added after the first release carry
//! `#[serde(default)]` (with the value that older runs had).

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::protocol::MeasureState;
use super::spec::{Domain, Fill, RunSpec};
use crate::analysis::{Analysis, Measured};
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

/// The layout of `result.json` that this build writes.
pub const SCHEMA_VERSION: u32 = 2;

/// What a reader of a run should know about how it was measured (schema
/// 1 kept these in its `notes`, under `height_over_width` and
/// `measure_state`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunWarnings {
    /// The compressed packing is lower than the paper's rule of 2 widths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub below_height_rule: Option<String>,
    /// The packing was not static within `equilibrium_cap`: measured at
    /// the cap.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_at_cap: Option<String>,
}

impl RunWarnings {
    /// The warnings given, in a fixed order.
    pub fn all(&self) -> impl Iterator<Item = &str> {
        [&self.below_height_rule, &self.measured_at_cap]
            .into_iter()
            .flatten()
            .map(String::as_str)
    }
}

/// A finished run. Its `Serialize` and `Deserialize` are those derived
/// (`remote = "Self"`), the reading wrapped to convert schema 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self")]
pub struct RunResult {
    /// [`SCHEMA_VERSION`] of the layout.
    pub schema_version: u32,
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
    /// Remarks on how the run was measured.
    #[serde(default)]
    pub warnings: RunWarnings,
    /// P(f), k, stress, RDF and structure (`analysis::analyze`), grouped.
    pub analysis: Analysis,
}

impl Serialize for RunResult {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        RunResult::serialize(self, s)
    }
}

impl<'de> Deserialize<'de> for RunResult {
    /// Schema 2 as it is, schema 1 (no `schema_version`) converted; a later
    /// schema is refused with its number.
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let value = serde_json::Value::deserialize(d)?;
        let value = match value.get("schema_version") {
            None => super::schema1::upgrade(value).map_err(D::Error::custom)?,
            Some(v) if v.as_u64() == Some(u64::from(SCHEMA_VERSION)) => value,
            Some(v) => {
                return Err(D::Error::custom(format!(
                    "result.json schema_version {v}: this build reads 1 and {SCHEMA_VERSION}"
                )));
            }
        };
        RunResult::deserialize(value).map_err(D::Error::custom)
    }
}

fn lattice() -> Fill {
    Fill::Lattice
}

fn first_reach() -> MeasureState {
    MeasureState::FirstReach
}

impl RunResult {
    /// Read a `result.json` text. A text of this build's schema streams
    /// straight into the struct; any other (schema 1, a later schema, a
    /// damaged text) goes through the general reader, whose errors say
    /// what is wrong with it.
    pub fn from_json(text: &str) -> Result<RunResult, serde_json::Error> {
        let mut stream = serde_json::Deserializer::from_str(text);
        if let Ok(result) = RunResult::deserialize(&mut stream)
            && result.schema_version == SCHEMA_VERSION
            && stream.end().is_ok()
        {
            return Ok(result);
        }
        serde_json::from_str(text)
    }

    /// The JSON value written to `result.json`.
    pub fn to_value(&self) -> serde_json::Value {
        // Plain data with string keys: serialising cannot fail.
        serde_json::to_value(self).expect("RunResult serialises")
    }

    /// The tail exponent with its 95 % interval, as worker lines and
    /// `campaign show` print it: `k = 0.90 [0.85, 0.94]` or `k undefined
    /// (why)`.
    pub fn k_summary(&self) -> String {
        match &self.analysis.contacts.forces.tail {
            Measured::Value(t) => {
                let [lo, hi] = t.ci95;
                format!("k = {:.2} [{lo:.2}, {hi:.2}]", t.k)
            }
            Measured::Missing { reason } => format!("k undefined ({reason})"),
        }
    }
}

#[cfg(test)]
mod tests;
