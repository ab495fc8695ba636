//! Wall time per stage of [`Simulation::step`](super::scene::Simulation::step),
//! the way rapier's `Counters` time each stage of its pipeline: where a
//! run's seconds go, measured inside the run itself rather than in a
//! separate profile.
//!
//! Off unless asked for ([`Simulation::enable_stage_timers`](super::scene::Simulation::enable_stage_timers)):
//! the step then checks one `Option` per stage and reads no clock. When on,
//! each stage reads the monotonic clock twice (some 25 ns each on Linux's
//! vDSO), against a step of hundreds of microseconds in a packing run.
//! The timers are observations, not state: they are not part of a
//! checkpoint or of the state hash, and they do not change a single bit of
//! the trajectory.

use std::time::Instant;

use serde::{Deserialize, Serialize};

/// The stages of one step, in the order the step runs them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// First half kick and drift of every free particle (velocity Verlet).
    Integration,
    /// Wall motion and the world-frame segments of every element.
    Segments,
    /// Neighbour-list rebuilds (the Verlet-skin test that triggers them is
    /// part of [`Stage::Integration`]).
    NeighborSearch,
    /// Element–element contact geometry and forces.
    Contacts,
    /// Element–wall contacts.
    Walls,
    /// Per-particle sums of the contact forces, gravity and the second half
    /// kick.
    Gather,
    /// The full guard check (non-finite state, overlaps, bounds), run only
    /// when a pass flagged a suspect state.
    Guards,
}

/// Seconds spent in each stage [s], summed over the steps taken while the
/// timers were on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageSeconds {
    pub integration: f64,
    pub segments: f64,
    pub neighbor_search: f64,
    pub contacts: f64,
    pub walls: f64,
    pub gather: f64,
    pub guards: f64,
}

impl StageSeconds {
    /// Sum over the stages [s]: the time inside `step`, less the few
    /// instructions between stages.
    pub fn total(&self) -> f64 {
        self.integration
            + self.segments
            + self.neighbor_search
            + self.contacts
            + self.walls
            + self.gather
            + self.guards
    }

    /// The stages with their names (as in JSON) and seconds, in step order.
    pub fn named(&self) -> [(&'static str, f64); 7] {
        [
            ("integration", self.integration),
            ("segments", self.segments),
            ("neighbor_search", self.neighbor_search),
            ("contacts", self.contacts),
            ("walls", self.walls),
            ("gather", self.gather),
            ("guards", self.guards),
        ]
    }

    fn slot(&mut self, stage: Stage) -> &mut f64 {
        match stage {
            Stage::Integration => &mut self.integration,
            Stage::Segments => &mut self.segments,
            Stage::NeighborSearch => &mut self.neighbor_search,
            Stage::Contacts => &mut self.contacts,
            Stage::Walls => &mut self.walls,
            Stage::Gather => &mut self.gather,
            Stage::Guards => &mut self.guards,
        }
    }

    /// Add the time since `since` to `stage`.
    pub fn add_since(&mut self, stage: Stage, since: Instant) {
        *self.slot(stage) += since.elapsed().as_secs_f64();
    }

    /// Stage by stage sum.
    pub fn plus(&self, other: &StageSeconds) -> StageSeconds {
        StageSeconds {
            integration: self.integration + other.integration,
            segments: self.segments + other.segments,
            neighbor_search: self.neighbor_search + other.neighbor_search,
            contacts: self.contacts + other.contacts,
            walls: self.walls + other.walls,
            gather: self.gather + other.gather,
            guards: self.guards + other.guards,
        }
    }
}

/// A clock reading when the timers are on, nothing when they are off.
pub fn start(timers: &Option<StageSeconds>) -> Option<Instant> {
    timers.as_ref().map(|_| Instant::now())
}

/// Charge the time since `started` to `stage`, when the timers are on.
pub fn stop(timers: &mut Option<StageSeconds>, stage: Stage, started: Option<Instant>) {
    if let (Some(t), Some(s)) = (timers.as_mut(), started) {
        t.add_since(stage, s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_timers_read_no_clock_and_stay_off() {
        let mut off: Option<StageSeconds> = None;
        let s = start(&off);
        assert!(s.is_none());
        stop(&mut off, Stage::Contacts, s);
        assert!(off.is_none());
    }

    #[test]
    fn on_timers_charge_the_named_stage_only() {
        let mut on = Some(StageSeconds::default());
        let s = start(&on);
        std::thread::sleep(std::time::Duration::from_millis(5));
        stop(&mut on, Stage::Gather, s);
        let t = on.unwrap();
        assert!(t.gather >= 0.005, "{t:?}");
        assert_eq!(t.total(), t.gather);
        let named: f64 = t.named().iter().map(|(_, s)| s).sum();
        assert_eq!(named, t.total());
        assert_eq!(t.plus(&t).gather, 2.0 * t.gather);
    }
}
