//! How the passes of a step are cut among the threads of the step's team
//! ([`crate::dem::team`]): one contiguous share of the particles, elements,
//! candidate pairs and wall candidates per thread, fixed from one neighbour
//! rebuild (or change of the held set) to the next.
//!
//! The shares balance the work, not the items: a held particle costs a
//! pass one byte read, so during a deep pour, where most of the bed is held
//! and the free particles are the last ones added, equal halves by index
//! would leave one thread idle. The cut changes no result (every pass is
//! per item, see [`Team::map_parts`]).

use super::*;
use crate::dem::team::balanced_bounds;

/// Work of a free particle in the particle passes (the kick–drift, the
/// segment refresh, the gather's own per-particle work), in units of one
/// neighbour-list entry of the gather.
const FREE_PARTICLE_WEIGHT: u64 = 8;

/// Work of one candidate pair in the pair pass, in the same units (the
/// pair pass costs stars ~60 % of a step and the gather ~17 %, over twice
/// as many entries as pairs: docs/performance.md).
const PAIR_WEIGHT: u64 = 6;

/// Least work worth a share of its own, in the same units: below it a
/// thread's share costs more in the meeting of the threads and in moving
/// the particles' data between the cores than it saves, and a pass runs on
/// one thread. Measured on this project's 2-core VM with
/// `crates/bench/examples/bench_scenes.rs`, alternated rounds: the pour of 2,000
/// crosses (a mean work of 7,200 per step, 276 free crosses) took 23.6–26.9 s
/// with its passes split in two against 20.6–21.6 s unsplit; the pour of
/// 2,000 stars (37,000, 705 free stars) 48.6–53.9 s split against
/// 53.2–58.5 s; the dense scenes (66,000–230,000) run 1.6–1.9× faster
/// split. So two shares from 16,000 on.
pub(super) const MIN_SHARE_WEIGHT: u64 = 8_000;

/// Share bounds (`[0, …, n]`, one share per thread) of each kind of item.
#[derive(Debug, Clone, Default)]
pub(super) struct StepShares {
    /// Of the particles (kick–drift, gather).
    pub particles: Vec<usize>,
    /// Of the elements: the particles' shares, element for element.
    pub elements: Vec<usize>,
    /// Of the candidate pairs (the pair pass): a pair goes with its
    /// particle i, so a thread computes the forces its gather reads most.
    pub pairs: Vec<usize>,
    /// Of the wall candidates: with their particles, or one share when
    /// there are few.
    pub walls: Vec<usize>,
}

impl Simulation {
    /// Cut the passes anew for the current particles, held set and
    /// neighbour list (after a rebuild, an addition, a change of the held
    /// set). A particle weighs [`FREE_PARTICLE_WEIGHT`] plus its entries in
    /// the neighbour list when free, plus [`PAIR_WEIGHT`] per pair it is
    /// particle i of (a held particle's pairs with free ones are computed
    /// too). The pair, element and wall shares follow the particles' cut,
    /// so that most of what one thread writes the same thread reads.
    pub(super) fn refresh_shares(&mut self) {
        let threads = self.team.threads();
        let n = self.held.len();
        let nl = &self.neighbors;
        let listed = nl.covers(n) && nl.pairs.len() == self.pair_active.len();
        let mut weights: Vec<u64> = self
            .held
            .iter()
            .enumerate()
            .map(|(p, &held)| {
                if held || !listed {
                    u64::from(!held) * FREE_PARTICLE_WEIGHT
                } else {
                    FREE_PARTICLE_WEIGHT + u64::from(nl.pair_offsets[p + 1] - nl.pair_offsets[p])
                }
            })
            .collect();
        if listed {
            for pair in &nl.pairs {
                weights[self.element_owner[pair.element_a as usize] as usize] += PAIR_WEIGHT;
            }
        }
        let particles = balanced_bounds(n, threads, self.min_share_weight, |p| weights[p]);
        let elements: Vec<usize> = particles
            .iter()
            .map(|&p| self.element_offsets[p] as usize)
            .collect();
        let pairs = if listed {
            elements
                .iter()
                .map(|&e| {
                    nl.pairs
                        .partition_point(|pair| (pair.element_a as usize) < e)
                })
                .collect()
        } else {
            vec![0, self.pair_active.len()]
        };
        let walls = if listed && self.wall_contacts.len() >= 2 * MIN_WALL_CANDIDATES_PER_TASK {
            particles
                .iter()
                .map(|&p| nl.wall_offsets[p] as usize)
                .collect()
        } else {
            vec![0, self.wall_contacts.len()]
        };
        self.shares = StepShares {
            particles,
            elements,
            pairs,
            walls,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::material::Material;
    use crate::geometry::ShapeKind;
    use crate::geometry::segment::closest_points_segment_segment;

    /// A small deterministic generator (SplitMix64) for the scene.
    struct Mix(u64);
    impl Mix {
        fn unit(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn signed(&mut self) -> f64 {
            2.0 * self.unit() - 1.0
        }
    }

    /// Stars of Ψ = 0.53 on an `n`³ lattice of pitch 0.6 L, arms
    /// interleaved: each turned at random until its arms clear those of
    /// the stars placed before by 0.05 d (a site where 500 tries fail stays
    /// empty), moving at random (up to 0.5 m/s per component), in a box with
    /// gravity and room for one more layer above. Busy from the first steps.
    fn stars(n: usize, threads: usize) -> Simulation {
        let material = Material::paper();
        let d = material.diameter;
        let template = Arc::new(ShapeTemplate::from_sphericity(ShapeKind::Star, 0.53, d).unwrap());
        let l = template.length();
        let pitch = 0.6 * l;
        let centre = Vector3::repeat(0.5 * (n as f64 - 1.0) * pitch);
        let mut mix = Mix(7);
        let mut particles: Vec<ParticleInit> = Vec::new();
        let mut placed: Vec<Vec<[Vector3<f64>; 2]>> = Vec::new();
        for k in 0..n * n * n {
            let site = Vector3::new((k % n) as f64, ((k / n) % n) as f64, (k / (n * n)) as f64);
            let position = site * pitch;
            let turned = (0..500).find_map(|_| {
                let axis = Vector3::new(mix.signed(), mix.signed(), mix.signed());
                let q = UnitQuaternion::from_scaled_axis(axis * 3.0);
                let arms: Vec<[Vector3<f64>; 2]> = template
                    .elements
                    .iter()
                    .map(|e| [position + q * e.start_body, position + q * e.end_body])
                    .collect();
                let clear = particles.iter().zip(&placed).all(|(other, other_arms)| {
                    (other.position - position).norm() > l + d
                        || arms.iter().all(|[a0, a1]| {
                            other_arms.iter().all(|[b0, b1]| {
                                let gap = closest_points_segment_segment(a0, a1, b0, b1)
                                    .distance_squared
                                    .sqrt();
                                gap > 1.05 * d
                            })
                        })
                });
                clear.then_some((q, arms))
            });
            let Some((orientation, arms)) = turned else {
                continue;
            };
            placed.push(arms);
            particles.push(ParticleInit {
                template: template.clone(),
                scale: 1.0,
                position,
                orientation,
                velocity: Vector3::new(mix.signed(), mix.signed(), mix.signed())
                    + (centre - position) * (2.0 / l),
                angular_velocity: Vector3::zeros(),
                fixed: false,
            });
        }
        let span = (n as f64 - 1.0) * pitch;
        let margin = 0.6 * l;
        let plane = |p: f64, k: usize, sign: f64| {
            let mut normal = Vector3::zeros();
            normal[k] = sign;
            Wall::Plane {
                point: Vector3::repeat(p),
                normal,
                velocity: Vector3::zeros(),
            }
        };
        let walls = (0..3)
            .flat_map(|k| [plane(-margin, k, 1.0), plane(span + 3.0 * margin, k, -1.0)])
            .collect();
        let settings = Settings {
            material,
            gravity: Vector3::new(0.0, -9.81, 0.0),
            dt: 4e-6,
            planar: false,
            walls,
            bounds: None,
            skin: None,
            skin_lookahead_steps: None,
            threads,
        };
        let mut sim = Simulation::new(settings, particles).unwrap();
        sim.min_share_weight = 1;
        sim.refresh_shares();
        sim
    }

    /// Every pass cut in `threads` shares, with the held bottom layer, an
    /// addition and a release on the way: the state after 600 steps is the
    /// same bit for bit on 1, 2 and 3 threads.
    #[test]
    fn split_passes_give_the_same_state_on_any_thread_count() {
        let run = |threads: usize| {
            let mut sim = stars(6, threads);
            let bottom: Vec<u32> = (0..30).collect();
            sim.set_fixed(&bottom, true);
            sim.run(300).unwrap();
            let extra = ParticleInit {
                position: Vector3::new(1.5, 4.1, 1.5) * sim.properties[0].template.length(),
                ..ParticleInit {
                    template: sim.properties[0].template.clone(),
                    scale: 1.0,
                    position: Vector3::zeros(),
                    orientation: UnitQuaternion::identity(),
                    velocity: Vector3::zeros(),
                    angular_velocity: Vector3::zeros(),
                    fixed: false,
                }
            };
            sim.add_particles(&[extra]).unwrap();
            sim.run(150).unwrap();
            sim.set_fixed(&bottom, false);
            sim.run(150).unwrap();
            let open = sim.pair_active.iter().filter(|a| **a).count();
            (sim, open)
        };
        let (one, open) = run(1);
        assert!(
            open > 100,
            "only {open} open contacts: the scene must be busy"
        );
        let expected = serde_json::to_string(&one.dynamic_state()).unwrap();
        for threads in [2, 3] {
            let (sim, _) = run(threads);
            let shares = &sim.shares;
            for (what, bounds) in [
                ("particles", &shares.particles),
                ("elements", &shares.elements),
                ("pairs", &shares.pairs),
            ] {
                assert_eq!(bounds.len(), threads + 1, "{what}: {bounds:?}");
                assert!(bounds.windows(2).all(|w| w[0] < w[1]), "{what}: {bounds:?}");
            }
            let state = serde_json::to_string(&sim.dynamic_state()).unwrap();
            assert!(state == expected, "{threads} threads differ from 1");
        }
    }
}
