//! Mip-mapped, wrap-addressed grey textures with trilinear sampling.

use crate::error::{Result, SynthError};

/// A grey texture and its 2×2 box-filtered mip chain. Addressing wraps in both directions.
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
            data,
        }];
        while let Some(last) = levels.last() {
            if last.width == 1 && last.height == 1 {
                break;
            }
            let next = downsample(last);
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
        #[allow(clippy::cast_precision_loss, clippy::cast_possible_wrap)]
        let scale = (1_i32 << level) as f32;
        let x = u / scale - 0.5;
        let y = v / scale - 0.5;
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

fn downsample(src: &Level) -> Level {
    let width = (src.width / 2).max(1);
    let height = (src.height / 2).max(1);
    let mut data = vec![0.0; width * height];
    for y in 0..height {
        for x in 0..width {
            let mut sum = 0.0;
            let mut count = 0.0;
            for dy in 0..2 {
                for dx in 0..2 {
                    let sx = (2 * x + dx).min(src.width - 1);
                    let sy = (2 * y + dy).min(src.height - 1);
                    sum += src.data[sy * src.width + sx];
                    count += 1.0;
                }
            }
            data[y * width + x] = sum / count;
        }
    }
    Level {
        width,
        height,
        data,
    }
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

    #[test]
    fn rejects_bad_buffers() {
        assert!(Texture::new(2, 2, vec![0.0; 3]).is_err());
        assert!(Texture::new(1, 1, vec![f32::NAN]).is_err());
    }
}
