//! The warp host → target of one pyramid level, in one place: `p' = π(K R K⁻¹ (p, 1) + K t ρ)`
//! with its 2×6 geometric Jacobian, precomputed in `f32` once per (level, pose) so the
//! per-point loops only multiply and add.

use nalgebra::{Isometry3, SMatrix};

use crate::camera::Pinhole;
use crate::geometry::projection_jacobian;

/// Warped pattern pixels must lie this far inside the target image (bilinear taps plus the
/// gradient's neighbours).
pub const SAMPLE_MARGIN: f32 = 1.0;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::exp_se3;
    use nalgebra::Vector6;

    fn camera() -> Pinhole {
        Pinhole::new(500.0, 500.0, 319.5, 239.5, 640, 480).unwrap()
    }

    #[test]
    fn identity_warp_keeps_the_pixel() {
        let model = WarpModel::new(&camera(), &Isometry3::identity(), 1.0, 0.0);
        let (u, v, z) = model.warp(123.0, 45.0, 0.7);
        assert!(
            (u - 123.0).abs() < 1e-3 && (v - 45.0).abs() < 1e-3,
            "{u} {v}"
        );
        assert!((z - 1.0).abs() < 1e-6, "{z}");
    }

    #[test]
    fn geometric_jacobian_matches_finite_differences() {
        let pose = exp_se3(&Vector6::new(0.02, -0.01, 0.03, 0.01, -0.02, 0.005));
        let model = WarpModel::new(&camera(), &pose, 1.0, 0.0);
        let h = 1e-3;
        for i in 0..20 {
            let u = 60.0 + (i * 37 % 520) as f32;
            let v = 50.0 + (i * 53 % 380) as f32;
            let inverse_depth = 0.5 + (i % 7) as f32 * 0.1;
            let (tu, tv, z) = model.warp(u, v, inverse_depth);
            let jac = model.geometric_jacobian(tu, tv, inverse_depth, z);
            for c in 0..6 {
                let mut d = Vector6::zeros();
                d[c] = h;
                let warp_at = |xi: &Vector6<f64>| {
                    WarpModel::new(&camera(), &(exp_se3(xi) * pose), 1.0, 0.0).warp(
                        u,
                        v,
                        inverse_depth,
                    )
                };
                let (plus, minus) = (warp_at(&d), warp_at(&-d));
                let fd = [
                    f64::from(plus.0 - minus.0) / (2.0 * h),
                    f64::from(plus.1 - minus.1) / (2.0 * h),
                ];
                for (row, fd) in fd.into_iter().enumerate() {
                    let an = jac[(row, c)];
                    // f32 pixels of a few hundred carry ~3e-5 px of rounding: ~0.015 px per
                    // unit after the central difference.
                    assert!(
                        (fd - an).abs() <= 0.05 + 2e-3 * an.abs(),
                        "point {i} row {row} column {c}: fd {fd} vs {an}"
                    );
                }
            }
        }
    }
}
