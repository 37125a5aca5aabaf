//! A plain owned image: row-major, contiguous, one channel.
//!
//! Kept deliberately simple so that numpy buffers map onto it without copies at the boundary
//! and hot loops autovectorise over rows.

use rayon::prelude::*;

use crate::error::{Result, VoError};

/// Checks that every value of `data` is finite; the error names `what` and the first bad
/// index.
///
/// Every frame passes through this, so it tests blocks of 256 values branch-free (the compiler
/// vectorises the block's fold; an early-exit `position` does not vectorise and cost a third
/// of the fast preset's frame reduction), spans of blocks in parallel, and searches for the
/// index only on failure.
///
/// # Errors
/// [`VoError::NonFinite`] at the first NaN or infinity.
pub fn check_finite(what: &'static str, data: &[f32]) -> Result<()> {
    /// Values per parallel task (a 640×480 frame is 19).
    const SPAN: usize = 16 * 1024;
    let all_finite = data.par_chunks(SPAN).all(|span| {
        span.chunks(256)
            .all(|block| block.iter().fold(true, |ok, v| ok & v.is_finite()))
    });
    if all_finite {
        return Ok(());
    }
    let index = data.iter().position(|v| !v.is_finite()).unwrap_or(0);
    Err(VoError::NonFinite {
        what,
        index,
        value: f64::from(data[index]),
    })
}

/// A one-channel image stored row-major in a contiguous `Vec`.
#[derive(Debug, Clone, PartialEq)]
pub struct Image<T> {
    width: usize,
    height: usize,
    data: Vec<T>,
}

impl<T: Copy> Image<T> {
    /// Wraps `data` (row-major, `width * height` values) as an image.
    ///
    /// # Errors
    /// [`VoError::BadBuffer`] when the length does not match.
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Result<Self> {
        if width.checked_mul(height) != Some(data.len()) || width == 0 || height == 0 {
            return Err(VoError::BadBuffer {
                len: data.len(),
                width,
                height,
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// An image filled with `value`.
    #[must_use]
    pub fn filled(width: usize, height: usize, value: T) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixels, row-major.
    #[must_use]
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// The pixels, row-major, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Consumes the image and returns its buffer.
    #[must_use]
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// The pixel at column `x`, row `y`, or `None` outside the image.
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> Option<T> {
        if x < self.width && y < self.height {
            self.data.get(y * self.width + x).copied()
        } else {
            None
        }
    }
}

/// Bilinear sample of a row-major `f32` image at `(x, y)` in the pixel-centre convention.
///
/// Returns `None` when the 2×2 neighbourhood leaves the image, so callers decide how to treat
/// pixels outside (DSO writes 0 there).
#[must_use]
#[inline]
pub fn sample_bilinear(data: &[f32], width: usize, height: usize, x: f32, y: f32) -> Option<f32> {
    if !(x >= 0.0 && y >= 0.0) || width == 0 || height == 0 {
        return None;
    }
    // Past the last pixel centre (or infinite): outside. Checked before the cast, which
    // saturates at usize::MAX and would overflow `ix + 1` (found by fuzz/camera_rectify).
    #[allow(clippy::cast_precision_loss)]
    if x > (width - 1) as f32 || y > (height - 1) as f32 {
        return None;
    }
    // Truncation is the floor here since both coordinates are non-negative.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let (ix, iy) = (x as usize, y as usize);
    if ix + 1 >= width || iy + 1 >= height {
        // Allow sampling exactly on the last row / column.
        #[allow(clippy::cast_precision_loss)]
        let on_last = (ix + 1 == width && x == (width - 1) as f32)
            || (iy + 1 == height && y == (height - 1) as f32);
        if !on_last || ix >= width || iy >= height {
            return None;
        }
        let ix1 = (ix + 1).min(width - 1);
        let iy1 = (iy + 1).min(height - 1);
        return Some(bilinear_at(data, width, ix, iy, ix1, iy1, x, y));
    }
    Some(bilinear_at(data, width, ix, iy, ix + 1, iy + 1, x, y))
}

#[inline]
#[allow(clippy::too_many_arguments, clippy::cast_precision_loss)]
fn bilinear_at(
    data: &[f32],
    width: usize,
    ix: usize,
    iy: usize,
    ix1: usize,
    iy1: usize,
    x: f32,
    y: f32,
) -> f32 {
    let fx = x - ix as f32;
    let fy = y - iy as f32;
    let p00 = data[iy * width + ix];
    let p10 = data[iy * width + ix1];
    let p01 = data[iy1 * width + ix];
    let p11 = data[iy1 * width + ix1];
    let top = p00 + fx * (p10 - p00);
    let bottom = p01 + fx * (p11 - p01);
    top + fy * (bottom - top)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_finite_names_the_first_bad_value() {
        let mut v = vec![1.0f32; 1000];
        assert!(check_finite("x", &v).is_ok());
        assert!(check_finite("x", &[]).is_ok());
        v[700] = f32::INFINITY;
        v[900] = f32::NAN;
        assert!(matches!(
            check_finite("x", &v),
            Err(VoError::NonFinite {
                what: "x",
                index: 700,
                ..
            })
        ));
        v[3] = f32::NEG_INFINITY;
        assert!(matches!(
            check_finite("x", &v),
            Err(VoError::NonFinite { index: 3, .. })
        ));
    }

    #[test]
    fn bilinear_is_exact_on_planes() {
        let (w, h) = (5, 4);
        let data: Vec<f32> = (0..w * h)
            .map(|i| (i % w) as f32 * 2.0 + (i / w) as f32 * 3.0)
            .collect();
        let v = sample_bilinear(&data, w, h, 1.25, 2.5).unwrap();
        assert!((v - (2.5 + 7.5)).abs() < 1e-5);
        assert_eq!(sample_bilinear(&data, w, h, 4.0, 3.0), Some(17.0));
        assert_eq!(sample_bilinear(&data, w, h, 4.01, 1.0), None);
        assert_eq!(sample_bilinear(&data, w, h, -0.01, 1.0), None);
        assert_eq!(sample_bilinear(&data, w, h, f32::NAN, 1.0), None);
        // Found by fuzz/camera_rectify: huge or infinite remap coordinates overflowed `ix + 1`.
        assert_eq!(sample_bilinear(&data, w, h, f32::INFINITY, 1.0), None);
        assert_eq!(sample_bilinear(&data, w, h, 1.0, 1e30), None);
        assert_eq!(sample_bilinear(&data, 0, 0, 0.0, 0.0), None);
    }

    #[test]
    fn from_vec_checks_length() {
        assert!(Image::from_vec(3, 2, vec![0u8; 5]).is_err());
        assert!(Image::from_vec(usize::MAX, 2, vec![0u8; 6]).is_err());
        assert!(Image::from_vec(3, 2, vec![0u8; 6]).is_ok());
    }
}
