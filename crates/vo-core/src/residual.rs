//! The old home of the photometric model, kept as re-exports so that existing `use` paths
//! keep compiling: the shared pieces now live in [`crate::photometric`] and the windowed
//! optimisation's per-(point, target) linearisation in [`crate::window::linearize`].

pub use crate::photometric::{
    gradient_weight, huber_weight, AffineBrightness, Energy, Matrix8, PointSet, ResidualParams,
    Vector8, WarpModel, PATTERN, PATTERN_CENTRE, PATTERN_RADIUS, PATTERN_SIZE, SAMPLE_MARGIN,
};
