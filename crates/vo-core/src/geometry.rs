//! SE(3) helpers on nalgebra: exponential and logarithm maps, skew matrices, and the
//! derivative of a pinhole projection with respect to a pose perturbation.
//!
//! # Conventions
//! - A tangent vector is `ξ = [ρ; ω]` (**translation first, then rotation**), a `Vector6<f64>`.
//! - Perturbations are applied on the **left**: `T ← exp(δ) · T`. For `p' = T · p`, the
//!   derivative of `exp(δ) · p'` at `δ = 0` is `[I₃ | −[p']×]`.
//! - `exp` maps `[ρ; ω]` to `(R, t) = (exp([ω]×), V(ω) ρ)` with `V` the left Jacobian of SO(3);
//!   [`log_se3`] inverts it for rotation angles below π.

use nalgebra::{Isometry3, Matrix3, SMatrix, Translation3, UnitQuaternion, Vector3, Vector6};

/// Rotation angle (radians) below which the series expansions replace the closed forms.
const SMALL_ANGLE: f64 = 1e-6;

/// The skew-symmetric matrix `[v]×`, so that `[v]× w = v × w`.
#[must_use]
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The left Jacobian `V(ω)` of SO(3): `t = V(ω) ρ` in the SE(3) exponential.
#[must_use]
pub fn so3_left_jacobian(omega: &Vector3<f64>) -> Matrix3<f64> {
    let theta = omega.norm();
    let w = skew(omega);
    if theta < SMALL_ANGLE {
        return Matrix3::identity() + w * 0.5 + w * w / 6.0;
    }
    let t2 = theta * theta;
    Matrix3::identity()
        + w * ((1.0 - theta.cos()) / t2)
        + w * w * ((theta - theta.sin()) / (t2 * theta))
}

/// The inverse of [`so3_left_jacobian`].
#[must_use]
pub fn so3_left_jacobian_inverse(omega: &Vector3<f64>) -> Matrix3<f64> {
    let theta = omega.norm();
    let w = skew(omega);
    if theta < SMALL_ANGLE {
        return Matrix3::identity() - w * 0.5 + w * w / 12.0;
    }
    let half = 0.5 * theta;
    let coefficient = (1.0 - half * half.cos() / half.sin()) / (theta * theta);
    Matrix3::identity() - w * 0.5 + w * w * coefficient
}

/// The SE(3) exponential of `ξ = [ρ; ω]`.
#[must_use]
pub fn exp_se3(xi: &Vector6<f64>) -> Isometry3<f64> {
    let rho = xi.fixed_rows::<3>(0).into_owned();
    let omega = xi.fixed_rows::<3>(3).into_owned();
    let rotation = UnitQuaternion::from_scaled_axis(omega);
    let translation = so3_left_jacobian(&omega) * rho;
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

/// `pose` with its rotation quaternion scaled back to unit norm.
///
/// nalgebra's `UnitQuaternion` products and inverses do not renormalise, and the inverse is
/// the conjugate, so a norm error `ε` survives `q · q⁻¹` as `2ε`. A pose fed back through a
/// motion model (`motion = T_k · T_{k−1}⁻¹`, next guess `motion · T_k`) multiplies its error by
/// about 2.4 per frame: measured on a 640×480 render, `det R` of the output poses fell to 0.99
/// by frame 53 and 0.61 by frame 59, which read as a 25 % scale loss and then a collapse.
/// Every pose that is composed and kept goes through this.
#[must_use]
pub fn renormalized(mut pose: Isometry3<f64>) -> Isometry3<f64> {
    pose.rotation.renormalize();
    pose
}

/// The SE(3) logarithm `[ρ; ω]` of `pose` (rotation angle in `[0, π]`).
#[must_use]
pub fn log_se3(pose: &Isometry3<f64>) -> Vector6<f64> {
    let omega = pose.rotation.scaled_axis();
    let rho = so3_left_jacobian_inverse(&omega) * pose.translation.vector;
    Vector6::new(rho.x, rho.y, rho.z, omega.x, omega.y, omega.z)
}

/// `pose` raised to a real power through the tangent space: `exp(s · log(pose))`.
///
/// Used for the "half motion" and "double motion" hypotheses of the tracker.
#[must_use]
pub fn scale_pose(pose: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    exp_se3(&(log_se3(pose) * s))
}

/// Derivative of the pixel `(u, v)` of `point_in_target = (x'/ρ', y'/ρ', 1/ρ')` with respect to
/// a left perturbation `[ρ; ω]` of `target_from_reference`.
///
/// Arguments are the normalised coordinates `(x', y')` and the inverse depth `ρ'` of the point
/// in the target camera and the focal lengths of the level; rows are `u` and `v`.
#[must_use]
#[inline]
pub fn projection_jacobian(
    x: f64,
    y: f64,
    inverse_depth: f64,
    fx: f64,
    fy: f64,
) -> SMatrix<f64, 2, 6> {
    SMatrix::<f64, 2, 6>::new(
        fx * inverse_depth,
        0.0,
        -fx * inverse_depth * x,
        -fx * x * y,
        fx * (1.0 + x * x),
        -fx * y,
        0.0,
        fy * inverse_depth,
        -fy * inverse_depth * y,
        -fy * (1.0 + y * y),
        fy * x * y,
        fy * x,
    )
}

/// Translation distance (same unit as the poses) and rotation angle (radians) of
/// `estimate⁻¹ · truth`: the two error measures of the tracking tests.
#[must_use]
pub fn pose_difference(estimate: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    let delta = estimate.inverse() * truth;
    (delta.translation.vector.norm(), delta.rotation.angle())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn arb_tangent(max_angle: f64) -> impl Strategy<Value = Vector6<f64>> {
        (
            prop::array::uniform3(-2.0f64..2.0),
            prop::array::uniform3(-1.0f64..1.0),
            0.0f64..max_angle,
        )
            .prop_map(|(rho, axis, angle)| {
                let a = Vector3::from(axis);
                let omega = if a.norm() > 1e-3 {
                    a.normalize() * angle
                } else {
                    Vector3::zeros()
                };
                Vector6::new(rho[0], rho[1], rho[2], omega.x, omega.y, omega.z)
            })
    }

    proptest! {
        #[test]
        fn log_inverts_exp(xi in arb_tangent(3.0)) {
            let back = log_se3(&exp_se3(&xi));
            prop_assert!((back - xi).norm() < 1e-9, "{xi:?} -> {back:?}");
        }

        #[test]
        fn exp_inverts_log(xi in arb_tangent(3.1)) {
            let pose = exp_se3(&xi);
            let again = exp_se3(&log_se3(&pose));
            let (dt, dr) = pose_difference(&again, &pose);
            prop_assert!(dt < 1e-9 && dr < 1e-9);
        }

        #[test]
        fn tiny_angles_round_trip(xi in arb_tangent(1e-7)) {
            let back = log_se3(&exp_se3(&xi));
            prop_assert!((back - xi).norm() < 1e-12);
        }

        #[test]
        fn jacobians_invert(xi in arb_tangent(3.0)) {
            let omega = xi.fixed_rows::<3>(3).into_owned();
            let product = so3_left_jacobian(&omega) * so3_left_jacobian_inverse(&omega);
            prop_assert!((product - Matrix3::identity()).norm() < 1e-9);
        }

        #[test]
        fn projection_jacobian_matches_finite_differences(
            p in prop::array::uniform3(-1.0f64..1.0),
            xi in arb_tangent(0.5),
        ) {
            let point_in_reference = Vector3::new(p[0], p[1], 2.0 + p[2]);
            let target_from_reference = exp_se3(&(xi * 0.2));
            let (fx, fy) = (400.0, 380.0);
            let pixel = |t: &Isometry3<f64>| {
                let q = t * nalgebra::Point3::from(point_in_reference);
                nalgebra::Vector2::new(fx * q.x / q.z, fy * q.y / q.z)
            };
            let q = target_from_reference * nalgebra::Point3::from(point_in_reference);
            let j = projection_jacobian(q.x / q.z, q.y / q.z, 1.0 / q.z, fx, fy);
            let h = 1e-6;
            for k in 0..6 {
                let mut d = Vector6::zeros();
                d[k] = h;
                let fd = (pixel(&(exp_se3(&d) * target_from_reference))
                    - pixel(&(exp_se3(&-d) * target_from_reference))) / (2.0 * h);
                prop_assert!((fd - j.column(k)).norm() < 1e-4 * (1.0 + fd.norm()), "column {k}: {fd:?} vs {:?}", j.column(k));
            }
        }
    }

    #[test]
    fn renormalized_restores_a_unit_rotation() {
        let truth = exp_se3(&Vector6::new(0.1, 0.2, 0.3, 0.3, -0.2, 0.1));
        // A drifted quaternion, as repeated products leave one.
        let mut drifted = truth;
        drifted.rotation = UnitQuaternion::new_unchecked(truth.rotation.into_inner() * 1.01);
        assert!(
            (drifted
                .to_homogeneous()
                .fixed_view::<3, 3>(0, 0)
                .determinant()
                - 1.0)
                .abs()
                > 0.05
        );
        let fixed = renormalized(drifted);
        assert!((fixed.rotation.into_inner().norm() - 1.0).abs() < 1e-15);
        assert_relative_eq!(
            fixed.to_homogeneous(),
            truth.to_homogeneous(),
            epsilon = 1e-14
        );
    }

    #[test]
    fn exp_of_pure_translation_and_rotation() {
        let t = exp_se3(&Vector6::new(1.0, 2.0, 3.0, 0.0, 0.0, 0.0));
        assert_relative_eq!(
            t.translation.vector,
            Vector3::new(1.0, 2.0, 3.0),
            epsilon = 1e-12
        );
        let r = exp_se3(&Vector6::new(
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
        ));
        let x = r * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert_relative_eq!(x.coords, Vector3::new(0.0, 1.0, 0.0), epsilon = 1e-12);
        let half = scale_pose(&exp_se3(&Vector6::new(0.2, 0.0, 0.0, 0.0, 0.1, 0.0)), 2.0);
        assert_relative_eq!(
            log_se3(&half),
            Vector6::new(0.4, 0.0, 0.0, 0.0, 0.2, 0.0),
            epsilon = 1e-12
        );
    }
}
