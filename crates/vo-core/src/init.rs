//! Monocular initialisation (DSO's `CoarseInitializer`): the pose of each new frame relative to
//! the first, jointly with the inverse depths of the first frame's points, coarse to fine.
//!
//! Every level is a two-keyframe photometric bundle adjustment ([`crate::window`]) with the
//! first frame held by a strong prior. Until there is parallax a regulariser pulls every
//! inverse depth toward 1 and the translation toward 0 (DSO's `α_W`), so the rotation explains
//! the flow first; once the translation exceeds [`OdometryConfig::init_snap_translation`] mean
//! depths the regulariser is released ("snap"). After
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
/// Weak inverse-depth prior after the snap, so that a point without texture along its
/// epipolar line stays finite.
const WEAK_IDEPTH_PRIOR: f64 = 1.0;
/// Points whose inverse-depth Hessian exceeds this count as constrained.
const CONSTRAINED_IDEPTH_HESSIAN: f64 = 100.0;
/// Fewest constrained points, as a fraction, for the result to be accepted.
const MIN_CONSTRAINED_FRACTION: f64 = 0.2;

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
    state: FrameState,
    snapped: bool,
    frames: usize,
    frames_since_snap: usize,
    last_rmse: f64,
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
        Self {
            first,
            first_exposure,
            levels,
            block_factors,
            present,
            state: FrameState {
                cam_from_world: Isometry3::identity(),
                affine: AffineBrightness::default(),
            },
            snapped: false,
            frames: 0,
            frames_since_snap: 0,
            last_rmse: f64::INFINITY,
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

    /// Adds a frame and optimises it against the first.
    #[allow(clippy::too_many_lines)]
    pub fn add_frame(
        &mut self,
        frame: &Pyramid,
        exposure: f64,
        config: &OdometryConfig,
    ) -> InitProgress {
        self.frames += 1;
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
        self.last_rmse = rmse;
        let mean = self.mean_idepth();
        let t = self.state.cam_from_world.translation.vector.norm() * mean;
        if !self.snapped {
            if t > config.init_snap_translation {
                self.snapped = true;
                for lvl in &mut self.levels {
                    for p in lvl {
                        p.idepth_prior = WEAK_IDEPTH_PRIOR;
                        p.idepth_prior_mean = mean;
                    }
                }
            } else if self.frames >= config.init_max_frames {
                return InitProgress::Failed;
            }
            return InitProgress::Collecting;
        }
        self.frames_since_snap += 1;
        if self.frames_since_snap < config.init_frames_after_snap {
            return InitProgress::Collecting;
        }
        // Check the result.
        let constrained = self.levels[0]
            .iter()
            .zip(&self.present[0])
            .filter(|(p, &ok)| {
                ok && p.idepth_hessian > CONSTRAINED_IDEPTH_HESSIAN && p.idepth > 0.0
            })
            .count();
        #[allow(clippy::cast_precision_loss)]
        let fraction = constrained as f64 / n_points.max(1) as f64;
        if !(rmse.is_finite() && rmse < config.init_max_rmse)
            || fraction < MIN_CONSTRAINED_FRACTION
            || !(t > config.init_snap_translation)
        {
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
