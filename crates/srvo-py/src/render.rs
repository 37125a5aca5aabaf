//! `Scene` and `Renderer`: the synthetic-sequence ray caster.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use numpy::PyUntypedArrayMethods;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use srvo_synth::scene::FACES;
use srvo_synth::{BoxPrimitive, FaceMaterial, Texture};

use crate::arrays::{array_2d, borrow_2d, run_detached};
use crate::camera::Camera;
use crate::errors::to_py;

/// Columns of one box row: pose (12), half extents (3), inside flag (1), 6 faces × 5.
const BOX_COLUMNS: usize = 16 + FACES * 5;
/// Largest deviation of `RᵀR` from identity accepted as a rotation.
const ROTATION_TOLERANCE: f64 = 1e-6;

/// A textured box scene (see `srvo.data.scene` for the row layout of `boxes`).
#[pyclass(frozen, module = "srvo._srvo")]
pub struct Scene {
    inner: srvo_synth::Scene,
}

fn isometry_from_rows(rows: &[f64], what: &str) -> PyResult<Isometry3<f64>> {
    let r = Matrix3::new(
        rows[0], rows[1], rows[2], rows[4], rows[5], rows[6], rows[8], rows[9], rows[10],
    );
    let t = Vector3::new(rows[3], rows[7], rows[11]);
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    let is_pose =
        err < ROTATION_TOLERANCE && r.determinant() > 0.0 && t.iter().all(|v| v.is_finite());
    if !is_pose {
        return Err(PyValueError::new_err(format!(
            "{what}: the 3x3 block is not a rotation (|RᵀR − I| = {err:e})"
        )));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(Translation3::from(t), rot))
}

#[pymethods]
impl Scene {
    #[new]
    #[pyo3(signature = (textures, boxes, *, light_towards = (0.3, 0.2, 1.0), ambient = 0.45))]
    fn new(
        textures: Vec<Bound<'_, PyAny>>,
        boxes: &Bound<'_, PyAny>,
        light_towards: (f64, f64, f64),
        ambient: f32,
    ) -> PyResult<Self> {
        let mut texs = Vec::with_capacity(textures.len());
        for (index, t) in textures.iter().enumerate() {
            let arr = borrow_2d::<f32>(t, &format!("textures[{index}]"), "(H, W) float32 array")?;
            let (h, w) = (arr.shape()[0], arr.shape()[1]);
            let data = arr
                .as_slice()
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .to_vec();
            texs.push(
                Texture::new(w, h, data)
                    .map_err(|e| PyValueError::new_err(format!("textures[{index}]: {e}")))?,
            );
        }
        let expected = format!("(N, {BOX_COLUMNS}) float64 array");
        let arr = borrow_2d::<f64>(boxes, "boxes", &expected)?;
        if arr.shape()[1] != BOX_COLUMNS {
            return Err(PyValueError::new_err(format!(
                "boxes: expected {expected}, got shape {:?}",
                arr.shape()
            )));
        }
        let view = arr.as_array();
        let mut prims = Vec::with_capacity(view.nrows());
        for (index, row) in view.outer_iter().enumerate() {
            let row: Vec<f64> = row.iter().copied().collect();
            if !row.iter().all(|v| v.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "boxes[{index}]: non-finite value"
                )));
            }
            let world_from_box = isometry_from_rows(&row[..12], &format!("boxes[{index}]"))?;
            let mut faces = [FaceMaterial {
                texture: 0,
                texels_per_metre: 1.0,
                offset: [0.0; 2],
                albedo: 1.0,
            }; FACES];
            for (f, face) in faces.iter_mut().enumerate() {
                let c = &row[16 + f * 5..21 + f * 5];
                if c[0] < 0.0 || c[0].fract() != 0.0 {
                    return Err(PyValueError::new_err(format!(
                        "boxes[{index}]: face {f} texture index {}",
                        c[0]
                    )));
                }
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                let texture = c[0] as usize;
                #[allow(clippy::cast_possible_truncation)]
                let material = FaceMaterial {
                    texture,
                    texels_per_metre: c[1] as f32,
                    offset: [c[2] as f32, c[3] as f32],
                    albedo: c[4] as f32,
                };
                *face = material;
            }
            prims.push(BoxPrimitive {
                world_from_box,
                half_extents: Vector3::new(row[12], row[13], row[14]),
                inside: row[15] != 0.0,
                faces,
            });
        }
        let light = Vector3::new(light_towards.0, light_towards.1, light_towards.2);
        Ok(Self {
            inner: to_py(srvo_synth::Scene::new(texs, prims, light, ambient))?,
        })
    }

    /// Number of boxes.
    #[getter]
    fn num_boxes(&self) -> usize {
        self.inner.boxes.len()
    }

    /// Number of textures.
    #[getter]
    fn num_textures(&self) -> usize {
        self.inner.textures.len()
    }
}

/// Renders scenes through one camera (rays are precomputed at construction).
#[pyclass(frozen, module = "srvo._srvo")]
pub struct Renderer {
    inner: srvo_synth::Renderer,
}

#[pymethods]
impl Renderer {
    #[new]
    fn new(camera: &Camera) -> PyResult<Self> {
        Ok(Self {
            inner: to_py(srvo_synth::Renderer::new(camera.inner))?,
        })
    }

    /// The camera.
    #[getter]
    fn camera(&self) -> Camera {
        Camera {
            inner: *self.inner.camera(),
        }
    }

    /// Renders `scene` from the 4×4 camera-to-world pose; returns `(intensity, depth)`, both
    /// `(H, W)` float32 (depth is z in metres, `inf` where no surface is hit).
    fn render<'py>(
        &self,
        py: Python<'py>,
        scene: &Scene,
        world_from_camera: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let arr = borrow_2d::<f64>(
            world_from_camera,
            "world_from_camera",
            "(4, 4) float64 array",
        )?;
        if arr.shape() != [4, 4] {
            return Err(PyValueError::new_err(format!(
                "world_from_camera: expected (4, 4) float64 array, got shape {:?}",
                arr.shape()
            )));
        }
        let rows: Vec<f64> = arr.as_array().iter().copied().collect();
        let pose = isometry_from_rows(&rows[..12], "world_from_camera")?;
        let frame = run_detached(py, || self.inner.render(&scene.inner, &pose))?;
        let (w, h) = (frame.width, frame.height);
        Ok((
            array_2d(py, frame.intensity, h, w)?,
            array_2d(py, frame.depth, h, w)?,
        ))
    }
}
