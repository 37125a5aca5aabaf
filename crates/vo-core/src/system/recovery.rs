//! Re-tracking a lost frame against the recent keyframes.
//!
//! After a lost frame the motion model is stale: the camera went on moving during the frames
//! that could not be tracked. So each of the [`OdometryConfig::recovery_keyframes`] newest
//! keyframes (newest first) is tried with DSO's hypotheses built around the last good pose
//! and its per-frame motion spread over the whole gap (constant velocity, double, half, no
//! motion, the keyframe itself, and the 26 small rotations), then the gap scaled by 0.7–1.3
//! ([`crate::track::gap_hypotheses`]). The first result that passes the
//! lost test of [`crate::track::loss`] is taken in as a tracked frame; a recovery against an
//! older keyframe also becomes a keyframe, so the next frame tracks against what it sees.
//! The map is read, never written, until a result passes.
//!
//! [`OdometryConfig::recovery_keyframes`]: crate::OdometryConfig::recovery_keyframes

use nalgebra::Isometry3;

use super::System;
use crate::geometry::renormalized;
use crate::photometric::AffineBrightness;
use crate::pyramid::Pyramid;
use crate::system::FrameResult;
use crate::track::{gap_hypotheses, loss_reason, LossReason, TrackingPrior, TrackingResult};

impl System {
    /// Re-tracks a frame after a loss (see the module docs); a failure counts against the
    /// recovery budget.
    pub(super) fn recover(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
    ) -> FrameResult {
        match self.retrack(&pyramid, index, exposure) {
            Ok((pos, result)) => self.accept(pyramid, index, timestamp, exposure, pos, &result),
            Err(reason) => self.failed(pyramid, index, timestamp, exposure, reason),
        }
    }

    /// The first keyframe (newest first) that `pyramid` tracks against, with the result; the
    /// newest keyframe's loss reason when none does.
    fn retrack(
        &mut self,
        pyramid: &Pyramid,
        index: usize,
        exposure: f64,
    ) -> std::result::Result<(usize, TrackingResult), LossReason> {
        let n = self.window.len();
        #[allow(clippy::cast_precision_loss)]
        let gap = index.saturating_sub(self.last_good_index).max(1) as f64;
        let last_cam_from_world = self.last_world_from_cam.inverse();
        let test = self.loss_test();
        let mut first_reason = None;
        for pos in (n.saturating_sub(self.config.recovery_keyframes)..n).rev() {
            let newest = pos + 1 == n;
            let built;
            let reference = if newest {
                self.reference.as_ref()
            } else {
                built = self.reference_for(pos);
                built.as_ref()
            };
            let (Some(reference), Some(kf)) = (reference, self.window.get(pos)) else {
                first_reason.get_or_insert(LossReason::NotTracked);
                continue;
            };
            let base: Isometry3<f64> =
                renormalized(last_cam_from_world * kf.state.cam_from_world.inverse());
            let hypotheses = gap_hypotheses(&base, &self.last_motion, gap);
            let prior = TrackingPrior {
                affine: if newest {
                    self.last_affine
                } else {
                    AffineBrightness::default()
                },
                exposure_ratio: exposure / kf.exposure,
                last_rmse: self.last_rmse,
            };
            let verdict = match self.tracker.track(reference, pyramid, &hypotheses, &prior) {
                Ok(r) => match loss_reason(&r, &test) {
                    None => return Ok((pos, r)),
                    Some(reason) => reason,
                },
                Err(_) => LossReason::NotTracked,
            };
            first_reason.get_or_insert(verdict);
        }
        Err(first_reason.unwrap_or(LossReason::NotTracked))
    }
}
