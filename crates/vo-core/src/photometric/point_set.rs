//! Reference points of one pyramid level in structure-of-arrays form, generic over the
//! reference intensities each residual model keeps, so the warp loops read contiguous slices.

/// Reference points of one pyramid level, structure-of-arrays: pixel, inverse depth and the
/// reference intensity `C` each residual model keeps (one intensity per point in the coarse
/// tracker's [`crate::coarse::CoarsePoints`], today's only instance).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointSet<C> {
    pub(crate) u: Vec<f32>,
    pub(crate) v: Vec<f32>,
    pub(crate) inverse_depth: Vec<f32>,
    pub(crate) colors: Vec<C>,
}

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

    /// Removes every point, keeping the buffers.
    pub(crate) fn clear(&mut self) {
        self.u.clear();
        self.v.clear();
        self.inverse_depth.clear();
        self.colors.clear();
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
