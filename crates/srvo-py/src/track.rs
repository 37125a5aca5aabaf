//! The tracking front end: `build_pyramid`, `select_pixels`, `Tracker` and `TrackingResult`.
//!
//! Images are `(H, W)` `uint8` or `float32` arrays in 0–255 units, borrowed without a copy and
//! read with the GIL released. Pyramid levels come back as `(H_l, W_l, 4)` `float32` arrays
//! `(I, ∂I/∂x, ∂I/∂y, |∇I|²)` that own the Rust buffers (moved, not copied).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use vo_core::{
    AffineBrightness, Distortion, Pinhole, Pyramid, SelectionConfig, TrackerConfig, TrackerScratch,
    TrackingPrior, TrackingReference,
};

use crate::arrays::{array_2d, borrow_2d, borrow_points, run_detached};
use crate::camera::Camera;
use crate::errors::to_py;

/// Largest deviation of `RᵀR` from identity accepted as a rotation.
const ROTATION_TOLERANCE: f64 = 1e-6;

/// A borrowed image of either accepted dtype.
enum ImageView<'py> {
    U8(PyReadonlyArray2<'py, u8>),
    F32(PyReadonlyArray2<'py, f32>),
}

fn borrow_image<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    camera: &Pinhole,
) -> PyResult<ImageView<'py>> {
    let expected = "(H, W) uint8 or float32 image";
    // A uint8 array is read as 8-bit; anything else must be float32.
    let view = if obj.extract::<PyReadonlyArray2<'py, u8>>().is_ok() {
        ImageView::U8(borrow_2d::<u8>(obj, name, expected)?)
    } else {
        ImageView::F32(borrow_2d::<f32>(obj, name, expected)?)
    };
    let shape = match &view {
        ImageView::U8(a) => a.shape().to_vec(),
        ImageView::F32(a) => a.shape().to_vec(),
    };
    if shape != [camera.height, camera.width] {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape ({}, {}) for the camera, got {shape:?}",
            camera.height, camera.width
        )));
    }
    Ok(view)
}

/// Builds the pyramid of a borrowed image with the GIL released.
fn pyramid_of(py: Python<'_>, view: &ImageView<'_>, camera: &Pinhole) -> PyResult<Pyramid> {
    let result = match view {
        ImageView::U8(a) => {
            let data = a
                .as_slice()
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            run_detached(py, || Pyramid::from_u8(camera, data))?
        }
        ImageView::F32(a) => {
            let data = a
                .as_slice()
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            run_detached(py, || Pyramid::from_f32(camera, data))?
        }
    };
    to_py(result)
}

fn pinhole_of(camera: &Camera) -> PyResult<Pinhole> {
    if camera.inner.distortion != Distortion::None {
        return Err(PyValueError::new_err(
            "camera: tracking needs a rectified pinhole camera (distortion 'none'); rectify first",
        ));
    }
    Ok(camera.inner.pinhole)
}

fn isometry_from(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Isometry3<f64>> {
    let arr = borrow_2d::<f64>(obj, name, "(4, 4) float64 array")?;
    if arr.shape() != [4, 4] {
        return Err(PyValueError::new_err(format!(
            "{name}: expected (4, 4) float64 array, got shape {:?}",
            arr.shape()
        )));
    }
    let m: Vec<f64> = arr.as_array().iter().copied().collect();
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let t = Vector3::new(m[3], m[7], m[11]);
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    let ok = err < ROTATION_TOLERANCE
        && r.determinant() > 0.0
        && t.iter().all(|v| v.is_finite())
        && m[12..]
            .iter()
            .zip([0.0, 0.0, 0.0, 1.0])
            .all(|(a, b)| (a - b).abs() < ROTATION_TOLERANCE);
    if !ok {
        return Err(PyValueError::new_err(format!(
            "{name}: not a rigid transform (|RᵀR − I| = {err:e}, last row {:?})",
            &m[12..]
        )));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(Translation3::from(t), rot))
}

fn matrix_of<'py>(py: Python<'py>, pose: &Isometry3<f64>) -> PyResult<Bound<'py, PyAny>> {
    let m = pose.to_homogeneous();
    let rows: Vec<f64> = (0..4)
        .flat_map(|r| (0..4).map(move |c| m[(r, c)]))
        .collect();
    array_2d(py, rows, 4, 4)
}

/// The image pyramid of `image` seen by `camera`: one `(H_l, W_l, 4)` float32 array per level,
/// finest first, holding `(I, ∂I/∂x, ∂I/∂y, |∇I|²)`.
#[pyfunction]
pub fn build_pyramid<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    camera: &Camera,
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let pinhole = camera.inner.pinhole;
    let view = borrow_image(image, "image", &pinhole)?;
    let pyramid = pyramid_of(py, &view, &pinhole)?;
    pyramid
        .into_levels()
        .into_iter()
        .map(|level| {
            let (w, h) = (level.width(), level.height());
            // `into_flat` and `from_vec` move the buffer: numpy owns Rust's allocation.
            Ok(PyArray1::from_vec(py, level.into_flat())
                .reshape([h, w, 4])?
                .into_any())
        })
        .collect()
}

/// Gradient-threshold pixel selection (DSO's) on `image`; returns `(points, block_factors)`:
/// `(N, 2)` float64 pixel coordinates `(x, y)` in raster order and `(N,)` uint8 factors 1/2/4.
#[pyfunction]
#[pyo3(signature = (image, camera, *, target_points = 2000, threshold_offset = 7.0, seed = 3_141_592))]
pub fn select_pixels<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    camera: &Camera,
    target_points: usize,
    threshold_offset: f32,
    seed: u64,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let pinhole = camera.inner.pinhole;
    let view = borrow_image(image, "image", &pinhole)?;
    let pyramid = pyramid_of(py, &view, &pinhole)?;
    let config = SelectionConfig {
        target_points,
        threshold_offset,
        seed,
        ..SelectionConfig::default()
    };
    let selected = to_py(run_detached(py, || {
        vo_core::select_pixels(&pyramid, &config)
    })?)?;
    let n = selected.len();
    let coords: Vec<f64> = selected
        .iter()
        .flat_map(|s| [f64::from(s.x), f64::from(s.y)])
        .collect();
    let factors: Vec<u8> = selected.iter().map(|s| s.block_factor).collect();
    Ok((
        array_2d(py, coords, n, 2)?,
        PyArray1::from_vec(py, factors).into_any(),
    ))
}

/// The result of one tracking call.
#[pyclass(frozen, module = "srvo._srvo")]
pub struct TrackingResult {
    inner: vo_core::TrackingResult,
    width: usize,
    height: usize,
}

#[pymethods]
impl TrackingResult {
    /// The 4×4 pose of the target camera relative to the reference (`target_from_reference`).
    #[getter]
    fn target_from_reference<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_of(py, &self.inner.target_from_reference)
    }
    /// Brightness parameters `(a, b)`: `I_target ≈ e^a · exposure_ratio · I_reference + b`.
    #[getter]
    fn affine(&self) -> (f64, f64) {
        (self.inner.affine.a, self.inner.affine.b)
    }
    /// `log a_rel = a + log(exposure_ratio)`.
    #[getter]
    fn log_affine(&self) -> f64 {
        self.inner.log_affine
    }
    /// Final robust RMSE per pyramid level, finest first.
    #[getter]
    fn rmse_per_level(&self) -> Vec<f64> {
        self.inner.rmse_per_level.to_vec()
    }
    /// LM iterations per pyramid level, finest first.
    #[getter]
    fn iterations_per_level(&self) -> Vec<usize> {
        self.inner.iterations_per_level.to_vec()
    }
    /// RMS optical flow of the translation alone, level-0 pixels.
    #[getter]
    fn flow_translation_px(&self) -> f64 {
        self.inner.flow.translation_px
    }
    /// RMS optical flow of the full motion, level-0 pixels.
    #[getter]
    fn flow_rotation_translation_px(&self) -> f64 {
        self.inner.flow.rotation_translation_px
    }
    /// Fraction of reference points inside the target at the end.
    #[getter]
    fn valid_fraction(&self) -> f64 {
        self.inner.valid_fraction
    }
    /// Fraction of level-0 residuals above the cutoff.
    #[getter]
    fn saturated_fraction(&self) -> f64 {
        self.inner.saturated_fraction
    }
    /// Motion hypotheses tried.
    #[getter]
    fn hypotheses_tried(&self) -> usize {
        self.inner.hypotheses_tried
    }
    /// `"good"`, `"too_few_points"`, `"affine_out_of_range"` or `"diverged"`.
    #[getter]
    fn quality(&self) -> &'static str {
        self.inner.quality.name()
    }
    /// Whether tracking succeeded.
    #[getter]
    fn is_good(&self) -> bool {
        self.inner.is_good()
    }
    /// DSO's keyframe score (a keyframe is due above 1).
    fn keyframe_score(&self) -> f64 {
        self.inner
            .flow
            .keyframe_score(self.width, self.height, self.inner.log_affine)
    }

    fn __repr__(&self) -> String {
        let t = self.inner.target_from_reference.translation.vector;
        format!(
            "TrackingResult(quality='{}', translation=[{:.6}, {:.6}, {:.6}], rotation_deg={:.4}, rmse={:.3})",
            self.quality(),
            t.x,
            t.y,
            t.z,
            self.inner.target_from_reference.rotation.angle().to_degrees(),
            self.inner.rmse_per_level.first().copied().unwrap_or(f64::NAN)
        )
    }
}

/// DSO's coarse tracker: aligns a target image to a reference image with sparse inverse
/// depths, over SE(3) + affine brightness, coarse to fine.
#[pyclass(frozen, module = "srvo._srvo")]
pub struct Tracker {
    camera: Pinhole,
    inner: vo_core::Tracker,
}

#[pymethods]
impl Tracker {
    #[new]
    #[pyo3(signature = (camera, *, optimize_affine = true, huber = 9.0, cutoff = 20.0, max_iterations = None))]
    fn new(
        camera: &Camera,
        optimize_affine: bool,
        huber: f32,
        cutoff: f32,
        max_iterations: Option<Vec<usize>>,
    ) -> PyResult<Self> {
        let pinhole = pinhole_of(camera)?;
        let mut config = TrackerConfig {
            optimize_affine,
            huber,
            cutoff,
            ..TrackerConfig::default()
        };
        if let Some(its) = max_iterations {
            if its.is_empty() || its.len() > config.max_iterations.len() {
                return Err(PyValueError::new_err(format!(
                    "max_iterations: expected 1 to {} values (finest level first), got {}",
                    config.max_iterations.len(),
                    its.len()
                )));
            }
            for (slot, v) in config.max_iterations.iter_mut().zip(its) {
                *slot = v;
            }
        }
        Ok(Self {
            camera: pinhole,
            inner: to_py(vo_core::Tracker::new(config))?,
        })
    }

    /// Aligns `target_image` to `reference_image`, whose `(N, 2)` float64 pixels `points` have
    /// the `(N,)` float64 `inverse_depths`.
    ///
    /// `hypotheses` (a list of 4×4 `target_from_reference` guesses, tried in order) defaults
    /// to `[initial]`, and `initial` to the identity.
    #[pyo3(signature = (reference_image, points, inverse_depths, target_image, *, initial = None, hypotheses = None, affine = (0.0, 0.0), exposure_ratio = 1.0, last_rmse = None))]
    #[allow(clippy::too_many_arguments)]
    fn track(
        &self,
        py: Python<'_>,
        reference_image: &Bound<'_, PyAny>,
        points: &Bound<'_, PyAny>,
        inverse_depths: &Bound<'_, PyAny>,
        target_image: &Bound<'_, PyAny>,
        initial: Option<&Bound<'_, PyAny>>,
        hypotheses: Option<Vec<Bound<'_, PyAny>>>,
        affine: (f64, f64),
        exposure_ratio: f64,
        last_rmse: Option<f64>,
    ) -> PyResult<TrackingResult> {
        let camera = self.camera;
        let reference_view = borrow_image(reference_image, "reference_image", &camera)?;
        let target_view = borrow_image(target_image, "target_image", &camera)?;
        let points = borrow_points(points, "points", 2)?;
        let Ok(depths) = inverse_depths.extract::<PyReadonlyArray1<'_, f64>>() else {
            return Err(PyValueError::new_err(
                "inverse_depths: expected (N,) float64 array",
            ));
        };
        let depths_slice = depths
            .as_slice()
            .map_err(|_| PyValueError::new_err("inverse_depths: expected a contiguous array"))?;
        if depths_slice.len() != points.shape()[0] {
            return Err(PyValueError::new_err(format!(
                "inverse_depths: expected {} values (one per point), got {}",
                points.shape()[0],
                depths_slice.len()
            )));
        }
        let point_slice = points
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let point_pairs: Vec<[f64; 2]> =
            point_slice.chunks_exact(2).map(|p| [p[0], p[1]]).collect();
        let guesses: Vec<Isometry3<f64>> = match (hypotheses, initial) {
            (Some(list), _) => list
                .iter()
                .enumerate()
                .map(|(i, h)| isometry_from(h, &format!("hypotheses[{i}]")))
                .collect::<PyResult<_>>()?,
            (None, Some(init)) => vec![isometry_from(init, "initial")?],
            (None, None) => vec![Isometry3::identity()],
        };
        let prior = TrackingPrior {
            affine: AffineBrightness {
                a: affine.0,
                b: affine.1,
            },
            exposure_ratio,
            last_rmse,
        };
        let reference_pyramid = pyramid_of(py, &reference_view, &camera)?;
        let target_pyramid = pyramid_of(py, &target_view, &camera)?;
        let tracker = &self.inner;
        let result = run_detached(py, || {
            let reference = TrackingReference::new(&reference_pyramid, &point_pairs, depths_slice)?;
            // Scratch per call: the class is frozen and shared between Python threads, and a
            // call already builds two pyramids, so these buffers cost next to nothing.
            let mut scratch = TrackerScratch::with_capacity(reference.num_points());
            tracker.track_with(&mut scratch, &reference, &target_pyramid, &guesses, &prior)
        })?;
        Ok(TrackingResult {
            inner: to_py(result)?,
            width: camera.width,
            height: camera.height,
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "Tracker(width={}, height={})",
            self.camera.width, self.camera.height
        )
    }
}

/// DSO's motion hypotheses as 4×4 `target_from_reference` arrays, in the order to try them.
#[pyfunction]
pub fn motion_hypotheses<'py>(
    py: Python<'py>,
    last_from_reference: &Bound<'py, PyAny>,
    last_from_previous: &Bound<'py, PyAny>,
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let a = isometry_from(last_from_reference, "last_from_reference")?;
    let b = isometry_from(last_from_previous, "last_from_previous")?;
    vo_core::motion_hypotheses(&a, &b)
        .iter()
        .map(|h| matrix_of(py, h))
        .collect()
}
