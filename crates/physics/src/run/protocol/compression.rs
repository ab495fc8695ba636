//! The top wall: its compression speed (limited while a contact overlaps
//! much) and the force servo of the equilibrium measurement.

use super::*;

impl PackingRun {
    /// `compression = "limited"`: the factor on the wall's downward speed,
    /// `(STOP − δ)/(STOP − SLOW)` clamped to [0, 1], where `δ` is the top
    /// wall's largest contact overlap over the element diameter (1 with
    /// `compression = "constant"`).
    pub(super) fn overlap_factor(&mut self) -> f64 {
        if self.spec.compression == Compression::Constant {
            return 1.0;
        }
        let overlap = self.sim.largest_wall_overlap(TOP);
        let factor = ((WALL_OVERLAP_STOP - overlap) / (WALL_OVERLAP_STOP - WALL_OVERLAP_SLOW))
            .clamp(0.0, 1.0);
        if factor < 1.0 {
            self.state.wall_slowed_steps += 1;
        }
        factor
    }

    /// The compression's wall speed [m/s]: the compression speed times the
    /// overlap factor. A wall that has crept for `WALL_STALL_TIME` ends the
    /// run: the packing carries it on a contact that does not give way.
    pub(super) fn compression_wall_speed(&mut self, step: u64) -> Result<f64, SimError> {
        let factor = self.overlap_factor();
        if factor >= WALL_CREEP {
            self.state.wall_stopped_since = None;
            return Ok(factor * self.spec.compression_speed);
        }
        let since = *self.state.wall_stopped_since.get_or_insert(step);
        if (step - since) as f64 * self.dt >= WALL_STALL_TIME {
            return Err(SimError::Protocol(format!(
                "the top wall has stalled for {WALL_STALL_TIME} s at t = {:.4} s: one of its contacts overlaps by {:.2} d (it stops at {WALL_OVERLAP_STOP} d) and the packing under it does not give way, with {:.1} N of the {} N target; raise kn or lower target_force",
                self.sim.time,
                self.sim.largest_wall_overlap(TOP),
                self.top_wall_force(),
                self.spec.target_force
            )));
        }
        Ok(factor * self.spec.compression_speed)
    }

    /// Put the top wall just above the highest particle and start it moving.
    pub(super) fn start_compression(&mut self) {
        let y = self.bed_top() + TOP_WALL_GAP * self.spec.material.diameter;
        if let Wall::Plane { point, .. } = &mut self.sim.settings.walls[TOP] {
            point.y = y;
        }
        self.set_top_wall_velocity(-self.spec.compression_speed);
        self.state.compress_start = Some(self.sim.step);
        self.state.last_check = None;
        self.state.phase = Phase::Compress;
    }

    /// The equilibrium measurement: the top wall follows the force error;
    /// the run ends when the packing is static under the target load, or at
    /// the cap.
    pub(super) fn servo(&mut self, step: u64) -> Result<(), SimError> {
        let target = self.spec.target_force;
        let error = (target - self.top_wall_force()) / target;
        let speed = (SERVO_GAIN * error).clamp(-SERVO_LIMIT, SERVO_LIMIT);
        let mut speed = speed * self.spec.compression_speed;
        if speed > 0.0 {
            speed *= self.overlap_factor();
        }
        self.set_top_wall_velocity(-speed);
        let reached = self.state.target_reached.unwrap_or(step);
        if !(step - reached).is_multiple_of(EQUILIBRIUM_CHECK_INTERVAL) {
            return Ok(());
        }
        let ratio = self.sim.unbalanced_force_ratio();
        self.state.unbalanced_force_ratio = ratio;
        let bottom = self.bottom_wall_force();
        let balance = (bottom - self.top_wall_force() - self.weight()).abs() / bottom;
        if error.abs() <= EQUILIBRIUM_FORCE_TOLERANCE
            && ratio.is_some_and(|r| r < EQUILIBRIUM_UNBALANCED_FORCE)
            && balance <= EQUILIBRIUM_BALANCE_TOLERANCE
        {
            self.state.phase = self.finish(MeasureState::Equilibrium);
        } else if self
            .state
            .equilibrium_cap_step
            .is_some_and(|cap| step >= cap)
        {
            self.state.phase = self.finish(MeasureState::CapReached);
        }
        Ok(())
    }

    pub(super) fn set_top_wall_velocity(&mut self, vy: f64) {
        if let Wall::Plane { velocity, .. } = &mut self.sim.settings.walls[TOP] {
            *velocity = Vector3::new(0.0, vy, 0.0);
        }
    }
}
