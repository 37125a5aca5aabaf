//! The photometric residual of one (point, target keyframe) pair and its linearisation: the
//! relative pose, relative affine and inverse-depth blocks a Schur complement needs.
//!
//! # Model
//! A point of host `h` at pixel `p` with inverse depth `d` and pattern intensities `c_k`
//! warps its pattern pixels into target `t` through `T_th = T_t T_h⁻¹` (cam-from-world poses)
//! and `r_k = I_t(p'_k) − a_th (c_k − b_h) − b_t` with `a_th = e^{a_t − a_h} τ_t / τ_h` (DSO's
//! `AffLight::fromToVecExposure`).
//!
//! # Relative unknowns
//! `y = [ξ (6); α; β]`: a left perturbation `ξ` of `T_th`, `α` the log-brightness change
//! (`∂r/∂α = −a_th (c − b_h)`) and `β` the target offset (`∂r/∂β = −1`), plus `d`.
//! [`PairJacobian`] maps `y` to the absolute unknowns of both keyframes,
//! `[δ_h; a_h; b_h; δ_t; a_t; b_t]`: `ξ = δ_t − Ad(T_th) δ_h`, `α = a_t − a_h`,
//! `β = b_t − a_th b_h`.
//!
//! # Factorisation (DSO)
//! `∂r_k/∂ξ = ∇I_t(p'_k)ᵀ G`, `∂r_k/∂d = ∇I_t(p'_k)ᵀ g_d` with the 2×6 `G` and 2×1 `g_d`
//! evaluated once at the pattern centre; only 2×2 and 2-vector sums over the pattern are formed
//! per residual, then mapped through `G` once.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::{Isometry3, Matrix2, Matrix6, SMatrix, Vector2};

use crate::geometry::skew;
use crate::photometric::{huber_weight, Matrix8, Vector8, WarpModel, PATTERN, PATTERN_CENTRE};
use crate::photometric::{PATTERN_SIZE, SAMPLE_MARGIN};
use crate::points::HostPatch;
use crate::pyramid::PyramidLevel;

/// The linearised residual of one (point, target) pair in relative unknowns.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResidualLinearization {
    /// Robust (Huber) energy `Σ w_k ρ(r_k)`.
    pub energy: f64,
    /// `Σ w J_y J_yᵀ` (relative 8×8).
    pub h_yy: Matrix8,
    /// `Σ w J_y r`.
    pub g_y: Vector8,
    /// `Σ w J_y J_d`.
    pub h_yd: Vector8,
    /// `Σ w J_d²`.
    pub h_dd: f64,
    /// `Σ w J_d r`.
    pub g_d: f64,
    /// Target pixel of the pattern centre.
    pub centre: (f32, f32),
}

/// Warps the pattern; `None` when a pixel leaves the target (less [`SAMPLE_MARGIN`]) or goes
/// behind the camera. Returns `(r_k, ∇I_k)` per pixel and the centre's `(u', v', z)`.
#[inline(always)]
#[allow(clippy::type_complexity)]
fn sample_pattern(
    patch: &HostPatch,
    idepth: f32,
    target: &PyramidLevel,
    model: &WarpModel,
    b_host: f32,
) -> Option<(
    [f32; PATTERN_SIZE],
    [[f32; 2]; PATTERN_SIZE],
    (f32, f32, f32),
)> {
    // All eight warps first, then the checks and samples: the same values as warping and
    // sampling pixel by pixel, but a loop without exits, which the compiler turns into vector
    // arithmetic (the two divisions per pixel then go four or eight at a time).
    let (mut tu, mut tv, mut tz) = (
        [0.0f32; PATTERN_SIZE],
        [0.0; PATTERN_SIZE],
        [0.0; PATTERN_SIZE],
    );
    for k in 0..PATTERN_SIZE {
        (tu[k], tv[k], tz[k]) =
            model.warp(patch.u + PATTERN[k][0], patch.v + PATTERN[k][1], idepth);
    }
    if !tz.iter().all(|&z| z > 0.0) {
        return None;
    }
    let mut r = [0.0; PATTERN_SIZE];
    let mut g = [[0.0; 2]; PATTERN_SIZE];
    let (a, b) = (model.a_rel(), model.b());
    for k in 0..PATTERN_SIZE {
        let s = target.sample_compact(tu[k], tv[k], SAMPLE_MARGIN)?;
        // `b` is b_th = b_t − a_th b_h, so this is I_t − a_th (c − b_h) − b_t.
        r[k] = s[0] - (a * patch.colors[k] + b);
        g[k] = [s[1], s[2]];
    }
    let _ = b_host;
    let c = PATTERN_CENTRE;
    Some((r, g, (tu[c], tv[c], tz[c])))
}

/// The robust energy of one residual, or `None` when it leaves the target.
#[must_use]
pub fn residual_energy(
    patch: &HostPatch,
    idepth: f32,
    target: &PyramidLevel,
    model: &WarpModel,
    huber: f32,
) -> Option<f64> {
    let (r, _, _) = sample_pattern(patch, idepth, target, model, 0.0)?;
    let mut e = 0.0f32;
    for k in 0..PATTERN_SIZE {
        let hw = huber_weight(r[k], huber);
        e += patch.weights[k] * hw * r[k] * r[k] * (2.0 - hw);
    }
    e.is_finite().then_some(f64::from(e))
}

/// Where a residual's Jacobian factors are evaluated: the host→target warp (with `a_th`) and
/// the host's offset `b_h` of the linearisation point. The residual and the image gradients
/// always come from the current state; the geometric factors (`∂p'/∂ξ`, `∂p'/∂d`) and the
/// affine factor `a_th (c − b_h)` come from here. At the current state this is the current
/// model; with first-estimate Jacobians (DSO's FEJ) it is the keyframes' first estimates, so
/// that every residual into a keyframe, the marginalised ones included, is linearised at one
/// point and the window's Hessian keeps the gauge and scale null space.
#[derive(Debug, Clone, Copy)]
pub struct JacobianPoint<'a> {
    /// Host→target warp of the linearisation point.
    pub model: &'a WarpModel,
    /// Host offset `b_h` of the linearisation point.
    pub b_host: f32,
}

/// Linearises one residual at the current state: `model` is the host→target warp of the
/// level (with `a_th`, `b_th`), `b_host` the host's offset `b_h`.
#[must_use]
pub fn linearize_residual(
    patch: &HostPatch,
    idepth: f32,
    target: &PyramidLevel,
    model: &WarpModel,
    b_host: f32,
    huber: f32,
) -> Option<ResidualLinearization> {
    let mut out = ResidualLinearization::default();
    let at = JacobianPoint { model, b_host };
    linearize_residual_into(patch, idepth, target, model, at, huber, &mut out).then_some(out)
}

/// [`linearize_residual`] written into `out` in place (the window fills a buffer of them),
/// with the Jacobian factors taken at `at`; `false`, with `out` unspecified, when the residual
/// leaves the target.
#[must_use]
pub fn linearize_residual_into(
    patch: &HostPatch,
    idepth: f32,
    target: &PyramidLevel,
    model: &WarpModel,
    at: JacobianPoint<'_>,
    huber: f32,
    out: &mut ResidualLinearization,
) -> bool {
    let Some((r, grad, (su, sv, _))) = sample_pattern(patch, idepth, target, model, at.b_host)
    else {
        return false;
    };
    // The centre as the linearisation point projects it (the sampled centre when `at` is the
    // current model: the same arithmetic).
    let (cu, cv, cz) = at.model.warp(
        patch.u + PATTERN[PATTERN_CENTRE][0],
        patch.v + PATTERN[PATTERN_CENTRE][1],
        idepth,
    );
    if !(cz > 0.0) {
        return false;
    }
    let b_host = at.b_host;
    let a_rel = at.model.a_rel();
    let (mut s_gg, mut s_ga, mut s_gr) = ([0.0f32; 3], [0.0f32; 2], [0.0f32; 2]);
    let mut s_gb = [0.0f32; 2];
    let (mut s_aa, mut s_ab, mut s_bb, mut s_ar, mut s_br) = (0.0f32, 0.0, 0.0, 0.0, 0.0);
    let mut energy = 0.0f32;
    for k in 0..PATTERN_SIZE {
        let hw = huber_weight(r[k], huber);
        let w = patch.weights[k] * hw;
        energy += patch.weights[k] * hw * r[k] * r[k] * (2.0 - hw);
        let [gx, gy] = grad[k];
        let ja = -a_rel * (patch.colors[k] - b_host);
        let jb = -1.0f32;
        s_gg[0] += w * gx * gx;
        s_gg[1] += w * gx * gy;
        s_gg[2] += w * gy * gy;
        s_ga[0] += w * gx * ja;
        s_ga[1] += w * gy * ja;
        s_gb[0] += w * gx * jb;
        s_gb[1] += w * gy * jb;
        s_gr[0] += w * gx * r[k];
        s_gr[1] += w * gy * r[k];
        s_aa += w * ja * ja;
        s_ab += w * ja * jb;
        s_bb += w * jb * jb;
        s_ar += w * ja * r[k];
        s_br += w * jb * r[k];
    }
    if !energy.is_finite() {
        return false;
    }
    let geo = at.model.geometric_jacobian(cu, cv, idepth, cz);
    let kt = at.model.kt();
    let gd = Vector2::new(
        f64::from((kt[0] - cu * kt[2]) / cz),
        f64::from((kt[1] - cv * kt[2]) / cz),
    );
    let gg = Matrix2::new(
        f64::from(s_gg[0]),
        f64::from(s_gg[1]),
        f64::from(s_gg[1]),
        f64::from(s_gg[2]),
    );
    let ga = Vector2::new(f64::from(s_ga[0]), f64::from(s_ga[1]));
    let gb = Vector2::new(f64::from(s_gb[0]), f64::from(s_gb[1]));
    let gr = Vector2::new(f64::from(s_gr[0]), f64::from(s_gr[1]));
    let gt_gg = geo.transpose() * gg; // 6×2
    let h_pp = gt_gg * geo;
    let h_pa = geo.transpose() * ga;
    let h_pb = geo.transpose() * gb;
    let h_yy = &mut out.h_yy;
    h_yy.fixed_view_mut::<6, 6>(0, 0).copy_from(&h_pp);
    for i in 0..6 {
        h_yy[(i, 6)] = h_pa[i];
        h_yy[(6, i)] = h_pa[i];
        h_yy[(i, 7)] = h_pb[i];
        h_yy[(7, i)] = h_pb[i];
    }
    h_yy[(6, 6)] = f64::from(s_aa);
    h_yy[(6, 7)] = f64::from(s_ab);
    h_yy[(7, 6)] = f64::from(s_ab);
    h_yy[(7, 7)] = f64::from(s_bb);
    let g_p = geo.transpose() * gr;
    let g_y = &mut out.g_y;
    g_y.fixed_rows_mut::<6>(0).copy_from(&g_p);
    g_y[6] = f64::from(s_ar);
    g_y[7] = f64::from(s_br);
    let h_pd = gt_gg * gd;
    let h_yd = &mut out.h_yd;
    h_yd.fixed_rows_mut::<6>(0).copy_from(&h_pd);
    h_yd[6] = ga.dot(&gd);
    h_yd[7] = gb.dot(&gd);
    out.energy = f64::from(energy);
    out.h_dd = gd.dot(&(gg * gd));
    out.g_d = gd.dot(&gr);
    out.centre = (su, sv);
    true
}

/// The Jacobian of the relative unknowns `y` of a (host, target) pair with respect to the
/// absolute unknowns of both keyframes: `y = J_h x_h + J_t x_t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairJacobian {
    /// `∂y/∂x_h` (8×8).
    pub host: Matrix8,
    /// `∂y/∂x_t` (8×8): the identity (kept explicit for clarity and for tests).
    pub target: Matrix8,
}

impl PairJacobian {
    /// For `target_from_host = T_t T_h⁻¹` and the brightness factor `a_th`.
    #[must_use]
    pub fn new(target_from_host: &Isometry3<f64>, a_th: f64) -> Self {
        let mut host = Matrix8::zeros();
        let ad = adjoint(target_from_host);
        host.fixed_view_mut::<6, 6>(0, 0).copy_from(&(-ad));
        host[(6, 6)] = -1.0;
        host[(7, 7)] = -a_th;
        Self {
            host,
            target: Matrix8::identity(),
        }
    }
}

/// The adjoint of a pose in the `[ρ; ω]` tangent order: `exp(Ad_T ξ) = T exp(ξ) T⁻¹`.
#[must_use]
pub fn adjoint(pose: &Isometry3<f64>) -> Matrix6<f64> {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(&t) * r));
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad
}

/// Shorthand for a 2×6 block.
pub type Matrix2x6 = SMatrix<f64, 2, 6>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pinhole;
    use crate::geometry::exp_se3;
    use crate::photometric::AffineBrightness;
    use crate::pyramid::Pyramid;
    use nalgebra::Vector6;

    fn camera() -> Pinhole {
        Pinhole::new(500.0, 500.0, 319.5, 239.5, 640, 480).unwrap()
    }

    fn smooth_level() -> PyramidLevel {
        let img: Vec<f32> = (0..640 * 480)
            .map(|i| {
                let (x, y) = ((i % 640) as f32, (i / 640) as f32);
                128.0
                    + 60.0 * (x * 0.05).sin() * (y * 0.04).cos()
                    + 25.0 * (x * 0.021 - y * 0.033).sin()
            })
            .collect();
        Pyramid::from_f32(&camera(), &img)
            .unwrap()
            .into_levels()
            .swap_remove(0)
    }

    /// Residual vector of a pattern for absolute states, the plain way.
    fn residuals(
        patch: &HostPatch,
        d: f64,
        level: &PyramidLevel,
        host: (&Isometry3<f64>, AffineBrightness),
        target: (&Isometry3<f64>, AffineBrightness),
    ) -> [f64; 8] {
        let t_th = target.0 * host.0.inverse();
        let (a, b) = AffineBrightness::transfer(host.1, target.1, 1.0, 1.0);
        let model = WarpModel::new(&camera(), &t_th, a, b);
        let (r, _, _) = sample_pattern(patch, d as f32, level, &model, host.1.b as f32).unwrap();
        r.map(f64::from)
    }

    #[test]
    fn absolute_jacobians_match_finite_differences() {
        let level = smooth_level();
        let patch = HostPatch::read(&level, 300.0, 200.0, 2500.0).unwrap();
        let th = exp_se3(&Vector6::new(0.01, 0.02, -0.01, 0.01, -0.02, 0.01));
        let tt = exp_se3(&Vector6::new(0.05, -0.01, 0.02, -0.01, 0.015, 0.0));
        let (ah, at) = (
            AffineBrightness { a: 0.05, b: 2.0 },
            AffineBrightness { a: -0.03, b: -1.0 },
        );
        let d = 0.8;
        let t_th = tt * th.inverse();
        let (a_th, b_th) = AffineBrightness::transfer(ah, at, 1.0, 1.0);
        let model = WarpModel::new(&camera(), &t_th, a_th, b_th);
        let lin = linearize_residual(&patch, d as f32, &level, &model, ah.b as f32, 1e9).unwrap();
        let pj = PairJacobian::new(&t_th, a_th);
        // Column c of the absolute Jacobian, summed over the pattern against r: compare
        // g_abs = J_absᵀ g_y with finite differences of ½ Σ w r² (Huber off: k huge).
        let g_host = pj.host.transpose() * lin.g_y;
        let g_target = pj.target.transpose() * lin.g_y;
        let e = |h: &Isometry3<f64>, ahh, t: &Isometry3<f64>, att, dd| {
            let r = residuals(&patch, dd, &level, (h, ahh), (t, att));
            (0..8)
                .map(|k| 0.5 * f64::from(patch.weights[k]) * r[k] * r[k])
                .sum::<f64>()
        };
        let eps = 1e-4;
        for c in 0..8 {
            let mut dh = Vector6::zeros();
            let (mut dah, mut dbh) = (0.0, 0.0);
            match c {
                0..=5 => dh[c] = eps,
                6 => dah = eps,
                _ => dbh = eps,
            }
            let hp = exp_se3(&dh) * th;
            let hm = exp_se3(&-dh) * th;
            let ap = AffineBrightness {
                a: ah.a + dah,
                b: ah.b + dbh,
            };
            let am = AffineBrightness {
                a: ah.a - dah,
                b: ah.b - dbh,
            };
            let fd = (e(&hp, ap, &tt, at, d) - e(&hm, am, &tt, at, d)) / (2.0 * eps);
            let tol = 0.05 * g_host[c].abs().max(1.0);
            assert!(
                (fd - g_host[c]).abs() < tol,
                "host column {c}: fd {fd} vs {}",
                g_host[c]
            );
            let tp = exp_se3(&dh) * tt;
            let tm = exp_se3(&-dh) * tt;
            let fd_t = (e(&th, ah, &tp, ap_t(at, dah, dbh), d)
                - e(&th, ah, &tm, ap_t(at, -dah, -dbh), d))
                / (2.0 * eps);
            assert!(
                (fd_t - g_target[c]).abs() < 0.05 * g_target[c].abs().max(1.0),
                "target column {c}: fd {fd_t} vs {}",
                g_target[c]
            );
        }
        // The inverse-depth column, pixel by pixel (the summed gradient cancels too much to be
        // a sharp test): the centre's geometric factor serves the whole pattern.
        // A wider step than for the pose: the warp runs in f32 (pixel coordinates ~300 carry
        // ~3e-5 px of rounding), so a 1e-4 step in d would be dominated by it.
        let eps_d = 1e-3;
        let rp = residuals(&patch, d + eps_d, &level, (&th, ah), (&tt, at));
        let rm = residuals(&patch, d - eps_d, &level, (&th, ah), (&tt, at));
        let (_, grad, (cu, cv, cz)) =
            sample_pattern(&patch, d as f32, &level, &model, ah.b as f32).unwrap();
        let kt = model.kt();
        let gd = ((kt[0] - cu * kt[2]) / cz, (kt[1] - cv * kt[2]) / cz);
        for k in 0..8 {
            let fd = (rp[k] - rm[k]) / (2.0 * eps_d);
            let an = f64::from(grad[k][0] * gd.0 + grad[k][1] * gd.1);
            // Tolerances relative to |∇I|·|∂p'/∂d| (the derivative's scale: `an` itself may sit
            // near a zero crossing): off-centre pixels reuse the centre's factor (DSO's
            // approximation), and the interpolated central-difference gradient is not the exact
            // slope of the bilinear image.
            let scale = f64::from(grad[k][0].hypot(grad[k][1]) * gd.0.hypot(gd.1));
            let tol = if k == PATTERN_CENTRE { 0.05 } else { 0.1 } * scale + 0.05;
            assert!((fd - an).abs() < tol, "pixel {k}: fd {fd} vs {an}");
        }
    }

    fn ap_t(a: AffineBrightness, da: f64, db: f64) -> AffineBrightness {
        AffineBrightness {
            a: a.a + da,
            b: a.b + db,
        }
    }

    #[test]
    fn adjoint_conjugates_the_exponential() {
        let t = exp_se3(&Vector6::new(0.3, -0.2, 0.1, 0.2, 0.1, -0.3));
        let xi = Vector6::new(0.01, 0.02, -0.01, 0.02, -0.01, 0.03);
        let lhs = t * exp_se3(&xi) * t.inverse();
        let rhs = exp_se3(&(adjoint(&t) * xi));
        assert!((lhs.to_homogeneous() - rhs.to_homogeneous()).abs().max() < 1e-12);
    }
}
