//! What a tracking call takes and returns: the prior context ([`TrackingPrior`]), the result
//! ([`TrackingResult`]) with how the call ended ([`TrackingQuality`]) and DSO's keyframe
//! indicators ([`FlowIndicators`]).

use std::ops::{Deref, DerefMut};

use nalgebra::Isometry3;

use crate::config::MAX_PYRAMID_LEVELS;
use crate::photometric::AffineBrightness;

/// Keyframe rule: weight of the translational RMS flow (DSO `0.04 · (640 + 480)`).
pub const KF_SHIFT_WEIGHT_T: f64 = 0.04 * 1120.0;
/// Keyframe rule: weight of the full (rotation + translation) RMS flow (`0.02 · (640 + 480)`).
pub const KF_SHIFT_WEIGHT_RT: f64 = 0.02 * 1120.0;
/// Keyframe rule: weight of `|log a_rel|` (2).
pub const KF_AFFINE_WEIGHT: f64 = 2.0;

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

/// One value per pyramid level, finest first, held inline (at most [`MAX_PYRAMID_LEVELS`]):
/// a [`TrackingResult`] is made for every motion hypothesis tried, and with `Vec`s each would
/// allocate twice per hypothesis on every frame. Reads as a slice (and compares as one: the
/// unused slots do not count).
#[derive(Clone, Copy)]
pub struct PerLevel<T> {
    values: [T; MAX_PYRAMID_LEVELS],
    len: usize,
}

impl<T: Copy> PerLevel<T> {
    /// `levels` copies of `value` (`levels` is clamped to [`MAX_PYRAMID_LEVELS`]).
    #[must_use]
    pub fn filled(value: T, levels: usize) -> Self {
        Self {
            values: [value; MAX_PYRAMID_LEVELS],
            len: levels.min(MAX_PYRAMID_LEVELS),
        }
    }

    /// The values of `slice` (the first [`MAX_PYRAMID_LEVELS`]; `fill` pads the unused rest).
    #[must_use]
    pub fn from_slice(slice: &[T], fill: T) -> Self {
        let mut out = Self::filled(fill, slice.len());
        out.values[..out.len].copy_from_slice(&slice[..out.len]);
        out
    }
}

impl<T> Deref for PerLevel<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.values[..self.len]
    }
}

impl<T> DerefMut for PerLevel<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.values[..self.len]
    }
}

impl<T: PartialEq> PartialEq for PerLevel<T> {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl<T: Eq> Eq for PerLevel<T> {}

impl<'a, T> IntoIterator for &'a PerLevel<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<T: std::fmt::Debug> std::fmt::Debug for PerLevel<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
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
    pub rmse_per_level: PerLevel<f64>,
    /// LM iterations spent per level, finest first.
    pub iterations_per_level: PerLevel<usize>,
    /// Flow indicators for a keyframe rule.
    pub flow: FlowIndicators,
    /// Fraction of level-0 reference points inside the target at the end.
    pub valid_fraction: f64,
    /// Fraction of level-0 residuals above the (final) cutoff.
    pub saturated_fraction: f64,
    /// Fraction of the level-0 residuals inside the target that are inliers at the end: with
    /// a residual within the tracker's nominal cutoff (not the raised one, so a cutoff widened
    /// to fit a wrong image does not make its residuals inliers). Points that left the frame
    /// do not count against it (that is [`TrackingResult::valid_fraction`]'s job): measured
    /// on a re-track across 20 black frames at 1 m/s, the correct pose had 29 % of the points
    /// in the frame and 98 % of those inliers.
    pub inlier_fraction: f64,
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

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn per_level_values_read_and_compare_as_their_slice() {
        let a = PerLevel::from_slice(&[1.0, 2.0, 3.0], f64::NAN);
        let b = PerLevel::from_slice(&[1.0, 2.0, 3.0], 0.0);
        assert_eq!(&*a, &[1.0, 2.0, 3.0]);
        assert_eq!(a, b, "the padding does not count");
        assert_ne!(a, PerLevel::from_slice(&[1.0, 2.0], 0.0));
        assert_eq!(PerLevel::filled(7, 99).len(), MAX_PYRAMID_LEVELS);
        assert_eq!(format!("{a:?}"), "[1.0, 2.0, 3.0]");
    }
}
