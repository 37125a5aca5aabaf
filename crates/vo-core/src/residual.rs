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
//! This is the residual of DSO's windowed optimisation. The coarse tracker uses one pixel per
//! point instead, as DSO's does ([`crate::coarse`]); both share [`WarpModel`] and the weights.

use nalgebra::{Isometry3, SMatrix, SVector};

use crate::camera::Pinhole;
use crate::geometry::projection_jacobian;
use crate::pyramid::PyramidLevel;

/// Number of pixels in the residual pattern.
pub const PATTERN_SIZE: usize = 8;
/// DSO's 8-pixel pattern (`setting_pattern = 8`), offsets `(dx, dy)` in pixels.
pub const PATTERN: [[f32; 2]; PATTERN_SIZE] = [
    [0.0, -2.0],
    [-1.0, -1.0],
    [1.0, -1.0],
    [-2.0, 0.0],
    [0.0, 0.0],
    [2.0, 0.0],
    [-1.0, 1.0],
    [0.0, 2.0],
];
/// Index of the `(0, 0)` offset in [`PATTERN`].
pub const PATTERN_CENTRE: usize = 4;
/// Largest offset of the pattern, pixels.
pub const PATTERN_RADIUS: f32 = 2.0;
/// Warped pattern pixels must lie this far inside the target image (bilinear taps plus the
/// gradient's neighbours).
pub const SAMPLE_MARGIN: f32 = 1.0;

/// The 8 unknowns of one linearisation: `[ρ (3); ω (3); a; b]`.
pub type Vector8 = SVector<f64, 8>;
/// The 8×8 normal matrix.
pub type Matrix8 = SMatrix<f64, 8, 8>;

/// Affine brightness `(a, b)` of a frame (DSO `AffLight`); two frames relate through
/// [`AffineBrightness::transfer`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AffineBrightness {
    /// Log-scale parameter.
    pub a: f64,
    /// Offset, intensity units.
    pub b: f64,
}

impl AffineBrightness {
    /// The transfer `(a_ji, b_ji)` from a host frame `i` to a target frame `j` with exposure
    /// times `exposure_host_secs`, `exposure_target_secs`:
    /// `a_ji = e^{a_j − a_i} t_j / t_i`, `b_ji = b_j − a_ji b_i`, so that
    /// `I_j ≈ a_ji I_i + b_ji`.
    #[must_use]
    pub fn transfer(
        host: Self,
        target: Self,
        exposure_host_secs: f64,
        exposure_target_secs: f64,
    ) -> (f64, f64) {
        let a = (target.a - host.a).exp() * exposure_target_secs / exposure_host_secs;
        (a, target.b - a * host.b)
    }
}

/// The Huber weight `min(1, k / |r|)`.
#[must_use]
#[inline]
pub fn huber_weight(residual: f32, k: f32) -> f32 {
    let a = residual.abs();
    if a <= k {
        1.0
    } else {
        k / a
    }
}

/// The gradient-dependent weight `sqrt(c² / (c² + |∇I|²))`.
#[must_use]
#[inline]
pub fn gradient_weight(gradient_squared: f32, c2: f32) -> f32 {
    (c2 / (c2 + gradient_squared)).sqrt()
}

/// Robust-cost parameters of a residual evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualParams {
    /// Huber threshold, intensity units.
    pub huber: f32,
    /// Saturation cutoff, intensity units.
    pub cutoff: f32,
    /// `c²` of the gradient weight.
    pub gradient_weight_c2: f32,
}

/// Reference points of one pyramid level, structure-of-arrays: pixel, inverse depth and the
/// reference intensity `C` each residual model keeps (the 8-pixel pattern here, one pixel in
/// the coarse tracker's [`crate::coarse::CoarsePoints`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointSet<C> {
    pub(crate) u: Vec<f32>,
    pub(crate) v: Vec<f32>,
    pub(crate) inverse_depth: Vec<f32>,
    pub(crate) colors: Vec<C>,
}

/// Points with their 8-pixel pattern intensities (the windowed optimisation's model).
pub type ReferencePoints = PointSet<[f32; PATTERN_SIZE]>;

impl<C> PointSet<C> {
    /// An empty set with room for `n` points.
    #[must_use]
    pub fn with_capacity(n: usize) -> Self {
        Self {
            u: Vec::with_capacity(n),
            v: Vec::with_capacity(n),
            inverse_depth: Vec::with_capacity(n),
            colors: Vec::with_capacity(n),
        }
    }

    /// Appends one point.
    pub(crate) fn push(&mut self, u: f32, v: f32, inverse_depth: f32, colors: C) {
        self.u.push(u);
        self.v.push(v);
        self.inverse_depth.push(inverse_depth);
        self.colors.push(colors);
    }

    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// Whether there are no points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }

    /// Pixel `(u, v)` and inverse depth of point `i`.
    #[must_use]
    pub fn point(&self, i: usize) -> Option<(f32, f32, f32)> {
        Some((
            *self.u.get(i)?,
            *self.v.get(i)?,
            *self.inverse_depth.get(i)?,
        ))
    }

    /// Mean inverse depth (0 for an empty set).
    #[must_use]
    pub fn mean_inverse_depth(&self) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        #[allow(clippy::cast_precision_loss)]
        let n = self.len() as f64;
        self.inverse_depth
            .iter()
            .map(|&d| f64::from(d))
            .sum::<f64>()
            / n
    }
}

impl ReferencePoints {
    /// Adds the point at pixel `(u, v)` of `reference` with `inverse_depth`, reading its pattern
    /// intensities; returns `false` (and adds nothing) when the pattern leaves the image.
    pub fn push_from(
        &mut self,
        reference: &PyramidLevel,
        u: f32,
        v: f32,
        inverse_depth: f32,
    ) -> bool {
        let mut colors = [0.0; PATTERN_SIZE];
        for (c, o) in colors.iter_mut().zip(PATTERN) {
            match reference.sample(u + o[0], v + o[1], 0.0) {
                Some(s) => *c = s[0],
                None => return false,
            }
        }
        self.push(u, v, inverse_depth, colors);
        true
    }
}

/// The warp of one level: `K R K⁻¹`, `K t`, the intrinsics and the affine transfer, in `f32`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarpModel {
    krki: [[f32; 3]; 3],
    kt: [f32; 3],
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    a_rel: f32,
    b: f32,
}

impl WarpModel {
    /// The warp through `camera` (the level's) for `target_from_reference` and the affine
    /// transfer `I_t ≈ a_rel I_r + b`.
    #[must_use]
    #[allow(clippy::cast_possible_truncation)]
    pub fn new(
        camera: &Pinhole,
        target_from_reference: &Isometry3<f64>,
        a_rel: f64,
        b: f64,
    ) -> Self {
        let k = camera.k_matrix();
        let k_inv = nalgebra::Matrix3::new(
            1.0 / camera.fx,
            0.0,
            -camera.cx / camera.fx,
            0.0,
            1.0 / camera.fy,
            -camera.cy / camera.fy,
            0.0,
            0.0,
            1.0,
        );
        let krki = k * target_from_reference.rotation.to_rotation_matrix().matrix() * k_inv;
        let kt = k * target_from_reference.translation.vector;
        Self {
            krki: std::array::from_fn(|r| std::array::from_fn(|c| krki[(r, c)] as f32)),
            kt: std::array::from_fn(|r| kt[r] as f32),
            fx: camera.fx as f32,
            fy: camera.fy as f32,
            cx: camera.cx as f32,
            cy: camera.cy as f32,
            a_rel: a_rel as f32,
            b: b as f32,
        }
    }

    /// The brightness factor `a_rel` of `I_t ≈ a_rel I_r + b`.
    #[must_use]
    #[inline]
    pub fn a_rel(&self) -> f32 {
        self.a_rel
    }

    /// `K t` of the warp (the image of the translation), `f32`.
    #[must_use]
    #[inline]
    pub fn kt(&self) -> [f32; 3] {
        self.kt
    }

    /// The 2×2 upper-left block of `K R K⁻¹` (how the pattern's offsets rotate and scale).
    #[must_use]
    #[inline]
    pub fn krki_2x2(&self) -> [[f32; 2]; 2] {
        [
            [self.krki[0][0], self.krki[0][1]],
            [self.krki[1][0], self.krki[1][1]],
        ]
    }

    /// The brightness offset `b` of `I_t ≈ a_rel I_r + b`, intensity units.
    #[must_use]
    #[inline]
    pub fn b(&self) -> f32 {
        self.b
    }

    /// Warps reference pixel `(u, v)` with inverse depth `ρ`: target pixel and the homogeneous
    /// depth ratio `z' ρ` (positive in front of the target camera).
    #[must_use]
    #[inline]
    pub fn warp(&self, u: f32, v: f32, inverse_depth: f32) -> (f32, f32, f32) {
        let m = &self.krki;
        let x = m[0][0] * u + m[0][1] * v + m[0][2] + self.kt[0] * inverse_depth;
        let y = m[1][0] * u + m[1][1] * v + m[1][2] + self.kt[1] * inverse_depth;
        let z = m[2][0] * u + m[2][1] * v + m[2][2] + self.kt[2] * inverse_depth;
        (x / z, y / z, z)
    }

    /// The 2×6 geometric Jacobian at target pixel `(u', v')` of a point with reference inverse
    /// depth `ρ` and depth ratio `z` (from [`WarpModel::warp`]).
    #[must_use]
    #[inline]
    pub fn geometric_jacobian(
        &self,
        target_u: f32,
        target_v: f32,
        inverse_depth: f32,
        z: f32,
    ) -> SMatrix<f64, 2, 6> {
        let x = f64::from((target_u - self.cx) / self.fx);
        let y = f64::from((target_v - self.cy) / self.fy);
        projection_jacobian(
            x,
            y,
            f64::from(inverse_depth / z),
            f64::from(self.fx),
            f64::from(self.fy),
        )
    }
}

/// The robust energy of one evaluation: what the LM loop compares between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// Total robust energy.
    pub energy: f64,
    /// Residual terms in the energy.
    pub num_terms: usize,
    /// Terms above the cutoff.
    pub num_saturated: usize,
}

impl Energy {
    /// Energy per term, `∞` without terms.
    #[must_use]
    pub fn mean_energy(&self) -> f64 {
        if self.num_terms == 0 {
            return f64::INFINITY;
        }
        #[allow(clippy::cast_precision_loss)]
        let n = self.num_terms as f64;
        self.energy / n
    }

    /// RMSE of the robust residual, `sqrt(energy / terms)`.
    #[must_use]
    pub fn rmse(&self) -> f64 {
        self.mean_energy().sqrt()
    }

    /// Fraction of terms above the cutoff (1 without terms).
    #[must_use]
    pub fn saturated_fraction(&self) -> f64 {
        if self.num_terms == 0 {
            return 1.0;
        }
        #[allow(clippy::cast_precision_loss)]
        let f = self.num_saturated as f64 / self.num_terms as f64;
        f
    }
}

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
        r[k] = s[0] - (model.a_rel * colors[k] + model.b);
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
            let ja = -model.a_rel * colors[q];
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
        jac[q][6] = -f64::from(model.a_rel) * f64::from(colors[q]);
        jac[q][7] = -1.0;
        gradient_squared[q] = gx[q] * gx[q] + gy[q] * gy[q];
    }
    Some((r.map(f64::from), jac, gradient_squared))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::exp_se3;
    use crate::pyramid::Pyramid;
    use nalgebra::Vector6;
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
    fn weights_and_transfer() {
        assert_eq!(huber_weight(3.0, 9.0), 1.0);
        assert!((huber_weight(-18.0, 9.0) - 0.5).abs() < 1e-7);
        assert!((gradient_weight(0.0, 2500.0) - 1.0).abs() < 1e-7);
        assert!((gradient_weight(7500.0, 2500.0) - 0.5).abs() < 1e-7);
        let host = AffineBrightness { a: 0.1, b: 5.0 };
        let target = AffineBrightness { a: 0.3, b: -2.0 };
        let (a, b) = AffineBrightness::transfer(host, target, 0.01, 0.02);
        assert!((a - 0.2f64.exp() * 2.0).abs() < 1e-12);
        assert!((b - (-2.0 - a * 5.0)).abs() < 1e-12);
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
