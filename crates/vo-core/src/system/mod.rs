//! The odometry: frame in, [`FrameResult`] out. Owns the keyframes, points, window, prior and
//! every scratch buffer (DSO's `FullSystem` in its deterministic `linearizeOperation` mode:
//! tracking, then mapping, then return).
//!
//! Per frame: pyramid → (initialiser until the first map) → coarse tracking against the newest
//! keyframe from DSO's motion hypotheses → lost test → keyframe rule → tracing of every
//! immature point into the frame → on a keyframe: residuals into it, activation, window BA,
//! outlier removal, point and keyframe marginalisation, new immature points, a new tracking
//! reference. A lost frame changes nothing but the frame list.
//!
//! The stages live in submodules, each an `impl System` block: `initialization` (the
//! initialiser, the hand-over to the window and the backfill of the frames seen meanwhile),
//! `tracking` (coarse tracking, the lost test, the keyframe rule, tracing), `mapping`
//! (a new keyframe's BA and marginalisation), `activation` (new immature points and their
//! activation), `reference` (the coarse tracker's reference), `recovery` (re-tracking
//! after a loss), `output` (trajectory, keyframes, points) and `pyramids` (the pyramids no
//! longer in use, kept for the next frames).
//!
//! Loss and recovery: a frame is lost when the tracker fails or its result fails the tests of
//! [`crate::track::loss`] (non-finite, an energy jump against the last good frame, too few
//! inliers). The frames after a lost one are re-tracked against the newest keyframes from
//! motion hypotheses spread over the gap (`recovery`); after
//! [`OdometryConfig::recovery_frames`] lost frames in a row the map is dropped and a new
//! initialisation starts a new trajectory *segment* at the last good pose. Every frame says
//! its segment; a monocular map fixes its scale at initialisation, so segments share no scale
//! and are evaluated (Sim(3)-aligned) separately.
//!
//! Memory: once the window is full, a frame that does not become a keyframe allocates nothing
//! (`tests/allocations.rs` counts): its pyramid is a spare one refilled (with the pixel
//! buffers of compacted keyframes where the spare is compact), the tracker's hypotheses and
//! per-level results live on the stack, and the tracing geometry is reused. A keyframe
//! rebuilds the tracking reference, the pixel selection and the activation in kept buffers;
//! what it still allocates is the map itself (each new point's residual list, sized once for
//! the largest window) and the window's dense algebra (`nalgebra` matrices of a few tens of
//! kB, `PairModels`); none of it is a frame-sized buffer.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use std::time::Instant;

use nalgebra::Isometry3;

use crate::backlog::InitBacklog;
use crate::camera::Pinhole;
use crate::depth::TraceGeometry;
use crate::error::{Result, VoError};
use crate::frame::{FrameRecord, FrameState, FrameStatus, Keyframe, KeyframeId};
use crate::geometry::renormalized;
use crate::init::Initializer;
use crate::odometry_config::OdometryConfig;
use crate::photometric::AffineBrightness;
use crate::points::{ActivePoint, ImmaturePoint, PointId};
use crate::pyramid::Pyramid;
use crate::resample::{working_size, AreaDownsampler};
use crate::select::PixelSelector;
use crate::track::{LossReason, ReferenceScratch, Tracker, TrackingReference};
use crate::window::{MarginalPrior, ProblemFrame, Reduced};

mod activation;
mod initialization;
mod mapping;
mod output;
mod pyramids;
mod recovery;
mod reference;
mod tracking;

/// Activation grid cell (level-0 pixels) at the start; adapted toward the point target.
const INITIAL_ACTIVATION_DISTANCE: f64 = 6.0;
/// Frames of the initialisation kept for their poses (640×480: 0.6 MB each).
const INIT_BACKLOG_FRAMES: usize = 30;

/// What [`System::track`] returns for a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameResult {
    /// Index of the frame in the stream.
    pub index: usize,
    /// Its timestamp, seconds.
    pub timestamp: f64,
    /// Status.
    pub status: FrameStatus,
    /// Camera-to-world pose at the time (identity while initialising; the last good pose when
    /// lost). Always finite.
    pub world_from_cam: Isometry3<f64>,
    /// Whether the frame became a keyframe.
    pub is_keyframe: bool,
    /// Active points in the window after the frame.
    pub active_points: usize,
    /// Final tracking RMSE (intensity units), NaN when not tracked.
    pub tracking_rmse: f64,
    /// Wall-clock time spent on the frame, milliseconds.
    pub milliseconds: f64,
    /// The trajectory segment of the frame (see [`FrameRecord::segment`]).
    pub segment: usize,
    /// Why tracking the frame failed: set for every lost frame, and for the frame on which a
    /// new segment's initialisation starts after a loss (its status is then `Initializing`).
    pub loss: Option<LossReason>,
}

/// One pose of [`System::trajectory`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPose {
    /// Index of the frame in the stream.
    pub index: usize,
    /// Timestamp, seconds.
    pub timestamp: f64,
    /// Camera-to-world, through the frame's keyframe's latest estimate.
    pub world_from_cam: Isometry3<f64>,
    /// The frame's trajectory segment.
    pub segment: usize,
}

/// A keyframe pose for output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyframePose {
    /// Keyframe id.
    pub id: KeyframeId,
    /// Index of its frame in the stream.
    pub frame_index: usize,
    /// Timestamp, seconds.
    pub timestamp: f64,
    /// Camera-to-world (latest estimate; final once marginalised).
    pub world_from_cam: Isometry3<f64>,
}

/// The monocular odometry.
#[derive(Debug)]
pub struct System {
    config: OdometryConfig,
    /// The working camera: the input camera, or its reduction under
    /// [`OdometryConfig::max_working_pixels`]. Everything past ingestion uses this one.
    camera: Pinhole,
    /// Pixel-area reduction from the input camera to the working camera, when they differ.
    downsampler: Option<AreaDownsampler>,
    /// The reduced frame, reused per frame.
    reduced: Vec<f32>,
    tracker: Tracker,
    selector: PixelSelector,
    init_selector: PixelSelector,
    init: Option<Initializer>,
    init_first_index: usize,
    initialized: bool,
    window: Vec<Keyframe>,
    keyframe_poses: Vec<KeyframePose>,
    frames: Vec<FrameRecord>,
    active: Vec<ActivePoint>,
    immature: Vec<ImmaturePoint>,
    marginalized_points: Vec<[f32; 3]>,
    prior: MarginalPrior,
    reference: Option<TrackingReference>,
    /// [`TrackingReference::rebuild`]'s grids and the points it is given, reused per keyframe.
    reference_scratch: ReferenceScratch,
    reference_points: Vec<[f64; 2]>,
    reference_depths: Vec<f64>,
    last_frame_from_kf: Isometry3<f64>,
    last_motion: Isometry3<f64>,
    last_affine: AffineBrightness,
    last_rmse: Option<f64>,
    last_world_from_cam: Isometry3<f64>,
    frames_since_keyframe: usize,
    next_point_id: PointId,
    next_keyframe_id: KeyframeId,
    activation_distance: f64,
    exposures_known: Option<bool>,
    index_offset: usize,
    init_first_time: (f64, f64),
    backlog: InitBacklog,
    /// Pyramids no longer in use, refilled for the next frames instead of new ones.
    pyramids: pyramids::PyramidRecycler,
    /// The incoming frame with its impulses suppressed ([`crate::impulse`]), reused per frame.
    despiked: Vec<f32>,
    /// The points marginalised on a keyframe and those staying, buffers reused per keyframe.
    leaving_points: Vec<ActivePoint>,
    staying_points: Vec<ActivePoint>,
    /// The buffers of the activation of points, reused per keyframe.
    activation_scratch: activation::ActivationScratch,
    /// Each window keyframe's epipolar geometry into the frame being traced, reused per frame.
    trace_geometries: Vec<(KeyframeId, TraceGeometry)>,
    scratch: Reduced,
    /// The current trajectory segment.
    segment: usize,
    /// `cam_from_world` at which the next map's first keyframe starts (the last good pose
    /// when a segment follows a loss, so a trajectory stays continuous in position).
    segment_origin: Isometry3<f64>,
    /// Frames lost in a row since the last good one (0 while tracking).
    lost_streak: usize,
    /// Index of the last frame tracked (the base of the recovery hypotheses).
    last_good_index: usize,
}

impl System {
    /// A system for rectified frames of `camera` (reduced to the working size first when
    /// [`OdometryConfig::max_working_pixels`] asks for it).
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] for an invalid configuration,
    /// [`VoError::TooFewPyramidLevels`] for a (working) camera too small for the pyramid.
    pub fn new(input_camera: Pinhole, config: OdometryConfig) -> Result<Self> {
        config.validate()?;
        let (w, h) = working_size(
            input_camera.width,
            input_camera.height,
            config.max_working_pixels,
        );
        let downsampler = if (w, h) == (input_camera.width, input_camera.height) {
            None
        } else {
            Some(AreaDownsampler::new(input_camera, w, h)?)
        };
        let camera = downsampler.as_ref().map_or(input_camera, |d| *d.output());
        let levels = crate::pyramid::pyramid_level_count(camera.width, camera.height);
        if levels < crate::config::MIN_PYRAMID_LEVELS {
            return Err(VoError::TooFewPyramidLevels {
                width: camera.width,
                height: camera.height,
                levels,
                min: crate::config::MIN_PYRAMID_LEVELS,
            });
        }
        let mut init_selection = config.selection;
        init_selection.target_points = config.active_points;
        Ok(Self {
            config,
            camera,
            downsampler,
            reduced: Vec::new(),
            tracker: Tracker::new(config.tracker)?,
            selector: PixelSelector::new(config.selection)?,
            init_selector: PixelSelector::new(init_selection)?,
            init: None,
            init_first_index: 0,
            initialized: false,
            window: Vec::new(),
            keyframe_poses: Vec::new(),
            frames: Vec::new(),
            active: Vec::new(),
            immature: Vec::new(),
            marginalized_points: Vec::new(),
            prior: MarginalPrior::new(),
            reference: None,
            reference_scratch: ReferenceScratch::default(),
            reference_points: Vec::new(),
            reference_depths: Vec::new(),
            last_frame_from_kf: Isometry3::identity(),
            last_motion: Isometry3::identity(),
            last_affine: AffineBrightness::default(),
            last_rmse: None,
            last_world_from_cam: Isometry3::identity(),
            frames_since_keyframe: 0,
            next_point_id: 0,
            next_keyframe_id: 0,
            activation_distance: INITIAL_ACTIVATION_DISTANCE,
            exposures_known: None,
            index_offset: 0,
            init_first_time: (0.0, 1.0),
            backlog: InitBacklog::new(INIT_BACKLOG_FRAMES),
            pyramids: pyramids::PyramidRecycler::default(),
            despiked: Vec::new(),
            trace_geometries: Vec::new(),
            activation_scratch: activation::ActivationScratch::default(),
            leaving_points: Vec::new(),
            staying_points: Vec::new(),
            scratch: Reduced::default(),
            segment: 0,
            segment_origin: Isometry3::identity(),
            lost_streak: 0,
            last_good_index: 0,
        })
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &OdometryConfig {
        &self.config
    }

    /// The working camera: the input camera, or its reduction when the configuration sets a
    /// pixel budget ([`OdometryConfig::max_working_pixels`]). Poses and points do not depend
    /// on it.
    #[must_use]
    pub fn camera(&self) -> &Pinhole {
        &self.camera
    }

    /// The camera of the frames [`System::track`] takes.
    #[must_use]
    pub fn input_camera(&self) -> &Pinhole {
        self.downsampler
            .as_ref()
            .map_or(&self.camera, |d| d.input())
    }

    /// Forgets everything: the next frame starts a new initialisation in a new segment.
    /// Frame indices and segment numbers go on.
    pub fn reset(&mut self) {
        let frames_seen = self.index_offset + self.frames.len();
        let segment = self.segment + usize::from(!self.frames.is_empty());
        let config = self.config;
        let camera = *self.input_camera();
        if let Ok(fresh) = Self::new(camera, config) {
            *self = fresh;
        }
        self.segment = segment;
        // Keep indices monotonic across a reset: the frame list restarts empty, indices count on.
        self.init_first_index = frames_seen;
        self.index_offset = frames_seen;
    }

    /// Drops the map (window, points, prior) but keeps the frame list and keyframe history;
    /// the next map is a new segment, starting at the last good pose.
    fn reset_map(&mut self) {
        self.segment += 1;
        self.segment_origin = renormalized(self.last_world_from_cam.inverse());
        self.lost_streak = 0;
        self.initialized = false;
        self.init = None;
        self.window.clear();
        self.active.clear();
        self.immature.clear();
        self.prior = MarginalPrior::new();
        self.reference = None;
        self.last_frame_from_kf = Isometry3::identity();
        self.last_motion = Isometry3::identity();
        self.last_affine = AffineBrightness::default();
        self.last_rmse = None;
        self.frames_since_keyframe = 0;
        self.backlog.clear();
    }

    /// Processes a rectified `f32` frame (0–255 units, row-major, the input camera's size).
    ///
    /// `exposure_ms` is the exposure time when known (it must then be given for every frame).
    ///
    /// # Errors
    /// [`VoError::BadBuffer`] / [`VoError::NonFinite`] for a frame of the wrong size or with
    /// NaN/inf; [`VoError::InvalidArgument`] for a non-finite timestamp, a bad exposure or an
    /// exposure given for some frames only. Tracking failures are not errors: the result's
    /// status says [`FrameStatus::Lost`].
    pub fn track(
        &mut self,
        image: &[f32],
        timestamp: f64,
        exposure_ms: Option<f64>,
    ) -> Result<FrameResult> {
        let start = Instant::now();
        if !timestamp.is_finite() {
            return Err(VoError::InvalidArgument(format!(
                "timestamp must be finite, got {timestamp}"
            )));
        }
        if let Some(e) = exposure_ms {
            if !(e.is_finite() && e > 0.0) {
                return Err(VoError::InvalidArgument(format!(
                    "exposure must be a positive number of milliseconds, got {e}"
                )));
            }
        }
        match self.exposures_known {
            None => self.exposures_known = Some(exposure_ms.is_some()),
            Some(k) if k != exposure_ms.is_some() => {
                return Err(VoError::InvalidArgument(
                    "exposure given for some frames only: give it for every frame or none".into(),
                ));
            }
            Some(_) => {}
        }
        let exposure = exposure_ms.map_or(1.0, |e| e / 1000.0);
        // Impulses go before anything sees the frame (the backlog included, so that a
        // re-run initialisation reads the same pixels). Taken out of `self` for the borrow;
        // with the filter off the frame is used as given, without a copy.
        // Then the reduction to the working size, when there is one.
        let mut despiked = std::mem::take(&mut self.despiked);
        let mut reduced = std::mem::take(&mut self.reduced);
        // The whole frame runs on one of rayon's worker threads: its dozen parallel loops are
        // then forked from inside the pool. Forked from this (outside) thread, every loop was
        // handed to the pool and waited on across threads: 12 % of the fast preset's frame
        // rate on one thread, 20 % on two (`bench/results/vo_speed.md`). Results do not
        // depend on where the loops are forked from.
        let result = rayon::scope(|_| {
            self.ingest(image, &mut despiked, &mut reduced, (timestamp, exposure))
        });
        self.despiked = despiked;
        self.reduced = reduced;
        let mut result = result?;
        result.milliseconds = start.elapsed().as_secs_f64() * 1e3;
        result.active_points = self.active.len();
        Ok(result)
    }

    /// Impulse filter and reduction into the given buffers (taken out of `self` by the
    /// caller), then [`System::track_despiked`] on whichever image is the last of them.
    fn ingest(
        &mut self,
        image: &[f32],
        despiked: &mut Vec<f32>,
        reduced: &mut Vec<f32>,
        frame: (f64, f64),
    ) -> Result<FrameResult> {
        let filtered = if self.config.impulse_threshold > 0.0 {
            let input = *self.input_camera();
            #[allow(
                clippy::cast_precision_loss,
                clippy::cast_possible_truncation,
                clippy::cast_sign_loss
            )]
            let min_count = (self.config.impulse_min_fraction * (input.width * input.height) as f64)
                .ceil() as usize;
            // The frame itself when it has no impulse (or too few): no frame-sized copy.
            crate::impulse::suppress_impulses_or_borrow(
                image,
                input.width,
                input.height,
                self.config.impulse_threshold,
                min_count,
                despiked,
            )
            .0
        } else {
            image
        };
        match self.downsampler.as_mut() {
            Some(d) => {
                d.reduce_into(filtered, reduced)?;
                self.track_despiked(reduced, frame)
            }
            None => self.track_despiked(filtered, frame),
        }
    }

    /// [`System::track`] after ingestion: `image` is the frame with its impulses suppressed,
    /// at the working size.
    fn track_despiked(
        &mut self,
        image: &[f32],
        (timestamp, exposure): (f64, f64),
    ) -> Result<FrameResult> {
        let pyramid = self.pyramids.pyramid_of(&self.camera, image)?;
        let index = self.index_offset + self.frames.len();
        let result = if self.initialized {
            self.track_initialized(pyramid, index, timestamp, exposure)
        } else {
            self.backlog.push(index, exposure, image);
            let r = self.initialize(pyramid, index, timestamp, exposure);
            if self.initialized {
                self.backfill_initialization(index);
            } else if r.status == FrameStatus::Lost {
                self.backlog.clear();
            }
            r
        };
        Ok(result)
    }

    fn affine_prior(&self) -> [f64; 2] {
        if self.exposures_known == Some(true) {
            [self.config.affine_prior_a, self.config.affine_prior_b]
        } else {
            [
                self.config.affine_prior_a_uncalibrated,
                self.config.affine_prior_b_uncalibrated,
            ]
        }
    }

    fn record(&mut self, rec: FrameRecord) -> FrameResult {
        let world_from_cam = rec.cam_from_world.inverse();
        self.frames.push(rec);
        FrameResult {
            index: rec.index,
            timestamp: rec.timestamp,
            status: rec.status,
            world_from_cam,
            is_keyframe: rec.is_keyframe,
            active_points: 0,
            tracking_rmse: f64::NAN,
            milliseconds: 0.0,
            segment: rec.segment,
            loss: None,
        }
    }

    fn push_keyframe(
        &mut self,
        pyramid: Pyramid,
        frame_index: usize,
        timestamp: f64,
        exposure: f64,
        state: FrameState,
    ) -> KeyframeId {
        let id = self.next_keyframe_id;
        self.next_keyframe_id += 1;
        self.prior.push_frame(id, state);
        self.window.push(Keyframe {
            id,
            frame_index,
            timestamp,
            exposure,
            pyramid,
            state,
            points_made: 0,
            first_tracking_rmse: None,
        });
        self.keyframe_poses.push(KeyframePose {
            id,
            frame_index,
            timestamp,
            world_from_cam: state.cam_from_world.inverse(),
        });
        id
    }

    fn window_states(&self) -> Vec<FrameState> {
        self.window.iter().map(|k| k.state).collect()
    }

    fn window_ids(&self) -> Vec<KeyframeId> {
        self.window.iter().map(|k| k.id).collect()
    }
}

/// The window's keyframes as the optimiser sees them: level-0 image and exposure.
fn problem_frames(window: &[Keyframe]) -> Vec<ProblemFrame<'_>> {
    window
        .iter()
        .map(|k| ProblemFrame {
            level: &k.pyramid.levels()[0],
            exposure: k.exposure,
        })
        .collect()
}
