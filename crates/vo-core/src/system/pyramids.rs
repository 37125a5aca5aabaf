//! The pyramids the odometry no longer uses, kept for the next frames: a frame's pyramid is a
//! spare one refilled, not a new allocation (6.5–8 MB at 640×480, faulted in page by page).

use crate::camera::Pinhole;
use crate::error::Result;
use crate::pyramid::Pyramid;

/// Most unused pyramids kept: two keyframes can leave the window at once, and none on the
/// next keyframe.
const MAX_SPARE_PYRAMIDS: usize = 3;

/// Spare pyramids (frames that did not become keyframes, lost frames, marginalised
/// keyframes) and the pixel buffers of compacted keyframes ([`Pyramid::compact_into`]), which
/// a compact spare takes back when it is refilled.
#[derive(Debug, Default)]
pub(super) struct PyramidRecycler {
    spares: Vec<Pyramid>,
    pixels: Vec<Vec<[f32; 4]>>,
}

impl PyramidRecycler {
    /// The pyramid of `image` (of `camera`'s size), in a spare's buffers when there is one.
    pub(super) fn pyramid_of(&mut self, camera: &Pinhole, image: &[f32]) -> Result<Pyramid> {
        match self.spares.pop() {
            Some(mut p) => {
                p.refill_f32_pooled(camera, image, &mut self.pixels)?;
                Ok(p)
            }
            None => Pyramid::from_f32(camera, image),
        }
    }

    /// Keeps `pyramid` for a later frame (dropped past [`MAX_SPARE_PYRAMIDS`]).
    pub(super) fn give_back(&mut self, pyramid: Pyramid) {
        if self.spares.len() < MAX_SPARE_PYRAMIDS {
            self.spares.push(pyramid);
        }
    }

    /// Compacts `pyramid` ([`Pyramid::compact`]), keeping at most one pyramid's worth of the
    /// pixel buffers it drops.
    pub(super) fn compact(&mut self, pyramid: &mut Pyramid) {
        pyramid.compact_into(&mut self.pixels);
        let levels = pyramid.num_levels();
        if self.pixels.len() > levels {
            self.pixels
                .sort_unstable_by_key(|b| std::cmp::Reverse(b.capacity()));
            self.pixels.truncate(levels);
        }
    }
}
