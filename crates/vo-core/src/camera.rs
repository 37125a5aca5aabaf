//! Camera models: a pinhole with DSO's pixel-centre convention, and the lens distortions of the
//! TUM monoVO `camera.txt` format (FOV/ATAN, RadTan, equidistant / Kannala–Brandt) plus OpenCV's
//! full plumb-bob (`k1 k2 p1 p2 k3`) and rational (`k1 k2 p1 p2 k3 k4 k5 k6`) models, which the
//! TUM RGB-D and EuRoC calibrations use.
//!
//! Every projection in srvo goes through this module: rectification tables, the renderer and the
//! odometry all call the same functions, so a convention fixed here is fixed everywhere.
//!
//! Conventions:
//! - A *normalised* point is `(x, y) = (X/Z, Y/Z)` of a point in the camera frame (x right,
//!   y down, z forward).
//! - Pixel coordinates put the centre of pixel `(0, 0)` at `(0.0, 0.0)`.
//! - Relative intrinsics (the `camera.txt` convention, cx, cy < 1) convert to pixels as
//!   `fx·w, fy·h, cx·w − 0.5, cy·h − 0.5`.

use nalgebra::{Matrix2, Matrix3, Point2, Vector2, Vector3};

use crate::error::{Result, VoError};

/// Newton iterations allowed when inverting a distortion.
const UNDISTORT_MAX_ITERATIONS: usize = 50;
/// Residual (normalised units) below which an inversion counts as converged.
const UNDISTORT_TOLERANCE: f64 = 1e-12;

/// A pinhole camera: focal lengths and principal point in pixels, and the image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels (pixel-centre convention).
    pub cx: f64,
    /// Principal point y, pixels (pixel-centre convention).
    pub cy: f64,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
}

impl Pinhole {
    /// A pinhole camera from absolute intrinsics.
    ///
    /// # Errors
    /// [`VoError::InvalidCamera`] for non-finite values, non-positive focal lengths or an empty
    /// image; [`VoError::ImageTooLarge`] for a size over [`crate::limits`].
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: usize, height: usize) -> Result<Self> {
        if ![fx, fy, cx, cy].iter().all(|v| v.is_finite()) {
            return Err(VoError::InvalidCamera(format!(
                "intrinsics must be finite, got fx={fx} fy={fy} cx={cx} cy={cy}"
            )));
        }
        if fx <= 0.0 || fy <= 0.0 {
            return Err(VoError::InvalidCamera(format!(
                "focal lengths must be positive, got fx={fx} fy={fy}"
            )));
        }
        if width == 0 || height == 0 {
            return Err(VoError::InvalidCamera(format!(
                "empty image size {width}x{height}"
            )));
        }
        // Every buffer sized by a camera (remap tables, pyramids, renders) is checked here.
        crate::limits::check_image_size(width, height)?;
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        })
    }

    /// A pinhole camera from intrinsics relative to the image size (`camera.txt` style).
    ///
    /// # Errors
    /// As [`Pinhole::new`].
    #[allow(clippy::cast_precision_loss)]
    pub fn from_relative(
        fx_rel: f64,
        fy_rel: f64,
        cx_rel: f64,
        cy_rel: f64,
        width: usize,
        height: usize,
    ) -> Result<Self> {
        let (w, h) = (width as f64, height as f64);
        Self::new(
            fx_rel * w,
            fy_rel * h,
            cx_rel * w - 0.5,
            cy_rel * h - 0.5,
            width,
            height,
        )
    }

    /// The intrinsics relative to the image size; the inverse of [`Pinhole::from_relative`].
    #[must_use]
    #[allow(clippy::cast_precision_loss)]
    pub fn relative(&self) -> [f64; 4] {
        let (w, h) = (self.width as f64, self.height as f64);
        [
            self.fx / w,
            self.fy / h,
            (self.cx + 0.5) / w,
            (self.cy + 0.5) / h,
        ]
    }

    /// The camera after resampling the image by `scale_x`, `scale_y` to `width × height`.
    ///
    /// Pixel edges scale, pixel centres do not: `cx' = (cx + 0.5)·s − 0.5`.
    ///
    /// # Errors
    /// As [`Pinhole::new`].
    pub fn scaled(&self, scale_x: f64, scale_y: f64, width: usize, height: usize) -> Result<Self> {
        Self::new(
            self.fx * scale_x,
            self.fy * scale_y,
            (self.cx + 0.5) * scale_x - 0.5,
            (self.cy + 0.5) * scale_y - 0.5,
            width,
            height,
        )
    }

    /// The camera after cropping `left` columns and `top` rows away, keeping `width × height`.
    ///
    /// # Errors
    /// As [`Pinhole::new`].
    #[allow(clippy::cast_precision_loss)]
    pub fn cropped(&self, left: usize, top: usize, width: usize, height: usize) -> Result<Self> {
        Self::new(
            self.fx,
            self.fy,
            self.cx - left as f64,
            self.cy - top as f64,
            width,
            height,
        )
    }

    /// The camera of pyramid level `level` (each level halves the image): focal lengths
    /// scaled by `0.5^level` with the pixel-centre rule `cx_l = (cx + 0.5) / 2^l − 0.5`, size
    /// `(width >> level, height >> level)`.
    ///
    /// # Errors
    /// [`VoError::InvalidCamera`] when the level would be empty.
    pub fn level(&self, level: usize) -> Result<Self> {
        let shift = level.min(63);
        let s = 0.5_f64.powi(i32::try_from(shift).unwrap_or(i32::MAX));
        self.scaled(s, s, self.width >> shift, self.height >> shift)
    }

    /// The 3×3 calibration matrix `K`.
    #[must_use]
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Pixel of a normalised point.
    #[must_use]
    #[inline]
    pub fn pixel_from_normalized(&self, xy: Vector2<f64>) -> Point2<f64> {
        Point2::new(self.fx * xy.x + self.cx, self.fy * xy.y + self.cy)
    }

    /// Normalised point of a pixel.
    #[must_use]
    #[inline]
    pub fn normalized_from_pixel(&self, uv: Point2<f64>) -> Vector2<f64> {
        Vector2::new((uv.x - self.cx) / self.fx, (uv.y - self.cy) / self.fy)
    }

    /// Projects a point in the camera frame; `None` behind or on the camera plane.
    #[must_use]
    #[inline]
    pub fn project(&self, point_in_camera: &Vector3<f64>) -> Option<Point2<f64>> {
        if point_in_camera.z > 0.0 {
            Some(self.pixel_from_normalized(point_in_camera.xy() / point_in_camera.z))
        } else {
            None
        }
    }

    /// The point at depth `z` (along the optical axis) seen at pixel `uv`.
    #[must_use]
    #[inline]
    pub fn unproject(&self, uv: Point2<f64>, z: f64) -> Vector3<f64> {
        let xy = self.normalized_from_pixel(uv);
        Vector3::new(xy.x * z, xy.y * z, z)
    }

    /// Whether `uv` lies inside the image rectangle `[-0.5, w − 0.5] × [-0.5, h − 0.5]`.
    #[must_use]
    #[allow(clippy::cast_precision_loss)]
    pub fn contains(&self, uv: Point2<f64>) -> bool {
        uv.x >= -0.5
            && uv.y >= -0.5
            && uv.x <= self.width as f64 - 0.5
            && uv.y <= self.height as f64 - 0.5
    }
}

/// Lens distortion, mapping a normalised undistorted point to a normalised distorted one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distortion {
    /// No distortion.
    None,
    /// The FOV / ATAN model of Devernay–Faugeras (PTAM, SVO, TUM monoVO): distorted radius
    /// `atan(2 r tan(ω/2)) / ω` for undistorted radius `r`.
    Fov {
        /// Field-of-view parameter ω, radians.
        omega: f64,
    },
    /// Radial–tangential (OpenCV `k1 k2 p1 p2`).
    RadTan {
        /// Radial coefficient of r².
        k1: f64,
        /// Radial coefficient of r⁴.
        k2: f64,
        /// First tangential coefficient.
        p1: f64,
        /// Second tangential coefficient.
        p2: f64,
    },
    /// Equidistant / Kannala–Brandt: `θd = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`, `θ = atan r`.
    Equidistant {
        /// The four polynomial coefficients.
        k: [f64; 4],
    },
    /// OpenCV's plumb-bob model, `k1 k2 p1 p2 k3` in OpenCV's order: radial factor
    /// `1 + k1 r² + k2 r⁴ + k3 r⁶` plus the tangential terms of [`Distortion::RadTan`].
    PlumbBob {
        /// `[k1, k2, p1, p2, k3]`, as `cv2.initUndistortRectifyMap` takes them.
        k: [f64; 5],
    },
    /// OpenCV's rational model, `k1 k2 p1 p2 k3 k4 k5 k6` in OpenCV's order: radial factor
    /// `(1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)` plus the tangential terms.
    Rational {
        /// `[k1, k2, p1, p2, k3, k4, k5, k6]`, as OpenCV takes them.
        k: [f64; 8],
    },
}

/// OpenCV's distortion (`cv::projectPoints` without the thin-prism and tilt terms): the radial
/// factor `(1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)` and tangential `p1 p2`.
#[inline]
fn opencv_distort(xy: Vector2<f64>, k: &[f64; 8]) -> Vector2<f64> {
    let [k1, k2, p1, p2, k3, k4, k5, k6] = *k;
    let (x, y) = (xy.x, xy.y);
    let r2 = x * x + y * y;
    let radial = (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)));
    Vector2::new(
        x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    )
}

impl Distortion {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`VoError::InvalidCamera`] for non-finite values or ω outside `(0, π)`.
    pub fn validate(&self) -> Result<()> {
        let values: Vec<f64> = match *self {
            Self::None => vec![],
            Self::Fov { omega } => {
                if !(omega > 0.0 && omega < std::f64::consts::PI) {
                    return Err(VoError::InvalidCamera(format!(
                        "FOV omega must be in (0, pi), got {omega}"
                    )));
                }
                vec![omega]
            }
            Self::RadTan { k1, k2, p1, p2 } => vec![k1, k2, p1, p2],
            Self::Equidistant { k } => k.to_vec(),
            Self::PlumbBob { k } => k.to_vec(),
            Self::Rational { k } => k.to_vec(),
        };
        if values.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(VoError::InvalidCamera(format!(
                "distortion parameters must be finite: {self:?}"
            )))
        }
    }

    /// Distorts a normalised point.
    #[must_use]
    pub fn distort(&self, xy: Vector2<f64>) -> Vector2<f64> {
        match *self {
            Self::None => xy,
            Self::Fov { omega } => {
                let r = xy.norm();
                if r < 1e-12 {
                    // The limit of atan(2 r t) / (ω r) at r → 0.
                    return xy * (2.0 * (omega / 2.0).tan() / omega);
                }
                xy * ((r * 2.0 * (omega / 2.0).tan()).atan() / (omega * r))
            }
            Self::RadTan { k1, k2, p1, p2 } => {
                opencv_distort(xy, &[k1, k2, p1, p2, 0.0, 0.0, 0.0, 0.0])
            }
            Self::Equidistant { k } => {
                let r = xy.norm();
                if r < 1e-12 {
                    return xy;
                }
                let theta = r.atan();
                xy * (equidistant_theta_d(&k, theta) / r)
            }
            Self::PlumbBob { k } => {
                opencv_distort(xy, &[k[0], k[1], k[2], k[3], k[4], 0.0, 0.0, 0.0])
            }
            Self::Rational { k } => opencv_distort(xy, &k),
        }
    }

    /// Jacobian of [`Distortion::distort`] (used by Newton inversion; central differences are
    /// accurate to ~1e-10 here and keep every model in one code path).
    fn distort_jacobian(&self, xy: Vector2<f64>) -> Matrix2<f64> {
        const H: f64 = 1e-7;
        let dx = (self.distort(xy + Vector2::new(H, 0.0))
            - self.distort(xy - Vector2::new(H, 0.0)))
            / (2.0 * H);
        let dy = (self.distort(xy + Vector2::new(0.0, H))
            - self.distort(xy - Vector2::new(0.0, H)))
            / (2.0 * H);
        Matrix2::from_columns(&[dx, dy])
    }

    /// Inverts the distortion: the normalised undistorted point that distorts to `xy_distorted`.
    ///
    /// Analytic for FOV, Newton's method for the polynomial models.
    ///
    /// # Errors
    /// [`VoError::NoConvergence`] when the point has no preimage in front of the camera (FOV
    /// beyond 90°) or Newton's method does not converge.
    pub fn undistort(&self, xy_distorted: Vector2<f64>) -> Result<Vector2<f64>> {
        match *self {
            Self::None => Ok(xy_distorted),
            Self::Fov { omega } => {
                let rd = xy_distorted.norm();
                if rd < 1e-12 {
                    return Ok(xy_distorted * (omega / (2.0 * (omega / 2.0).tan())));
                }
                let angle = rd * omega;
                if angle >= std::f64::consts::FRAC_PI_2 {
                    return Err(VoError::NoConvergence(format!(
                        "FOV point at distorted radius {rd} lies beyond 90 degrees"
                    )));
                }
                let r = angle.tan() / (2.0 * (omega / 2.0).tan());
                Ok(xy_distorted * (r / rd))
            }
            _ => {
                let mut xy = xy_distorted;
                for _ in 0..UNDISTORT_MAX_ITERATIONS {
                    let residual = self.distort(xy) - xy_distorted;
                    if residual.norm() < UNDISTORT_TOLERANCE {
                        return Ok(xy);
                    }
                    let step =
                        self.distort_jacobian(xy)
                            .lu()
                            .solve(&residual)
                            .ok_or_else(|| {
                                VoError::NoConvergence(format!(
                                    "singular distortion Jacobian at {xy_distorted:?}"
                                ))
                            })?;
                    xy -= step;
                    if !xy.iter().all(|v| v.is_finite()) {
                        break;
                    }
                }
                let residual = (self.distort(xy) - xy_distorted).norm();
                if residual < 1e-9 {
                    Ok(xy)
                } else {
                    Err(VoError::NoConvergence(format!(
                        "undistortion of {xy_distorted:?} left residual {residual:e}"
                    )))
                }
            }
        }
    }
}

fn equidistant_theta_d(k: &[f64; 4], theta: f64) -> f64 {
    let t2 = theta * theta;
    theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
}

/// A calibrated (possibly distorted) camera: pinhole intrinsics of the raw image plus a lens
/// distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Intrinsics of the raw (distorted) image.
    pub pinhole: Pinhole,
    /// The lens distortion.
    pub distortion: Distortion,
}

impl CameraModel {
    /// A camera model, validated.
    ///
    /// # Errors
    /// [`VoError::InvalidCamera`] for invalid distortion parameters.
    pub fn new(pinhole: Pinhole, distortion: Distortion) -> Result<Self> {
        distortion.validate()?;
        Ok(Self {
            pinhole,
            distortion,
        })
    }

    /// Raw-image pixel of a normalised undistorted point.
    #[must_use]
    #[inline]
    pub fn pixel_from_normalized(&self, xy: Vector2<f64>) -> Point2<f64> {
        self.pinhole
            .pixel_from_normalized(self.distortion.distort(xy))
    }

    /// Normalised undistorted point of a raw-image pixel.
    ///
    /// # Errors
    /// As [`Distortion::undistort`].
    pub fn normalized_from_pixel(&self, uv: Point2<f64>) -> Result<Vector2<f64>> {
        self.distortion
            .undistort(self.pinhole.normalized_from_pixel(uv))
    }

    /// Projects a point in the camera frame to the raw image; `None` behind the camera.
    #[must_use]
    pub fn project(&self, point_in_camera: &Vector3<f64>) -> Option<Point2<f64>> {
        if point_in_camera.z > 0.0 {
            Some(self.pixel_from_normalized(point_in_camera.xy() / point_in_camera.z))
        } else {
            None
        }
    }
}

/// Cameras shared by the unit tests of this crate.
#[cfg(test)]
pub(crate) mod fixtures {
    use super::{CameraModel, Distortion, Pinhole};

    /// TUM monoVO's wide lens (sequence_01's relative FOV calibration) on 1280×1024.
    pub(crate) fn tum_wide() -> CameraModel {
        let pinhole =
            Pinhole::from_relative(0.349_153, 0.436_593, 0.493_140, 0.499_021, 1280, 1024).unwrap();
        CameraModel::new(pinhole, Distortion::Fov { omega: 0.933_271 }).unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::tum_wide;
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn relative_round_trip() {
        let p = Pinhole::from_relative(0.5, 0.6, 0.49, 0.51, 640, 480).unwrap();
        assert_relative_eq!(p.cx, 0.49 * 640.0 - 0.5);
        let r = p.relative();
        assert_relative_eq!(r[2], 0.49, epsilon = 1e-12);
        assert_relative_eq!(r[3], 0.51, epsilon = 1e-12);
    }

    #[test]
    fn invalid_intrinsics_are_errors() {
        assert!(Pinhole::new(-1.0, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Pinhole::new(f64::NAN, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Pinhole::new(1.0, 1.0, 0.0, 0.0, 0, 10).is_err());
        let p = Pinhole::new(1.0, 1.0, 0.0, 0.0, 10, 10).unwrap();
        assert!(CameraModel::new(p, Distortion::Fov { omega: 4.0 }).is_err());
    }

    #[test]
    fn scaling_preserves_projections() {
        let p = Pinhole::new(500.0, 480.0, 319.5, 239.5, 640, 480).unwrap();
        let s = p.scaled(0.5, 0.5, 320, 240).unwrap();
        let point = Vector3::new(0.3, -0.2, 2.0);
        let a = p.project(&point).unwrap();
        let b = s.project(&point).unwrap();
        // The same point, in units of pixel edges, lands at the same fraction of the image.
        assert_relative_eq!((a.x + 0.5) * 0.5, b.x + 0.5, epsilon = 1e-12);
        assert_relative_eq!((a.y + 0.5) * 0.5, b.y + 0.5, epsilon = 1e-12);
    }

    #[test]
    fn fov_matches_formula() {
        let cam = tum_wide();
        let xy = Vector2::new(0.4, -0.3);
        let r: f64 = 0.5;
        let fac = (r * 2.0 * (0.933_271_f64 / 2.0).tan()).atan() / (0.933_271 * r);
        let expected = cam.pinhole.pixel_from_normalized(xy * fac);
        let got = cam.pixel_from_normalized(xy);
        assert_relative_eq!(got, expected, epsilon = 1e-12);
    }

    #[test]
    fn opencv_models_match_the_formulas() {
        let (x, y) = (0.31_f64, -0.22_f64);
        let r2 = x * x + y * y;
        let k = [0.2624, -0.9531, -0.0054, 0.0026, 1.1633];
        let radial = 1.0 + k[0] * r2 + k[1] * r2 * r2 + k[4] * r2 * r2 * r2;
        let expected = Vector2::new(
            x * radial + 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x),
            y * radial + k[2] * (r2 + 2.0 * y * y) + 2.0 * k[3] * x * y,
        );
        let got = Distortion::PlumbBob { k }.distort(Vector2::new(x, y));
        assert_relative_eq!(got, expected, epsilon = 1e-15);
        // The rational model with k4..k6 = 0 is plumb-bob; with k3 = 0 plumb-bob is RadTan.
        let rational = Distortion::Rational {
            k: [k[0], k[1], k[2], k[3], k[4], 0.0, 0.0, 0.0],
        };
        assert_relative_eq!(
            rational.distort(Vector2::new(x, y)),
            expected,
            epsilon = 1e-15
        );
        let k4 = 0.5;
        let with_k4 = Distortion::Rational {
            k: [k[0], k[1], k[2], k[3], k[4], k4, 0.0, 0.0],
        }
        .distort(Vector2::new(x, y));
        let tangential_x = 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x);
        assert_relative_eq!(
            with_k4.x,
            x * radial / (1.0 + k4 * r2) + tangential_x,
            epsilon = 1e-15
        );
        assert!(Distortion::PlumbBob {
            k: [f64::NAN, 0.0, 0.0, 0.0, 0.0]
        }
        .validate()
        .is_err());
    }

    proptest! {
        #[test]
        fn fov_round_trip(x in -1.2f64..1.2, y in -1.2f64..1.2) {
            let cam = tum_wide();
            let xy = Vector2::new(x, y);
            let back = cam.normalized_from_pixel(cam.pixel_from_normalized(xy)).unwrap();
            prop_assert!((back - xy).norm() < 1e-9);
        }

        #[test]
        fn radtan_round_trip(x in -0.6f64..0.6, y in -0.5f64..0.5) {
            let d = Distortion::RadTan { k1: -0.28, k2: 0.07, p1: 1e-3, p2: -5e-4 };
            let xy = Vector2::new(x, y);
            let back = d.undistort(d.distort(xy)).unwrap();
            prop_assert!((back - xy).norm() < 1e-9);
        }

        #[test]
        fn plumb_bob_round_trip(x in -0.65f64..0.65, y in -0.5f64..0.5) {
            // TUM RGB-D fr1's colour camera: k3 = 1.1633 (what RadTan cannot express).
            let d = Distortion::PlumbBob { k: [0.2624, -0.9531, -0.0054, 0.0026, 1.1633] };
            let xy = Vector2::new(x, y);
            let back = d.undistort(d.distort(xy)).unwrap();
            prop_assert!((back - xy).norm() < 1e-9);
        }

        #[test]
        fn rational_round_trip(x in -0.8f64..0.8, y in -0.6f64..0.6) {
            let d = Distortion::Rational {
                k: [0.8, 0.3, 1e-3, -2e-3, 0.01, 1.1, 0.45, 0.03],
            };
            let xy = Vector2::new(x, y);
            let back = d.undistort(d.distort(xy)).unwrap();
            prop_assert!((back - xy).norm() < 1e-9);
        }

        #[test]
        fn equidistant_round_trip(x in -1.5f64..1.5, y in -1.5f64..1.5) {
            let d = Distortion::Equidistant { k: [0.01, -0.005, 0.001, -0.0002] };
            let xy = Vector2::new(x, y);
            let back = d.undistort(d.distort(xy)).unwrap();
            prop_assert!((back - xy).norm() < 1e-9);
        }
    }
}
