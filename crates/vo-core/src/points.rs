//! The points of the map: immature points (depth still being searched along epipolar lines)
//! and active points (inverse depth optimised in the window), each hosted in one keyframe.
//!
//! A point stores its host pixel, the host's 8 pattern intensities and gradient weights: the
//! reference side of every residual it makes. Ids are stable for the life of a
//! [`crate::system::System`] and never reused.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::frame::KeyframeId;
use crate::photometric::{gradient_weight, PATTERN, PATTERN_SIZE};
use crate::pyramid::PyramidLevel;

/// Stable identity of a point.
pub type PointId = u64;

/// The host-side data of a point: pixel, pattern intensities and weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostPatch {
    /// Host pixel x (level 0).
    pub u: f32,
    /// Host pixel y (level 0).
    pub v: f32,
    /// Host intensities at the 8 pattern offsets.
    pub colors: [f32; PATTERN_SIZE],
    /// Gradient weights `sqrt(c² / (c² + |∇I|²))` at the pattern offsets.
    pub weights: [f32; PATTERN_SIZE],
    /// `Σ ∇I ∇Iᵀ` over the pattern: how well each direction is constrained.
    pub gradient_hessian: [f32; 3],
}

impl HostPatch {
    /// Reads the patch at `(u, v)` of `level`; `None` when the pattern leaves the image.
    #[must_use]
    pub fn read(level: &PyramidLevel, u: f32, v: f32, gradient_weight_c2: f32) -> Option<Self> {
        let mut colors = [0.0; PATTERN_SIZE];
        let mut weights = [0.0; PATTERN_SIZE];
        let mut gh = [0.0f32; 3];
        for k in 0..PATTERN_SIZE {
            let s = level.sample(u + PATTERN[k][0], v + PATTERN[k][1], 1.0)?;
            if !s.iter().all(|x| x.is_finite()) {
                return None;
            }
            colors[k] = s[0];
            weights[k] = gradient_weight(s[1] * s[1] + s[2] * s[2], gradient_weight_c2);
            gh[0] += s[1] * s[1];
            gh[1] += s[1] * s[2];
            gh[2] += s[2] * s[2];
        }
        Some(Self {
            u,
            v,
            colors,
            weights,
            gradient_hessian: gh,
        })
    }
}

/// Result of tracing an immature point into one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceStatus {
    /// Not traced yet.
    Uninitialized,
    /// Traced; the interval was updated.
    Good,
    /// The interval is already shorter than the slack; nothing to search.
    Skipped,
    /// The gradient is nearly perpendicular to the epipolar line; interval kept.
    BadCondition,
    /// The best match was too poor (an occlusion or a change of appearance).
    Outlier,
    /// The search segment left the image.
    OutOfBounds,
}

/// A point whose inverse depth is still an interval, refined by every new frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ImmaturePoint {
    /// Stable id.
    pub id: PointId,
    /// The host keyframe.
    pub host: KeyframeId,
    /// Host patch.
    pub patch: HostPatch,
    /// Selection block factor (1, 2, 4: coarser fallbacks) — scales the activation distance.
    pub block_factor: u8,
    /// Lower end of the inverse-depth interval (≥ 0).
    pub idepth_min: f64,
    /// Upper end (`∞` until the first trace bounds it).
    pub idepth_max: f64,
    /// Best inverse depth of the last successful trace.
    pub idepth_best: f64,
    /// Second-best / best energy of the last search (higher: more distinctive).
    pub quality: f32,
    /// Length of the last search's uncertainty interval along the line, pixels.
    pub last_interval_px: f32,
    /// Status of the last trace.
    pub status: TraceStatus,
    /// Consecutive outlier traces.
    pub outliers_in_a_row: u8,
}

impl ImmaturePoint {
    /// A fresh point with an unbounded interval.
    #[must_use]
    pub fn new(id: PointId, host: KeyframeId, patch: HostPatch, block_factor: u8) -> Self {
        Self {
            id,
            host,
            patch,
            block_factor,
            idepth_min: 0.0,
            idepth_max: f64::INFINITY,
            idepth_best: f64::NAN,
            quality: 0.0,
            last_interval_px: f32::INFINITY,
            status: TraceStatus::Uninitialized,
            outliers_in_a_row: 0,
        }
    }

    /// Whether the point has a bounded, distinctive depth to activate from.
    #[must_use]
    pub fn is_activatable(&self, min_quality: f32, max_interval_px: f32) -> bool {
        matches!(
            self.status,
            TraceStatus::Good
                | TraceStatus::Skipped
                | TraceStatus::BadCondition
                | TraceStatus::OutOfBounds
        ) && self.idepth_max.is_finite()
            && self.idepth_best.is_finite()
            && self.idepth_best > 0.0
            && self.quality > min_quality
            && self.last_interval_px < max_interval_px
    }

    /// Whether the point should be given up at an activation, when it was not activated.
    ///
    /// With `prune` (DSO's rule, [`crate::OdometryConfig::prune_immature`]), a point of an
    /// older keyframe goes once its last trace was an outlier or left the image, or once its
    /// interval was never bounded: such a point will not become activatable, and keeping it
    /// keeps its host's "points remaining" fraction up, so the host is not marginalised when
    /// its view is gone. Points of the newest keyframe (`hosted_by_newest`) have not been
    /// traced yet and always stay. Without `prune`, a point goes only after leaving the image
    /// on two traces in a row.
    #[must_use]
    pub fn is_hopeless(&self, prune: bool, hosted_by_newest: bool) -> bool {
        if prune && !hosted_by_newest {
            !self.idepth_max.is_finite()
                || matches!(self.status, TraceStatus::Outlier | TraceStatus::OutOfBounds)
        } else {
            matches!(self.status, TraceStatus::OutOfBounds) && self.outliers_in_a_row >= 2
        }
    }
}

/// State of one residual of an active point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResidualState {
    /// Counted in the window energy.
    Inlier,
    /// Energy above the frame's threshold: left out of the system this linearisation.
    Outlier,
    /// The pattern left the target image.
    OutOfBounds,
}

/// A residual of an active point: its target keyframe and state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointResidual {
    /// The keyframe observing the point.
    pub target: KeyframeId,
    /// Its state at the last linearisation.
    pub state: ResidualState,
    /// Its robust energy at the last linearisation.
    pub energy: f32,
}

/// A point of the window: one inverse depth in its host, residuals in other keyframes.
#[derive(Debug, Clone, PartialEq)]
pub struct ActivePoint {
    /// Stable id.
    pub id: PointId,
    /// The host keyframe.
    pub host: KeyframeId,
    /// Host patch.
    pub patch: HostPatch,
    /// Inverse depth in the host (1 / z).
    pub idepth: f64,
    /// Inverse-depth Hessian of the last linearisation (certainty).
    pub idepth_hessian: f64,
    /// Prior weight on the inverse depth toward `idepth_prior_mean` (0 = none).
    pub idepth_prior: f64,
    /// Mean of that prior.
    pub idepth_prior_mean: f64,
    /// The residuals, one per other keyframe of the window.
    pub residuals: Vec<PointResidual>,
}

impl ActivePoint {
    /// Number of inlier residuals.
    #[must_use]
    pub fn inliers(&self) -> usize {
        self.residuals
            .iter()
            .filter(|r| r.state == ResidualState::Inlier)
            .count()
    }

    /// Deletes the residuals the last BA found spent: those whose pattern left the target
    /// image and, with `drop_outliers`, those above their target's energy threshold, except
    /// the one into `newest` (see [`crate::OdometryConfig::drop_outlier_residuals`]). A deleted
    /// residual is never linearised again, so the point stays out of that keyframe's
    /// equations however its depth moves later.
    pub fn drop_spent_residuals(&mut self, newest: KeyframeId, drop_outliers: bool) {
        self.residuals.retain(|r| match r.state {
            ResidualState::Inlier => true,
            ResidualState::Outlier => !drop_outliers || r.target == newest,
            ResidualState::OutOfBounds => false,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(status: TraceStatus, idepth_max: f64, outliers_in_a_row: u8) -> ImmaturePoint {
        let patch = HostPatch {
            u: 10.0,
            v: 10.0,
            colors: [0.0; PATTERN_SIZE],
            weights: [1.0; PATTERN_SIZE],
            gradient_hessian: [0.0; 3],
        };
        ImmaturePoint {
            status,
            idepth_max,
            outliers_in_a_row,
            ..ImmaturePoint::new(1, 1, patch, 1)
        }
    }

    #[test]
    fn spent_residuals_go_but_the_newest_keyframes_outlier_stays() {
        let residual = |target, state| PointResidual {
            target,
            state,
            energy: 0.0,
        };
        let p = ActivePoint {
            id: 7,
            host: 1,
            patch: HostPatch {
                u: 10.0,
                v: 10.0,
                colors: [0.0; PATTERN_SIZE],
                weights: [1.0; PATTERN_SIZE],
                gradient_hessian: [0.0; 3],
            },
            idepth: 1.0,
            idepth_hessian: 1e3,
            idepth_prior: 0.0,
            idepth_prior_mean: 0.0,
            residuals: vec![
                residual(2, ResidualState::Inlier),
                residual(3, ResidualState::Outlier),
                residual(4, ResidualState::OutOfBounds),
                residual(5, ResidualState::Outlier),
            ],
        };
        let targets = |p: &ActivePoint| p.residuals.iter().map(|r| r.target).collect::<Vec<_>>();
        let mut dropped = p.clone();
        dropped.drop_spent_residuals(5, true);
        assert_eq!(targets(&dropped), [2, 5]);
        let mut kept = p;
        kept.drop_spent_residuals(5, false);
        assert_eq!(targets(&kept), [2, 3, 5]);
    }

    #[test]
    fn pruning_gives_up_outliers_unbounded_and_departed_points_of_older_keyframes() {
        let outlier = point(TraceStatus::Outlier, 2.0, 1);
        let unbounded = point(TraceStatus::Good, f64::INFINITY, 0);
        let departed = point(TraceStatus::OutOfBounds, 2.0, 1);
        let good = point(TraceStatus::Good, 2.0, 0);
        for p in [&outlier, &unbounded, &departed] {
            assert!(p.is_hopeless(true, false), "{p:?}");
            // The newest keyframe's points have not been traced: they stay either way.
            assert!(!p.is_hopeless(true, true), "{p:?}");
            // The old rule keeps them (only two departures in a row drop a point).
            assert!(!p.is_hopeless(false, false), "{p:?}");
        }
        assert!(!good.is_hopeless(true, false));
        assert!(!good.is_hopeless(false, false));
        let departed_twice = point(TraceStatus::OutOfBounds, 2.0, 2);
        assert!(departed_twice.is_hopeless(false, false));
        assert!(departed_twice.is_hopeless(true, false));
    }
}
