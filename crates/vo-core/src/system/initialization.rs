//! Initialisation and the hand-over to the window: the two-frame initialiser runs until its
//! snap and check pass, the first two keyframes and their points start the map, and the
//! frames seen while initialising get poses on the path between them (the backfill).

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::Isometry3;

use crate::frame::{FrameRecord, FrameState, FrameStatus, KeyframeId};
use crate::geometry::{renormalized, scale_pose};
use crate::init::{InitProgress, Initializer};
use crate::photometric::AffineBrightness;
use crate::points::ActivePoint;
use crate::pyramid::Pyramid;
use crate::track::{
    loss_reason, motion_hypotheses, LossReason, LossTest, TrackingPrior, TrackingReference,
};

use super::{FrameResult, System};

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

/// Gauge prior on the first keyframe.
const GAUGE_PRIOR: f64 = 1e10;

impl System {
    pub(super) fn initialize(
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

    pub(super) fn start_init(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
    ) {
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
    pub(super) fn backfill_initialization(&mut self, handover_index: usize) {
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
    pub(super) fn set_backfilled(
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
    pub(super) fn hand_over(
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
                // Room for a residual into every other keyframe the window can hold (one
                // joins per keyframe): the list never grows again.
                residuals: Vec::with_capacity(self.config.max_keyframes + 1),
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
}
