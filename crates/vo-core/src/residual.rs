//! The photometric residual of DSO: an 8-pixel pattern per point, affine brightness,
//! gradient-dependent weights, Huber, an outlier cutoff, and factorised Jacobians.
//!
//! # Model
//! For a reference point at pixel `p` with inverse depth `ρ` and pattern offsets `o_k`, the
//! pattern pixel `p + o_k` is warped with `ρ` into the target,
//! `p'_k = π(K R K⁻¹ (p + o_k, 1) + K t ρ)`, and
//!
//! `r_k = I_t(p'_k) − (a_rel · I_r(p + o_k) + b)`,  `a_rel = e^a · t_target / t_reference`.
//!
//! # Weights and energy
//! `w_k = w_grad · w_huber` with `w_grad = sqrt(c² / (c² + |∇I_t(p'_k)|²))` (c = 50) and the
//! Huber weight `w_huber = min(1, k / |r|)` (k = 9). The energy of a residual is
//! `w_grad · w_huber · r² · (2 − w_huber)` (the Huber norm); a residual above the cutoff counts
//! as saturated: constant energy `2 k · cutoff − k²`, no contribution to the system.
//!
//! # Jacobians (the factorisation)
//! The unknowns are `x = [ρ; ω; a; b]` (pose tangent as in [`crate::geometry`], left
//! perturbation of `target_from_reference`). `∂r_k/∂ξ = ∇I_t(p'_k)ᵀ · J_geo`, with the 2×6
//! `J_geo` of [`crate::geometry::projection_jacobian`] evaluated **once per point at the pattern
//! centre**; `∂r_k/∂a = −a_rel · I_r(p + o_k)`, `∂r_k/∂b = −1`. Per point only the 2×2
//! `Σ w ∇I ∇Iᵀ`, the 2-vectors `Σ w ∇I · ∂r/∂a`, `Σ w ∇I · ∂r/∂b`, `Σ w ∇I r` and the scalars of
//! the affine block are summed over the pattern; `J_geo` then maps them to the 8×8 system once.
//! [`linearize_point`] is the plain dense reference the fast kernel is tested against.
//!
//! The warp, pattern, weights, energy and point sets live in [`crate::photometric`] (shared with
//! the coarse tracker, [`crate::coarse`], and the window, [`crate::window`]); this module
//! re-exports them under their old paths.

use crate::pyramid::PyramidLevel;

pub use crate::photometric::{
    gradient_weight, huber_weight, AffineBrightness, Energy, Matrix8, PointSet, ReferencePoints,
    ResidualParams, Vector8, WarpModel, PATTERN, PATTERN_CENTRE, PATTERN_RADIUS, PATTERN_SIZE,
    SAMPLE_MARGIN,
};

/// The normal equations and energy of one evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalEquations {
    /// `H = Σ w J Jᵀ` (8×8, symmetric).
    pub hessian: Matrix8,
    /// `g = Σ w J r`.
    pub gradient: Vector8,
    /// The robust energy (terms: valid points × 8).
    pub energy: Energy,
    /// Points whose whole pattern warped inside the target.
    pub num_points: usize,
}

/// Warps all 8 pattern pixels of point `i`; `None` if any leaves the target or goes behind the
/// camera. Returns residuals, target gradients and the centre's `(u', v', z)`.
#[inline]
#[allow(clippy::type_complexity)]
fn warp_pattern(
    target: &PyramidLevel,
    u: f32,
    v: f32,
    inverse_depth: f32,
    colors: &[f32; PATTERN_SIZE],
    model: &WarpModel,
) -> Option<(
    [f32; PATTERN_SIZE],
    [f32; PATTERN_SIZE],
    [f32; PATTERN_SIZE],
    (f32, f32, f32),
)> {
    let mut r = [0.0; PATTERN_SIZE];
    let mut gx = [0.0; PATTERN_SIZE];
    let mut gy = [0.0; PATTERN_SIZE];
    let mut centre = (0.0, 0.0, 0.0);
    for k in 0..PATTERN_SIZE {
        let (tu, tv, z) = model.warp(u + PATTERN[k][0], v + PATTERN[k][1], inverse_depth);
        if z.is_nan() || z <= 0.0 {
            return None;
        }
        let s = target.sample(tu, tv, SAMPLE_MARGIN)?;
        r[k] = s[0] - (model.a_rel() * colors[k] + model.b());
        gx[k] = s[1];
        gy[k] = s[2];
        if k == PATTERN_CENTRE {
            centre = (tu, tv, z);
        }
    }
    Some((r, gx, gy, centre))
}

/// Evaluates all points against `target` under `model`: energy and the 8×8 normal equations,
/// built through the factorised Jacobian.
#[must_use]
#[allow(clippy::too_many_lines)]
pub fn accumulate(
    target: &PyramidLevel,
    points: &ReferencePoints,
    model: &WarpModel,
    params: &ResidualParams,
) -> NormalEquations {
    let (k, cutoff, c2) = (params.huber, params.cutoff, params.gradient_weight_c2);
    let saturated_energy = f64::from(2.0 * k * cutoff - k * k);
    let mut h = [[0.0f64; 8]; 8];
    let mut g = [0.0f64; 8];
    let (mut energy, mut num_terms, mut num_saturated, mut num_points) =
        (0.0f64, 0usize, 0usize, 0usize);
    for i in 0..points.len() {
        let (u, v, rho, colors) = (
            points.u[i],
            points.v[i],
            points.inverse_depth[i],
            &points.colors[i],
        );
        let Some((r, gx, gy, (cu, cv, cz))) = warp_pattern(target, u, v, rho, colors, model) else {
            continue;
        };
        num_points += 1;
        num_terms += PATTERN_SIZE;
        // Per-point sums over the pattern (f32, 8 terms).
        let (mut sxx, mut sxy, mut syy) = (0.0f32, 0.0f32, 0.0f32);
        let (mut sxa, mut sya, mut sxb, mut syb) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
        let (mut saa, mut sab, mut sbb) = (0.0f32, 0.0f32, 0.0f32);
        let (mut sxr, mut syr, mut sar, mut sbr) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
        let mut point_energy = 0.0f32;
        for q in 0..PATTERN_SIZE {
            let res = r[q];
            if res.abs() > cutoff {
                num_saturated += 1;
                energy += saturated_energy;
                continue;
            }
            let wh = huber_weight(res, k);
            let w = gradient_weight(gx[q] * gx[q] + gy[q] * gy[q], c2) * wh;
            point_energy += w * res * res * (2.0 - wh);
            let ja = -model.a_rel() * colors[q];
            let (wgx, wgy) = (w * gx[q], w * gy[q]);
            sxx += wgx * gx[q];
            sxy += wgx * gy[q];
            syy += wgy * gy[q];
            sxa += wgx * ja;
            sya += wgy * ja;
            sxb -= wgx;
            syb -= wgy;
            saa += w * ja * ja;
            sab -= w * ja;
            sbb += w;
            sxr += wgx * res;
            syr += wgy * res;
            sar += w * ja * res;
            sbr -= w * res;
        }
        energy += f64::from(point_energy);
        let jg = model.geometric_jacobian(cu, cv, rho, cz);
        let ju: [f64; 6] = std::array::from_fn(|c| jg[(0, c)]);
        let jv: [f64; 6] = std::array::from_fn(|c| jg[(1, c)]);
        let (sxx, sxy, syy) = (f64::from(sxx), f64::from(sxy), f64::from(syy));
        let (sxa, sya, sxb, syb) = (
            f64::from(sxa),
            f64::from(sya),
            f64::from(sxb),
            f64::from(syb),
        );
        let (sxr, syr) = (f64::from(sxr), f64::from(syr));
        for a in 0..6 {
            // Row a of Jᵀ W ∇I, i.e. Σ w (∇I·J_geo)_a ∇I, in the 2-D gradient basis.
            let tx = ju[a] * sxx + jv[a] * sxy;
            let ty = ju[a] * sxy + jv[a] * syy;
            for b in 0..=a {
                h[a][b] += tx * ju[b] + ty * jv[b];
            }
            h[6][a] += sxa * ju[a] + sya * jv[a];
            h[7][a] += sxb * ju[a] + syb * jv[a];
            g[a] += sxr * ju[a] + syr * jv[a];
        }
        h[6][6] += f64::from(saa);
        h[7][6] += f64::from(sab);
        h[7][7] += f64::from(sbb);
        g[6] += f64::from(sar);
        g[7] += f64::from(sbr);
    }
    let hessian = Matrix8::from_fn(|r, c| if r >= c { h[r][c] } else { h[c][r] });
    NormalEquations {
        hessian,
        gradient: Vector8::from(g),
        energy: Energy {
            energy,
            num_terms,
            num_saturated,
        },
        num_points,
    }
}

/// The residuals and full 8-vector Jacobians of point `i`, computed plainly in `f64` from the
/// same samples (the dense reference of [`accumulate`]); `None` when the point does not warp
/// inside the target.
#[must_use]
pub fn linearize_point(
    target: &PyramidLevel,
    points: &ReferencePoints,
    i: usize,
    model: &WarpModel,
) -> Option<(
    [f64; PATTERN_SIZE],
    [Vector8; PATTERN_SIZE],
    [f32; PATTERN_SIZE],
)> {
    let (u, v, rho) = points.point(i)?;
    let colors = points.colors.get(i)?;
    let (r, gx, gy, (cu, cv, cz)) = warp_pattern(target, u, v, rho, colors, model)?;
    let jg = model.geometric_jacobian(cu, cv, rho, cz);
    let mut jac = [Vector8::zeros(); PATTERN_SIZE];
    let mut gradient_squared = [0.0; PATTERN_SIZE];
    for q in 0..PATTERN_SIZE {
        let grad = nalgebra::RowVector2::new(f64::from(gx[q]), f64::from(gy[q]));
        let jxi = grad * jg;
        for c in 0..6 {
            jac[q][c] = jxi[c];
        }
        jac[q][6] = -f64::from(model.a_rel()) * f64::from(colors[q]);
        jac[q][7] = -1.0;
        gradient_squared[q] = gx[q] * gx[q] + gy[q] * gy[q];
    }
    Some((r.map(f64::from), jac, gradient_squared))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pinhole;
    use crate::geometry::exp_se3;
    use crate::pyramid::Pyramid;
    use nalgebra::{Isometry3, Vector6};
    use proptest::prelude::*;

    fn camera() -> Pinhole {
        Pinhole::new(500.0, 500.0, 319.5, 239.5, 640, 480).unwrap()
    }

    /// A bilinear image: bilinear interpolation and central differences are exact on it.
    fn bilinear_image() -> PyramidLevel {
        let img: Vec<f32> = (0..640 * 480)
            .map(|i| {
                let (x, y) = ((i % 640) as f32, (i / 640) as f32);
                20.0 + 0.3 * x + 0.2 * y + 0.0005 * x * y
            })
            .collect();
        Pyramid::from_f32(&camera(), &img)
            .unwrap()
            .into_levels()
            .swap_remove(0)
    }

    fn textured_image() -> PyramidLevel {
        let img: Vec<f32> = (0..640 * 480)
            .map(|i| {
                let (x, y) = ((i % 640) as f32, (i / 640) as f32);
                128.0
                    + 60.0 * (x * 0.11).sin() * (y * 0.07).cos()
                    + 25.0 * (x * 0.031 - y * 0.043).sin()
            })
            .collect();
        Pyramid::from_f32(&camera(), &img)
            .unwrap()
            .into_levels()
            .swap_remove(0)
    }

    fn points(level: &PyramidLevel, n: usize) -> ReferencePoints {
        let mut p = ReferencePoints::with_capacity(n);
        for i in 0..n {
            let u = 60.0 + (i * 37 % 520) as f32;
            let v = 50.0 + (i * 53 % 380) as f32;
            assert!(p.push_from(level, u, v, 0.5 + (i % 7) as f32 * 0.1));
        }
        p
    }

    fn residuals(
        target: &PyramidLevel,
        pts: &ReferencePoints,
        i: usize,
        pose: &Isometry3<f64>,
        a: f64,
        b: f64,
    ) -> [f64; 8] {
        linearize_point(target, pts, i, &WarpModel::new(&camera(), pose, a.exp(), b))
            .unwrap()
            .0
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let target = bilinear_image();
        let pts = points(&target, 20);
        let pose = exp_se3(&Vector6::new(0.02, -0.01, 0.03, 0.01, -0.02, 0.005));
        let (a, b) = (0.1f64, 3.0f64);
        let h = 1e-3;
        for i in 0..pts.len() {
            let (r0, jac, g2) = linearize_point(
                &target,
                &pts,
                i,
                &WarpModel::new(&camera(), &pose, a.exp(), b),
            )
            .unwrap();
            assert!(r0.iter().all(|r| r.is_finite()));
            for c in 0..8 {
                let mut d = Vector6::zeros();
                let (mut da, mut db) = (0.0, 0.0);
                match c {
                    0..=5 => d[c] = h,
                    6 => da = h,
                    _ => db = h,
                }
                let plus = residuals(&target, &pts, i, &(exp_se3(&d) * pose), a + da, b + db);
                let minus = residuals(&target, &pts, i, &(exp_se3(&-d) * pose), a - da, b - db);
                for q in 0..8 {
                    let fd = (plus[q] - minus[q]) / (2.0 * h);
                    let an = jac[q][c];
                    // The centre pixel is exact (up to f32 sampling noise). The others reuse the
                    // centre's J_geo (DSO's approximation): their pose columns may differ by at
                    // most |∇I| times the pattern offset times (1 + ρ) pixels per unit.
                    let tol = if q == PATTERN_CENTRE || c >= 6 {
                        0.02 + 2e-3 * an.abs()
                    } else {
                        0.02 + 2e-3 * an.abs()
                            + f64::from(g2[q]).sqrt()
                                * 2.5
                                * (1.0 + f64::from(pts.point(i).unwrap().2))
                    };
                    assert!(
                        (fd - an).abs() <= tol,
                        "point {i} pixel {q} column {c}: fd {fd} vs {an}"
                    );
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn factorised_system_equals_dense_reference(
            xi in prop::array::uniform6(-0.03f64..0.03),
            a in -0.2f64..0.2,
            b in -10.0f64..10.0,
        ) {
            let target = textured_image();
            let pts = points(&target, 200);
            let pose = exp_se3(&Vector6::from(xi));
            let model = WarpModel::new(&camera(), &pose, a.exp(), b);
            let params = ResidualParams { huber: 9.0, cutoff: 20.0, gradient_weight_c2: 2500.0 };
            let fast = accumulate(&target, &pts, &model, &params);
            let (mut h, mut g, mut e) = (Matrix8::zeros(), Vector8::zeros(), 0.0);
            let mut terms = 0;
            for i in 0..pts.len() {
                let Some((r, jac, g2)) = linearize_point(&target, &pts, i, &model) else { continue };
                for q in 0..8 {
                    terms += 1;
                    if r[q].abs() > 20.0 {
                        e += 2.0 * 9.0 * 20.0 - 81.0;
                        continue;
                    }
                    let wh = if r[q].abs() <= 9.0 { 1.0 } else { 9.0 / r[q].abs() };
                    let w = (2500.0 / (2500.0 + f64::from(g2[q]))).sqrt() * wh;
                    e += w * r[q] * r[q] * (2.0 - wh);
                    h += jac[q] * jac[q].transpose() * w;
                    g += jac[q] * (w * r[q]);
                }
            }
            prop_assert_eq!(fast.energy.num_terms, terms);
            prop_assert!((fast.energy.energy - e).abs() <= 1e-4 * e.abs().max(1.0), "{} vs {}", fast.energy.energy, e);
            let scale = h.abs().max();
            prop_assert!((fast.hessian - h).abs().max() <= 1e-4 * scale, "H differs");
            prop_assert!((fast.gradient - g).abs().max() <= 1e-4 * g.abs().max().max(1e-3 * scale.sqrt()), "g differs");
        }
    }

    #[test]
    fn identity_warp_has_zero_residual() {
        let target = textured_image();
        let pts = points(&target, 100);
        let model = WarpModel::new(&camera(), &Isometry3::identity(), 1.0, 0.0);
        let params = ResidualParams {
            huber: 9.0,
            cutoff: 20.0,
            gradient_weight_c2: 2500.0,
        };
        let eq = accumulate(&target, &pts, &model, &params);
        assert_eq!(eq.num_points, 100);
        assert!(eq.energy.rmse() < 1e-3, "{}", eq.energy.rmse());
        assert!(eq.gradient.norm() < 1e-2 * eq.hessian.norm().sqrt());
    }
}
