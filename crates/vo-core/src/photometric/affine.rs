//! Affine brightness: how a frame's intensities relate to another's, `I_j ≈ a_ji I_i + b_ji`
//! (DSO's `AffLight`), so that exposure and vignetting-free gain changes do not read as motion.

/// Affine brightness `(a, b)` of a frame (DSO `AffLight`); two frames relate through
/// [`AffineBrightness::transfer`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AffineBrightness {
    /// Log-scale parameter.
    pub a: f64,
    /// Offset, intensity units.
    pub b: f64,
}

impl AffineBrightness {
    /// The transfer `(a_ji, b_ji)` from a host frame `i` to a target frame `j` with exposure
    /// times `exposure_host_secs`, `exposure_target_secs`:
    /// `a_ji = e^{a_j − a_i} t_j / t_i`, `b_ji = b_j − a_ji b_i`, so that
    /// `I_j ≈ a_ji I_i + b_ji`.
    #[must_use]
    pub fn transfer(
        host: Self,
        target: Self,
        exposure_host_secs: f64,
        exposure_target_secs: f64,
    ) -> (f64, f64) {
        let a = (target.a - host.a).exp() * exposure_target_secs / exposure_host_secs;
        (a, target.b - a * host.b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transfer_composes_exposure_and_affine() {
        let host = AffineBrightness { a: 0.1, b: 5.0 };
        let target = AffineBrightness { a: 0.3, b: -2.0 };
        let (a, b) = AffineBrightness::transfer(host, target, 0.01, 0.02);
        assert!((a - 0.2f64.exp() * 2.0).abs() < 1e-12);
        assert!((b - (-2.0 - a * 5.0)).abs() < 1e-12);
    }
}
