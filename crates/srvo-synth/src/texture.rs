//! Mip-mapped, wrap-addressed grey textures with trilinear sampling.

use crate::error::{Result, SynthError};

/// A grey texture and its mip chain (each level about half the size of the one before, an area
/// average that keeps the wrap period; see `downsample`). Addressing wraps in both directions;
/// the level of a footprint is `log2` of it, as if every level halved exactly (at odd sizes a
/// level's texels are a little smaller than that, so slightly sharper).
///
/// Texture coordinates are in level-0 texels, with texel `i` centred at `i + 0.5`.
#[derive(Debug, Clone)]
pub struct Texture {
    levels: Vec<Level>,
}

#[derive(Debug, Clone)]
struct Level {
    width: usize,
    height: usize,
    /// Level-0 texels per texel of this level along x and y (`2^level` for power-of-two
    /// sizes), fixed at construction so that a sample does not divide the sizes again.
    texel: (f32, f32),
    data: Vec<f32>,
}

impl Texture {
    /// Builds a texture from row-major values (any range; the renderer multiplies them in).
    ///
    /// # Errors
    /// [`SynthError::InvalidTexture`] (index 0; the scene renumbers) for an empty or mis-sized
    /// buffer or non-finite values.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        let bad = |reason: String| SynthError::InvalidTexture { index: 0, reason };
        if width == 0 || height == 0 || width.checked_mul(height) != Some(data.len()) {
            return Err(bad(format!(
                "{} values for a {width}x{height} texture",
                data.len()
            )));
        }
        if !data.iter().all(|v| v.is_finite()) {
            return Err(bad("non-finite texel".into()));
        }
        let mut levels = vec![Level {
            width,
            height,
            texel: (1.0, 1.0),
            data,
        }];
        while let Some(last) = levels.last() {
            if last.width == 1 && last.height == 1 {
                break;
            }
            let next = downsample(last, width, height);
            levels.push(next);
        }
        Ok(Self { levels })
    }

    /// Width of level 0.
    #[must_use]
    pub fn width(&self) -> usize {
        self.levels[0].width
    }

    /// Height of level 0.
    #[must_use]
    pub fn height(&self) -> usize {
        self.levels[0].height
    }

    /// Trilinear sample at `(u, v)` (level-0 texels) for a footprint of `footprint` texels.
    #[must_use]
    #[inline]
    pub fn sample(&self, u: f32, v: f32, footprint: f32) -> f32 {
        let lod = footprint.max(1.0).log2();
        #[allow(clippy::cast_precision_loss)]
        let max_lod = (self.levels.len() - 1) as f32;
        let lod = lod.min(max_lod);
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let l0 = lod.floor() as usize;
        let frac = lod - lod.floor();
        let a = self.bilinear(l0, u, v);
        if frac < 1e-4 || l0 + 1 >= self.levels.len() {
            return a;
        }
        let b = self.bilinear(l0 + 1, u, v);
        a + frac * (b - a)
    }

    #[inline]
    fn bilinear(&self, level: usize, u: f32, v: f32) -> f32 {
        let lvl = &self.levels[level];
        let (sx, sy) = lvl.texel;
        let x = u / sx - 0.5;
        let y = v / sy - 0.5;
        let (xf, yf) = (x.floor(), y.floor());
        let (fx, fy) = (x - xf, y - yf);
        #[allow(clippy::cast_possible_truncation, clippy::cast_possible_wrap)]
        let (w, h) = (lvl.width as i64, lvl.height as i64);
        #[allow(clippy::cast_possible_truncation)]
        let (xi, yi) = (xf as i64, yf as i64);
        #[allow(clippy::cast_sign_loss, clippy::cast_possible_truncation)]
        let idx = |xx: i64, yy: i64| (yy.rem_euclid(h) * w + xx.rem_euclid(w)) as usize;
        let d = &lvl.data;
        let p00 = d[idx(xi, yi)];
        let p10 = d[idx(xi + 1, yi)];
        let p01 = d[idx(xi, yi + 1)];
        let p11 = d[idx(xi + 1, yi + 1)];
        let top = p00 + fx * (p10 - p00);
        let bottom = p01 + fx * (p11 - p01);
        top + fy * (bottom - top)
    }
}

/// The next mip level: `⌈w/2⌉ × ⌈h/2⌉` texels, each the area average of the span of `src` it
/// covers (`w / ⌈w/2⌉` texels per axis, fractional at odd sizes, wrapping like the
/// addressing). Every level so spans exactly the texture's period: a plain 2×2 average of an
/// odd-sized level would drop a texel, so that level's wrap period would differ from level 0's
/// and, one repetition of the texture after another, its content would drift away from the
/// finer levels' (by `k` texels after `k` repetitions); trilinear blending of two such levels
/// then moves the texture's content when the footprint changes between frames.
/// `base_width × base_height` is level 0's size, for the new level's texel size.
fn downsample(src: &Level, base_width: usize, base_height: usize) -> Level {
    let width = src.width.div_ceil(2).max(1);
    let height = src.height.div_ceil(2).max(1);
    let rows = reduce_axis(&src.data, src.width, src.height, width, true);
    let data = reduce_axis(&rows, width, src.height, height, false);
    #[allow(clippy::cast_precision_loss)]
    let texel = (
        base_width as f32 / width as f32,
        base_height as f32 / height as f32,
    );
    Level {
        width,
        height,
        texel,
        data,
    }
}

/// Area-average resampling of one axis of a row-major `w × h` buffer to `n` texels along it
/// (`horizontal`: along rows, to `n × h`; else along columns, to `w × n`), wrapping.
#[allow(
    clippy::cast_precision_loss,
    clippy::cast_possible_truncation,
    clippy::cast_sign_loss
)]
fn reduce_axis(data: &[f32], w: usize, h: usize, n: usize, horizontal: bool) -> Vec<f32> {
    let len = if horizontal { w } else { h };
    let span = len as f64 / n as f64;
    // Per output texel: (source index, weight) pairs, weights summing to 1.
    let taps: Vec<Vec<(usize, f32)>> = (0..n)
        .map(|j| {
            let (a, b) = (j as f64 * span, (j + 1) as f64 * span);
            let mut out = Vec::new();
            let mut k = a.floor();
            while k < b {
                let overlap = (k + 1.0).min(b) - k.max(a);
                if overlap > 1e-12 {
                    out.push(((k as usize) % len, (overlap / span) as f32));
                }
                k += 1.0;
            }
            out
        })
        .collect();
    let (ow, oh) = if horizontal { (n, h) } else { (w, n) };
    let mut out = vec![0.0; ow * oh];
    for y in 0..oh {
        for x in 0..ow {
            let j = if horizontal { x } else { y };
            out[y * ow + x] = taps[j]
                .iter()
                .map(|&(k, wt)| {
                    let (sx, sy) = if horizontal { (k, y) } else { (x, k) };
                    wt * data[sy * w + sx]
                })
                .sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_texture_samples_constant() {
        let t = Texture::new(8, 4, vec![0.25; 32]).unwrap();
        for (u, v, f) in [(0.0, 0.0, 1.0), (-3.7, 11.2, 5.0), (100.0, -50.0, 1000.0)] {
            assert!((t.sample(u, v, f) - 0.25).abs() < 1e-6);
        }
    }

    #[test]
    fn wraps_and_hits_texel_centres() {
        let data: Vec<f32> = (0..16).map(|i| i as f32).collect();
        let t = Texture::new(4, 4, data).unwrap();
        assert!((t.sample(1.5, 2.5, 1.0) - 9.0).abs() < 1e-6);
        assert!((t.sample(1.5 + 4.0, 2.5 - 8.0, 1.0) - 9.0).abs() < 1e-6);
        // Far away the texture averages out.
        assert!((t.sample(1.0, 1.0, 64.0) - 7.5).abs() < 1e-5);
    }

    /// Odd sizes (a 191-row photo): every level must repeat with level 0's period, or the
    /// coarse levels' content drifts by a texel per repetition and a trilinear sample moves
    /// when the footprint changes (a plain 2×2 average gave a 95-row level 1, period 190).
    #[test]
    fn coarse_levels_keep_the_period_of_odd_sizes() {
        let (w, h) = (7, 191);
        let data: Vec<f32> = (0..w * h)
            .map(|i| ((i % w) as f32 * 0.9).sin() + ((i / w) as f32 * 0.37).cos())
            .collect();
        let t = Texture::new(w, h, data).unwrap();
        for footprint in [1.0, 2.0, 3.0, 6.0, 12.0] {
            for (u, v) in [(2.3, 17.8), (5.1, 120.4)] {
                let here = t.sample(u, v, footprint);
                for k in [1.0, 5.0, 12.0] {
                    let there = t.sample(u + k * w as f32, v + k * h as f32, footprint);
                    assert!(
                        (here - there).abs() < 1e-3,
                        "footprint {footprint}, {k} periods on: {here} vs {there}"
                    );
                }
            }
        }
        // The coarsest level is still the mean.
        let mean = t.levels[0].data.iter().sum::<f32>() / (w * h) as f32;
        assert!((t.sample(0.0, 0.0, 1e6) - mean).abs() < 1e-4);
    }

    #[test]
    fn rejects_bad_buffers() {
        assert!(Texture::new(2, 2, vec![0.0; 3]).is_err());
        assert!(Texture::new(1, 1, vec![f32::NAN]).is_err());
    }
}
