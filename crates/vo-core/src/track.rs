//! Frame-to-keyframe direct alignment (DSO's coarse tracker): Levenberg–Marquardt over
//! SE(3) + affine brightness, coarse to fine, with motion hypotheses and early abort.
//!
//! # Maths and conventions
//! - Unknowns `x = [ρ; ω; a; b]`: a left perturbation `target_from_reference ← exp([ρ; ω]) ·
//!   target_from_reference` (tangent order of [`crate::geometry`]) and the brightness transfer
//!   `I_target ≈ a_rel I_reference + b` with `a_rel = e^a · exposure_ratio`.
//! - Residuals, weights and Jacobians are those of [`crate::coarse`]: one pixel per point at
//!   every level (DSO's coarse tracker), with the weights of [`crate::residual`]. A trial step
//!   costs a warp and an energy; the 8×8 system is built only for accepted states. The
//!   buffers live in a [`TrackerScratch`], so a call allocates nothing per iteration.
//! - Per level: the normal equations `H δ = −g` are damped Marquardt-style, `H_ii ← (1 + λ) H_ii`;
//!   λ starts at 0.01, halves on an accepted step and quadruples on a rejected one; below
//!   `λ = 10⁻³` the step is extrapolated by `(10⁻³ / λ)^¼`. A step is accepted when the energy per
//!   residual term drops. A level stops after its iteration budget (10, 20, 50, … finest first)
//!   or when the step norm (translation in units of the mean scene depth) falls below
//!   `convergence_step` (level 0) or `coarse_convergence_step` (coarser levels).
//! - If more than 60 % of the residuals exceed the cutoff at the start of a level, the cutoff
//!   doubles (up to 50×) and the level restarts.
//! - Deviation from DSO: on the coarsest level the pose is first aligned with `(a, b)` held at
//!   their initial values, then jointly with them. From a few degrees off, free brightness
//!   parameters otherwise collapse the contrast (`a → −∞` fits a misaligned image by its mean)
//!   and the pose loses its signal; the rendered 3 cm / 2° basin tests fail without this.
//!   This pose-only warm-up runs with the cutoff widened by `warm_up_cutoff_factor` (3): at
//!   3 cm / 2° about 45 % of the one-pixel residuals saturate at the cutoff of 20 and carry no
//!   gradient, and LM stalls within the first few steps (the 8-pixel pattern happened to creep
//!   out of that plateau; one pixel per point does not). Measured on the rendered room, 8
//!   offset directions (the 4 tested and their mirrors, all in the tests): at 1× (3 cm / 2°)
//!   8 of 8 converge (pattern tracker: 8; without the coarsest-level dilation below: 7), at
//!   1.25× 7 of 8 (pattern: 5), at 1.5× 3 of 8 (pattern: 3), at 2× 4 of 8 (pattern: 2).
//! - Points per level: level 0 uses the given points; a coarser level averages the inverse
//!   depths of the points falling into each of its pixels (DSO's pooled depth map). The
//!   coarsest level's map is then dilated once (DSO's `makeCoarseDepthL0` dilates every
//!   level; here only the coarsest, `DILATED_LEVELS`): 4299 points instead of 1686 on the
//!   rendered room (80×60 level, 2000 level-0 points), so more residuals where the warm-up
//!   starts.
//! - Hypotheses ([`motion_hypotheses`]) are tried in order; one aborts as soon as a level ends
//!   with an RMSE above 1.5× the best seen at that level, and the search stops once the finest
//!   RMSE is below 1.5× the previous frame's (or at the first good result without one).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

use std::sync::Mutex;

use crate::camera::Pinhole;
use crate::coarse::{CoarsePoints, CoarseSamples};
use crate::config::{TrackerConfig, MAX_PYRAMID_LEVELS};
use crate::error::{Result, VoError};
use crate::geometry::{exp_se3, renormalized, scale_pose};
use crate::pyramid::{Pyramid, GRAD_SQUARED};
use crate::residual::Energy;
use crate::residual::{AffineBrightness, Matrix8, ResidualParams, Vector8, WarpModel};

/// Fewest reference points a tracking call accepts.
pub const MIN_TRACK_POINTS: usize = 10;
/// Rotation perturbation of the last-resort hypotheses, radians (DSO: 0.02).
pub const ROTATION_PERTURBATION: f64 = 0.02;
/// Keyframe rule: weight of the translational RMS flow (DSO `0.04 · (640 + 480)`).
pub const KF_SHIFT_WEIGHT_T: f64 = 0.04 * 1120.0;
/// Keyframe rule: weight of the full (rotation + translation) RMS flow (`0.02 · (640 + 480)`).
pub const KF_SHIFT_WEIGHT_RT: f64 = 0.02 * 1120.0;
/// Keyframe rule: weight of `|log a_rel|` (2).
pub const KF_AFFINE_WEIGHT: f64 = 2.0;
/// Intensity scale of `b` in the step norm.
const INTENSITY_SCALE: f64 = 255.0;

/// How a tracking call ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackingQuality {
    /// Converged with enough points and a plausible brightness change.
    Good,
    /// Too few points warped inside the target image.
    TooFewPoints,
    /// The brightness transfer left its plausible range (`|log a_rel| > 1.5` or `|b| > 200`).
    AffineOutOfRange,
    /// The estimate became non-finite.
    Diverged,
}

impl TrackingQuality {
    /// A short lowercase name (`"good"`, `"too_few_points"`, ...).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Good => "good",
            Self::TooFewPoints => "too_few_points",
            Self::AffineOutOfRange => "affine_out_of_range",
            Self::Diverged => "diverged",
        }
    }
}

/// Optical-flow magnitudes of the estimated motion (DSO's keyframe indicators), RMS over the
/// level-0 reference points, in level-0 pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlowIndicators {
    /// Flow of the translation alone (rotation set to identity).
    pub translation_px: f64,
    /// Flow of the full motion.
    pub rotation_translation_px: f64,
}

impl FlowIndicators {
    /// DSO's keyframe score: a new keyframe is due when it exceeds 1.
    ///
    /// `score = (w_T · flow_T + w_RT · flow_RT) / (width + height) + w_a · |log a_rel|`.
    #[must_use]
    #[allow(clippy::cast_precision_loss)]
    pub fn keyframe_score(&self, width: usize, height: usize, log_affine: f64) -> f64 {
        let size = (width + height) as f64;
        (KF_SHIFT_WEIGHT_T * self.translation_px
            + KF_SHIFT_WEIGHT_RT * self.rotation_translation_px)
            / size
            + KF_AFFINE_WEIGHT * log_affine.abs()
    }
}

/// What the tracker returns.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingResult {
    /// The estimated pose of the target camera relative to the reference.
    pub target_from_reference: Isometry3<f64>,
    /// The estimated brightness parameters: `I_target ≈ e^a · exposure_ratio · I_ref + b`.
    pub affine: AffineBrightness,
    /// `log a_rel = a + log(exposure_ratio)`.
    pub log_affine: f64,
    /// Final robust RMSE per pyramid level, finest first (intensity units).
    pub rmse_per_level: Vec<f64>,
    /// LM iterations spent per level, finest first.
    pub iterations_per_level: Vec<usize>,
    /// Flow indicators for a keyframe rule.
    pub flow: FlowIndicators,
    /// Fraction of level-0 reference points inside the target at the end.
    pub valid_fraction: f64,
    /// Fraction of level-0 residuals above the (final) cutoff.
    pub saturated_fraction: f64,
    /// Number of motion hypotheses tried.
    pub hypotheses_tried: usize,
    /// How the call ended.
    pub quality: TrackingQuality,
}

impl TrackingResult {
    /// Whether tracking succeeded.
    #[must_use]
    pub fn is_good(&self) -> bool {
        self.quality == TrackingQuality::Good
    }
}

/// Known context of a tracking call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingPrior {
    /// Initial brightness parameters (the last frame's).
    pub affine: AffineBrightness,
    /// `exposure_target / exposure_reference` (1 when unknown).
    pub exposure_ratio: f64,
    /// The previous frame's finest RMSE, which ends the hypothesis search early.
    pub last_rmse: Option<f64>,
}

impl Default for TrackingPrior {
    fn default() -> Self {
        Self {
            affine: AffineBrightness::default(),
            exposure_ratio: 1.0,
            last_rmse: None,
        }
    }
}

/// The reference (keyframe) side: its points per pyramid level.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingReference {
    cameras: Vec<Pinhole>,
    levels: Vec<CoarsePoints>,
    mean_inverse_depth: f64,
    num_given: usize,
}

impl TrackingReference {
    /// Reference points at level-0 pixels `points` (x, y) of `reference` with
    /// `inverse_depths` (1 / z, z along the optical axis).
    ///
    /// Points whose intensity cannot be sampled (within one pixel of the right or bottom
    /// border) are dropped.
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] for mismatched lengths or points outside the image,
    /// [`VoError::NonFinite`] for NaN/inf coordinates or a non-finite or non-positive inverse
    /// depth, [`VoError::TooFewPoints`] when fewer than [`MIN_TRACK_POINTS`] remain.
    pub fn new(reference: &Pyramid, points: &[[f64; 2]], inverse_depths: &[f64]) -> Result<Self> {
        if points.len() != inverse_depths.len() {
            return Err(VoError::InvalidArgument(format!(
                "{} points but {} inverse depths",
                points.len(),
                inverse_depths.len()
            )));
        }
        if let Some(index) = inverse_depths
            .iter()
            .position(|d| !(d.is_finite() && *d > 0.0))
        {
            return Err(VoError::NonFinite {
                what: "inverse_depths",
                index,
                value: inverse_depths[index],
            });
        }
        if let Some(index) = points
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            let p = points[index];
            return Err(VoError::NonFinite {
                what: "points",
                index,
                value: if p[0].is_finite() { p[1] } else { p[0] },
            });
        }
        let camera = *reference.camera();
        if let Some(index) = points
            .iter()
            .position(|p| !camera.contains(nalgebra::Point2::new(p[0], p[1])))
        {
            return Err(VoError::InvalidArgument(format!(
                "point {index} at ({}, {}) lies outside the {}x{} image",
                points[index][0], points[index][1], camera.width, camera.height
            )));
        }
        let mut levels = Vec::with_capacity(reference.num_levels());
        let mut cameras = Vec::with_capacity(reference.num_levels());
        for (l, level) in reference.levels().iter().enumerate() {
            let mut set = CoarsePoints::with_capacity(points.len());
            #[allow(clippy::cast_possible_truncation)]
            if l == 0 {
                for (p, &d) in points.iter().zip(inverse_depths) {
                    set.push_from(level, p[0] as f32, p[1] as f32, d as f32);
                }
            } else {
                let (w, h) = (level.width(), level.height());
                let mut cells = vec![(0.0f64, 0u32); w * h];
                let s = 0.5f64.powi(i32::try_from(l).unwrap_or(i32::MAX));
                for (p, &d) in points.iter().zip(inverse_depths) {
                    #[allow(
                        clippy::cast_possible_truncation,
                        clippy::cast_sign_loss,
                        clippy::cast_precision_loss
                    )]
                    let (x, y) = (
                        (((p[0] + 0.5) * s - 0.5).round().max(0.0) as usize).min(w - 1),
                        (((p[1] + 0.5) * s - 0.5).round().max(0.0) as usize).min(h - 1),
                    );
                    let cell = &mut cells[y * w + x];
                    cell.0 += d;
                    cell.1 += 1;
                }
                // Denser coarsest level(s): the pose-only warm-up starts there.
                let cells = if l + DILATED_LEVELS >= reference.num_levels() {
                    dilate(&cells, w, h, l)
                } else {
                    cells
                };
                for (i, &(sum, n)) in cells.iter().enumerate() {
                    if n > 0 {
                        #[allow(clippy::cast_precision_loss, clippy::cast_possible_truncation)]
                        set.push_from(
                            level,
                            (i % w) as f32,
                            (i / w) as f32,
                            (sum / f64::from(n)) as f32,
                        );
                    }
                }
            }
            levels.push(set);
            cameras.push(*level.camera());
        }
        let usable = levels.first().map_or(0, CoarsePoints::len);
        if usable < MIN_TRACK_POINTS {
            return Err(VoError::TooFewPoints {
                valid: usable,
                total: points.len(),
                needed: MIN_TRACK_POINTS,
            });
        }
        let mean_inverse_depth = levels.first().map_or(1.0, CoarsePoints::mean_inverse_depth);
        Ok(Self {
            cameras,
            levels,
            mean_inverse_depth,
            num_given: points.len(),
        })
    }

    /// Number of points used at level 0.
    #[must_use]
    pub fn num_points(&self) -> usize {
        self.levels.first().map_or(0, CoarsePoints::len)
    }

    /// Number of points given (some may have been dropped at the border).
    #[must_use]
    pub fn num_given(&self) -> usize {
        self.num_given
    }

    /// Points per level, finest first.
    #[must_use]
    pub fn levels(&self) -> &[CoarsePoints] {
        &self.levels
    }

    /// Mean inverse depth of the level-0 points.
    #[must_use]
    pub fn mean_inverse_depth(&self) -> f64 {
        self.mean_inverse_depth
    }
}

/// Number of coarsest levels whose pooled depth maps are dilated ([`dilate`]). Dilating the
/// coarsest level alone makes all 8 offset directions of the rendered 3 cm / 2° basin probe
/// converge (7 of 8 without); dilating every coarse level does no better and makes a
/// tracking call 2.5× slower (level 1 grows from ~2 k to ~9.5 k points).
const DILATED_LEVELS: usize = 1;
/// Neighbour offsets of the dilation on level 1 (DSO: the diagonal neighbours on levels 0–1).
const DIAGONAL_NEIGHBOURS: [(isize, isize); 4] = [(-1, -1), (1, -1), (-1, 1), (1, 1)];
/// Neighbour offsets of the dilation on levels 2 and coarser (DSO: the 4-neighbours).
const AXIAL_NEIGHBOURS: [(isize, isize); 4] = [(0, -1), (-1, 0), (1, 0), (0, 1)];

/// One dilation of a pooled inverse-depth grid of level `l` (`w × h` cells of `(sum, count)`),
/// DSO's `makeCoarseDepthL0`: every empty cell with occupied neighbours (diagonal on level 1,
/// 4-neighbours coarser) gets their mean inverse depth. Reads the undilated grid only.
fn dilate(cells: &[(f64, u32)], w: usize, h: usize, l: usize) -> Vec<(f64, u32)> {
    let offsets = if l <= 1 {
        &DIAGONAL_NEIGHBOURS
    } else {
        &AXIAL_NEIGHBOURS
    };
    let mut out = cells.to_vec();
    for (i, cell) in out.iter_mut().enumerate() {
        if cell.1 > 0 {
            continue;
        }
        let (x, y) = (i % w, i / w);
        let (mut sum, mut n) = (0.0f64, 0u32);
        for &(dx, dy) in offsets {
            let (Some(nx), Some(ny)) = (x.checked_add_signed(dx), y.checked_add_signed(dy)) else {
                continue;
            };
            if nx >= w || ny >= h {
                continue;
            }
            let (s, c) = cells[ny * w + nx];
            if c > 0 {
                sum += s / f64::from(c);
                n += 1;
            }
        }
        if n > 0 {
            *cell = (sum, n);
        }
    }
    out
}

/// DSO's motion hypotheses for a new frame, in the order they are tried.
///
/// `last_from_reference` is the previous frame's pose relative to the reference keyframe and
/// `last_from_previous` the motion between the two previous frames. Returned poses are
/// `target_from_reference`: constant velocity, double motion, half motion, zero motion
/// (target = last frame), zero motion relative to the keyframe, then the 26 rotations by
/// ±[`ROTATION_PERTURBATION`] around each axis combination applied to constant velocity.
#[must_use]
pub fn motion_hypotheses(
    last_from_reference: &Isometry3<f64>,
    last_from_previous: &Isometry3<f64>,
) -> Vec<Isometry3<f64>> {
    let constant = renormalized(last_from_previous * last_from_reference);
    let mut out = vec![
        constant,
        renormalized(last_from_previous * last_from_previous * last_from_reference),
        renormalized(scale_pose(last_from_previous, 0.5) * last_from_reference),
        renormalized(*last_from_reference),
        Isometry3::identity(),
    ];
    for i in -1i32..=1 {
        for j in -1i32..=1 {
            for k in -1i32..=1 {
                if i == 0 && j == 0 && k == 0 {
                    continue;
                }
                let omega =
                    Vector3::new(f64::from(i), f64::from(j), f64::from(k)) * ROTATION_PERTURBATION;
                let rotation = Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_scaled_axis(omega),
                );
                out.push(renormalized(rotation * constant));
            }
        }
    }
    out
}

/// One tracking attempt.
struct Attempt {
    result: TrackingResult,
    aborted: bool,
}

/// The LM state.
#[derive(Clone, Copy)]
struct State {
    pose: Isometry3<f64>,
    a: f64,
    b: f64,
}

/// The linearisation of an accepted state: its energy and 8×8 normal equations.
#[derive(Clone, Copy)]
struct Linearisation {
    energy: Energy,
    hessian: Matrix8,
    gradient: Vector8,
}

/// The reusable buffers of a tracking call (the warped samples of one level).
///
/// A [`Tracker`] keeps one for [`Tracker::track`]; [`Tracker::track_with`] takes one from the
/// caller. They grow to the largest level seen and are never shrunk.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrackerScratch {
    samples: CoarseSamples,
}

impl TrackerScratch {
    /// Empty buffers; they grow on first use.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Buffers for references of up to `num_points` points per level: no call allocates.
    #[must_use]
    pub fn with_capacity(num_points: usize) -> Self {
        Self {
            samples: CoarseSamples::with_capacity(num_points),
        }
    }
}

/// The coarse tracker: its configuration and the scratch buffers of [`Tracker::track`].
///
/// Calls from several threads at once are fine: a call that finds the tracker's own buffers
/// in use works in fresh ones (use [`Tracker::track_with`] to avoid that allocation).
#[derive(Debug)]
pub struct Tracker {
    config: TrackerConfig,
    scratch: Mutex<TrackerScratch>,
}

impl Clone for Tracker {
    /// A tracker with the same configuration and fresh buffers.
    fn clone(&self) -> Self {
        Self {
            config: self.config,
            scratch: Mutex::default(),
        }
    }
}

impl PartialEq for Tracker {
    /// Trackers are equal when their configurations are (the buffers are scratch).
    fn eq(&self, other: &Self) -> bool {
        self.config == other.config
    }
}

impl Tracker {
    /// A tracker with `config`.
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] for an invalid configuration.
    pub fn new(config: TrackerConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            scratch: Mutex::default(),
        })
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// Aligns `target` to `reference`, trying `hypotheses` (initial `target_from_reference`
    /// poses, e.g. from [`motion_hypotheses`]) in order, in the tracker's own buffers.
    ///
    /// Invalid inputs are errors; a tracking failure is a result whose
    /// [`TrackingResult::quality`] is not [`TrackingQuality::Good`].
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] for no hypotheses, a non-finite hypothesis or prior, or a
    /// target whose pyramid does not match the reference camera;
    /// [`VoError::NotEnoughTexture`] for a blank target image.
    pub fn track(
        &self,
        reference: &TrackingReference,
        target: &Pyramid,
        hypotheses: &[Isometry3<f64>],
        prior: &TrackingPrior,
    ) -> Result<TrackingResult> {
        match self.scratch.try_lock() {
            Ok(mut scratch) => self.track_with(&mut scratch, reference, target, hypotheses, prior),
            // A poisoned lock only means an earlier call panicked mid-way: the buffers are
            // overwritten before use, so they are still fine.
            Err(std::sync::TryLockError::Poisoned(poisoned)) => self.track_with(
                &mut poisoned.into_inner(),
                reference,
                target,
                hypotheses,
                prior,
            ),
            Err(std::sync::TryLockError::WouldBlock) => self.track_with(
                &mut TrackerScratch::with_capacity(reference.num_points()),
                reference,
                target,
                hypotheses,
                prior,
            ),
        }
    }

    /// [`Tracker::track`] in the caller's `scratch` buffers.
    ///
    /// # Errors
    /// As [`Tracker::track`].
    pub fn track_with(
        &self,
        scratch: &mut TrackerScratch,
        reference: &TrackingReference,
        target: &Pyramid,
        hypotheses: &[Isometry3<f64>],
        prior: &TrackingPrior,
    ) -> Result<TrackingResult> {
        self.check_inputs(reference, target, hypotheses, prior)?;
        let levels = reference.levels.len().min(MAX_PYRAMID_LEVELS);
        let mut best_rmse = vec![f64::INFINITY; levels];
        let mut best: Option<TrackingResult> = None;
        let mut fallback: Option<TrackingResult> = None;
        for (tried, hypothesis) in hypotheses.iter().enumerate() {
            let abort = best.is_some().then_some(best_rmse.as_slice());
            let attempt = self.track_one(
                &mut scratch.samples,
                reference,
                target,
                hypothesis,
                prior,
                abort,
            );
            let mut result = attempt.result;
            result.hypotheses_tried = tried + 1;
            if attempt.aborted {
                continue;
            }
            if result.is_good() {
                for (b, r) in best_rmse.iter_mut().zip(&result.rmse_per_level) {
                    *b = b.min(*r);
                }
                let finest = result
                    .rmse_per_level
                    .first()
                    .copied()
                    .unwrap_or(f64::INFINITY);
                let better = best.as_ref().is_none_or(|b| {
                    finest < b.rmse_per_level.first().copied().unwrap_or(f64::INFINITY)
                });
                if better {
                    best = Some(result);
                }
                let limit = prior
                    .last_rmse
                    .map_or(f64::INFINITY, |r| r * self.config.retrack_threshold);
                if prior.last_rmse.is_none() || best_rmse.first().is_some_and(|&r| r < limit) {
                    break;
                }
            } else if fallback.is_none() {
                fallback = Some(result);
            }
        }
        let total = hypotheses.len();
        let mut out = best.or(fallback).ok_or_else(|| {
            VoError::NoConvergence(format!("all {total} motion hypotheses aborted"))
        })?;
        out.hypotheses_tried = out.hypotheses_tried.max(1);
        Ok(out)
    }

    fn check_inputs(
        &self,
        reference: &TrackingReference,
        target: &Pyramid,
        hypotheses: &[Isometry3<f64>],
        prior: &TrackingPrior,
    ) -> Result<()> {
        if hypotheses.is_empty() {
            return Err(VoError::InvalidArgument(
                "no motion hypotheses given".into(),
            ));
        }
        if let Some(i) = hypotheses
            .iter()
            .position(|h| !h.to_homogeneous().iter().all(|v| v.is_finite()))
        {
            return Err(VoError::InvalidArgument(format!(
                "motion hypothesis {i} is not finite"
            )));
        }
        let prior_ok = prior.exposure_ratio.is_finite()
            && prior.exposure_ratio > 0.0
            && prior.affine.a.is_finite()
            && prior.affine.b.is_finite()
            && prior.last_rmse.is_none_or(f64::is_finite);
        if !prior_ok {
            return Err(VoError::InvalidArgument(format!(
                "invalid tracking prior {prior:?}"
            )));
        }
        let (rc, tc) = (reference.cameras.first(), target.camera());
        match rc {
            Some(rc) if rc.width == tc.width && rc.height == tc.height => {}
            Some(rc) => {
                return Err(VoError::SizeMismatch {
                    expected_width: rc.width,
                    expected_height: rc.height,
                    width: tc.width,
                    height: tc.height,
                })
            }
            None => return Err(VoError::InvalidArgument("empty tracking reference".into())),
        }
        if rc != Some(tc) {
            return Err(VoError::InvalidArgument(format!(
                "the target camera {tc:?} differs from the reference camera {rc:?}"
            )));
        }
        if target.num_levels() < reference.levels.len() {
            return Err(VoError::InvalidArgument(format!(
                "target pyramid has {} levels, the reference {}",
                target.num_levels(),
                reference.levels.len()
            )));
        }
        // A blank target has no gradient anywhere: nothing to align to. (The scan stops at the
        // first MIN_TRACK_POINTS textured pixels, so a textured image costs next to nothing.)
        let textured = target.level(0).map_or(0, |l| {
            l.pixels()
                .iter()
                .filter(|p| p[GRAD_SQUARED] > BLANK_GRADIENT_SQUARED)
                .take(MIN_TRACK_POINTS)
                .count()
        });
        if textured < MIN_TRACK_POINTS {
            return Err(VoError::NotEnoughTexture {
                found: textured,
                needed: MIN_TRACK_POINTS,
            });
        }
        Ok(())
    }

    #[allow(clippy::too_many_lines)]
    fn track_one(
        &self,
        samples: &mut CoarseSamples,
        reference: &TrackingReference,
        target: &Pyramid,
        initial: &Isometry3<f64>,
        prior: &TrackingPrior,
        abort: Option<&[f64]>,
    ) -> Attempt {
        let c = &self.config;
        let levels = reference.levels.len();
        let mut state = State {
            pose: *initial,
            a: prior.affine.a,
            b: prior.affine.b,
        };
        let mut rmse_per_level = vec![f64::NAN; levels];
        let mut iterations_per_level = vec![0; levels];
        let mut quality = TrackingQuality::Good;
        let mut last_energy: Option<Energy> = None;
        let log_ratio = prior.exposure_ratio.ln();
        let mean_depth_scale = reference.mean_inverse_depth;
        let mut aborted = false;
        for l in (0..levels).rev() {
            let (Some(points), Some(level), Some(camera)) = (
                reference.levels.get(l),
                target.level(l),
                reference.cameras.get(l),
            ) else {
                continue;
            };
            if points.is_empty() {
                continue;
            }
            // Pass 1 of `crate::coarse`: warp and sample at `s`.
            let sample = |samples: &mut CoarseSamples, s: &State| {
                let model = WarpModel::new(camera, &s.pose, (s.a + log_ratio).exp(), s.b);
                samples.sample(level, points, &model);
            };
            let params = |cutoff: f32| ResidualParams {
                huber: c.huber,
                cutoff,
                gradient_weight_c2: c.gradient_weight_c2,
            };
            let mut cutoff = c.cutoff;
            sample(samples, &state);
            let mut energy = samples.weigh(&params(cutoff));
            // Raising the cutoff only re-weighs the samples.
            while energy.num_terms > 0
                && energy.saturated_fraction() > f64::from(c.saturated_fraction_raise)
                && cutoff * 2.0 <= c.cutoff * c.max_cutoff_factor
            {
                cutoff *= 2.0;
                energy = samples.weigh(&params(cutoff));
            }
            last_energy = Some(energy);
            if energy.num_terms < MIN_TRACK_POINTS {
                quality = TrackingQuality::TooFewPoints;
                break;
            }
            let (hessian, gradient) = samples.normal_equations(camera);
            let mut lin = Linearisation {
                energy,
                hessian,
                gradient,
            };
            let threshold = if l == 0 {
                c.convergence_step
            } else {
                c.coarse_convergence_step
            };
            let budget = c.max_iterations.get(l).copied().unwrap_or(0);
            let mut iterations = 0;
            // On the coarsest level the pose is first aligned with (a, b) held, then jointly:
            // far from the optimum, free brightness parameters collapse the contrast
            // (a → −∞ explains a misaligned image by its mean) and the pose loses its signal.
            let phases: &[bool] = match (l + 1 == levels, c.optimize_affine) {
                (true, true) => &[true, false],
                (false, true) => &[false],
                (_, false) => &[true],
            };
            let level_cutoff = cutoff;
            for &fix_affine in phases {
                // The pose-only warm-up of the coarsest level runs with a wider cutoff: far
                // from the optimum many residuals saturate and carry no gradient.
                let warm_up = fix_affine && phases.len() > 1;
                let phase_cutoff = if warm_up {
                    (level_cutoff * c.warm_up_cutoff_factor).min(c.cutoff * c.max_cutoff_factor)
                } else {
                    level_cutoff
                };
                #[allow(clippy::float_cmp)]
                if phase_cutoff != cutoff {
                    cutoff = phase_cutoff;
                    sample(samples, &state);
                    let energy = samples.weigh(&params(cutoff));
                    let (hessian, gradient) = samples.normal_equations(camera);
                    lin = Linearisation {
                        energy,
                        hessian,
                        gradient,
                    };
                }
                let mut lambda = c.lambda_initial;
                for _ in 0..budget {
                    iterations += 1;
                    let Some(mut step) = solve(&lin, lambda, fix_affine) else {
                        lambda *= c.lambda_reject;
                        continue;
                    };
                    if lambda < c.lambda_extrapolation_limit {
                        step *= (c.lambda_extrapolation_limit / lambda).sqrt().sqrt();
                    }
                    let xi = Vector6::from_fn(|r, _| step[r]);
                    let candidate = State {
                        pose: renormalized(exp_se3(&xi) * state.pose),
                        a: state.a + step[6],
                        b: state.b + step[7],
                    };
                    // A trial costs a warp and an energy; the system only when accepted.
                    sample(samples, &candidate);
                    let trial = samples.weigh(&params(cutoff));
                    if trial.num_terms >= MIN_TRACK_POINTS
                        && trial.mean_energy() < lin.energy.mean_energy()
                    {
                        state = candidate;
                        let (hessian, gradient) = samples.normal_equations(camera);
                        lin = Linearisation {
                            energy: trial,
                            hessian,
                            gradient,
                        };
                        lambda *= c.lambda_accept;
                    } else {
                        lambda *= c.lambda_reject;
                    }
                    let scaled = Vector8::from_fn(|r, _| match r {
                        0..=2 => step[r] * mean_depth_scale,
                        7 => step[r] / INTENSITY_SCALE,
                        _ => step[r],
                    });
                    if scaled.norm() < threshold {
                        break;
                    }
                }
            }
            rmse_per_level[l] = lin.energy.rmse();
            iterations_per_level[l] = iterations;
            last_energy = Some(lin.energy);
            let finite = state.pose.to_homogeneous().iter().all(|v| v.is_finite())
                && state.a.is_finite()
                && state.b.is_finite();
            if !finite {
                quality = TrackingQuality::Diverged;
                break;
            }
            if let Some(best) = abort.and_then(|b| b.get(l)) {
                let rmse = lin.energy.rmse();
                if rmse.is_nan() || rmse > c.abort_factor * best {
                    aborted = true;
                    break;
                }
            }
        }
        let log_affine = state.a + log_ratio;
        if quality == TrackingQuality::Good
            && (log_affine.abs() > c.max_log_affine || state.b.abs() > c.max_abs_b)
        {
            quality = TrackingQuality::AffineOutOfRange;
        }
        let total0 = reference.levels.first().map_or(0, CoarsePoints::len);
        let (valid_fraction, saturated_fraction) = match last_energy {
            #[allow(clippy::cast_precision_loss)]
            Some(e) if total0 > 0 => (e.num_terms as f64 / total0 as f64, e.saturated_fraction()),
            _ => (0.0, 1.0),
        };
        if quality == TrackingQuality::Good && valid_fraction < c.min_valid_fraction {
            quality = TrackingQuality::TooFewPoints;
        }
        let flow = reference
            .levels
            .first()
            .zip(reference.cameras.first())
            .map_or_else(FlowIndicators::default, |(p, cam)| {
                flow_indicators(p, cam, &state.pose)
            });
        Attempt {
            result: TrackingResult {
                target_from_reference: state.pose,
                affine: AffineBrightness {
                    a: state.a,
                    b: state.b,
                },
                log_affine,
                rmse_per_level,
                iterations_per_level,
                flow,
                valid_fraction,
                saturated_fraction,
                hypotheses_tried: 1,
                quality,
            },
            aborted,
        }
    }
}

/// The damped LM step, or `None` when the damped system is not positive definite. With
/// `fix_affine` the step leaves `(a, b)` unchanged.
fn solve(lin: &Linearisation, lambda: f64, fix_affine: bool) -> Option<Vector8> {
    let mut h = lin.hessian;
    let mut rhs = -lin.gradient;
    for i in 0..8 {
        h[(i, i)] *= 1.0 + lambda;
    }
    if fix_affine {
        for i in 6..8 {
            for j in 0..8 {
                h[(i, j)] = 0.0;
                h[(j, i)] = 0.0;
            }
            h[(i, i)] = 1.0;
            rhs[i] = 0.0;
        }
    }
    let step = h.cholesky()?.solve(&rhs);
    step.iter().all(|v| v.is_finite()).then_some(step)
}

/// Squared gradient (intensity units² per pixel²) below which a pixel counts as blank.
const BLANK_GRADIENT_SQUARED: f32 = 1.0;

/// RMS flow of the translation alone and of the full motion over the level-0 points.
fn flow_indicators(
    points: &CoarsePoints,
    camera: &Pinhole,
    target_from_reference: &Isometry3<f64>,
) -> FlowIndicators {
    let full = WarpModel::new(camera, target_from_reference, 1.0, 0.0);
    let translation_only = WarpModel::new(
        camera,
        &Isometry3::from_parts(
            target_from_reference.translation,
            UnitQuaternion::identity(),
        ),
        1.0,
        0.0,
    );
    let (mut st, mut srt, mut n) = (0.0f64, 0.0f64, 0usize);
    for i in 0..points.len() {
        let Some((u, v, d)) = points.point(i) else {
            continue;
        };
        let (tu, tv, tz) = translation_only.warp(u, v, d);
        let (fu, fv, fz) = full.warp(u, v, d);
        if tz > 0.0 && fz > 0.0 {
            st += f64::from((tu - u).powi(2) + (tv - v).powi(2));
            srt += f64::from((fu - u).powi(2) + (fv - v).powi(2));
            n += 1;
        }
    }
    if n == 0 {
        return FlowIndicators::default();
    }
    #[allow(clippy::cast_precision_loss)]
    let n = n as f64;
    FlowIndicators {
        translation_px: (st / n).sqrt(),
        rotation_translation_px: (srt / n).sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{log_se3, pose_difference};

    fn camera() -> Pinhole {
        Pinhole::new(500.0, 500.0, 319.5, 239.5, 640, 480).unwrap()
    }

    /// A fronto-parallel textured plane at depth 1: the reference image, and the target image
    /// rendered analytically for `target_from_reference`.
    fn plane_image(target_from_reference: &Isometry3<f64>) -> Vec<f32> {
        let cam = camera();
        let reference_from_target = target_from_reference.inverse();
        let texture = |x: f64, y: f64| {
            128.0
                + 50.0 * (x * 23.0).sin() * (y * 19.0).cos()
                + 30.0 * (x * 7.0 + y * 11.0).sin()
                + 20.0 * (x * 61.0 - y * 47.0).cos()
        };
        (0..640 * 480)
            .map(|i| {
                let ray = cam.unproject(
                    nalgebra::Point2::new((i % 640) as f64, (i / 640) as f64),
                    1.0,
                );
                // Intersect the target ray with the plane z = 1 of the reference frame.
                let o = reference_from_target.translation.vector;
                let d = reference_from_target.rotation * ray;
                let t = (1.0 - o.z) / d.z;
                let p = o + d * t;
                texture(p.x, p.y) as f32
            })
            .collect()
    }

    fn setup(truth: &Isometry3<f64>) -> (TrackingReference, Pyramid) {
        let reference = Pyramid::from_f32(&camera(), &plane_image(&Isometry3::identity())).unwrap();
        let target = Pyramid::from_f32(&camera(), &plane_image(truth)).unwrap();
        let sel =
            crate::select::select_pixels(&reference, &crate::config::SelectionConfig::default())
                .unwrap();
        let pts: Vec<[f64; 2]> = sel
            .iter()
            .map(|s| [f64::from(s.x), f64::from(s.y)])
            .collect();
        let depths = vec![1.0; pts.len()];
        (
            TrackingReference::new(&reference, &pts, &depths).unwrap(),
            target,
        )
    }

    #[test]
    fn recovers_a_plane_motion() {
        let truth = exp_se3(&Vector6::new(0.02, -0.01, 0.015, 0.01, -0.008, 0.005));
        let (reference, target) = setup(&truth);
        let tracker = Tracker::new(TrackerConfig::default()).unwrap();
        let r = tracker
            .track(
                &reference,
                &target,
                &[Isometry3::identity()],
                &TrackingPrior::default(),
            )
            .unwrap();
        let (dt, dr) = pose_difference(&r.target_from_reference, &truth);
        assert!(r.is_good(), "{r:?}");
        assert!(
            dt < 1e-3 && dr < 1e-3_f64.to_radians() * 50.0,
            "dt {dt} dr {dr} {r:?}"
        );
        assert!(r.flow.rotation_translation_px > 1.0);
        assert_eq!(r.rmse_per_level.len(), 4);
    }

    #[test]
    fn dilation_fills_empty_cells_with_the_neighbour_mean() {
        // A 3×3 grid with two occupied cells: (0, 0) with mean 2 and (2, 0) with mean 4.
        let mut cells = vec![(0.0, 0u32); 9];
        cells[0] = (4.0, 2);
        cells[2] = (4.0, 1);
        // Coarser levels: 4-neighbours. (1, 0) sees both, (0, 1) and (2, 1) one each.
        let axial = dilate(&cells, 3, 3, 2);
        assert_eq!(axial[0], (4.0, 2));
        assert_eq!(axial[1], (6.0, 2));
        assert_eq!(axial[3], (2.0, 1));
        assert_eq!(axial[5], (4.0, 1));
        assert!([4, 6, 7, 8].iter().all(|&i| axial[i].1 == 0));
        // Level 1: diagonal neighbours. Only (1, 1) touches occupied cells diagonally.
        let diagonal = dilate(&cells, 3, 3, 1);
        assert_eq!(diagonal[4], (6.0, 2));
        assert!([1, 3, 5, 6, 7, 8].iter().all(|&i| diagonal[i].1 == 0));
    }

    #[test]
    fn hypotheses_are_ordered_and_complete() {
        let last = exp_se3(&Vector6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0));
        let motion = exp_se3(&Vector6::new(0.02, 0.0, 0.0, 0.0, 0.01, 0.0));
        let h = motion_hypotheses(&last, &motion);
        assert_eq!(h.len(), 5 + 26);
        let (dt, dr) = pose_difference(&h[0], &(motion * last));
        assert!(dt < 1e-12 && dr < 1e-12);
        assert!((log_se3(&(h[2] * last.inverse())) - log_se3(&motion) * 0.5).norm() < 1e-12);
        assert_eq!(h[4], Isometry3::identity());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let reference = Pyramid::from_f32(&camera(), &plane_image(&Isometry3::identity())).unwrap();
        let pts = vec![[100.0, 100.0]; 20];
        assert!(matches!(
            TrackingReference::new(&reference, &pts, &[f64::NAN; 20]),
            Err(VoError::NonFinite {
                what: "inverse_depths",
                index: 0,
                ..
            })
        ));
        assert!(TrackingReference::new(&reference, &pts, &[1.0; 19]).is_err());
        assert!(TrackingReference::new(&reference, &[[700.0, 1.0]; 20], &[1.0; 20]).is_err());
        let r = TrackingReference::new(&reference, &pts, &[1.0; 20]).unwrap();
        let blank = Pyramid::from_f32(&camera(), &vec![50.0; 640 * 480]).unwrap();
        let tracker = Tracker::new(TrackerConfig::default()).unwrap();
        assert!(matches!(
            tracker.track(
                &r,
                &blank,
                &[Isometry3::identity()],
                &TrackingPrior::default()
            ),
            Err(VoError::NotEnoughTexture { .. })
        ));
        assert!(tracker
            .track(&r, &reference, &[], &TrackingPrior::default())
            .is_err());
        let other = Pinhole::new(500.0, 500.0, 319.5, 239.5, 320, 240).unwrap();
        let small = Pyramid::from_f32(&other, &vec![50.0; 320 * 240]).unwrap();
        assert!(matches!(
            tracker.track(
                &r,
                &small,
                &[Isometry3::identity()],
                &TrackingPrior::default()
            ),
            Err(VoError::SizeMismatch { .. })
        ));
    }

    #[test]
    fn keyframe_score_follows_dso() {
        let f = FlowIndicators {
            translation_px: 25.0,
            rotation_translation_px: 0.0,
        };
        assert!((f.keyframe_score(640, 480, 0.0) - 1.0).abs() < 1e-12);
        let g = FlowIndicators {
            translation_px: 0.0,
            rotation_translation_px: 50.0,
        };
        assert!((g.keyframe_score(640, 480, 0.0) - 1.0).abs() < 1e-12);
        assert!((FlowIndicators::default().keyframe_score(640, 480, 0.5) - 1.0).abs() < 1e-12);
    }
}
