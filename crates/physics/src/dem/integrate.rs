//! Time integration of rigid clusters.
//!
//! Translation: velocity Verlet in kick–drift–kick form (Swope et al., J.
//! Chem. Phys. 76, 637, 1982), as in LIGGGHTS: half kick, drift, forces at
//! the new positions with the half-step velocities, half kick.
//!
//! Rotation: the angular momentum `L` in the world frame is the state; a half
//! kick adds `τ dt/2`; the torque-free drift is the symmetric splitting of
//! Dullweber, Leimkuhler and McLachlan (J. Chem. Phys. 107, 5840, 1997):
//! rotations about the principal axes 1, 2, 3, 2, 1 with steps dt/2, dt/2,
//! dt, dt/2, dt/2. It is second order, symplectic and time-reversible, keeps
//! the quaternion on the unit sphere up to round-off (renormalised every
//! step) and conserves `L` exactly when there is no torque. A general
//! body-frame inertia tensor is first diagonalised ([`PrincipalFrame`]).

use nalgebra::{Matrix3, Quaternion, SymmetricEigen, UnitQuaternion, Vector3};

/// Principal moments of inertia and the rotation from the principal frame
/// to the shape's body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrincipalFrame {
    /// Principal moments I_1, I_2, I_3 [kg m²].
    pub moments: Vector3<f64>,
    /// Maps principal-frame vectors into the body frame.
    pub body_from_principal: UnitQuaternion<f64>,
}

impl PrincipalFrame {
    /// Diagonalise a symmetric inertia tensor. A tensor that is already
    /// diagonal keeps its axes (identity rotation), so crosses keep their
    /// plane normal as axis 3.
    ///
    /// Moments equal to within [`ISOTROPY_TOLERANCE`] (a star's cubic
    /// symmetry makes its tensor isotropic; the quadrature leaves ~1e-10 of
    /// noise) are set to their mean, so [`drift_rotation`] can use the
    /// exact rotation of an isotropic body.
    pub fn of(inertia: &Matrix3<f64>) -> Self {
        let off = inertia[(0, 1)].abs() + inertia[(0, 2)].abs() + inertia[(1, 2)].abs();
        if off == 0.0 {
            return PrincipalFrame {
                moments: snap_isotropic(inertia.diagonal()),
                body_from_principal: UnitQuaternion::identity(),
            };
        }
        let eigen = SymmetricEigen::new(*inertia);
        let mut axes = eigen.eigenvectors;
        if axes.determinant() < 0.0 {
            axes.set_column(2, &(-axes.column(2)));
        }
        let rotation = nalgebra::Rotation3::from_matrix_unchecked(axes);
        PrincipalFrame {
            moments: snap_isotropic(eigen.eigenvalues),
            body_from_principal: UnitQuaternion::from_rotation_matrix(&rotation),
        }
    }
}

/// Relative spread of principal moments below which a body counts as
/// isotropic.
pub const ISOTROPY_TOLERANCE: f64 = 1e-8;

fn snap_isotropic(m: Vector3<f64>) -> Vector3<f64> {
    let (lo, hi) = (m.min(), m.max());
    if hi - lo <= ISOTROPY_TOLERANCE * hi {
        Vector3::repeat(m.mean())
    } else {
        m
    }
}

/// Orientation after a torque-free drift of `dt` [s] with world angular
/// momentum `l` [kg m²/s] and principal moments `moments`; `q` maps the
/// principal frame to the world. In planar mode only axis 3 (the world `z`
/// axis) turns, so the orientation stays a rotation about `z` exactly.
#[inline]
pub fn drift_rotation(
    q: &UnitQuaternion<f64>,
    l: &Vector3<f64>,
    moments: &Vector3<f64>,
    dt: f64,
    planar: bool,
) -> UnitQuaternion<f64> {
    if moments.x == moments.y && moments.y == moments.z {
        return isotropic_drift(q, l, moments.x, dt);
    }
    let mut q = *q.quaternion();
    let mut pi = UnitQuaternion::new_unchecked(q).inverse_transform_vector(l);
    if planar {
        rotate_about(&mut q, &mut pi, 2, moments[2], dt);
    } else {
        let h = 0.5 * dt;
        rotate_about(&mut q, &mut pi, 0, moments[0], h);
        rotate_about(&mut q, &mut pi, 1, moments[1], h);
        rotate_about(&mut q, &mut pi, 2, moments[2], dt);
        rotate_about(&mut q, &mut pi, 1, moments[1], h);
        rotate_about(&mut q, &mut pi, 0, moments[0], h);
    }
    UnitQuaternion::from_quaternion(q)
}

/// Exact torque-free drift of an isotropic body: ω = L/I is constant in
/// the world frame, so the body turns by `|L| dt / I` about `L`. (In planar
/// mode `L` lies along `z`, so this stays a rotation about `z`.)
#[inline]
fn isotropic_drift(
    q: &UnitQuaternion<f64>,
    l: &Vector3<f64>,
    moment: f64,
    dt: f64,
) -> UnitQuaternion<f64> {
    let angle = l.norm() * dt / moment;
    if angle == 0.0 {
        return *q;
    }
    let (s, c) = (0.5 * angle).sin_cos();
    let turn = Quaternion::from_parts(c, l * (s / l.norm()));
    UnitQuaternion::from_quaternion(turn * q.quaternion())
}

/// Turn the body by `h π_k / I_k` about principal axis `k`: the orientation
/// gains the rotation, the body-frame momentum `pi` turns the other way.
#[inline]
fn rotate_about(q: &mut Quaternion<f64>, pi: &mut Vector3<f64>, k: usize, moment: f64, h: f64) {
    let angle = h * pi[k] / moment;
    if angle == 0.0 {
        return;
    }
    let (s, c) = (0.5 * angle).sin_cos();
    let mut imag = Vector3::zeros();
    imag[k] = s;
    *q *= Quaternion::from_parts(c, imag);
    let (s, c) = angle.sin_cos();
    let (a, b) = ((k + 1) % 3, (k + 2) % 3);
    let (pa, pb) = (pi[a], pi[b]);
    pi[a] = c * pa + s * pb;
    pi[b] = -s * pa + c * pb;
}

/// World angular velocity `ω = R I⁻¹ Rᵀ L` [rad/s].
#[inline]
pub fn angular_velocity(
    q: &UnitQuaternion<f64>,
    l: &Vector3<f64>,
    moments: &Vector3<f64>,
) -> Vector3<f64> {
    let pi = q.inverse_transform_vector(l);
    q.transform_vector(&pi.component_div(moments))
}

/// World angular momentum `L = R I Rᵀ ω` [kg m²/s].
#[inline]
pub fn angular_momentum(
    q: &UnitQuaternion<f64>,
    omega: &Vector3<f64>,
    moments: &Vector3<f64>,
) -> Vector3<f64> {
    let w = q.inverse_transform_vector(omega);
    q.transform_vector(&w.component_mul(moments))
}

/// Rotational kinetic energy `½ Σ π_k² / I_k` [J].
#[inline]
pub fn rotational_energy(q: &UnitQuaternion<f64>, l: &Vector3<f64>, moments: &Vector3<f64>) -> f64 {
    let pi = q.inverse_transform_vector(l);
    0.5 * (pi.component_mul(&pi).component_div(moments)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_rotation_about_a_principal_axis_is_exact() {
        let moments = Vector3::new(1.0, 2.0, 3.0);
        let l = Vector3::new(0.0, 0.0, 3.0); // ω = 1 rad/s about z
        let mut q = UnitQuaternion::identity();
        for _ in 0..1000 {
            q = drift_rotation(&q, &l, &moments, 1e-3, false);
        }
        let expected = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0);
        assert!(q.angle_to(&expected) < 1e-12);
    }

    #[test]
    fn isotropic_drift_is_the_exact_rotation() {
        // ω = L/I = (0.3, −0.2, 0.9)/2 rad/s for 1 s in 1000 steps.
        let moments = Vector3::repeat(2.0);
        let l = Vector3::new(0.3, -0.2, 0.9);
        let start = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let mut q = start;
        for _ in 0..1000 {
            q = drift_rotation(&q, &l, &moments, 1e-3, false);
        }
        let expected = UnitQuaternion::from_scaled_axis(l / 2.0) * start;
        assert!(q.angle_to(&expected) < 1e-12);
    }

    #[test]
    fn principal_frame_diagonalises_a_rotated_tensor() {
        let r = UnitQuaternion::from_euler_angles(0.3, -0.7, 1.1);
        let d = Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 5.0));
        let m = r.to_rotation_matrix().matrix() * d * r.to_rotation_matrix().matrix().transpose();
        let frame = PrincipalFrame::of(&m);
        let back = frame.body_from_principal.to_rotation_matrix();
        let diag = back.matrix().transpose() * m * back.matrix();
        for i in 0..3 {
            for j in 0..3 {
                if i != j {
                    assert!(diag[(i, j)].abs() < 1e-12);
                }
            }
            assert!((diag[(i, i)] - frame.moments[i]).abs() < 1e-12);
        }
    }
}
