//! Neighbour search: a cell list over particles' bounding spheres with a
//! Verlet skin, producing the element pairs (and element–wall pairs) that can
//! come into contact before the next rebuild.
//!
//! Cost is O(N): particles are counting-sorted into cubic cells of edge
//! `2 R_max + 2 h_max` and only the 27 (9 in a flat packing) surrounding
//! cells are searched. Each particle p has its own share `h_p` of the Verlet
//! skin ([`half_skins`]): half the base skin, more for a particle that was
//! moving fast at the build. A pair is listed when its surfaces are closer
//! than `h_i + h_j`, an element and a wall when closer than `2 h_p`, and the
//! list is valid while no particle's material points have moved more than
//! its `h_p` since the build ([`NeighborList::stale`]). With one `h` for all
//! particles this is the classic rule (skin `2h`, rebuilt after `skin/2`).
//!
//! Every list is in a canonical order (pairs sorted by `(i, a, j, b)`), so
//! the simulation's results never depend on the thread count.

use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::body::BodyState;
use super::contact::lines_may_touch_of;
use super::walls::Wall;

/// Smallest share of particles one rayon task takes: below it the cost of
/// splitting work exceeds the work.
pub const MIN_PARTICLES_PER_TASK: usize = 64;
use crate::geometry::segment::{SegmentPairSetup, closest_points_of};

/// Heap bytes of a vector's buffer (its capacity).
pub fn vec_bytes<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}

/// Flag bit of [`NeighborList::pair_index`] entries: the particle is the
/// pair's particle i (the force on it is minus the slot's force on j).
pub const PARTICLE_I: u32 = 1 << 31;

/// Two elements of different particles, by global element index
/// (`element_a < element_b`, so particle i < particle j).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
pub struct ElementPair {
    pub element_a: u32,
    pub element_b: u32,
}

/// An element close to a wall.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub struct WallCandidate {
    pub element: u32,
    pub wall: u32,
}

/// What the search needs to know of the particles and their elements.
pub struct SearchInput<'a> {
    /// Particle centres [m].
    pub positions: &'a [Vector3<f64>],
    /// Bounding-sphere radii about the centres [m].
    pub bounding_radii: &'a [f64],
    /// Particle p owns elements `element_offsets[p]..element_offsets[p + 1]`.
    pub element_offsets: &'a [u32],
    /// World-frame segments of all elements [m].
    pub segments: &'a [[Vector3<f64>; 2]],
    /// Element radii [m].
    pub radii: &'a [f64],
    /// Particles that never move (pairs of two fixed particles are skipped).
    pub fixed: &'a [bool],
    /// Each particle's share of the skin [m] ([`half_skins`]).
    pub half_skins: &'a [f64],
    pub walls: &'a [Wall],
    /// Every segment lies in the plane z = 0 (2D packings): coplanar lines
    /// always meet, so the line-distance rejection is skipped.
    pub planar: bool,
}

/// The candidate lists and the state they were built from.
#[derive(Debug, Clone, Default)]
pub struct NeighborList {
    /// Candidate element pairs, sorted.
    pub pairs: Vec<ElementPair>,
    /// Per particle p, `pair_index[pair_offsets[p]..pair_offsets[p + 1]]` are
    /// the indices of the pairs it belongs to, ascending, each with the bit
    /// [`PARTICLE_I`] set when p is the pair's particle i (owner of
    /// `element_a`).
    pub pair_offsets: Vec<u32>,
    pub pair_index: Vec<u32>,
    /// Candidate element–wall pairs, sorted by element.
    pub wall_candidates: Vec<WallCandidate>,
    /// Particle p's wall candidates are `wall_offsets[p]..wall_offsets[p + 1]`.
    pub wall_offsets: Vec<u32>,
    /// Each particle's share of the skin at the build [m].
    pub half_skins: Vec<f64>,
    reference_positions: Vec<Vector3<f64>>,
    reference_orientations: Vec<UnitQuaternion<f64>>,
    reference_walls: Vec<Wall>,
    /// Number of builds so far.
    pub builds: u64,
}

impl NeighborList {
    /// Heap bytes of the lists and their reference state (capacities).
    pub fn heap_bytes(&self) -> usize {
        vec_bytes(&self.pairs)
            + vec_bytes(&self.pair_offsets)
            + vec_bytes(&self.pair_index)
            + vec_bytes(&self.wall_candidates)
            + vec_bytes(&self.wall_offsets)
            + vec_bytes(&self.half_skins)
            + vec_bytes(&self.reference_positions)
            + vec_bytes(&self.reference_orientations)
            + vec_bytes(&self.reference_walls)
    }

    /// Build the lists for the current state.
    pub fn build(
        input: &SearchInput<'_>,
        orientations: &[UnitQuaternion<f64>],
        builds: u64,
    ) -> Self {
        let pairs = element_pairs(input);
        let (pair_offsets, pair_index) = pairs_by_particle(&pairs, input);
        let (wall_candidates, wall_offsets) = wall_candidates(input);
        NeighborList {
            pairs,
            pair_offsets,
            pair_index,
            wall_candidates,
            wall_offsets,
            half_skins: input.half_skins.to_vec(),
            reference_positions: input.positions.to_vec(),
            reference_orientations: orientations.to_vec(),
            reference_walls: input.walls.to_vec(),
            builds: builds + 1,
        }
    }

    /// Mark the list out of date: the next step rebuilds it (which
    /// particles are fixed has changed).
    pub fn invalidate(&mut self) {
        self.reference_positions.clear();
    }

    /// Whether the list was built for `n` particles.
    pub fn covers(&self, n: usize) -> bool {
        self.reference_positions.len() == n
    }

    /// Bound on how far any segment point of particle `p` (now in state `b`,
    /// segment reach `reach`) has moved since the build [m]: a particle's
    /// segment points move at most `|Δx| + 2 ρ sin(θ/2)` (θ its rotation
    /// angle since the build, ρ = `reach`, the largest distance of a segment
    /// point from the centre), which is at most `|Δx| + 2 ρ |q − q₀|` for the
    /// unit quaternions `q`, `q₀` taken in the same hemisphere
    /// (`|q − q₀|² = 2 − 2 cos(θ/2)` and `sin(θ/2) ≤ sqrt(2 − 2 cos(θ/2))`).
    /// [`NeighborList::stale`] compares each bound with the particle's
    /// share of the skin ([`SkinSlack::of`]).
    #[inline]
    pub fn displacement_bound(&self, p: usize, b: &BodyState, reach: f64) -> f64 {
        let shift = (b.position - self.reference_positions[p]).norm();
        if reach == 0.0 {
            return shift;
        }
        let (q, q0) = (
            b.orientation.quaternion(),
            self.reference_orientations[p].quaternion(),
        );
        let turn = if q.dot(q0) >= 0.0 { q - q0 } else { q + q0 };
        shift + 2.0 * reach * turn.norm()
    }

    /// Particle p's share of the skin at the build [m].
    #[inline]
    pub fn half_skin(&self, p: usize) -> f64 {
        self.half_skins[p]
    }

    /// Whether particles with the skin they have left, `slack`, and the
    /// walls as they stand, need a new list: a listed distance of two
    /// particles, `h_i + h_j`, holds while each has moved less than its
    /// own `h`, and a particle's distance to a wall, `2 h_p`, while the
    /// particle's and the wall's movements together stay below it.
    pub fn stale(&self, slack: SkinSlack, walls: &[Wall]) -> bool {
        let wall_moved = walls
            .iter()
            .zip(&self.reference_walls)
            .map(|(w, w0)| wall_displacement(w, w0))
            .fold(0.0, f64::max);
        slack.pairs <= 0.0 || slack.walls <= wall_moved
    }
}

/// What is left of the particles' skins since the build [m]: the least
/// `h_p − moved_p` (for pairs) and `2 h_p − moved_p` (for walls) over the
/// particles that moved; [`NeighborList::stale`] tests it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkinSlack {
    pub pairs: f64,
    pub walls: f64,
}

impl SkinSlack {
    /// No particle has used any skin (nothing moved).
    pub const UNUSED: SkinSlack = SkinSlack {
        pairs: f64::INFINITY,
        walls: f64::INFINITY,
    };
    /// The list is not built for these particles: rebuild it.
    pub const SPENT: SkinSlack = SkinSlack {
        pairs: f64::NEG_INFINITY,
        walls: f64::NEG_INFINITY,
    };

    /// One particle with share `half_skin` whose points moved `moved` [m].
    #[inline]
    pub fn of(half_skin: f64, moved: f64) -> Self {
        SkinSlack {
            pairs: half_skin - moved,
            walls: 2.0 * half_skin - moved,
        }
    }

    /// The smaller slack of two groups of particles.
    #[inline]
    pub fn min(self, other: SkinSlack) -> Self {
        SkinSlack {
            pairs: self.pairs.min(other.pairs),
            walls: self.walls.min(other.walls),
        }
    }
}

/// Each particle's share of the Verlet skin [m]: half the base skin
/// `skin`, or, if more, the distance its segment points would travel in
/// `lookahead` seconds at their speed now, `(|v| + |ω| ρ) · lookahead` (ρ
/// its `reach`, as in [`NeighborList::displacement_bound`]), up to
/// `largest`. A falling particle so lists its few neighbours a little
/// farther out instead of making the whole list stale every few steps,
/// while the particles of a bed at rest or slowly compressed keep the small
/// skin that keeps their candidates few. Held particles never move and
/// keep the base.
pub fn half_skins(
    bodies: &[BodyState],
    reach: &[f64],
    held: &[bool],
    skin: f64,
    lookahead: f64,
    largest: f64,
) -> Vec<f64> {
    let base = 0.5 * skin;
    bodies
        .iter()
        .zip(reach.iter().zip(held))
        .map(|(b, (&rho, &held))| {
            if held {
                return base;
            }
            let speed = b.velocity.norm() + b.angular_velocity.norm() * rho;
            (speed * lookahead).min(largest).max(base)
        })
        .collect()
}

fn wall_displacement(wall: &Wall, reference: &Wall) -> f64 {
    match (wall, reference) {
        (Wall::Plane { point, normal, .. }, Wall::Plane { point: p0, .. }) => {
            (point - p0).dot(normal).abs()
        }
        _ => 0.0,
    }
}

/// Uniform grid of cubic cells over the particles' bounding box.
struct Grid {
    origin: Vector3<f64>,
    cell: f64,
    dims: [usize; 3],
}

impl Grid {
    fn covering(positions: &[Vector3<f64>], cell: f64) -> Self {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for x in positions {
            lo = lo.inf(x);
            hi = hi.sup(x);
        }
        let extent = hi - lo;
        // Keep the grid O(N) even when a few particles fly far away.
        let limit = (8 * positions.len()).max(64) as f64;
        let mut cell = cell;
        let count = |c: f64| {
            extent
                .iter()
                .map(|e| (e / c).floor() + 1.0)
                .product::<f64>()
        };
        while count(cell) > limit {
            cell *= 1.5;
        }
        let dims = [0, 1, 2].map(|k| (extent[k] / cell).floor() as usize + 1);
        Grid {
            origin: lo,
            cell,
            dims,
        }
    }

    fn coordinates(&self, x: &Vector3<f64>) -> [usize; 3] {
        [0, 1, 2].map(|k| (((x[k] - self.origin[k]) / self.cell) as usize).min(self.dims[k] - 1))
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }
}

/// Particles grouped by cell (counting sort: within a cell in index order).
fn bin_particles(grid: &Grid, positions: &[Vector3<f64>]) -> (Vec<u32>, Vec<u32>) {
    let cells = grid.dims.iter().product::<usize>();
    let cell_of: Vec<usize> = positions
        .iter()
        .map(|x| grid.index(grid.coordinates(x)))
        .collect();
    let mut start = vec![0u32; cells + 1];
    for &c in &cell_of {
        start[c + 1] += 1;
    }
    for c in 0..cells {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut members = vec![0u32; positions.len()];
    for (p, &c) in cell_of.iter().enumerate() {
        members[fill[c] as usize] = p as u32;
        fill[c] += 1;
    }
    (start, members)
}

fn element_pairs(input: &SearchInput<'_>) -> Vec<ElementPair> {
    let n = input.positions.len();
    if n == 0 {
        return Vec::new();
    }
    let r_max = input.bounding_radii.iter().cloned().fold(0.0, f64::max);
    let h_max = input.half_skins.iter().cloned().fold(0.0, f64::max);
    let grid = Grid::covering(input.positions, 2.0 * (r_max + h_max));
    let (start, members) = bin_particles(&grid, input.positions);
    // Only free particles search: a pair of two held particles is never
    // listed, so a held particle's pairs are all found from the free side.
    let per_particle: Vec<Vec<ElementPair>> = (0..n)
        .into_par_iter()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .map(|i| {
            if input.fixed[i] {
                Vec::new()
            } else {
                pairs_of_particle(i, input, &grid, &start, &members)
            }
        })
        .collect();
    let mut pairs = per_particle.concat();
    // A free particle lists its pairs with lower-numbered held particles
    // too, so the concatenation is not in order by the first particle.
    pairs.par_sort_unstable();
    pairs
}

fn pairs_of_particle(
    i: usize,
    input: &SearchInput<'_>,
    grid: &Grid,
    start: &[u32],
    members: &[u32],
) -> Vec<ElementPair> {
    let xi = input.positions[i];
    let c = grid.coordinates(&xi);
    let range = |k: usize| c[k].saturating_sub(1)..=(c[k] + 1).min(grid.dims[k] - 1);
    let mut out = Vec::new();
    for cz in range(2) {
        for cy in range(1) {
            for cx in range(0) {
                let cell = grid.index([cx, cy, cz]);
                for &j in &members[start[cell] as usize..start[cell + 1] as usize] {
                    let j = j as usize;
                    // Each pair once: two free particles from the lower
                    // one, a free and a held one from the free one.
                    if j > i || (j < i && input.fixed[j]) {
                        close_elements(i.min(j), i.max(j), input, &mut out);
                    }
                }
            }
        }
    }
    out.sort_unstable();
    out
}

/// Push the element pairs of particles i and j whose surfaces are closer
/// than their shares of the skin together, `h_i + h_j`. In 3D, element pairs whose lines (the segments extended
/// without end) are already farther apart than the limit are rejected
/// before the segment kernel: the line distance is a lower bound of the
/// segment distance, and [`lines_may_touch`] keeps a relative margin of
/// 1e-6, so the list is the same pair for pair.
fn close_elements(i: usize, j: usize, input: &SearchInput<'_>, out: &mut Vec<ElementPair>) {
    let skin = input.half_skins[i] + input.half_skins[j];
    let reach = input.bounding_radii[i] + input.bounding_radii[j] + skin;
    if (input.positions[j] - input.positions[i]).norm_squared() >= reach * reach {
        return;
    }
    let elements = |p: usize| input.element_offsets[p]..input.element_offsets[p + 1];
    for a in elements(i) {
        let [a0, a1] = &input.segments[a as usize];
        for b in elements(j) {
            let [b0, b1] = &input.segments[b as usize];
            let limit = input.radii[a as usize] + input.radii[b as usize] + skin;
            let setup = SegmentPairSetup::new(a0, a1, b0, b1);
            if !input.planar && !lines_may_touch_of(&setup, limit) {
                continue;
            }
            if closest_points_of(a0, b0, &setup).distance_squared < limit * limit {
                out.push(ElementPair {
                    element_a: a,
                    element_b: b,
                });
            }
        }
    }
}

/// Owner particle of each element, from the offsets.
fn owners(element_offsets: &[u32]) -> Vec<u32> {
    let mut owner = Vec::with_capacity(*element_offsets.last().unwrap_or(&0) as usize);
    for p in 0..element_offsets.len().saturating_sub(1) {
        for _ in element_offsets[p]..element_offsets[p + 1] {
            owner.push(p as u32);
        }
    }
    owner
}

fn pairs_by_particle(pairs: &[ElementPair], input: &SearchInput<'_>) -> (Vec<u32>, Vec<u32>) {
    let owner = owners(input.element_offsets);
    let n = input.positions.len();
    let mut offsets = vec![0u32; n + 1];
    for pair in pairs {
        offsets[owner[pair.element_a as usize] as usize + 1] += 1;
        offsets[owner[pair.element_b as usize] as usize + 1] += 1;
    }
    for p in 0..n {
        offsets[p + 1] += offsets[p];
    }
    let mut fill = offsets.clone();
    let mut index = vec![0u32; 2 * pairs.len()];
    assert!(
        pairs.len() < PARTICLE_I as usize,
        "too many candidate pairs"
    );
    for (k, pair) in pairs.iter().enumerate() {
        for (e, flag) in [(pair.element_a, PARTICLE_I), (pair.element_b, 0)] {
            let p = owner[e as usize] as usize;
            index[fill[p] as usize] = k as u32 | flag;
            fill[p] += 1;
        }
    }
    (offsets, index)
}

/// Elements whose surface lies closer to a wall than twice their
/// particle's share of the skin.
fn wall_candidates(input: &SearchInput<'_>) -> (Vec<WallCandidate>, Vec<u32>) {
    let n = input.positions.len();
    let mut candidates = Vec::new();
    let mut offsets = vec![0u32; n + 1];
    for p in 0..n {
        let skin = 2.0 * input.half_skins[p];
        if !input.fixed[p] {
            for e in input.element_offsets[p]..input.element_offsets[p + 1] {
                let [s0, s1] = &input.segments[e as usize];
                for (w, wall) in input.walls.iter().enumerate() {
                    if wall.clearance(s0, s1) - input.radii[e as usize] < skin {
                        candidates.push(WallCandidate {
                            element: e,
                            wall: w as u32,
                        });
                    }
                }
            }
        }
        offsets[p + 1] = candidates.len() as u32;
    }
    (candidates, offsets)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::segment::closest_points_segment_segment;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Stars of three crossing arms (half-length `h`, radius `r`) at random
    /// centres in a cube of edge `edge`, random orientations; every fifth
    /// one fixed. In the plane z = 0 (arms in the plane) when `planar`.
    struct Scene {
        positions: Vec<Vector3<f64>>,
        radii: Vec<f64>,
        bounding: Vec<f64>,
        offsets: Vec<u32>,
        segments: Vec<[Vector3<f64>; 2]>,
        fixed: Vec<bool>,
    }

    fn stars(n: usize, edge: f64, h: f64, r: f64, planar: bool, seed: u64) -> Scene {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let unit = |rng: &mut ChaCha8Rng| loop {
            let mut v = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            if planar {
                v.z = 0.0;
            }
            if let Some(u) = v.try_normalize(1e-3) {
                return u;
            }
        };
        let mut scene = Scene {
            positions: Vec::new(),
            radii: Vec::new(),
            bounding: Vec::new(),
            offsets: vec![0],
            segments: Vec::new(),
            fixed: Vec::new(),
        };
        for p in 0..n {
            let mut x = Vector3::from_fn(|_, _| rng.gen_range(0.0..edge));
            if planar {
                x.z = 0.0;
            }
            let arms = if planar { 2 } else { 3 };
            for _ in 0..arms {
                let u = unit(&mut rng);
                scene.segments.push([x - u * h, x + u * h]);
                scene.radii.push(r);
            }
            scene.offsets.push(scene.segments.len() as u32);
            scene.positions.push(x);
            scene.bounding.push(h + r);
            scene.fixed.push(p % 5 == 0);
        }
        scene
    }

    /// Every element pair of different particles, not both fixed, whose
    /// segments are closer than the two radii and the particles' shares of
    /// the skin `half`, by testing all of them.
    fn brute_force(scene: &Scene, half: &[f64]) -> Vec<ElementPair> {
        let n = scene.positions.len();
        let mut pairs = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                if scene.fixed[i] && scene.fixed[j] {
                    continue;
                }
                for a in scene.offsets[i]..scene.offsets[i + 1] {
                    for b in scene.offsets[j]..scene.offsets[j + 1] {
                        let ([a0, a1], [b0, b1]) =
                            (&scene.segments[a as usize], &scene.segments[b as usize]);
                        let limit =
                            scene.radii[a as usize] + scene.radii[b as usize] + half[i] + half[j];
                        let d2 = closest_points_segment_segment(a0, a1, b0, b1).distance_squared;
                        if d2 < limit * limit {
                            pairs.push(ElementPair {
                                element_a: a,
                                element_b: b,
                            });
                        }
                    }
                }
            }
        }
        pairs.sort_unstable();
        pairs
    }

    fn listed(scene: &Scene, half: &[f64], planar: bool) -> Vec<ElementPair> {
        let input = SearchInput {
            positions: &scene.positions,
            bounding_radii: &scene.bounding,
            element_offsets: &scene.offsets,
            segments: &scene.segments,
            radii: &scene.radii,
            fixed: &scene.fixed,
            half_skins: half,
            walls: &[],
            planar,
        };
        element_pairs(&input)
    }

    /// The cell search with the line-distance rejection lists exactly the
    /// pairs that testing every element pair finds, in 3D (where the
    /// rejection works) and in the plane (where it is skipped), for uniform
    /// skins of d/10 and d/4 and for shares of the skin that differ by
    /// particle (one in five with 2.5 mm, as a fast particle gets, which
    /// also widens the grid's cells). The scenes are dense enough that
    /// hundreds of pairs are listed and many more are rejected by their
    /// lines.
    #[test]
    fn element_pairs_are_exactly_those_within_the_skin() {
        let (h, r) = (0.0125, 0.0025);
        let n = 400;
        let mixed: Vec<f64> = (0..n)
            .map(|p| if p % 5 == 0 { 0.0025 } else { 0.00025 })
            .collect();
        for (planar, edge) in [(false, 0.12), (true, 0.25)] {
            for half in [vec![0.00025; n], vec![0.000625; n], mixed.clone()] {
                let scene = stars(n, edge, h, r, planar, 7);
                let expected = brute_force(&scene, &half);
                let got = listed(&scene, &half, planar);
                assert!(expected.len() > 300, "{} pairs", expected.len());
                let first_difference = got.iter().zip(&expected).position(|(g, e)| g != e);
                assert!(
                    got == expected,
                    "planar {planar}, shares {:?}..: {} pairs listed, {} within the limit, first difference at {first_difference:?}",
                    &half[..2],
                    got.len(),
                    expected.len()
                );
            }
        }
    }
}
