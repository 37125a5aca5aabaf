//! The error enum of `vo-core`. Library code never panics on bad input; it returns one of these.

use thiserror::Error;

/// Everything that can go wrong inside the engine, with the values that explain it.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum VoError {
    /// A camera parameter is out of its valid range (non-finite, non-positive focal length, ...).
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    /// An image buffer does not have the size its header or the camera promises.
    #[error("image size mismatch: expected {expected_width}x{expected_height}, got {width}x{height}")]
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
    /// An argument is outside its documented range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// An iterative inversion (undistortion) did not converge.
    #[error("no convergence: {0}")]
    NoConvergence(String),
}

/// Result alias used throughout the crate.
pub type Result<T> = std::result::Result<T, VoError>;

const _: () = assert!(std::mem::size_of::<VoError>() <= 64);
