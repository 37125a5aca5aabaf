//! `Rectifier`: remap tables computed once, bilinear rectification per frame.

use numpy::{PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use vo_core::rectify::OutputCalibration;

use crate::arrays::{array_2d, borrow_2d, run_detached};
use crate::camera::Camera;
use crate::errors::to_py;

/// Rectifies raw frames of a (distorted) camera to a pinhole output.
#[pyclass(frozen, module = "srvo._srvo")]
pub struct Rectifier {
    inner: vo_core::Rectifier,
}

#[pymethods]
impl Rectifier {
    /// `output` is `"crop"`, `"full"`, `"none"` or a distortion-free [`Camera`] of the output size.
    #[new]
    fn new(
        camera: &Camera,
        output: &Bound<'_, PyAny>,
        width: usize,
        height: usize,
    ) -> PyResult<Self> {
        let spec = if let Ok(name) = output.extract::<String>() {
            match name.as_str() {
                "crop" => OutputCalibration::Crop,
                "full" => OutputCalibration::Full,
                "none" => OutputCalibration::None,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "output must be 'crop', 'full', 'none' or a Camera, got '{other}'"
                    )))
                }
            }
        } else if let Ok(cam) = output.extract::<PyRef<'_, Camera>>() {
            if !matches!(cam.inner.distortion, vo_core::Distortion::None) {
                return Err(PyValueError::new_err(
                    "explicit output camera must be undistorted",
                ));
            }
            OutputCalibration::Explicit(cam.inner.pinhole)
        } else {
            return Err(PyValueError::new_err(
                "output must be 'crop', 'full', 'none' or a Camera",
            ));
        };
        Ok(Self {
            inner: to_py(vo_core::Rectifier::new(camera.inner, spec, width, height))?,
        })
    }

    /// The pinhole camera of rectified frames.
    #[getter]
    fn output(&self) -> Camera {
        let pinhole = self.inner.output();
        Camera {
            inner: vo_core::CameraModel {
                pinhole,
                distortion: vo_core::Distortion::None,
            },
        }
    }

    /// The raw camera.
    #[getter]
    fn input(&self) -> Camera {
        Camera {
            inner: self.inner.input(),
        }
    }

    /// Raw-image `(x, y)` per output pixel as an `(H, W, 2)` float32 array (NaN where none):
    /// the `map1`/`map2` pair of `cv2.remap` in one array.
    fn remap<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let out = self.inner.output();
        let flat: Vec<f32> = self.inner.remap().iter().flat_map(|p| *p).collect();
        let arr = array_2d(py, flat, out.height * out.width, 2)?;
        arr.call_method1("reshape", ((out.height, out.width, 2),))
    }

    /// Rectifies an `(H, W)` float32 or uint8 raw frame; returns float32 at the output size
    /// (0 where the source falls outside the raw frame).
    fn rectify<'py>(
        &self,
        py: Python<'py>,
        image: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let input = self.inner.input().pinhole;
        let expected = format!("({}, {}) float32 or uint8 image", input.height, input.width);
        let raw: Vec<f32>;
        let f32_arr: PyReadonlyArray2<'py, f32>;
        let slice: &[f32] = if image.cast::<PyArray2<f32>>().is_ok() {
            let a = borrow_2d::<f32>(image, "image", &expected)?;
            check_shape(a.shape(), input.height, input.width, &expected)?;
            f32_arr = a;
            f32_arr
                .as_slice()
                .map_err(|e| PyValueError::new_err(e.to_string()))?
        } else {
            let a = borrow_2d::<u8>(image, "image", &expected)?;
            check_shape(a.shape(), input.height, input.width, &expected)?;
            let bytes = a
                .as_slice()
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            raw = bytes.iter().map(|&b| f32::from(b)).collect();
            &raw
        };
        let out = self.inner.output();
        let result = run_detached(py, || self.inner.rectify(slice))?;
        array_2d(py, to_py(result)?, out.height, out.width)
    }
}

fn check_shape(shape: &[usize], h: usize, w: usize, expected: &str) -> PyResult<()> {
    if shape == [h, w] {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "image: expected {expected}, got shape {shape:?}"
        )))
    }
}
