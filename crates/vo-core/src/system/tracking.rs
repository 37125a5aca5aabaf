//! Tracking a frame once the map exists: coarse tracking against the newest keyframe, the
//! lost test, the keyframe rule, and tracing the immature points into the frame.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::Isometry3;
use rayon::prelude::*;

use crate::depth::{trace, TraceGeometry, TraceParams};
use crate::frame::{FrameRecord, FrameState, FrameStatus};
use crate::geometry::{renormalized, scale_pose};
use crate::keyframe::keyframe_decision;
use crate::photometric::AffineBrightness;
use crate::pyramid::Pyramid;
use crate::track::{
    loss_reason, motion_hypotheses, LossReason, LossTest, TrackingPrior, TrackingResult,
};

use super::{FrameResult, System};

impl System {
    /// Records a lost frame (at the last good pose); the map is not touched.
    pub(super) fn lost(&mut self, index: usize, timestamp: f64, reason: LossReason) -> FrameResult {
        let rec = FrameRecord {
            index,
            timestamp,
            status: FrameStatus::Lost,
            reference: None,
            frame_from_reference: Isometry3::identity(),
            cam_from_world: self.last_world_from_cam.inverse(),
            is_keyframe: false,
            segment: self.segment,
        };
        let mut r = self.record(rec);
        r.loss = Some(reason);
        r
    }

    /// The thresholds of the lost test against the last good frame.
    pub(super) fn loss_test(&self) -> LossTest {
        LossTest {
            last_rmse: self.last_rmse,
            rmse_factor: self.config.lost_rmse_factor,
            min_inlier_fraction: self.config.min_inlier_fraction,
        }
    }

    /// A frame that failed: lost, or (past the recovery budget) the first frame of a new
    /// segment's initialisation.
    pub(super) fn failed(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
        reason: LossReason,
    ) -> FrameResult {
        self.lost_streak += 1;
        if self.lost_streak <= self.config.recovery_frames {
            // The frame is not kept: its pyramid serves the next one.
            self.pyramids.give_back(pyramid);
            return self.lost(index, timestamp, reason);
        }
        self.reset_map();
        let mut r = self.initialize(pyramid, index, timestamp, exposure);
        r.loss = Some(reason);
        r
    }

    pub(super) fn track_initialized(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
    ) -> FrameResult {
        if self.lost_streak > 0 {
            return self.recover(pyramid, index, timestamp, exposure);
        }
        let (Some(kf), Some(reference)) = (self.window.last(), self.reference.as_ref()) else {
            return self.failed(pyramid, index, timestamp, exposure, LossReason::NotTracked);
        };
        let hypotheses = motion_hypotheses(&self.last_frame_from_kf, &self.last_motion);
        let prior = TrackingPrior {
            affine: self.last_affine,
            exposure_ratio: exposure / kf.exposure,
            last_rmse: self.last_rmse,
        };
        let tracked = self.tracker.track(reference, &pyramid, &hypotheses, &prior);
        let verdict = match tracked {
            Ok(r) => match loss_reason(&r, &self.loss_test()) {
                None => Ok(r),
                Some(reason) => Err(reason),
            },
            Err(_) => Err(LossReason::NotTracked),
        };
        match verdict {
            Ok(result) => {
                let newest = self.window.len() - 1;
                self.accept(pyramid, index, timestamp, exposure, newest, &result)
            }
            Err(reason) => self.failed(pyramid, index, timestamp, exposure, reason),
        }
    }

    /// Takes a frame tracked against the window's keyframe at `kf_pos` into the system:
    /// motion model, tracing, and a keyframe when the rule says so (always when the
    /// reference is not the newest keyframe: a recovery against an older one).
    pub(super) fn accept(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
        kf_pos: usize,
        result: &TrackingResult,
    ) -> FrameResult {
        let newest = kf_pos + 1 == self.window.len();
        let Some(kf) = self.window.get(kf_pos) else {
            return self.failed(pyramid, index, timestamp, exposure, LossReason::NotTracked);
        };
        let kf_state = kf.state;
        let kf_exposure = kf.exposure;
        let kf_id = kf.id;
        let newest_cam_from_world = self
            .window
            .last()
            .map_or(kf_state.cam_from_world, |k| k.state.cam_from_world);
        let rmse = result.rmse_per_level.first().copied().unwrap_or(f64::NAN);
        let frame_from_kf = renormalized(result.target_from_reference);
        let cam_from_world = renormalized(frame_from_kf * kf_state.cam_from_world);
        // Absolute affine brightness of this frame.
        let a_th = result.affine.a.exp() * exposure / kf_exposure;
        let affine = AffineBrightness {
            a: kf_state.affine.a + result.affine.a,
            b: result.affine.b + a_th * kf_state.affine.b,
        };
        #[allow(clippy::cast_precision_loss)]
        let gap = index.saturating_sub(self.last_good_index).max(1) as f64;
        self.last_motion = if newest && self.lost_streak == 0 {
            renormalized(frame_from_kf * self.last_frame_from_kf.inverse())
        } else {
            // After a gap: the mean motion per frame over it.
            renormalized(scale_pose(
                &(cam_from_world * self.last_world_from_cam),
                1.0 / gap,
            ))
        };
        if newest {
            self.last_frame_from_kf = frame_from_kf;
            self.last_affine = result.affine;
        } else {
            self.last_frame_from_kf =
                renormalized(cam_from_world * newest_cam_from_world.inverse());
            self.last_affine = AffineBrightness::default();
        }
        self.last_world_from_cam = cam_from_world.inverse();
        self.last_good_index = index;
        self.lost_streak = 0;
        let first_rmse = match self.window.get_mut(kf_pos) {
            Some(k) if newest => *k.first_tracking_rmse.get_or_insert(rmse),
            _ => rmse,
        };
        self.last_rmse = Some(rmse);
        self.frames_since_keyframe += 1;
        let decision = keyframe_decision(
            result,
            Some(first_rmse),
            self.frames_since_keyframe,
            self.camera.width,
            self.camera.height,
            &self.config,
        );
        self.trace_into(&pyramid, &cam_from_world, affine, exposure);
        if decision.needed || !newest {
            let state = FrameState {
                cam_from_world,
                affine,
            };
            let mut r = self.make_keyframe(pyramid, index, timestamp, exposure, state, rmse);
            r.tracking_rmse = rmse;
            return r;
        }
        self.pyramids.give_back(pyramid);
        let rec = FrameRecord {
            index,
            timestamp,
            status: FrameStatus::Tracking,
            reference: Some(kf_id),
            frame_from_reference: frame_from_kf,
            cam_from_world,
            is_keyframe: false,
            segment: self.segment,
        };
        let mut r = self.record(rec);
        r.tracking_rmse = rmse;
        r
    }

    /// Traces every immature point of the window into a new frame.
    pub(super) fn trace_into(
        &mut self,
        pyramid: &Pyramid,
        cam_from_world: &Isometry3<f64>,
        affine: AffineBrightness,
        exposure: f64,
    ) {
        let level = &pyramid.levels()[0];
        let k = self.camera.k_matrix();
        #[allow(clippy::cast_precision_loss)]
        let params = TraceParams {
            huber: self.config.huber,
            outlier_energy: self.config.trace_outlier_energy,
            max_search_px: f64::from(self.config.max_pixel_search)
                * (self.camera.width + self.camera.height) as f64,
            slack_interval: f64::from(self.config.trace_slack_interval),
        };
        let mut geos = std::mem::take(&mut self.trace_geometries);
        geos.clear();
        geos.extend(self.window.iter().map(|kf| {
            let t_th = cam_from_world * kf.state.cam_from_world.inverse();
            let (a, b) = AffineBrightness::transfer(kf.state.affine, affine, kf.exposure, exposure);
            (kf.id, TraceGeometry::new(&k, &t_th, a, b))
        }));
        // Every point on its own: the parallel trace gives the same result on any number of
        // threads.
        self.immature.par_iter_mut().for_each(|p| {
            if let Some((_, geo)) = geos.iter().find(|(id, _)| *id == p.host) {
                trace(p, level, geo, &params);
            }
        });
        self.trace_geometries = geos;
    }
}
