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

/// Squared gradient thresholds per block, with the block lookup per column and row.
#[derive(Debug, Clone)]
struct ThresholdMap {
    blocks_x: usize,
    /// Squared, smoothed thresholds, row-major over blocks.
    squared: Vec<f32>,
    block_of_column: Vec<u32>,
    block_of_row: Vec<u32>,
}

impl ThresholdMap {
    fn new(level0: &PyramidLevel, config: &SelectionConfig) -> Self {
        let (w, h, b) = (level0.width(), level0.height(), config.threshold_block);
        let (bx, by) = (w.div_ceil(b), h.div_ceil(b));
        let bins = config.histogram_max + 1;
        let mut raw = vec![0.0f32; bx * by];
        let mut hist = vec![0u32; bins];
        let pixels = level0.pixels();
        #[allow(clippy::cast_precision_loss)]
        let clamp = config.histogram_max as f32;
        for j in 0..by {
            for i in 0..bx {
                hist.iter_mut().for_each(|c| *c = 0);
                let (x0, x1) = (i * b, ((i + 1) * b).min(w));
                for y in j * b..((j + 1) * b).min(h) {
                    for p in &pixels[y * w + x0..y * w + x1] {
                        // Truncation is the binning.
                        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                        let bin = p[GRAD_SQUARED].sqrt().min(clamp) as usize;
                        hist[bin] += 1;
                    }
                }
                raw[j * bx + i] =
                    quantile_bin(&hist, config.histogram_quantile) + config.threshold_offset;
            }
        }
        let mut squared = vec![0.0f32; bx * by];
        for j in 0..by {
            for i in 0..bx {
                let (mut sum, mut n) = (0.0f32, 0.0f32);
                for jj in j.saturating_sub(1)..(j + 2).min(by) {
                    for ii in i.saturating_sub(1)..(i + 2).min(bx) {
                        sum += raw[jj * bx + ii];
                        n += 1.0;
                    }
                }
                let t = sum / n;
                squared[j * bx + i] = t * t;
            }
        }
        #[allow(clippy::cast_possible_truncation)]
        let block_of_column = (0..w).map(|x| (x / b) as u32).collect();
        #[allow(clippy::cast_possible_truncation)]
        let block_of_row = (0..h).map(|y| (y / b) as u32).collect();
        Self {
            blocks_x: bx,
            squared,
            block_of_column,
            block_of_row,
        }
    }

    #[inline]
    fn at(&self, x: usize, y: usize) -> f32 {
        self.squared
            [self.block_of_row[y] as usize * self.blocks_x + self.block_of_column[x] as usize]
    }
}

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
/// has enough texture, fewer otherwise.
///
/// # Errors
/// [`VoError::InvalidArgument`] for an invalid config; [`VoError::NotEnoughTexture`] when fewer
/// than [`MIN_SELECTED_POINTS`] pixels pass the threshold (a blank image).
pub fn select_pixels(pyramid: &Pyramid, config: &SelectionConfig) -> Result<Vec<SelectedPixel>> {
    config.validate()?;
    let levels = pyramid.levels();
    let [l0, l1, l2, ..] = levels else {
        return Err(VoError::InvalidArgument(format!(
            "pixel selection needs 3 pyramid levels, got {}",
            levels.len()
        )));
    };
    let thresholds = ThresholdMap::new(l0, config);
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
    let mut selected;
    let mut rounds = 0;
    loop {
        selected = select_with_block(l0, l1, l2, &thresholds, pot, config);
        #[allow(clippy::cast_precision_loss)]
        let have = selected.len() as f64;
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

/// One selection pass with block size `pot`.
fn select_with_block(
    l0: &PyramidLevel,
    l1: &PyramidLevel,
    l2: &PyramidLevel,
    thresholds: &ThresholdMap,
    pot: usize,
    config: &SelectionConfig,
) -> Vec<SelectedPixel> {
    let directions: [(f32, f32); DIRECTIONS] = std::array::from_fn(|k| {
        #[allow(clippy::cast_precision_loss)]
        let angle = std::f32::consts::TAU * k as f32 / DIRECTIONS as f32;
        (angle.cos(), angle.sin())
    });
    let mut rng = XorShift::new(config.seed);
    let (w, h) = (l0.width(), l0.height());
    let (lo, hi_x, hi_y) = (SELECTION_BORDER, w - SELECTION_BORDER, h - SELECTION_BORDER);
    let dw1 = config.downweight_per_level;
    let dw2 = dw1 * dw1;
    let mut out = Vec::new();
    let (p1, p2, p4) = (pot, 2 * pot, 4 * pot);
    let to_u32 = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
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
                            if let Some((_, x, y)) = best_in(l0, thresholds, 0, 1.0, rect, dir1) {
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
    out.sort_unstable_by_key(|p| (p.y, p.x));
    out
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
}
