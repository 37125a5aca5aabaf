//! `vo-core`: the pure-Rust engine of srvo.
//!
//! This crate knows nothing of Python, files or the command line. It holds the camera models
//! shared by rectification and odometry ([`camera`]), geometric rectification to a pinhole
//! output ([`rectify`]), a plain row-major image type ([`image`]) and the typed error enum
//! ([`error`]), and the tracking front end: SE(3) helpers ([`geometry`]), image pyramids
//! ([`pyramid`]), pixel selection ([`select`]), the photometric model shared by tracking and
//! the window (warp, pattern, robust cost, affine brightness: [`photometric`]), the coarse
//! tracker's one-pixel residual kernels ([`coarse`]), the coarse tracker ([`track`]) and their
//! configuration ([`config`]).
//!
//! Pixel convention (DSO's): the centre of pixel `(0, 0)` is at `(0.0, 0.0)`; the image covers
//! `[-0.5, w - 0.5] × [-0.5, h - 0.5]`.
#![deny(missing_docs)]

pub mod backlog;
pub mod camera;
pub mod coarse;
pub mod config;
pub mod depth;
pub mod error;
pub mod frame;
pub mod geometry;
pub mod image;
pub mod impulse;
pub mod init;
pub mod keyframe;
pub mod limits;
pub mod odometry_config;
pub mod photometric;
pub mod points;
pub mod prefetch;
pub mod pyramid;
pub mod rectify;
pub mod resample;
pub mod select;
pub mod system;
pub mod track;
pub mod window;

pub use camera::{CameraModel, Distortion, Pinhole};
pub use config::{SelectionConfig, TrackerConfig};
pub use error::VoError;
pub use frame::FrameStatus;
pub use image::Image;
pub use odometry_config::OdometryConfig;
pub use photometric::AffineBrightness;
pub use pyramid::{Pyramid, PyramidLevel};
pub use rectify::Rectifier;
pub use select::{select_pixels, PixelSelector, SelectedPixel};
pub use system::{FrameResult, KeyframePose, System, TrajectoryPose};
pub use track::{
    motion_hypotheses, FlowIndicators, LossReason, PerLevel, Tracker, TrackerScratch,
    TrackingPrior, TrackingQuality, TrackingReference, TrackingResult,
};
