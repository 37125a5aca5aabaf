//! When a frame becomes a keyframe (DSO's rule in `FullSystem::addActiveFrame`), and which
//! keyframes leave the window (`flagFramesForMarginalization`).

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::Vector3;

use crate::odometry_config::OdometryConfig;
use crate::track::TrackingResult;

/// Why a frame became a keyframe (or did not).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyframeDecision {
    /// Whether a keyframe is due.
    pub needed: bool,
    /// DSO's flow + brightness score (a keyframe above 1).
    pub score: f64,
}

/// DSO's keyframe rule: `kfGlobalWeight · (flow score + affine score) > 1`, or the tracking
/// RMSE above `keyframe_rmse_factor` × the first RMSE against this keyframe, or (optional) a
/// fixed number of frames since the last keyframe.
#[must_use]
pub fn keyframe_decision(
    result: &TrackingResult,
    first_rmse: Option<f64>,
    frames_since_keyframe: usize,
    width: usize,
    height: usize,
    config: &OdometryConfig,
) -> KeyframeDecision {
    let score =
        config.keyframe_weight * result.flow.keyframe_score(width, height, result.log_affine);
    let rmse = result
        .rmse_per_level
        .first()
        .copied()
        .unwrap_or(f64::INFINITY);
    let by_rmse = first_rmse.is_some_and(|f| rmse > config.keyframe_rmse_factor * f);
    let by_count = config.max_frames_between_keyframes > 0
        && frames_since_keyframe >= config.max_frames_between_keyframes;
    KeyframeDecision {
        needed: score > 1.0 || by_rmse || by_count,
        score,
    }
}

/// What the marginalisation rule needs to know of a window keyframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowFrameInfo {
    /// Camera centre in world coordinates.
    pub centre: Vector3<f64>,
    /// Fraction of the points it hosted that remain (active + immature).
    pub points_remaining: f64,
    /// `|log a|` of its brightness relative to the newest keyframe.
    pub log_affine_to_newest: f64,
}

/// DSO's `flagFramesForMarginalization` for a window (oldest first) that has just received
/// its newest keyframe (the last entry): frames whose points mostly left view or whose
/// brightness changed too much go first, keeping `min_keyframes`; if the window would still
/// exceed `max_keyframes`, the frame with the smallest distance score
/// `√d(i, newest) · Σ_j 1 / (d(i, j) + 10⁻⁵)` … (DSO maximises its negative) goes, never the
/// newest two. Returns window indices.
#[must_use]
pub fn frames_to_marginalize(frames: &[WindowFrameInfo], config: &OdometryConfig) -> Vec<usize> {
    let n = frames.len();
    let mut flagged = vec![false; n];
    let mut remaining = n;
    if n < 2 {
        return Vec::new();
    }
    for i in 0..n - 2 {
        if remaining <= config.min_keyframes {
            break;
        }
        let f = &frames[i];
        if f.points_remaining < config.min_points_remaining
            || f.log_affine_to_newest > config.max_log_affine_in_window
        {
            flagged[i] = true;
            remaining -= 1;
        }
    }
    if remaining > config.max_keyframes {
        let newest = frames[n - 1].centre;
        let mut best: Option<(usize, f64)> = None;
        for i in 0..n - 2 {
            if flagged[i] {
                continue;
            }
            let d_new = (frames[i].centre - newest).norm();
            let mut sum = 0.0;
            for j in 0..n - 1 {
                if j == i || flagged[j] {
                    continue;
                }
                sum += 1.0 / ((frames[i].centre - frames[j].centre).norm() + 1e-5);
            }
            let score = d_new.sqrt() * sum;
            if best.is_none_or(|(_, s)| score > s) {
                best = Some((i, score));
            }
        }
        if let Some((i, _)) = best {
            flagged[i] = true;
        }
    }
    (0..n).filter(|&i| flagged[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(x: f64) -> WindowFrameInfo {
        WindowFrameInfo {
            centre: Vector3::new(x, 0.0, 0.0),
            points_remaining: 1.0,
            log_affine_to_newest: 0.0,
        }
    }

    #[test]
    fn a_full_window_drops_one_frame_but_never_the_newest_two() {
        let config = OdometryConfig::default();
        let frames: Vec<_> = (0..8).map(|i| info(f64::from(i) * 0.1)).collect();
        let m = frames_to_marginalize(&frames, &config);
        assert_eq!(m.len(), 1);
        assert!(m[0] < 6);
        // A window at its size drops nothing.
        assert!(frames_to_marginalize(&frames[..7], &config).is_empty());
    }

    #[test]
    fn frames_without_points_go_first() {
        let config = OdometryConfig::default();
        let mut frames: Vec<_> = (0..6).map(|i| info(f64::from(i))).collect();
        frames[2].points_remaining = 0.01;
        assert_eq!(frames_to_marginalize(&frames, &config), vec![2]);
    }
}
