//! The Levenberg–Marquardt loop of the coarse tracker, over the motion hypotheses and the
//! pyramid levels, coarse to fine.
//!
//! - A trial step costs a warp and an energy ([`crate::coarse`]); the 8×8 system is built
//!   only for accepted states. The buffers live in a [`TrackerScratch`], so a call allocates
//!   nothing per iteration.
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
//!   8 of 8 converge (pattern tracker: 8; without the coarsest-level dilation of
//!   [`super::reference`]: 7), at 1.25× 7 of 8 (pattern: 5), at 1.5× 3 of 8 (pattern: 3), at
//!   2× 4 of 8 (pattern: 2).
//! - Hypotheses (from [`super::motion_hypotheses`]) are tried in order; one aborts as soon as a
//!   level ends with an RMSE above 1.5× the best seen at that level, and the search stops once
//!   the finest RMSE is below 1.5× the previous frame's (or at the first good result without
//!   one).

use nalgebra::{Isometry3, UnitQuaternion, Vector6};

use crate::camera::Pinhole;
use crate::coarse::{CoarsePoints, CoarseSamples};
use crate::config::{TrackerConfig, MAX_PYRAMID_LEVELS};
use crate::error::{Result, VoError};
use crate::geometry::{exp_se3, renormalized};
use crate::photometric::Energy;
use crate::photometric::{AffineBrightness, Matrix8, ResidualParams, Vector8, WarpModel};
use crate::pyramid::{Pyramid, GRAD_SQUARED};

use super::reference::TrackingReference;
use super::result::{FlowIndicators, PerLevel, TrackingPrior, TrackingQuality, TrackingResult};
use super::MIN_TRACK_POINTS;

/// Intensity scale of `b` in the step norm.
const INTENSITY_SCALE: f64 = 255.0;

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
/// A [`Tracker`] owns one for [`Tracker::track`]; [`Tracker::track_with`] takes one from the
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
/// The buffers are per-frame state, owned without a lock: [`Tracker::track`] takes
/// `&mut self`. To track with one tracker from several threads at once, give each thread its
/// own [`TrackerScratch`] and call [`Tracker::track_with`] on the shared `&Tracker`.
#[derive(Debug)]
pub struct Tracker {
    config: TrackerConfig,
    scratch: TrackerScratch,
}

impl Clone for Tracker {
    /// A tracker with the same configuration and fresh buffers.
    fn clone(&self) -> Self {
        Self {
            config: self.config,
            scratch: TrackerScratch::default(),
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
            scratch: TrackerScratch::default(),
        })
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// Aligns `target` to `reference`, trying `hypotheses` (initial `target_from_reference`
    /// poses, e.g. from [`super::motion_hypotheses`]) in order, in the tracker's own buffers.
    ///
    /// Invalid inputs are errors; a tracking failure is a result whose
    /// [`TrackingResult::quality`] is not [`TrackingQuality::Good`].
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] for no hypotheses, a non-finite hypothesis or prior, or a
    /// target whose pyramid does not match the reference camera;
    /// [`VoError::NotEnoughTexture`] for a blank target image.
    pub fn track(
        &mut self,
        reference: &TrackingReference,
        target: &Pyramid,
        hypotheses: &[Isometry3<f64>],
        prior: &TrackingPrior,
    ) -> Result<TrackingResult> {
        track_hypotheses(
            &self.config,
            &mut self.scratch,
            reference,
            target,
            hypotheses,
            prior,
        )
    }

    /// [`Tracker::track`] in the caller's `scratch` buffers (the results do not depend on
    /// which buffers: every call overwrites them before reading).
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
        track_hypotheses(&self.config, scratch, reference, target, hypotheses, prior)
    }
}

/// The hypothesis search of [`Tracker::track`] and [`Tracker::track_with`]: `hypotheses` in
/// order, each through [`track_one`], keeping the best good result.
fn track_hypotheses(
    config: &TrackerConfig,
    scratch: &mut TrackerScratch,
    reference: &TrackingReference,
    target: &Pyramid,
    hypotheses: &[Isometry3<f64>],
    prior: &TrackingPrior,
) -> Result<TrackingResult> {
    check_inputs(reference, target, hypotheses, prior)?;
    let levels = reference.levels.len().min(MAX_PYRAMID_LEVELS);
    let mut best_rmse = PerLevel::filled(f64::INFINITY, levels);
    let mut best: Option<TrackingResult> = None;
    let mut fallback: Option<TrackingResult> = None;
    for (tried, hypothesis) in hypotheses.iter().enumerate() {
        let abort = best.is_some().then_some(&*best_rmse);
        let attempt = track_one(
            config,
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
                .map_or(f64::INFINITY, |r| r * config.retrack_threshold);
            if prior.last_rmse.is_none() || best_rmse.first().is_some_and(|&r| r < limit) {
                break;
            }
        } else if fallback.is_none() {
            fallback = Some(result);
        }
    }
    let total = hypotheses.len();
    let mut out = best
        .or(fallback)
        .ok_or_else(|| VoError::NoConvergence(format!("all {total} motion hypotheses aborted")))?;
    out.hypotheses_tried = out.hypotheses_tried.max(1);
    Ok(out)
}

/// The input checks of [`Tracker::track`] (see its errors).
fn check_inputs(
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

/// One LM run from `initial`, coarse to fine, in `samples`; aborted early when a level's
/// RMSE exceeds `abort_factor` times the best of earlier hypotheses (`abort`).
#[allow(clippy::too_many_lines)]
fn track_one(
    config: &TrackerConfig,
    samples: &mut CoarseSamples,
    reference: &TrackingReference,
    target: &Pyramid,
    initial: &Isometry3<f64>,
    prior: &TrackingPrior,
    abort: Option<&[f64]>,
) -> Attempt {
    let c = config;
    let levels = reference.levels.len();
    let mut state = State {
        pose: *initial,
        a: prior.affine.a,
        b: prior.affine.b,
    };
    let mut rmse_per_level = PerLevel::filled(f64::NAN, levels);
    let mut iterations_per_level = PerLevel::filled(0, levels);
    let mut quality = TrackingQuality::Good;
    let mut last_energy: Option<Energy> = None;
    let log_ratio = prior.exposure_ratio.ln();
    let mean_depth_scale = reference.mean_inverse_depth;
    let mut aborted = false;
    // Level-0 inliers at the nominal cutoff (see `TrackingResult::inlier_fraction`).
    let mut inliers0 = 0usize;
    let mut in_frame0 = 0usize;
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
        if l == 0 {
            #[allow(clippy::float_cmp)]
            let nominal = if cutoff == c.cutoff {
                lin.energy
            } else {
                // The cutoff was raised: re-warp the accepted state and weigh at the nominal one.
                sample(samples, &state);
                samples.weigh(&params(c.cutoff))
            };
            inliers0 = nominal.num_terms.saturating_sub(nominal.num_saturated);
            in_frame0 = nominal.num_terms;
        }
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
    #[allow(clippy::cast_precision_loss)]
    let inlier_fraction = if in_frame0 > 0 {
        inliers0 as f64 / in_frame0 as f64
    } else {
        0.0
    };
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
            inlier_fraction,
            hypotheses_tried: 1,
            quality,
        },
        aborted,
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
    use crate::geometry::pose_difference;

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
        let mut tracker = Tracker::new(TrackerConfig::default()).unwrap();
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
        assert_eq!(r.rmse_per_level.len(), 5);
    }

    #[test]
    fn results_do_not_depend_on_the_scratch() {
        let truth = exp_se3(&Vector6::new(0.02, -0.01, 0.015, 0.01, -0.008, 0.005));
        let (reference, target) = setup(&truth);
        let mut tracker = Tracker::new(TrackerConfig::default()).unwrap();
        let hypotheses = [Isometry3::identity()];
        let prior = TrackingPrior::default();
        // The tracker's own buffers, fresh and then reused.
        let first = tracker
            .track(&reference, &target, &hypotheses, &prior)
            .unwrap();
        let again = tracker
            .track(&reference, &target, &hypotheses, &prior)
            .unwrap();
        assert_eq!(first, again);
        // One shared tracker, one scratch per thread.
        let shared = &tracker;
        let threaded: Vec<TrackingResult> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..2)
                .map(|_| {
                    scope.spawn(|| {
                        let mut scratch = TrackerScratch::new();
                        shared
                            .track_with(&mut scratch, &reference, &target, &hypotheses, &prior)
                            .unwrap()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert!(threaded.iter().all(|r| *r == first));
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
        let mut tracker = Tracker::new(TrackerConfig::default()).unwrap();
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
}
