//! Pixel-area downsampling of incoming frames to the odometry's working resolution.
//!
//! Why: DSO's fast preset runs at 424×320 whatever the input (its undistorter's output size).
//! Fewer pixels make the pyramid, the impulse-free copy, the pixel selection and the
//! epipolar search cheaper; tracking and the window work on points, not pixels, and keep their
//! cost. The reduction is what a lower-resolution sensor does: every output pixel is the mean
//! of the input area it covers (fractional pixels weighted by their overlap), so the frame is
//! not aliased the way bilinear sampling at a 1.5× step would alias it.
//!
//! The filter is separable: a horizontal pass into a scratch image of the input's height, then
//! a vertical pass. Each output pixel `j` of an axis of `n_in` → `n_out` pixels covers the input
//! interval `[j·n_in/n_out, (j+1)·n_in/n_out)` in pixel-edge coordinates (input pixel `i` spans
//! `[i, i+1)`); the weights of its taps are the overlaps divided by the interval's length, so a
//! constant image stays constant. The camera of the output follows [`Pinhole::scaled`] with the
//! per-axis ratios `n_out/n_in` (pixel centres at `(i + 0.5)·s − 0.5`), the same rule.

use rayon::prelude::*;

use crate::camera::Pinhole;
use crate::error::{Result, VoError};

/// Output rows per parallel task of either pass.
const ROWS_PER_TASK: usize = 16;

/// Sides of a working frame are multiples of this (the pyramid halves them three times).
const SIDE_MULTIPLE: usize = 8;

/// One axis of the area filter: for every output pixel, its first input pixel and `taps`
/// weights (a fixed count per axis, zero-padded, so the inner loops have a constant length;
/// a window that would run past the last input pixel starts earlier instead).
#[derive(Debug, Clone, PartialEq)]
struct AxisTaps {
    /// First input index of output pixel `j`.
    start: Vec<usize>,
    /// Weights per output pixel: `weights[j * taps..(j + 1) * taps]`.
    weights: Vec<f32>,
    taps: usize,
}

impl AxisTaps {
    #[allow(clippy::cast_precision_loss, clippy::cast_possible_truncation)]
    fn new(n_in: usize, n_out: usize) -> Self {
        let step = n_in as f64 / n_out as f64;
        let footprint = |j: usize| {
            let (lo, hi) = (j as f64 * step, (j + 1) as f64 * step);
            let first = lo.floor() as usize;
            let last = (hi.ceil() as usize).max(first + 1).min(n_in);
            (lo, hi, first, last)
        };
        let taps = (0..n_out)
            .map(|j| {
                let (_, _, first, last) = footprint(j);
                last - first
            })
            .max()
            .unwrap_or(1);
        let mut start = Vec::with_capacity(n_out);
        let mut weights = vec![0.0f32; n_out * taps];
        for j in 0..n_out {
            let (lo, hi, first, last) = footprint(j);
            let s = first.min(n_in - taps);
            start.push(s);
            for i in first..last {
                let overlap = (hi.min((i + 1) as f64) - lo.max(i as f64)).max(0.0);
                weights[j * taps + (i - s)] = (overlap / step) as f32;
            }
        }
        Self {
            start,
            weights,
            taps,
        }
    }
}

/// Pixel-area reduction of `input`-sized frames to `output`'s size (precomputed weights; the
/// scratch row buffer is owned, so a frame allocates nothing once warm).
#[derive(Debug, Clone)]
pub struct AreaDownsampler {
    input: Pinhole,
    output: Pinhole,
    columns: AxisTaps,
    rows: AxisTaps,
    /// Horizontally reduced frame: `input.height × output.width`.
    scratch: Vec<f32>,
}

impl AreaDownsampler {
    /// A downsampler from `input` frames to `width × height`; the output camera is `input`
    /// scaled by the per-axis ratios.
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] when the output is empty or larger than the input on an
    /// axis (this reduces; it never enlarges).
    #[allow(clippy::cast_precision_loss)]
    pub fn new(input: Pinhole, width: usize, height: usize) -> Result<Self> {
        if width == 0 || height == 0 || width > input.width || height > input.height {
            return Err(VoError::InvalidArgument(format!(
                "area downsampling from {}x{} to {width}x{height}: the output must be non-empty \
                 and no larger than the input on either axis",
                input.width, input.height
            )));
        }
        let output = input.scaled(
            width as f64 / input.width as f64,
            height as f64 / input.height as f64,
            width,
            height,
        )?;
        Ok(Self {
            input,
            output,
            columns: AxisTaps::new(input.width, width),
            rows: AxisTaps::new(input.height, height),
            scratch: Vec::new(),
        })
    }

    /// The camera of the input frames.
    #[must_use]
    pub fn input(&self) -> &Pinhole {
        &self.input
    }

    /// The camera of the reduced frames.
    #[must_use]
    pub fn output(&self) -> &Pinhole {
        &self.output
    }

    /// Reduces `src` (row-major, the input camera's size) into `dst` (resized to the output's).
    ///
    /// # Errors
    /// [`VoError::BadBuffer`] for a `src` of the wrong length; [`VoError::NonFinite`] for a
    /// NaN or infinite input pixel (its index is the input's, not the reduced frame's).
    pub fn reduce_into(&mut self, src: &[f32], dst: &mut Vec<f32>) -> Result<()> {
        let (wi, hi) = (self.input.width, self.input.height);
        let (wo, ho) = (self.output.width, self.output.height);
        if src.len() != wi * hi {
            return Err(VoError::BadBuffer {
                len: src.len(),
                width: wi,
                height: hi,
            });
        }
        crate::image::check_finite("image", src)?;
        // Rows first: each reduced row is a weighted sum of whole input rows (contiguous,
        // vectorised), so the horizontal pass then runs on `ho` rows instead of `hi`.
        // Neither buffer is zeroed first (two memsets, 1.4 % of the fast preset's time): every
        // element is written. A reduced row's first tap is stored as `0 + w·v`, the very sum
        // the zeroed buffer gave (`+0` is not dropped: it turns a `−0` into `+0`).
        self.scratch.resize(ho * wi, 0.0);
        dst.resize(ho * wo, 0.0);
        let (rows, columns) = (&self.rows, &self.columns);
        // Bands of output rows in parallel, both passes per band: every output row is summed
        // on its own, in the same order on any number of threads.
        self.scratch
            .par_chunks_mut(wi * ROWS_PER_TASK)
            .zip(dst.par_chunks_mut(wo * ROWS_PER_TASK))
            .enumerate()
            .for_each(|(band, (scratch, dst))| {
                for (k, out) in scratch.chunks_exact_mut(wi).enumerate() {
                    reduce_vertically(src, wi, rows, band * ROWS_PER_TASK + k, out);
                }
                reduce_horizontally(scratch, wi, columns, dst);
            });
        Ok(())
    }
}

/// The vertical pass: reduced row `j` (`wi` long) into `out`.
fn reduce_vertically(src: &[f32], wi: usize, rows: &AxisTaps, j: usize, out: &mut [f32]) {
    let w = &rows.weights[j * rows.taps..(j + 1) * rows.taps];
    let mut written = false;
    for (k, &wk) in w.iter().enumerate() {
        if wk == 0.0 {
            continue;
        }
        let row = &src[(rows.start[j] + k) * wi..(rows.start[j] + k + 1) * wi];
        if written {
            for (o, v) in out.iter_mut().zip(row) {
                *o += wk * v;
            }
        } else {
            for (o, v) in out.iter_mut().zip(row) {
                *o = 0.0 + wk * v;
            }
            written = true;
        }
    }
    if !written {
        out.fill(0.0);
    }
}

/// The horizontal pass of whole rows `src` (each `wi` long) into `dst`.
fn reduce_horizontally(src: &[f32], wi: usize, columns: &AxisTaps, dst: &mut [f32]) {
    match columns.taps {
        1 => reduce_rows::<1>(src, wi, columns, dst),
        2 => reduce_rows::<2>(src, wi, columns, dst),
        3 => reduce_rows::<3>(src, wi, columns, dst),
        4 => reduce_rows::<4>(src, wi, columns, dst),
        _ => reduce_rows_any(src, wi, columns, dst),
    }
}

/// The horizontal pass with `K` taps per output pixel (unrolled: reductions of up to 3× in
/// x, the odometry's case, have at most 4).
fn reduce_rows<const K: usize>(src: &[f32], wi: usize, columns: &AxisTaps, dst: &mut [f32]) {
    let wo = columns.start.len();
    for (row, out) in src.chunks_exact(wi).zip(dst.chunks_exact_mut(wo)) {
        for ((o, &s), w) in out
            .iter_mut()
            .zip(&columns.start)
            .zip(columns.weights.chunks_exact(K))
        {
            let (Ok(v), Ok(w)) = (
                <&[f32; K]>::try_from(&row[s..s + K]),
                <&[f32; K]>::try_from(w),
            ) else {
                *o = 0.0;
                continue;
            };
            let mut acc = 0.0;
            for k in 0..K {
                acc += v[k] * w[k];
            }
            *o = acc;
        }
    }
}

/// The horizontal pass for any tap count.
fn reduce_rows_any(src: &[f32], wi: usize, columns: &AxisTaps, dst: &mut [f32]) {
    let (wo, taps) = (columns.start.len(), columns.taps);
    for (row, out) in src.chunks_exact(wi).zip(dst.chunks_exact_mut(wo)) {
        for ((o, &s), w) in out
            .iter_mut()
            .zip(&columns.start)
            .zip(columns.weights.chunks_exact(taps))
        {
            *o = row[s..s + taps].iter().zip(w).map(|(v, w)| v * w).sum();
        }
    }
}

/// The working size for a `width × height` input under a pixel budget: the input itself when
/// it fits (or the budget is 0), else the aspect-preserving reduction to at most about
/// `max_pixels`, each side rounded to a multiple of 8 (640×480 with DSO's 424·320 → 424×320).
#[must_use]
#[allow(
    clippy::cast_precision_loss,
    clippy::cast_possible_truncation,
    clippy::cast_sign_loss
)]
pub fn working_size(width: usize, height: usize, max_pixels: usize) -> (usize, usize) {
    if max_pixels == 0 || width * height <= max_pixels {
        return (width, height);
    }
    let s = (max_pixels as f64 / (width * height) as f64).sqrt();
    let side = |n: usize| {
        let m = SIDE_MULTIPLE as f64;
        (((n as f64 * s) / m).round() as usize * SIDE_MULTIPLE).clamp(SIDE_MULTIPLE, n)
    };
    (side(width), side(height))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(w: usize, h: usize) -> Pinhole {
        Pinhole::new(
            0.9 * w as f64,
            0.9 * w as f64,
            0.5 * w as f64 - 0.3,
            0.5 * h as f64 + 0.2,
            w,
            h,
        )
        .unwrap()
    }

    /// The slow reference: each output pixel integrates the piecewise-constant input over its
    /// footprint by brute force on a fine grid (`sub` samples per input pixel and axis).
    fn reference(src: &[f32], wi: usize, hi: usize, wo: usize, ho: usize) -> Vec<f64> {
        let sub = 96usize;
        let (sx, sy) = (wi as f64 / wo as f64, hi as f64 / ho as f64);
        let mut out = vec![0.0; wo * ho];
        for (j, o) in out.iter_mut().enumerate() {
            let (x0, y0) = ((j % wo) as f64 * sx, (j / wo) as f64 * sy);
            let (nx, ny) = (
                (sx * sub as f64).round() as usize,
                (sy * sub as f64).round() as usize,
            );
            let mut acc = 0.0;
            for b in 0..ny {
                let y = y0 + (b as f64 + 0.5) * sy / ny as f64;
                for a in 0..nx {
                    let x = x0 + (a as f64 + 0.5) * sx / nx as f64;
                    acc += f64::from(src[(y as usize).min(hi - 1) * wi + (x as usize).min(wi - 1)]);
                }
            }
            *o = acc / (nx * ny) as f64;
        }
        out
    }

    fn pattern(w: usize, h: usize) -> Vec<f32> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                128.0 + 60.0 * (0.7 * x).sin() * (0.45 * y).cos() + ((i * 37) % 11) as f32
            })
            .collect()
    }

    #[test]
    fn matches_the_brute_force_integral() {
        for &(wi, hi, wo, ho) in &[
            (64, 48, 40, 32),
            (53, 37, 24, 16),
            (30, 20, 30, 20),
            (9, 7, 2, 3),
        ] {
            let src = pattern(wi, hi);
            let mut d = AreaDownsampler::new(camera(wi, hi), wo, ho).unwrap();
            let mut dst = Vec::new();
            d.reduce_into(&src, &mut dst).unwrap();
            let want = reference(&src, wi, hi, wo, ho);
            // The reference's fine grid resolves a footprint's fractional edge to within one
            // sample (1/96 of an input pixel's share).
            for (k, (g, w)) in dst.iter().zip(&want).enumerate() {
                assert!(
                    (f64::from(*g) - w).abs() < 0.75,
                    "{wi}x{hi}->{wo}x{ho} pixel {k}: {g} vs {w}"
                );
            }
        }
        // Steps that are exact multiples of 1/96: the reference is exact.
        let (wi, hi, wo, ho) = (48, 36, 32, 24);
        let src = pattern(wi, hi);
        let mut d = AreaDownsampler::new(camera(wi, hi), wo, ho).unwrap();
        let mut dst = Vec::new();
        d.reduce_into(&src, &mut dst).unwrap();
        for (g, w) in dst.iter().zip(reference(&src, wi, hi, wo, ho)) {
            assert!((f64::from(*g) - w).abs() < 1e-3, "{g} vs {w}");
        }
    }

    #[test]
    fn keeps_constants_and_the_mean() {
        let (wi, hi, wo, ho) = (640, 480, 424, 320);
        let mut d = AreaDownsampler::new(camera(wi, hi), wo, ho).unwrap();
        let mut dst = Vec::new();
        d.reduce_into(&vec![77.0; wi * hi], &mut dst).unwrap();
        assert!(dst.iter().all(|v| (v - 77.0).abs() < 1e-3));
        let src = pattern(wi, hi);
        d.reduce_into(&src, &mut dst).unwrap();
        let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
        assert!((mean(&src) - mean(&dst)).abs() < 1e-3);
    }

    /// Reused buffers (neither is zeroed between frames) give the bits of fresh ones, signed
    /// zeros included.
    #[test]
    fn reused_buffers_give_the_bits_of_fresh_ones() {
        let (wi, hi, wo, ho) = (640, 480, 424, 320);
        let mut reused = AreaDownsampler::new(camera(wi, hi), wo, ho).unwrap();
        let mut dst = vec![f32::NAN; 7];
        let frames = [
            pattern(wi, hi),
            vec![-0.0; wi * hi],
            pattern(wi, hi).iter().map(|v| 255.0 - v).collect(),
        ];
        for src in &frames {
            reused.reduce_into(src, &mut dst).unwrap();
            let mut fresh = Vec::new();
            AreaDownsampler::new(camera(wi, hi), wo, ho)
                .unwrap()
                .reduce_into(src, &mut fresh)
                .unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&dst), bits(&fresh));
        }
        // A zero-filled buffer's sum `0 + w·(−0)` is `+0`.
        assert!(dst.len() == wo * ho);
        reused.reduce_into(&frames[1], &mut dst).unwrap();
        assert!(dst.iter().all(|v| v.to_bits() == 0));
    }

    #[test]
    fn identity_size_is_a_copy() {
        let src = pattern(40, 30);
        let mut d = AreaDownsampler::new(camera(40, 30), 40, 30).unwrap();
        let mut dst = Vec::new();
        d.reduce_into(&src, &mut dst).unwrap();
        assert_eq!(dst, src);
        assert_eq!(d.output(), d.input());
    }

    #[test]
    fn output_camera_follows_the_resize_rule() {
        let input = camera(640, 480);
        let d = AreaDownsampler::new(input, 424, 320).unwrap();
        let want = input
            .scaled(424.0 / 640.0, 320.0 / 480.0, 424, 320)
            .unwrap();
        assert_eq!(*d.output(), want);
        // A point's pixel moves with the frame: an edge at input column 320 (pixel-edge
        // coordinates) lies at 320·424/640 in the output.
        let p = nalgebra::Vector3::new(0.3, -0.2, 2.0);
        let (a, b) = (input.project(&p).unwrap(), d.output().project(&p).unwrap());
        assert!(((a.x + 0.5) * 424.0 / 640.0 - 0.5 - b.x).abs() < 1e-9);
        assert!(((a.y + 0.5) * 320.0 / 480.0 - 0.5 - b.y).abs() < 1e-9);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(AreaDownsampler::new(camera(40, 30), 41, 30).is_err());
        assert!(AreaDownsampler::new(camera(40, 30), 0, 30).is_err());
        let mut d = AreaDownsampler::new(camera(40, 30), 24, 16).unwrap();
        let mut dst = Vec::new();
        assert!(matches!(
            d.reduce_into(&[0.0; 10], &mut dst),
            Err(VoError::BadBuffer { len: 10, .. })
        ));
        let mut src = pattern(40, 30);
        src[123] = f32::NAN;
        assert!(matches!(
            d.reduce_into(&src, &mut dst),
            Err(VoError::NonFinite { index: 123, .. })
        ));
    }

    #[test]
    fn working_sizes() {
        assert_eq!(working_size(640, 480, 424 * 320), (424, 320));
        assert_eq!(working_size(704, 528, 424 * 320), (424, 320));
        assert_eq!(working_size(1280, 1024, 424 * 320), (408, 328));
        assert_eq!(working_size(320, 240, 424 * 320), (320, 240));
        assert_eq!(working_size(640, 480, 0), (640, 480));
        assert_eq!(working_size(641, 479, 1), (8, 8));
    }
}
