//! What the system has estimated: frame records, the trajectory, keyframe poses and points.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::frame::{FrameRecord, FrameStatus};

use super::{KeyframePose, System, TrajectoryPose};

impl System {
    /// Every frame processed so far, in order.
    #[must_use]
    pub fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }

    /// Camera-to-world pose of every tracked frame (initialising and lost frames have none),
    /// each through its keyframe's latest estimate, with its segment.
    #[must_use]
    pub fn trajectory(&self) -> Vec<TrajectoryPose> {
        let mut out = Vec::with_capacity(self.frames.len());
        for f in &self.frames {
            if f.status != FrameStatus::Tracking {
                continue;
            }
            let Some(reference) = f.reference else {
                continue;
            };
            let kf_cam_from_world = self
                .window
                .iter()
                .find(|k| k.id == reference)
                .map(|k| k.state.cam_from_world)
                .or_else(|| {
                    self.keyframe_poses
                        .iter()
                        .rev()
                        .find(|k| k.id == reference)
                        .map(|k| k.world_from_cam.inverse())
                });
            let Some(kf) = kf_cam_from_world else {
                continue;
            };
            out.push(TrajectoryPose {
                index: f.index,
                timestamp: f.timestamp,
                world_from_cam: (f.frame_from_reference * kf).inverse(),
                segment: f.segment,
            });
        }
        out
    }

    /// Keyframe poses (latest estimates; final for marginalised keyframes), in order.
    #[must_use]
    pub fn keyframes(&self) -> &[KeyframePose] {
        &self.keyframe_poses
    }

    /// World coordinates of every point: marginalised ones (when
    /// [`crate::OdometryConfig::keep_map_points`]) and the active ones.
    #[must_use]
    pub fn points(&self) -> Vec<[f32; 3]> {
        let mut out = self.marginalized_points.clone();
        out.extend(self.active.iter().filter_map(|p| self.world_point(p)));
        out
    }

    /// Number of active points.
    #[must_use]
    pub fn num_active_points(&self) -> usize {
        self.active.len()
    }

    /// Number of keyframes in the window.
    #[must_use]
    pub fn window_size(&self) -> usize {
        self.window.len()
    }

    /// Whether a map exists.
    #[must_use]
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    /// The current trajectory segment (0 until tracking is first given up).
    #[must_use]
    pub fn segment(&self) -> usize {
        self.segment
    }
}
