//! Suppression of isolated impulses (salt-and-pepper pixels) before a frame enters the odometry.
//!
//! Why: a cheap sensor's hot and dead pixels and transmission impulses are single pixels far
//! above or below all eight of their neighbours. The central differences at their four
//! neighbours are large, so the pixel selector picks those neighbours, and their 8-pixel
//! patterns hold a value the next frame does not repeat: such candidates never converge. At
//! 0.4 % density (about 1500 impulses in a 704×528 frame) they crowd real texture out of the
//! selection until the map starves under fast motion. A switching median — only the flagged
//! pixels replaced, by their 3×3 median — removes them and leaves every other pixel untouched:
//! an edge pixel lies between its two sides, a one-pixel line has two neighbours along it, and
//! a saturated area has saturated neighbours, so none of them is flagged.
//!
//! A pixel is flagged when it exceeds the largest of its eight neighbours, or falls below the
//! smallest, by more than a threshold (0–255 units). The outermost rows and columns are left
//! as they are (they have no full neighbourhood, and lie outside every pattern's margin).

use rayon::prelude::*;

/// Replaces the isolated impulses of `src` (row-major `width × height`) by their 3×3 median,
/// writing the result to `dst` (resized to fit; every other pixel copied unchanged).
///
/// Returns how many pixels were replaced. A `threshold` that is not positive and finite
/// disables the filter (a plain copy). A `src` of the wrong length is copied unchanged (the
/// caller's size check reports it); non-finite values are never flagged and never replace.
pub fn suppress_impulses(
    src: &[f32],
    width: usize,
    height: usize,
    threshold: f32,
    dst: &mut Vec<f32>,
) -> usize {
    dst.clear();
    dst.extend_from_slice(src);
    if !applies(src, width, height, threshold) {
        return 0;
    }
    first_impulse_row(src, width, height, threshold)
        .map_or(0, |y| replace_from(src, width, height, threshold, y, dst))
}

/// [`suppress_impulses`] without the copy when there is nothing to replace: the filtered
/// frame is `src` itself when no pixel is flagged (a clean camera's usual frame, so the
/// odometry's ingestion skips a frame-sized copy), else the copy in `scratch`. Returns it
/// with the number of pixels replaced: the same pixels as [`suppress_impulses`], except that
/// a frame with fewer than `min_count` flagged pixels is returned as it is (0 replaced): a
/// clean frame's few genuine local extrema (a star in a photo, a specular dot) are not
/// impulses, and replacing them would only perturb the run (see
/// [`crate::OdometryConfig::impulse_min_fraction`]). `min_count` 0 or 1 filters any flag.
pub fn suppress_impulses_or_borrow<'a>(
    src: &'a [f32],
    width: usize,
    height: usize,
    threshold: f32,
    min_count: usize,
    scratch: &'a mut Vec<f32>,
) -> (&'a [f32], usize) {
    if !applies(src, width, height, threshold) {
        return (src, 0);
    }
    let Some(y) = first_impulse_row(src, width, height, threshold) else {
        return (src, 0);
    };
    scratch.clear();
    scratch.extend_from_slice(src);
    let replaced = replace_from(src, width, height, threshold, y, scratch);
    if replaced < min_count {
        return (src, 0);
    }
    (scratch.as_slice(), replaced)
}

/// Whether the filter runs at all (see [`suppress_impulses`]).
fn applies(src: &[f32], width: usize, height: usize, threshold: f32) -> bool {
    threshold.is_finite()
        && threshold > 0.0
        && width >= 3
        && height >= 3
        && src.len() == width * height
}

/// The three rows around interior row `y`.
fn rows_around(src: &[f32], width: usize, y: usize) -> [&[f32]; 3] {
    [
        &src[(y - 1) * width..y * width],
        &src[y * width..(y + 1) * width],
        &src[(y + 1) * width..(y + 2) * width],
    ]
}

/// Interior rows per parallel task of the scan and the replacement: enough that a task
/// outweighs its scheduling (a 640×480 frame is 15 tasks), few enough to split.
const ROWS_PER_TASK: usize = 32;

/// The first interior row holding an impulse, if any: the flags alone, no copy. Rows are
/// scanned in parallel; `find_first` answers the lowest flagged row whatever the thread count.
fn first_impulse_row(src: &[f32], width: usize, height: usize, threshold: f32) -> Option<usize> {
    (1..height - 1)
        .into_par_iter()
        .with_min_len(ROWS_PER_TASK)
        .find_first(|&y| row_has_impulse(rows_around(src, width, y), width, threshold))
}

/// Whether interior row `rows[1]` holds an impulse.
fn row_has_impulse(rows: [&[f32]; 3], width: usize, threshold: f32) -> bool {
    let mut x0 = 1;
    while x0 < width - 1 {
        let x1 = (x0 + CHUNK).min(width - 1);
        let mut flags = [0u8; CHUNK];
        if flag_span(rows, x0, x1, threshold, &mut flags) {
            return true;
        }
        x0 = x1;
    }
    false
}

/// Replaces the impulses of rows `first_row ..` of `src` in `dst` (a copy of `src`); returns
/// how many. Each row of `dst` is written from `src` alone, so the rows go in parallel and
/// give the same pixels on any number of threads.
fn replace_from(
    src: &[f32],
    width: usize,
    height: usize,
    threshold: f32,
    first_row: usize,
    dst: &mut [f32],
) -> usize {
    dst.par_chunks_mut(width)
        .enumerate()
        .skip(first_row)
        .take(height - 1 - first_row)
        .with_min_len(ROWS_PER_TASK)
        .map(|(y, out)| replace_row(rows_around(src, width, y), width, threshold, out))
        .sum()
}

/// Replaces the impulses of interior row `rows[1]` in `out` (its copy); returns how many.
fn replace_row(rows: [&[f32]; 3], width: usize, threshold: f32, out: &mut [f32]) -> usize {
    let [above, row, below] = rows;
    let mut replaced = 0;
    // Columns in chunks with their flags on the stack: no allocation per frame.
    let mut x0 = 1;
    while x0 < width - 1 {
        let x1 = (x0 + CHUNK).min(width - 1);
        let mut flags = [0u8; CHUNK];
        if !flag_span(rows, x0, x1, threshold, &mut flags) {
            x0 = x1;
            continue;
        }
        for (k, _) in flags[..x1 - x0].iter().enumerate().filter(|(_, &f)| f != 0) {
            let x = x0 + k;
            let mut window = [
                above[x - 1],
                above[x],
                above[x + 1],
                row[x - 1],
                row[x],
                row[x + 1],
                below[x - 1],
                below[x],
                below[x + 1],
            ];
            window.sort_unstable_by(f32::total_cmp);
            out[x] = window[4];
            replaced += 1;
        }
        x0 = x1;
    }
    replaced
}

/// The left, centre and right neighbours of columns `x0 .. x0 + n` of `line`.
fn taps(line: &[f32], x0: usize, n: usize) -> (&[f32], &[f32], &[f32]) {
    (
        &line[x0 - 1..x0 - 1 + n],
        &line[x0..x0 + n],
        &line[x0 + 1..x0 + 1 + n],
    )
}

/// Columns flagged per pass of [`flag_span`].
const CHUNK: usize = 64;

/// `flags[x - x0] = 1` where `row[x]` (`x0 <= x < x1`, interior columns) is an impulse;
/// returns whether any is. Branch-free over slices of one length (no bounds checks in the
/// loop), so that it vectorises: the scan costs about as much as a copy.
fn flag_span(
    [above, row, below]: [&[f32]; 3],
    x0: usize,
    x1: usize,
    threshold: f32,
    flags: &mut [u8; CHUNK],
) -> bool {
    let max = |a: f32, b: f32| if a > b { a } else { b };
    let min = |a: f32, b: f32| if a < b { a } else { b };
    let n = x1 - x0;
    let flags = &mut flags[..n];
    let ((a0, a1, a2), (b0, b1, b2), (c0, c1, c2)) =
        (taps(above, x0, n), taps(row, x0, n), taps(below, x0, n));
    let mut any = 0u8;
    for i in 0..n {
        let hi = max(
            max(max(a0[i], a1[i]), max(a2[i], b0[i])),
            max(max(b2[i], c0[i]), max(c1[i], c2[i])),
        );
        let lo = min(
            min(min(a0[i], a1[i]), min(a2[i], b0[i])),
            min(min(b2[i], c0[i]), min(c1[i], c2[i])),
        );
        let v = b1[i];
        let f = u8::from(v - hi > threshold) | u8::from(lo - v > threshold);
        flags[i] = f;
        any |= f;
    }
    any != 0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth ramp with texture: no pixel is an isolated extreme.
    fn ramp(w: usize, h: usize) -> Vec<f32> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                60.0 + 0.8 * x + 0.5 * y + 20.0 * (0.3 * x).sin() * (0.2 * y).cos()
            })
            .collect()
    }

    /// The slow reference: every interior pixel compared with its neighbours one by one.
    fn reference(src: &[f32], w: usize, h: usize, t: f32) -> (Vec<f32>, usize) {
        let mut out = src.to_vec();
        let mut n = 0;
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let v = src[y * w + x];
                let mut neigh = Vec::new();
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        if dx != 0 || dy != 0 {
                            let (xx, yy) = ((x as i64 + dx) as usize, (y as i64 + dy) as usize);
                            neigh.push(src[yy * w + xx]);
                        }
                    }
                }
                let hi = neigh.iter().copied().fold(f32::MIN, f32::max);
                let lo = neigh.iter().copied().fold(f32::MAX, f32::min);
                if v - hi > t || lo - v > t {
                    let mut all = neigh.clone();
                    all.push(v);
                    all.sort_by(f32::total_cmp);
                    out[y * w + x] = all[4];
                    n += 1;
                }
            }
        }
        (out, n)
    }

    #[test]
    fn removes_salt_and_pepper_and_matches_the_reference() {
        let (w, h) = (37, 23);
        let mut img = ramp(w, h);
        let clean = img.clone();
        // Impulses at scattered interior pixels (two of them adjacent), and on the border.
        let spots = [
            (5, 5, 255.0),
            (20, 9, 0.0),
            (30, 17, 255.0),
            (11, 14, 0.0),
            (12, 14, 0.0),
        ];
        for &(x, y, v) in &spots {
            img[y * w + x] = v;
        }
        img[3] = 255.0; // row 0: left alone
        let mut out = Vec::new();
        let n = suppress_impulses(&img, w, h, 40.0, &mut out);
        let (want, want_n) = reference(&img, w, h, 40.0);
        assert_eq!(out, want);
        assert_eq!(n, want_n);
        // The three isolated ones go (to within the ramp's local spread), the adjacent pair
        // shields itself (each has the other as a neighbour), the border one stays.
        assert_eq!(n, 3);
        for &(x, y, _) in &spots[..3] {
            assert!((out[y * w + x] - clean[y * w + x]).abs() < 25.0);
        }
        assert_eq!(out[3], 255.0);
        let untouched = (0..w * h).filter(|&i| out[i] == img[i]).count();
        assert_eq!(untouched, w * h - 3);
    }

    #[test]
    fn leaves_edges_lines_and_saturation_alone() {
        let (w, h) = (24, 16);
        let mut img = vec![80.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                if x >= 12 {
                    img[y * w + x] = 220.0; // a step edge
                }
                if y == 8 {
                    img[y * w + x] = 255.0; // a one-pixel saturated line
                }
            }
        }
        for y in 2..6 {
            for x in 2..6 {
                img[y * w + x] = 255.0; // a saturated blob
            }
        }
        let mut out = Vec::new();
        assert_eq!(suppress_impulses(&img, w, h, 40.0, &mut out), 0);
        assert_eq!(out, img);
    }

    #[test]
    fn disabled_or_malformed_is_a_plain_copy() {
        let img = vec![0.0, 0.0, 0.0, 0.0, 255.0, 0.0, 0.0, 0.0, 0.0];
        let mut out = Vec::new();
        assert_eq!(suppress_impulses(&img, 3, 3, 0.0, &mut out), 0);
        assert_eq!(out, img);
        assert_eq!(suppress_impulses(&img, 3, 3, f32::NAN, &mut out), 0);
        assert_eq!(suppress_impulses(&img, 4, 3, 40.0, &mut out), 0);
        assert_eq!(out, img);
        assert_eq!(suppress_impulses(&img, 3, 3, 40.0, &mut out), 1);
        assert_eq!(out[4], 0.0);
        let mut nan = img.clone();
        nan[4] = f32::NAN;
        assert_eq!(suppress_impulses(&nan, 3, 3, 40.0, &mut out), 0);
    }

    #[test]
    fn borrows_a_clean_frame_and_filters_like_the_copy() {
        let (w, h) = (150, 41);
        let clean = ramp(w, h);
        let mut scratch = Vec::new();
        let (out, n) = suppress_impulses_or_borrow(&clean, w, h, 40.0, 0, &mut scratch);
        assert_eq!((out.as_ptr(), n), (clean.as_ptr(), 0));
        // Impulses in several rows and column chunks, the first one late in the frame.
        let mut img = clean.clone();
        for &(x, y, v) in &[
            (70, 20, 255.0),
            (3, 25, 0.0),
            (140, 25, 255.0),
            (100, 39, 0.0),
        ] {
            img[y * w + x] = v;
        }
        let mut copy = Vec::new();
        let want_n = suppress_impulses(&img, w, h, 40.0, &mut copy);
        assert_eq!((copy.clone(), want_n), reference(&img, w, h, 40.0));
        let (out, n) = suppress_impulses_or_borrow(&img, w, h, 40.0, 4, &mut scratch);
        assert_eq!((out, n), (copy.as_slice(), want_n));
        assert_eq!(n, 4);
        let (out, n) = suppress_impulses_or_borrow(&img, w, h, 0.0, 0, &mut scratch);
        assert_eq!((out.as_ptr(), n), (img.as_ptr(), 0));
        // Fewer flags than the minimum: the frame itself, untouched.
        let (out, n) = suppress_impulses_or_borrow(&img, w, h, 40.0, 5, &mut scratch);
        assert_eq!((out.as_ptr(), n), (img.as_ptr(), 0));
    }
}
