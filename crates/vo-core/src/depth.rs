//! Depth of immature points by epipolar line search (DSO's `ImmaturePoint::traceOn`).
//!
//! Each new frame searches, for every immature point of every window keyframe, the segment of
//! the epipolar line that the point's inverse-depth interval projects to: 1-pixel steps of the
//! 8-pixel pattern (rotated by the 2×2 part of `K R K⁻¹`) with the Huber SSD and the affine
//! transfer, then up to 3 Gauss–Newton steps along the line. The interval becomes the best
//! match ± an error bound that grows when the image gradient is perpendicular to the line
//! (`0.2 + 0.2 (a + b) / a`, `a`, `b` the gradient energy along and across it). The ratio of
//! the second-best energy (outside ±2 steps) to the best is the point's quality.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::{Isometry3, Matrix3, Vector3};

use crate::photometric::{huber_weight, PATTERN, PATTERN_SIZE};
use crate::points::{ImmaturePoint, TraceStatus};
use crate::pyramid::PyramidLevel;

/// Border (pixels) the search segment must keep from the image edge.
const TRACE_BORDER: f64 = 4.0;
/// Most search steps along a line.
const MAX_STEPS: usize = 100;
/// Steps around the best excluded from the second-best search.
const TEST_RADIUS: usize = 2;
/// Gauss–Newton refinement steps along the line.
const GN_ITERATIONS: usize = 3;
/// Margin on the outlier energy (DSO `setting_trace_extraSlackOnTH`).
const EXTRA_SLACK: f32 = 1.2;
/// Factor on the error bound below which a search is not worth it (DSO 2).
const MIN_IMPROVEMENT_FACTOR: f64 = 2.0;

/// Settings of a trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceParams {
    /// Huber threshold.
    pub huber: f32,
    /// Per-pixel outlier energy (×8 per point).
    pub outlier_energy: f32,
    /// Search length when the interval is unbounded, pixels.
    pub max_search_px: f64,
    /// Skip searches shorter than this, pixels.
    pub slack_interval: f64,
}

/// The host→target geometry of a trace, in `f64`.
#[derive(Debug, Clone, Copy)]
pub struct TraceGeometry {
    krki: Matrix3<f64>,
    kt: Vector3<f64>,
    a_th: f32,
    b_th: f32,
}

impl TraceGeometry {
    /// For level-0 camera matrix `k`, `target_from_host` and the affine transfer.
    #[must_use]
    pub fn new(k: &Matrix3<f64>, target_from_host: &Isometry3<f64>, a_th: f64, b_th: f64) -> Self {
        let k_inv = k.try_inverse().unwrap_or_else(Matrix3::identity);
        #[allow(clippy::cast_possible_truncation)]
        Self {
            krki: k * target_from_host.rotation.to_rotation_matrix().matrix() * k_inv,
            kt: k * target_from_host.translation.vector,
            a_th: a_th as f32,
            b_th: b_th as f32,
        }
    }

    fn project(&self, pr: &Vector3<f64>, idepth: f64) -> Option<(f64, f64)> {
        let p = pr + self.kt * idepth;
        (p.z > 1e-9).then(|| (p.x / p.z, p.y / p.z))
    }
}

fn inside(level: &PyramidLevel, u: f64, v: f64) -> bool {
    #[allow(clippy::cast_precision_loss)]
    let (w, h) = (level.width() as f64, level.height() as f64);
    u >= TRACE_BORDER
        && v >= TRACE_BORDER
        && u < w - 1.0 - TRACE_BORDER
        && v < h - 1.0 - TRACE_BORDER
}

/// Pattern energy at target pixel `(u, v)` with the rotated offsets.
fn pattern_energy(
    point: &ImmaturePoint,
    level: &PyramidLevel,
    geo: &TraceGeometry,
    offsets: &[[f32; 2]; PATTERN_SIZE],
    u: f64,
    v: f64,
    huber: f32,
) -> f32 {
    bounded_pattern_energy(point, level, geo, offsets, (u, v), huber, f32::INFINITY)
}

/// [`pattern_energy`], abandoned with `INFINITY` as soon as the partial sum exceeds `bound`
/// (the terms are non-negative, so the full energy would exceed it too); below the bound the
/// same value.
#[allow(clippy::cast_possible_truncation)]
fn bounded_pattern_energy(
    point: &ImmaturePoint,
    level: &PyramidLevel,
    geo: &TraceGeometry,
    offsets: &[[f32; 2]; PATTERN_SIZE],
    (u, v): (f64, f64),
    huber: f32,
    bound: f32,
) -> f32 {
    let (u, v) = (u as f32, v as f32);
    let mut e = 0.0;
    for k in 0..PATTERN_SIZE {
        let Some(i) = level.sample_intensity(u + offsets[k][0], v + offsets[k][1], 0.0) else {
            return f32::INFINITY;
        };
        let r = i - (geo.a_th * point.patch.colors[k] + geo.b_th);
        let hw = huber_weight(r, huber);
        e += hw * r * r * (2.0 - hw);
        if e > bound {
            return f32::INFINITY;
        }
    }
    e
}

/// Inverse depth at which the point projects to `(u, v)` on its line, using the coordinate
/// along which the line moves most.
fn idepth_at(geo: &TraceGeometry, pr: &Vector3<f64>, u: f64, v: f64, along_x: bool) -> f64 {
    if along_x {
        (pr.x - u * pr.z) / (u * geo.kt.z - geo.kt.x)
    } else {
        (pr.y - v * pr.z) / (v * geo.kt.z - geo.kt.y)
    }
}

/// Traces `point` into `level` (the target's level 0). Updates its interval, quality and
/// status, and returns the status.
#[allow(clippy::too_many_lines, clippy::cast_possible_truncation)]
pub fn trace(
    point: &mut ImmaturePoint,
    level: &PyramidLevel,
    geo: &TraceGeometry,
    params: &TraceParams,
) -> TraceStatus {
    if point.status == TraceStatus::OutOfBounds && point.outliers_in_a_row >= 2 {
        return TraceStatus::OutOfBounds;
    }
    let pr = geo.krki * Vector3::new(f64::from(point.patch.u), f64::from(point.patch.v), 1.0);
    let Some((u0, v0)) = geo.project(&pr, point.idepth_min) else {
        point.status = TraceStatus::OutOfBounds;
        return point.status;
    };
    if !inside(level, u0, v0) {
        point.status = TraceStatus::OutOfBounds;
        return point.status;
    }
    let (mut u1, mut v1);
    if point.idepth_max.is_finite() {
        let Some((a, b)) = geo.project(&pr, point.idepth_max) else {
            point.status = TraceStatus::OutOfBounds;
            return point.status;
        };
        (u1, v1) = (a, b);
    } else {
        // Direction of increasing inverse depth at the near end.
        let Some((a, b)) = geo.project(&pr, point.idepth_min + 1e-3) else {
            point.status = TraceStatus::OutOfBounds;
            return point.status;
        };
        let (du, dv) = (a - u0, b - v0);
        let n = (du * du + dv * dv).sqrt();
        if !(n > 1e-12) {
            // No translation: the depth is unobservable from this frame.
            point.status = TraceStatus::Skipped;
            return point.status;
        }
        (u1, v1) = (
            u0 + du / n * params.max_search_px,
            v0 + dv / n * params.max_search_px,
        );
    }
    let (du, dv) = (u1 - u0, v1 - v0);
    let mut dist = (du * du + dv * dv).sqrt();
    if !dist.is_finite() {
        point.status = TraceStatus::OutOfBounds;
        return point.status;
    }
    if dist < params.slack_interval {
        point.status = TraceStatus::Skipped;
        return point.status;
    }
    let (dx, dy) = (du / dist, dv / dist);
    // Clip the far end to the image.
    if !inside(level, u1, v1) {
        let mut lo = 0.0;
        let mut hi = dist;
        for _ in 0..20 {
            let mid = 0.5 * (lo + hi);
            if inside(level, u0 + dx * mid, v0 + dy * mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        dist = lo;
        u1 = u0 + dx * dist;
        v1 = v0 + dy * dist;
        let _ = (u1, v1);
    }
    // Error bound from how the host gradient aligns with the line (DSO uses the host's
    // gradient structure with the line direction).
    let [gxx, gxy, gyy] = point.patch.gradient_hessian.map(f64::from);
    let a = dx * dx * gxx + 2.0 * dx * dy * gxy + dy * dy * gyy;
    let b = dy * dy * gxx - 2.0 * dx * dy * gxy + dx * dx * gyy;
    let error_px = if a > 1e-9 {
        0.2 + 0.2 * (a + b) / a
    } else {
        1e3
    };
    if error_px * MIN_IMPROVEMENT_FACTOR >= dist && point.idepth_max.is_finite() {
        point.status = TraceStatus::BadCondition;
        return point.status;
    }
    let error_px = error_px.min(10.0);
    // Rotated pattern.
    let r2 = [
        [geo.krki[(0, 0)], geo.krki[(0, 1)]],
        [geo.krki[(1, 0)], geo.krki[(1, 1)]],
    ];
    let offsets: [[f32; 2]; PATTERN_SIZE] = std::array::from_fn(|k| {
        let (ox, oy) = (f64::from(PATTERN[k][0]), f64::from(PATTERN[k][1]));
        [
            (r2[0][0] * ox + r2[0][1] * oy) as f32,
            (r2[1][0] * ox + r2[1][1] * oy) as f32,
        ]
    });
    #[allow(clippy::cast_sign_loss)]
    let steps = (dist.ceil() as usize).clamp(1, MAX_STEPS);
    #[allow(clippy::cast_precision_loss)]
    let step = dist / steps as f64;
    let mut energies = [f32::INFINITY; MAX_STEPS + 1];
    let (mut best, mut best_i) = (f32::INFINITY, 0usize);
    // Only the best energy and the best one more than `TEST_RADIUS` steps from it are used.
    // Any two steps more than `2 TEST_RADIUS` apart bound the latter from above (one of
    // them lies outside the radius of the final best), so a step whose partial energy
    // passes the smallest such bound can be abandoned without changing either result.
    let (mut bound, mut lagged_min) = (f32::INFINITY, f32::INFINITY);
    for i in 0..=steps {
        if i > 2 * TEST_RADIUS {
            lagged_min = lagged_min.min(energies[i - 2 * TEST_RADIUS - 1]);
        }
        #[allow(clippy::cast_precision_loss)]
        let s = step * i as f64;
        let e = bounded_pattern_energy(
            point,
            level,
            geo,
            &offsets,
            (u0 + dx * s, v0 + dy * s),
            params.huber,
            bound,
        );
        energies[i] = e;
        bound = bound.min(lagged_min.max(e));
        if e < best {
            best = e;
            best_i = i;
        }
    }
    let second = energies
        .iter()
        .take(steps + 1)
        .enumerate()
        .filter(|(i, _)| i.abs_diff(best_i) > TEST_RADIUS)
        .map(|(_, &e)| e)
        .fold(f32::INFINITY, f32::min);
    #[allow(clippy::cast_precision_loss)]
    let mut s_best = step * best_i as f64;
    // Gauss–Newton along the line.
    for _ in 0..GN_ITERATIONS {
        let (u, v) = ((u0 + dx * s_best) as f32, (v0 + dy * s_best) as f32);
        let (mut h, mut g, mut e) = (0.0f64, 0.0f64, 0.0f32);
        let mut ok = true;
        for k in 0..PATTERN_SIZE {
            let Some(smp) = level.sample_compact(u + offsets[k][0], v + offsets[k][1], 0.0) else {
                ok = false;
                break;
            };
            let r = smp[0] - (geo.a_th * point.patch.colors[k] + geo.b_th);
            let hw = huber_weight(r, params.huber);
            let j = f64::from(smp[1]) * dx + f64::from(smp[2]) * dy;
            h += f64::from(hw) * j * j;
            g += f64::from(hw * r) * j;
            e += hw * r * r * (2.0 - hw);
        }
        if !ok || !(h > 1e-9) {
            break;
        }
        let _ = e;
        let delta = (-g / h).clamp(-0.5, 0.5);
        let candidate = (s_best + delta).clamp(0.0, dist);
        let e_new = pattern_energy(
            point,
            level,
            geo,
            &offsets,
            u0 + dx * candidate,
            v0 + dy * candidate,
            params.huber,
        );
        if e_new > best {
            break;
        }
        best = e_new;
        s_best = candidate;
        if delta.abs() < 0.1 {
            break;
        }
    }
    let energy_threshold = PATTERN_SIZE as f32 * params.outlier_energy * EXTRA_SLACK;
    if !(best < energy_threshold) {
        point.outliers_in_a_row = point.outliers_in_a_row.saturating_add(1);
        point.status = if point.outliers_in_a_row >= 2 {
            TraceStatus::OutOfBounds
        } else {
            TraceStatus::Outlier
        };
        return point.status;
    }
    point.outliers_in_a_row = 0;
    let along_x = dx.abs() > dy.abs();
    let (ub, vb) = (u0 + dx * s_best, v0 + dy * s_best);
    let d_best = idepth_at(geo, &pr, ub, vb, along_x);
    let d_a = idepth_at(geo, &pr, ub - dx * error_px, vb - dy * error_px, along_x);
    let d_b = idepth_at(geo, &pr, ub + dx * error_px, vb + dy * error_px, along_x);
    let (lo, hi) = (d_a.min(d_b), d_a.max(d_b));
    if !(d_best.is_finite() && hi.is_finite() && hi > 0.0) {
        point.status = TraceStatus::OutOfBounds;
        return point.status;
    }
    point.idepth_min = lo.max(0.0);
    point.idepth_max = hi;
    point.idepth_best = d_best.max(1e-6);
    point.quality = if best > 0.0 {
        second / best
    } else {
        f32::INFINITY
    };
    #[allow(clippy::cast_possible_truncation)]
    {
        point.last_interval_px = (2.0 * error_px) as f32;
    }
    point.status = TraceStatus::Good;
    point.status
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pinhole;
    use crate::geometry::exp_se3;
    use crate::points::HostPatch;
    use crate::pyramid::Pyramid;
    use nalgebra::Vector6;

    fn camera() -> Pinhole {
        Pinhole::new(500.0, 500.0, 319.5, 239.5, 640, 480).unwrap()
    }

    fn texture(x: f64, y: f64) -> f64 {
        128.0
            + 50.0 * (x * 23.0).sin() * (y * 19.0).cos()
            + 30.0 * (x * 7.0 + y * 11.0).sin()
            + 20.0 * (x * 61.0 - y * 47.0).cos()
    }

    /// A fronto-parallel plane at depth 2 seen from `target_from_host`.
    fn plane(target_from_host: &Isometry3<f64>) -> Pyramid {
        let cam = camera();
        let host_from_target = target_from_host.inverse();
        let img: Vec<f32> = (0..640 * 480)
            .map(|i| {
                let ray = cam.unproject(
                    nalgebra::Point2::new((i % 640) as f64, (i / 640) as f64),
                    1.0,
                );
                let o = host_from_target.translation.vector;
                let d = host_from_target.rotation * ray;
                let t = (2.0 - o.z) / d.z;
                let p = o + d * t;
                texture(p.x, p.y) as f32
            })
            .collect();
        Pyramid::from_f32(&cam, &img).unwrap()
    }

    #[test]
    fn finds_the_true_depth_of_a_plane() {
        let host = plane(&Isometry3::identity());
        let motion = exp_se3(&Vector6::new(0.05, 0.01, 0.0, 0.0, 0.005, 0.0));
        let target = plane(&motion);
        let geo = TraceGeometry::new(&camera().k_matrix(), &motion, 1.0, 0.0);
        let params = TraceParams {
            huber: 9.0,
            outlier_energy: 144.0,
            max_search_px: 0.027 * 1120.0,
            slack_interval: 1.5,
        };
        let mut good = 0;
        let mut total = 0;
        for (u, v) in [
            (200.0, 150.0),
            (320.0, 240.0),
            (400.0, 300.0),
            (150.0, 350.0),
        ] {
            let patch = HostPatch::read(host.level(0).unwrap(), u, v, 2500.0).unwrap();
            let mut p = ImmaturePoint::new(0, 0, patch, 1);
            let s = trace(&mut p, target.level(0).unwrap(), &geo, &params);
            total += 1;
            if s == TraceStatus::Good {
                good += 1;
                assert!(
                    p.idepth_min <= 0.5 + 0.05 && p.idepth_max >= 0.5 - 0.05,
                    "interval [{}, {}] misses 0.5",
                    p.idepth_min,
                    p.idepth_max
                );
                assert!((p.idepth_best - 0.5).abs() < 0.05, "best {}", p.idepth_best);
            }
        }
        assert!(good >= 3, "{good} of {total} traced");
    }
}
