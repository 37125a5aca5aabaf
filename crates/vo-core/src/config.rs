//! Typed configuration of the front end, with DSO's defaults (`util/settings.cpp`, preset 0).
//!
//! Intensities are in **0–255 units** throughout the engine (DSO's); every threshold below that
//! carries an intensity is in those units.

use crate::error::{Result, VoError};

/// Largest number of pyramid levels (DSO's `PYR_LEVELS`).
pub const MAX_PYRAMID_LEVELS: usize = 6;
/// Fewest pyramid levels the tracker accepts (DSO "will probably segfault" below this).
pub const MIN_PYRAMID_LEVELS: usize = 3;
/// A level is halved again only while it has more pixels than this.
///
/// DSO's rule has 5000, which stops 320×240 and 640×480 at an 80×60 coarsest level (three
/// and four levels) but halves 704×528 down to 44×33. At the `hard` suite's speed (about
/// 1 m/s, twice the usual rotation) the 80×60 level's basin was too small: the hard room at
/// 320×240 lost its map within 70 frames (10 % of the path) even on clean frames, while
/// 704×528 and 192×144 (48×36) kept to millimetres. With 2400, 80×60 halves to 40×30 and the
/// clean 320×240 run kept 0.02 % (2026-12-21, `bench/results/vo_hard.md`).
pub const MIN_PIXELS_TO_HALVE: usize = 2400;

/// Parameters of gradient-threshold pixel selection (DSO `PixelSelector2`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectionConfig {
    /// Number of points wanted (DSO `setting_desiredPointDensity` = 2000).
    pub target_points: usize,
    /// Side of the square blocks of the adaptive gradient threshold, pixels (32).
    pub threshold_block: usize,
    /// Quantile of the block's |∇I| histogram used as its base threshold (0.5: the median).
    pub histogram_quantile: f32,
    /// Added to the quantile, intensity units per pixel (7; 3 for ideal synthetic images).
    pub threshold_offset: f32,
    /// Gradient magnitudes are clamped here when binned, intensity units per pixel (48).
    pub histogram_max: usize,
    /// Threshold factor per coarser fallback level (0.75).
    pub downweight_per_level: f32,
    /// Initial block size of the hierarchical selection ("potential"). `None` starts from
    /// `sqrt(w·h / target_points)`, where a fully textured image lands; DSO starts at 3 on its
    /// first keyframe and then carries the last value over.
    pub initial_block: Option<usize>,
    /// Rounds of block-size adaptation towards the target count (5).
    pub max_adaptations: usize,
    /// Seed of the random directions and the final subsampling (DSO's `srand(3141592)`).
    pub seed: u64,
}

impl Default for SelectionConfig {
    fn default() -> Self {
        Self {
            target_points: 2000,
            threshold_block: 32,
            histogram_quantile: 0.5,
            threshold_offset: 7.0,
            histogram_max: 48,
            downweight_per_level: 0.75,
            initial_block: None,
            max_adaptations: 5,
            seed: 3_141_592,
        }
    }
}

impl SelectionConfig {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] naming the offending field.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str| {
            Err(VoError::InvalidArgument(format!(
                "selection config: {what}, got {self:?}"
            )))
        };
        if self.target_points == 0 {
            return bad("target_points must be positive");
        }
        if self.threshold_block < 4 {
            return bad("threshold_block must be at least 4");
        }
        if !(self.histogram_quantile > 0.0 && self.histogram_quantile < 1.0) {
            return bad("histogram_quantile must be in (0, 1)");
        }
        if !(self.threshold_offset.is_finite() && self.threshold_offset >= 0.0) {
            return bad("threshold_offset must be finite and non-negative");
        }
        if self.histogram_max == 0 || self.initial_block == Some(0) {
            return bad("histogram_max and initial_block must be positive");
        }
        if !(self.downweight_per_level > 0.0 && self.downweight_per_level <= 1.0) {
            return bad("downweight_per_level must be in (0, 1]");
        }
        Ok(())
    }
}

/// Parameters of the coarse tracker (DSO `CoarseTracker`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// LM iteration budget per pyramid level, finest first (DSO `{10, 20, 50, 50, 50}`).
    pub max_iterations: [usize; MAX_PYRAMID_LEVELS],
    /// Huber threshold, intensity units (9).
    pub huber: f32,
    /// Residuals above this count as saturated (constant energy), intensity units (20).
    pub cutoff: f32,
    /// When more than this fraction of residuals saturate, the cutoff doubles and the level
    /// repeats (0.6).
    pub saturated_fraction_raise: f32,
    /// The cutoff is raised at most to this multiple of [`TrackerConfig::cutoff`] (50).
    pub max_cutoff_factor: f32,
    /// Squared constant of the gradient-dependent weight `sqrt(c² / (c² + |∇I|²))` (50²).
    pub gradient_weight_c2: f32,
    /// Initial LM damping (0.01).
    pub lambda_initial: f64,
    /// Damping factor after an accepted step (0.5).
    pub lambda_accept: f64,
    /// Damping factor after a rejected step (4).
    pub lambda_reject: f64,
    /// Below this damping the step is extrapolated by `(limit / λ)^¼` (DSO: 0.001).
    pub lambda_extrapolation_limit: f64,
    /// A level stops when the step's norm drops below this. The step is measured with the
    /// translation in units of the mean scene depth, rotation in radians, `a` in log units and
    /// `b` in intensity units / 255.
    pub convergence_step: f64,
    /// The same test on the coarser levels, which only need to land in the finer level's
    /// basin (DSO uses 10⁻³ on every level).
    pub coarse_convergence_step: f64,
    /// The pose-only warm-up on the coarsest level (with `(a, b)` held, see [`crate::track`])
    /// uses the cutoff times this factor (3; 1 disables it). Not in DSO.
    pub warm_up_cutoff_factor: f32,
    /// Whether `(a, b)` are estimated (DSO mode 1) or held at the initial value (mode 2).
    pub optimize_affine: bool,
    /// Tracking fails if `|log a_rel|` exceeds this (1.5).
    pub max_log_affine: f64,
    /// Tracking fails if `|b|` exceeds this, intensity units (200).
    pub max_abs_b: f64,
    /// A hypothesis aborts when a level's RMSE exceeds this multiple of the best RMSE seen at
    /// that level (1.5, DSO's `minResForAbort` factor).
    pub abort_factor: f64,
    /// Hypotheses stop once the finest RMSE is below this multiple of the previous frame's
    /// (DSO `setting_reTrackThreshold` = 1.5).
    pub retrack_threshold: f64,
    /// Fewer valid (in-image) points than this fraction of the reference's is a tracking loss.
    pub min_valid_fraction: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            max_iterations: [10, 20, 50, 50, 50, 50],
            huber: 9.0,
            cutoff: 20.0,
            saturated_fraction_raise: 0.6,
            max_cutoff_factor: 50.0,
            gradient_weight_c2: 50.0 * 50.0,
            lambda_initial: 0.01,
            lambda_accept: 0.5,
            lambda_reject: 4.0,
            lambda_extrapolation_limit: 0.001,
            convergence_step: 1e-5,
            coarse_convergence_step: 1e-3,
            warm_up_cutoff_factor: 3.0,
            optimize_affine: true,
            max_log_affine: 1.5,
            max_abs_b: 200.0,
            abort_factor: 1.5,
            retrack_threshold: 1.5,
            min_valid_fraction: 0.1,
        }
    }
}

impl TrackerConfig {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] naming the offending field.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str| {
            Err(VoError::InvalidArgument(format!(
                "tracker config: {what}, got {self:?}"
            )))
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(positive(f64::from(self.huber)) && positive(f64::from(self.cutoff))) {
            return bad("huber and cutoff must be positive");
        }
        if !(positive(f64::from(self.max_cutoff_factor))
            && positive(f64::from(self.gradient_weight_c2)))
        {
            return bad("max_cutoff_factor and gradient_weight_c2 must be positive");
        }
        if !(f64::from(self.warm_up_cutoff_factor).is_finite() && self.warm_up_cutoff_factor >= 1.0)
        {
            return bad("warm_up_cutoff_factor must be finite and at least 1");
        }
        if !(positive(self.lambda_initial)
            && positive(self.lambda_accept)
            && self.lambda_reject > 1.0)
        {
            return bad("lambda_initial and lambda_accept must be positive, lambda_reject above 1");
        }
        if !(self.convergence_step.is_finite()
            && self.convergence_step >= 0.0
            && self.coarse_convergence_step.is_finite()
            && self.coarse_convergence_step >= 0.0)
        {
            return bad("convergence_step must be finite and non-negative");
        }
        if !(positive(self.abort_factor)
            && positive(self.retrack_threshold)
            && positive(self.max_log_affine))
        {
            return bad("abort_factor, retrack_threshold and max_log_affine must be positive");
        }
        if !(0.0..=1.0).contains(&self.min_valid_fraction)
            || !(0.0..=1.0).contains(&self.saturated_fraction_raise)
        {
            return bad("fractions must be in [0, 1]");
        }
        Ok(())
    }
}
