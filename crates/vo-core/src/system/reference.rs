//! The coarse tracker's reference: the window's active points projected into one keyframe.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::{Point2, Vector3};

use crate::frame::{FrameState, KeyframeId};
use crate::points::ResidualState;
use crate::track::TrackingReference;

use super::System;

impl System {
    /// Projects host pixel `(u, v)` with `idepth` into a camera of state `target`.
    pub(super) fn project_into(
        &self,
        host: KeyframeId,
        u: f32,
        v: f32,
        idepth: f64,
        target: &FrameState,
    ) -> Option<(f64, f64, f64)> {
        let kf = self.window.iter().find(|k| k.id == host)?;
        let t_th = target.cam_from_world * kf.state.cam_from_world.inverse();
        let x = self
            .camera
            .unproject(Point2::new(f64::from(u), f64::from(v)), 1.0 / idepth);
        let y: Vector3<f64> = (t_th * nalgebra::Point3::from(x)).coords;
        let uv = self.camera.project(&y)?;
        Some((uv.x, uv.y, 1.0 / y.z))
    }

    /// The coarse tracker's reference: every active point projected into the newest keyframe,
    /// rebuilt in the previous reference's buffers.
    pub(super) fn build_reference(&mut self) {
        let mut reference = self
            .reference
            .take()
            .unwrap_or_else(TrackingReference::empty);
        let (mut pts, mut depths) = (
            std::mem::take(&mut self.reference_points),
            std::mem::take(&mut self.reference_depths),
        );
        let built = self.window.len().checked_sub(1).is_some_and(|newest| {
            self.seen_points(newest, &mut pts, &mut depths);
            let pyramid = &self.window[newest].pyramid;
            reference
                .rebuild(pyramid, &pts, &depths, &mut self.reference_scratch)
                .is_ok()
        });
        self.reference_points = pts;
        self.reference_depths = depths;
        if built {
            self.reference = Some(reference);
        } else {
            // Nothing to track against: start over (a new initialisation).
            self.reset_map();
        }
    }

    /// A tracking reference on the window's keyframe at `pos`: the active points seen in it
    /// (hosted there or with an inlier residual into it), projected into it.
    pub(super) fn reference_for(&self, pos: usize) -> Option<TrackingReference> {
        let kf = self.window.get(pos)?;
        let (mut pts, mut depths) = (Vec::new(), Vec::new());
        self.seen_points(pos, &mut pts, &mut depths);
        TrackingReference::new(&kf.pyramid, &pts, &depths).ok()
    }

    /// The active points seen in the window's keyframe at `pos` (hosted there or with an
    /// inlier residual into it), projected into it: pixels into `pts`, inverse depths into
    /// `depths` (both cleared first).
    fn seen_points(&self, pos: usize, pts: &mut Vec<[f64; 2]>, depths: &mut Vec<f64>) {
        pts.clear();
        depths.clear();
        let Some(kf) = self.window.get(pos) else {
            return;
        };
        let state = kf.state;
        let kf_id = kf.id;
        for p in &self.active {
            // DSO's rule: only points seen (an inlier residual) in the keyframe; an occluded
            // point would pull the tracker toward the occluder's motion.
            let seen = p.host == kf_id
                || p.residuals
                    .iter()
                    .any(|r| r.target == kf_id && r.state == ResidualState::Inlier);
            if !seen {
                continue;
            }
            if let Some((u, v, d)) =
                self.project_into(p.host, p.patch.u, p.patch.v, p.idepth, &state)
            {
                if self.camera.contains(Point2::new(u, v)) && d.is_finite() && d > 0.0 {
                    pts.push([u, v]);
                    depths.push(d);
                }
            }
        }
    }
}
