//! Windowed photometric bundle adjustment: keyframe poses, affine brightness and point inverse
//! depths over the 5–7 keyframes of the window (DSO's `FullSystem::optimize`).
//!
//! - [`linearize`]: one (point, target) residual and its blocks.
//! - [`schur`]: the reduced camera system (points eliminated) and back-substitution.
//! - [`marginalize`]: the dense prior left by marginalised points and keyframes.
//! - `point_schur`: the points' Schur terms per host (the hot loop, with an AVX2 variant).
//!
//! The loop is Levenberg–Marquardt on the reduced system: a step is kept only when the total
//! energy (data, point priors, affine priors, marginalisation prior) drops; otherwise the
//! state is restored and the damping grows. The gauge (6 pose DoF and the scale) is fixed by
//! the prior on the first keyframe, carried on by marginalisation, and damped elsewhere.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod linearize;
pub mod marginalize;
mod point_schur;
pub mod schur;

use nalgebra::{DMatrix, DVector, Vector6};

use crate::frame::FrameState;
use crate::geometry::{exp_se3, renormalized};
use crate::points::{ActivePoint, ResidualState};
pub use marginalize::{MarginalPrior, FRAME_DOF};
use schur::{idepth_step, linearize_window, solve_damped, window_index, PairModels, PairSteps};
pub use schur::{ProblemFrame, Reduced, StatePolicy};

/// Settings of one window optimisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaParams {
    /// LM iterations at most.
    pub iterations: usize,
    /// Huber threshold, intensity units.
    pub huber: f32,
    /// Prior weights on every keyframe's `a` and `b` toward 0.
    pub affine_prior: [f64; 2],
    /// Initial damping (on the Jacobi-scaled system).
    pub lambda: f64,
    /// Remove the gauge directions (a global rigid motion and the scale) from every step, as
    /// DSO's `SOLVER_ORTHOGONALIZE_X_LATER` does. The photometric energy cannot see them, so
    /// a step along them is noise amplified by the damping; measured: without it the window's
    /// scale jumps by ~8 % between consecutive optimisations and runs away within 60 frames.
    pub project_gauge: bool,
    /// Accept every step (DSO's `setting_forceAceptStep`) instead of LM's energy test.
    pub force_accept: bool,
    /// Evaluate the Jacobians' geometric and affine factors at the keyframes' first estimates
    /// (the prior's linearisation points) instead of their current states (DSO's FEJ): the
    /// window and its marginalisation prior are then linearised at one point per keyframe.
    pub first_estimate_jacobians: bool,
    /// Lowest inverse depth a step may give a point (see
    /// [`crate::OdometryConfig::min_idepth`]); a point held there is removed by the caller.
    pub min_idepth: f64,
}

/// The 7 gauge directions of the window (window order, `8N` each): a left perturbation
/// `exp(ε)` of the world moves every `cam_from_world` by `−Ad(T_i) ε`; a scale `1 + ε` moves
/// every translation by `ε t_i`.
#[must_use]
pub fn gauge_directions(states: &[FrameState]) -> Vec<DVector<f64>> {
    let n = states.len() * FRAME_DOF;
    let mut out = Vec::with_capacity(7);
    for k in 0..6 {
        let mut v = DVector::zeros(n);
        for (i, s) in states.iter().enumerate() {
            let ad = linearize::adjoint(&s.cam_from_world);
            for r in 0..6 {
                v[i * FRAME_DOF + r] = -ad[(r, k)];
            }
        }
        out.push(v);
    }
    let mut v = DVector::zeros(n);
    for (i, s) in states.iter().enumerate() {
        let t = s.cam_from_world.translation.vector;
        for r in 0..3 {
            v[i * FRAME_DOF + r] = t[r];
        }
    }
    out.push(v);
    out
}

/// Removes the components of `dx` along `directions` (least squares).
fn project_out(dx: &mut DVector<f64>, directions: &[DVector<f64>]) {
    let k = directions.len();
    let mut a = DMatrix::zeros(k, k);
    let mut b = DVector::zeros(k);
    for i in 0..k {
        b[i] = directions[i].dot(dx);
        for j in 0..k {
            a[(i, j)] = directions[i].dot(&directions[j]);
        }
    }
    for i in 0..k {
        a[(i, i)] += 1e-12;
    }
    let Some(c) = a.cholesky().map(|ch| ch.solve(&b)) else {
        return;
    };
    for i in 0..k {
        dx.axpy(-c[i], &directions[i], 1.0);
    }
}

/// What an optimisation did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaReport {
    /// Iterations run.
    pub iterations: usize,
    /// Steps accepted.
    pub accepted: usize,
    /// Total energy before and after.
    pub energy_before: f64,
    /// See [`BaReport::energy_before`].
    pub energy_after: f64,
    /// Inlier residuals at the end.
    pub num_inliers: usize,
}

/// DSO's per-keyframe outlier threshold from the energies of the residuals into it:
/// `(0.5 · 26 + 0.5 · 1.5 · √e₇₀)²` with `e₇₀` the 70th percentile.
#[must_use]
pub fn frame_thresholds(
    ids: &[u64],
    frames: &[ProblemFrame<'_>],
    states: &[FrameState],
    points: &[ActivePoint],
    huber: f32,
) -> Vec<f64> {
    let models = PairModels::new(frames, states, None);
    let n = ids.len();
    let mut energies: Vec<Vec<f32>> = vec![Vec::new(); n];
    for point in points {
        let Some(h) = window_index(ids, point.host) else {
            continue;
        };
        for res in &point.residuals {
            let Some(t) = window_index(ids, res.target) else {
                continue;
            };
            #[allow(clippy::cast_possible_truncation)]
            if let Some(e) = linearize::residual_energy(
                &point.patch,
                point.idepth as f32,
                frames[t].level,
                models.warp(h, t),
                huber,
            ) {
                energies[t].push(e as f32);
            }
        }
    }
    energies
        .iter_mut()
        .map(|e| schur::dso_threshold(e))
        .collect()
}

/// The total energy and full system (data + priors) at the current states.
fn assemble(
    reduced: &Reduced,
    states: &[FrameState],
    prior: &MarginalPrior,
    params: &BaParams,
) -> (DMatrix<f64>, DVector<f64>, f64) {
    let (mut h, mut g, mut energy) = if prior.ids().len() == states.len() {
        let (hp, gp, ep) = prior.at(states);
        (&reduced.h + hp, &reduced.g + gp, reduced.energy + ep)
    } else {
        (reduced.h.clone(), reduced.g.clone(), reduced.energy)
    };
    for (i, s) in states.iter().enumerate() {
        let (ia, ib) = (i * FRAME_DOF + 6, i * FRAME_DOF + 7);
        h[(ia, ia)] += params.affine_prior[0];
        h[(ib, ib)] += params.affine_prior[1];
        g[ia] += params.affine_prior[0] * s.affine.a;
        g[ib] += params.affine_prior[1] * s.affine.b;
        energy += 0.5
            * (params.affine_prior[0] * s.affine.a.powi(2)
                + params.affine_prior[1] * s.affine.b.powi(2));
    }
    (h, g, energy)
}

/// Mean inverse depth of the points (1 when there are none).
fn mean_idepth(points: &[ActivePoint]) -> f64 {
    if points.is_empty() {
        return 1.0;
    }
    #[allow(clippy::cast_precision_loss)]
    let n = points.len() as f64;
    points.iter().map(|p| p.idepth.abs()).sum::<f64>() / n
}

/// Applies a frame step `dx` (window order) and the points' back-substituted steps.
fn apply_step(
    models: &PairModels,
    states: &mut [FrameState],
    points: &mut [ActivePoint],
    reduced: &Reduced,
    dx: &DVector<f64>,
    min_idepth: f64,
) {
    for (i, s) in states.iter_mut().enumerate() {
        let o = i * FRAME_DOF;
        let xi = Vector6::from_fn(|r, _| dx[o + r]);
        s.cam_from_world = renormalized(exp_se3(&xi) * s.cam_from_world);
        s.affine.a += dx[o + 6];
        s.affine.b += dx[o + 7];
    }
    let steps = PairSteps::new(models, dx);
    for (p, point) in points.iter_mut().enumerate() {
        let step = idepth_step(reduced, &steps, p);
        // Keep inverse depths above the floor: a point pushed below it is removed later.
        point.idepth = (point.idepth + step).max(min_idepth);
    }
}

/// Optimises `states` (window order, ids `ids`) and the inverse depths of `points`.
///
/// Residual states are assigned once at the start (outliers by DSO's per-keyframe thresholds,
/// [`frame_thresholds`], taken from the first linearisation's energies); the
/// step is LM on the reduced system with `prior` (which must be over `ids`, or empty).
#[allow(clippy::too_many_arguments)]
pub fn optimize(
    ids: &[u64],
    frames: &[ProblemFrame<'_>],
    states: &mut [FrameState],
    points: &mut [ActivePoint],
    prior: &MarginalPrior,
    params: &BaParams,
    scratch: &mut Reduced,
) -> BaReport {
    let first_estimates: Option<Vec<FrameState>> = (params.first_estimate_jacobians
        && prior.ids() == ids)
        .then(|| prior.linearization_points().to_vec());
    let fej = first_estimates.as_deref();
    linearize_window(
        ids,
        frames,
        states,
        fej,
        points,
        params.huber,
        StatePolicy::AssignDso,
        scratch,
    );
    let penalty = scratch.thresholds.iter().copied().fold(0.0, f64::max);
    let (mut h, mut g, mut energy) = assemble(scratch, states, prior, params);
    let mut report = BaReport {
        energy_before: energy,
        ..BaReport::default()
    };
    let mut lambda = params.lambda;
    let mut trial = scratch.take_spare();
    for _ in 0..params.iterations {
        report.iterations += 1;
        let Some(mut dx) = solve_damped(&h, &g, lambda) else {
            lambda *= 10.0;
            continue;
        };
        if params.project_gauge {
            project_out(&mut dx, &gauge_directions(fej.unwrap_or(states)));
        }
        let saved_states: Vec<FrameState> = states.to_vec();
        let saved_idepths: Vec<f64> = points.iter().map(|p| p.idepth).collect();
        let models = PairModels::new(frames, states, fej);
        apply_step(&models, states, points, scratch, &dx, params.min_idepth);
        trial.share_buffer_from(scratch);
        linearize_window(
            ids,
            frames,
            states,
            fej,
            points,
            params.huber,
            StatePolicy::Keep { penalty },
            &mut trial,
        );
        let (h_new, g_new, e_new) = assemble(&trial, states, prior, params);
        if e_new.is_finite() && (e_new <= energy || params.force_accept) {
            report.accepted += 1;
            std::mem::swap(scratch, &mut trial);
            h = h_new;
            g = g_new;
            let small = converged(&dx, states.len(), mean_idepth(points));
            energy = e_new;
            lambda = (lambda * 0.5).max(1e-7);
            if small {
                break;
            }
        } else {
            states.copy_from_slice(&saved_states);
            for (p, d) in points.iter_mut().zip(saved_idepths) {
                p.idepth = d;
            }
            lambda *= 4.0;
        }
    }
    scratch.share_buffer_from(&mut trial);
    scratch.put_spare(trial);
    report.energy_after = energy;
    report.num_inliers = points
        .iter()
        .flat_map(|p| p.residuals.iter())
        .filter(|r| r.state == ResidualState::Inlier)
        .count();
    report
}

/// DSO's stopping rule (`doStepFromBackup`): the step's RMS over the keyframes below
/// `6·10⁻⁴` in `a`, `6·10⁻⁵` in `b`, rotation and translation (the translation in units of
/// the mean inverse depth, so the rule does not depend on the map's scale).
fn converged(dx: &DVector<f64>, n: usize, mean_idepth: f64) -> bool {
    const TH: f64 = 1.2; // DSO setting_thOptIterations
    if n == 0 {
        return true;
    }
    let (mut st, mut sr, mut sa, mut sb) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..n {
        let o = i * FRAME_DOF;
        st += dx[o].powi(2) + dx[o + 1].powi(2) + dx[o + 2].powi(2);
        sr += dx[o + 3].powi(2) + dx[o + 4].powi(2) + dx[o + 5].powi(2);
        sa += dx[o + 6].powi(2);
        sb += dx[o + 7].powi(2);
    }
    #[allow(clippy::cast_precision_loss)]
    let k = n as f64;
    (sa / k).sqrt() < 5e-4 * TH
        && (sb / k).sqrt() < 5e-5 * TH
        && (sr / k).sqrt() < 5e-5 * TH
        && (st / k).sqrt() * mean_idepth < 5e-5 * TH
}
