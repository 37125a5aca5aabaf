//! Frames seen while the system initialises, kept so that they get poses once a map exists.
//!
//! DSO gives no pose to the frames between the initialiser's first frame and the one that
//! completes it (7 to 30 frames on our renders), so every run starts incomplete. We keep them,
//! quantised to 1/128 of an intensity level in `u16` (a quarter of the `f32` pyramid's
//! level-0 memory), and track each against the first keyframe once the map is made. The
//! backlog is bounded: only the newest [`InitBacklog::capacity`] frames are kept.

use std::collections::VecDeque;

/// Quantisation step: `value · SCALE` rounded into a `u16` (0 to 511.99 intensity units).
const SCALE: f32 = 128.0;

/// One frame waiting for a map.
#[derive(Debug, Clone, PartialEq)]
pub struct PendingFrame {
    /// Index of the frame in the input stream.
    pub index: usize,
    /// Exposure time, seconds (1 when unknown).
    pub exposure: f64,
    pixels: Vec<u16>,
}

impl PendingFrame {
    /// The frame's intensities, back in `f32` (within `1 / 256` of the input, inputs outside
    /// 0–511.99 clamped).
    #[must_use]
    pub fn image(&self) -> Vec<f32> {
        self.pixels.iter().map(|&q| f32::from(q) / SCALE).collect()
    }
}

/// The bounded backlog of frames seen during initialisation.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InitBacklog {
    frames: VecDeque<PendingFrame>,
    capacity: usize,
}

impl InitBacklog {
    /// An empty backlog that keeps at most `capacity` frames.
    #[must_use]
    pub fn new(capacity: usize) -> Self {
        Self {
            frames: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    /// Frames kept at most.
    #[must_use]
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Frames kept now.
    #[must_use]
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no frame is kept.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Keeps frame `index` (finite intensities, as the pyramid has checked), dropping the
    /// oldest when full.
    pub fn push(&mut self, index: usize, exposure: f64, image: &[f32]) {
        if self.capacity == 0 {
            return;
        }
        let mut pixels = if self.frames.len() == self.capacity {
            // Reuse the oldest frame's buffer: no allocation once the backlog is full.
            self.frames
                .pop_front()
                .map(|f| f.pixels)
                .unwrap_or_default()
        } else {
            Vec::with_capacity(image.len())
        };
        pixels.clear();
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        pixels.extend(
            image
                .iter()
                .map(|&v| (v * SCALE).round().clamp(0.0, f32::from(u16::MAX)) as u16),
        );
        self.frames.push_back(PendingFrame {
            index,
            exposure,
            pixels,
        });
    }

    /// Takes every kept frame, oldest first, leaving the backlog empty.
    pub fn take(&mut self) -> Vec<PendingFrame> {
        self.frames.drain(..).collect()
    }

    /// Forgets every kept frame.
    pub fn clear(&mut self) {
        self.frames.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_come_back_within_the_quantisation_step() {
        let mut b = InitBacklog::new(4);
        let image: Vec<f32> = (0..1000).map(|i| i as f32 * 0.2571).collect();
        b.push(7, 0.01, &image);
        let f = b.take().pop().unwrap();
        assert_eq!(f.index, 7);
        for (a, e) in f.image().iter().zip(&image) {
            let expected = e.min(511.99);
            assert!((a - expected).abs() <= 0.5 / SCALE + 1e-4, "{a} vs {e}");
        }
        assert!(b.is_empty());
    }

    #[test]
    fn the_backlog_keeps_the_newest_frames_only() {
        let mut b = InitBacklog::new(3);
        for i in 0..5 {
            b.push(i, 1.0, &[i as f32; 4]);
        }
        assert_eq!(b.len(), 3);
        let kept: Vec<usize> = b.take().iter().map(|f| f.index).collect();
        assert_eq!(kept, vec![2, 3, 4]);
        let mut none = InitBacklog::new(0);
        none.push(0, 1.0, &[1.0]);
        assert!(none.is_empty());
    }

    #[test]
    fn out_of_range_values_are_clamped_not_wrapped() {
        let mut b = InitBacklog::new(1);
        b.push(0, 1.0, &[-5.0, 600.0]);
        let img = b.take()[0].image();
        assert_eq!(img[0], 0.0);
        assert!((img[1] - 511.99).abs() < 0.01);
    }
}
