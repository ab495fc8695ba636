//! Particle stress tensors (Conzelmann et al., PRE 2020, Eq. 8; docs/spec.md §6).
//!
//! `σ_p = (1/V_p) Σ_c F_c ⊗ r_c`, component `σ_ab = (1/V_p) Σ_c F_a r_b`
//! [Pa], over all contacts `c` of particle `p`, wall contacts included,
//! where `F_c` is the total contact force *on p* (normal plus tangential)
//! [N], `r_c` the vector from p's centre of mass to the contact point [m],
//! and `V_p` the particle's union volume [m³]. With this sign convention a
//! particle squeezed by its neighbours has *negative* normal stresses
//! (tension positive). The principal stresses are the eigenvalues of the
//! symmetric part, and the first invariant `I_1 = tr σ` (which the
//! antisymmetric part does not change).

use nalgebra::{Matrix3, Vector3};

use crate::dem::packing::Packing;

/// Stress tensor of every particle [Pa], in particle order (Eq. 8).
///
/// For a particle–particle contact the force on `j` is
/// `normal_force · normal + tangential_force` and the force on `i` its
/// opposite; for a wall contact the force on `i` is
/// `normal_force · normal` (walls are frictionless; the record's normal
/// points from the wall into the domain). Contacts with an out-of-range
/// particle index or non-finite numbers are skipped, and a particle whose
/// volume is not positive and finite gets the zero tensor, so no entry is
/// ever NaN.
pub fn particle_stress(packing: &Packing) -> Vec<Matrix3<f64>> {
    let n = packing.particles.len();
    let mut sums = vec![Matrix3::<f64>::zeros(); n];
    let mut add = |p: usize, force: Vector3<f64>, point: Vector3<f64>| {
        // Indices were checked against `n` by the caller loop.
        if let Some(part) = packing.particles.get(p) {
            let r = point - Vector3::from(part.position);
            let term = force * r.transpose();
            if term.iter().all(|v| v.is_finite()) {
                sums[p] += term;
            }
        }
    };
    for c in &packing.contacts {
        if c.i >= n || c.j.is_some_and(|j| j >= n) {
            continue;
        }
        let normal = Vector3::from(c.normal);
        let point = Vector3::from(c.point);
        match c.j {
            Some(j) => {
                let on_j = normal * c.normal_force + Vector3::from(c.tangential_force);
                add(j, on_j, point);
                add(c.i, -on_j, point);
            }
            None => add(c.i, normal * c.normal_force, point),
        }
    }
    sums.into_iter()
        .zip(&packing.particles)
        .map(|(s, p)| {
            if p.volume.is_finite() && p.volume > 0.0 {
                let sigma = s / p.volume;
                if sigma.iter().all(|v| v.is_finite()) {
                    return sigma;
                }
            }
            Matrix3::zeros()
        })
        .collect()
}

/// Principal stresses [Pa]: eigenvalues of the symmetric part
/// `(σ + σᵀ)/2`, ascending (most compressive first).
pub fn principal_stresses(sigma: &Matrix3<f64>) -> [f64; 3] {
    let sym = (sigma + sigma.transpose()) * 0.5;
    let mut ev: Vec<f64> = sym.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    [ev[0], ev[1], ev[2]]
}

/// First stress invariant `I_1 = tr σ` [Pa] (the sum of the principal
/// stresses).
pub fn first_invariant(sigma: &Matrix3<f64>) -> f64 {
    sigma.trace()
}

/// First invariant `I_1` of every particle's stress (Eq. 8) [Pa], in
/// particle order.
pub fn first_invariants(packing: &Packing) -> Vec<f64> {
    particle_stress(packing)
        .iter()
        .map(first_invariant)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::forces::normalise_by_mean;
    use super::*;
    use crate::analysis::test_support::{particle, particle_contact, wall_contact};

    /// One particle at the origin (V = 2e-6 m³) squeezed along y: contact
    /// at `(0, r, 0)` with force `(0, −F, 0)` on it, contact at `(0, −r, 0)`
    /// with force `(0, +F, 0)`. Eq. 8: `σ_yy = [(−F)(r) + (F)(−r)]/V =
    /// −2 F r / V`; every other entry has a zero factor. With F = 3 N,
    /// r = 0.01 m: σ_yy = −0.06/2e-6 = −3e4 Pa.
    #[test]
    fn squeezed_particle() {
        let (f, r, v) = (3.0, 0.01, 2e-6);
        let mut packing = crate::analysis::test_support::packing(vec![
            particle([0.0; 3], v),
            particle([0.0, 2.0 * r, 0.0], v),
        ]);
        // Top: particle–particle contact, normal from 0 (i) to 1 (j) = +y;
        // the force on j is +F ŷ, so on i it is −F ŷ.
        packing
            .contacts
            .push(particle_contact(0, 1, [0.0, r, 0.0], [0.0, 1.0, 0.0], f));
        // Bottom: wall contact, normal from the wall into the domain = +y.
        packing
            .contacts
            .push(wall_contact(0, 0, [0.0, -r, 0.0], [0.0, 1.0, 0.0], f));
        let s = particle_stress(&packing);
        let expected = -2.0 * f * r / v;
        assert!((s[0][(1, 1)] - expected).abs() < 1e-9 * expected.abs());
        for a in 0..3 {
            for b in 0..3 {
                if (a, b) != (1, 1) {
                    assert_eq!(s[0][(a, b)], 0.0, "σ[{a}][{b}]");
                }
            }
        }
        let p = principal_stresses(&s[0]);
        assert!((p[0] - expected).abs() < 1e-9 * expected.abs());
        assert!(p[1].abs() < 1e-9 && p[2].abs() < 1e-9);
        assert!((first_invariant(&s[0]) - expected).abs() < 1e-9 * expected.abs());
        // Particle 1 gets +F ŷ at r = (0, −r, 0) from its centre:
        // σ_yy = F (−r) / V, half the squeeze.
        assert!((s[1][(1, 1)] - (-f * r / v)).abs() < 1e-9 * f * r / v);
    }

    /// Tangential forces enter with the force on each particle: a force
    /// `+T x̂` on j at `(0, r, 0)` from i's centre gives i `σ_xy = −T r / V`
    /// and, j being at `(0, 2r, 0)`, j `σ_xy = T (−r) / V`.
    #[test]
    fn tangential_force_enters_off_diagonal() {
        let (t, r, v) = (2.0, 0.01, 1e-6);
        let mut packing = crate::analysis::test_support::packing(vec![
            particle([0.0; 3], v),
            particle([0.0, 2.0 * r, 0.0], v),
        ]);
        let mut c = particle_contact(0, 1, [0.0, r, 0.0], [0.0, 1.0, 0.0], 0.0);
        c.tangential_force = [t, 0.0, 0.0];
        packing.contacts.push(c);
        let s = particle_stress(&packing);
        assert!((s[0][(0, 1)] + t * r / v).abs() < 1e-6);
        assert!((s[1][(0, 1)] + t * r / v).abs() < 1e-6);
        assert_eq!(s[0][(1, 0)], 0.0);
        // The trace ignores the shear.
        assert_eq!(first_invariant(&s[0]), 0.0);
    }

    /// ⟨i⟩ = 1 by construction of `i = I_1/⟨I_1⟩`: three particles in a
    /// column under different squeezes.
    #[test]
    fn normalised_invariant_has_unit_mean() {
        let v = 1e-6;
        let mut packing = crate::analysis::test_support::packing(vec![
            particle([0.0, 0.0, 0.0], v),
            particle([0.0, 0.02, 0.0], v),
            particle([0.0, 0.04, 0.0], v),
        ]);
        packing.contacts.push(particle_contact(
            0,
            1,
            [0.0, 0.01, 0.0],
            [0.0, 1.0, 0.0],
            5.0,
        ));
        packing.contacts.push(particle_contact(
            1,
            2,
            [0.0, 0.03, 0.0],
            [0.0, 1.0, 0.0],
            2.0,
        ));
        packing
            .contacts
            .push(wall_contact(0, 0, [0.0, -0.01, 0.0], [0.0, 1.0, 0.0], 5.0));
        let i1: Vec<f64> = particle_stress(&packing)
            .iter()
            .map(first_invariant)
            .collect();
        assert!(i1.iter().all(|v| *v < 0.0));
        let i = normalise_by_mean(&i1).unwrap();
        let mean = i.iter().sum::<f64>() / 3.0;
        assert!((mean - 1.0).abs() < 1e-12);
        // I1 ∝ −(5+5), −(5+2), −2 → i = 10/19·3, 7/19·3, 2/19·3.
        assert!((i[0] - 30.0 / 19.0).abs() < 1e-12);
        assert!((i[2] - 6.0 / 19.0).abs() < 1e-12);
    }

    #[test]
    fn degenerate_stress_inputs() {
        let empty = crate::analysis::test_support::packing(vec![]);
        assert!(particle_stress(&empty).is_empty());
        // Zero volume, out-of-range contact index, NaN force: zeros, no NaN.
        let mut p = crate::analysis::test_support::packing(vec![particle([0.0; 3], 0.0)]);
        p.contacts.push(particle_contact(
            0,
            7,
            [0.0, 0.01, 0.0],
            [0.0, 1.0, 0.0],
            1.0,
        ));
        p.contacts.push(wall_contact(
            0,
            0,
            [0.0, -0.01, 0.0],
            [0.0, 1.0, 0.0],
            f64::NAN,
        ));
        let s = particle_stress(&p);
        assert_eq!(s[0], Matrix3::zeros());
        // Normalising all-zero invariants fails with a reason.
        assert!(normalise_by_mean(&[0.0]).is_err());
    }
}
