//! The robust cost of a photometric residual and the energy it sums to.
//!
//! `w = w_grad · w_huber` with `w_grad = sqrt(c² / (c² + |∇I_t(p')|²))` (c = 50: strong edges
//! count less, since a small misalignment changes their residual most) and the Huber weight
//! `w_huber = min(1, k / |r|)` (k = 9). The energy of a residual is
//! `w_grad · w_huber · r² · (2 − w_huber)` (the Huber norm); a residual above the cutoff counts
//! as saturated: constant energy `2 k · cutoff − k²`, no contribution to the system.

/// The Huber weight `min(1, k / |r|)`.
#[must_use]
#[inline]
pub fn huber_weight(residual: f32, k: f32) -> f32 {
    let a = residual.abs();
    if a <= k {
        1.0
    } else {
        k / a
    }
}

/// The gradient-dependent weight `sqrt(c² / (c² + |∇I|²))`.
#[must_use]
#[inline]
pub fn gradient_weight(gradient_squared: f32, c2: f32) -> f32 {
    (c2 / (c2 + gradient_squared)).sqrt()
}

/// Robust-cost parameters of a residual evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualParams {
    /// Huber threshold, intensity units.
    pub huber: f32,
    /// Saturation cutoff, intensity units.
    pub cutoff: f32,
    /// `c²` of the gradient weight.
    pub gradient_weight_c2: f32,
}

/// The robust energy of one evaluation: what the LM loop compares between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// Total robust energy.
    pub energy: f64,
    /// Residual terms in the energy.
    pub num_terms: usize,
    /// Terms above the cutoff.
    pub num_saturated: usize,
}

impl Energy {
    /// Energy per term, `∞` without terms.
    #[must_use]
    pub fn mean_energy(&self) -> f64 {
        if self.num_terms == 0 {
            return f64::INFINITY;
        }
        #[allow(clippy::cast_precision_loss)]
        let n = self.num_terms as f64;
        self.energy / n
    }

    /// RMSE of the robust residual, `sqrt(energy / terms)`.
    #[must_use]
    pub fn rmse(&self) -> f64 {
        self.mean_energy().sqrt()
    }

    /// Fraction of terms above the cutoff (1 without terms).
    #[must_use]
    pub fn saturated_fraction(&self) -> f64 {
        if self.num_terms == 0 {
            return 1.0;
        }
        #[allow(clippy::cast_precision_loss)]
        let f = self.num_saturated as f64 / self.num_terms as f64;
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights() {
        assert_eq!(huber_weight(3.0, 9.0), 1.0);
        assert!((huber_weight(-18.0, 9.0) - 0.5).abs() < 1e-7);
        assert!((gradient_weight(0.0, 2500.0) - 1.0).abs() < 1e-7);
        assert!((gradient_weight(7500.0, 2500.0) - 0.5).abs() < 1e-7);
    }
}
