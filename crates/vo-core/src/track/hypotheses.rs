//! DSO's motion hypotheses: the initial poses a tracking call tries, in order.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::geometry::{renormalized, scale_pose};

/// Rotation perturbation of the last-resort hypotheses, radians (DSO: 0.02).
pub const ROTATION_PERTURBATION: f64 = 0.02;

/// Number of [`motion_hypotheses`]: 5 motions and 26 rotations.
pub const MOTION_HYPOTHESES: usize = 5 + 26;

/// DSO's motion hypotheses for a new frame, in the order they are tried.
///
/// `last_from_reference` is the previous frame's pose relative to the reference keyframe and
/// `last_from_previous` the motion between the two previous frames. Returned poses are
/// `target_from_reference`: constant velocity, double motion, half motion, zero motion
/// (target = last frame), zero motion relative to the keyframe, then the 26 rotations by
/// ±[`ROTATION_PERTURBATION`] around each axis combination applied to constant velocity.
/// An array, not a `Vec`: every tracked frame makes one.
#[must_use]
pub fn motion_hypotheses(
    last_from_reference: &Isometry3<f64>,
    last_from_previous: &Isometry3<f64>,
) -> [Isometry3<f64>; MOTION_HYPOTHESES] {
    let constant = renormalized(last_from_previous * last_from_reference);
    let mut out = [Isometry3::identity(); MOTION_HYPOTHESES];
    out[0] = constant;
    out[1] = renormalized(last_from_previous * last_from_previous * last_from_reference);
    out[2] = renormalized(scale_pose(last_from_previous, 0.5) * last_from_reference);
    out[3] = renormalized(*last_from_reference);
    // out[4]: zero motion relative to the keyframe, the identity.
    let mut next = 5;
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
                out[next] = renormalized(rotation * constant);
                next += 1;
            }
        }
    }
    out
}

/// Scales of the gap tried by [`gap_hypotheses`] after the plain extrapolation, in order.
pub const GAP_SCALES: [f64; 4] = [0.85, 1.15, 0.7, 1.3];

/// Hypotheses for a frame `gap` frames after the last tracked one (recovery after a loss).
///
/// `last_from_reference` is the last tracked frame's pose relative to the reference keyframe
/// and `per_frame` its motion per frame. Constant velocity over the gap (with DSO's set around
/// it, [`motion_hypotheses`]) comes first; then, since a velocity error grows with the gap
/// (10 % over 20 frames of 3.4 cm is 7 cm, outside the tracker's basin), the same
/// extrapolation with the gap scaled by each of [`GAP_SCALES`], with the 26 rotations around
/// each.
#[must_use]
pub fn gap_hypotheses(
    last_from_reference: &Isometry3<f64>,
    per_frame: &Isometry3<f64>,
    gap: f64,
) -> Vec<Isometry3<f64>> {
    let mut out = motion_hypotheses(
        last_from_reference,
        &renormalized(scale_pose(per_frame, gap)),
    )
    .to_vec();
    for s in GAP_SCALES {
        let motion = renormalized(scale_pose(per_frame, gap * s));
        let more = motion_hypotheses(last_from_reference, &motion);
        // Keep constant velocity and its rotations; the double, half and zero motions of the
        // scaled set repeat what the first set covers.
        out.push(more[0]);
        out.extend_from_slice(&more[5..]);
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

    #[test]
    fn gap_hypotheses_start_with_the_plain_extrapolation_then_scale_the_gap() {
        let last = exp_se3(&Vector6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0));
        let per_frame = exp_se3(&Vector6::new(0.02, 0.0, 0.0, 0.0, 0.01, 0.0));
        let h = gap_hypotheses(&last, &per_frame, 20.0);
        assert_eq!(h.len(), 31 + GAP_SCALES.len() * 27);
        let plain = motion_hypotheses(&last, &scale_pose(&per_frame, 20.0));
        assert_eq!(h[..31], plain[..]);
        for (k, s) in GAP_SCALES.iter().enumerate() {
            let want = scale_pose(&per_frame, 20.0 * s) * last;
            let (dt, dr) = pose_difference(&h[31 + 27 * k], &want);
            assert!(dt < 1e-9 && dr < 1e-9, "scale {s}: {dt} {dr}");
        }
    }
}
