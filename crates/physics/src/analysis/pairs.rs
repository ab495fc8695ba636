//! Contacts per particle pair (docs/physics.md, "Contacts per particle
//! pair").
//!
//! Two clusters often touch with several arm pairs at once (an arm lying
//! across two arms, two stars interlocked). The DEM treats each arm pair
//! as its own contact (paper Sec. II C: "the contact between two cluster
//! particles can be treated as a contact between individual
//! spherocylinders"), and so does the paper's P(f). Physically the two
//! particles exchange one force, so the element contacts of a pair are
//! also aggregated here:
//!
//! `F_pair = Σ_e F_n,e n_e` (the vector sum of the element normal forces,
//! each along its own unit normal, oriented from the lower to the higher
//! particle index), and the pair's normal force is its magnitude
//! `f_pair = |F_pair|`, which is the component of `F_pair` along the
//! force-weighted mean normal `n̄ = F_pair / |F_pair|`. For element
//! contacts with one common normal (an arm tip on an arm) it is the sum of
//! their normal forces; where the normals differ (interlocked arms pushing
//! in different directions) the parts that cancel do not count, as they
//! carry no net force between the two bodies. Tangential (friction) forces
//! are left out, as in the element-level P(f), which is a distribution of
//! normal forces. Only element contacts with `F_n > 0` take part.

use crate::dem::scene::ContactRecord;

/// The aggregated normal force of one touching particle pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairForce {
    /// Particle indices, `i < j`.
    pub i: usize,
    pub j: usize,
    /// Element contacts with `F_n > 0` between the two.
    pub elements: usize,
    /// `|Σ_e F_n,e n_e|` [N].
    pub normal_force: f64,
}

/// The particle pairs of the force-carrying particle–particle element
/// contacts (`F_n > 0`, finite), in order of `(i, j)`. Wall contacts and
/// records with non-finite numbers are skipped; a pair whose normal forces
/// cancel exactly has `normal_force = 0`.
pub fn pair_forces(contacts: &[ContactRecord]) -> Vec<PairForce> {
    let mut items: Vec<(usize, usize, [f64; 3])> = contacts
        .iter()
        .filter_map(|c| {
            let j = c.j?;
            let ok = c.normal_force > 0.0
                && c.normal_force.is_finite()
                && c.normal.iter().all(|x| x.is_finite());
            if !ok || j == c.i {
                return None;
            }
            // The record's normal belongs to the order (i, j): flip it when
            // the pair is stored the other way round.
            let sign = if c.i < j { 1.0 } else { -1.0 };
            let f = c.normal.map(|x| sign * c.normal_force * x);
            Some((c.i.min(j), c.i.max(j), f))
        })
        .collect();
    items.sort_by_key(|&(i, j, _)| (i, j));
    let mut out: Vec<(usize, usize, usize, [f64; 3])> = Vec::new();
    for (i, j, f) in items {
        match out.last_mut() {
            Some(last) if last.0 == i && last.1 == j => {
                last.2 += 1;
                for (acc, x) in last.3.iter_mut().zip(f) {
                    *acc += x;
                }
            }
            _ => out.push((i, j, 1, f)),
        }
    }
    out.into_iter()
        .map(|(i, j, elements, f)| PairForce {
            i,
            j,
            elements,
            normal_force: f.iter().map(|x| x * x).sum::<f64>().sqrt(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::test_support::{particle_contact, wall_contact};

    fn contact(i: usize, j: usize, normal: [f64; 3], force: f64) -> ContactRecord {
        particle_contact(i, j, [0.0; 3], normal, force)
    }

    /// An arm lying across two arms of another particle: two element
    /// contacts with the same normal; the pair's force is their sum.
    #[test]
    fn two_arms_under_one_arm_add_up() {
        let up = [0.0, 1.0, 0.0];
        let pairs = pair_forces(&[contact(0, 1, up, 2.0), contact(0, 1, up, 3.0)]);
        assert_eq!(pairs.len(), 1);
        assert_eq!((pairs[0].i, pairs[0].j, pairs[0].elements), (0, 1, 2));
        assert!((pairs[0].normal_force - 5.0).abs() < 1e-12);
    }

    /// A star resting on a star with three arm contacts whose normals lean
    /// ±45° in x and one vertical: `F = (3 cos45 − 3 cos45, 3 sin45 + 3
    /// sin45 + 1, 0)`, `|F| = 6/√2 + 1 = 5.2426…`; the record stored as
    /// (1, 0) has its normal flipped back. A wall contact and a pair with
    /// F_n = 0 do not count.
    #[test]
    fn a_star_on_a_star_is_one_pair_with_the_net_normal_force() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let pairs = pair_forces(&[
            contact(0, 1, [s, s, 0.0], 3.0),
            contact(1, 0, [s, -s, 0.0], 3.0),
            contact(0, 1, [0.0, 1.0, 0.0], 1.0),
            contact(2, 3, [0.0, 1.0, 0.0], 0.0),
            wall_contact(0, 0, [0.0; 3], [0.0, 1.0, 0.0], 7.0),
        ]);
        assert_eq!(pairs.len(), 1);
        assert_eq!(pairs[0].elements, 3);
        assert!((pairs[0].normal_force - (6.0 * s + 1.0)).abs() < 1e-12);
    }

    /// Two arms pushing in opposite directions cancel: the pair carries
    /// no net normal force (`f_pair = 0`), though each element does.
    #[test]
    fn opposite_normals_cancel() {
        let pairs = pair_forces(&[
            contact(4, 7, [1.0, 0.0, 0.0], 2.0),
            contact(4, 7, [-1.0, 0.0, 0.0], 2.0),
            contact(4, 5, [0.0, 0.0, 1.0], 1.5),
        ]);
        assert_eq!(pairs.len(), 2);
        assert_eq!((pairs[0].j, pairs[0].elements), (5, 1));
        assert!((pairs[0].normal_force - 1.5).abs() < 1e-12);
        assert_eq!((pairs[1].j, pairs[1].elements), (7, 2));
        assert!(pairs[1].normal_force.abs() < 1e-12);
    }
}
