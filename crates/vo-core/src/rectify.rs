//! Geometric rectification of a distorted camera to a pinhole output.
//!
//! The remap table (one raw-image position per output pixel) is computed once from the camera
//! model; each frame is then one bilinear gather. Output pixels whose source falls outside the
//! raw image are written as 0, as DSO does (so prefer [`OutputCalibration::Crop`]).
//!
//! The output pinhole of `crop` is the largest rectangle of normalised coordinates whose whole
//! border maps inside the raw image; `full` keeps every raw pixel (black corners). Either way the
//! rectangle is mapped onto the output image edges: `fx' = w' / (x1 − x0)`,
//! `cx' = −0.5 − x0·fx'`.

use nalgebra::{Point2, Vector2};
use rayon::prelude::*;

use crate::camera::{CameraModel, Pinhole};
use crate::error::{Result, VoError};
use crate::image::sample_bilinear;

/// Samples per border edge used to find the `crop` and `full` rectangles.
const BORDER_SAMPLES: usize = 400;
/// Relative shrink per step while searching the `crop` rectangle.
const CROP_SHRINK_STEP: f64 = 1e-3;
/// Upper bound on shrink steps (a rectangle that needs more is an error).
const CROP_MAX_STEPS: usize = 5000;

/// How the pinhole output of a rectification is chosen (line 3 of `camera.txt`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OutputCalibration {
    /// The largest rectangle fully covered by the raw image.
    Crop,
    /// The rectangle covering the whole raw field of view (black borders).
    Full,
    /// No rectification: the raw intrinsics pass through (the sizes must match).
    None,
    /// Explicit output intrinsics.
    Explicit(Pinhole),
}

/// A precomputed rectification from a raw camera to a pinhole output.
#[derive(Debug, Clone)]
pub struct Rectifier {
    input: CameraModel,
    output: Pinhole,
    /// Raw-image position `(x, y)` for each output pixel, row-major; NaN where undefined.
    remap: Vec<[f32; 2]>,
}

impl Rectifier {
    /// Builds the rectification of `input` to an output of `width × height`.
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] when `None` is asked with different sizes or a distorted
    /// input, [`VoError::NoConvergence`] when no valid crop exists.
    pub fn new(
        input: CameraModel,
        output: OutputCalibration,
        width: usize,
        height: usize,
    ) -> Result<Self> {
        let output = match output {
            OutputCalibration::None => {
                if (width, height) != (input.pinhole.width, input.pinhole.height) {
                    return Err(VoError::InvalidArgument(format!(
                        "output 'none' needs the input size {}x{}, got {width}x{height}",
                        input.pinhole.width, input.pinhole.height
                    )));
                }
                input.pinhole
            }
            OutputCalibration::Explicit(p) => {
                if (p.width, p.height) != (width, height) {
                    return Err(VoError::InvalidArgument(format!(
                        "explicit output intrinsics are for {}x{}, output is {width}x{height}",
                        p.width, p.height
                    )));
                }
                p
            }
            OutputCalibration::Crop => pinhole_from_rect(crop_rect(&input)?, width, height)?,
            OutputCalibration::Full => pinhole_from_rect(full_rect(&input)?, width, height)?,
        };
        let remap = if output_is_identity(&input, &output) {
            identity_remap(width, height)
        } else {
            build_remap(&input, &output)
        };
        Ok(Self {
            input,
            output,
            remap,
        })
    }

    /// The pinhole camera of the rectified images.
    #[must_use]
    pub fn output(&self) -> Pinhole {
        self.output
    }

    /// The raw camera this rectifier reads.
    #[must_use]
    pub fn input(&self) -> CameraModel {
        self.input
    }

    /// The remap table: raw `(x, y)` per output pixel, row-major, NaN where undefined.
    #[must_use]
    pub fn remap(&self) -> &[[f32; 2]] {
        &self.remap
    }

    /// Rectifies one raw image (row-major `f32`) into `out` (row-major, output size).
    ///
    /// # Errors
    /// [`VoError::SizeMismatch`] / [`VoError::BadBuffer`] for buffers of the wrong size.
    pub fn rectify_into(&self, raw: &[f32], out: &mut [f32]) -> Result<()> {
        let (iw, ih) = (self.input.pinhole.width, self.input.pinhole.height);
        if raw.len() != iw * ih {
            return Err(VoError::BadBuffer {
                len: raw.len(),
                width: iw,
                height: ih,
            });
        }
        let (ow, oh) = (self.output.width, self.output.height);
        if out.len() != ow * oh {
            return Err(VoError::BadBuffer {
                len: out.len(),
                width: ow,
                height: oh,
            });
        }
        out.par_chunks_mut(ow)
            .zip(self.remap.par_chunks(ow))
            .for_each(|(row, map)| {
                for (o, &[x, y]) in row.iter_mut().zip(map) {
                    *o = sample_bilinear(raw, iw, ih, x, y).unwrap_or(0.0);
                }
            });
        Ok(())
    }

    /// Rectifies one raw image and returns the output buffer.
    ///
    /// # Errors
    /// As [`Rectifier::rectify_into`].
    pub fn rectify(&self, raw: &[f32]) -> Result<Vec<f32>> {
        let mut out = vec![0.0; self.output.width * self.output.height];
        self.rectify_into(raw, &mut out)?;
        Ok(out)
    }
}

fn output_is_identity(input: &CameraModel, output: &Pinhole) -> bool {
    matches!(input.distortion, crate::camera::Distortion::None) && input.pinhole == *output
}

fn identity_remap(width: usize, height: usize) -> Vec<[f32; 2]> {
    #[allow(clippy::cast_precision_loss)]
    (0..width * height)
        .map(|i| [(i % width) as f32, (i / width) as f32])
        .collect()
}

fn build_remap(input: &CameraModel, output: &Pinhole) -> Vec<[f32; 2]> {
    let (w, h) = (output.width, output.height);
    let mut remap = vec![[f32::NAN; 2]; w * h];
    remap.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        for (u, cell) in row.iter_mut().enumerate() {
            #[allow(clippy::cast_precision_loss)]
            let xy = output.normalized_from_pixel(Point2::new(u as f64, v as f64));
            let raw = input.pixel_from_normalized(xy);
            #[allow(clippy::cast_possible_truncation)]
            if raw.x.is_finite() && raw.y.is_finite() {
                *cell = [raw.x as f32, raw.y as f32];
            }
        }
    });
    remap
}

/// A rectangle in normalised coordinates: `[x0, x1] × [y0, y1]`.
#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

/// Whether a raw pixel position can be sampled bilinearly.
#[allow(clippy::cast_precision_loss)]
fn sampleable(p: &Pinhole, uv: Point2<f64>) -> bool {
    uv.x >= 0.0 && uv.y >= 0.0 && uv.x <= (p.width - 1) as f64 && uv.y <= (p.height - 1) as f64
}

#[allow(clippy::cast_precision_loss)]
fn lerp(a: f64, b: f64, i: usize, n: usize) -> f64 {
    a + (b - a) * i as f64 / (n - 1) as f64
}

fn crop_rect(input: &CameraModel) -> Result<Rect> {
    let p = &input.pinhole;
    #[allow(clippy::cast_precision_loss)]
    let (wl, hl) = ((p.width - 1) as f64, (p.height - 1) as f64);
    // Start from the undistorted edge midpoints: the widest rectangle the axes allow.
    let left = input.normalized_from_pixel(Point2::new(0.0, p.cy.clamp(0.0, hl)))?;
    let right = input.normalized_from_pixel(Point2::new(wl, p.cy.clamp(0.0, hl)))?;
    let top = input.normalized_from_pixel(Point2::new(p.cx.clamp(0.0, wl), 0.0))?;
    let bottom = input.normalized_from_pixel(Point2::new(p.cx.clamp(0.0, wl), hl))?;
    let mut rect = Rect {
        x0: left.x,
        x1: right.x,
        y0: top.y,
        y1: bottom.y,
    };
    for _ in 0..CROP_MAX_STEPS {
        let n = BORDER_SAMPLES;
        let inside = |xy: Vector2<f64>| sampleable(p, input.pixel_from_normalized(xy));
        let left_ok = (0..n).all(|i| inside(Vector2::new(rect.x0, lerp(rect.y0, rect.y1, i, n))));
        let right_ok = (0..n).all(|i| inside(Vector2::new(rect.x1, lerp(rect.y0, rect.y1, i, n))));
        let top_ok = (0..n).all(|i| inside(Vector2::new(lerp(rect.x0, rect.x1, i, n), rect.y0)));
        let bottom_ok = (0..n).all(|i| inside(Vector2::new(lerp(rect.x0, rect.x1, i, n), rect.y1)));
        if left_ok && right_ok && top_ok && bottom_ok {
            return Ok(rect);
        }
        let (dx, dy) = (
            (rect.x1 - rect.x0) * CROP_SHRINK_STEP,
            (rect.y1 - rect.y0) * CROP_SHRINK_STEP,
        );
        if !left_ok {
            rect.x0 += dx;
        }
        if !right_ok {
            rect.x1 -= dx;
        }
        if !top_ok {
            rect.y0 += dy;
        }
        if !bottom_ok {
            rect.y1 -= dy;
        }
        if rect.x1 <= rect.x0 || rect.y1 <= rect.y0 {
            break;
        }
    }
    Err(VoError::NoConvergence(
        "no rectangle is fully covered by the raw image".into(),
    ))
}

/// The rectangle spanned by every raw border pixel that has a pinhole ray.
fn full_rect(input: &CameraModel) -> Result<Rect> {
    let p = &input.pinhole;
    #[allow(clippy::cast_precision_loss)]
    let (wl, hl) = ((p.width - 1) as f64, (p.height - 1) as f64);
    let n = BORDER_SAMPLES;
    let mut rect = Rect {
        x0: f64::MAX,
        x1: f64::MIN,
        y0: f64::MAX,
        y1: f64::MIN,
    };
    for i in 0..n {
        for uv in [
            Point2::new(lerp(0.0, wl, i, n), 0.0),
            Point2::new(lerp(0.0, wl, i, n), hl),
            Point2::new(0.0, lerp(0.0, hl, i, n)),
            Point2::new(wl, lerp(0.0, hl, i, n)),
        ] {
            // Border pixels seen past 90 degrees (wide FOV lenses) have no pinhole image.
            let Ok(xy) = input.normalized_from_pixel(uv) else {
                continue;
            };
            rect.x0 = rect.x0.min(xy.x);
            rect.x1 = rect.x1.max(xy.x);
            rect.y0 = rect.y0.min(xy.y);
            rect.y1 = rect.y1.max(xy.y);
        }
    }
    if rect.x1 > rect.x0 && rect.y1 > rect.y0 {
        Ok(rect)
    } else {
        Err(VoError::NoConvergence(
            "no border pixel of the raw image has a pinhole ray".into(),
        ))
    }
}

#[allow(clippy::cast_precision_loss)]
fn pinhole_from_rect(rect: Rect, width: usize, height: usize) -> Result<Pinhole> {
    let fx = width as f64 / (rect.x1 - rect.x0);
    let fy = height as f64 / (rect.y1 - rect.y0);
    Pinhole::new(
        fx,
        fy,
        -0.5 - rect.x0 * fx,
        -0.5 - rect.y0 * fy,
        width,
        height,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::fixtures::tum_wide;
    use crate::camera::Distortion;

    #[test]
    fn crop_covers_only_valid_pixels() {
        let r = Rectifier::new(tum_wide(), OutputCalibration::Crop, 640, 480).unwrap();
        assert!(r
            .remap()
            .iter()
            .all(|p| p[0] >= 0.0 && p[1] >= 0.0 && p[0] <= 1279.0 && p[1] <= 1023.0));
        let full = Rectifier::new(tum_wide(), OutputCalibration::Full, 640, 480).unwrap();
        // The full field of view is wider, so its focal length is shorter.
        assert!(full.output().fx < r.output().fx);
    }

    #[test]
    fn plumb_bob_crop_covers_only_valid_pixels() {
        // TUM RGB-D fr1's colour camera: k3 = 1.1633.
        let p = Pinhole::new(517.3, 516.5, 318.6, 255.3, 640, 480).unwrap();
        let k = [0.2624, -0.9531, -0.0054, 0.0026, 1.1633];
        let cam = CameraModel::new(p, Distortion::PlumbBob { k }).unwrap();
        let r = Rectifier::new(cam, OutputCalibration::Crop, 640, 480).unwrap();
        assert!(r
            .remap()
            .iter()
            .all(|q| q[0] >= 0.0 && q[1] >= 0.0 && q[0] <= 639.0 && q[1] <= 479.0));
        // The crop is tight: some output pixel samples within a pixel of the raw border.
        assert!(r.remap().iter().any(|q| q[0] < 1.0 || q[1] < 1.0));
    }

    #[test]
    fn identity_for_undistorted_none() {
        let p = Pinhole::new(300.0, 300.0, 159.5, 119.5, 320, 240).unwrap();
        let cam = CameraModel::new(p, Distortion::None).unwrap();
        let r = Rectifier::new(cam, OutputCalibration::None, 320, 240).unwrap();
        let raw: Vec<f32> = (0..320 * 240).map(|i| (i % 251) as f32).collect();
        assert_eq!(r.rectify(&raw).unwrap(), raw);
        assert!(Rectifier::new(cam, OutputCalibration::None, 160, 120).is_err());
        assert!(r.rectify(&raw[1..]).is_err());
    }
}
