//! Image pyramids: intensity and gradients per level in one contiguous, row-major buffer.
//!
//! Each pixel is a `[f32; 4]` = `(I, ∂I/∂x, ∂I/∂y, |∇I|²)`: one 16-byte load per bilinear tap,
//! so the tracker reads intensity and gradient together (DSO's interleaved `dIp`, padded to 16
//! bytes, with the pad slot holding the squared gradient used by pixel selection).
//!
//! - Level `l + 1` is the 2×2 box average of level `l`.
//! - Gradients are central differences `0.5 (I[x+1] − I[x−1])`, one-sided (halved) on the border.
//! - The number of levels follows DSO's rule with a lower floor: keep halving while width and
//!   height are both even and the level has more than [`MIN_PIXELS_TO_HALVE`] pixels (DSO: 5000),
//!   up to [`MAX_PYRAMID_LEVELS`]; sizes that
//!   give fewer than [`MIN_PYRAMID_LEVELS`] are rejected. 640×480 gives 5 levels (coarsest 40×30).
//! - Intensities are in 0–255 units.

use rayon::prelude::*;

use crate::camera::Pinhole;
use crate::config::{MAX_PYRAMID_LEVELS, MIN_PIXELS_TO_HALVE, MIN_PYRAMID_LEVELS};
use crate::error::{Result, VoError};
use crate::prefetch::prefetch;

/// Index of the intensity in a pixel.
pub const INTENSITY: usize = 0;
/// Index of the x gradient in a pixel.
pub const GRAD_X: usize = 1;
/// Index of the y gradient in a pixel.
pub const GRAD_Y: usize = 2;
/// Index of the squared gradient magnitude in a pixel.
pub const GRAD_SQUARED: usize = 3;

/// Number of pyramid levels for a `width × height` image (DSO's rule with the
/// [`MIN_PIXELS_TO_HALVE`] floor).
#[must_use]
pub fn pyramid_level_count(width: usize, height: usize) -> usize {
    let (mut w, mut h, mut levels) = (width, height, 1);
    while w % 2 == 0 && h % 2 == 0 && w * h > MIN_PIXELS_TO_HALVE && levels < MAX_PYRAMID_LEVELS {
        w /= 2;
        h /= 2;
        levels += 1;
    }
    levels
}

/// One pyramid level: its camera and `(I, gx, gy, |∇I|²)` per pixel, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct PyramidLevel {
    camera: Pinhole,
    data: Vec<[f32; 4]>,
    /// `(width − 1, height − 1)` as `f32`: the sampling bounds, converted once (a `usize` →
    /// `f32` conversion per sample is a dozen instructions on baseline x86-64).
    limits: (f32, f32),
    /// The intensities alone, row-major: a quarter of `data`'s bytes. The window's bundle
    /// adjustment and the epipolar search read scattered patterns from many frames; from
    /// `data` a 640×480 window of eight keyframes is 39 MB, more than the last-level cache,
    /// from here 10 MB (gradients are recomputed from the 4×4 neighbourhood, bit for bit).
    plane: Vec<f32>,
}

impl PyramidLevel {
    /// A level of `camera`'s size from its `(I, gx, gy, |∇I|²)` pixels, row-major.
    fn new(camera: Pinhole, data: Vec<[f32; 4]>, plane: Vec<f32>) -> Self {
        #[allow(clippy::cast_precision_loss)]
        let limits = (camera.width as f32 - 1.0, camera.height as f32 - 1.0);
        Self {
            camera,
            data,
            limits,
            plane,
        }
    }

    /// Width, pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.camera.width
    }

    /// Height, pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.camera.height
    }

    /// The camera of this level.
    #[must_use]
    pub fn camera(&self) -> &Pinhole {
        &self.camera
    }

    /// The pixels `(I, gx, gy, |∇I|²)`, row-major.
    #[must_use]
    pub fn pixels(&self) -> &[[f32; 4]] {
        debug_assert!(!self.data.is_empty(), "pixels of a compacted level read");
        &self.data
    }

    /// Consumes the level and returns its buffer flattened to `4·w·h` floats (no copy).
    #[must_use]
    pub fn into_flat(self) -> Vec<f32> {
        self.data.into_flattened()
    }

    /// Bilinear sample of `(I, gx, gy)` at `(x, y)`; the caller guarantees
    /// `0 ≤ x < w − 1` and `0 ≤ y < h − 1` (the tracker checks a margin first). Outside that
    /// range the result is unspecified (NaN beyond the buffer), never a panic.
    #[must_use]
    #[inline]
    pub fn sample_unchecked(&self, x: f32, y: f32) -> [f32; 3] {
        let [i, gx, gy, _] = self.bilinear_unchecked(x, y);
        [i, gx, gy]
    }

    /// Bilinear interpolation of all four channels `(I, gx, gy, |∇I|²)` at `(x, y)`, under the
    /// contract of [`PyramidLevel::sample_unchecked`].
    #[must_use]
    #[inline]
    pub fn bilinear_unchecked(&self, x: f32, y: f32) -> [f32; 4] {
        let (index, fx, fy) = self.tap(x, y);
        self.interpolate(index, fx, fy)
    }

    /// The upper-left tap's index and the fractions of `(x, y)`. Truncation is the floor for
    /// the non-negative coordinates callers pass; through `i32` (one instruction each way,
    /// where `usize` ↔ `f32` takes a dozen), exact below 2³¹. A negative coordinate wraps to
    /// an index past the buffer, which [`PyramidLevel::interpolate`] answers with NaN.
    #[inline(always)]
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        clippy::cast_precision_loss,
        clippy::cast_possible_wrap
    )]
    fn tap(&self, x: f32, y: f32) -> (usize, f32, f32) {
        let (ix, iy) = (x as i32, y as i32);
        let (fx, fy) = (x - ix as f32, y - iy as f32);
        let index = (iy as usize)
            .wrapping_mul(self.camera.width)
            .wrapping_add(ix as usize);
        (index, fx, fy)
    }

    /// Bilinear interpolation of all four channels between pixel `index` (row-major), its
    /// right, lower and lower-right neighbours, with fractions `fx`, `fy` in `[0, 1]`; NaN
    /// when those taps leave the buffer.
    ///
    /// Each tap is one 4-lane vector, so the interpolation is four vector multiplies and
    /// three adds.
    #[must_use]
    #[inline(always)]
    pub fn interpolate(&self, index: usize, fx: f32, fy: f32) -> [f32; 4] {
        debug_assert!(
            !self.data.is_empty(),
            "interleaved pixels of a compacted level read"
        );
        let w = self.camera.width;
        // One range check covers all four taps.
        let Some(window) = self.data.get(index..index + w + 2) else {
            return [f32::NAN; 4];
        };
        blend([window[0], window[1], window[w], window[w + 1]], fx, fy)
    }

    /// Bilinear sample of `(I, gx, gy)`, or `None` unless `(x, y)` lies at least `margin`
    /// pixels inside the image.
    #[must_use]
    #[inline]
    #[allow(clippy::cast_precision_loss)]
    pub fn sample(&self, x: f32, y: f32, margin: f32) -> Option<[f32; 3]> {
        self.inside(x, y, margin)
            .then(|| self.sample_unchecked(x, y))
    }

    /// The bilinear intensity alone (what the epipolar search compares), under the bounds of
    /// [`PyramidLevel::sample`]; the same value as `sample(..)[0]`.
    #[must_use]
    #[inline]
    pub fn sample_intensity(&self, x: f32, y: f32, margin: f32) -> Option<f32> {
        if !self.inside(x, y, margin) {
            return None;
        }
        let (index, fx, fy) = self.tap(x, y);
        let w = self.camera.width;
        let window = self.plane.get(index..index + w + 2)?;
        let (p00, p10, p01, p11) = (window[0], window[1], window[w], window[w + 1]);
        Some(
            (1.0 - fx) * (1.0 - fy) * p00
                + fx * (1.0 - fy) * p10
                + (1.0 - fx) * fy * p01
                + fx * fy * p11,
        )
    }

    /// [`PyramidLevel::sample`] read from the intensity plane: the same values (the same
    /// float operations), from a quarter of the memory. The gradients of the four taps are
    /// the central differences of their 4×4 neighbourhood; within a pixel of the border,
    /// where the stored gradients are one-sided, it reads those instead.
    #[must_use]
    #[inline(always)]
    pub fn sample_compact(&self, x: f32, y: f32, margin: f32) -> Option<[f32; 3]> {
        if !self.inside(x, y, margin) {
            return None;
        }
        if !(x >= 1.0 && y >= 1.0 && x < self.limits.0 - 1.0 && y < self.limits.1 - 1.0) {
            return Some(self.border_sample(x, y));
        }
        let (index, fx, fy) = self.tap(x, y);
        let w = self.camera.width;
        // Rows iy − 1 ..= iy + 2, columns ix − 1 ..= ix + 2 (both ≥ 1 here). Written out
        // without closures: this is the window's innermost read (a fifth of a run's time),
        // and closures here were left un-inlined by some builds (+7 % instructions measured).
        let base = index.wrapping_sub(w + 1);
        let b = self.plane.get(base..base.wrapping_add(3 * w + 4))?;
        let (w2, w3) = (2 * w, 3 * w);
        let (d31, d32) = (b[w3 + 1], b[w3 + 2]);
        let (a01, a02) = (b[1], b[2]);
        let (b10, b11, b12, b13) = (b[w], b[w + 1], b[w + 2], b[w + 3]);
        let (c20, c21, c22, c23) = (b[w2], b[w2 + 1], b[w2 + 2], b[w2 + 3]);
        // Each tap: intensity and central differences.
        let p00 = [b11, 0.5 * (b12 - b10), 0.5 * (c21 - a01)];
        let p10 = [b12, 0.5 * (b13 - b11), 0.5 * (c22 - a02)];
        let p01 = [c21, 0.5 * (c22 - c20), 0.5 * (d31 - b11)];
        let p11 = [c22, 0.5 * (c23 - c21), 0.5 * (d32 - b12)];
        let (w00, w10, w01, w11) = (
            (1.0 - fx) * (1.0 - fy),
            fx * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * fy,
        );
        Some([
            w00 * p00[0] + w10 * p10[0] + w01 * p01[0] + w11 * p11[0],
            w00 * p00[1] + w10 * p10[1] + w01 * p01[1] + w11 * p11[1],
            w00 * p00[2] + w10 * p10[2] + w01 * p01[2] + w11 * p11[2],
        ])
    }

    /// [`PyramidLevel::sample_unchecked`] near the border, from the intensity plane: each tap's
    /// gradients as [`Pyramid`] stores them (central differences, one-sided and halved on the
    /// border: the same float operations), so a compacted level reads the same values.
    #[inline(never)]
    fn border_sample(&self, x: f32, y: f32) -> [f32; 3] {
        let (index, fx, fy) = self.tap(x, y);
        let (w, h) = (self.camera.width, self.camera.height);
        let (ix, iy) = (index % w, index / w);
        let at = |x: usize, y: usize| gradient_at(&self.plane, w, h, x.min(w - 1), y.min(h - 1));
        let taps = [
            at(ix, iy),
            at(ix + 1, iy),
            at(ix, iy + 1),
            at(ix + 1, iy + 1),
        ];
        blend(taps, fx, fy)
    }

    /// Whether the interleaved pixels were dropped ([`Pyramid::compact`]): then only
    /// [`PyramidLevel::sample_intensity`] and [`PyramidLevel::sample_compact`] may be used.
    #[must_use]
    pub fn is_compact(&self) -> bool {
        self.data.is_empty()
    }

    /// Asks the CPU to start loading the intensity rows a pattern sampled around `(x, y)`
    /// will read (rows `y − 3 ..= y + 4`, columns `x − 3 ..= x + 4`: the residual pattern's
    /// ±2 pixels plus the 4×4 gradient block of each tap). Only a hint: it changes no value
    /// (why: see [`crate::prefetch`]).
    #[inline(always)]
    pub fn prefetch_pattern_rows(&self, x: f32, y: f32) {
        if !(x >= 0.0 && y >= 0.0 && x < self.limits.0 && y < self.limits.1) {
            return;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let (ix, iy) = (x as usize, y as usize);
        let w = self.camera.width;
        let (x0, x1) = (ix.saturating_sub(3), (ix + 4).min(w - 1));
        for row in iy.saturating_sub(3)..=(iy + 4).min(self.camera.height - 1) {
            prefetch(&self.plane, row * w + x0);
            prefetch(&self.plane, row * w + x1);
        }
    }

    /// Whether `(x, y)` lies at least `margin` (clamped at 0) inside the sampling bounds.
    #[inline(always)]
    fn inside(&self, x: f32, y: f32, margin: f32) -> bool {
        let margin = margin.max(0.0);
        x >= margin && y >= margin && x < self.limits.0 - margin && y < self.limits.1 - margin
    }
}

/// Bilinear blend of the taps `[p00, p10, p01, p11]` (a pixel, its right, lower and
/// lower-right neighbours) with fractions `fx`, `fy` in `[0, 1]`: the weighting of every
/// interleaved and border sample, so both give the same floats.
#[inline(always)]
fn blend<const N: usize>([p00, p10, p01, p11]: [[f32; N]; 4], fx: f32, fy: f32) -> [f32; N] {
    let (w00, w10, w01, w11) = (
        (1.0 - fx) * (1.0 - fy),
        fx * (1.0 - fy),
        (1.0 - fx) * fy,
        fx * fy,
    );
    std::array::from_fn(|c| w00 * p00[c] + w10 * p10[c] + w01 * p01[c] + w11 * p11[c])
}

/// Rows per parallel task of the pyramid's per-frame passes.
const ROWS_PER_TASK: usize = 16;

/// An image pyramid with gradients (see the module docs for the layout and rules).
#[derive(Debug, Clone, PartialEq)]
pub struct Pyramid {
    levels: Vec<PyramidLevel>,
}

impl Pyramid {
    /// Builds the pyramid of a `camera.width × camera.height` image of `f32` intensities in
    /// 0–255 units, row-major.
    ///
    /// # Errors
    /// [`VoError::BadBuffer`] when the buffer does not match the camera's size,
    /// [`VoError::TooFewPyramidLevels`] for sizes that give fewer than [`MIN_PYRAMID_LEVELS`],
    /// [`VoError::NonFinite`] for a NaN or infinite pixel.
    pub fn from_f32(camera: &Pinhole, image: &[f32]) -> Result<Self> {
        check_size(camera, image.len())?;
        crate::image::check_finite("image", image)?;
        Self::build(camera, image.to_vec())
    }

    /// Rebuilds this pyramid in place from a new image of the same camera, reusing its buffers
    /// (the odometry builds one pyramid per frame: fresh 6 MB allocations at 640×480 would
    /// fault in every page again). The same values as [`Pyramid::from_f32`].
    ///
    /// # Errors
    /// As [`Pyramid::from_f32`]; the pyramid is left unspecified (but valid to refill) then.
    pub fn refill_f32(&mut self, camera: &Pinhole, image: &[f32]) -> Result<()> {
        if self.levels.first().is_none_or(|l| l.camera != *camera) {
            *self = Self::from_f32(camera, image)?;
            return Ok(());
        }
        check_size(camera, image.len())?;
        crate::image::check_finite("image", image)?;
        self.levels[0].plane.clear();
        self.levels[0].plane.extend_from_slice(image);
        for l in 0..self.levels.len() {
            let (done, rest) = self.levels.split_at_mut(l);
            let level = &mut rest[0];
            let (w, h) = (level.camera.width, level.camera.height);
            if let Some(finer) = done.last() {
                halve_into(
                    &finer.plane,
                    finer.camera.width,
                    finer.camera.height,
                    &mut level.plane,
                );
            }
            gradients_into(&level.plane, w, h, &mut level.data);
        }
        Ok(())
    }

    /// Builds the pyramid of an 8-bit image (intensities 0–255), row-major.
    ///
    /// # Errors
    /// As [`Pyramid::from_f32`] (an 8-bit image is always finite).
    pub fn from_u8(camera: &Pinhole, image: &[u8]) -> Result<Self> {
        check_size(camera, image.len())?;
        Self::build(camera, image.iter().map(|&v| f32::from(v)).collect())
    }

    fn build(camera: &Pinhole, level0: Vec<f32>) -> Result<Self> {
        let count = pyramid_level_count(camera.width, camera.height);
        if count < MIN_PYRAMID_LEVELS {
            return Err(VoError::TooFewPyramidLevels {
                width: camera.width,
                height: camera.height,
                levels: count,
                min: MIN_PYRAMID_LEVELS,
            });
        }
        let mut levels = Vec::with_capacity(count);
        let mut intensity = level0;
        for l in 0..count {
            let cam = camera.level(l)?;
            let data = with_gradients(&intensity, cam.width, cam.height);
            let next = if l + 1 < count {
                halve(&intensity, cam.width, cam.height)
            } else {
                Vec::new()
            };
            levels.push(PyramidLevel::new(
                cam,
                data,
                std::mem::replace(&mut intensity, next),
            ));
        }
        Ok(Self { levels })
    }

    /// Number of levels.
    #[must_use]
    pub fn num_levels(&self) -> usize {
        self.levels.len()
    }

    /// Level `l` (0 = full resolution), if it exists.
    #[must_use]
    pub fn level(&self, l: usize) -> Option<&PyramidLevel> {
        self.levels.get(l)
    }

    /// All levels, finest first.
    #[must_use]
    pub fn levels(&self) -> &[PyramidLevel] {
        &self.levels
    }

    /// Consumes the pyramid and returns its levels.
    #[must_use]
    pub fn into_levels(self) -> Vec<PyramidLevel> {
        self.levels
    }

    /// Drops every level's interleaved `(I, gx, gy, |∇I|²)` pixels and keeps the intensity
    /// planes, a fifth of the bytes (a 640×480 pyramid: 8.2 → 1.6 MB).
    ///
    /// Why: a window keyframe that is no longer the newest is read only by the bundle
    /// adjustment, through [`PyramidLevel::sample_compact`] (which reads the planes), and the
    /// epipolar search reads hosts' patches stored with the points; the interleaved pixels
    /// serve the tracker, the pixel selector and new points, all on the newest keyframe. Six
    /// compacted keyframes of a 640×480 window are 40 MB less resident memory.
    /// [`Pyramid::expanded`] gives the full pyramid back (the re-tracking of a lost frame
    /// against an older keyframe).
    pub fn compact(&mut self) {
        for level in &mut self.levels {
            level.data = Vec::new();
        }
    }

    /// [`Pyramid::compact`], keeping the dropped pixel buffers in `pool` for
    /// [`Pyramid::refill_f32_pooled`] (the odometry compacts one keyframe and refills one
    /// marginalised keyframe's pyramid per new keyframe: without a pool, 6.5 MB at 640×480
    /// allocated and faulted in again each time).
    pub fn compact_into(&mut self, pool: &mut Vec<Vec<[f32; 4]>>) {
        for level in &mut self.levels {
            if level.data.capacity() > 0 {
                pool.push(std::mem::take(&mut level.data));
            }
        }
    }

    /// [`Pyramid::refill_f32`], giving compacted levels a buffer from `pool` first (the
    /// smallest one large enough), so that refilling a compact pyramid does not allocate.
    ///
    /// # Errors
    /// As [`Pyramid::refill_f32`].
    pub fn refill_f32_pooled(
        &mut self,
        camera: &Pinhole,
        image: &[f32],
        pool: &mut Vec<Vec<[f32; 4]>>,
    ) -> Result<()> {
        for level in &mut self.levels {
            let need = level.camera.width * level.camera.height;
            if level.data.capacity() >= need {
                continue;
            }
            let best = pool
                .iter()
                .enumerate()
                .filter(|(_, b)| b.capacity() >= need)
                .min_by_key(|(_, b)| b.capacity())
                .map(|(i, _)| i);
            if let Some(i) = best {
                level.data = pool.swap_remove(i);
            }
        }
        self.refill_f32(camera, image)
    }

    /// Whether [`Pyramid::compact`] dropped the interleaved pixels.
    #[must_use]
    pub fn is_compact(&self) -> bool {
        self.levels.iter().any(PyramidLevel::is_compact)
    }

    /// A full copy of this pyramid, its interleaved pixels recomputed from the planes where
    /// they were dropped (the values [`Pyramid::from_f32`] gave, bit for bit).
    #[must_use]
    pub fn expanded(&self) -> Self {
        let mut out = self.clone();
        for level in &mut out.levels {
            if level.data.is_empty() {
                let (w, h) = (level.camera.width, level.camera.height);
                gradients_into(&level.plane, w, h, &mut level.data);
            }
        }
        out
    }

    /// The full-resolution camera.
    #[must_use]
    pub fn camera(&self) -> &Pinhole {
        // `build` never makes an empty pyramid.
        &self.levels[0].camera
    }
}

fn check_size(camera: &Pinhole, len: usize) -> Result<()> {
    if len == camera.width * camera.height {
        Ok(())
    } else {
        Err(VoError::BadBuffer {
            len,
            width: camera.width,
            height: camera.height,
        })
    }
}

/// The 2×2 box average of a `w × h` image (`w`, `h` even).
fn halve(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut out = Vec::new();
    halve_into(src, w, h, &mut out);
    out
}

/// [`halve`] into `out` (resized, every element written), bands of rows in parallel.
fn halve_into(src: &[f32], w: usize, h: usize, out: &mut Vec<f32>) {
    let (wh, hh) = (w / 2, h / 2);
    out.resize(wh * hh, 0.0);
    out.par_chunks_exact_mut(wh)
        .enumerate()
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(y, row)| {
            let top = &src[2 * y * w..(2 * y + 1) * w];
            let bottom = &src[(2 * y + 1) * w..(2 * y + 2) * w];
            for (x, o) in row.iter_mut().enumerate() {
                *o = 0.25 * (top[2 * x] + top[2 * x + 1] + bottom[2 * x] + bottom[2 * x + 1]);
            }
        });
}

/// Interleaves intensity, central-difference gradients and their squared norm.
fn with_gradients(img: &[f32], w: usize, h: usize) -> Vec<[f32; 4]> {
    let mut out = Vec::new();
    gradients_into(img, w, h, &mut out);
    out
}

/// `(I, ∂I/∂x, ∂I/∂y)` at pixel `(x, y)` of a `w × h` image: central differences, one-sided
/// and halved on the border. The one definition of the pyramid's gradients, for the stored
/// pixels and for the border samples of a compacted level.
#[inline(always)]
fn gradient_at(img: &[f32], w: usize, h: usize, x: usize, y: usize) -> [f32; 3] {
    let row = y * w;
    let gx = 0.5 * (img[row + (x + 1).min(w - 1)] - img[row + x.saturating_sub(1)]);
    let gy = 0.5 * (img[(y + 1).min(h - 1) * w + x] - img[y.saturating_sub(1) * w + x]);
    [img[row + x], gx, gy]
}

/// [`with_gradients`] into `out` (resized, every element written).
/// Every row on its own, bands of rows in parallel.
fn gradients_into(img: &[f32], w: usize, h: usize, out: &mut Vec<[f32; 4]>) {
    out.resize(w * h, [0.0; 4]);
    if w == 0 {
        return;
    }
    out.par_chunks_exact_mut(w)
        .enumerate()
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(y, out_row)| gradient_row(img, w, h, y, out_row));
}

/// Row `y` of [`gradients_into`].
fn gradient_row(img: &[f32], w: usize, h: usize, y: usize, out_row: &mut [[f32; 4]]) {
    let row = &img[y * w..(y + 1) * w];
    let up = &img[y.saturating_sub(1) * w..(y.saturating_sub(1) + 1) * w];
    let yd = (y + 1).min(h - 1);
    let down = &img[yd * w..(yd + 1) * w];
    let pixel = |x: usize| {
        let [i, gx, gy] = gradient_at(img, w, h, x, y);
        [i, gx, gy, gx * gx + gy * gy]
    };
    if w < 3 {
        for (x, o) in out_row.iter_mut().enumerate() {
            *o = pixel(x);
        }
        return;
    }
    out_row[0] = pixel(0);
    out_row[w - 1] = pixel(w - 1);
    // The interior without index clamping or bounds checks, so it vectorises: the same
    // operations per pixel as `pixel`.
    let interior = out_row[1..w - 1]
        .iter_mut()
        .zip(row.windows(3))
        .zip(up[1..].iter().zip(&down[1..]));
    for ((o, r), (&u, &d)) in interior {
        let gx = 0.5 * (r[2] - r[0]);
        let gy = 0.5 * (d - u);
        *o = [r[1], gx, gy, gx * gx + gy * gy];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_compacted_pyramid_samples_as_the_full_one_and_expands_to_it() {
        let cam = camera(160, 120);
        let img: Vec<f32> = (0..160 * 120)
            .map(|i| ((i * 7919 % 251) as f32) * 0.9 + ((i / 160) as f32).sin() * 20.0)
            .collect();
        let full = Pyramid::from_f32(&cam, &img).unwrap();
        let mut small = full.clone();
        small.compact();
        assert!(small.is_compact() && !full.is_compact());
        for (a, b) in full.levels().iter().zip(small.levels()) {
            let (w, h) = (a.width() as f32, a.height() as f32);
            let mut checked = 0;
            for yi in 0..(4.0 * h) as usize {
                for xi in 0..(4.0 * w) as usize {
                    let (x, y) = (xi as f32 * 0.25 + 0.013, yi as f32 * 0.25 + 0.007);
                    let expected = a.sample(x, y, 0.0);
                    assert_eq!(b.sample_compact(x, y, 0.0), expected, "({x}, {y})");
                    assert_eq!(a.sample_compact(x, y, 0.0), expected, "({x}, {y})");
                    checked += usize::from(expected.is_some());
                }
            }
            assert!(checked > 0);
        }
        assert_eq!(small.expanded(), full);
    }

    #[test]
    fn a_compacted_pyramid_refilled_from_the_pool_equals_a_new_one_without_allocating_levels() {
        let cam = camera(160, 120);
        let image = |seed: usize| -> Vec<f32> {
            (0..160 * 120)
                .map(|i| ((i * 7919 + seed) % 251) as f32 * 0.9 + ((i / 160) as f32).sin() * 20.0)
                .collect()
        };
        let (first, second) = (image(1), image(77));
        // One keyframe compacted into the pool, another (compact, marginalised) refilled.
        let mut pool = Vec::new();
        let mut older = Pyramid::from_f32(&cam, &first).unwrap();
        older.compact_into(&mut pool);
        assert!(older.is_compact());
        assert_eq!(pool.len(), older.num_levels());
        let pooled: Vec<*const [f32; 4]> = pool.iter().map(|b| b.as_ptr()).collect();
        let mut spare = Pyramid::from_f32(&cam, &first).unwrap();
        spare.compact();
        spare.refill_f32_pooled(&cam, &second, &mut pool).unwrap();
        assert_eq!(spare, Pyramid::from_f32(&cam, &second).unwrap());
        assert!(pool.is_empty(), "every level took a pooled buffer");
        // The levels' pixels are the pooled buffers themselves (no new allocation).
        for level in spare.levels() {
            assert!(pooled.contains(&level.pixels().as_ptr()));
        }
        // An empty pool still refills (allocating).
        older.refill_f32_pooled(&cam, &first, &mut pool).unwrap();
        assert_eq!(older, Pyramid::from_f32(&cam, &first).unwrap());
    }

    fn camera(w: usize, h: usize) -> Pinhole {
        Pinhole::new(
            500.0,
            500.0,
            w as f64 / 2.0 - 0.5,
            h as f64 / 2.0 - 0.5,
            w,
            h,
        )
        .unwrap()
    }

    #[test]
    fn level_count_follows_dso_with_the_lower_floor() {
        assert_eq!(pyramid_level_count(640, 480), 5); // ... 80×60 → 40×30 (DSO: 4)
        assert_eq!(pyramid_level_count(320, 240), 4); // ... 80×60 → 40×30 (DSO: 3)
        assert_eq!(pyramid_level_count(704, 528), 5); // ... 88×66 → 44×33, odd: stop
        assert_eq!(pyramid_level_count(192, 144), 3); // 48×36 has fewer than 2400 pixels
        assert_eq!(pyramid_level_count(1280, 1024), 6);
        assert_eq!(pyramid_level_count(424, 320), 4);
        assert_eq!(pyramid_level_count(641, 480), 1);
        assert_eq!(pyramid_level_count(100, 50), 2);
    }

    #[test]
    fn compact_and_intensity_samples_equal_the_interleaved_ones_bit_for_bit() {
        let (w, h) = (320, 240);
        let img: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                100.0 + 50.0 * (0.37 * x).sin() * (0.23 * y).cos() + 0.01 * (x * y)
            })
            .collect();
        let pyr = Pyramid::from_f32(&camera(w, h), &img).unwrap();
        let mut checked = 0;
        for level in pyr.levels() {
            let (lw, lh) = (level.width() as f32, level.height() as f32);
            // Coordinates on a fine grid across the whole level, borders and outside included.
            for j in -4..(lh as i32 * 3 / 2 + 4) {
                for i in -4..(lw as i32 * 3 / 2 + 4) {
                    let (x, y) = (i as f32 * 0.69 - 0.3, j as f32 * 0.67 - 0.3);
                    for margin in [0.0, 1.0, 2.5] {
                        let full = level.sample(x, y, margin);
                        let compact = level.sample_compact(x, y, margin);
                        let bits = |s: Option<[f32; 3]>| s.map(|v| v.map(f32::to_bits));
                        assert_eq!(bits(full), bits(compact), "({x}, {y}) margin {margin}");
                        let intensity = level.sample_intensity(x, y, margin);
                        assert_eq!(full.map(|v| v[0].to_bits()), intensity.map(f32::to_bits));
                        checked += usize::from(full.is_some());
                    }
                }
            }
        }
        assert!(checked > 10_000);
    }

    #[test]
    fn a_refilled_pyramid_equals_a_new_one() {
        let (w, h) = (320, 240);
        let image = |phase: f32| -> Vec<f32> {
            (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f32, (i / w) as f32);
                    120.0 + 60.0 * (0.11 * x + phase).sin() * (0.07 * y - phase).cos()
                })
                .collect()
        };
        let cam = camera(w, h);
        let mut pyr = Pyramid::from_f32(&cam, &image(0.0)).unwrap();
        pyr.refill_f32(&cam, &image(1.3)).unwrap();
        assert!(pyr == Pyramid::from_f32(&cam, &image(1.3)).unwrap());
        // Bad input is an error and leaves a pyramid that refills correctly afterwards.
        let mut bad = image(2.0);
        bad[77] = f32::NAN;
        assert!(pyr.refill_f32(&cam, &bad).is_err());
        assert!(pyr.refill_f32(&cam, &bad[..100]).is_err());
        pyr.refill_f32(&cam, &image(2.0)).unwrap();
        assert!(pyr == Pyramid::from_f32(&cam, &image(2.0)).unwrap());
        // Another camera: rebuilt for it.
        let small = camera(160, 120 * 2);
        let img: Vec<f32> = (0..160 * 240).map(|i| (i % 251) as f32).collect();
        pyr.refill_f32(&small, &img).unwrap();
        assert!(pyr == Pyramid::from_f32(&small, &img).unwrap());
    }

    /// The gradients written plainly: clamped neighbours, halved one-sided at the border.
    fn gradients_reference(img: &[f32], w: usize, h: usize) -> Vec<[f32; 4]> {
        let at = |x: usize, y: usize| img[y * w + x];
        let mut out = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let gx = 0.5 * (at((x + 1).min(w - 1), y) - at(x.saturating_sub(1), y));
                let gy = 0.5 * (at(x, (y + 1).min(h - 1)) - at(x, y.saturating_sub(1)));
                out.push([at(x, y), gx, gy, gx * gx + gy * gy]);
            }
        }
        out
    }

    #[test]
    fn gradients_equal_the_plain_reference_bit_for_bit() {
        for (w, h) in [(1, 1), (2, 5), (3, 3), (17, 9), (64, 48)] {
            let img: Vec<f32> = (0..w * h)
                .map(|i| ((i * 7919) % 257) as f32 * 0.37 - 11.0)
                .collect();
            let mut fast = Vec::new();
            gradients_into(&img, w, h, &mut fast);
            let bits = |v: &[[f32; 4]]| -> Vec<[u32; 4]> {
                v.iter().map(|p| p.map(f32::to_bits)).collect()
            };
            assert_eq!(
                bits(&fast),
                bits(&gradients_reference(&img, w, h)),
                "{w}x{h}"
            );
        }
    }

    #[test]
    fn pyramid_of_a_ramp() {
        let (w, h) = (640, 480);
        let img: Vec<f32> = (0..w * h)
            .map(|i| (i % w) as f32 * 0.25 + (i / w) as f32 * 0.1)
            .collect();
        let p = Pyramid::from_f32(&camera(w, h), &img).unwrap();
        assert_eq!(p.num_levels(), 5);
        let l2 = p.level(2).unwrap();
        assert_eq!((l2.width(), l2.height()), (160, 120));
        let px = l2.pixels()[10 * 160 + 10];
        // A ramp stays a ramp; its slope per pixel doubles per level.
        assert!((px[GRAD_X] - 1.0).abs() < 1e-4, "{px:?}");
        assert!((px[GRAD_Y] - 0.4).abs() < 1e-4, "{px:?}");
        assert!((px[GRAD_SQUARED] - 1.16).abs() < 1e-3);
        // Level-2 pixel (10, 10) averages level-0 pixels 40..44: mean x = 41.5.
        assert!((px[INTENSITY] - (41.5 * 0.25 + 41.5 * 0.1)).abs() < 1e-3);
        assert_eq!(l2.camera().cx, (319.5 + 0.5) / 4.0 - 0.5);
        let s = l2.sample(10.5, 10.25, 1.0).unwrap();
        assert!((s[0] - (px[0] + 0.5 * 1.0 + 0.25 * 0.4)).abs() < 1e-3);
        assert!(l2.sample(158.5, 10.0, 1.0).is_none());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let small = camera(100, 50);
        assert!(matches!(
            Pyramid::from_u8(&small, &vec![0; 5000]),
            Err(VoError::TooFewPyramidLevels { levels: 2, .. })
        ));
        assert!(matches!(
            Pyramid::from_u8(&camera(640, 480), &[0; 10]),
            Err(VoError::BadBuffer { .. })
        ));
        let mut img = vec![1.0f32; 640 * 480];
        img[77] = f32::NAN;
        assert!(matches!(
            Pyramid::from_f32(&camera(640, 480), &img),
            Err(VoError::NonFinite { index: 77, .. })
        ));
    }
}
