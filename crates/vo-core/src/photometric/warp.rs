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
