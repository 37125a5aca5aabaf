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
//! Loss and recovery: a frame is lost when the tracker fails or its result fails the tests of
//! [`crate::track::loss`] (non-finite, an energy jump against the last good frame, too few
//! inliers). The frames after a lost one are re-tracked against the newest keyframes from
//! motion hypotheses spread over the gap ([`recovery`]); after
//! [`OdometryConfig::recovery_frames`] lost frames in a row the map is dropped and a new
//! initialisation starts a new trajectory *segment* at the last good pose. Every frame says
//! its segment; a monocular map fixes its scale at initialisation, so segments share no scale
//! and are evaluated (Sim(3)-aligned) separately.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use std::time::Instant;

use nalgebra::{Isometry3, Point2, Vector3};
use rayon::prelude::*;

use crate::backlog::InitBacklog;
use crate::camera::Pinhole;
use crate::depth::{trace, TraceGeometry, TraceParams};
use crate::error::{Result, VoError};
use crate::frame::{FrameRecord, FrameState, FrameStatus, Keyframe, KeyframeId};
use crate::geometry::{renormalized, scale_pose};
use crate::init::{InitProgress, Initializer};
use crate::keyframe::{frames_to_marginalize, keyframe_decision, WindowFrameInfo};
use crate::odometry_config::OdometryConfig;
use crate::photometric::AffineBrightness;
use crate::points::{ActivePoint, ImmaturePoint, PointId, PointResidual, ResidualState};
use crate::pyramid::Pyramid;
use crate::resample::{working_size, AreaDownsampler};
use crate::select::PixelSelector;
use crate::track::{
    loss_reason, motion_hypotheses, LossReason, LossTest, Tracker, TrackingPrior,
    TrackingReference, TrackingResult,
};
use crate::window::linearize::linearize_residual;
use crate::window::schur::{linearize_window, PairModels, StatePolicy};
use crate::window::{optimize, BaParams, MarginalPrior, ProblemFrame, Reduced};

mod recovery;

/// Activation grid cell (level-0 pixels) at the start; adapted toward the point target.
const INITIAL_ACTIVATION_DISTANCE: f64 = 6.0;
/// Gauge prior on the first keyframe.
const GAUGE_PRIOR: f64 = 1e10;
/// Gauss–Newton iterations of a point being activated.
const ACTIVATION_ITERATIONS: usize = 3;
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

/// The first keyframe and the path the frames seen while initialising lie on: the hand-over
/// keyframe's pose relative to the first (`kf1_from_kf0`, `baseline` its length), `span`
/// frames apart.
#[derive(Debug, Clone, Copy)]
struct BackfillPath {
    kf0_id: KeyframeId,
    kf0_index: usize,
    kf0_state: FrameState,
    kf0_exposure: f64,
    kf1_from_kf0: Isometry3<f64>,
    baseline: f64,
    span: f64,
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
    /// A pyramid no longer in use (a frame that did not become a keyframe, or a marginalised
    /// keyframe), refilled for the next frame instead of allocating one.
    spare_pyramid: Option<Pyramid>,
    /// The incoming frame with its impulses suppressed ([`crate::impulse`]), reused per frame.
    despiked: Vec<f32>,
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
            spare_pyramid: None,
            despiked: Vec::new(),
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
        let result = self.ingest(image, &mut despiked, &mut reduced, (timestamp, exposure));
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
            // The frame itself when it has no impulse: no frame-sized copy.
            crate::impulse::suppress_impulses_or_borrow(
                image,
                input.width,
                input.height,
                self.config.impulse_threshold,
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
        let pyramid = match self.spare_pyramid.take() {
            Some(mut p) => {
                p.refill_f32(&self.camera, image)?;
                p
            }
            None => Pyramid::from_f32(&self.camera, image)?,
        };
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

    fn initialize(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
    ) -> FrameResult {
        let rec = FrameRecord {
            index,
            timestamp,
            status: FrameStatus::Initializing,
            reference: None,
            frame_from_reference: Isometry3::identity(),
            cam_from_world: self.segment_origin,
            is_keyframe: false,
            segment: self.segment,
        };
        let progress = match self.init.as_mut() {
            None => None,
            Some(init) => Some(init.add_frame(&pyramid, exposure, &self.config)),
        };
        match progress {
            None | Some(InitProgress::Failed) => {
                self.start_init(pyramid, index, timestamp, exposure);
                self.record(rec)
            }
            Some(InitProgress::Collecting) => self.record(rec),
            Some(InitProgress::Ready) => self.hand_over(pyramid, index, timestamp, exposure),
        }
    }

    fn start_init(&mut self, pyramid: Pyramid, index: usize, timestamp: f64, exposure: f64) {
        // Frames of an earlier try stay in the backlog: once a later try succeeds they are
        // tracked backwards (see `backfill_initialization`).
        let pixels = match self.init_selector.select(&pyramid) {
            Ok(p) => p.to_vec(),
            Err(_) => {
                self.init = None;
                return;
            }
        };
        let init = Initializer::new(pyramid, exposure, &pixels, &self.config);
        if init.num_points() < crate::track::MIN_TRACK_POINTS {
            self.init = None;
            return;
        }
        self.init = Some(init);
        self.init_first_index = index;
        self.init_first_time = (timestamp, exposure);
    }

    /// Gives the frames seen while initialising their poses, each tracked against the first
    /// keyframe's map (see [`crate::backlog`]): those of the successful try forwards, those of
    /// earlier, failed tries backwards from the first keyframe, each chain from the last
    /// frame's motion and stopping at the first frame that does not track or leaves the
    /// path (it and the rest stay `Initializing`).
    ///
    /// The path is the hand-over keyframe's pose relative to the first, interpolated
    /// between them and extrapolated at the same velocity before the first. Without that
    /// test the backward chain gave garbage on a 320×240 render (30–80 mm per-frame errors,
    /// ATE 428 mm instead of 31 mm): the frames where initialisation failed are the hard ones.
    fn backfill_initialization(&mut self, handover_index: usize) {
        let pending = self.backlog.take();
        let Some(kf0) = self.window.first() else {
            return;
        };
        let (kf0_id, kf0_index, kf0_state, kf0_exposure) =
            (kf0.id, kf0.frame_index, kf0.state, kf0.exposure);
        let (pts, depths): (Vec<[f64; 2]>, Vec<f64>) = self
            .active
            .iter()
            .filter(|p| p.host == kf0_id && p.idepth.is_finite() && p.idepth > 0.0)
            .map(|p| ([f64::from(p.patch.u), f64::from(p.patch.v)], p.idepth))
            .unzip();
        let reference = TrackingReference::new(&kf0.pyramid, &pts, &depths);
        self.set_backfilled(kf0_index, kf0_id, Isometry3::identity(), &kf0_state);
        let Ok(reference) = reference else {
            return;
        };
        // The hand-over keyframe's pose relative to the first: the frames in between lie on
        // that path, so its constant-velocity interpolation is the first guess, and a result
        // far off it (more than half the baseline) is taken for a wrong basin and stops the
        // chain. Measured on a fast 320×240 render: tracked from rest alone, the first frames
        // converged to near-zero motion (0.3 mm for a 33 mm step) and the run's ATE tripled.
        let Some(kf1) = self.window.iter().find(|k| k.frame_index == handover_index) else {
            return;
        };
        let kf1_from_kf0 =
            renormalized(kf1.state.cam_from_world * kf0_state.cam_from_world.inverse());
        let baseline = kf1_from_kf0.translation.vector.norm();
        #[allow(clippy::cast_precision_loss)]
        let span = (handover_index - kf0_index) as f64;
        let after = pending
            .iter()
            .filter(|f| f.index > kf0_index && f.index < handover_index);
        let before = pending.iter().rev().filter(|f| f.index < kf0_index);
        let path = BackfillPath {
            kf0_id,
            kf0_index,
            kf0_state,
            kf0_exposure,
            kf1_from_kf0,
            baseline,
            span,
        };
        self.backfill_chain(&reference, &path, after);
        self.backfill_chain(&reference, &path, before);
    }

    /// Tracks `frames` one after the other against the first keyframe's map (see
    /// [`System::backfill_initialization`]).
    fn backfill_chain<'f>(
        &mut self,
        reference: &TrackingReference,
        path: &BackfillPath,
        frames: impl Iterator<Item = &'f crate::backlog::PendingFrame>,
    ) {
        let BackfillPath {
            kf0_id,
            kf0_index,
            kf0_state,
            kf0_exposure,
            kf1_from_kf0,
            baseline,
            span,
        } = *path;
        let mut last = Isometry3::identity();
        let mut motion = Isometry3::identity();
        for f in frames {
            let Ok(pyramid) = Pyramid::from_f32(&self.camera, &f.image()) else {
                break;
            };
            let prior = TrackingPrior {
                affine: AffineBrightness::default(),
                exposure_ratio: f.exposure / kf0_exposure,
                last_rmse: None,
            };
            // Negative before the first keyframe: the path extrapolated backwards.
            #[allow(clippy::cast_precision_loss)]
            let alpha = (f.index as f64 - kf0_index as f64) / span;
            let guess = renormalized(scale_pose(&kf1_from_kf0, alpha));
            let mut hypotheses = vec![guess];
            hypotheses.extend(motion_hypotheses(&last, &motion));
            let tracked = self.tracker.track(reference, &pyramid, &hypotheses, &prior);
            let Ok(r) = tracked else {
                break;
            };
            // The lost test without the inlier rule (the backfill's own path test below
            // guards against a wrong basin).
            let test = LossTest {
                min_inlier_fraction: 0.0,
                ..self.loss_test()
            };
            if loss_reason(&r, &test).is_some() {
                break;
            }
            let pose = renormalized(r.target_from_reference);
            let off_path = (pose.translation.vector - guess.translation.vector).norm();
            if !(off_path <= 0.5 * baseline) {
                break;
            }
            motion = renormalized(pose * last.inverse());
            last = pose;
            self.set_backfilled(f.index, kf0_id, pose, &kf0_state);
        }
    }

    /// Turns the record of an initialising frame into a tracked one.
    fn set_backfilled(
        &mut self,
        index: usize,
        reference: KeyframeId,
        frame_from_reference: Isometry3<f64>,
        reference_state: &FrameState,
    ) {
        let Some(rec) = index
            .checked_sub(self.index_offset)
            .and_then(|i| self.frames.get_mut(i))
        else {
            return;
        };
        if rec.status != FrameStatus::Initializing || rec.index != index {
            return;
        }
        rec.status = FrameStatus::Tracking;
        rec.reference = Some(reference);
        rec.frame_from_reference = frame_from_reference;
        rec.cam_from_world = renormalized(frame_from_reference * reference_state.cam_from_world);
    }

    /// Makes the first two keyframes from the initialiser and optimises them.
    fn hand_over(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
    ) -> FrameResult {
        let Some(init) = self.init.take() else {
            return self.lost(index, timestamp, LossReason::NotTracked);
        };
        let result = init.result();
        let first_pyramid = init.first().clone();
        let (t0, e0) = self.init_first_time;
        let kf0 = self.push_keyframe(
            first_pyramid,
            self.init_first_index,
            t0,
            e0,
            FrameState {
                cam_from_world: self.segment_origin,
                affine: AffineBrightness::default(),
            },
        );
        // Gauge: the first keyframe's pose and affine brightness.
        let mut h = nalgebra::DMatrix::zeros(8, 8);
        for i in 0..8 {
            h[(i, i)] = GAUGE_PRIOR;
        }
        let states = self.window_states();
        self.prior.add(&h, &nalgebra::DVector::zeros(8), &states);
        for (patch, idepth, _) in &result.points {
            let id = self.next_point_id;
            self.next_point_id += 1;
            self.active.push(ActivePoint {
                id,
                host: kf0,
                patch: *patch,
                idepth: *idepth,
                idepth_hessian: 0.0,
                idepth_prior: 0.0,
                idepth_prior_mean: *idepth,
                residuals: Vec::new(),
            });
        }
        if let Some(k) = self.window.first_mut() {
            k.points_made = result.points.len();
        }
        self.initialized = true;
        let state = FrameState {
            cam_from_world: renormalized(result.last_from_first * self.segment_origin),
            affine: result.last_affine,
        };
        self.last_motion = Isometry3::identity();
        self.make_keyframe(pyramid, index, timestamp, exposure, state, f64::NAN)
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

    /// Records a lost frame (at the last good pose); the map is not touched.
    fn lost(&mut self, index: usize, timestamp: f64, reason: LossReason) -> FrameResult {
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
    fn loss_test(&self) -> LossTest {
        LossTest {
            last_rmse: self.last_rmse,
            rmse_factor: self.config.lost_rmse_factor,
            min_inlier_fraction: self.config.min_inlier_fraction,
        }
    }

    /// A frame that failed: lost, or (past the recovery budget) the first frame of a new
    /// segment's initialisation.
    fn failed(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
        reason: LossReason,
    ) -> FrameResult {
        self.lost_streak += 1;
        if self.lost_streak <= self.config.recovery_frames {
            return self.lost(index, timestamp, reason);
        }
        self.reset_map();
        let mut r = self.initialize(pyramid, index, timestamp, exposure);
        r.loss = Some(reason);
        r
    }

    fn track_initialized(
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
    fn accept(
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
        self.spare_pyramid = Some(pyramid);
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
    fn trace_into(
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
        let geos: Vec<(KeyframeId, TraceGeometry)> = self
            .window
            .iter()
            .map(|kf| {
                let t_th = cam_from_world * kf.state.cam_from_world.inverse();
                let (a, b) =
                    AffineBrightness::transfer(kf.state.affine, affine, kf.exposure, exposure);
                (kf.id, TraceGeometry::new(&k, &t_th, a, b))
            })
            .collect();
        // Every point on its own: the parallel trace gives the same result on any number of
        // threads.
        self.immature.par_iter_mut().for_each(|p| {
            if let Some((_, geo)) = geos.iter().find(|(id, _)| *id == p.host) {
                trace(p, level, geo, &params);
            }
        });
    }

    /// Inserts a keyframe and runs the mapping: activation, BA, marginalisation, new points.
    #[allow(clippy::too_many_lines)]
    fn make_keyframe(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
        state: FrameState,
        rmse: f64,
    ) -> FrameResult {
        // The frame's segment (`build_reference` below may give up the map).
        let segment = self.segment;
        let new_id = self.push_keyframe(pyramid, index, timestamp, exposure, state);
        // Residuals of every active point into the new keyframe.
        for p in &mut self.active {
            p.residuals.push(PointResidual {
                target: new_id,
                state: ResidualState::Inlier,
                energy: 0.0,
            });
        }
        self.activate_points();
        // Window optimisation.
        let ids = self.window_ids();
        let mut states = self.window_states();
        let params = BaParams {
            iterations: self.config.ba_iterations,
            huber: self.config.huber,
            affine_prior: self.affine_prior(),
            lambda: 1e-4,
            project_gauge: true,
            force_accept: false,
            first_estimate_jacobians: self.config.first_estimate_jacobians,
        };
        {
            let frames = problem_frames(&self.window);
            optimize(
                &ids,
                &frames,
                &mut states,
                &mut self.active,
                &self.prior,
                &params,
                &mut self.scratch,
            );
        }
        for (k, s) in self.window.iter_mut().zip(&states) {
            k.state = *s;
        }
        self.update_keyframe_poses();
        // Outliers: points behind their host or without an inlier residual go.
        self.active
            .retain(|p| p.idepth > 1e-5 && p.idepth.is_finite() && p.inliers() > 0);
        for p in &mut self.active {
            p.residuals
                .retain(|r| r.state != ResidualState::OutOfBounds);
        }
        // Keyframes to marginalise (decided with the new keyframe in the window).
        let flagged = self.flag_keyframes();
        let flagged_ids: Vec<KeyframeId> = flagged.iter().map(|&i| self.window[i].id).collect();
        self.marginalize_points(new_id, &flagged_ids);
        for id in &flagged_ids {
            self.marginalize_keyframe(*id);
        }
        // New immature points on the new keyframe.
        self.make_immature_points(new_id);
        self.build_reference();
        self.frames_since_keyframe = 0;
        self.last_frame_from_kf = Isometry3::identity();
        self.last_affine = AffineBrightness::default();
        let cam_from_world = self
            .window
            .iter()
            .find(|k| k.id == new_id)
            .map_or(state.cam_from_world, |k| k.state.cam_from_world);
        self.last_world_from_cam = cam_from_world.inverse();
        self.last_good_index = index;
        let rec = FrameRecord {
            index,
            timestamp,
            status: FrameStatus::Tracking,
            reference: Some(new_id),
            frame_from_reference: Isometry3::identity(),
            cam_from_world,
            is_keyframe: true,
            segment,
        };
        let mut r = self.record(rec);
        r.tracking_rmse = rmse;
        r
    }

    fn update_keyframe_poses(&mut self) {
        for kf in &self.window {
            if let Some(p) = self.keyframe_poses.iter_mut().rev().find(|p| p.id == kf.id) {
                p.world_from_cam = kf.state.cam_from_world.inverse();
            }
        }
    }

    fn flag_keyframes(&self) -> Vec<usize> {
        let Some(newest) = self.window.last() else {
            return Vec::new();
        };
        let infos: Vec<WindowFrameInfo> = self
            .window
            .iter()
            .map(|k| {
                let hosted = self.active.iter().filter(|p| p.host == k.id).count()
                    + self.immature.iter().filter(|p| p.host == k.id).count();
                #[allow(clippy::cast_precision_loss)]
                let remaining = if k.points_made == 0 {
                    1.0
                } else {
                    hosted as f64 / k.points_made as f64
                };
                let (a, _) = AffineBrightness::transfer(
                    k.state.affine,
                    newest.state.affine,
                    k.exposure,
                    newest.exposure,
                );
                WindowFrameInfo {
                    centre: k.centre(),
                    points_remaining: remaining,
                    log_affine_to_newest: a.ln().abs(),
                }
            })
            .collect();
        frames_to_marginalize(&infos, &self.config)
    }

    /// Marginalises (or drops) the points that leave: those hosted in a flagged keyframe and
    /// those whose residual into the newest keyframe left the image.
    fn marginalize_points(&mut self, newest: KeyframeId, flagged: &[KeyframeId]) {
        let mut leaving = Vec::new();
        let mut staying = Vec::with_capacity(self.active.len());
        for p in self.active.drain(..) {
            let host_goes = flagged.contains(&p.host);
            let left_view = p.host != newest && !p.residuals.iter().any(|r| r.target == newest);
            if host_goes || left_view {
                leaving.push(p);
            } else {
                staying.push(p);
            }
        }
        self.active = staying;
        if leaving.is_empty() {
            return;
        }
        let min_h = self.config.min_idepth_hessian_marginalize;
        let (good, _dropped): (Vec<ActivePoint>, Vec<ActivePoint>) = leaving
            .into_iter()
            .partition(|p| p.inliers() >= 2 && p.idepth_hessian > min_h);
        let mut good = good;
        for p in &good {
            if let Some(w) = self.world_point(p) {
                self.marginalized_points.push(w);
            }
        }
        if good.is_empty() {
            return;
        }
        let ids = self.window_ids();
        let states = self.window_states();
        let frames = problem_frames(&self.window);
        let mut reduced = self.scratch.take_spare();
        reduced.share_buffer_from(&mut self.scratch);
        let first_estimates = (self.config.first_estimate_jacobians
            && self.prior.ids() == ids.as_slice())
        .then(|| self.prior.linearization_points().to_vec());
        let fej_used = first_estimates.is_some();
        linearize_window(
            &ids,
            &frames,
            &states,
            first_estimates.as_deref(),
            &mut good,
            self.config.huber,
            StatePolicy::Keep { penalty: 0.0 },
            &mut reduced,
        );
        self.scratch.share_buffer_from(&mut reduced);
        // With first-estimate Jacobians the marginal information (H, g) is linearised at the
        // prior's points and enters whole, as in DSO. Without them only its Hessian enters,
        // as a quadratic centred on the current estimate: a gradient evaluated off the first
        // estimates pulls the window along the weakly observed scale and gauge directions
        // (measured: scale runaway within 60 frames).
        let w = self.config.marginalization_weight;
        let h = &reduced.h * w;
        let g: nalgebra::DVector<f64> = if self.config.keep_marginal_gradient && fej_used {
            &reduced.g * w
        } else {
            nalgebra::DVector::zeros(reduced.g.len())
        };
        if h.iter().all(|v| v.is_finite()) && g.iter().all(|v| v.is_finite()) {
            self.prior.add(&h, &g, &states);
        }
        self.scratch.put_spare(reduced);
    }

    fn marginalize_keyframe(&mut self, id: KeyframeId) {
        let states = self.window_states();
        self.prior.marginalize_frame(id, &states);
        if let Some(pos) = self.window.iter().position(|k| k.id == id) {
            let gone = self.window.remove(pos);
            self.spare_pyramid.get_or_insert(gone.pyramid);
        }
        for p in &mut self.active {
            p.residuals.retain(|r| r.target != id);
        }
        self.active.retain(|p| p.host != id);
        self.immature.retain(|p| p.host != id);
    }

    /// World coordinates of an active point.
    fn world_point(&self, p: &ActivePoint) -> Option<[f32; 3]> {
        let host = self.window.iter().find(|k| k.id == p.host)?;
        let x = self.camera.unproject(
            Point2::new(f64::from(p.patch.u), f64::from(p.patch.v)),
            1.0 / p.idepth,
        );
        let w = host.state.cam_from_world.inverse() * nalgebra::Point3::from(x);
        #[allow(clippy::cast_possible_truncation)]
        Some([w.x as f32, w.y as f32, w.z as f32])
    }

    fn make_immature_points(&mut self, host: KeyframeId) {
        let Some(kf) = self.window.iter_mut().find(|k| k.id == host) else {
            return;
        };
        let Ok(pixels) = self.selector.select(&kf.pyramid) else {
            return;
        };
        let level = &kf.pyramid.levels()[0];
        let mut made = 0;
        for px in pixels {
            #[allow(clippy::cast_precision_loss)]
            let Some(patch) = crate::points::HostPatch::read(
                level,
                px.x as f32,
                px.y as f32,
                self.config.gradient_weight_c2,
            ) else {
                continue;
            };
            self.immature.push(ImmaturePoint::new(
                self.next_point_id,
                host,
                patch,
                px.block_factor,
            ));
            self.next_point_id += 1;
            made += 1;
        }
        kf.points_made += made;
    }

    /// Activates immature points of the older keyframes into the window (DSO
    /// `activatePointsMT`): spread over the newest keyframe by an adaptive minimum distance,
    /// each optimised in inverse depth against the window before it joins.
    #[allow(clippy::too_many_lines)]
    fn activate_points(&mut self) {
        let Some(newest) = self.window.last() else {
            return;
        };
        let newest_id = newest.id;
        let wanted = self.config.active_points;
        // Adapt the minimum distance (DSO's currentMinActDist).
        let have = self.active.len();
        if have < wanted * 2 / 3 {
            self.activation_distance -= 0.8;
        } else if have < wanted * 9 / 10 {
            self.activation_distance -= 0.4;
        } else if have > wanted * 3 / 2 {
            self.activation_distance += 0.8;
        } else if have > wanted {
            self.activation_distance += 0.4;
        }
        self.activation_distance = self.activation_distance.clamp(1.0, 16.0);
        let cell = self.activation_distance;
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let (gw, gh) = (
            (self.camera.width as f64 / cell).ceil() as usize + 1,
            (self.camera.height as f64 / cell).ceil() as usize + 1,
        );
        let mut occupied = vec![false; gw * gh];
        let newest_state = newest.state;
        let cell_of = |u: f64, v: f64| -> Option<usize> {
            if !(u >= 0.0 && v >= 0.0) {
                return None;
            }
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let (cx, cy) = ((u / cell) as usize, (v / cell) as usize);
            (cx < gw && cy < gh).then_some(cy * gw + cx)
        };
        for p in &self.active {
            if let Some((u, v, _)) =
                self.project_into(p.host, p.patch.u, p.patch.v, p.idepth, &newest_state)
            {
                if let Some(c) = cell_of(u, v) {
                    occupied[c] = true;
                }
            }
        }
        let ids = self.window_ids();
        let states = self.window_states();
        let frames = problem_frames(&self.window);
        let models = PairModels::new(&frames, &states, None);
        let min_q = self.config.min_trace_quality;
        let max_i = self.config.max_activation_interval;
        let mut keep = Vec::with_capacity(self.immature.len());
        let mut activated = Vec::new();
        let immature = std::mem::take(&mut self.immature);
        let energy_limit = 8.0 * f64::from(self.config.trace_outlier_energy) * 1.2;
        for p in immature {
            if p.host == newest_id
                || !p.is_activatable(min_q, max_i)
                || activated.len() + have >= wanted + wanted / 4
            {
                let drop = matches!(p.status, crate::points::TraceStatus::OutOfBounds)
                    && p.outliers_in_a_row >= 2;
                if !drop {
                    keep.push(p);
                }
                continue;
            }
            let Some(h) = ids.iter().position(|&i| i == p.host) else {
                continue;
            };
            let proj = {
                let t_nh = newest_state.cam_from_world * states[h].cam_from_world.inverse();
                let x = self.camera.unproject(
                    Point2::new(f64::from(p.patch.u), f64::from(p.patch.v)),
                    1.0 / p.idepth_best,
                );
                let y = t_nh * nalgebra::Point3::from(x);
                self.camera.project(&y.coords)
            };
            let Some(uv) = proj else {
                continue; // behind the newest camera: drop
            };
            let Some(c) = cell_of(uv.x, uv.y) else {
                continue; // outside the newest image: it left the view
            };
            if occupied[c] {
                keep.push(p);
                continue;
            }
            // Optimise the inverse depth against every other window keyframe.
            let mut d = p.idepth_best;
            let mut h_dd = 0.0;
            let mut inliers = 0;
            for _ in 0..ACTIVATION_ITERATIONS {
                let (mut hs, mut gs, mut n_in) = (0.0, 0.0, 0);
                for (t, _) in ids.iter().enumerate() {
                    if t == h {
                        continue;
                    }
                    #[allow(clippy::cast_possible_truncation)]
                    let Some(lin) = linearize_residual(
                        &p.patch,
                        d as f32,
                        frames[t].level,
                        models.warp(h, t),
                        states[h].affine.b as f32,
                        self.config.huber,
                    ) else {
                        continue;
                    };
                    if lin.energy > energy_limit {
                        continue;
                    }
                    hs += lin.h_dd;
                    gs += lin.g_d;
                    n_in += 1;
                }
                h_dd = hs;
                inliers = n_in;
                if !(hs > 1e-9) {
                    break;
                }
                d = (d - gs / hs).max(1e-6);
            }
            if inliers == 0 || h_dd < self.config.min_idepth_hessian_activate || !d.is_finite() {
                continue; // drop: not constrained or not seen
            }
            occupied[c] = true;
            let residuals = ids
                .iter()
                .filter(|&&t| t != p.host)
                .map(|&t| PointResidual {
                    target: t,
                    state: ResidualState::Inlier,
                    energy: 0.0,
                })
                .collect();
            activated.push(ActivePoint {
                id: p.id,
                host: p.host,
                patch: p.patch,
                idepth: d,
                idepth_hessian: h_dd,
                idepth_prior: 0.0,
                idepth_prior_mean: d,
                residuals,
            });
        }
        self.immature = keep;
        self.active.extend(activated);
    }

    /// Projects host pixel `(u, v)` with `idepth` into a camera of state `target`.
    fn project_into(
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

    /// The coarse tracker's reference: every active point projected into the newest keyframe.
    fn build_reference(&mut self) {
        self.reference = self
            .window
            .len()
            .checked_sub(1)
            .and_then(|newest| self.reference_for(newest));
        if self.reference.is_none() {
            // Nothing to track against: start over (a new initialisation).
            self.reset_map();
        }
    }

    /// A tracking reference on the window's keyframe at `pos`: the active points seen in it
    /// (hosted there or with an inlier residual into it), projected into it.
    fn reference_for(&self, pos: usize) -> Option<TrackingReference> {
        let kf = self.window.get(pos)?;
        let state = kf.state;
        let mut pts = Vec::with_capacity(self.active.len());
        let mut depths = Vec::with_capacity(self.active.len());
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
        TrackingReference::new(&kf.pyramid, &pts, &depths).ok()
    }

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

    /// World coordinates of every point: marginalised ones and the active ones.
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
