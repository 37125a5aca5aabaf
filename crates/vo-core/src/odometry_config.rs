//! One typed configuration of the whole odometry ([`OdometryConfig`]), with presets.
//!
//! `default` follows DSO's preset 0 (`util/settings.cpp`); `fast` follows its preset 2 at the
//! input resolution (fewer points, a smaller window, fewer BA iterations). Intensities are in
//! 0–255 units, pixels are level-0 pixels unless a field says otherwise. Nothing here is a
//! global: a [`crate::system::System`] owns its copy.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::config::{SelectionConfig, TrackerConfig};
use crate::error::{Result, VoError};

/// The fast preset's pixel budget: DSO's `preset=2/3` resolution, 424×320.
pub const FAST_WORKING_PIXELS: usize = 424 * 320;

/// Everything the odometry can be tuned by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryConfig {
    /// The coarse (frame-to-keyframe) tracker.
    pub tracker: TrackerConfig,
    /// Pixel selection for new immature points on each keyframe. Its `target_points` is DSO's
    /// `setting_desiredImmatureDensity` (1500; fast 600).
    pub selection: SelectionConfig,
    /// Active points wanted in the whole window (DSO `setting_desiredPointDensity`: 2000; fast 800).
    pub active_points: usize,
    /// Fewest keyframes kept when marginalising (DSO `setting_minFrames`: 5; fast 4).
    pub min_keyframes: usize,
    /// Window size (DSO `setting_maxFrames`: 7; fast 6).
    pub max_keyframes: usize,
    /// Gauss–Newton/LM iterations of the window per keyframe (DSO 6; fast 4).
    pub ba_iterations: usize,
    /// Huber threshold of the photometric residual (9).
    pub huber: f32,
    /// `c²` of the gradient weight `sqrt(c² / (c² + |∇I|²))` (50²).
    pub gradient_weight_c2: f32,
    /// Per-pixel energy bound of immature-point tracing (DSO `setting_outlierTH` = 12²; ×8 per
    /// point).
    pub trace_outlier_energy: f32,
    /// Epipolar search length when the far end of the depth interval is unknown, as a fraction
    /// of `width + height` (DSO `setting_maxPixSearch` = 0.027).
    pub max_pixel_search: f32,
    /// A traced point may be activated only with quality (second best / best energy) above this
    /// (3).
    pub min_trace_quality: f32,
    /// ... and an uncertainty interval shorter than this along the epipolar line, pixels (8).
    pub max_activation_interval: f32,
    /// Traces shorter than this are skipped (interval already small), pixels (1.5).
    pub trace_slack_interval: f32,
    /// Fewest idepth Hessian of a point being activated (DSO `setting_minIdepthH_act` = 100).
    pub min_idepth_hessian_activate: f64,
    /// Fewest idepth Hessian of a point being marginalised rather than dropped (50).
    pub min_idepth_hessian_marginalize: f64,
    /// Weight of the marginalisation prior (DSO `setting_margWeightFac` = 0.25).
    pub marginalization_weight: f64,
    /// Linearise the window's residuals at the keyframes' first estimates (DSO's FEJ: the
    /// geometric and affine Jacobian factors at each keyframe's state when it entered the
    /// window, residuals and image gradients at the current state) instead of at their current
    /// states. Then the window and its marginalisation prior share one linearisation point per
    /// keyframe, and the rigid gauge stays in the null space of what is marginalised.
    pub first_estimate_jacobians: bool,
    /// Delete a residual once a BA ends with it above its target keyframe's energy threshold,
    /// as DSO does, instead of keeping it to be classified again at the next BA (off, the
    /// default). The residual into the newest keyframe is kept either way: without it the
    /// point would count as having left the view and be marginalised at once (deleting that
    /// one too moved runs both ways, `bench/results/vo_dso_peer.md`). On, consecutive
    /// keyframes' final relative rotations are 8 % closer to the truth (27 clean runs, the
    /// same on each third of them), but the ATE moves by the runs' own noise: geometric mean
    /// ×0.96 over those 27 runs, ×1.00 over the 18 of `vo_dso_rules.md`, ×1.05 / ×0.94 /
    /// ×1.06 / ×1.02 on `vo.md`'s 640×480, 704×528, 320×240 and 192×144 inputs. Not the
    /// default until it is measured to help.
    pub drop_outlier_residuals: bool,
    /// Keep the gradient of the marginalised points' information in the prior (DSO does);
    /// when off, the prior gets their Hessian only, centred on the current estimate. Ignored
    /// without [`OdometryConfig::first_estimate_jacobians`]: then the gradient is taken at
    /// other linearisation points than the prior's, and the window's scale ran away within
    /// 60 frames (measured).
    pub keep_marginal_gradient: bool,
    /// A keyframe leaves the window when fewer than this fraction of its points remain (0.05).
    pub min_points_remaining: f64,
    /// ... or its brightness differs from the newest by more than this in `|log a|` (0.7).
    pub max_log_affine_in_window: f64,
    /// Prior on each keyframe's `a` (Hessian weight toward 0). DSO: 10¹² with exposure times
    /// (practically fixed), 0 without. Applied when exposures are known.
    pub affine_prior_a: f64,
    /// Prior on each keyframe's `b`, likewise (DSO 10⁸).
    pub affine_prior_b: f64,
    /// The same priors when no exposure times are known (0: free, DSO mode 1; small values
    /// keep an untextured window from drifting).
    pub affine_prior_a_uncalibrated: f64,
    /// See [`OdometryConfig::affine_prior_a_uncalibrated`].
    pub affine_prior_b_uncalibrated: f64,
    /// Keyframe rule: `kfGlobalWeight` (1). Larger makes keyframes more frequent.
    pub keyframe_weight: f64,
    /// A keyframe is also made when the tracking RMSE exceeds this multiple of the first RMSE
    /// tracked against the current keyframe (2).
    pub keyframe_rmse_factor: f64,
    /// Frames after which a keyframe is made regardless (0 = never). DSO has none.
    pub max_frames_between_keyframes: usize,
    /// Initialisation: weight of the regulariser pulling point inverse depths toward 1 and the
    /// translation toward 0 before the snap.
    pub init_regularizer: f64,
    /// Initialisation: the regulariser is released ("snap") once the regularised state has
    /// moved `sqrt(|t|² + mean (d − 1)²) > this` (translation in mean depths, inverse depths
    /// `d` pulled toward 1): DSO's `α_W (Σ(d−1)² + N|t|²) > α_K N`, i.e. `sqrt(α_K / α_W)` =
    /// 2.5 / 150. A translation-only test (`|t|` > 0.02) never fired on the hard suite's open
    /// scene (8 m deep, turning): the regulariser held `|t|` under 0.018 while the RMSE grew
    /// to 12, and the first 60 frames were lost to a failed try.
    pub init_snap_threshold: f64,
    /// Initialisation: ... or once the regularised fit's RMSE has grown to this multiple of
    /// the first frame's (1.5): the regulariser is then fighting the data. On the hard suite's
    /// open scene at 320×240 without its vignette file the snap energy hovered just under its
    /// threshold for 14 frames while the RMSE climbed from 3.7 to 10.2, and the late snap
    /// settled 1.07 m off; with this rule 14.6 mm.
    pub init_snap_rmse_rise: f64,
    /// Initialisation: the translation (in mean depths) a try must have reached when it is
    /// checked, [`OdometryConfig::init_frames_after_snap`] frames after the snap (0.02).
    pub init_snap_translation: f64,
    /// Initialisation: frames tracked after the snap before the hand-over to the window (5).
    pub init_frames_after_snap: usize,
    /// Initialisation: a try is abandoned (and restarted on the current frame) after this many
    /// frames without a snap.
    pub init_max_frames: usize,
    /// Initialisation: RMSE above which the initial two-frame solution is rejected.
    pub init_max_rmse: f64,
    /// Tracking: a frame is lost when its RMSE exceeds this multiple of the last good frame's.
    pub lost_rmse_factor: f64,
    /// Tracking: ... or when fewer than this fraction of the residuals inside the frame end as
    /// inliers (within the tracker's nominal cutoff) (0.5; see [`crate::track::loss`]). Good
    /// frames have nearly all: 0.995 at the 5th percentile on the hard suite's 320×240 `mild`
    /// room; a black frame none.
    pub min_inlier_fraction: f64,
    /// Recovery: lost frames re-tracked against the recent keyframes before the map is given
    /// up and a new trajectory segment initialised (30, a second at 30 Hz: a 320×240 render
    /// re-tracks into its old map after 20 black frames; 0 reinitialises on the first lost
    /// frame).
    pub recovery_frames: usize,
    /// Recovery: how many of the newest keyframes a lost frame is re-tracked against (2).
    pub recovery_keyframes: usize,
    /// Ingestion: a pixel more than this above all eight neighbours, or below all of them, is
    /// an impulse and replaced by its 3×3 median before anything else sees the frame (40, in
    /// 0–255 units; 0 turns the filter off; see [`crate::impulse`]).
    pub impulse_threshold: f32,
    /// Ingestion: the impulse filter replaces pixels only in a frame where at least this
    /// fraction of the pixels is flagged (5e-4); a frame with fewer is left as it is. Clean
    /// renders flag at most 0.018 % of their pixels (54 in a frame of the `ideal` room s3;
    /// genuine local extrema: stars, specular dots), the `paper` and `hard` suites'
    /// salt-and-pepper inputs 0.3–0.4 %. Replacing a clean frame's few extrema changed nothing
    /// systematic but perturbed the runs (18 clean 640×480 runs: per-run ATE ratios 0.64–2.2,
    /// geometric mean 1.05; `bench/results/vo_robustness_cost.md`). 0 filters every flagged
    /// pixel.
    pub impulse_min_fraction: f64,
    /// Ingestion: frames with more pixels than this are reduced by pixel area to the working
    /// size [`crate::resample::working_size`] (aspect kept, sides multiples of 8) after the
    /// impulse filter and before anything else; poses and points are unaffected (the camera
    /// is scaled with the frame). 0 keeps the input resolution (default); the fast preset
    /// uses DSO's 424·320 (640×480 → 424×320, as DSO's `preset=2/3`).
    pub max_working_pixels: usize,
    /// Keep the world position of every marginalised point for [`crate::System::points`]
    /// (the map; default). That is 12 bytes a point, about 1500 points a keyframe, so memory
    /// grows with the sequence's length (+13 MB of peak RSS over 3000 frames of a 160×120
    /// room, measured); a streaming run that never asks for the map turns it off and stays
    /// flat. Off, `points` returns the window's active points only. Trajectories do not depend
    /// on it.
    pub keep_map_points: bool,
    /// Give up an older keyframe's immature points at each activation once their last trace
    /// was an outlier or left the image, or their depth interval never closed (DSO's rule; see
    /// [`crate::points::ImmaturePoint::is_hopeless`]; on by default). Off, they stay until
    /// they leave the image twice in a row, so a keyframe whose active points are all gone
    /// keeps 5 %+ of its points as immature ones that cannot activate and stays in the window
    /// 100–230 frames (DSO: 20–60); on, the window is DSO's in span and shape
    /// (`bench/results/vo_dso_peer.md`). On super-resolved frames of the `hard` suite's
    /// `mild` camera the long window lets the map's scale collapse (room s2 at 192×144 →
    /// 704×528: 0.10–0.41 m off with every frame reported tracked, 20–70 mm with the rule; 10
    /// of 144 super-resolved runs more than 5 cm off without it, 3 with it;
    /// `bench/results/table2_hard.md`). It costs a little on clean renders (ATE ×1.09–1.22
    /// by suite, `vo.md`) and 10–19 % of the frame rate (`vo_speed.md`).
    pub prune_immature: bool,
    /// Lowest inverse depth an active point may take, in units of the map's initial mean
    /// inverse depth (the initialisation scales that to 1). 0 (the default) keeps points in
    /// front of infinity, as DSO does: a step that pushes a point's inverse depth to or below
    /// zero removes the point. Negative values let a distant point's estimate pass beyond
    /// infinity by that much and stay, so that noise on points 50–60 m away (inverse depth
    /// ≈ 0.1 here) does not remove the ones estimated too far while keeping those estimated
    /// too near. Measured with −0.2: on the old renders (before the renderer fix `23ed92c`,
    /// `bench/results/vo_min_idepth.md`) it helped on 18 clean 640×480 runs (median
    /// 0.034 → 0.028 %); on the new renders it is neutral there (geometric mean ×0.96, median
    /// 0.010 → 0.009 %, `vo_dso_rules.md`) and on the `ideal` 704×528 and the `paper`
    /// 320×240 / 192×144 inputs (×1.05 / 0.92 / 1.08, `vo_min_idepth_suites.md`). Not the
    /// default until it is measured to help.
    pub min_idepth: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self::preset_default()
    }
}

impl OdometryConfig {
    /// DSO's preset 0.
    #[must_use]
    pub fn preset_default() -> Self {
        Self {
            tracker: TrackerConfig::default(),
            selection: SelectionConfig {
                target_points: 1500,
                ..SelectionConfig::default()
            },
            active_points: 2000,
            min_keyframes: 5,
            max_keyframes: 7,
            ba_iterations: 6,
            huber: 9.0,
            gradient_weight_c2: 50.0 * 50.0,
            trace_outlier_energy: 12.0 * 12.0,
            max_pixel_search: 0.027,
            min_trace_quality: 3.0,
            max_activation_interval: 8.0,
            trace_slack_interval: 1.5,
            min_idepth_hessian_activate: 100.0,
            min_idepth_hessian_marginalize: 50.0,
            marginalization_weight: 0.25,
            first_estimate_jacobians: true,
            keep_marginal_gradient: true,
            drop_outlier_residuals: false,
            min_points_remaining: 0.05,
            max_log_affine_in_window: 0.7,
            affine_prior_a: 1e12,
            affine_prior_b: 1e8,
            affine_prior_a_uncalibrated: 0.0,
            affine_prior_b_uncalibrated: 0.0,
            keyframe_weight: 1.0,
            keyframe_rmse_factor: 2.0,
            max_frames_between_keyframes: 0,
            init_regularizer: 150.0 * 150.0,
            init_snap_threshold: 2.5 / 150.0,
            init_snap_rmse_rise: 1.5,
            init_snap_translation: 0.02,
            init_frames_after_snap: 5,
            init_max_frames: 60,
            init_max_rmse: 12.0,
            lost_rmse_factor: 3.0,
            min_inlier_fraction: 0.5,
            recovery_frames: 30,
            recovery_keyframes: 2,
            impulse_threshold: 40.0,
            impulse_min_fraction: 5e-4,
            max_working_pixels: 0,
            keep_map_points: true,
            prune_immature: true,
            min_idepth: 0.0,
        }
    }

    /// DSO's preset 2 (its "fast" setting): fewer points and keyframes, fewer iterations, and
    /// frames reduced to about 424×320 pixels.
    #[must_use]
    pub fn preset_fast() -> Self {
        let d = Self::preset_default();
        Self {
            selection: SelectionConfig {
                target_points: 600,
                ..d.selection
            },
            active_points: 800,
            min_keyframes: 4,
            max_keyframes: 6,
            ba_iterations: 4,
            max_working_pixels: FAST_WORKING_PIXELS,
            ..d
        }
    }

    /// A preset by name (`"default"` or `"fast"`).
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] for an unknown name.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "default" => Ok(Self::preset_default()),
            "fast" => Ok(Self::preset_fast()),
            other => Err(VoError::InvalidArgument(format!(
                "unknown odometry preset {other:?}; expected \"default\" or \"fast\""
            ))),
        }
    }

    /// The floor the window applies to inverse depths: [`OdometryConfig::min_idepth`], or
    /// 10⁻⁶ for 0 (strictly in front of infinity).
    #[must_use]
    pub fn idepth_floor(&self) -> f64 {
        if self.min_idepth < 0.0 {
            self.min_idepth
        } else {
            1e-6
        }
    }

    /// Active points whose inverse depth is not above this after a window optimisation are
    /// removed: [`OdometryConfig::min_idepth`] (a point held at the floor goes), or 10⁻⁵ for 0.
    #[must_use]
    pub fn idepth_keep_above(&self) -> f64 {
        if self.min_idepth < 0.0 {
            self.min_idepth
        } else {
            1e-5
        }
    }

    /// Checks every range.
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] naming the offending field.
    pub fn validate(&self) -> Result<()> {
        self.tracker.validate()?;
        self.selection.validate()?;
        let bad = |what: &str| Err(VoError::InvalidArgument(format!("odometry config: {what}")));
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if self.active_points == 0 {
            return bad("active_points must be positive");
        }
        if self.min_keyframes < 2 || self.max_keyframes < self.min_keyframes {
            return bad("need 2 <= min_keyframes <= max_keyframes");
        }
        if self.max_keyframes > 16 {
            return bad("max_keyframes must be at most 16");
        }
        if self.ba_iterations == 0 {
            return bad("ba_iterations must be positive");
        }
        if !(self.min_idepth.is_finite() && (-1.0..=0.0).contains(&self.min_idepth)) {
            return bad("min_idepth must be in [-1, 0]");
        }
        if ![
            f64::from(self.huber),
            f64::from(self.gradient_weight_c2),
            f64::from(self.trace_outlier_energy),
            f64::from(self.max_pixel_search),
            f64::from(self.min_trace_quality),
            f64::from(self.max_activation_interval),
            f64::from(self.trace_slack_interval),
            self.keyframe_weight,
            self.keyframe_rmse_factor,
            self.init_snap_threshold,
            self.init_snap_rmse_rise,
            self.init_snap_translation,
            self.init_max_rmse,
            self.lost_rmse_factor,
        ]
        .into_iter()
        .all(positive)
        {
            return bad("thresholds and weights must be finite and positive");
        }
        if ![
            self.min_idepth_hessian_activate,
            self.min_idepth_hessian_marginalize,
            self.marginalization_weight,
            self.min_points_remaining,
            self.max_log_affine_in_window,
            self.affine_prior_a,
            self.affine_prior_b,
            self.affine_prior_a_uncalibrated,
            self.affine_prior_b_uncalibrated,
            self.init_regularizer,
        ]
        .into_iter()
        .all(non_negative)
        {
            return bad("priors and fractions must be finite and non-negative");
        }
        if !(0.0..=1.0).contains(&self.min_inlier_fraction) {
            return bad("min_inlier_fraction must be in [0, 1]");
        }
        if !(self.impulse_threshold.is_finite() && self.impulse_threshold >= 0.0) {
            return bad("impulse_threshold must be finite and non-negative (0: off)");
        }
        if !(0.0..1.0).contains(&self.impulse_min_fraction) {
            return bad("impulse_min_fraction must be in [0, 1)");
        }
        if self.recovery_keyframes == 0 {
            return bad("recovery_keyframes must be positive");
        }
        if self.init_max_frames < 2 {
            return bad("init_max_frames must be at least 2");
        }
        Ok(())
    }
}
