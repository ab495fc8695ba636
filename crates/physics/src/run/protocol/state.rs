//! The protocol's state: its phases, how a measurement was reached, what a
//! checkpoint holds.

use serde::{Deserialize, Serialize};

use super::PourState;
use crate::dem::scene::DynamicState;
use nalgebra::Vector3;

/// Phase of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    Fill,
    Settle,
    Compress,
    Equilibrate,
    Hold,
    Done,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Fill => "fill",
            Phase::Settle => "settle",
            Phase::Compress => "compress",
            Phase::Equilibrate => "equilibrate",
            Phase::Hold => "hold",
            Phase::Done => "done",
        }
    }
}

/// How the measured state was reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MeasureState {
    /// Static under the target load (both equilibrium criteria met).
    Equilibrium,
    /// The first step with the target force (and the hold, if any).
    FirstReach,
    /// The equilibrium measurement's time cap came first.
    CapReached,
}

impl MeasureState {
    /// The name used in `result.json`.
    pub fn name(self) -> &'static str {
        match self {
            MeasureState::Equilibrium => "equilibrium",
            MeasureState::FirstReach => "first-reach",
            MeasureState::CapReached => "cap-reached",
        }
    }
}

/// The largest speed of particles at their first contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImpactState {
    /// Particles that have not touched anything yet, ascending.
    pub untouched: Vec<u32>,
    /// Largest speed at a first contact so far [m/s].
    pub max_speed: f64,
}

/// Where the protocol stands: everything besides the simulator state that
/// a resumed run needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProtocolState {
    pub phase: Phase,
    /// Step at which settling ends at the latest (the paper's time).
    pub settle_steps: u64,
    /// Step at which settling started (the fill ended).
    pub settle_start: u64,
    /// Step at which settling ended (compression started).
    pub compress_start: Option<u64>,
    /// `compression = "limited"`: steps at which the top wall went slower
    /// than the compression speed (one of its contacts overlapping by more
    /// than `WALL_OVERLAP_SLOW`) …
    #[serde(default)]
    pub wall_slowed_steps: u64,
    /// … and the step since which it has crept (stalled), if it does.
    #[serde(default)]
    pub wall_stopped_since: Option<u64>,
    /// Step at which the top wall reached the target force.
    pub target_reached: Option<u64>,
    /// Early stop: positions at the last check, and that check's step.
    pub last_check: Option<(u64, Vec<Vector3<f64>>)>,
    /// Whether settling ended by a rest rule before the paper's time.
    pub settled_early: bool,
    /// The pour fill's state (`None` for the lattice).
    pub pour: Option<PourState>,
    pub impact: ImpactState,
    /// Height of the fill: the lattice, or the highest slab [m].
    pub fill_height: f64,
    /// Step at which the equilibrium measurement gives up.
    pub equilibrium_cap_step: Option<u64>,
    pub measure_state: Option<MeasureState>,
    /// Unbalanced-force ratio at the last check (and at the measurement).
    pub unbalanced_force_ratio: Option<f64>,
    /// Sum over the steps taken of the free particles present (the pour
    /// adds particles and may hold the deep bed fixed): the work done.
    pub particle_steps: u64,
}

/// A checkpoint of a run: the protocol and the simulator state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunCheckpoint {
    pub protocol: ProtocolState,
    pub simulation: DynamicState,
    /// Wall time spent before this checkpoint, over all attempts [s].
    pub wall_time_s: f64,
}

/// Why a run cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("run spec refused: {}", .0.join("; "))]
pub struct SpecRefused(pub Vec<String>);
