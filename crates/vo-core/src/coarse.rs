//! The coarse tracker's residual (DSO's `CoarseTracker`): **one pixel per point** at every
//! pyramid level, evaluated over structure-of-arrays buffers that are reused across calls.
//!
//! DSO tracks against the newest keyframe's sparse inverse-depth map with one residual per
//! map entry, not with the 8-pixel pattern ([`crate::photometric::PATTERN`]) of the windowed
//! optimisation ([`crate::window`]).
//!
//! # Model
//! A reference point at pixel `p = (u, v)` of a level, with inverse depth `ρ` and reference
//! intensity `c = I_r(p)`, warps to `p' = π(K R K⁻¹ (u, v, 1) + K t ρ)` (see
//! [`WarpModel::warp`]) and
//!
//! `r = I_t(p') − (a_rel · c + b)`.
//!
//! Weights and energy are those of [`crate::photometric::robust`]: `w = w_grad · w_huber`, energy
//! `w r² (2 − w_huber)`, and a residual above the cutoff is saturated (constant energy
//! `2 k · cutoff − k²`, no contribution to the system). The Jacobian with respect to
//! `x = [ρ; ω; a; b]` is `[∇I_t(p')ᵀ J_geo; −a_rel c; −1]`, `J_geo` the 2×6
//! [`crate::geometry::projection_jacobian`] at `p'` with the target inverse depth `ρ / z`.
//!
//! # Passes
//! 1. [`CoarseSamples::sample`] warps every point (a vectorisable SoA loop), then gathers the
//!    bilinear `(I, ∂I/∂x, ∂I/∂y)` of the in-image points and their residuals.
//! 2. [`CoarseSamples::weigh`] computes weights, saturation and the energy for a cutoff. A
//!    trial LM step costs passes 1 and 2 only; a raised cutoff costs pass 2 only.
//! 3. [`CoarseSamples::normal_equations`] builds the 8×8 system from the weighted samples, once
//!    per accepted state.
//!
//! All loops are plain safe Rust written for LLVM's auto-vectoriser (SSE2 on the portable
//! x86-64 baseline): pass 1 is branch-free up to the gather; pass 2 is an element-wise map
//! with 0/1 masks instead of branches; pass 3 keeps a block's Jacobian columns in stack arrays
//! and forms each of the 36 + 8 sums as a dot product. Sums run in [`LANES`] per-lane `f32`
//! accumulators (the buffers are padded with zero-weight samples), so no floating-point sum
//! is reassociated, and are added into `f64` every [`FLUSH_CHUNKS`] chunks at most (DSO's
//! block-flushed float accumulators).

use crate::camera::Pinhole;
use crate::photometric::{
    Energy, Matrix8, PointSet, ResidualParams, Vector8, WarpModel, SAMPLE_MARGIN,
};
use crate::pyramid::PyramidLevel;

/// Width of the accumulation chunks; the sample buffers are padded to a multiple of it.
pub const LANES: usize = 8;
/// Chunks summed in `f32` before the lanes are flushed into `f64`.
pub const FLUSH_CHUNKS: usize = 64;
/// Samples per block of [`CoarseSamples::normal_equations`] (a multiple of [`LANES`]; the
/// block's Jacobian columns, 2 × 8 × 4 bytes per sample, stay in L1).
pub const BLOCK: usize = LANES * 32;
/// Unknowns of the coarse system.
const UNKNOWNS: usize = 8;
/// Entries of the lower triangle of the 8×8 normal matrix.
const TRIANGLE: usize = UNKNOWNS * (UNKNOWNS + 1) / 2;

/// Reference points of one pyramid level for the coarse tracker: one intensity per point.
pub type CoarsePoints = PointSet<f32>;

impl CoarsePoints {
    /// Adds the point at pixel `(u, v)` of `reference` with `inverse_depth`, reading its
    /// (bilinear) intensity; returns `false` (and adds nothing) when `(u, v)` cannot be sampled.
    pub fn push_from(
        &mut self,
        reference: &PyramidLevel,
        u: f32,
        v: f32,
        inverse_depth: f32,
    ) -> bool {
        let Some(sample) = reference.sample(u, v, 0.0) else {
            return false;
        };
        self.push(u, v, inverse_depth, sample[0]);
        true
    }

    /// Reference intensity of point `i`.
    #[must_use]
    pub fn color(&self, i: usize) -> Option<f32> {
        self.colors.get(i).copied()
    }
}

/// The warped samples of one level, structure-of-arrays, padded to [`LANES`] with zero-weight
/// entries. The buffers only grow: a tracker reuses one set for every level and call.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CoarseSamples {
    /// Target pixel, zero for points outside the target.
    target_u: Vec<f32>,
    /// Target pixel, zero for points outside the target.
    target_v: Vec<f32>,
    /// Inverse depth in the target camera, `ρ / z`; zero outside.
    inverse_depth: Vec<f32>,
    /// Target gradient at the warped pixel, intensity units per level pixel.
    gx: Vec<f32>,
    /// Target gradient at the warped pixel.
    gy: Vec<f32>,
    /// Residual `I_t(p') − (a_rel c + b)`.
    residual: Vec<f32>,
    /// Reference intensity `c`.
    color: Vec<f32>,
    /// 1 for points inside the target, 0 otherwise (and for the padding).
    valid: Vec<f32>,
    /// Weight of the last [`CoarseSamples::weigh`], 0 for saturated or invalid samples.
    weight: Vec<f32>,
    /// Energy per sample of the last [`CoarseSamples::weigh`].
    energy: Vec<f32>,
    /// 1 for the saturated valid samples of the last [`CoarseSamples::weigh`].
    saturated: Vec<f32>,
    /// Row-major index of the top-left bilinear tap (0 for invalid points).
    tap: Vec<u32>,
    /// Bilinear fractions of the warped pixel (0 for invalid points).
    frac_u: Vec<f32>,
    /// Bilinear fractions of the warped pixel.
    frac_v: Vec<f32>,
    /// Interpolated `(I, gx, gy, |∇I|²)` per point.
    taps: Vec<[f32; 4]>,

    /// The `a_rel` of the last [`CoarseSamples::sample`] (for `∂r/∂a`).
    a_rel: f32,
    /// Number of points sampled (unpadded).
    len: usize,
}

impl CoarseSamples {
    /// Empty buffers (they grow on first use).
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Buffers with room for `n` points, so that later calls do not allocate.
    #[must_use]
    pub fn with_capacity(n: usize) -> Self {
        let mut s = Self::default();
        s.resize(n);
        s
    }

    /// Number of points of the last [`CoarseSamples::sample`].
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no points were sampled.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sets the length to `n` rounded up to [`LANES`] (growing the buffers if needed) and
    /// zeroes the padding.
    fn resize(&mut self, n: usize) {
        let padded = n.div_ceil(LANES) * LANES;
        for buffer in [
            &mut self.target_u,
            &mut self.target_v,
            &mut self.inverse_depth,
            &mut self.gx,
            &mut self.gy,
            &mut self.residual,
            &mut self.color,
            &mut self.valid,
            &mut self.weight,
            &mut self.energy,
            &mut self.saturated,
        ] {
            buffer.resize(padded, 0.0);
            buffer[n..].fill(0.0);
        }
        self.tap.resize(n, 0);
        self.frac_u.resize(n, 0.0);
        self.frac_v.resize(n, 0.0);
        self.taps.resize(n, [0.0; 4]);
        self.len = n;
    }

    /// Warps `points` into `target` under `model` and samples intensity and gradient at the
    /// warped pixels (pass 1). Points behind the camera or closer than [`SAMPLE_MARGIN`] to
    /// the border are invalid.
    #[allow(clippy::cast_precision_loss)]
    pub fn sample(&mut self, target: &PyramidLevel, points: &CoarsePoints, model: &WarpModel) {
        let n = points.len();
        self.resize(n);
        let (a_rel, b) = (model.a_rel(), model.b());
        self.a_rel = a_rel;
        let width = target.width();
        // Pyramid levels are far smaller than 2³² pixels.
        #[allow(clippy::cast_possible_truncation)]
        let stride = width as u32;
        let lo = SAMPLE_MARGIN;
        let hi_u = width as f32 - 1.0 - SAMPLE_MARGIN;
        let hi_v = target.height() as f32 - 1.0 - SAMPLE_MARGIN;
        // Equal slice lengths let LLVM drop the bounds checks and vectorise the loops.
        let (u, v, d) = (&points.u[..n], &points.v[..n], &points.inverse_depth[..n]);
        let reference_color = &points.colors[..n];
        let (tu, tv) = (&mut self.target_u[..n], &mut self.target_v[..n]);
        let (rho, valid) = (&mut self.inverse_depth[..n], &mut self.valid[..n]);
        let (tap, frac_u, frac_v) = (
            &mut self.tap[..n],
            &mut self.frac_u[..n],
            &mut self.frac_v[..n],
        );
        // Warp, validity and the top-left tap with its fractions: branch-free, vectorised.
        // An invalid point gets tap 0 with zero fractions, read harmlessly and masked below.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        for i in 0..n {
            let (x, y, z) = model.warp(u[i], v[i], d[i]);
            let r = d[i] / z;
            let inside = r > 0.0 && x >= lo && y >= lo && x < hi_u && y < hi_v;
            let (x, y, r) = if inside { (x, y, r) } else { (0.0, 0.0, 0.0) };
            let ((ix, fx), (iy, fy)) = (floor_split(x), floor_split(y));
            tu[i] = x;
            tv[i] = y;
            rho[i] = r;
            valid[i] = if inside { 1.0 } else { 0.0 };
            tap[i] = iy * stride + ix;
            frac_u[i] = fx;
            frac_v[i] = fy;
        }
        // Gather: one 4-lane bilinear interpolation per point, the only scalar loop. (Storing
        // all four channels keeps the interpolation one 4-lane vector.)
        let taps = &mut self.taps[..n];
        for (out, (&t, (&fu, &fv))) in taps
            .iter_mut()
            .zip(tap.iter().zip(frac_u.iter().zip(&*frac_v)))
        {
            *out = target.interpolate(t as usize, fu, fv);
        }
        // Unpack into the SoA buffers, masked by the validity (an invalid point read the finite
        // pixels at tap 0).
        let (res, gx, gy) = (
            &mut self.residual[..n],
            &mut self.gx[..n],
            &mut self.gy[..n],
        );
        let color = &mut self.color[..n];
        for i in 0..n {
            let [intensity, dx, dy, _] = taps[i];
            let (c, m) = (reference_color[i], valid[i]);
            res[i] = m * (intensity - (a_rel * c + b));
            gx[i] = m * dx;
            gy[i] = m * dy;
            color[i] = m * c;
        }
    }

    /// Weights, saturation and energy of the samples for `params` (pass 2).
    #[must_use]
    pub fn weigh(&mut self, params: &ResidualParams) -> Energy {
        let (k, cutoff, c2) = (params.huber, params.cutoff, params.gradient_weight_c2);
        let saturated_energy = 2.0 * k * cutoff - k * k;
        let padded = self.weight.len();
        let (r, gx, gy) = (
            &self.residual[..padded],
            &self.gx[..padded],
            &self.gy[..padded],
        );
        let valid = &self.valid[..padded];
        let (weight, energy, saturated) = (
            &mut self.weight[..padded],
            &mut self.energy[..padded],
            &mut self.saturated[..padded],
        );
        // An element-wise map without branches or selects (0/1 masks and `max`): LLVM's cost
        // model for SSE2 rejects the same loop written with selects.
        for i in 0..padded {
            let a = r[i].abs();
            // The Huber weight `min(1, k / |r|)`, exact: `k / k = 1`.
            let wh = k / a.max(k);
            let wg = (c2 / (c2 + gx[i] * gx[i] + gy[i] * gy[i])).sqrt();
            let w = wg * wh;
            let is_saturated = f32::from(u8::from(a > cutoff));
            let kept = 1.0 - is_saturated;
            let e = w * r[i] * r[i] * (2.0 - wh);
            // Exact selects: one of the two products is zero.
            energy[i] = valid[i] * (kept * e + is_saturated * saturated_energy);
            saturated[i] = is_saturated * valid[i];
            weight[i] = kept * valid[i] * w;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        Energy {
            energy: sum(energy),
            num_terms: sum(valid).round() as usize,
            num_saturated: sum(saturated).round() as usize,
        }
    }

    /// The normal equations `H = Σ w J Jᵀ`, `g = Σ w J r` of the last weighting (pass 3);
    /// `camera` is the level's.
    ///
    /// Works in blocks of [`BLOCK`] samples: the eight Jacobian columns of a block go to stack
    /// arrays, then each of the 36 + 8 sums is a lane-wise dot product over the block, added
    /// into `f64` per block.
    #[must_use]
    #[allow(clippy::cast_possible_truncation)]
    pub fn normal_equations(&self, camera: &Pinhole) -> (Matrix8, Vector8) {
        let (fx, fy) = (camera.fx as f32, camera.fy as f32);
        let (cx, cy) = (camera.cx as f32, camera.cy as f32);
        let (ifx, ify) = (1.0 / fx, 1.0 / fy);
        let minus_a = -self.a_rel;
        let mut h = [0.0f64; TRIANGLE];
        let mut g = [0.0f64; UNKNOWNS];
        // Jacobian columns, and the same times the weight, of one block.
        let mut j = [[0.0f32; BLOCK]; UNKNOWNS];
        let mut wj = [[0.0f32; BLOCK]; UNKNOWNS];
        let padded = self.weight.len();
        for start in (0..padded).step_by(BLOCK) {
            let m = BLOCK.min(padded - start);
            let range = start..start + m;
            let (w, r) = (&self.weight[range.clone()], &self.residual[range.clone()]);
            let (gx, gy) = (&self.gx[range.clone()], &self.gy[range.clone()]);
            let (tu, tv) = (&self.target_u[range.clone()], &self.target_v[range.clone()]);
            let (rho, color) = (&self.inverse_depth[range.clone()], &self.color[range]);
            let [j0, j1, j2, j3, j4, j5, j6, j7] = &mut j;
            let (j0, j1, j2, j3) = (&mut j0[..m], &mut j1[..m], &mut j2[..m], &mut j3[..m]);
            let (j4, j5, j6, j7) = (&mut j4[..m], &mut j5[..m], &mut j6[..m], &mut j7[..m]);
            for i in 0..m {
                let (x, y, p) = ((tu[i] - cx) * ifx, (tv[i] - cy) * ify, rho[i]);
                let (dx, dy) = (gx[i] * fx, gy[i] * fy);
                j0[i] = dx * p;
                j1[i] = dy * p;
                j2[i] = -p * (dx * x + dy * y);
                j3[i] = -dx * x * y - dy * (1.0 + y * y);
                j4[i] = dx * (1.0 + x * x) + dy * x * y;
                j5[i] = dy * x - dx * y;
                j6[i] = minus_a * color[i];
                j7[i] = -1.0;
            }
            for (wja, ja) in wj.iter_mut().zip(&j) {
                for ((o, &wi), &ji) in wja[..m].iter_mut().zip(w).zip(&ja[..m]) {
                    *o = wi * ji;
                }
            }
            let mut t = 0;
            for (a, (wja, ga)) in wj.iter().zip(g.iter_mut()).enumerate() {
                *ga += dot(&wja[..m], r);
                for jb in &j[..=a] {
                    h[t] += dot(&wja[..m], &jb[..m]);
                    t += 1;
                }
            }
        }
        let mut hessian = Matrix8::zeros();
        let mut t = 0;
        for a in 0..UNKNOWNS {
            for b in 0..=a {
                hessian[(a, b)] = h[t];
                hessian[(b, a)] = h[t];
                t += 1;
            }
        }
        (hessian, Vector8::from(g))
    }

    /// Sample `i` of the last [`CoarseSamples::sample`]: residual, gradient, and whether the
    /// point was inside the target.
    #[must_use]
    pub fn residual(&self, i: usize) -> Option<(f32, [f32; 2], bool)> {
        if i >= self.len {
            return None;
        }
        Some((
            self.residual[i],
            [self.gx[i], self.gy[i]],
            self.valid[i] > 0.0,
        ))
    }
}

/// `2²³`: adding it to a float in `[0, 2²²)` leaves that float rounded to an integer in the
/// low mantissa bits.
const ROUNDING_MAGIC: f32 = 8_388_608.0;

/// `(⌊x⌋, x − ⌊x⌋)` for `0 ≤ x < 2²²`, in vectorisable arithmetic: SSE2 has no floor, and a
/// saturating `as` conversion does not vectorise.
#[inline]
fn floor_split(x: f32) -> (u32, f32) {
    let t = x + ROUNDING_MAGIC;
    // Round to nearest, then step down where that rounded up.
    let rounded = t - ROUNDING_MAGIC;
    let up = rounded > x;
    let index = (t.to_bits() - ROUNDING_MAGIC.to_bits()).wrapping_sub(u32::from(up));
    let floor = if up { rounded - 1.0 } else { rounded };
    (index, x - floor)
}

/// `Σ a_i b_i` over equal-length slices whose length is a multiple of [`LANES`]: per-lane
/// `f32` sums, added in `f64` every [`FLUSH_CHUNKS`] chunks.
#[inline]
fn dot(a: &[f32], b: &[f32]) -> f64 {
    const FLUSH: usize = FLUSH_CHUNKS * LANES;
    a.chunks(FLUSH)
        .zip(b.chunks(FLUSH))
        .map(|(a, b)| {
            let mut lanes = [0.0f32; LANES];
            for (x, y) in a.chunks_exact(LANES).zip(b.chunks_exact(LANES)) {
                for ((s, &x), &y) in lanes.iter_mut().zip(x).zip(y) {
                    *s += x * y;
                }
            }
            // Reducing the lanes in `f32` keeps the loop 4 + 4 wide (an `f64` reduction
            // makes LLVM split it 2 + 4 + 1 + 1).
            f64::from(lanes.iter().sum::<f32>())
        })
        .sum()
}

/// `Σ a_i` under the contract of [`dot`].
#[inline]
fn sum(a: &[f32]) -> f64 {
    const FLUSH: usize = FLUSH_CHUNKS * LANES;
    a.chunks(FLUSH)
        .map(|a| {
            let mut lanes = [0.0f32; LANES];
            for x in a.chunks_exact(LANES) {
                for (s, &x) in lanes.iter_mut().zip(x) {
                    *s += x;
                }
            }
            // Reducing the lanes in `f32` keeps the loop 4 + 4 wide (an `f64` reduction
            // makes LLVM split it 2 + 4 + 1 + 1).
            f64::from(lanes.iter().sum::<f32>())
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{exp_se3, projection_jacobian};
    use crate::pyramid::Pyramid;
    use nalgebra::{Isometry3, Vector6};
    use proptest::prelude::*;

    fn camera() -> Pinhole {
        Pinhole::new(500.0, 500.0, 319.5, 239.5, 640, 480).unwrap()
    }

    fn level(f: impl Fn(f32, f32) -> f32) -> PyramidLevel {
        let img: Vec<f32> = (0..640 * 480)
            .map(|i| f((i % 640) as f32, (i / 640) as f32))
            .collect();
        Pyramid::from_f32(&camera(), &img)
            .unwrap()
            .into_levels()
            .swap_remove(0)
    }

    /// A bilinear image: bilinear interpolation and central differences are exact on it.
    fn bilinear_image() -> PyramidLevel {
        level(|x, y| 20.0 + 0.3 * x + 0.2 * y + 0.0005 * x * y)
    }

    fn textured_image() -> PyramidLevel {
        level(|x, y| {
            128.0
                + 60.0 * (x * 0.11).sin() * (y * 0.07).cos()
                + 25.0 * (x * 0.031 - y * 0.043).sin()
        })
    }

    fn points(level: &PyramidLevel, n: usize) -> CoarsePoints {
        let mut p = CoarsePoints::with_capacity(n);
        for i in 0..n {
            let u = 60.0 + (i * 37 % 520) as f32;
            let v = 50.0 + (i * 53 % 380) as f32;
            assert!(p.push_from(level, u, v, 0.5 + (i % 7) as f32 * 0.1));
        }
        p
    }

    const PARAMS: ResidualParams = ResidualParams {
        huber: 9.0,
        cutoff: 20.0,
        gradient_weight_c2: 2500.0,
    };

    /// The residual and dense f64 Jacobian of point `i`, from the samples.
    fn dense(
        s: &CoarseSamples,
        model_cam: &Pinhole,
        a_rel: f64,
        pts: &CoarsePoints,
        i: usize,
    ) -> Option<(f64, Vector8, f64)> {
        let (r, g, valid) = s.residual(i)?;
        if !valid {
            return None;
        }
        let x = (f64::from(s.target_u[i]) - model_cam.cx) / model_cam.fx;
        let y = (f64::from(s.target_v[i]) - model_cam.cy) / model_cam.fy;
        let jg = projection_jacobian(
            x,
            y,
            f64::from(s.inverse_depth[i]),
            model_cam.fx,
            model_cam.fy,
        );
        let jxi = nalgebra::RowVector2::new(f64::from(g[0]), f64::from(g[1])) * jg;
        let mut j = Vector8::zeros();
        for c in 0..6 {
            j[c] = jxi[c];
        }
        j[6] = -a_rel * f64::from(pts.color(i)?);
        j[7] = -1.0;
        Some((f64::from(r), j, f64::from(g[0] * g[0] + g[1] * g[1])))
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let target = bilinear_image();
        let pts = points(&target, 40);
        let pose = exp_se3(&Vector6::new(0.02, -0.01, 0.03, 0.01, -0.02, 0.005));
        let (a, b) = (0.1f64, 3.0f64);
        let residuals = |pose: &Isometry3<f64>, a: f64, b: f64| {
            let mut s = CoarseSamples::new();
            s.sample(&target, &pts, &WarpModel::new(&camera(), pose, a.exp(), b));
            s
        };
        let base = residuals(&pose, a, b);
        let h = 1e-3;
        for i in 0..pts.len() {
            let (_, jac, _) = dense(&base, &camera(), a.exp(), &pts, i).unwrap();
            for c in 0..8 {
                let mut d = Vector6::zeros();
                let (mut da, mut db) = (0.0, 0.0);
                match c {
                    0..=5 => d[c] = h,
                    6 => da = h,
                    _ => db = h,
                }
                let plus = residuals(&(exp_se3(&d) * pose), a + da, b + db);
                let minus = residuals(&(exp_se3(&-d) * pose), a - da, b - db);
                let fd = f64::from(plus.residual(i).unwrap().0 - minus.residual(i).unwrap().0)
                    / (2.0 * h);
                let an = jac[c];
                assert!(
                    (fd - an).abs() <= 0.02 + 2e-3 * an.abs(),
                    "point {i} column {c}: fd {fd} vs {an}"
                );
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn lane_kernels_equal_the_dense_reference(
            xi in prop::array::uniform6(-0.03f64..0.03),
            a in -0.2f64..0.2,
            b in -10.0f64..10.0,
            n in 1usize..300,
        ) {
            let target = textured_image();
            let pts = points(&target, n);
            let pose = exp_se3(&Vector6::from(xi));
            let model = WarpModel::new(&camera(), &pose, a.exp(), b);
            let mut s = CoarseSamples::new();
            s.sample(&target, &pts, &model);
            let energy = s.weigh(&PARAMS);
            let (fast_h, fast_g) = s.normal_equations(&camera());
            let (mut h, mut g, mut e) = (Matrix8::zeros(), Vector8::zeros(), 0.0);
            let (mut terms, mut saturated) = (0, 0);
            for i in 0..pts.len() {
                let Some((r, jac, g2)) = dense(&s, &camera(), f64::from(model.a_rel()), &pts, i) else {
                    continue;
                };
                terms += 1;
                if r.abs() > 20.0 {
                    saturated += 1;
                    e += 2.0 * 9.0 * 20.0 - 81.0;
                    continue;
                }
                let wh = if r.abs() <= 9.0 { 1.0 } else { 9.0 / r.abs() };
                let w = (2500.0 / (2500.0 + g2)).sqrt() * wh;
                e += w * r * r * (2.0 - wh);
                h += jac * jac.transpose() * w;
                g += jac * (w * r);
            }
            prop_assert_eq!(energy.num_terms, terms);
            prop_assert_eq!(energy.num_saturated, saturated);
            prop_assert!((energy.energy - e).abs() <= 1e-4 * e.abs().max(1.0), "{} vs {}", energy.energy, e);
            let scale = h.abs().max();
            prop_assert!((fast_h - h).abs().max() <= 1e-4 * scale.max(1.0), "H differs");
            prop_assert!((fast_g - g).abs().max() <= 1e-4 * g.abs().max().max(1e-3 * scale.sqrt()).max(1e-3), "g differs");
        }
    }

    #[test]
    fn floor_split_is_the_floor() {
        for k in 0..200_000u32 {
            let x = k as f32 * 0.013_7;
            let (i, f) = floor_split(x);
            assert_eq!(i, x.floor() as u32, "{x}");
            assert_eq!(f, x - x.floor(), "{x}");
        }
        for x in [0.0, 0.5, 1.0, 1.5, 2.5, 638.999_94, 639.0, 4_194_303.5] {
            let (i, f) = floor_split(x);
            assert_eq!((i, f), (x.floor() as u32, x - x.floor()), "{x}");
        }
    }

    #[test]
    fn identity_warp_has_zero_residual_and_reuses_buffers() {
        let target = textured_image();
        let pts = points(&target, 100);
        let model = WarpModel::new(&camera(), &Isometry3::identity(), 1.0, 0.0);
        let mut s = CoarseSamples::with_capacity(1000);
        let capacity = s.weight.capacity();
        s.sample(&target, &pts, &model);
        let energy = s.weigh(&PARAMS);
        assert_eq!(energy.num_terms, 100);
        assert!(energy.rmse() < 1e-3, "{}", energy.rmse());
        let (h, g) = s.normal_equations(&camera());
        assert!(g.norm() < 1e-2 * h.norm().sqrt());
        assert_eq!(s.weight.capacity(), capacity);
        assert_eq!(s.len(), 100);
        assert_eq!(s.weight.len(), 104);
    }

    #[test]
    fn points_outside_the_target_are_invalid() {
        let target = textured_image();
        let pts = points(&target, 50);
        // A large translation pushes some points out of the image, one behind the camera.
        let pose = exp_se3(&Vector6::new(0.6, 0.0, 0.0, 0.0, 0.0, 0.0));
        let mut s = CoarseSamples::new();
        s.sample(&target, &pts, &WarpModel::new(&camera(), &pose, 1.0, 0.0));
        let energy = s.weigh(&PARAMS);
        let inside = (0..pts.len()).filter(|&i| s.residual(i).unwrap().2).count();
        assert!(inside > 0 && inside < pts.len());
        assert_eq!(energy.num_terms, inside);
        let (h, g) = s.normal_equations(&camera());
        assert!(h.iter().chain(g.iter()).all(|v| v.is_finite()));
    }
}
