//! When settling ends: the paper's time, at rest, or the early-stop
//! displacement tolerance.

use super::*;

impl PackingRun {
    /// The settling rules besides the paper's time.
    pub(super) fn settled_by_rule(&mut self, step: u64) -> bool {
        if !(step - self.state.settle_start).is_multiple_of(SETTLE_CHECK_INTERVAL) {
            return false;
        }
        let settled = match self.spec.settle {
            SettleRule::Paper => false,
            SettleRule::EarlyStop => self.settled_by_tolerance(step),
            SettleRule::Rest => self.at_rest(),
        };
        if settled {
            self.state.settled_early = true;
        }
        settled
    }

    /// The rest rule: kinetic energy per free particle below
    /// `REST_KINETIC_ENERGY · m̄ g d` and unbalanced-force ratio below
    /// `REST_UNBALANCED_FORCE`.
    pub(super) fn at_rest(&mut self) -> bool {
        let n = self.sim.len().max(1) as f64;
        let mean_mass = self.sim.properties.iter().map(|p| p.mass).sum::<f64>() / n;
        let scale = mean_mass * GRAVITY * self.spec.material.diameter;
        let kinetic = self.sim.kinetic_energy() / n;
        let ratio = self.sim.unbalanced_force_ratio();
        self.state.unbalanced_force_ratio = ratio;
        tracing::debug!(
            "rest check at t = {:.4} s: kinetic energy {:.3e} m̄gd, unbalanced force {ratio:?}",
            self.sim.time,
            kinetic / scale
        );
        kinetic < REST_KINETIC_ENERGY * scale && ratio.is_some_and(|r| r < REST_UNBALANCED_FORCE)
    }

    /// Early stop (docs/spec.md §5.2): the mean displacement per step over the last
    /// check interval is below the tolerance.
    pub(super) fn settled_by_tolerance(&mut self, step: u64) -> bool {
        let now: Vec<Vector3<f64>> = self.sim.bodies.iter().map(|b| b.position).collect();
        let tolerance = self.spec.settle_tolerance();
        let settled = self
            .state
            .last_check
            .as_ref()
            .is_some_and(|(then, before)| {
                let mean = now
                    .iter()
                    .zip(before)
                    .map(|(a, b)| (a - b).norm())
                    .sum::<f64>()
                    / now.len().max(1) as f64;
                mean / ((step - then) as f64) < tolerance
            });
        self.state.last_check = Some((step, now));
        settled
    }
}
