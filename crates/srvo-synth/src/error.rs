//! Errors of the renderer.

use thiserror::Error;

/// What can go wrong building a scene or rendering it.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SynthError {
    /// A texture buffer is empty, mis-sized or holds non-finite values.
    #[error("invalid texture {index}: {reason}")]
    InvalidTexture {
        /// Index of the texture in the scene.
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A box is malformed (non-positive extent, unknown texture, non-finite pose).
    #[error("invalid box {index}: {reason}")]
    InvalidBox {
        /// Index of the box in the scene.
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// The camera could not produce rays.
    #[error(transparent)]
    Camera(#[from] vo_core::VoError),
    /// An output buffer has the wrong size.
    #[error("output buffer holds {len} values, the camera needs {expected}")]
    BadOutput {
        /// Values given.
        len: usize,
        /// Values needed.
        expected: usize,
    },
}

/// Result alias of the renderer.
pub type Result<T> = std::result::Result<T, SynthError>;
