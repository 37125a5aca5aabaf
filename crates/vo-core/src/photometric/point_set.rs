//! Reference points of one pyramid level in structure-of-arrays form, generic over the
//! reference intensities each residual model keeps, so the warp loops read contiguous slices.

use crate::pyramid::PyramidLevel;

use super::pattern::{PATTERN, PATTERN_SIZE};

/// Reference points of one pyramid level, structure-of-arrays: pixel, inverse depth and the
/// reference intensity `C` each residual model keeps (the 8-pixel pattern here, one pixel in
/// the coarse tracker's [`crate::coarse::CoarsePoints`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointSet<C> {
    pub(crate) u: Vec<f32>,
    pub(crate) v: Vec<f32>,
    pub(crate) inverse_depth: Vec<f32>,
    pub(crate) colors: Vec<C>,
}

/// Points with their 8-pixel pattern intensities (the windowed optimisation's model).
pub type ReferencePoints = PointSet<[f32; PATTERN_SIZE]>;

impl<C> PointSet<C> {
    /// An empty set with room for `n` points.
    #[must_use]
    pub fn with_capacity(n: usize) -> Self {
        Self {
            u: Vec::with_capacity(n),
            v: Vec::with_capacity(n),
            inverse_depth: Vec::with_capacity(n),
            colors: Vec::with_capacity(n),
        }
    }

    /// Appends one point.
    pub(crate) fn push(&mut self, u: f32, v: f32, inverse_depth: f32, colors: C) {
        self.u.push(u);
        self.v.push(v);
        self.inverse_depth.push(inverse_depth);
        self.colors.push(colors);
    }

    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// Whether there are no points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }

    /// Pixel `(u, v)` and inverse depth of point `i`.
    #[must_use]
    pub fn point(&self, i: usize) -> Option<(f32, f32, f32)> {
        Some((
            *self.u.get(i)?,
            *self.v.get(i)?,
            *self.inverse_depth.get(i)?,
        ))
    }

    /// Mean inverse depth (0 for an empty set).
    #[must_use]
    pub fn mean_inverse_depth(&self) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        #[allow(clippy::cast_precision_loss)]
        let n = self.len() as f64;
        self.inverse_depth
            .iter()
            .map(|&d| f64::from(d))
            .sum::<f64>()
            / n
    }
}

impl ReferencePoints {
    /// Adds the point at pixel `(u, v)` of `reference` with `inverse_depth`, reading its pattern
    /// intensities; returns `false` (and adds nothing) when the pattern leaves the image.
    pub fn push_from(
        &mut self,
        reference: &PyramidLevel,
        u: f32,
        v: f32,
        inverse_depth: f32,
    ) -> bool {
        let mut colors = [0.0; PATTERN_SIZE];
        for (c, o) in colors.iter_mut().zip(PATTERN) {
            match reference.sample(u + o[0], v + o[1], 0.0) {
                Some(s) => *c = s[0],
                None => return false,
            }
        }
        self.push(u, v, inverse_depth, colors);
        true
    }
}
