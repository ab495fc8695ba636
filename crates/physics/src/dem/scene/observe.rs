//! What can be read off a running simulation: energies, the
//! unbalanced-force ratio, wall forces and overlaps, contacts and element
//! segments.

use nalgebra::{UnitQuaternion, Vector3};

use super::super::integrate::rotational_energy;
use super::super::neighbors::vec_bytes;
use super::{ContactRecord, PairContact, Simulation, pair_geometry};

impl Simulation {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// Rotation from particle `p`'s shape body frame to the world.
    pub fn body_orientation(&self, p: usize) -> UnitQuaternion<f64> {
        self.bodies[p].orientation * self.properties[p].body_from_principal.inverse()
    }

    /// Translational plus rotational kinetic energy [J], summed in particle
    /// order.
    pub fn kinetic_energy(&self) -> f64 {
        self.bodies
            .iter()
            .zip(&self.properties)
            .filter(|(_, p)| !p.fixed)
            .map(|(b, p)| {
                0.5 * p.mass * b.velocity.norm_squared()
                    + rotational_energy(&b.orientation, &b.angular_momentum, &p.moments)
            })
            .sum()
    }

    /// Whether free particle `p` felt a contact force in the last force
    /// evaluation (its net force is not exactly its weight).
    pub fn in_contact(&self, p: usize) -> bool {
        let props = &self.properties[p];
        !props.fixed && self.bodies[p].force != self.settings.gravity * props.mass
    }

    /// Yade's unbalanced-force ratio [-]: the mean over free particles of
    /// the magnitude of the net force (contacts and gravity) over the mean
    /// magnitude of the contact forces (particle pairs and walls); `None`
    /// when no contact carries force. A packing at static equilibrium has
    /// ratio 0; Yade takes below 0.01 as static.
    pub fn unbalanced_force_ratio(&self) -> Option<f64> {
        let (mut net, mut free) = (0.0, 0usize);
        for (b, p) in self.bodies.iter().zip(&self.properties) {
            if !p.fixed {
                net += b.force.norm();
                free += 1;
            }
        }
        let (mut contact, mut contacts) = (0.0, 0usize);
        for k in self.open_pair_indices() {
            contact += self.pair_force[k][0].norm();
            contacts += 1;
        }
        for c in self.wall_contacts.iter().filter(|c| c.active) {
            contact += c.normal_force.abs();
            contacts += 1;
        }
        if free == 0 || contacts == 0 || contact <= 0.0 {
            return None;
        }
        Some((net / free as f64) / (contact / contacts as f64))
    }

    /// Gravitational potential energy `−Σ m g·x` [J].
    pub fn potential_energy(&self) -> f64 {
        let g = self.settings.gravity;
        self.bodies
            .iter()
            .zip(&self.properties)
            .filter(|(_, p)| !p.fixed)
            .map(|(b, p)| -p.mass * g.dot(&b.position))
            .sum()
    }

    /// Elastic energy stored in the normal springs, `Σ (k_n/4) δ_n²` [J].
    pub fn elastic_energy(&self) -> f64 {
        let k = 0.25 * self.settings.material.kn;
        let pairs: f64 = self
            .open_pair_indices()
            .map(|p| {
                let overlap = self.pair_detail[p].overlap;
                k * overlap * overlap
            })
            .sum();
        let walls: f64 = self
            .wall_contacts
            .iter()
            .filter(|c| c.active)
            .map(|c| k * c.overlap * c.overlap)
            .sum();
        pairs + walls
    }

    /// Largest overlap of any element with wall `wall`, over that
    /// element's diameter [-] (0 without contacts).
    pub fn largest_wall_overlap(&self, wall: usize) -> f64 {
        self.neighbors
            .wall_candidates
            .iter()
            .zip(&self.wall_contacts)
            .filter(|(cand, c)| c.active && cand.wall as usize == wall)
            .map(|(cand, c)| c.overlap / (2.0 * self.element_radii[cand.element as usize]))
            .fold(0.0, f64::max)
    }

    /// Force the particles exert on each wall [N], in wall order.
    pub fn wall_forces(&self) -> Vec<Vector3<f64>> {
        let mut out = vec![Vector3::zeros(); self.settings.walls.len()];
        for (cand, c) in self
            .neighbors
            .wall_candidates
            .iter()
            .zip(&self.wall_contacts)
        {
            if c.active {
                out[cand.wall as usize] -= c.normal * c.normal_force;
            }
        }
        out
    }

    /// Heap bytes the simulation holds, by kind of array (capacity ×
    /// element size; the shape templates, shared, are not counted): per
    /// particle, per element, per candidate pair, the neighbour list.
    pub fn heap_bytes(&self) -> [(&'static str, usize); 4] {
        let particles = vec_bytes(&self.bodies)
            + vec_bytes(&self.properties)
            + vec_bytes(&self.element_offsets)
            + vec_bytes(&self.bounding_radii)
            + vec_bytes(&self.segment_reach);
        let elements = vec_bytes(&self.element_owner)
            + vec_bytes(&self.elements_body)
            + vec_bytes(&self.element_radii)
            + vec_bytes(&self.segments)
            + vec_bytes(&self.point_elements)
            + vec_bytes(&self.wall_contacts);
        let pairs = vec_bytes(&self.pair_active)
            + vec_bytes(&self.pair_history)
            + vec_bytes(&self.pair_detail)
            + vec_bytes(&self.pair_damping)
            + vec_bytes(&self.pair_force);
        [
            ("particles", particles),
            ("elements", elements),
            ("pairs", pairs),
            ("neighbour_list", self.neighbors.heap_bytes()),
        ]
    }

    /// Number of candidate element pairs in the neighbour list (open or not).
    pub fn candidate_pair_count(&self) -> usize {
        self.neighbors.pairs.len()
    }

    /// Indices of the candidate pairs in contact, in canonical order.
    pub(super) fn open_pair_indices(&self) -> impl Iterator<Item = usize> + '_ {
        self.pair_active
            .iter()
            .enumerate()
            .filter(|(_, active)| **active)
            .map(|(k, _)| k)
    }

    /// The open contact of candidate pair `k`, with the normal recomputed
    /// from the segments (the same function and inputs as the force
    /// evaluation, so the same bits).
    pub(super) fn open_pair_contact(&self, k: usize) -> PairContact {
        let pair = self.neighbors.pairs[k];
        let (ea, eb) = (pair.element_a as usize, pair.element_b as usize);
        let point = self.pair_force[k][1];
        let detail = self.pair_detail[k];
        let normal = pair_geometry(
            &self.segments,
            &self.element_radii,
            &self.point_elements,
            self.settings.planar,
            ea,
            eb,
        )
        .map_or(Vector3::zeros(), |g| g.normal);
        PairContact {
            active: true,
            point,
            normal,
            overlap: detail.overlap,
            normal_force: detail.normal_force,
            tangential_force: detail.tangential_force,
            history: self.pair_history[k],
        }
    }

    /// Active element–element contacts in canonical order: particle i,
    /// its element, particle j, its element, the contact.
    pub fn pair_contacts_active(
        &self,
    ) -> impl Iterator<Item = (usize, usize, usize, usize, PairContact)> + '_ {
        self.open_pair_indices()
            .map(|k| (self.neighbors.pairs[k], self.open_pair_contact(k)))
            .map(|(pair, c)| {
                let (ea, eb) = (pair.element_a as usize, pair.element_b as usize);
                let (i, j) = (
                    self.element_owner[ea] as usize,
                    self.element_owner[eb] as usize,
                );
                (
                    i,
                    ea - self.element_offsets[i] as usize,
                    j,
                    eb - self.element_offsets[j] as usize,
                    c,
                )
            })
    }

    /// Every active contact, particle pairs first, then walls.
    pub fn contact_records(&self) -> Vec<ContactRecord> {
        let mut out: Vec<ContactRecord> = self
            .pair_contacts_active()
            .map(|(i, a, j, b, c)| ContactRecord {
                i,
                a,
                j: Some(j),
                b: Some(b),
                wall: None,
                point: c.point.into(),
                normal: c.normal.into(),
                normal_force: c.normal_force,
                tangential_force: c.tangential_force.into(),
                overlap: c.overlap,
            })
            .collect();
        for (cand, c) in self
            .neighbors
            .wall_candidates
            .iter()
            .zip(&self.wall_contacts)
        {
            if c.active {
                let e = cand.element as usize;
                let i = self.element_owner[e] as usize;
                out.push(ContactRecord {
                    i,
                    a: e - self.element_offsets[i] as usize,
                    j: None,
                    b: None,
                    wall: Some(cand.wall as usize),
                    point: c.point.into(),
                    normal: c.normal.into(),
                    normal_force: c.normal_force,
                    tangential_force: [0.0; 3],
                    overlap: c.overlap,
                });
            }
        }
        out
    }

    /// World-frame segments of particle `p`'s elements with their radii.
    pub fn particle_elements(
        &self,
        p: usize,
    ) -> impl Iterator<Item = ([Vector3<f64>; 2], f64)> + '_ {
        (self.element_offsets[p]..self.element_offsets[p + 1])
            .map(|e| (self.segments[e as usize], self.element_radii[e as usize]))
    }
}
