//! The photometric model shared by the coarse tracker ([`crate::coarse`], [`crate::track`])
//! and the windowed optimisation ([`crate::window`]): one place for each piece both sides
//! evaluate, so that they cannot drift apart.
//!
//! # Model
//! A point hosted at pixel `p` of a reference (host) frame with inverse depth `ρ` warps into a
//! target frame as `p' = π(K R K⁻¹ (p, 1) + K t ρ)` ([`WarpModel`]), and its residual is
//!
//! `r = I_t(p') − (a_rel · I_r(p) + b)`,  `a_rel = e^a · t_target / t_reference`
//!
//! ([`AffineBrightness`]). The coarse tracker evaluates it at one pixel per point, the window
//! at the 8 offsets of DSO's pattern ([`PATTERN`]). Both weigh it with the same robust cost
//! ([`huber_weight`], [`gradient_weight`], [`ResidualParams`]) and sum the same [`Energy`].
//!
//! # Unknowns
//! One frame pair's linearisation has 8 unknowns `x = [ρ; ω; a; b]`: the pose tangent in the
//! order of [`crate::geometry`] (a left perturbation of `target_from_reference`) and the
//! affine brightness; [`Vector8`] and [`Matrix8`] hold its gradient and normal matrix.

pub mod affine;
pub mod pattern;
pub mod point_set;
pub mod robust;
pub mod warp;

use nalgebra::{SMatrix, SVector};

pub use affine::AffineBrightness;
pub use pattern::{PATTERN, PATTERN_CENTRE, PATTERN_SIZE};
pub use point_set::PointSet;
pub use robust::{gradient_weight, huber_weight, Energy, ResidualParams};
pub use warp::{WarpModel, SAMPLE_MARGIN};

/// The 8 unknowns of one linearisation: `[ρ (3); ω (3); a; b]`.
pub type Vector8 = SVector<f64, 8>;
/// The 8×8 normal matrix.
pub type Matrix8 = SMatrix<f64, 8, 8>;
