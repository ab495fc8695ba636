//! One time step and its stages, in order: kick and drift, walls, world
//! segments, the neighbour list when stale, the contact forces (pairs, then
//! walls), the gather with the second kick, and the guards when something
//! looks wrong.

use super::*;

impl Simulation {
    /// Advance one time step `dt` (kick–drift–kick, see [`super::integrate`]).
    pub fn step(&mut self) -> Result<(), SimError> {
        let pool = self.pool.clone();
        pool.install(|| {
            let t = stage_timer::start(&self.stage_timers);
            let slack = self.kick_and_drift();
            stage_timer::stop(&mut self.stage_timers, Stage::Integration, t);
            let t = stage_timer::start(&self.stage_timers);
            let dt = self.settings.dt;
            self.settings.walls.iter_mut().for_each(|w| w.advance(dt));
            self.refresh_free_segments();
            stage_timer::stop(&mut self.stage_timers, Stage::Segments, t);
            if self.neighbors.stale(slack, &self.settings.walls) {
                let t = stage_timer::start(&self.stage_timers);
                self.rebuild_neighbors();
                stage_timer::stop(&mut self.stage_timers, Stage::NeighborSearch, t);
            }
            let suspect = self.evaluate_forces(dt);
            self.step += 1;
            self.time = self.step as f64 * dt;
            if suspect {
                let t = stage_timer::start(&self.stage_timers);
                let checked = self.check_guards();
                stage_timer::stop(&mut self.stage_timers, Stage::Guards, t);
                checked
            } else {
                Ok(())
            }
        })
    }

    /// Advance `n` steps, stopping at the first error.
    pub fn run(&mut self, n: u64) -> Result<(), SimError> {
        self.pool().install(|| (0..n).try_for_each(|_| self.step()))
    }

    /// The simulation's thread pool. Running a loop of [`Simulation::step`]
    /// inside `pool().install(..)` saves a hand-over to the pool per step.
    pub fn pool(&self) -> Arc<rayon::ThreadPool> {
        self.pool.clone()
    }

    /// First half kick and drift of every free particle. Returns what is
    /// left of their skins by [`NeighborList::displacement_bound`] (spent
    /// when the list is not built for them), for the rebuild test.
    fn kick_and_drift(&mut self) -> SkinSlack {
        let (dt, planar) = (self.settings.dt, self.settings.planar);
        let nl = &self.neighbors;
        let covered = nl.covers(self.bodies.len());
        let shares = &self.shares.particles;
        let parts: Vec<_> = split_mut(&mut self.bodies, shares)
            .into_iter()
            .zip(split(&self.properties, shares))
            .zip(split(&self.held, shares))
            .zip(split(&self.segment_reach, shares))
            .zip(shares.iter().copied())
            .collect();
        let slack = self
            .team
            .map_parts(parts, |((((bodies, props), held), reach), first)| {
                let mut slack = SkinSlack::UNUSED;
                let items = bodies.iter_mut().zip(props).zip(held.iter().zip(reach));
                for (k, ((b, p), (&held, &reach))) in items.enumerate() {
                    if held {
                        continue;
                    }
                    kick_drift_body(b, p, dt, planar);
                    if covered {
                        let moved = nl.displacement_bound(first + k, b, reach);
                        slack = slack.min(SkinSlack::of(nl.half_skin(first + k), moved));
                    }
                }
                slack
            })
            .into_iter()
            .fold(SkinSlack::UNUSED, SkinSlack::min);
        if covered { slack } else { SkinSlack::SPENT }
    }

    /// World-frame segments of all elements from the particles' poses.
    pub(super) fn refresh_segments(&mut self) {
        let (bodies, owner, elements) = (&self.bodies, &self.element_owner, &self.elements_body);
        self.segments
            .par_iter_mut()
            .enumerate()
            .for_each(|(e, seg)| {
                *seg = world_segment(&bodies[owner[e] as usize], &elements[e]);
            });
    }

    /// World-frame segments of the free particles' elements. A fixed
    /// particle keeps its pose ([`Simulation::set_fixed`]), so its segments
    /// are those of the last refresh: while the pour holds the deep bed,
    /// most elements are skipped, with bit-identical results.
    fn refresh_free_segments(&mut self) {
        let (bodies, held, owner, elements) = (
            &self.bodies,
            &self.held,
            &self.element_owner,
            &self.elements_body,
        );
        let shares = &self.shares.elements;
        let parts: Vec<_> = split_mut(&mut self.segments, shares)
            .into_iter()
            .zip(shares.iter().copied())
            .collect();
        self.team.map_parts(parts, |(segments, first)| {
            for (k, seg) in segments.iter_mut().enumerate() {
                let e = first + k;
                let p = owner[e] as usize;
                if !held[p] {
                    *seg = world_segment(&bodies[p], &elements[e]);
                }
            }
        });
    }

    /// Rebuild the neighbour list, carrying each surviving pair's tangential
    /// history over by key.
    pub(super) fn rebuild_neighbors(&mut self) {
        let positions: Vec<_> = self.bodies.iter().map(|b| b.position).collect();
        let orientations: Vec<_> = self.bodies.iter().map(|b| b.orientation).collect();
        let radii = &self.bounding_radii;
        let half_skins = half_skins(
            &self.bodies,
            &self.segment_reach,
            &self.held,
            self.skin(),
            self.skin_lookahead(),
            self.settings.material.diameter,
        );
        let input = SearchInput {
            positions: &positions,
            bounding_radii: radii,
            element_offsets: &self.element_offsets,
            segments: &self.segments,
            radii: &self.element_radii,
            fixed: &self.held,
            half_skins: &half_skins,
            walls: &self.settings.walls,
            planar: self.settings.planar,
        };
        let fresh = NeighborList::build(&input, &orientations, self.neighbors.builds);
        // Closed pairs hold no history, so carrying the open ones is enough.
        let carried: Vec<(ElementPair, Vector3<f64>)> = self
            .neighbors
            .pairs
            .iter()
            .zip(&self.pair_active)
            .zip(&self.pair_history)
            .filter(|((_, active), _)| **active)
            .map(|((p, _), h)| (*p, *h))
            .collect();
        self.set_open_pairs(&fresh.pairs, &carried, |h| {
            (*h, PairDetail::default(), [Vector3::zeros(); 2])
        });
        let (material, props, owner) = (
            &self.settings.material,
            &self.properties,
            &self.element_owner,
        );
        self.pair_damping.clear();
        self.pair_damping.extend(fresh.pairs.iter().map(|pair| {
            let i = owner[pair.element_a as usize] as usize;
            let j = owner[pair.element_b as usize] as usize;
            let m_ij = 1.0 / (props[i].inverse_mass + props[j].inverse_mass);
            [
                normal_damping(material, m_ij),
                tangential_damping(material, m_ij),
            ]
        }));
        self.wall_contacts = vec![WallContact::default(); fresh.wall_candidates.len()];
        self.neighbors = fresh;
        self.refresh_shares();
    }

    /// Size the per-pair arrays for the sorted candidate list `pairs` and
    /// open the pairs of `open` (sorted by key, a subset of `pairs` or not):
    /// `parts` gives an open pair's history, detail and force record; every
    /// other pair starts closed and zero.
    pub(super) fn set_open_pairs<V>(
        &mut self,
        pairs: &[ElementPair],
        open: &[(ElementPair, V)],
        parts: impl Fn(&V) -> (Vector3<f64>, PairDetail, [Vector3<f64>; 2]),
    ) {
        let n = pairs.len();
        self.pair_active.clear();
        self.pair_active.resize(n, false);
        self.pair_history.clear();
        self.pair_history.resize(n, Vector3::zeros());
        self.pair_detail.clear();
        self.pair_detail.resize(n, PairDetail::default());
        self.pair_force.clear();
        self.pair_force.resize(n, [Vector3::zeros(); 2]);
        for_matching_keys(pairs, open, |k, v| {
            let (history, detail, force) = parts(v);
            self.pair_active[k] = true;
            self.pair_history[k] = history;
            self.pair_detail[k] = detail;
            self.pair_force[k] = force;
        });
    }

    /// Re-evaluate all contact forces at the current state without advancing
    /// time or the tangential springs (the contact pass alone, for
    /// diagnostics and benchmarks).
    pub fn recompute_contacts(&mut self) {
        let pool = self.pool.clone();
        pool.install(|| {
            self.pair_contacts(0.0);
            self.element_wall_contacts();
        });
    }

    /// Verlet skin [m].
    pub fn skin(&self) -> f64 {
        self.settings
            .skin
            .unwrap_or(0.1 * self.settings.material.diameter)
    }

    /// How far ahead a particle's share of the skin reaches at its speed
    /// [s] ([`half_skins`]): `skin_lookahead_steps` steps, by default
    /// [`DEFAULT_SKIN_LOOKAHEAD_STEPS`].
    pub fn skin_lookahead(&self) -> f64 {
        let steps = self
            .settings
            .skin_lookahead_steps
            .unwrap_or(DEFAULT_SKIN_LOOKAHEAD_STEPS);
        f64::from(steps) * self.settings.dt
    }

    /// Number of neighbour-list builds so far.
    pub fn neighbor_builds(&self) -> u64 {
        self.neighbors.builds
    }

    /// Contact forces at the current positions (velocities as they stand:
    /// the half-step ones inside a step), gathered per particle, then the
    /// second half kick. `history_dt` advances the tangential springs (0 for
    /// the initial evaluation, where contacts have no history yet).
    ///
    /// Returns whether some guard of [`Simulation::check_guards`] may fire:
    /// the passes flag every state the guards refuse (non-finite, excessive
    /// overlap, out of bounds), so the full, ordered check runs only then.
    pub(super) fn evaluate_forces(&mut self, history_dt: f64) -> bool {
        let t = stage_timer::start(&self.stage_timers);
        let pairs = self.pair_contacts(history_dt);
        stage_timer::stop(&mut self.stage_timers, Stage::Contacts, t);
        let t = stage_timer::start(&self.stage_timers);
        let walls = self.element_wall_contacts();
        stage_timer::stop(&mut self.stage_timers, Stage::Walls, t);
        let t = stage_timer::start(&self.stage_timers);
        let bodies = self.gather_and_kick(history_dt);
        stage_timer::stop(&mut self.stage_timers, Stage::Gather, t);
        pairs || walls || bodies
    }

    /// Time each stage of the step from now on (see [`stage_timer`]);
    /// the counts start at zero.
    pub fn enable_stage_timers(&mut self) {
        self.stage_timers = Some(StageSeconds::default());
    }

    /// Stop timing the stages (the default of a new simulation).
    pub fn disable_stage_timers(&mut self) {
        self.stage_timers = None;
    }

    /// Seconds per stage since [`Simulation::enable_stage_timers`], or
    /// `None` when the timers are off.
    pub fn stage_seconds(&self) -> Option<StageSeconds> {
        self.stage_timers
    }

    /// Contact of every candidate pair into its slot; returns whether some
    /// overlap exceeds the smaller element radius.
    fn pair_contacts(&mut self, dt: f64) -> bool {
        let material = self.settings.material;
        let planar = self.settings.planar;
        let (bodies, owner, segs, radii, points) = (
            &self.bodies,
            &self.element_owner,
            &self.segments,
            &self.element_radii,
            &self.point_elements,
        );
        let shares = &self.shares.pairs;
        let parts: Vec<_> = split_mut(&mut self.pair_history, shares)
            .into_iter()
            .zip(split_mut(&mut self.pair_active, shares))
            .zip(
                split_mut(&mut self.pair_force, shares)
                    .into_iter()
                    .zip(split_mut(&mut self.pair_detail, shares)),
            )
            .zip(
                split(&self.neighbors.pairs, shares)
                    .into_iter()
                    .zip(split(&self.pair_damping, shares)),
            )
            .collect();
        let deep = self.team.map_parts(
            parts,
            |(((history, active), (force, detail)), (pairs, damping))| {
                let mut deep = false;
                let slots = history
                    .iter_mut()
                    .zip(active.iter_mut())
                    .zip(force.iter_mut().zip(detail.iter_mut()))
                    .zip(pairs.iter().zip(damping));
                for (((history, active), (force, detail)), (pair, &[gamma_n, gamma_t])) in slots {
                    let (ea, eb) = (pair.element_a as usize, pair.element_b as usize);
                    let Some(g) = pair_geometry(segs, radii, points, planar, ea, eb) else {
                        // A closed pair holds no history; most candidates stay
                        // closed, so skip rewriting them.
                        if *active {
                            *history = Vector3::zeros();
                            *active = false;
                        }
                        continue;
                    };
                    *active = true;
                    deep |= g.overlap > radii[ea].min(radii[eb]);
                    let (i, j) = (owner[ea] as usize, owner[eb] as usize);
                    let (bi, bj) = (&bodies[i], &bodies[j]);
                    let velocity = surface_velocity(bj, &g.point) - surface_velocity(bi, &g.point);
                    let vn = velocity.dot(&g.normal);
                    let vt = velocity - g.normal * vn;
                    let fn_ = normal_force_damped(&material, g.overlap, vn, gamma_n);
                    let t = tangential_force_damped(
                        &material, history, &g.normal, &vt, g.overlap, gamma_t, dt,
                    );
                    *force = [g.normal * fn_ + t.force, g.point];
                    *detail = PairDetail {
                        overlap: g.overlap,
                        normal_force: fn_,
                        tangential_force: t.force,
                    };
                    *history = t.displacement;
                }
                deep
            },
        );
        deep.into_iter().any(|d| d)
    }

    /// Element–wall contacts into their slots; returns whether some overlap
    /// exceeds the element radius.
    fn element_wall_contacts(&mut self) -> bool {
        let material = self.settings.material;
        let (bodies, props, owner, segs, radii, walls) = (
            &self.bodies,
            &self.properties,
            &self.element_owner,
            &self.segments,
            &self.element_radii,
            &self.settings.walls,
        );
        // Wall candidates are few (the particles along the walls): their
        // shares split them only when there are thousands.
        let shares = &self.shares.walls;
        let parts: Vec<_> = split_mut(&mut self.wall_contacts, shares)
            .into_iter()
            .zip(split(&self.neighbors.wall_candidates, shares))
            .collect();
        let deep = self.team.map_parts(parts, |(slots, candidates)| {
            let mut deep = false;
            for (slot, cand) in slots.iter_mut().zip(candidates) {
                let e = cand.element as usize;
                let wall = &walls[cand.wall as usize];
                let [s0, s1] = &segs[e];
                let Some(g) = wall.contact(s0, s1, radii[e]) else {
                    if slot.active {
                        *slot = WallContact::default();
                    }
                    continue;
                };
                deep |= g.overlap > radii[e];
                let p = owner[e] as usize;
                let velocity = surface_velocity(&bodies[p], &g.point) - wall.velocity();
                let vn = velocity.dot(&g.normal);
                *slot = WallContact {
                    active: true,
                    point: g.point,
                    normal: g.normal,
                    overlap: g.overlap,
                    normal_force: normal_force(&material, g.overlap, vn, props[p].mass),
                };
            }
            deep
        });
        deep.into_iter().any(|d| d)
    }

    /// Each particle sums its own contacts in neighbour-list order, adds
    /// gravity, and takes the second half kick. Returns whether some
    /// particle became non-finite or left the bounds.
    fn gather_and_kick(&mut self, dt: f64) -> bool {
        let (gravity, planar) = (self.settings.gravity, self.settings.planar);
        let bounds = self.settings.bounds;
        let (nl, forces, active, walls) = (
            &self.neighbors,
            &self.pair_force,
            &self.pair_active,
            &self.wall_contacts,
        );
        let check_held = std::mem::take(&mut self.unchecked_held);
        let shares = &self.shares.particles;
        let parts: Vec<_> = split_mut(&mut self.bodies, shares)
            .into_iter()
            .zip(split(&self.properties, shares))
            .zip(split(&self.held, shares))
            .zip(shares.iter().copied())
            .collect();
        let bad = self
            .team
            .map_parts(parts, |(((bodies, props), held), first)| {
                let mut bad = false;
                let items = bodies.iter_mut().zip(props).zip(held);
                for (k, ((b, props), &held)) in items.enumerate() {
                    let p = first + k;
                    if held {
                        if check_held && (non_finite(b).is_some() || out_of_bounds(&bounds, b)) {
                            bad = true;
                        }
                        continue;
                    }
                    let mut force = gravity * props.mass;
                    let mut torque = Vector3::zeros();
                    let pairs = &nl.pair_index
                        [nl.pair_offsets[p] as usize..nl.pair_offsets[p + 1] as usize];
                    for &entry in pairs {
                        let k = (entry & !PARTICLE_I) as usize;
                        if !active[k] {
                            continue;
                        }
                        let [on_j, point] = &forces[k];
                        let f = if entry & PARTICLE_I != 0 {
                            -on_j
                        } else {
                            *on_j
                        };
                        force += f;
                        torque += (point - b.position).cross(&f);
                    }
                    for c in &walls[nl.wall_offsets[p] as usize..nl.wall_offsets[p + 1] as usize] {
                        if c.active {
                            let f = c.normal * c.normal_force;
                            force += f;
                            torque += (c.point - b.position).cross(&f);
                        }
                    }
                    if planar {
                        force.z = 0.0;
                        torque.x = 0.0;
                        torque.y = 0.0;
                    }
                    b.force = force;
                    b.torque = torque;
                    b.velocity += force * (0.5 * dt * props.inverse_mass);
                    b.angular_momentum += torque * (0.5 * dt);
                    b.angular_velocity =
                        angular_velocity(&b.orientation, &b.angular_momentum, &props.moments);
                    if maybe_non_finite(b) || out_of_bounds(&bounds, b) {
                        bad = true;
                    }
                }
                bad
            });
        bad.into_iter().any(|b| b)
    }
}
