//! Frames of the odometry: the light record every frame leaves ([`FrameRecord`], DSO's
//! `FrameShell`) and the heavy keyframe ([`Keyframe`], its pyramid, state and the
//! linearisation point of the marginalisation prior).

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::Isometry3;

use crate::photometric::AffineBrightness;
use crate::pyramid::Pyramid;

/// Stable identity of a keyframe (its order of creation).
pub type KeyframeId = u64;

/// Per-frame status reported to the caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameStatus {
    /// The system has no map yet (the first frames).
    Initializing,
    /// Tracked against the map.
    Tracking,
    /// Could not be tracked; the map was not changed.
    Lost,
}

impl FrameStatus {
    /// Lowercase name (`"initializing"`, `"tracking"`, `"lost"`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Initializing => "initializing",
            Self::Tracking => "tracking",
            Self::Lost => "lost",
        }
    }
}

/// What the system keeps of every frame: its pose relative to the keyframe it was tracked
/// against (so exported poses follow that keyframe's latest estimate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameRecord {
    /// Index of the frame in the input stream.
    pub index: usize,
    /// Timestamp, seconds.
    pub timestamp: f64,
    /// Status when it was processed.
    pub status: FrameStatus,
    /// The keyframe it was tracked against (`None` while initialising or lost).
    pub reference: Option<KeyframeId>,
    /// `frame_from_reference` (camera from keyframe camera).
    pub frame_from_reference: Isometry3<f64>,
    /// `cam_from_world` when processed (kept for frames without a reference).
    pub cam_from_world: Isometry3<f64>,
    /// Whether it became a keyframe.
    pub is_keyframe: bool,
    /// The trajectory segment it belongs to: 0 for the first map, one more for every map
    /// started after tracking was given up (see [`crate::system`]). Poses of different
    /// segments share no scale.
    pub segment: usize,
}

/// The optimised state of a keyframe: pose and affine brightness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameState {
    /// Camera from world.
    pub cam_from_world: Isometry3<f64>,
    /// Affine brightness `(a, b)`.
    pub affine: AffineBrightness,
}

/// A keyframe: pyramid, state, exposure and the first-estimate (linearisation) state.
#[derive(Debug, Clone)]
pub struct Keyframe {
    /// Stable id.
    pub id: KeyframeId,
    /// Index of the frame in the input stream.
    pub frame_index: usize,
    /// Timestamp, seconds.
    pub timestamp: f64,
    /// Exposure time, seconds (1 when unknown).
    pub exposure: f64,
    /// The image pyramid.
    pub pyramid: Pyramid,
    /// The current estimate.
    pub state: FrameState,
    /// Number of points hosted when it was made (to tell when most have left).
    pub points_made: usize,
    /// The first coarse-tracking RMSE against this keyframe (DSO's `firstCoarseRMSE`).
    pub first_tracking_rmse: Option<f64>,
}

impl Keyframe {
    /// Camera centre in world coordinates.
    #[must_use]
    pub fn centre(&self) -> nalgebra::Vector3<f64> {
        self.state.cam_from_world.inverse().translation.vector
    }
}
