//! Frame-to-keyframe direct alignment (DSO's coarse tracker): Levenberg–Marquardt over
//! SE(3) + affine brightness, coarse to fine, with motion hypotheses and early abort.
//!
//! # Maths and conventions
//! - Unknowns `x = [ρ; ω; a; b]`: a left perturbation `target_from_reference ← exp([ρ; ω]) ·
//!   target_from_reference` (tangent order of [`crate::geometry`]) and the brightness transfer
//!   `I_target ≈ a_rel I_reference + b` with `a_rel = e^a · exposure_ratio`.
//! - Residuals, weights and Jacobians are those of [`crate::coarse`]: one pixel per point at
//!   every level (DSO's coarse tracker), with the weights of [`crate::photometric`].
//! - The pieces, one per file: what a call returns and takes ([`result`]: [`TrackingResult`],
//!   [`TrackingQuality`], [`FlowIndicators`], [`TrackingPrior`]); the keyframe side, its
//!   points per pyramid level ([`mod@reference`]: [`TrackingReference`]); the initial poses to try
//!   ([`hypotheses`]: [`motion_hypotheses`]); and the Levenberg–Marquardt loop over them
//!   ([`lm`]: [`Tracker`], [`TrackerScratch`]); and whether a result may be used at all
//!   ([`loss`]: [`loss_reason`]).

pub mod hypotheses;
pub mod lm;
pub mod loss;
pub mod reference;
pub mod result;

pub use hypotheses::{
    gap_hypotheses, motion_hypotheses, GAP_SCALES, MOTION_HYPOTHESES, ROTATION_PERTURBATION,
};
pub use lm::{Tracker, TrackerScratch};
pub use loss::{loss_reason, LossReason, LossTest};
pub use reference::{ReferenceScratch, TrackingReference};
pub use result::{
    FlowIndicators, PerLevel, TrackingPrior, TrackingQuality, TrackingResult, KF_AFFINE_WEIGHT,
    KF_SHIFT_WEIGHT_RT, KF_SHIFT_WEIGHT_T,
};

/// Fewest reference points a tracking call accepts.
pub const MIN_TRACK_POINTS: usize = 10;
