//! The error enum of `vo-core`. Library code never panics on bad input; it returns one of these.

use thiserror::Error;

/// Everything that can go wrong inside the engine, with the values that explain it.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum VoError {
    /// A camera parameter is out of its valid range (non-finite, non-positive focal length, ...).
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    /// An image buffer does not have the size its header or the camera promises.
    #[error(
        "image size mismatch: expected {expected_width}x{expected_height}, got {width}x{height}"
    )]
    SizeMismatch {
        /// Width the caller expected.
        expected_width: usize,
        /// Height the caller expected.
        expected_height: usize,
        /// Width that was given.
        width: usize,
        /// Height that was given.
        height: usize,
    },
    /// A buffer's length is not `width * height`.
    #[error("buffer of {len} values cannot hold a {width}x{height} image")]
    BadBuffer {
        /// Number of values in the buffer.
        len: usize,
        /// Declared width.
        width: usize,
        /// Declared height.
        height: usize,
    },
    /// An image size is empty or over the limits of [`crate::limits`] (checked before any
    /// buffer is allocated).
    #[error(
        "image size {width}x{height} is empty or over the limit ({max_side} a side, \
         {max_pixels} pixels)",
        max_side = crate::limits::MAX_IMAGE_SIDE,
        max_pixels = crate::limits::MAX_IMAGE_PIXELS
    )]
    ImageTooLarge {
        /// Requested width.
        width: usize,
        /// Requested height.
        height: usize,
    },
    /// An argument is outside its documented range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// An iterative inversion (undistortion) did not converge.
    #[error("no convergence: {0}")]
    NoConvergence(String),
    /// The image is too small (or not divisible by 2 often enough) for the pyramid the tracker
    /// needs.
    #[error(
        "a {width}x{height} image gives {levels} pyramid levels, need at least {min} \
         (width and height divisible by 4 and more than 20000 pixels, e.g. 640x480)"
    )]
    TooFewPyramidLevels {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Levels the size allows.
        levels: usize,
        /// Levels required.
        min: usize,
    },
    /// An input value is NaN or infinite (or, for depths, not positive).
    #[error("{what}[{index}] = {value}: expected a finite value (positive for depths)")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index of the first bad value.
        index: usize,
        /// The value found.
        value: f64,
    },
    /// The image has too little texture to select or track points (a blank image).
    #[error("not enough texture: {found} pixels above the gradient threshold, need {needed}")]
    NotEnoughTexture {
        /// Pixels (or points) found.
        found: usize,
        /// Pixels (or points) needed.
        needed: usize,
    },
    /// Too few reference points project into the target image to track.
    #[error("too few points: {valid} of {total} points usable, need {needed}")]
    TooFewPoints {
        /// Points that were usable.
        valid: usize,
        /// Points given.
        total: usize,
        /// Points needed.
        needed: usize,
    },
}

/// Result alias used throughout the crate.
pub type Result<T> = std::result::Result<T, VoError>;

const _: () = assert!(std::mem::size_of::<VoError>() <= 64);
