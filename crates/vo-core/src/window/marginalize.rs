//! The marginalisation prior: a dense quadratic on the keyframes of the window, what remains of
//! the points and keyframes that left it (DSO's `HM`, `bM`).
//!
//! The prior is `E(x) = gᵀ Δ + ½ Δᵀ H Δ` with `Δ = x ⊖ x₀` per keyframe
//! (`[log(T T₀⁻¹); a − a₀; b − b₀]`). Each keyframe's `x₀` is frozen when it first enters the
//! prior: the first-estimate Jacobians of what was marginalised, so information from
//! different linearisation points is never mixed. New information linearised at the current
//! `x` is moved onto `x₀` before it is added.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};

use crate::frame::{FrameState, KeyframeId};
use crate::geometry::log_se3;
use crate::photometric::Vector8;

/// Eigenvalues of the scaled prior below this fraction of the largest count as null.
pub const NULL_EIGENVALUE: f64 = 1e-6;

/// Unknowns per keyframe: pose tangent (6) and affine `(a, b)`.
pub const FRAME_DOF: usize = 8;

/// `x ⊖ x₀` for one keyframe.
#[must_use]
pub fn state_delta(state: &FrameState, lin: &FrameState) -> Vector8 {
    let xi = log_se3(&(state.cam_from_world * lin.cam_from_world.inverse()));
    let mut d = Vector8::zeros();
    d.fixed_rows_mut::<6>(0).copy_from(&xi);
    d[6] = state.affine.a - lin.affine.a;
    d[7] = state.affine.b - lin.affine.b;
    d
}

/// The prior over the keyframes of the window, in window order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarginalPrior {
    ids: Vec<KeyframeId>,
    lin: Vec<FrameState>,
    h: DMatrix<f64>,
    g: DVector<f64>,
}

impl MarginalPrior {
    /// An empty prior.
    #[must_use]
    pub fn new() -> Self {
        Self {
            ids: Vec::new(),
            lin: Vec::new(),
            h: DMatrix::zeros(0, 0),
            g: DVector::zeros(0),
        }
    }

    /// Keyframes the prior is over, in window order.
    #[must_use]
    pub fn ids(&self) -> &[KeyframeId] {
        &self.ids
    }

    /// Each keyframe's linearisation point `x₀` (the order of [`MarginalPrior::ids`]).
    #[must_use]
    pub fn linearization_points(&self) -> &[FrameState] {
        &self.lin
    }

    /// The Hessian `H` (at the linearisation points).
    #[must_use]
    pub fn hessian(&self) -> &DMatrix<f64> {
        &self.h
    }

    /// The gradient `g` at the linearisation points.
    #[must_use]
    pub fn gradient(&self) -> &DVector<f64> {
        &self.g
    }

    /// Adds a keyframe (no information yet); its linearisation point is `state`.
    pub fn push_frame(&mut self, id: KeyframeId, state: FrameState) {
        let n = self.ids.len() * FRAME_DOF;
        let m = n + FRAME_DOF;
        let mut h = DMatrix::zeros(m, m);
        h.view_mut((0, 0), (n, n)).copy_from(&self.h);
        let mut g = DVector::zeros(m);
        g.rows_mut(0, n).copy_from(&self.g);
        self.h = h;
        self.g = g;
        self.ids.push(id);
        self.lin.push(state);
    }

    /// `Σ Δᵢ` per keyframe for `states` (window order).
    fn deltas(&self, states: &[FrameState]) -> DVector<f64> {
        let mut d = DVector::zeros(self.ids.len() * FRAME_DOF);
        for (i, (s, l)) in states.iter().zip(&self.lin).enumerate() {
            d.rows_mut(i * FRAME_DOF, FRAME_DOF)
                .copy_from(&state_delta(s, l));
        }
        d
    }

    /// The prior's `(H, g(x))` at `states` (window order) for the Gauss–Newton system, and
    /// its energy `gᵀΔ + ½ΔᵀHΔ`.
    #[must_use]
    pub fn at(&self, states: &[FrameState]) -> (DMatrix<f64>, DVector<f64>, f64) {
        let d = self.deltas(states);
        let hd = &self.h * &d;
        let energy = self.g.dot(&d) + 0.5 * d.dot(&hd);
        (self.h.clone(), &self.g + hd, energy)
    }

    /// Adds information `(h, g)` linearised at `states` (window order): moved onto the
    /// prior's linearisation points, `g₀ = g − H (x ⊖ x₀)`.
    ///
    /// Information of another size than the prior's (a caller bug) is ignored and reported by
    /// the `false` return.
    pub fn add(&mut self, h: &DMatrix<f64>, g: &DVector<f64>, states: &[FrameState]) -> bool {
        let n = self.ids.len() * FRAME_DOF;
        if h.nrows() != n || h.ncols() != n || g.len() != n || states.len() != self.ids.len() {
            return false;
        }
        let d = self.deltas(states);
        self.g += g - h * d;
        self.h += h;
        // Keep it exactly symmetric.
        let sym = (&self.h + self.h.transpose()) * 0.5;
        self.h = sym;
        self.project_to_range();
        true
    }

    /// Removes the directions the prior knows (almost) nothing about: eigenvalues of the
    /// Jacobi-scaled `H` below [`NULL_EIGENVALUE`] of the largest are set to zero and `g` is
    /// projected onto the rest. Without this, a gradient component along a near-null direction
    /// (the gauge, the scale) puts the prior's minimum arbitrarily far away and the window
    /// runs off along it (DSO orthogonalises its steps and prior for the same reason).
    fn project_to_range(&mut self) {
        let n = self.h.nrows();
        if n == 0 {
            return;
        }
        let s: Vec<f64> = (0..n)
            .map(|i| {
                let d = self.h[(i, i)];
                if d > 0.0 {
                    1.0 / d.sqrt()
                } else {
                    1.0
                }
            })
            .collect();
        let scaled = DMatrix::from_fn(n, n, |i, j| self.h[(i, j)] * s[i] * s[j]);
        let gs = DVector::from_fn(n, |i, _| self.g[i] * s[i]);
        let eig = scaled.symmetric_eigen();
        let max = eig.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b));
        let mut h = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        for (k, &l) in eig.eigenvalues.iter().enumerate() {
            if l > max * NULL_EIGENVALUE {
                // `h += l v vᵀ`, `g += (v · gs) v`, element by element (no n×n temporaries).
                // Column-major storage: column k of the eigenvectors and column j of `h` are
                // contiguous slices (the loops vectorise).
                let v = &eig.eigenvectors.as_slice()[k * n..(k + 1) * n];
                for (column, &vj) in h.as_mut_slice().chunks_exact_mut(n).zip(v) {
                    for (hij, &vi) in column.iter_mut().zip(v) {
                        *hij += vi * vj * l;
                    }
                }
                let vg = eig.eigenvectors.column(k).dot(&gs);
                for (gi, &vi) in g.as_mut_slice().iter_mut().zip(v) {
                    *gi += vi * vg;
                }
            }
        }
        self.h = DMatrix::from_fn(n, n, |i, j| h[(i, j)] / (s[i] * s[j]));
        self.g = DVector::from_fn(n, |i, _| g[i] / s[i]);
    }

    /// Marginalises keyframe `id` out of the prior (Schur complement of its block) and
    /// removes it. Returns `false` when it is not in the prior.
    pub fn marginalize_frame(&mut self, id: KeyframeId, states: &[FrameState]) -> bool {
        let Some(k) = self.ids.iter().position(|&i| i == id) else {
            return false;
        };
        // Bring g to the current states first, so that the frame's own Δ is folded in.
        let (h, g, _) = self.at(states);
        let n = self.ids.len() * FRAME_DOF;
        let keep: Vec<usize> = (0..n).filter(|&i| i / FRAME_DOF != k).collect();
        let marg: Vec<usize> = (k * FRAME_DOF..(k + 1) * FRAME_DOF).collect();
        let h_kk = h.select_rows(&keep).select_columns(&keep);
        let h_km = h.select_rows(&keep).select_columns(&marg);
        let h_mm = h.select_rows(&marg).select_columns(&marg);
        let g_k = g.select_rows(&keep);
        let g_m = g.select_rows(&marg);
        let h_mm_inv = pseudo_inverse_spd(&h_mm);
        let new_h = &h_kk - &h_km * &h_mm_inv * h_km.transpose();
        let new_g = &g_k - &h_km * &h_mm_inv * g_m;
        let kept_states: Vec<FrameState> = states
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != k)
            .map(|(_, s)| *s)
            .collect();
        self.ids.remove(k);
        self.lin.remove(k);
        // new_g is at the current states: move it back onto the linearisation points.
        let d = self.deltas(&kept_states);
        self.g = &new_g - &new_h * d;
        self.h = (&new_h + new_h.transpose()) * 0.5;
        self.project_to_range();
        true
    }
}

/// The inverse of a symmetric positive semi-definite block, by eigen-decomposition with the
/// tiny eigenvalues (the gauge directions) left out.
#[must_use]
pub fn pseudo_inverse_spd(m: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m.nrows();
    // Jacobi scaling first: the blocks mix 10¹² affine priors with O(1) pose information.
    let s: Vec<f64> = (0..n)
        .map(|i| {
            let d = m[(i, i)];
            if d > 0.0 {
                1.0 / d.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let scaled = DMatrix::from_fn(n, n, |i, j| m[(i, j)] * s[i] * s[j]);
    let eig = scaled.symmetric_eigen();
    let max = eig.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let mut inv = DMatrix::zeros(n, n);
    for (k, &l) in eig.eigenvalues.iter().enumerate() {
        if l > max * 1e-12 {
            let v = eig.eigenvectors.column(k);
            inv += v * v.transpose() / l;
        }
    }
    DMatrix::from_fn(n, n, |i, j| inv[(i, j)] * s[i] * s[j])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::exp_se3;
    use crate::photometric::AffineBrightness;
    use nalgebra::{Isometry3, Vector6};

    fn state(k: f64) -> FrameState {
        FrameState {
            cam_from_world: exp_se3(&Vector6::new(0.1 * k, 0.0, 0.02 * k, 0.0, 0.01 * k, 0.0)),
            affine: AffineBrightness { a: 0.01 * k, b: k },
        }
    }

    fn random_spd(n: usize, seed: u64) -> DMatrix<f64> {
        let mut x = seed;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 10_000) as f64 / 5_000.0 - 1.0
        };
        let a = DMatrix::from_fn(n, n + 3, |_, _| next());
        &a * a.transpose() + DMatrix::identity(n, n) * 0.1
    }

    /// Marginalising a frame from the quadratic equals minimising the full quadratic over it.
    #[test]
    fn frame_marginalisation_equals_minimising_it_out() {
        let states: Vec<FrameState> = (0..3).map(|k| state(f64::from(k))).collect();
        let mut prior = MarginalPrior::new();
        for (i, s) in states.iter().enumerate() {
            prior.push_frame(i as u64, *s);
        }
        let h = random_spd(24, 7);
        let g = DVector::from_fn(24, |i, _| (i as f64 * 0.37).sin());
        prior.add(&h, &g, &states);
        // Full minimiser over all 24 unknowns: Δ* = −H⁻¹ g.
        let full = -h.clone().cholesky().unwrap().solve(&g);
        let mut marg = prior.clone();
        assert!(marg.marginalize_frame(1, &states));
        let kept = [states[0], states[2]];
        let (hm, gm, _) = marg.at(&kept);
        let reduced = -hm.cholesky().unwrap().solve(&gm);
        for (i, j) in (0..8).chain(16..24).enumerate() {
            assert!(
                (reduced[i] - full[j]).abs() < 1e-8 * (1.0 + full[j].abs()),
                "{i}: {} vs {}",
                reduced[i],
                full[j]
            );
        }
        assert_eq!(marg.ids(), &[0, 2]);
    }

    #[test]
    fn information_moves_to_the_linearisation_point() {
        let lin = [state(0.0)];
        let mut prior = MarginalPrior::new();
        prior.push_frame(0, lin[0]);
        let now = [FrameState {
            cam_from_world: exp_se3(&Vector6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.0))
                * lin[0].cam_from_world,
            affine: lin[0].affine,
        }];
        let h = DMatrix::identity(8, 8);
        let g = DVector::from_element(8, 0.5);
        prior.add(&h, &g, &now);
        let (_, g_now, _) = prior.at(&now);
        assert!((g_now - g).norm() < 1e-12);
        let _ = Isometry3::<f64>::identity();
    }
}
