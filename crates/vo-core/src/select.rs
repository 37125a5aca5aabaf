//! Gradient-threshold pixel selection (after DSO's `PixelSelector2`, written from its
//! description in the DSO paper and notes).
//!
//! 1. **Adaptive threshold.** For each `B × B` block (B = 32) of level 0, a histogram of `|∇I|`
//!    (integer bins, clamped at 48) gives a quantile (the median) plus an offset (7). The block
//!    thresholds are averaged over their 3×3 neighbourhood and squared, since they are compared
//!    with `|∇I|²`.
//! 2. **Hierarchical selection.** The image is cut into `4p × 4p` blocks, each into `2p × 2p`
//!    and `p × p` blocks (`p`, the "potential"). In every `p` block the level-0 pixel above the
//!    threshold with the largest `|∇I · d|` wins, `d` one of 16 directions drawn at random per
//!    block. A `2p` block without any level-0 winner falls back to level 1 (threshold × 0.75),
//!    a `4p` block without any winner to level 2 (× 0.75²); points carry their block factor
//!    1, 2 or 4.
//! 3. **Target count.** `p` adapts as `p' = sqrt(n (p + 1)² / n_target) − 1` (stepping at
//!    least one) while there are too few points or more than ×4 too many; a final
//!    seeded subsample keeps exactly `n_target` points when there are more.
//!
//! Everything is deterministic: the directions and the subsample come from a seeded xorshift.
//! The three passes (histograms, candidates, blocks) go by rows in parallel; the directions
//! are drawn ahead in the serial order, so the points do not depend on the thread count.
//!
//! # Cost
//! Level 0 is read twice per call, whatever the number of block-size adaptations: once for
//! the histograms, once to write the *candidates* (the gradient of each pixel above its
//! threshold, NaN below it) into two compact `f32` planes. Every adaptation then scans those
//! planes only. A [`PixelSelector`] keeps every buffer between calls, the parallel passes'
//! too (each block row's histograms, each band's thresholds, each row of blocks' points), so
//! a call allocates nothing once warm; [`select_pixels`] allocates a fresh one.

use rayon::prelude::*;

use crate::config::SelectionConfig;
use crate::error::{Result, VoError};
use crate::pyramid::{Pyramid, PyramidLevel, GRAD_SQUARED, GRAD_X, GRAD_Y};

/// Pixels closer than this to the image border are never selected (pattern radius 2, plus the
/// bilinear tap and a central-difference gradient).
pub const SELECTION_BORDER: usize = 4;
/// Fewer selected points than this is an error (a blank or nearly blank image).
pub const MIN_SELECTED_POINTS: usize = 10;
/// Number of random gradient directions.
const DIRECTIONS: usize = 16;
/// Adapt the block size when fewer than `target / TOO_FEW_FACTOR` points were found (DSO
/// tolerates 1.25; 1 makes the count exact whenever the image has the texture for it).
const TOO_FEW_FACTOR: f64 = 1.0;
/// Adapt the block size when more than `target · TOO_MANY_FACTOR` points were found.
const TOO_MANY_FACTOR: f64 = 4.0;

/// One selected pixel (level-0 coordinates).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SelectedPixel {
    /// Column.
    pub x: u32,
    /// Row.
    pub y: u32,
    /// The block factor it was selected at: 1 (level 0), 2 (level 1) or 4 (level 2).
    pub block_factor: u8,
}

/// A tiny deterministic generator (xorshift64*), enough for directions and subsampling.
#[derive(Debug, Clone)]
struct XorShift(u64);

impl XorShift {
    fn new(seed: u64) -> Self {
        // Never zero; mix the seed so that nearby seeds differ.
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in `0..n` (`n > 0`; the modulo bias is irrelevant here).
    #[allow(clippy::cast_possible_truncation)]
    fn below(&mut self, n: usize) -> usize {
        ((self.next() >> 33) % n as u64) as usize
    }
}

/// Histogram bins per pixel row are computed in chunks of this many pixels.
const BIN_CHUNK: usize = 64;
/// Interleaved copies of each block histogram: consecutive pixels of a row increment
/// different copies, so equal bins do not serialise on one counter.
const HISTOGRAM_COPIES: usize = 2;

/// Squared gradient thresholds per block, with the block lookup per column and row.
#[derive(Debug, Clone, Default)]
struct ThresholdMap {
    blocks_x: usize,
    /// Block side, pixels.
    block: usize,
    /// Unsmoothed thresholds (quantile + offset), row-major over blocks.
    raw: Vec<f32>,
    /// Squared, smoothed thresholds, row-major over blocks.
    squared: Vec<f32>,
    /// Per column, the offset of its histogram copy in a block row's histograms.
    column_offset: Vec<u32>,
    /// Per row of blocks, its histograms (kept between calls, so no call allocates).
    rows: Vec<HistogramRow>,
}

/// The histograms of one row of threshold blocks and their merge buffers.
#[derive(Debug, Clone, Default)]
struct HistogramRow {
    histograms: Vec<u32>,
    bin_chunk: Vec<u32>,
    merged: Vec<u32>,
}

impl ThresholdMap {
    /// Computes the thresholds of `level0` in place (the buffers are reused; each task of
    /// the parallel pass over block rows has its own histograms).
    #[allow(clippy::cast_precision_loss)]
    fn compute(&mut self, level0: &PyramidLevel, config: &SelectionConfig) {
        let (w, h, b) = (level0.width(), level0.height(), config.threshold_block);
        let (bx, by) = (w.div_ceil(b), h.div_ceil(b));
        let bins = config.histogram_max + 1;
        self.blocks_x = bx;
        self.block = b;
        self.raw.clear();
        self.raw.resize(bx * by, 0.0);
        let pixels = level0.pixels();
        let clamp = config.histogram_max as f32;
        self.column_offset.clear();
        #[allow(clippy::cast_possible_truncation)]
        self.column_offset.extend(
            (0..w).map(|x| (((x / b) * HISTOGRAM_COPIES + x % HISTOGRAM_COPIES) * bins) as u32),
        );
        let column_offset = &self.column_offset;
        if self.rows.len() < by {
            self.rows.resize_with(by, HistogramRow::default);
        }
        // The rows of blocks in parallel, each with its own histograms.
        self.raw
            .par_chunks_mut(bx)
            .zip(self.rows[..by].par_iter_mut())
            .enumerate()
            .for_each(|(j, (raw, scratch))| {
                let HistogramRow {
                    histograms,
                    bin_chunk,
                    merged,
                } = scratch;
                histograms.clear();
                histograms.resize(bx * bins * HISTOGRAM_COPIES, 0);
                bin_chunk.resize(BIN_CHUNK, 0);
                merged.resize(bins, 0);
                for y in j * b..((j + 1) * b).min(h) {
                    let row = &pixels[y * w..(y + 1) * w];
                    for (c, chunk) in row.chunks(BIN_CHUNK).enumerate() {
                        let out = &mut bin_chunk[..chunk.len()];
                        // Vectorised: `⌊min(|∇I|, clamp)⌋` (truncation is the binning).
                        for (o, p) in out.iter_mut().zip(chunk) {
                            *o = floor_index(p[GRAD_SQUARED].sqrt().min(clamp));
                        }
                        let offsets = &column_offset[c * BIN_CHUNK..];
                        for (&bin, &offset) in out.iter().zip(offsets) {
                            if let Some(count) = histograms.get_mut((offset + bin) as usize) {
                                *count += 1;
                            }
                        }
                    }
                }
                for (i, r) in raw.iter_mut().enumerate() {
                    let base = i * HISTOGRAM_COPIES * bins;
                    for (k, m) in merged.iter_mut().enumerate() {
                        *m = (0..HISTOGRAM_COPIES)
                            .map(|copy| histograms[base + copy * bins + k])
                            .sum();
                    }
                    *r = quantile_bin(merged, config.histogram_quantile) + config.threshold_offset;
                }
            });
        self.squared.clear();
        self.squared.resize(bx * by, 0.0);
        for j in 0..by {
            for i in 0..bx {
                let (mut sum, mut n) = (0.0f32, 0.0f32);
                for jj in j.saturating_sub(1)..(j + 2).min(by) {
                    for ii in i.saturating_sub(1)..(i + 2).min(bx) {
                        sum += self.raw[jj * bx + ii];
                        n += 1.0;
                    }
                }
                let t = sum / n;
                self.squared[j * bx + i] = t * t;
            }
        }
    }

    /// The squared threshold at level-0 pixel `(x, y)`.
    #[inline]
    fn at(&self, x: usize, y: usize) -> f32 {
        self.squared
            .get((y / self.block) * self.blocks_x + x / self.block)
            .copied()
            .unwrap_or(f32::INFINITY)
    }
}

/// `⌊x⌋` for `0 ≤ x < 2²²` in vectorisable arithmetic (see [`crate::coarse`]'s floor): adding
/// `2²³` rounds `x` to an integer in the low mantissa bits.
#[inline]
fn floor_index(x: f32) -> u32 {
    const MAGIC: f32 = 8_388_608.0;
    let t = x + MAGIC;
    let up = t - MAGIC > x;
    (t.to_bits() - MAGIC.to_bits()).wrapping_sub(u32::from(up))
}

/// Exponent and quiet bit of an `f32` NaN.
const QUIET_NAN_BITS: u32 = 0x7FC0_0000;

/// Level-0 pixels above their threshold: their gradient, NaN elsewhere (two row-major planes).
#[derive(Debug, Clone, Default)]
struct Candidates {
    width: usize,
    gx: Vec<f32>,
    gy: Vec<f32>,
    /// Per band of threshold blocks, its thresholds expanded to the columns (kept between
    /// calls).
    band_thresholds: Vec<f32>,
}

impl Candidates {
    /// Fills the planes from `level0` and `thresholds` (the buffers are reused); the rows of
    /// threshold blocks in parallel, every pixel written on its own.
    fn compute(&mut self, level0: &PyramidLevel, thresholds: &ThresholdMap) {
        let (w, h) = (level0.width(), level0.height());
        self.width = w;
        self.gx.resize(w * h, f32::NAN);
        self.gy.resize(w * h, f32::NAN);
        let pixels = level0.pixels();
        let band = thresholds.block.max(1) * w;
        if band == 0 {
            return;
        }
        let bands = h.div_ceil(thresholds.block.max(1));
        self.band_thresholds.resize(bands * w, 0.0);
        self.gx
            .par_chunks_mut(band)
            .zip(self.gy.par_chunks_mut(band))
            .zip(self.band_thresholds.par_chunks_mut(w))
            .enumerate()
            .for_each(|(j, ((gx, gy), row_threshold))| {
                let y0 = j * thresholds.block.max(1);
                // This band's thresholds expanded to the columns.
                for (x, t) in row_threshold.iter_mut().enumerate() {
                    *t = thresholds.at(x, y0);
                }
                let row_threshold = &*row_threshold;
                for (k, (gx, gy)) in gx
                    .chunks_exact_mut(w)
                    .zip(gy.chunks_exact_mut(w))
                    .enumerate()
                {
                    let y = y0 + k;
                    let row = &pixels[y * w..(y + 1) * w];
                    for (((p, t), ox), oy) in row.iter().zip(row_threshold).zip(gx).zip(gy) {
                        // Branch-free: OR-ing a quiet-NaN pattern into the bits makes any
                        // float NaN.
                        let nan = u32::from(p[GRAD_SQUARED] <= *t).wrapping_neg() & QUIET_NAN_BITS;
                        *ox = f32::from_bits(p[GRAD_X].to_bits() | nan);
                        *oy = f32::from_bits(p[GRAD_Y].to_bits() | nan);
                    }
                }
            });
    }

    /// Best candidate of the level-0 rectangle `(x0, x1, y0, y1)` by `|∇I · d|`, the first in
    /// raster order among equals; `(x, y)`.
    ///
    /// The block's scores go to `keys` as the bit patterns of the non-negative floats, which
    /// order as integers exactly as the floats do, with [`NO_KEY`] for NaN (below the
    /// threshold). An integer max vectorises on SSE2 where a NaN-aware float max does not;
    /// its first position is the winner.
    #[inline]
    fn best_in(
        &self,
        (x0, x1, y0, y1): (usize, usize, usize, usize),
        (dx, dy): (f32, f32),
        keys: &mut Vec<i32>,
    ) -> Option<(usize, usize)> {
        let (w, bw) = (self.width, x1.saturating_sub(x0));
        keys.resize(bw * y1.saturating_sub(y0), NO_KEY);
        for (y, out) in (y0..y1).zip(keys.chunks_exact_mut(bw.max(1))) {
            let (Some(gx), Some(gy)) = (
                self.gx.get(y * w + x0..y * w + x1),
                self.gy.get(y * w + x0..y * w + x1),
            ) else {
                return None;
            };
            score_keys(out, gx, gy, (dx, dy));
        }
        let best = keys.iter().fold(NO_KEY, |m, &k| m.max(k));
        if best == NO_KEY {
            return None;
        }
        let k = keys.iter().position(|&k| k == best)?;
        Some((x0 + k % bw, y0 + k / bw))
    }
}

/// [`score_key`] of each candidate. A function of its own: its slices cannot alias, so LLVM
/// vectorises the loop without runtime overlap checks.
#[inline]
fn score_keys(out: &mut [i32], gx: &[f32], gy: &[f32], (dx, dy): (f32, f32)) {
    for (o, (&a, &b)) in out.iter_mut().zip(gx.iter().zip(gy)) {
        *o = score_key(a, b, dx, dy);
    }
}

/// The key of a candidate's score `|∇I · d|` (see [`Candidates::best_in`]).
#[inline]
fn score_key(gx: f32, gy: f32, dx: f32, dy: f32) -> i32 {
    let bits = (gx * dx + gy * dy).abs().to_bits();
    // Non-negative finite floats (and +∞) stay below the NaN patterns, and below 2³¹.
    #[allow(clippy::cast_possible_wrap)]
    if bits > INFINITY_BITS {
        NO_KEY
    } else {
        bits as i32
    }
}

/// The bits of `+∞`; larger patterns (without the sign bit) are NaN.
const INFINITY_BITS: u32 = 0x7F80_0000;
/// Below every key: no candidate.
const NO_KEY: i32 = -1;

/// The smallest bin whose cumulative count exceeds `quantile` of the total.
#[allow(clippy::cast_precision_loss)]
fn quantile_bin(hist: &[u32], quantile: f32) -> f32 {
    let total: u32 = hist.iter().sum();
    let limit = quantile * total as f32;
    let mut cumulative = 0.0f32;
    for (i, &c) in hist.iter().enumerate() {
        cumulative += c as f32;
        if cumulative > limit {
            return i as f32;
        }
    }
    (hist.len() - 1) as f32
}

/// Selects pixels of `pyramid`'s level 0 with DSO's gradient-threshold rule.
///
/// Returns the points in raster order; their number is `config.target_points` when the image
/// has enough texture, fewer otherwise. Allocates its buffers; a [`PixelSelector`] reuses them.
///
/// # Errors
/// [`VoError::InvalidArgument`] for an invalid config; [`VoError::NotEnoughTexture`] when fewer
/// than [`MIN_SELECTED_POINTS`] pixels pass the threshold (a blank image).
pub fn select_pixels(pyramid: &Pyramid, config: &SelectionConfig) -> Result<Vec<SelectedPixel>> {
    let mut selector = PixelSelector::new(*config)?;
    selector.select(pyramid).map(<[SelectedPixel]>::to_vec)
}

/// The pixel selection of [`select_pixels`] with its frame-sized buffers kept between calls.
#[derive(Debug, Clone)]
pub struct PixelSelector {
    config: SelectionConfig,
    thresholds: ThresholdMap,
    candidates: Candidates,
    /// The points of a pass and the pass's buffers.
    pass: PassBuffers,
}

impl PixelSelector {
    /// A selector with `config`.
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] for an invalid config.
    pub fn new(config: SelectionConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            thresholds: ThresholdMap::default(),
            candidates: Candidates::default(),
            pass: PassBuffers::default(),
        })
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &SelectionConfig {
        &self.config
    }

    /// Selects pixels of `pyramid`'s level 0 (see [`select_pixels`]); the result lives until
    /// the next call.
    ///
    /// # Errors
    /// As [`select_pixels`], without the config error.
    pub fn select(&mut self, pyramid: &Pyramid) -> Result<&[SelectedPixel]> {
        let config = self.config;
        let levels = pyramid.levels();
        let [l0, l1, l2, ..] = levels else {
            return Err(VoError::InvalidArgument(format!(
                "pixel selection needs 3 pyramid levels, got {}",
                levels.len()
            )));
        };
        self.thresholds.compute(l0, &config);
        self.candidates.compute(l0, &self.thresholds);
        #[allow(clippy::cast_precision_loss)]
        let want = config.target_points as f64;
        #[allow(
            clippy::cast_precision_loss,
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss
        )]
        let mut pot = config.initial_block.unwrap_or_else(|| {
            ((l0.width() * l0.height()) as f64 / want)
                .sqrt()
                .floor()
                .max(1.0) as usize
        });
        let mut rounds = 0;
        let levels = (l0, l1, l2);
        loop {
            select_with_block(
                levels,
                &self.thresholds,
                &self.candidates,
                pot,
                &config,
                &mut self.pass,
            );
            #[allow(clippy::cast_precision_loss)]
            let have = self.pass.selected.len() as f64;
            if rounds >= config.max_adaptations || have == 0.0 {
                break;
            }
            let ideal = ((have * ((pot + 1) * (pot + 1)) as f64 / want).sqrt() - 1.0).max(1.0);
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let ideal = ideal.round() as usize;
            if have * TOO_FEW_FACTOR < want && pot > 1 {
                pot = ideal.min(pot - 1).max(1);
            } else if have > want * TOO_MANY_FACTOR {
                pot = ideal.max(pot + 1);
            } else {
                break;
            }
            rounds += 1;
        }
        let selected = &mut self.pass.selected;
        if selected.len() < MIN_SELECTED_POINTS {
            return Err(VoError::NotEnoughTexture {
                found: selected.len(),
                needed: MIN_SELECTED_POINTS,
            });
        }
        if selected.len() > config.target_points {
            let mut rng = XorShift::new(config.seed ^ 0x5EED);
            // Partial Fisher–Yates: the first `target` entries become a uniform random subset.
            for i in 0..config.target_points {
                let j = i + rng.below(selected.len() - i);
                selected.swap(i, j);
            }
            selected.truncate(config.target_points);
            selected.sort_unstable_by_key(|p| (p.y, p.x));
        }
        Ok(selected)
    }
}

/// Best pixel of a rectangle of `level` (coordinates in that level) above `factor · threshold`,
/// scored by `|∇I · d|`; returns `(score, x0, y0)` in level-0 pixels.
#[allow(clippy::too_many_arguments)]
#[inline]
fn best_in(
    level: &PyramidLevel,
    thresholds: &ThresholdMap,
    shift: usize,
    factor: f32,
    (x0, x1, y0, y1): (usize, usize, usize, usize),
    dir: (f32, f32),
) -> Option<(f32, usize, usize)> {
    let w = level.width();
    let pixels = level.pixels();
    let mut best: Option<(f32, usize, usize)> = None;
    for y in y0..y1 {
        let row = &pixels[y * w..(y + 1) * w];
        for (x, p) in row.iter().enumerate().take(x1).skip(x0) {
            let (fx, fy) = (x << shift, y << shift);
            if p[GRAD_SQUARED] > factor * thresholds.at(fx, fy) {
                let score = (p[GRAD_X] * dir.0 + p[GRAD_Y] * dir.1).abs();
                if best.is_none_or(|b| score > b.0) {
                    best = Some((score, fx, fy));
                }
            }
        }
    }
    best
}

/// One selection pass with block size `pot` into `out` (cleared first).
///
/// The rows of `4p` blocks go in parallel. Each block draws its random directions from one
/// seeded stream in raster order, and how many it draws depends only on the block geometry,
/// so the stream is drawn first and every row reads its own stretch of it: the same
/// directions, and so the same points, as one pass in raster order, on any number of threads.
fn select_with_block(
    (l0, l1, l2): (&PyramidLevel, &PyramidLevel, &PyramidLevel),
    thresholds: &ThresholdMap,
    candidates: &Candidates,
    pot: usize,
    config: &SelectionConfig,
    bufs: &mut PassBuffers,
) {
    let (w, h) = (l0.width(), l0.height());
    let (lo, hi_x, hi_y) = (SELECTION_BORDER, w - SELECTION_BORDER, h - SELECTION_BORDER);
    let p4 = 4 * pot;
    let blocks = Blocks {
        pot,
        x_range: (lo, hi_x),
    };
    let PassBuffers {
        selected: out,
        draws,
        rows,
        offsets,
        row_points,
        row_keys,
    } = bufs;
    rows.clear();
    rows.extend((lo..hi_y).step_by(p4));
    offsets.clear();
    offsets.push(0);
    for &y4 in rows.iter() {
        let y4e = (y4 + p4).min(hi_y);
        let last = offsets.last().copied().unwrap_or(0);
        offsets.push(last + blocks.row_draws(y4, y4e));
    }
    let mut rng = XorShift::new(config.seed);
    draws.clear();
    #[allow(clippy::cast_possible_truncation)]
    draws.extend((0..offsets.last().copied().unwrap_or(0)).map(|_| rng.below(DIRECTIONS) as u8));
    let context = BlockPass {
        directions: direction_table(),
        levels: (l1, l2),
        thresholds,
        candidates,
        blocks,
        dw1: config.downweight_per_level,
    };
    let (draws, rows, offsets) = (&*draws, &*rows, &*offsets);
    let n = rows.len();
    if row_points.len() < n {
        row_points.resize_with(n, Vec::new);
        row_keys.resize_with(n, Vec::new);
    }
    row_points[..n]
        .par_iter_mut()
        .zip(row_keys[..n].par_iter_mut())
        .enumerate()
        .for_each(|(r, (row_out, keys))| {
            row_out.clear();
            let y4 = rows[r];
            let y4e = (y4 + p4).min(hi_y);
            let stream = &mut draws[offsets[r]..offsets[r + 1]].iter();
            context.row(y4, y4e, stream, keys, row_out);
        });
    out.clear();
    for row in &row_points[..n] {
        out.extend_from_slice(row);
    }
    out.sort_unstable_by_key(|p| (p.y, p.x));
}

/// The buffers of [`select_with_block`], kept between passes and calls: the selected points,
/// the drawn directions, the rows of `4p` blocks with their stretches of the draws, and each
/// row's points and score keys (rows fill them in parallel).
#[derive(Debug, Clone, Default)]
struct PassBuffers {
    selected: Vec<SelectedPixel>,
    draws: Vec<u8>,
    rows: Vec<usize>,
    offsets: Vec<usize>,
    row_points: Vec<Vec<SelectedPixel>>,
    row_keys: Vec<Vec<i32>>,
}

/// The block grid of one pass: side `pot` and its doubles, columns `x_range`.
#[derive(Debug, Clone, Copy)]
struct Blocks {
    pot: usize,
    x_range: (usize, usize),
}

impl Blocks {
    /// How many directions the row of `4p` blocks spanning rows `y4 .. y4e` draws: one per
    /// `4p`, `2p` and `p` block.
    fn row_draws(&self, y4: usize, y4e: usize) -> usize {
        let (p1, p2, p4) = (self.pot, 2 * self.pot, 4 * self.pot);
        let (lo, hi_x) = self.x_range;
        let mut n = 0;
        for x4 in (lo..hi_x).step_by(p4) {
            n += 1;
            let x4e = (x4 + p4).min(hi_x);
            for y2 in (y4..y4e).step_by(p2) {
                for x2 in (x4..x4e).step_by(p2) {
                    let (x2e, y2e) = ((x2 + p2).min(x4e), (y2 + p2).min(y4e));
                    n += 1 + (y2..y2e).step_by(p1).len() * (x2..x2e).step_by(p1).len();
                }
            }
        }
        n
    }
}

/// The unit vectors of the [`DIRECTIONS`] gradient directions, evenly spaced.
fn direction_table() -> [(f32, f32); DIRECTIONS] {
    std::array::from_fn(|k| {
        #[allow(clippy::cast_precision_loss)]
        let angle = std::f32::consts::TAU * k as f32 / DIRECTIONS as f32;
        (angle.cos(), angle.sin())
    })
}

/// What one row of `4p` blocks reads.
struct BlockPass<'a> {
    directions: [(f32, f32); DIRECTIONS],
    levels: (&'a PyramidLevel, &'a PyramidLevel),
    thresholds: &'a ThresholdMap,
    candidates: &'a Candidates,
    blocks: Blocks,
    dw1: f32,
}

impl BlockPass<'_> {
    /// The points of the row of `4p` blocks spanning rows `y4 .. y4e` into `out`, its
    /// directions read from `stream` in raster order of the blocks.
    fn row(
        &self,
        y4: usize,
        y4e: usize,
        stream: &mut std::slice::Iter<'_, u8>,
        keys: &mut Vec<i32>,
        out: &mut Vec<SelectedPixel>,
    ) {
        let mut next = || self.directions[usize::from(stream.next().copied().unwrap_or(0))];
        let (l1, l2) = self.levels;
        let (dw1, thresholds) = (self.dw1, self.thresholds);
        let dw2 = dw1 * dw1;
        let pot = self.blocks.pot;
        let (p1, p2, p4) = (pot, 2 * pot, 4 * pot);
        let (lo, hi_x) = self.blocks.x_range;
        let to_u32 = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
        for x4 in (lo..hi_x).step_by(p4) {
            let mut found4 = false;
            let dir4 = next();
            let x4e = (x4 + p4).min(hi_x);
            for y2 in (y4..y4e).step_by(p2) {
                for x2 in (x4..x4e).step_by(p2) {
                    let mut found2 = false;
                    let dir2 = next();
                    let (x2e, y2e) = ((x2 + p2).min(x4e), (y2 + p2).min(y4e));
                    for y1 in (y2..y2e).step_by(p1) {
                        for x1 in (x2..x2e).step_by(p1) {
                            let dir1 = next();
                            let rect = (x1, (x1 + p1).min(x2e), y1, (y1 + p1).min(y2e));
                            if let Some((x, y)) = self.candidates.best_in(rect, dir1, keys) {
                                out.push(SelectedPixel {
                                    x: to_u32(x),
                                    y: to_u32(y),
                                    block_factor: 1,
                                });
                                found2 = true;
                            }
                        }
                    }
                    if !found2 {
                        let rect = (x2.div_ceil(2), x2e / 2, y2.div_ceil(2), y2e / 2);
                        if let Some((_, x, y)) = best_in(l1, thresholds, 1, dw1, rect, dir2) {
                            out.push(SelectedPixel {
                                x: to_u32(x),
                                y: to_u32(y),
                                block_factor: 2,
                            });
                            found2 = true;
                        }
                    }
                    found4 |= found2;
                }
            }
            if !found4 {
                let rect = (x4.div_ceil(4), x4e / 4, y4.div_ceil(4), y4e / 4);
                if let Some((_, x, y)) = best_in(l2, thresholds, 2, dw2, rect, dir4) {
                    out.push(SelectedPixel {
                        x: to_u32(x),
                        y: to_u32(y),
                        block_factor: 4,
                    });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pinhole;

    fn camera() -> Pinhole {
        Pinhole::new(500.0, 500.0, 319.5, 239.5, 640, 480).unwrap()
    }

    fn noise_image(seed: u64) -> Vec<f32> {
        let mut rng = XorShift::new(seed);
        // Smooth-ish random texture: a sum of a few sinusoids plus noise.
        (0..640 * 480)
            .map(|i| {
                let (x, y) = ((i % 640) as f32, (i / 640) as f32);
                let n = (rng.next() >> 56) as f32 / 8.0;
                128.0
                    + 50.0 * (x * 0.21).sin() * (y * 0.17).cos()
                    + 30.0 * (x * 0.05 + y * 0.09).sin()
                    + n
            })
            .collect()
    }

    #[test]
    fn selects_the_target_count_deterministically() {
        let p = Pyramid::from_f32(&camera(), &noise_image(1)).unwrap();
        let config = SelectionConfig::default();
        let a = select_pixels(&p, &config).unwrap();
        let b = select_pixels(&p, &config).unwrap();
        assert_eq!(a.len(), 2000);
        assert_eq!(a, b);
        assert!(a.windows(2).all(|w| (w[0].y, w[0].x) < (w[1].y, w[1].x)));
        assert!(
            a.iter()
                .all(|s| (s.x as usize) >= SELECTION_BORDER
                    && (s.x as usize) < 640 - SELECTION_BORDER)
        );
        let small = select_pixels(
            &p,
            &SelectionConfig {
                target_points: 300,
                ..config
            },
        )
        .unwrap();
        assert_eq!(small.len(), 300);
    }

    #[test]
    fn selected_pixels_have_strong_gradients() {
        let p = Pyramid::from_f32(&camera(), &noise_image(2)).unwrap();
        let sel = select_pixels(&p, &SelectionConfig::default()).unwrap();
        let l0 = p.level(0).unwrap();
        let mean_all: f32 =
            l0.pixels().iter().map(|q| q[GRAD_SQUARED]).sum::<f32>() / (640.0 * 480.0);
        let level1: Vec<_> = sel.iter().filter(|s| s.block_factor == 1).collect();
        let mean_sel: f32 = level1
            .iter()
            .map(|s| l0.pixels()[s.y as usize * 640 + s.x as usize][GRAD_SQUARED])
            .sum::<f32>()
            / level1.len() as f32;
        assert!(mean_sel > 1.5 * mean_all, "{mean_sel} vs {mean_all}");
    }

    #[test]
    fn falls_back_to_coarser_levels_in_flat_regions() {
        // Left half strongly textured, right half a gentle ramp: the right half can only be
        // covered through the coarser levels (or not at all).
        let img: Vec<f32> = (0..640 * 480)
            .map(|i| {
                let (x, y) = ((i % 640) as f32, (i / 640) as f32);
                if x < 320.0 {
                    128.0 + 60.0 * (x * 0.7).sin() * (y * 0.6).cos()
                } else {
                    100.0 + 0.02 * x
                }
            })
            .collect();
        let p = Pyramid::from_f32(&camera(), &img).unwrap();
        let sel = select_pixels(&p, &SelectionConfig::default()).unwrap();
        assert!(sel.iter().filter(|s| s.x < 300).count() > sel.len() * 9 / 10);
    }

    #[test]
    fn blank_image_is_an_error() {
        let p = Pyramid::from_f32(&camera(), &vec![77.0; 640 * 480]).unwrap();
        assert!(matches!(
            select_pixels(&p, &SelectionConfig::default()),
            Err(VoError::NotEnoughTexture { found: 0, .. })
        ));
        let bad = SelectionConfig {
            target_points: 0,
            ..SelectionConfig::default()
        };
        assert!(select_pixels(&p, &bad).is_err());
    }

    /// One pass in raster order with the directions drawn as the blocks are visited: the
    /// plain form of [`select_with_block`] (test-only), every block scanned pixel by pixel.
    fn serial_pass(
        (l0, l1, l2): (&PyramidLevel, &PyramidLevel, &PyramidLevel),
        thresholds: &ThresholdMap,
        pot: usize,
        config: &SelectionConfig,
    ) -> Vec<SelectedPixel> {
        let directions = direction_table();
        let mut rng = XorShift::new(config.seed);
        let (w, h) = (l0.width(), l0.height());
        let (lo, hi_x, hi_y) = (SELECTION_BORDER, w - SELECTION_BORDER, h - SELECTION_BORDER);
        let dw1 = config.downweight_per_level;
        let (p1, p2, p4) = (pot, 2 * pot, 4 * pot);
        let mut out = Vec::new();
        let mut push = |(x, y): (usize, usize), f: u8| {
            out.push(SelectedPixel {
                x: x as u32,
                y: y as u32,
                block_factor: f,
            });
        };
        for y4 in (lo..hi_y).step_by(p4) {
            for x4 in (lo..hi_x).step_by(p4) {
                let mut found4 = false;
                let dir4 = directions[rng.below(DIRECTIONS)];
                let (x4e, y4e) = ((x4 + p4).min(hi_x), (y4 + p4).min(hi_y));
                for y2 in (y4..y4e).step_by(p2) {
                    for x2 in (x4..x4e).step_by(p2) {
                        let mut found2 = false;
                        let dir2 = directions[rng.below(DIRECTIONS)];
                        let (x2e, y2e) = ((x2 + p2).min(x4e), (y2 + p2).min(y4e));
                        for y1 in (y2..y2e).step_by(p1) {
                            for x1 in (x2..x2e).step_by(p1) {
                                let dir1 = directions[rng.below(DIRECTIONS)];
                                let rect = (x1, (x1 + p1).min(x2e), y1, (y1 + p1).min(y2e));
                                if let Some((_, x, y)) = best_in(l0, thresholds, 0, 1.0, rect, dir1)
                                {
                                    push((x, y), 1);
                                    found2 = true;
                                }
                            }
                        }
                        if !found2 {
                            let rect = (x2.div_ceil(2), x2e / 2, y2.div_ceil(2), y2e / 2);
                            if let Some((_, x, y)) = best_in(l1, thresholds, 1, dw1, rect, dir2) {
                                push((x, y), 2);
                                found2 = true;
                            }
                        }
                        found4 |= found2;
                    }
                }
                if !found4 {
                    let rect = (x4.div_ceil(4), x4e / 4, y4.div_ceil(4), y4e / 4);
                    if let Some((_, x, y)) = best_in(l2, thresholds, 2, dw1 * dw1, rect, dir4) {
                        push((x, y), 4);
                    }
                }
            }
        }
        out.sort_unstable_by_key(|p| (p.y, p.x));
        out
    }

    #[test]
    fn the_parallel_pass_selects_what_the_serial_pass_does_on_any_thread_count() {
        // Textured left half, gentle ramp on the right: every block factor occurs.
        let img: Vec<f32> = noise_image(3)
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                if i % 640 < 320 {
                    v
                } else {
                    (i % 640) as f32 * 0.05
                }
            })
            .collect();
        let p = Pyramid::from_f32(&camera(), &img).unwrap();
        let config = SelectionConfig::default();
        let [l0, l1, l2, ..] = p.levels() else {
            panic!("three levels")
        };
        let mut thresholds = ThresholdMap::default();
        thresholds.compute(l0, &config);
        let mut candidates = Candidates::default();
        candidates.compute(l0, &thresholds);
        let mut factors = std::collections::BTreeSet::new();
        for pot in [1, 3, 7, 12] {
            let want = serial_pass((l0, l1, l2), &thresholds, pot, &config);
            factors.extend(want.iter().map(|s| s.block_factor));
            for threads in [1, 3] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut bufs = PassBuffers::default();
                pool.install(|| {
                    select_with_block(
                        (l0, l1, l2),
                        &thresholds,
                        &candidates,
                        pot,
                        &config,
                        &mut bufs,
                    );
                });
                assert_eq!(bufs.selected, want, "pot {pot}, {threads} threads");
            }
        }
        assert_eq!(factors.into_iter().collect::<Vec<_>>(), [1, 2, 4]);
    }
}
