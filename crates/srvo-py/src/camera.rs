//! `Camera`: the `vo-core` camera model as a frozen Python class.

use nalgebra::{Point2, Vector2, Vector3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use vo_core::{CameraModel, Distortion, Pinhole};

use crate::arrays::{array_2d, borrow_points, run_detached};
use crate::errors::to_py;

/// A camera: pinhole intrinsics in pixels (pixel-centre convention) plus a lens distortion.
///
/// `distortion` is `none`, `fov` (`omega`), `radtan` (`k1 k2 p1 p2`), `plumb_bob`
/// (`k1 k2 p1 p2 k3`, OpenCV order), `rational` (`k1 k2 p1 p2 k3 k4 k5 k6`) or `equidistant`
/// (`k1 k2 k3 k4`, OpenCV fisheye).
#[pyclass(frozen, module = "srvo._srvo", eq)]
#[derive(Clone, PartialEq)]
pub struct Camera {
    pub(crate) inner: CameraModel,
}

fn distortion_from(name: &str, params: &[f64]) -> PyResult<Distortion> {
    let need = |n: usize| -> PyResult<()> {
        if params.len() == n {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!(
                "distortion '{name}' takes {n} parameters, got {}",
                params.len()
            )))
        }
    };
    match name {
        "none" | "pinhole" => {
            need(0)?;
            Ok(Distortion::None)
        }
        "fov" => {
            need(1)?;
            Ok(Distortion::Fov { omega: params[0] })
        }
        "radtan" => {
            need(4)?;
            Ok(Distortion::RadTan {
                k1: params[0],
                k2: params[1],
                p1: params[2],
                p2: params[3],
            })
        }
        "equidistant" => {
            need(4)?;
            Ok(Distortion::Equidistant {
                k: [params[0], params[1], params[2], params[3]],
            })
        }
        "plumb_bob" => {
            need(5)?;
            Ok(Distortion::PlumbBob {
                k: [params[0], params[1], params[2], params[3], params[4]],
            })
        }
        "rational" => {
            need(8)?;
            let mut k = [0.0; 8];
            k.copy_from_slice(params);
            Ok(Distortion::Rational { k })
        }
        other => Err(PyValueError::new_err(format!(
            "unknown distortion '{other}': expected none, fov, radtan, plumb_bob, rational \
             or equidistant"
        ))),
    }
}

#[pymethods]
impl Camera {
    #[new]
    #[pyo3(signature = (width, height, fx, fy, cx, cy, *, distortion = "none", params = vec![]))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        width: usize,
        height: usize,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        distortion: &str,
        params: Vec<f64>,
    ) -> PyResult<Self> {
        let pinhole = to_py(Pinhole::new(fx, fy, cx, cy, width, height))?;
        let inner = to_py(CameraModel::new(
            pinhole,
            distortion_from(distortion, &params)?,
        ))?;
        Ok(Self { inner })
    }

    /// Image width, pixels.
    #[getter]
    fn width(&self) -> usize {
        self.inner.pinhole.width
    }
    /// Image height, pixels.
    #[getter]
    fn height(&self) -> usize {
        self.inner.pinhole.height
    }
    /// Focal length x, pixels.
    #[getter]
    fn fx(&self) -> f64 {
        self.inner.pinhole.fx
    }
    /// Focal length y, pixels.
    #[getter]
    fn fy(&self) -> f64 {
        self.inner.pinhole.fy
    }
    /// Principal point x, pixels.
    #[getter]
    fn cx(&self) -> f64 {
        self.inner.pinhole.cx
    }
    /// Principal point y, pixels.
    #[getter]
    fn cy(&self) -> f64 {
        self.inner.pinhole.cy
    }

    /// The distortion model's name.
    #[getter]
    fn distortion(&self) -> &'static str {
        match self.inner.distortion {
            Distortion::None => "none",
            Distortion::Fov { .. } => "fov",
            Distortion::RadTan { .. } => "radtan",
            Distortion::Equidistant { .. } => "equidistant",
            Distortion::PlumbBob { .. } => "plumb_bob",
            Distortion::Rational { .. } => "rational",
        }
    }

    /// The distortion parameters.
    #[getter]
    fn params(&self) -> Vec<f64> {
        match self.inner.distortion {
            Distortion::None => vec![],
            Distortion::Fov { omega } => vec![omega],
            Distortion::RadTan { k1, k2, p1, p2 } => vec![k1, k2, p1, p2],
            Distortion::Equidistant { k } => k.to_vec(),
            Distortion::PlumbBob { k } => k.to_vec(),
            Distortion::Rational { k } => k.to_vec(),
        }
    }

    /// Intrinsics relative to the image size, `(fx/w, fy/h, (cx+0.5)/w, (cy+0.5)/h)`.
    fn relative(&self) -> (f64, f64, f64, f64) {
        let r = self.inner.pinhole.relative();
        (r[0], r[1], r[2], r[3])
    }

    /// The camera after resampling by `(scale_x, scale_y)` to `width × height`
    /// (`cx' = (cx + 0.5)·s − 0.5`); the distortion acts on normalised points and is kept.
    fn scaled(&self, scale_x: f64, scale_y: f64, width: usize, height: usize) -> PyResult<Self> {
        let pinhole = to_py(self.inner.pinhole.scaled(scale_x, scale_y, width, height))?;
        Ok(Self {
            inner: CameraModel {
                pinhole,
                ..self.inner
            },
        })
    }

    /// The camera after cropping `left` columns and `top` rows, keeping `width × height`.
    fn cropped(&self, left: usize, top: usize, width: usize, height: usize) -> PyResult<Self> {
        let pinhole = to_py(self.inner.pinhole.cropped(left, top, width, height))?;
        Ok(Self {
            inner: CameraModel {
                pinhole,
                ..self.inner
            },
        })
    }

    /// Pixels of `(N, 3)` points in the camera frame; NaN rows for points behind the camera.
    fn project<'py>(
        &self,
        py: Python<'py>,
        points_in_camera: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let arr = borrow_points(points_in_camera, "points_in_camera", 3)?;
        let view = arr.as_array();
        let cam = self.inner;
        let out: Vec<f64> = run_detached(py, || {
            view.outer_iter()
                .flat_map(|p| {
                    cam.project(&Vector3::new(p[0], p[1], p[2]))
                        .map_or([f64::NAN; 2], |uv| [uv.x, uv.y])
                })
                .collect()
        })?;
        array_2d(py, out, view.nrows(), 2)
    }

    /// Raw-image pixels of `(N, 2)` normalised undistorted points.
    fn pixel_from_normalized<'py>(
        &self,
        py: Python<'py>,
        xy: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let arr = borrow_points(xy, "xy", 2)?;
        let view = arr.as_array();
        let cam = self.inner;
        let out: Vec<f64> = run_detached(py, || {
            view.outer_iter()
                .flat_map(|p| {
                    let uv = cam.pixel_from_normalized(Vector2::new(p[0], p[1]));
                    [uv.x, uv.y]
                })
                .collect()
        })?;
        array_2d(py, out, view.nrows(), 2)
    }

    /// Normalised undistorted points of `(N, 2)` raw pixels; NaN rows where none exists.
    fn normalized_from_pixel<'py>(
        &self,
        py: Python<'py>,
        uv: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let arr = borrow_points(uv, "uv", 2)?;
        let view = arr.as_array();
        let cam = self.inner;
        let out: Vec<f64> = run_detached(py, || {
            view.outer_iter()
                .flat_map(|p| {
                    cam.normalized_from_pixel(Point2::new(p[0], p[1]))
                        .map_or([f64::NAN; 2], |xy| [xy.x, xy.y])
                })
                .collect()
        })?;
        array_2d(py, out, view.nrows(), 2)
    }

    /// The 3×3 calibration matrix.
    fn k_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let k = self.inner.pinhole.k_matrix();
        let rows: Vec<f64> = (0..3)
            .flat_map(|r| (0..3).map(move |c| k[(r, c)]))
            .collect();
        array_2d(py, rows, 3, 3)
    }

    fn __repr__(&self) -> String {
        let p = &self.inner.pinhole;
        format!(
            "Camera(width={}, height={}, fx={}, fy={}, cx={}, cy={}, distortion='{}', params={:?})",
            p.width,
            p.height,
            p.fx,
            p.fy,
            p.cx,
            p.cy,
            self.distortion(),
            self.params()
        )
    }
}
