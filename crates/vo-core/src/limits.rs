//! The largest image the engine accepts, checked before any buffer is made.
//!
//! Every size that comes from input (a camera, a `camera.txt`, an image header) passes
//! [`check_image_size`] before anything is allocated for it, so an absurd size is an
//! [`VoError::ImageTooLarge`] instead of an abort (`memory allocation of … failed`) or an
//! overflow. The Python package uses the same numbers (`srvo.limits`).
//!
//! # Example
//! ```
//! use vo_core::limits::{check_image_size, MAX_IMAGE_SIDE};
//! assert_eq!(check_image_size(640, 480), Ok(307_200));
//! assert!(check_image_size(MAX_IMAGE_SIDE + 1, 1).is_err());
//! assert!(check_image_size(1 << 62, 1 << 62).is_err());
//! ```

use crate::error::{Result, VoError};

/// Largest width or height, pixels (8K video is 7680 × 4320).
pub const MAX_IMAGE_SIDE: usize = 16_384;

/// Largest `width × height` (64 Mpx: 256 MiB per `f32` plane).
pub const MAX_IMAGE_PIXELS: usize = 1 << 26;

/// Checks `width × height` against [`MAX_IMAGE_SIDE`] and [`MAX_IMAGE_PIXELS`]; returns the
/// number of pixels.
///
/// # Errors
/// [`VoError::ImageTooLarge`] for an empty image or one over either limit.
pub fn check_image_size(width: usize, height: usize) -> Result<usize> {
    let too_large = || VoError::ImageTooLarge { width, height };
    if width == 0 || height == 0 || width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(too_large());
    }
    match width.checked_mul(height) {
        Some(pixels) if pixels <= MAX_IMAGE_PIXELS => Ok(pixels),
        _ => Err(too_large()),
    }
}

/// `len × per_pixel` for a buffer, or [`VoError::ImageTooLarge`] on overflow.
///
/// # Errors
/// [`VoError::ImageTooLarge`] when the product overflows `usize`.
pub fn checked_len(width: usize, height: usize, per_pixel: usize) -> Result<usize> {
    width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(per_pixel))
        .ok_or(VoError::ImageTooLarge { width, height })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn limits_are_inclusive() {
        assert_eq!(
            check_image_size(MAX_IMAGE_SIDE, MAX_IMAGE_PIXELS / MAX_IMAGE_SIDE),
            Ok(MAX_IMAGE_PIXELS)
        );
        assert!(check_image_size(MAX_IMAGE_SIDE, MAX_IMAGE_PIXELS / MAX_IMAGE_SIDE + 1).is_err());
        assert!(check_image_size(0, 10).is_err());
        assert!(check_image_size(100_000, 100_000).is_err());
    }

    proptest! {
        #[test]
        fn never_overflows_and_agrees_with_u128(w in any::<usize>(), h in any::<usize>()) {
            let exact = u128::try_from(w).unwrap() * u128::try_from(h).unwrap();
            let ok = w >= 1 && h >= 1 && w <= MAX_IMAGE_SIDE && h <= MAX_IMAGE_SIDE
                && exact <= MAX_IMAGE_PIXELS as u128;
            match check_image_size(w, h) {
                Ok(n) => { prop_assert!(ok); prop_assert_eq!(n as u128, exact); }
                Err(VoError::ImageTooLarge { width, height }) => {
                    prop_assert!(!ok); prop_assert_eq!((width, height), (w, h));
                }
                Err(e) => prop_assert!(false, "unexpected error {e}"),
            }
        }

        #[test]
        fn checked_len_matches_u128(w in any::<usize>(), h in any::<usize>(), k in 0usize..16) {
            let pixels = u128::try_from(w).unwrap() * u128::try_from(h).unwrap();
            let exact = pixels.saturating_mul(k as u128);
            match checked_len(w, h, k) {
                Ok(n) => prop_assert_eq!(n as u128, exact),
                // Either product overflowing usize is an error (even when k = 0).
                Err(_) => prop_assert!(pixels > usize::MAX as u128 || exact > usize::MAX as u128),
            }
        }
    }
}
