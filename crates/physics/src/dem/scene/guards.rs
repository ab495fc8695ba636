//! The guards that stop a simulation: a non-finite state, an overlap
//! beyond half an element diameter, a particle outside the bounds.

use super::*;

/// Whether the centre of `b` lies outside `bounds` (as [`Simulation::check_guards`] tests it).
#[inline]
pub(super) fn out_of_bounds(bounds: &Option<Bounds>, b: &BodyState) -> bool {
    bounds.as_ref().is_some_and(|bounds| {
        (0..3).any(|k| b.position[k] < bounds.min[k] || b.position[k] > bounds.max[k])
    })
}

impl Simulation {
    /// Stop on a non-finite state, an overlap beyond half an element
    /// diameter, or a particle outside the bounds; the first offender (in
    /// index order) is named.
    pub(super) fn check_guards(&self) -> Result<(), SimError> {
        let step = self.step;
        if let Some((p, quantity, value)) = self
            .bodies
            .par_iter()
            .enumerate()
            .find_map_first(|(p, b)| non_finite(b).map(|(q, v)| (p, q, v)))
        {
            return Err(SimError::NonFinite {
                particle: p,
                step,
                quantity,
                value,
            });
        }
        let radii = &self.element_radii;
        if let Some((pair, (_, detail))) = self
            .neighbors
            .pairs
            .par_iter()
            .zip(self.pair_active.par_iter().zip(self.pair_detail.par_iter()))
            .find_first(|(pair, (active, detail))| {
                **active
                    && detail.overlap
                        > radii[pair.element_a as usize].min(radii[pair.element_b as usize])
            })
        {
            let (ea, eb) = (pair.element_a as usize, pair.element_b as usize);
            return Err(SimError::ExcessiveOverlap {
                i: self.element_owner[ea] as usize,
                j: self.element_owner[eb] as usize,
                step,
                overlap: detail.overlap,
                limit: radii[ea].min(radii[eb]),
            });
        }
        if let Some((cand, c)) = self
            .neighbors
            .wall_candidates
            .iter()
            .zip(&self.wall_contacts)
            .find(|(cand, c)| c.active && c.overlap > radii[cand.element as usize])
        {
            return Err(SimError::ExcessiveWallOverlap {
                particle: self.element_owner[cand.element as usize] as usize,
                wall: cand.wall as usize,
                step,
                overlap: c.overlap,
                limit: radii[cand.element as usize],
            });
        }
        if let Some(bounds) = &self.settings.bounds
            && let Some(p) = self.bodies.iter().position(|b| {
                (0..3).any(|k| b.position[k] < bounds.min[k] || b.position[k] > bounds.max[k])
            })
        {
            return Err(SimError::LeftDomain {
                particle: p,
                step,
                position: self.bodies[p].position.into(),
            });
        }
        Ok(())
    }
}
