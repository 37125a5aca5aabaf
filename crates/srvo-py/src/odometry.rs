//! `Odometry`: the streaming monocular odometry of `vo-core` (`System`), one frame per call.
//!
//! Frames are `(H, W)` `uint8` or `float32` arrays (0–255 units; photometrically corrected
//! values may exceed 255) of the rectified pinhole camera. The GIL is released while a frame
//! is processed; results are small owned objects.

use nalgebra::Isometry3;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vo_core::{OdometryConfig, Pinhole, System};

use crate::arrays::{array_2d, borrow_2d, run_detached};
use crate::camera::Camera;
use crate::errors::to_py;

fn pose_rows(pose: &Isometry3<f64>) -> [f64; 16] {
    let m = pose.to_homogeneous();
    std::array::from_fn(|i| m[(i / 4, i % 4)])
}

fn poses_array<'py>(py: Python<'py>, poses: &[Isometry3<f64>]) -> PyResult<Bound<'py, PyAny>> {
    let data: Vec<f64> = poses.iter().flat_map(pose_rows).collect();
    Ok(PyArray1::from_vec(py, data)
        .reshape([poses.len(), 4, 4])?
        .into_any())
}

/// Applies a config given as `None`, a preset name, or a dict (`"preset"` plus overrides).
fn config_from(config: Option<&Bound<'_, PyAny>>) -> PyResult<OdometryConfig> {
    let Some(obj) = config else {
        return Ok(OdometryConfig::default());
    };
    if obj.is_none() {
        return Ok(OdometryConfig::default());
    }
    if let Ok(name) = obj.extract::<String>() {
        return to_py(OdometryConfig::preset(&name));
    }
    let Ok(dict) = obj.cast::<PyDict>() else {
        return Err(PyValueError::new_err(
            "config: expected None, a preset name ('default' or 'fast') or a dict",
        ));
    };
    let mut c = match dict.get_item("preset")? {
        Some(p) => to_py(OdometryConfig::preset(&p.extract::<String>()?))?,
        None => OdometryConfig::default(),
    };
    for (key, value) in dict.iter() {
        let key: String = key.extract()?;
        if key == "preset" {
            continue;
        }
        let bad = |e: PyErr| PyValueError::new_err(format!("config[{key:?}]: {e}"));
        // Each config key and the field it sets; the list in the error message is this table.
        macro_rules! keys {
            ($($name:literal => $($field:ident).+),* $(,)?) => {
                match key.as_str() {
                    $($name => c.$($field).+ = value.extract().map_err(bad)?,)*
                    other => {
                        let known: &[&str] = &["preset", $($name),*];
                        return Err(PyValueError::new_err(format!(
                            "config: unknown key {other:?}; known: {}",
                            known.join(", ")
                        )));
                    }
                }
            };
        }
        keys! {
            "active_points" => active_points,
            "immature_points" => selection.target_points,
            "min_keyframes" => min_keyframes,
            "max_keyframes" => max_keyframes,
            "ba_iterations" => ba_iterations,
            "keyframe_weight" => keyframe_weight,
            "keyframe_rmse_factor" => keyframe_rmse_factor,
            "huber" => huber,
            "gradient_weight_c2" => gradient_weight_c2,
            "trace_outlier_energy" => trace_outlier_energy,
            "max_pixel_search" => max_pixel_search,
            "min_trace_quality" => min_trace_quality,
            "max_activation_interval" => max_activation_interval,
            "trace_slack_interval" => trace_slack_interval,
            "min_idepth_hessian_activate" => min_idepth_hessian_activate,
            "min_idepth_hessian_marginalize" => min_idepth_hessian_marginalize,
            "min_points_remaining" => min_points_remaining,
            "marginalization_weight" => marginalization_weight,
            "first_estimate_jacobians" => first_estimate_jacobians,
            "keep_marginal_gradient" => keep_marginal_gradient,
            "drop_outlier_residuals" => drop_outlier_residuals,
            "optimize_affine" => tracker.optimize_affine,
            "lost_rmse_factor" => lost_rmse_factor,
            "min_inlier_fraction" => min_inlier_fraction,
            "recovery_frames" => recovery_frames,
            "recovery_keyframes" => recovery_keyframes,
            "impulse_threshold" => impulse_threshold,
            "impulse_min_fraction" => impulse_min_fraction,
            "max_working_pixels" => max_working_pixels,
            "keep_map_points" => keep_map_points,
            "prune_immature" => prune_immature,
            "min_idepth" => min_idepth,
            "init_snap_translation" => init_snap_translation,
            "init_snap_threshold" => init_snap_threshold,
            "init_snap_rmse_rise" => init_snap_rmse_rise,
            "init_frames_after_snap" => init_frames_after_snap,
            "max_frames_between_keyframes" => max_frames_between_keyframes,
        }
    }
    to_py(c.validate())?;
    Ok(c)
}

/// The result of one frame.
#[pyclass(frozen, module = "srvo._srvo")]
pub struct OdometryResult {
    inner: vo_core::FrameResult,
}

#[pymethods]
impl OdometryResult {
    /// The 4×4 camera-to-world pose (float64), always finite.
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array_2d(py, pose_rows(&self.inner.world_from_cam).to_vec(), 4, 4)
    }
    /// `"initializing"`, `"tracking"` or `"lost"`.
    #[getter]
    fn status(&self) -> &'static str {
        self.inner.status.name()
    }
    /// Active points in the window after this frame.
    #[getter]
    fn active_points(&self) -> usize {
        self.inner.active_points
    }
    /// Whether the frame became a keyframe.
    #[getter]
    fn is_keyframe(&self) -> bool {
        self.inner.is_keyframe
    }
    /// Wall-clock time of the call in Rust, milliseconds.
    #[getter]
    fn milliseconds(&self) -> f64 {
        self.inner.milliseconds
    }
    /// Index of the frame in the stream.
    #[getter]
    fn index(&self) -> usize {
        self.inner.index
    }
    /// Timestamp given with the frame, seconds.
    #[getter]
    fn timestamp(&self) -> f64 {
        self.inner.timestamp
    }
    /// Final tracking RMSE (NaN when the frame was not tracked).
    #[getter]
    fn tracking_rmse(&self) -> f64 {
        self.inner.tracking_rmse
    }
    /// The frame's trajectory segment: 0 for the first map, one more for each new map started
    /// after tracking was given up (segments share no scale).
    #[getter]
    fn segment(&self) -> usize {
        self.inner.segment
    }
    /// Why the frame could not be tracked (`"energy_jump"`, `"too_few_inliers"`,
    /// `"not_tracked"`, ...), or `None`. Set on lost frames and on the frame that starts a new
    /// segment's initialisation.
    #[getter]
    fn loss_reason(&self) -> Option<&'static str> {
        self.inner.loss.map(vo_core::LossReason::name)
    }

    fn __repr__(&self) -> String {
        let t = self.inner.world_from_cam.translation.vector;
        format!(
            "OdometryResult(index={}, status='{}', segment={}, keyframe={}, points={}, position=[{:.4}, {:.4}, {:.4}], ms={:.2})",
            self.inner.index,
            self.status(),
            self.inner.segment,
            if self.inner.is_keyframe { "True" } else { "False" },
            self.inner.active_points,
            t.x,
            t.y,
            t.z,
            self.inner.milliseconds
        )
    }
}

/// Monocular direct sparse odometry (DSO-class): feed rectified frames in order.
#[pyclass(module = "srvo._srvo")]
pub struct Odometry {
    camera: Pinhole,
    system: System,
    scratch: Vec<f32>,
}

#[pymethods]
impl Odometry {
    #[new]
    #[pyo3(signature = (camera, config = None))]
    fn new(camera: &Camera, config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        if camera.inner.distortion != vo_core::Distortion::None {
            return Err(PyValueError::new_err(
                "camera: the odometry needs a rectified pinhole camera (distortion 'none'); \
                 rectify the frames first (Sequence.rectified)",
            ));
        }
        let pinhole = camera.inner.pinhole;
        let config = config_from(config)?;
        Ok(Self {
            camera: pinhole,
            system: to_py(System::new(pinhole, config))?,
            scratch: Vec::new(),
        })
    }

    /// Processes one frame: `image` (H, W) uint8 or float32, `timestamp` in seconds,
    /// `exposure` in milliseconds when known (then for every frame).
    #[pyo3(signature = (image, timestamp, exposure = None))]
    fn track(
        &mut self,
        py: Python<'_>,
        image: &Bound<'_, PyAny>,
        timestamp: f64,
        exposure: Option<f64>,
    ) -> PyResult<OdometryResult> {
        let (w, h) = (self.camera.width, self.camera.height);
        let expected = "(H, W) uint8 or float32 image";
        let shape_error = |shape: &[usize]| {
            PyValueError::new_err(format!(
                "image: expected shape ({h}, {w}) for the camera, got {shape:?}"
            ))
        };
        let mut buffer = std::mem::take(&mut self.scratch);
        buffer.clear();
        if obj_is_u8(image) {
            let a: PyReadonlyArray2<'_, u8> = borrow_2d::<u8>(image, "image", expected)?;
            if a.shape() != [h, w] {
                return Err(shape_error(a.shape()));
            }
            let s = a
                .as_slice()
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            buffer.extend(s.iter().map(|&v| f32::from(v)));
        } else {
            let a: PyReadonlyArray2<'_, f32> = borrow_2d::<f32>(image, "image", expected)?;
            if a.shape() != [h, w] {
                return Err(shape_error(a.shape()));
            }
            let s = a
                .as_slice()
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            if let Err(vo_core::VoError::NonFinite { index: i, .. }) =
                vo_core::image::check_finite("image", s)
            {
                return Err(PyValueError::new_err(format!(
                    "image: pixel ({}, {}) is {} (frames must be finite)",
                    i % w,
                    i / w,
                    s[i]
                )));
            }
            buffer.extend_from_slice(s);
        }
        let system = &mut self.system;
        let result = run_detached(py, || system.track(&buffer, timestamp, exposure))?;
        self.scratch = buffer;
        Ok(OdometryResult {
            inner: to_py(result)?,
        })
    }

    /// Every tracked frame: `(indices (N,) int64, timestamps (N,) float64, poses (N, 4, 4))`,
    /// camera-to-world through each frame's keyframe's latest estimate.
    fn trajectory<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let t = self.system.trajectory();
        let idx: Vec<i64> = t
            .iter()
            .map(|p| i64::try_from(p.index).unwrap_or(i64::MAX))
            .collect();
        let ts: Vec<f64> = t.iter().map(|p| p.timestamp).collect();
        let poses: Vec<Isometry3<f64>> = t.iter().map(|p| p.world_from_cam).collect();
        Ok((
            PyArray1::from_vec(py, idx).into_any(),
            PyArray1::from_vec(py, ts).into_any(),
            poses_array(py, &poses)?,
        ))
    }

    /// The segment of every row of :meth:`trajectory`, `(N,)` int64.
    fn trajectory_segments<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let s: Vec<i64> = self
            .system
            .trajectory()
            .iter()
            .map(|p| i64::try_from(p.segment).unwrap_or(i64::MAX))
            .collect();
        PyArray1::from_vec(py, s).into_any()
    }

    /// Every frame's segment, in order since the last reset (aligned with :meth:`statuses`).
    fn segments(&self) -> Vec<usize> {
        self.system.frames().iter().map(|f| f.segment).collect()
    }

    /// Every frame's status now, in order since the last reset: `"initializing"`,
    /// `"tracking"` or `"lost"`. A frame seen while initialising reads `"tracking"` here once
    /// the map exists and it was tracked against the first keyframe (its `track` result said
    /// `"initializing"`).
    fn statuses(&self) -> Vec<&'static str> {
        self.system
            .frames()
            .iter()
            .map(|f| f.status.name())
            .collect()
    }

    /// Keyframes: `(indices (K,) int64, timestamps (K,) float64, poses (K, 4, 4))`.
    fn keyframes<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let k = self.system.keyframes();
        let idx: Vec<i64> = k
            .iter()
            .map(|p| i64::try_from(p.frame_index).unwrap_or(i64::MAX))
            .collect();
        let ts: Vec<f64> = k.iter().map(|p| p.timestamp).collect();
        let poses: Vec<Isometry3<f64>> = k.iter().map(|p| p.world_from_cam).collect();
        Ok((
            PyArray1::from_vec(py, idx).into_any(),
            PyArray1::from_vec(py, ts).into_any(),
            poses_array(py, &poses)?,
        ))
    }

    /// World coordinates of the map's points, `(N, 3)` float32.
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let p = self.system.points();
        let n = p.len();
        array_2d(py, p.into_iter().flatten().collect::<Vec<f32>>(), n, 3)
    }

    /// Forgets the map; the next frame starts a new initialisation in a new segment.
    fn reset(&mut self) {
        self.system.reset();
    }

    /// The camera the engine works in: the input camera, or its pixel-area reduction when
    /// the configuration sets `max_working_pixels` (the fast preset: about 424×320). Poses and
    /// points do not depend on it.
    #[getter]
    fn working_camera(&self) -> Camera {
        Camera {
            inner: vo_core::CameraModel {
                pinhole: *self.system.camera(),
                distortion: vo_core::Distortion::None,
            },
        }
    }

    /// Whether a map exists.
    #[getter]
    fn is_initialized(&self) -> bool {
        self.system.is_initialized()
    }

    /// The current trajectory segment.
    #[getter]
    fn segment(&self) -> usize {
        self.system.segment()
    }

    /// Frames processed since the last reset.
    #[getter]
    fn num_frames(&self) -> usize {
        self.system.frames().len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Odometry(width={}, height={}, frames={}, keyframes={})",
            self.camera.width,
            self.camera.height,
            self.system.frames().len(),
            self.system.keyframes().len()
        )
    }
}

fn obj_is_u8(obj: &Bound<'_, PyAny>) -> bool {
    obj.extract::<PyReadonlyArray2<'_, u8>>().is_ok()
}
