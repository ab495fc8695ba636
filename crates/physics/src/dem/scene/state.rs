//! Saving and restoring a simulation's dynamic state (the checkpoint's
//! content): bodies, walls and the open contacts with their history.

use super::*;

impl Simulation {
    /// The state to save in a checkpoint.
    pub fn dynamic_state(&self) -> DynamicState {
        DynamicState {
            step: self.step,
            time: self.time,
            bodies: self.bodies.clone(),
            walls: self.settings.walls.iter().map(WallRecord::from).collect(),
            open_pairs: self
                .open_pair_indices()
                .map(|k| (self.neighbors.pairs[k], self.open_pair_contact(k)))
                .collect(),
            open_wall_contacts: self
                .neighbors
                .wall_candidates
                .iter()
                .zip(&self.wall_contacts)
                .filter(|(_, c)| c.active)
                .map(|(w, c)| (*w, *c))
                .collect(),
        }
    }

    /// Continue from a saved state of a simulation built from the same
    /// settings and particles. Refuses a state of another particle count.
    pub fn restore(&mut self, state: DynamicState) -> Result<(), ConfigError> {
        if state.bodies.len() != self.bodies.len() || state.walls.len() != self.settings.walls.len()
        {
            return Err(ConfigError(vec![format!(
                "saved state has {} particles and {} walls, the simulation {} and {}",
                state.bodies.len(),
                state.walls.len(),
                self.bodies.len(),
                self.settings.walls.len()
            )]));
        }
        self.step = state.step;
        self.time = state.time;
        self.bodies = state.bodies;
        self.unchecked_held = true;
        self.settings.walls = state.walls.iter().map(Wall::from).collect();
        let pool = self.pool.clone();
        pool.install(|| {
            self.refresh_segments();
            self.neighbors = NeighborList::default();
            self.rebuild_neighbors();
        });
        let pairs = std::mem::take(&mut self.neighbors.pairs);
        self.set_open_pairs(&pairs, &state.open_pairs, |c| {
            let detail = PairDetail {
                overlap: c.overlap,
                normal_force: c.normal_force,
                tangential_force: c.tangential_force,
            };
            (c.history, detail, [c.force_on_j(), c.point])
        });
        self.neighbors.pairs = pairs;
        fill_by_key(
            &self.neighbors.wall_candidates,
            &mut self.wall_contacts,
            &state.open_wall_contacts,
        );
        Ok(())
    }
}

/// Copy saved slots into the slots of the same keys (both lists sorted).
fn fill_by_key<K: Ord + Copy, V: Copy>(keys: &[K], slots: &mut [V], saved: &[(K, V)]) {
    for_matching_keys(keys, saved, |k, v| slots[k] = *v);
}

/// Call `found(k, v)` for every saved `(key, v)` whose key is `keys[k]`
/// (both lists sorted; a saved key not in `keys` is skipped).
pub(super) fn for_matching_keys<K: Ord, V>(
    keys: &[K],
    saved: &[(K, V)],
    mut found: impl FnMut(usize, &V),
) {
    let mut saved = saved.iter().peekable();
    for (index, key) in keys.iter().enumerate() {
        while saved.peek().is_some_and(|(k, _)| k < key) {
            saved.next();
        }
        if let Some((k, v)) = saved.peek()
            && k == key
        {
            found(index, v);
        }
    }
}
