//! The points' Schur terms of one host keyframe: for every point of the host, the rank-one
//! `c cᵀ / h_dd` blocks per (target₁, target₂) in relative unknowns and the gradient terms
//! per target (see [`super::schur::linearize_window`]).
//!
//! # Why a module of its own
//! This is the window's largest single cost in the fast preset (about a quarter of the
//! engine's time at six keyframes: up to fifteen 8×8 outer products per point, each a
//! read-modify-write of 64 doubles). Every element is one multiply and one add, rounded
//! separately (Rust never fuses them), so wider vectors give the same bits: on x86-64 CPUs
//! with AVX2 the same loop is compiled for 256-bit registers and chosen at run time, which
//! halves its instructions. The wheel itself stays baseline x86-64.

// Index loops mirror the 8×8 block maths.
#![allow(clippy::needless_range_loop)]

use crate::photometric::{Matrix8, Vector8};

/// The per-point inputs of [`host_schur_terms`] (`Reduced`'s fields, one entry per point, or
/// per inlier residual for `res_target` and `res_h_yd`).
#[derive(Debug, Clone, Copy)]
pub struct PointTermsView<'a> {
    /// Each point's host window index.
    pub host: &'a [usize],
    /// Each point's range of inlier residuals in `res_target` / `res_h_yd`.
    pub res_range: &'a [(u32, u32)],
    /// Each point's `h_dd` (with prior).
    pub h_dd: &'a [f64],
    /// Each point's `g_d` (with prior).
    pub g_d: &'a [f64],
    /// Target window index of each inlier residual.
    pub res_target: &'a [u8],
    /// `h_yd` (relative) of each inlier residual.
    pub res_h_yd: &'a [Vector8],
}

/// Adds host `h`'s point Schur terms, in point order: `triples[t1·n + t2] += c₁ c₂ᵀ / h_dd`
/// for `t1 ≤ t2` (marking `touched`) and `pair_sg[t] += c g_d / h_dd`, with `c` a residual's
/// `h_yd`. `triples` and `touched` hold `n²` entries, `pair_sg` `n`.
pub fn host_schur_terms(
    h: usize,
    n: usize,
    points: &PointTermsView<'_>,
    triples: &mut [Matrix8],
    touched: &mut [bool],
    pair_sg: &mut [Vector8],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: `host_schur_terms_avx2` only needs the CPU to support AVX2, which was
            // just checked; its body is safe code (bounds-checked as everywhere else).
            #[allow(unsafe_code)]
            unsafe {
                host_schur_terms_avx2(h, n, points, triples, touched, pair_sg);
            }
            return;
        }
    }
    host_schur_terms_body(h, n, points, triples, touched, pair_sg);
}

/// [`host_schur_terms_body`] compiled for AVX2 (the same operations in the same order, so
/// the same bits as the baseline build).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn host_schur_terms_avx2(
    h: usize,
    n: usize,
    points: &PointTermsView<'_>,
    triples: &mut [Matrix8],
    touched: &mut [bool],
    pair_sg: &mut [Vector8],
) {
    host_schur_terms_body(h, n, points, triples, touched, pair_sg);
}

/// The loop of [`host_schur_terms`], inlined into each instruction-set variant.
#[inline(always)]
fn host_schur_terms_body(
    h: usize,
    n: usize,
    points: &PointTermsView<'_>,
    triples: &mut [Matrix8],
    touched: &mut [bool],
    pair_sg: &mut [Vector8],
) {
    let v = points;
    for p in 0..v.host.len() {
        let (begin, end) = v.res_range[p];
        if v.host[p] != h || !(v.h_dd[p] > 1e-12) || begin == end {
            continue;
        }
        let inv = 1.0 / v.h_dd[p];
        let (b, e) = (begin as usize, end as usize);
        for i in b..e {
            let ti = usize::from(v.res_target[i]);
            let hi: [f64; 8] = std::array::from_fn(|r| v.res_h_yd[i][r] * inv);
            for r in 0..8 {
                pair_sg[ti][r] += hi[r] * v.g_d[p];
            }
            // Only the blocks with t1 <= t2 (a point's residuals have distinct targets): the
            // block (t2, t1) is this one's transpose.
            for j in b..e {
                let tj = usize::from(v.res_target[j]);
                if tj < ti {
                    continue;
                }
                let k = ti * n + tj;
                add_outer(&mut triples[k], &hi, &v.res_h_yd[j]);
                touched[k] = true;
            }
        }
    }
}

/// `acc += a bᵀ`, element by element (`acc[(r, c)] + a[r] · b[c]`).
#[inline(always)]
fn add_outer(acc: &mut Matrix8, a: &[f64; 8], b: &Vector8) {
    let acc = acc.as_mut_slice();
    for c in 0..8 {
        let bc = b[c];
        // Column-major: column `c` is `acc[8c .. 8c + 8]`.
        let col = &mut acc[8 * c..8 * c + 8];
        for r in 0..8 {
            col[r] += a[r] * bc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Owned inputs of a [`PointTermsView`].
    struct Terms {
        host: Vec<usize>,
        res_range: Vec<(u32, u32)>,
        h_dd: Vec<f64>,
        g_d: Vec<f64>,
        res_target: Vec<u8>,
        res_h_yd: Vec<Vector8>,
    }

    /// A kernel of the signature of [`host_schur_terms`].
    type Kernel =
        fn(usize, usize, &PointTermsView<'_>, &mut [Matrix8], &mut [bool], &mut [Vector8]);

    /// Pseudo-random terms for `points` points over `n` keyframes (varied magnitudes, so that
    /// any change of rounding would show).
    fn terms(points: usize, n: usize) -> Terms {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            #[allow(clippy::cast_precision_loss)]
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            u
        };
        let (mut host, mut range, mut h_dd, mut g_d) = (vec![], vec![], vec![], vec![]);
        let (mut target, mut h_yd) = (vec![], vec![]);
        for p in 0..points {
            let h = p % n;
            host.push(h);
            #[allow(clippy::cast_possible_truncation)]
            let begin = target.len() as u32;
            for t in 0..n {
                if t == h || next() >= 0.8 {
                    continue;
                }
                #[allow(clippy::cast_possible_truncation)]
                target.push(t as u8);
                let mut c = Vector8::zeros();
                for v in c.iter_mut() {
                    let (x, s) = (next(), next());
                    *v = (x - 0.5) * 10f64.powf(4.0 * s - 1.0);
                }
                h_yd.push(c);
            }
            #[allow(clippy::cast_possible_truncation)]
            range.push((begin, target.len() as u32));
            h_dd.push(if p % 17 == 0 { 0.0 } else { 1e3 * next() });
            g_d.push(next() - 0.5);
        }
        Terms {
            host,
            res_range: range,
            h_dd,
            g_d,
            res_target: target,
            res_h_yd: h_yd,
        }
    }

    /// The dispatched kernel (AVX2 where the CPU has it) gives the same bits as the portable
    /// loop, and both equal the plain nalgebra expression of the terms.
    #[test]
    fn dispatched_kernel_matches_the_portable_loop_bit_for_bit() {
        let n = 6;
        let Terms {
            host,
            res_range,
            h_dd,
            g_d,
            res_target,
            res_h_yd,
        } = terms(700, n);
        let view = PointTermsView {
            host: &host,
            res_range: &res_range,
            h_dd: &h_dd,
            g_d: &g_d,
            res_target: &res_target,
            res_h_yd: &res_h_yd,
        };
        for h in 0..n {
            let run = |f: Kernel| {
                let mut triples = vec![Matrix8::zeros(); n * n];
                let mut touched = vec![false; n * n];
                let mut sg = vec![Vector8::zeros(); n];
                f(h, n, &view, &mut triples, &mut touched, &mut sg);
                (triples, touched, sg)
            };
            let fast = run(host_schur_terms);
            let portable = run(host_schur_terms_body);
            // The nalgebra formulation the kernel replaced.
            let mut triples = vec![Matrix8::zeros(); n * n];
            let mut sg = vec![Vector8::zeros(); n];
            for p in (0..host.len()).filter(|&p| host[p] == h && h_dd[p] > 1e-12) {
                let (b, e) = (res_range[p].0 as usize, res_range[p].1 as usize);
                for i in b..e {
                    let ti = usize::from(res_target[i]);
                    let hi = res_h_yd[i] * (1.0 / h_dd[p]);
                    sg[ti] += hi * g_d[p];
                    for j in (b..e).filter(|&j| res_target[j] >= res_target[i]) {
                        triples[ti * n + usize::from(res_target[j])] +=
                            hi * res_h_yd[j].transpose();
                    }
                }
            }
            let bits = |m: &[Matrix8]| {
                m.iter()
                    .flat_map(|b| b.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                    .collect::<Vec<_>>()
            };
            let vbits = |m: &[Vector8]| {
                m.iter()
                    .flat_map(|b| b.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&fast.0), bits(&portable.0), "host {h}: triples");
            assert_eq!(
                bits(&fast.0),
                bits(&triples),
                "host {h}: triples vs nalgebra"
            );
            assert_eq!(fast.1, portable.1, "host {h}: touched");
            assert!(fast.1.iter().any(|&t| t), "host {h}: nothing touched");
            assert_eq!(
                vbits(&fast.2),
                vbits(&portable.2),
                "host {h}: gradient terms"
            );
            assert_eq!(
                vbits(&fast.2),
                vbits(&sg),
                "host {h}: gradient terms vs nalgebra"
            );
        }
    }
}
