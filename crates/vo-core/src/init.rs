//! Monocular initialisation (DSO's `CoarseInitializer`): the pose of each new frame relative to
//! the first, jointly with the inverse depths of the first frame's points, coarse to fine.
//!
//! Every level is a two-keyframe photometric bundle adjustment ([`crate::window`]) with the
//! first frame held by a strong prior. Until there is parallax a regulariser pulls every
//! inverse depth toward 1 and the translation toward 0 (DSO's `α_W`), so the rotation explains
//! the flow first; once the regularised state has moved far enough
//! ([`OdometryConfig::init_snap_threshold`], DSO's snap energy), or once its RMSE has risen
//! ([`OdometryConfig::init_snap_rmse_rise`]), the regulariser is released ("snap"). After
//! [`OdometryConfig::init_frames_after_snap`] more frames the solution is checked (RMSE,
//! fraction of well-constrained points, parallax) and handed to the window, or rejected so
//! that the caller retries from a later frame: a bad start never freezes a wrong scale.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector, Isometry3};

use crate::frame::FrameState;
use crate::odometry_config::OdometryConfig;
use crate::photometric::AffineBrightness;
use crate::points::{ActivePoint, HostPatch, PointResidual, ResidualState};
use crate::pyramid::Pyramid;
use crate::select::SelectedPixel;
use crate::window::{optimize, BaParams, MarginalPrior, ProblemFrame, Reduced, FRAME_DOF};

/// LM iterations per level, finest first (DSO `{5, 5, 10, 30, 50}`).
const ITERATIONS_PER_LEVEL: [usize; 6] = [5, 5, 10, 30, 50, 50];
/// Prior weight holding the first frame (pose and affine) in place.
const FIRST_FRAME_PRIOR: f64 = 1e10;
/// After the snap each inverse depth is coupled to `0.2 d + 0.8 · median(neighbours)` with this
/// weight (DSO's `couplingWeight`): a point without texture along its epipolar line stays
/// finite, and the depths stay spatially coherent, so the two-view problem cannot settle in a
/// bent map (measured: a forward-moving corridor render initialised into a yaw + sideways
/// solution, 0.8° per frame of false rotation, with a global-mean prior instead).
const COUPLING_WEIGHT: f64 = 1.0;
/// Neighbours of each point in the coupling (DSO: 10, from a k-d tree).
const COUPLING_NEIGHBOURS: usize = 10;
/// Points whose inverse-depth Hessian exceeds this count as constrained.
const CONSTRAINED_IDEPTH_HESSIAN: f64 = 100.0;
/// Fewest constrained points, as a fraction, for the result to be accepted.
const MIN_CONSTRAINED_FRACTION: f64 = 0.2;
/// Largest translation, in mean depths, of an accepted initialisation. Two views a whole
/// scene depth apart share little; a solution beyond it has pushed the points toward
/// infinity (measured on a 320×240 room: a fresh restart at the check reached a lower RMSE,
/// 1.69 against 2.57, with |t| = 52 mean depths and 23 % of the points constrained, and the
/// run that took it ended 0.7 m off; the continued solution had |t| = 0.06).
const MAX_INIT_TRANSLATION: f64 = 1.0;

/// Where initialisation stands after a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitProgress {
    /// Still collecting parallax.
    Collecting,
    /// Done: [`Initializer::result`] holds the first map.
    Ready,
    /// This try failed (bad residual, too few constrained points or no parallax in time):
    /// start again from a later frame.
    Failed,
}

/// The first map: the first frame's points with normalised inverse depths (mean 1), and the
/// pose of the last frame.
#[derive(Debug, Clone)]
pub struct InitResult {
    /// Level-0 points of the first frame with their inverse depths.
    pub points: Vec<(HostPatch, f64, u8)>,
    /// `last_from_first`, translation scaled with the depths.
    pub last_from_first: Isometry3<f64>,
    /// Affine brightness of the last frame relative to the first (which has 0).
    pub last_affine: AffineBrightness,
    /// Final RMSE of the two-frame problem (intensity units).
    pub rmse: f64,
}

/// The initialiser of one try.
#[derive(Debug, Clone)]
pub struct Initializer {
    first: Pyramid,
    first_exposure: f64,
    /// Points per level (same order on every level; a point missing on a level has no
    /// residual there).
    levels: Vec<Vec<ActivePoint>>,
    block_factors: Vec<u8>,
    present: Vec<Vec<bool>>,
    /// The [`COUPLING_NEIGHBOURS`] nearest points (level-0 pixels) of each point.
    neighbours: Vec<Vec<u32>>,
    state: FrameState,
    snapped: bool,
    frames: usize,
    frames_since_snap: usize,
    last_rmse: f64,
    /// The RMSE after the first added frame (NaN before it), the yardstick of
    /// [`OdometryConfig::init_snap_rmse_rise`].
    first_rmse: f64,
    scratch: Reduced,
}

impl Initializer {
    /// Starts on `first` with the selected `pixels` (level 0).
    #[must_use]
    pub fn new(
        first: Pyramid,
        first_exposure: f64,
        pixels: &[SelectedPixel],
        config: &OdometryConfig,
    ) -> Self {
        let n_levels = first.num_levels();
        let mut levels = vec![Vec::with_capacity(pixels.len()); n_levels];
        let mut present = vec![Vec::with_capacity(pixels.len()); n_levels];
        let mut block_factors = Vec::with_capacity(pixels.len());
        let mut id = 0u64;
        for px in pixels {
            #[allow(clippy::cast_precision_loss)]
            let (u0, v0) = (px.x as f32, px.y as f32);
            // Level 0 must work for the point to count at all.
            let Some(p0) = HostPatch::read(&first.levels()[0], u0, v0, config.gradient_weight_c2)
            else {
                continue;
            };
            block_factors.push(px.block_factor);
            for (l, level) in first.levels().iter().enumerate() {
                #[allow(clippy::cast_possible_truncation)]
                let s = 0.5f32.powi(l as i32);
                let patch = if l == 0 {
                    Some(p0)
                } else {
                    HostPatch::read(
                        level,
                        (u0 + 0.5) * s - 0.5,
                        (v0 + 0.5) * s - 0.5,
                        config.gradient_weight_c2,
                    )
                };
                present[l].push(patch.is_some());
                levels[l].push(ActivePoint {
                    id,
                    host: 0,
                    patch: patch.unwrap_or(p0),
                    idepth: 1.0,
                    idepth_hessian: 0.0,
                    idepth_prior: config.init_regularizer,
                    idepth_prior_mean: 1.0,
                    residuals: if patch.is_some() {
                        vec![PointResidual {
                            target: 1,
                            state: ResidualState::Inlier,
                            energy: 0.0,
                        }]
                    } else {
                        Vec::new()
                    },
                });
            }
            id += 1;
        }
        let neighbours = nearest_neighbours(&levels[0], COUPLING_NEIGHBOURS);
        Self {
            first,
            first_exposure,
            levels,
            block_factors,
            present,
            neighbours,
            state: FrameState {
                cam_from_world: Isometry3::identity(),
                affine: AffineBrightness::default(),
            },
            snapped: false,
            frames: 0,
            frames_since_snap: 0,
            last_rmse: f64::INFINITY,
            first_rmse: f64::NAN,
            scratch: Reduced::default(),
        }
    }

    /// Number of points being initialised.
    #[must_use]
    pub fn num_points(&self) -> usize {
        self.levels.first().map_or(0, Vec::len)
    }

    /// Whether the regulariser has been released.
    #[must_use]
    pub fn snapped(&self) -> bool {
        self.snapped
    }

    /// The current estimate of `frame_from_first`.
    #[must_use]
    pub fn pose(&self) -> Isometry3<f64> {
        self.state.cam_from_world
    }

    /// The first frame's pyramid.
    #[must_use]
    pub fn first(&self) -> &Pyramid {
        &self.first
    }

    fn mean_idepth(&self) -> f64 {
        let pts = &self.levels[0];
        if pts.is_empty() {
            return 1.0;
        }
        #[allow(clippy::cast_precision_loss)]
        let n = pts.len() as f64;
        pts.iter().map(|p| p.idepth).sum::<f64>() / n
    }

    /// Whether the current solution may become the first map: enough constrained points
    /// ([`MIN_CONSTRAINED_FRACTION`]) and a translation between the parallax a check needs
    /// ([`OdometryConfig::init_snap_translation`]) and [`MAX_INIT_TRANSLATION`].
    fn plausible(&self, config: &OdometryConfig) -> bool {
        let n_points = self.num_points();
        let t = self.translation_in_mean_depths();
        let constrained = self.levels[0]
            .iter()
            .zip(&self.present[0])
            .filter(|(p, &ok)| {
                ok && p.idepth_hessian > CONSTRAINED_IDEPTH_HESSIAN && p.idepth > 0.0
            })
            .count();
        #[allow(clippy::cast_precision_loss)]
        let fraction = constrained as f64 / n_points.max(1) as f64;
        fraction >= MIN_CONSTRAINED_FRACTION
            && t > config.init_snap_translation
            && t < MAX_INIT_TRANSLATION
    }

    /// `|t|` of the second frame in units of the mean depth (the map's scale is arbitrary).
    fn translation_in_mean_depths(&self) -> f64 {
        self.state.cam_from_world.translation.vector.norm() * self.mean_idepth()
    }

    /// `sqrt(|t|² + mean (d − 1)²)`: how far the regulariser is being pulled, translation in
    /// mean depths (DSO's snap energy per point, `α_W` divided out).
    fn regularised_motion(&self) -> f64 {
        let pts = &self.levels[0];
        let t = self.translation_in_mean_depths();
        if pts.is_empty() {
            return t;
        }
        #[allow(clippy::cast_precision_loss)]
        let n = pts.len() as f64;
        let spread = pts.iter().map(|p| (p.idepth - 1.0).powi(2)).sum::<f64>() / n;
        (t * t + spread).sqrt()
    }

    /// Sets every point's inverse-depth prior to `0.2 d + 0.8 · median of its neighbours`
    /// (DSO's `iR`), weight [`COUPLING_WEIGHT`].
    fn couple_to_neighbours(&mut self) {
        let depths: Vec<f64> = self.levels[0].iter().map(|p| p.idepth).collect();
        let mut buf = Vec::with_capacity(COUPLING_NEIGHBOURS);
        let targets: Vec<f64> = self
            .neighbours
            .iter()
            .zip(&depths)
            .map(|(nb, &d)| {
                buf.clear();
                buf.extend(nb.iter().map(|&j| depths[j as usize]));
                if buf.is_empty() {
                    return d;
                }
                buf.sort_unstable_by(f64::total_cmp);
                0.2 * d + 0.8 * buf[buf.len() / 2]
            })
            .collect();
        for lvl in &mut self.levels {
            for (p, &m) in lvl.iter_mut().zip(&targets) {
                p.idepth_prior = COUPLING_WEIGHT;
                p.idepth_prior_mean = m;
            }
        }
    }

    /// This try's points back at rest (inverse depth 1, identity pose), already snapped.
    fn restarted(&self) -> Self {
        let mut fresh = self.clone();
        fresh.state = FrameState {
            cam_from_world: Isometry3::identity(),
            affine: self.state.affine,
        };
        for lvl in &mut fresh.levels {
            for p in lvl {
                p.idepth = 1.0;
                p.idepth_prior = COUPLING_WEIGHT;
                p.idepth_prior_mean = 1.0;
            }
        }
        fresh
    }

    /// Optimises this frame's pose and the inverse depths against the first frame, coarse to
    /// fine from the current state; returns the finest level's RMSE.
    fn solve(&mut self, frame: &Pyramid, exposure: f64, config: &OdometryConfig) -> f64 {
        let n_levels = self.first.num_levels().min(frame.num_levels());
        let n_points = self.num_points();
        let first_state = FrameState {
            cam_from_world: Isometry3::identity(),
            affine: AffineBrightness::default(),
        };
        let ids = [0u64, 1u64];
        let mut rmse = f64::INFINITY;
        for l in (0..n_levels).rev() {
            // Prior: the first frame fixed; before the snap also the translation of this one.
            let mut prior = MarginalPrior::new();
            prior.push_frame(0, first_state);
            prior.push_frame(1, first_state);
            let mut h = DMatrix::zeros(2 * FRAME_DOF, 2 * FRAME_DOF);
            for i in 0..FRAME_DOF {
                h[(i, i)] = FIRST_FRAME_PRIOR;
            }
            if !self.snapped {
                #[allow(clippy::cast_precision_loss)]
                let w = config.init_regularizer * n_points as f64;
                for i in 0..3 {
                    h[(FRAME_DOF + i, FRAME_DOF + i)] = w;
                }
            }
            prior.add(
                &h,
                &DVector::zeros(2 * FRAME_DOF),
                &[first_state, first_state],
            );
            let frames = [
                ProblemFrame {
                    level: &self.first.levels()[l],
                    exposure: self.first_exposure,
                },
                ProblemFrame {
                    level: &frame.levels()[l],
                    exposure,
                },
            ];
            let mut states = [first_state, self.state];
            let params = BaParams {
                iterations: ITERATIONS_PER_LEVEL[l.min(5)],
                huber: config.huber,
                affine_prior: if config.tracker.optimize_affine {
                    [0.0, 0.0]
                } else {
                    [1e12, 1e12]
                },
                lambda: 0.1,
                project_gauge: false,
                force_accept: false,
                first_estimate_jacobians: false,
                min_idepth: config.idepth_floor(),
            };
            let points = &mut self.levels[l];
            let report = optimize(
                &ids,
                &frames,
                &mut states,
                points,
                &prior,
                &params,
                &mut self.scratch,
            );
            self.state = states[1];
            // Share the inverse depths with the other levels.
            let idepths: Vec<f64> = self.levels[l].iter().map(|p| p.idepth).collect();
            for (k, lvl) in self.levels.iter_mut().enumerate() {
                if k == l {
                    continue;
                }
                for (p, &d) in lvl.iter_mut().zip(&idepths) {
                    p.idepth = d;
                }
            }
            #[allow(clippy::cast_precision_loss)]
            if l == 0 {
                let terms = (report.num_inliers * 8).max(1) as f64;
                rmse = (2.0 * (self.scratch.energy.max(0.0)) / terms).sqrt();
            }
        }
        rmse
    }

    /// Adds a frame and optimises it against the first.
    #[allow(clippy::too_many_lines)]
    pub fn add_frame(
        &mut self,
        frame: &Pyramid,
        exposure: f64,
        config: &OdometryConfig,
    ) -> InitProgress {
        self.frames += 1;
        let rmse = self.solve(frame, exposure, config);
        self.last_rmse = rmse;
        if self.first_rmse.is_nan() {
            self.first_rmse = rmse;
        }
        if !self.snapped {
            if self.regularised_motion() > config.init_snap_threshold
                || rmse > config.init_snap_rmse_rise * self.first_rmse
            {
                self.snapped = true;
                self.couple_to_neighbours();
            } else if self.frames >= config.init_max_frames {
                return InitProgress::Failed;
            }
            return InitProgress::Collecting;
        }
        self.couple_to_neighbours();
        self.frames_since_snap += 1;
        if self.frames_since_snap < config.init_frames_after_snap {
            return InitProgress::Collecting;
        }
        // The solution so far was continued frame by frame from a tiny first baseline, where
        // a rotation and a sideways translation explain the flow almost equally well; with the
        // full baseline now, a fresh start from rest can find the other basin. Keep the better.
        let mut rmse = rmse;
        let mut fresh = self.restarted();
        let mut fresh_rmse = fresh.solve(frame, exposure, config);
        fresh.couple_to_neighbours();
        fresh_rmse = fresh_rmse.min(fresh.solve(frame, exposure, config));
        if fresh_rmse < rmse && fresh.plausible(config) {
            fresh.couple_to_neighbours();
            *self = fresh;
            rmse = fresh_rmse;
            self.last_rmse = rmse;
        }
        if !(rmse.is_finite() && rmse < config.init_max_rmse && self.plausible(config)) {
            return InitProgress::Failed;
        }
        InitProgress::Ready
    }

    /// The first map, scaled so that the mean inverse depth of the kept points is 1. Points
    /// that are not constrained (no texture along their line) are left out.
    #[must_use]
    pub fn result(&self) -> InitResult {
        let kept: Vec<&ActivePoint> = self.levels[0]
            .iter()
            .zip(&self.present[0])
            .filter(|(p, &ok)| {
                ok && p.idepth_hessian > CONSTRAINED_IDEPTH_HESSIAN && p.idepth > 1e-3
            })
            .map(|(p, _)| p)
            .collect();
        #[allow(clippy::cast_precision_loss)]
        let mean = if kept.is_empty() {
            1.0
        } else {
            kept.iter().map(|p| p.idepth).sum::<f64>() / kept.len() as f64
        };
        let mut pose = self.state.cam_from_world;
        pose.translation.vector *= mean;
        InitResult {
            points: kept
                .iter()
                .map(|p| {
                    #[allow(clippy::cast_possible_truncation)]
                    let bf = self.block_factors.get(p.id as usize).copied().unwrap_or(1);
                    (p.patch, p.idepth / mean, bf)
                })
                .collect(),
            last_from_first: pose,
            last_affine: self.state.affine,
            rmse: self.last_rmse,
        }
    }
}

/// The `k` nearest other points of each point by level-0 pixel distance (ties by index), by a
/// uniform grid search: exact, and `O(N k)` for the spread-out selections the initialiser uses.
fn nearest_neighbours(points: &[ActivePoint], k: usize) -> Vec<Vec<u32>> {
    let n = points.len();
    if n < 2 || k == 0 {
        return vec![Vec::new(); n];
    }
    let (mut max_u, mut max_v) = (0.0f32, 0.0f32);
    for p in points {
        max_u = max_u.max(p.patch.u);
        max_v = max_v.max(p.patch.v);
    }
    // About k points per cell.
    #[allow(clippy::cast_precision_loss)]
    let cell = ((max_u + 1.0) * (max_v + 1.0) * k as f32 / n as f32)
        .sqrt()
        .max(1.0);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let (gw, gh) = (
        ((max_u + 1.0) / cell).ceil() as usize,
        ((max_v + 1.0) / cell).ceil() as usize,
    );
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); gw * gh];
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let cell_of = |p: &ActivePoint| -> (usize, usize) {
        (
            ((p.patch.u / cell) as usize).min(gw - 1),
            ((p.patch.v / cell) as usize).min(gh - 1),
        )
    };
    for (i, p) in points.iter().enumerate() {
        let (cx, cy) = cell_of(p);
        #[allow(clippy::cast_possible_truncation)]
        grid[cy * gw + cx].push(i as u32);
    }
    let mut out = Vec::with_capacity(n);
    let mut found: Vec<(f32, u32)> = Vec::new();
    for (i, p) in points.iter().enumerate() {
        let (cx, cy) = cell_of(p);
        let mut ring = 0usize;
        loop {
            found.clear();
            let (x0, x1) = (cx.saturating_sub(ring), (cx + ring).min(gw - 1));
            let (y0, y1) = (cy.saturating_sub(ring), (cy + ring).min(gh - 1));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    for &j in &grid[y * gw + x] {
                        if j as usize == i {
                            continue;
                        }
                        let q = &points[j as usize];
                        let d = (q.patch.u - p.patch.u).powi(2) + (q.patch.v - p.patch.v).powi(2);
                        found.push((d, j));
                    }
                }
            }
            found.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let whole = x0 == 0 && y0 == 0 && x1 == gw - 1 && y1 == gh - 1;
            // Exact once the k-th distance is inside the searched square's inscribed radius.
            #[allow(clippy::cast_precision_loss)]
            let radius = ring as f32 * cell;
            if whole || (found.len() >= k && found[k - 1].0 <= radius * radius) {
                break;
            }
            ring += 1;
        }
        out.push(found.iter().take(k).map(|&(_, j)| j).collect());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point_at(u: f32, v: f32) -> ActivePoint {
        ActivePoint {
            id: 0,
            host: 0,
            patch: HostPatch {
                u,
                v,
                colors: [0.0; crate::photometric::PATTERN_SIZE],
                weights: [1.0; crate::photometric::PATTERN_SIZE],
                gradient_hessian: [0.0; 3],
            },
            idepth: 1.0,
            idepth_hessian: 0.0,
            idepth_prior: 0.0,
            idepth_prior_mean: 1.0,
            residuals: Vec::new(),
        }
    }

    #[test]
    fn the_grid_search_finds_the_brute_force_neighbours() {
        // A deterministic scatter with clusters and empty regions.
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            #[allow(clippy::cast_precision_loss)]
            let x = (state >> 33) as f32 / (1u64 << 31) as f32;
            x
        };
        let mut points = Vec::new();
        for i in 0..700 {
            let (u, v) = if i % 3 == 0 {
                (20.0 + 10.0 * next(), 30.0 + 5.0 * next())
            } else {
                (640.0 * next(), 480.0 * next())
            };
            points.push(point_at(u, v));
        }
        let k = 10;
        let fast = nearest_neighbours(&points, k);
        for (i, p) in points.iter().enumerate() {
            let mut all: Vec<(f32, u32)> = points
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(j, q)| {
                    let d = (q.patch.u - p.patch.u).powi(2) + (q.patch.v - p.patch.v).powi(2);
                    #[allow(clippy::cast_possible_truncation)]
                    (d, j as u32)
                })
                .collect();
            all.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let brute: Vec<u32> = all.iter().take(k).map(|&(_, j)| j).collect();
            assert_eq!(fast[i], brute, "point {i}");
        }
        assert!(nearest_neighbours(&points[..1], k)[0].is_empty());
    }
}
