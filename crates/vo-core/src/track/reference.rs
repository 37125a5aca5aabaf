//! The reference (keyframe) side of the tracker: its points per pyramid level.
//!
//! Level 0 uses the given points; a coarser level averages the inverse depths of the points
//! falling into each of its pixels (DSO's pooled depth map). The coarsest level's map is then
//! dilated once (DSO's `makeCoarseDepthL0` dilates every level; here only the coarsest,
//! `DILATED_LEVELS`): 4299 points instead of 1686 on the rendered room (80×60 level, 2000
//! level-0 points), so more residuals where the tracker's pose-only warm-up starts
//! ([`crate::track::lm`]).

use crate::camera::Pinhole;
use crate::coarse::CoarsePoints;
use crate::error::{Result, VoError};
use crate::pyramid::Pyramid;

use super::MIN_TRACK_POINTS;

/// The pooled inverse-depth grids [`TrackingReference::rebuild`] fills per coarse level, kept
/// between rebuilds.
#[derive(Debug, Clone, Default)]
pub struct ReferenceScratch {
    cells: Vec<(f64, u32)>,
    dilated: Vec<(f64, u32)>,
}

/// The reference (keyframe) side: its points per pyramid level.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingReference {
    /// The camera of each level, finest first (the tracker's LM reads them per level).
    pub(super) cameras: Vec<Pinhole>,
    /// The points of each level, finest first.
    pub(super) levels: Vec<CoarsePoints>,
    /// Mean inverse depth of the level-0 points (the scale of the LM step norm).
    pub(super) mean_inverse_depth: f64,
    num_given: usize,
}

impl TrackingReference {
    /// Reference points at level-0 pixels `points` (x, y) of `reference` with
    /// `inverse_depths` (1 / z, z along the optical axis).
    ///
    /// Points whose intensity cannot be sampled (within one pixel of the right or bottom
    /// border) are dropped.
    ///
    /// # Errors
    /// [`VoError::InvalidArgument`] for mismatched lengths or points outside the image,
    /// [`VoError::NonFinite`] for NaN/inf coordinates or a non-finite or non-positive inverse
    /// depth, [`VoError::TooFewPoints`] when fewer than [`MIN_TRACK_POINTS`] remain.
    pub fn new(reference: &Pyramid, points: &[[f64; 2]], inverse_depths: &[f64]) -> Result<Self> {
        let mut out = Self::empty();
        out.rebuild(
            reference,
            points,
            inverse_depths,
            &mut ReferenceScratch::default(),
        )?;
        Ok(out)
    }

    /// A reference without points or levels, to [`TrackingReference::rebuild`] (tracking
    /// against it is an error).
    #[must_use]
    pub fn empty() -> Self {
        Self {
            cameras: Vec::new(),
            levels: Vec::new(),
            mean_inverse_depth: 1.0,
            num_given: 0,
        }
    }

    /// Makes this the reference [`TrackingReference::new`] would make, in this reference's
    /// buffers and `scratch`'s (the odometry rebuilds its reference on every keyframe: the
    /// pooled depth maps alone are 1.6 MB at 640×480).
    ///
    /// # Errors
    /// As [`TrackingReference::new`]; the reference is then left unspecified (but valid to
    /// rebuild).
    pub fn rebuild(
        &mut self,
        reference: &Pyramid,
        points: &[[f64; 2]],
        inverse_depths: &[f64],
        scratch: &mut ReferenceScratch,
    ) -> Result<()> {
        if points.len() != inverse_depths.len() {
            return Err(VoError::InvalidArgument(format!(
                "{} points but {} inverse depths",
                points.len(),
                inverse_depths.len()
            )));
        }
        if let Some(index) = inverse_depths
            .iter()
            .position(|d| !(d.is_finite() && *d > 0.0))
        {
            return Err(VoError::NonFinite {
                what: "inverse_depths",
                index,
                value: inverse_depths[index],
            });
        }
        if let Some(index) = points
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            let p = points[index];
            return Err(VoError::NonFinite {
                what: "points",
                index,
                value: if p[0].is_finite() { p[1] } else { p[0] },
            });
        }
        // A compacted keyframe (no longer the newest; the backfill of initialisation frames
        // against the first keyframe, the re-tracking after a loss): its gradients again.
        let expanded;
        let reference = if reference.is_compact() {
            expanded = reference.expanded();
            &expanded
        } else {
            reference
        };
        let camera = *reference.camera();
        if let Some(index) = points
            .iter()
            .position(|p| !camera.contains(nalgebra::Point2::new(p[0], p[1])))
        {
            return Err(VoError::InvalidArgument(format!(
                "point {index} at ({}, {}) lies outside the {}x{} image",
                points[index][0], points[index][1], camera.width, camera.height
            )));
        }
        let num_levels = reference.num_levels();
        self.levels.truncate(num_levels);
        self.levels.resize_with(num_levels, CoarsePoints::default);
        self.cameras.clear();
        for (l, level) in reference.levels().iter().enumerate() {
            let set = &mut self.levels[l];
            set.clear();
            #[allow(clippy::cast_possible_truncation)]
            if l == 0 {
                for (p, &d) in points.iter().zip(inverse_depths) {
                    set.push_from(level, p[0] as f32, p[1] as f32, d as f32);
                }
            } else {
                let (w, h) = (level.width(), level.height());
                let cells = &mut scratch.cells;
                cells.clear();
                cells.resize(w * h, (0.0f64, 0u32));
                let s = 0.5f64.powi(i32::try_from(l).unwrap_or(i32::MAX));
                for (p, &d) in points.iter().zip(inverse_depths) {
                    #[allow(
                        clippy::cast_possible_truncation,
                        clippy::cast_sign_loss,
                        clippy::cast_precision_loss
                    )]
                    let (x, y) = (
                        (((p[0] + 0.5) * s - 0.5).round().max(0.0) as usize).min(w - 1),
                        (((p[1] + 0.5) * s - 0.5).round().max(0.0) as usize).min(h - 1),
                    );
                    let cell = &mut cells[y * w + x];
                    cell.0 += d;
                    cell.1 += 1;
                }
                // Denser coarsest level(s): the pose-only warm-up starts there.
                let cells: &[(f64, u32)] = if l + DILATED_LEVELS >= num_levels {
                    dilate_into(cells, w, h, l, &mut scratch.dilated);
                    &scratch.dilated
                } else {
                    cells
                };
                for (i, &(sum, n)) in cells.iter().enumerate() {
                    if n > 0 {
                        #[allow(clippy::cast_precision_loss, clippy::cast_possible_truncation)]
                        set.push_from(
                            level,
                            (i % w) as f32,
                            (i / w) as f32,
                            (sum / f64::from(n)) as f32,
                        );
                    }
                }
            }
            self.cameras.push(*level.camera());
        }
        let usable = self.levels.first().map_or(0, CoarsePoints::len);
        if usable < MIN_TRACK_POINTS {
            return Err(VoError::TooFewPoints {
                valid: usable,
                total: points.len(),
                needed: MIN_TRACK_POINTS,
            });
        }
        self.mean_inverse_depth = self
            .levels
            .first()
            .map_or(1.0, CoarsePoints::mean_inverse_depth);
        self.num_given = points.len();
        Ok(())
    }

    /// Number of points used at level 0.
    #[must_use]
    pub fn num_points(&self) -> usize {
        self.levels.first().map_or(0, CoarsePoints::len)
    }

    /// Number of points given (some may have been dropped at the border).
    #[must_use]
    pub fn num_given(&self) -> usize {
        self.num_given
    }

    /// Points per level, finest first.
    #[must_use]
    pub fn levels(&self) -> &[CoarsePoints] {
        &self.levels
    }

    /// Mean inverse depth of the level-0 points.
    #[must_use]
    pub fn mean_inverse_depth(&self) -> f64 {
        self.mean_inverse_depth
    }
}

/// Number of coarsest levels whose pooled depth maps are dilated ([`dilate`]). Dilating the
/// coarsest level alone makes all 8 offset directions of the rendered 3 cm / 2° basin probe
/// converge (7 of 8 without); dilating every coarse level does no better and makes a
/// tracking call 2.5× slower (level 1 grows from ~2 k to ~9.5 k points).
const DILATED_LEVELS: usize = 1;
/// Neighbour offsets of the dilation on level 1 (DSO: the diagonal neighbours on levels 0–1).
const DIAGONAL_NEIGHBOURS: [(isize, isize); 4] = [(-1, -1), (1, -1), (-1, 1), (1, 1)];
/// Neighbour offsets of the dilation on levels 2 and coarser (DSO: the 4-neighbours).
const AXIAL_NEIGHBOURS: [(isize, isize); 4] = [(0, -1), (-1, 0), (1, 0), (0, 1)];

/// One dilation of a pooled inverse-depth grid of level `l` (`w × h` cells of `(sum, count)`),
/// DSO's `makeCoarseDepthL0`: every empty cell with occupied neighbours (diagonal on level 1,
/// 4-neighbours coarser) gets their mean inverse depth. Reads the undilated grid only.
fn dilate_into(cells: &[(f64, u32)], w: usize, h: usize, l: usize, out: &mut Vec<(f64, u32)>) {
    let offsets = if l <= 1 {
        &DIAGONAL_NEIGHBOURS
    } else {
        &AXIAL_NEIGHBOURS
    };
    out.clear();
    out.extend_from_slice(cells);
    for (i, cell) in out.iter_mut().enumerate() {
        if cell.1 > 0 {
            continue;
        }
        let (x, y) = (i % w, i / w);
        let (mut sum, mut n) = (0.0f64, 0u32);
        for &(dx, dy) in offsets {
            let (Some(nx), Some(ny)) = (x.checked_add_signed(dx), y.checked_add_signed(dy)) else {
                continue;
            };
            if nx >= w || ny >= h {
                continue;
            }
            let (s, c) = cells[ny * w + nx];
            if c > 0 {
                sum += s / f64::from(c);
                n += 1;
            }
        }
        if n > 0 {
            *cell = (sum, n);
        }
    }
}

/// [`dilate_into`] into a new grid.
#[cfg(test)]
fn dilate(cells: &[(f64, u32)], w: usize, h: usize, l: usize) -> Vec<(f64, u32)> {
    let mut out = Vec::new();
    dilate_into(cells, w, h, l, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pinhole;

    /// The pyramid of a textured 320×240 test image.
    fn textured_pyramid() -> Pyramid {
        let cam = Pinhole::new(300.0, 300.0, 159.5, 119.5, 320, 240).unwrap();
        let img: Vec<f32> = (0..320 * 240)
            .map(|i| ((i * 7919 % 251) as f32) * 0.8 + ((i % 320) as f32 * 0.05).sin() * 30.0)
            .collect();
        Pyramid::from_f32(&cam, &img).unwrap()
    }

    #[test]
    fn a_compacted_keyframe_gives_the_full_keyframes_reference() {
        // The backfill of initialisation frames builds its reference on the first keyframe
        // after the hand-over compacted it (`Pyramid::compact`): it must be the same reference.
        let full = textured_pyramid();
        let mut small = full.clone();
        small.compact();
        let points: Vec<[f64; 2]> = (0..400)
            .map(|k| {
                [
                    5.0 + f64::from(k % 20) * 15.3,
                    4.0 + f64::from(k / 20) * 11.1,
                ]
            })
            .collect();
        let depths: Vec<f64> = (0..400).map(|k| 0.2 + 0.001 * f64::from(k)).collect();
        let a = TrackingReference::new(&full, &points, &depths).unwrap();
        let b = TrackingReference::new(&small, &points, &depths).unwrap();
        assert_eq!(a, b);
        assert!(small.is_compact(), "the keyframe stays compact");
    }

    #[test]
    fn a_rebuilt_reference_equals_a_new_one() {
        let pyramid = textured_pyramid();
        let points = |n: u32, dx: f64| -> Vec<[f64; 2]> {
            (0..n)
                .map(|k| {
                    [
                        5.0 + dx + f64::from(k % 20) * 15.3,
                        4.0 + f64::from(k / 20) * 11.1,
                    ]
                })
                .collect()
        };
        let depths = |n: u32| -> Vec<f64> { (0..n).map(|k| 0.2 + 0.001 * f64::from(k)).collect() };
        let mut scratch = ReferenceScratch::default();
        // Rebuilt over a larger and then a smaller reference: each time the new one's.
        let mut r = TrackingReference::new(&pyramid, &points(400, 0.0), &depths(400)).unwrap();
        for (n, dx) in [(300, 1.7), (120, 3.1)] {
            r.rebuild(&pyramid, &points(n, dx), &depths(n), &mut scratch)
                .unwrap();
            let fresh = TrackingReference::new(&pyramid, &points(n, dx), &depths(n)).unwrap();
            assert_eq!(r, fresh, "{n} points");
        }
        // A failed rebuild is an error, and the reference can be rebuilt again afterwards.
        assert!(r
            .rebuild(&pyramid, &points(5, 0.0), &depths(5), &mut scratch)
            .is_err());
        r.rebuild(&pyramid, &points(200, 0.5), &depths(200), &mut scratch)
            .unwrap();
        assert_eq!(
            r,
            TrackingReference::new(&pyramid, &points(200, 0.5), &depths(200)).unwrap()
        );
    }

    #[test]
    fn dilation_fills_empty_cells_with_the_neighbour_mean() {
        // A 3×3 grid with two occupied cells: (0, 0) with mean 2 and (2, 0) with mean 4.
        let mut cells = vec![(0.0, 0u32); 9];
        cells[0] = (4.0, 2);
        cells[2] = (4.0, 1);
        // Coarser levels: 4-neighbours. (1, 0) sees both, (0, 1) and (2, 1) one each.
        let axial = dilate(&cells, 3, 3, 2);
        assert_eq!(axial[0], (4.0, 2));
        assert_eq!(axial[1], (6.0, 2));
        assert_eq!(axial[3], (2.0, 1));
        assert_eq!(axial[5], (4.0, 1));
        assert!([4, 6, 7, 8].iter().all(|&i| axial[i].1 == 0));
        // Level 1: diagonal neighbours. Only (1, 1) touches occupied cells diagonally.
        let diagonal = dilate(&cells, 3, 3, 1);
        assert_eq!(diagonal[4], (6.0, 2));
        assert!([1, 3, 5, 6, 7, 8].iter().all(|&i| diagonal[i].1 == 0));
    }
}
