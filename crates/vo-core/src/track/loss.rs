//! The lost test of the odometry: whether a tracking result may be used at all.
//!
//! The tracker's own verdict ([`TrackingQuality`]) only says that the solver ended well. A
//! frame of another scene, a blacked-out frame or a sudden turn can still converge somewhere:
//! such a result must not reach the window, or every later frame is tracked against a wrong
//! map. So a result is also rejected when its pose or brightness is not finite, when its
//! energy jumps against the last good frame's (DSO looks only at the solver), or when too few
//! of the residuals inside the frame are inliers at the end (too few points left in the frame
//! is the tracker's own `min_valid_fraction`).

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::result::{TrackingQuality, TrackingResult};

/// Why a frame was lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LossReason {
    /// The tracker could not run: a blank frame, no reference, or every hypothesis aborted.
    NotTracked,
    /// The tracker ended without a usable result (too few points, implausible brightness,
    /// diverged).
    Tracker(TrackingQuality),
    /// The estimated pose or brightness is not finite.
    NonFinite,
    /// The RMSE jumped above `lost_rmse_factor` times the last good frame's.
    EnergyJump,
    /// Fewer than `min_inlier_fraction` of the residuals inside the frame are inliers.
    TooFewInliers,
}

impl LossReason {
    /// A short lowercase name (`"not_tracked"`, `"energy_jump"`, ...); a tracker verdict is
    /// its [`TrackingQuality::name`].
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::NotTracked => "not_tracked",
            Self::Tracker(q) => q.name(),
            Self::NonFinite => "non_finite",
            Self::EnergyJump => "energy_jump",
            Self::TooFewInliers => "too_few_inliers",
        }
    }
}

/// The thresholds of [`loss_reason`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossTest {
    /// The last good frame's finest RMSE (`None` before the first).
    pub last_rmse: Option<f64>,
    /// A result is lost above this multiple of `last_rmse` (floored at 1 intensity unit).
    pub rmse_factor: f64,
    /// ... or below this fraction of inliers among the residuals inside the frame.
    pub min_inlier_fraction: f64,
}

/// Why `result` must not be used, or `None` when it may.
#[must_use]
pub fn loss_reason(result: &TrackingResult, test: &LossTest) -> Option<LossReason> {
    let finite = result
        .target_from_reference
        .to_homogeneous()
        .iter()
        .all(|v| v.is_finite())
        && result.affine.a.is_finite()
        && result.affine.b.is_finite();
    if !finite {
        return Some(LossReason::NonFinite);
    }
    if !result.is_good() {
        return Some(LossReason::Tracker(result.quality));
    }
    let rmse = result
        .rmse_per_level
        .first()
        .copied()
        .unwrap_or(f64::INFINITY);
    if !rmse.is_finite() {
        return Some(LossReason::NonFinite);
    }
    if test
        .last_rmse
        .is_some_and(|last| !(rmse <= test.rmse_factor * last.max(1.0)))
    {
        return Some(LossReason::EnergyJump);
    }
    if !(result.inlier_fraction >= test.min_inlier_fraction) {
        return Some(LossReason::TooFewInliers);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::photometric::AffineBrightness;
    use crate::track::{FlowIndicators, PerLevel};
    use nalgebra::Isometry3;

    fn result(rmse: f64, inliers: f64) -> TrackingResult {
        TrackingResult {
            target_from_reference: Isometry3::identity(),
            affine: AffineBrightness::default(),
            log_affine: 0.0,
            rmse_per_level: PerLevel::filled(rmse, 2),
            iterations_per_level: PerLevel::filled(1, 2),
            flow: FlowIndicators::default(),
            valid_fraction: 1.0,
            saturated_fraction: 0.0,
            inlier_fraction: inliers,
            hypotheses_tried: 1,
            quality: TrackingQuality::Good,
        }
    }

    const TEST: LossTest = LossTest {
        last_rmse: Some(4.0),
        rmse_factor: 3.0,
        min_inlier_fraction: 0.3,
    };

    #[test]
    fn each_rule_rejects_on_its_own() {
        assert_eq!(loss_reason(&result(5.0, 0.9), &TEST), None);
        assert_eq!(
            loss_reason(&result(12.5, 0.9), &TEST),
            Some(LossReason::EnergyJump)
        );
        assert_eq!(
            loss_reason(&result(5.0, 0.2), &TEST),
            Some(LossReason::TooFewInliers)
        );
        assert_eq!(
            loss_reason(&result(f64::NAN, 0.9), &TEST),
            Some(LossReason::NonFinite)
        );
        let mut r = result(5.0, 0.9);
        r.affine.b = f64::INFINITY;
        assert_eq!(loss_reason(&r, &TEST), Some(LossReason::NonFinite));
        let mut r = result(5.0, 0.9);
        r.quality = TrackingQuality::TooFewPoints;
        assert_eq!(
            loss_reason(&r, &TEST),
            Some(LossReason::Tracker(TrackingQuality::TooFewPoints))
        );
        // Without a last good frame there is nothing to jump from.
        let first = LossTest {
            last_rmse: None,
            ..TEST
        };
        assert_eq!(loss_reason(&result(40.0, 0.9), &first), None);
        assert_eq!(LossReason::EnergyJump.name(), "energy_jump");
    }
}
