//! Rendered test scenes shared by the integration tests and the benches: a textured room with
//! two crates, seen by a 640×480 pinhole camera from about 1 m.
#![allow(
    dead_code,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    clippy::cast_possible_truncation,
    clippy::cast_sign_loss
)]

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};
use srvo_synth::scene::FACES;
use srvo_synth::{BoxPrimitive, FaceMaterial, Renderer, Scene, Texture};
use vo_core::geometry::exp_se3;
use vo_core::{CameraModel, Distortion, Pinhole, Pyramid, SelectionConfig, TrackingReference};

/// Image size of the tests.
pub const WIDTH: usize = 640;
/// Image size of the tests.
pub const HEIGHT: usize = 480;

/// A deterministic generator for textures and noise.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Multi-octave value noise on a wrapping `n × n` grid, values in about `[0, 1]`.
pub fn value_noise(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng(seed | 1);
    let mut out = vec![0.0f32; n * n];
    let mut amplitude = 1.0f32;
    let mut cell = 16.min(n);
    while cell >= 1 {
        let g = n / cell;
        let grid: Vec<f32> = (0..g * g).map(|_| rng.uniform() as f32).collect();
        for y in 0..n {
            for x in 0..n {
                let (fx, fy) = (x as f32 / cell as f32, y as f32 / cell as f32);
                let (x0, y0) = (fx.floor() as usize % g, fy.floor() as usize % g);
                let (x1, y1) = ((x0 + 1) % g, (y0 + 1) % g);
                let (tx, ty) = (fx.fract(), fy.fract());
                let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
                let top = grid[y0 * g + x0] * (1.0 - sx) + grid[y0 * g + x1] * sx;
                let bottom = grid[y1 * g + x0] * (1.0 - sx) + grid[y1 * g + x1] * sx;
                out[y * n + x] += amplitude * (top * (1.0 - sy) + bottom * sy);
            }
        }
        amplitude *= 0.85;
        cell /= 2;
    }
    // Stretch the contrast (a sum of octaves concentrates around its mean) into [0.05, 1].
    let mean = out.iter().sum::<f32>() / out.len() as f32;
    let spread =
        (out.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / out.len() as f32).sqrt();
    out.iter()
        .map(|v| (0.5 + 0.22 * (v - mean) / spread).clamp(0.05, 1.0))
        .collect()
}

/// The test room: 3 m × 3 m × 2.4 m, textured, with two niches in front of the far wall.
///
/// The niches are boxes seen from outside but flagged `inside`, so the camera sees their inner
/// far faces: a consistent opaque surface with exact depth. (Plain outside boxes are culled per
/// screen tile with a wrong bounding-sphere centre in srvo-synth's `Renderer::cull`, which
/// multiplies an `Isometry3` by a *vector*, dropping the translation; their silhouettes then
/// follow 16-pixel tiles instead of the geometry. Inside boxes are never culled.)
pub fn room_scene() -> Scene {
    let textures = vec![
        Texture::new(256, 256, value_noise(256, 7)).unwrap(),
        Texture::new(256, 256, value_noise(256, 11)).unwrap(),
        Texture::new(256, 256, value_noise(256, 13)).unwrap(),
    ];
    let face = |texture: usize, albedo: f32, offset: f32| FaceMaterial {
        texture,
        texels_per_metre: 250.0,
        offset: [offset, 2.0 * offset],
        albedo,
    };
    let room = BoxPrimitive {
        world_from_box: Isometry3::identity(),
        half_extents: Vector3::new(1.5, 1.5, 1.2),
        inside: true,
        faces: [
            face(0, 1.0, 0.0),
            face(1, 1.0, 30.0),
            face(2, 0.9, 60.0),
            face(0, 0.9, 90.0),
            face(1, 0.8, 10.0),
            face(2, 1.0, 50.0),
        ],
    };
    let crate_a = BoxPrimitive {
        world_from_box: Isometry3::from_parts(
            Translation3::new(1.2, 0.3, -0.15),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4),
        ),
        half_extents: Vector3::new(0.12, 0.12, 0.15),
        inside: true,
        faces: [face(1, 0.9, 5.0); FACES],
    };
    let crate_b = BoxPrimitive {
        world_from_box: Isometry3::from_parts(
            Translation3::new(1.3, -0.35, 0.2),
            UnitQuaternion::from_euler_angles(0.2, 0.0, -0.3),
        ),
        half_extents: Vector3::new(0.1, 0.15, 0.1),
        inside: true,
        faces: [face(2, 1.0, 17.0); FACES],
    };
    Scene::new(
        textures,
        vec![room, crate_a, crate_b],
        Vector3::new(0.3, 0.2, 1.0),
        0.45,
    )
    .unwrap()
}

/// The 640×480 pinhole camera of the tests.
pub fn pinhole() -> Pinhole {
    Pinhole::new(500.0, 500.0, 319.5, 239.5, WIDTH, HEIGHT).unwrap()
}

/// A renderer for [`pinhole`].
pub fn renderer() -> Renderer {
    Renderer::new(CameraModel::new(pinhole(), Distortion::None).unwrap()).unwrap()
}

/// The reference camera: 1 m in front of the far wall (x = 1.5), looking along +x.
pub fn world_from_reference() -> Isometry3<f64> {
    let rot = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
    ));
    Isometry3::from_parts(
        Translation3::new(0.5, 0.0, 0.0),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// `world_from_reference · exp(ξ)`: a camera moved by `ξ = [ρ; ω]` in the reference frame.
pub fn moved(xi: [f64; 6]) -> Isometry3<f64> {
    world_from_reference() * exp_se3(&Vector6::from(xi))
}

/// A rendered frame: intensities in 0–255 units and depth, row-major.
pub struct Rendered {
    pub intensity: Vec<f32>,
    pub depth: Vec<f32>,
}

pub fn render(renderer: &Renderer, scene: &Scene, world_from_camera: &Isometry3<f64>) -> Rendered {
    let f = renderer.render(scene, world_from_camera);
    Rendered {
        intensity: f.intensity.iter().map(|v| v * 255.0).collect(),
        depth: f.depth,
    }
}

/// Sets a fraction of the pixels to 0 or 255 (salt and pepper).
pub fn salt_and_pepper(image: &mut [f32], fraction: f64, seed: u64) {
    let mut rng = Rng(seed | 1);
    for v in image.iter_mut() {
        if rng.uniform() < fraction {
            *v = if rng.uniform() < 0.5 { 0.0 } else { 255.0 };
        }
    }
}

/// Pyramid, selected points with their true inverse depths, the tracking reference and the
/// mean depth of the points.
pub fn reference_from(
    frame: &Rendered,
    config: &SelectionConfig,
) -> (Pyramid, Vec<[f64; 2]>, Vec<f64>, TrackingReference, f64) {
    let pyramid = Pyramid::from_f32(&pinhole(), &frame.intensity).unwrap();
    let selected = vo_core::select_pixels(&pyramid, config).unwrap();
    let points: Vec<[f64; 2]> = selected
        .iter()
        .map(|s| [f64::from(s.x), f64::from(s.y)])
        .collect();
    let inverse_depths: Vec<f64> = selected
        .iter()
        .map(|s| 1.0 / f64::from(frame.depth[s.y as usize * WIDTH + s.x as usize]))
        .collect();
    let reference = TrackingReference::new(&pyramid, &points, &inverse_depths).unwrap();
    let mean_depth =
        inverse_depths.iter().map(|d| 1.0 / d).sum::<f64>() / inverse_depths.len() as f64;
    (pyramid, points, inverse_depths, reference, mean_depth)
}
