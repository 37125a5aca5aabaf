//! DSO's motion hypotheses: the initial poses a tracking call tries, in order.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::geometry::{renormalized, scale_pose};

/// Rotation perturbation of the last-resort hypotheses, radians (DSO: 0.02).
pub const ROTATION_PERTURBATION: f64 = 0.02;

/// DSO's motion hypotheses for a new frame, in the order they are tried.
///
/// `last_from_reference` is the previous frame's pose relative to the reference keyframe and
/// `last_from_previous` the motion between the two previous frames. Returned poses are
/// `target_from_reference`: constant velocity, double motion, half motion, zero motion
/// (target = last frame), zero motion relative to the keyframe, then the 26 rotations by
/// ±[`ROTATION_PERTURBATION`] around each axis combination applied to constant velocity.
#[must_use]
pub fn motion_hypotheses(
    last_from_reference: &Isometry3<f64>,
    last_from_previous: &Isometry3<f64>,
) -> Vec<Isometry3<f64>> {
    let constant = renormalized(last_from_previous * last_from_reference);
    let mut out = vec![
        constant,
        renormalized(last_from_previous * last_from_previous * last_from_reference),
        renormalized(scale_pose(last_from_previous, 0.5) * last_from_reference),
        renormalized(*last_from_reference),
        Isometry3::identity(),
    ];
    for i in -1i32..=1 {
        for j in -1i32..=1 {
            for k in -1i32..=1 {
                if i == 0 && j == 0 && k == 0 {
                    continue;
                }
                let omega =
                    Vector3::new(f64::from(i), f64::from(j), f64::from(k)) * ROTATION_PERTURBATION;
                let rotation = Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_scaled_axis(omega),
                );
                out.push(renormalized(rotation * constant));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{exp_se3, log_se3, pose_difference};
    use nalgebra::Vector6;

    #[test]
    fn hypotheses_are_ordered_and_complete() {
        let last = exp_se3(&Vector6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0));
        let motion = exp_se3(&Vector6::new(0.02, 0.0, 0.0, 0.0, 0.01, 0.0));
        let h = motion_hypotheses(&last, &motion);
        assert_eq!(h.len(), 5 + 26);
        let (dt, dr) = pose_difference(&h[0], &(motion * last));
        assert!(dt < 1e-12 && dr < 1e-12);
        assert!((log_se3(&(h[2] * last.inverse())) - log_se3(&motion) * 0.5).norm() < 1e-12);
        assert_eq!(h[4], Isometry3::identity());
    }
}
