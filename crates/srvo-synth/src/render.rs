//! The ray caster.
//!
//! Camera rays are `d = (x, y, 1)` in the camera frame, `(x, y)` the normalised undistorted
//! coordinates of a pixel, so the ray parameter of a hit *is* its z-depth. Per frame, each box is
//! moved into its own frame once (`box_from_camera`); per pixel, a slab test against the boxes a
//! 16×16 tile can see (a bounding-sphere test against the tile's cone of rays) finds the nearest
//! face. Texture footprints come from exact ray differentials:
//! `∂P/∂u = t (∂d/∂u − d (n·∂d/∂u)/(n·d))`.

use nalgebra::{Isometry3, Matrix3, Point2, Point3, Vector2, Vector3};
use rayon::prelude::*;
use vo_core::CameraModel;

use crate::error::{Result, SynthError};
use crate::scene::{Scene, FACES};

/// Side of the square screen tiles used for culling, pixels.
const TILE: usize = 16;
/// Hits closer than this along the ray (metres of depth) are ignored.
const MIN_DEPTH: f32 = 1e-4;
/// Sub-pixel offsets of the 4-sample rotated grid used on geometric edges.
const EDGE_SAMPLES: [(f32, f32); 4] = [
    (-0.125, -0.375),
    (0.375, -0.125),
    (0.125, 0.375),
    (-0.375, 0.125),
];
/// Identifier of "no surface hit".
const MISS: u32 = u32::MAX;

/// One rendered frame: intensity (the scene's units, typically `[0, 1]`) and z-depth in metres,
/// both row-major. Pixels whose ray hits nothing have intensity 0 and depth `+inf`.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Shaded intensity per pixel.
    pub intensity: Vec<f32>,
    /// Depth along the optical axis per pixel (pixel centre), metres.
    pub depth: Vec<f32>,
}

/// Renders scenes through one camera; rays and tile cones are computed once here.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: CameraModel,
    width: usize,
    height: usize,
    /// Normalised `(x, y)` per pixel centre; NaN where the camera has no ray.
    rays: Vec<[f32; 2]>,
    /// `∂(x, y)/∂u` and `∂(x, y)/∂v` per pixel.
    ray_du: Vec<[f32; 2]>,
    ray_dv: Vec<[f32; 2]>,
    tiles_x: usize,
    tiles_y: usize,
    /// Per tile: unit axis of its ray cone and the cosine of the cone's half-angle.
    tile_axis: Vec<Vector3<f32>>,
    tile_half_angle: Vec<f32>,
}

/// Per-frame state of one box.
struct PlacedBox {
    box_from_camera_rot: Matrix3<f32>,
    camera_in_box: Vector3<f32>,
    half: Vector3<f32>,
    inside: bool,
    /// Shading factor (ambient + diffuse) per face.
    shade: [f32; FACES],
}

/// The nearest hit along one ray.
#[derive(Clone, Copy)]
struct Hit {
    t: f32,
    box_index: usize,
    axis: usize,
    /// `true` for the `+axis` face.
    positive: bool,
}

impl Renderer {
    /// Prepares rays for `camera` (its raw image size and distortion).
    ///
    /// # Errors
    /// [`SynthError::Camera`] is never returned for pixels without a ray (they render as misses);
    /// it is reserved for invalid cameras.
    pub fn new(camera: CameraModel) -> Result<Self> {
        let (width, height) = (camera.pinhole.width, camera.pinhole.height);
        let ray_at = |u: f64, v: f64| -> Option<Vector2<f64>> {
            camera
                .normalized_from_pixel(Point2::new(u, v))
                .ok()
                .filter(|p| p.iter().all(|c| c.is_finite()))
        };
        #[allow(clippy::cast_precision_loss, clippy::cast_possible_truncation)]
        let rays: Vec<[f32; 2]> = (0..width * height)
            .into_par_iter()
            .map(|i| {
                ray_at((i % width) as f64, (i / width) as f64)
                    .map_or([f32::NAN; 2], |p| [p.x as f32, p.y as f32])
            })
            .collect();
        #[allow(clippy::cast_precision_loss, clippy::cast_possible_truncation)]
        let derivative = |i: usize, du: f64, dv: f64| -> [f32; 2] {
            let (u, v) = ((i % width) as f64, (i / width) as f64);
            match (
                ray_at(u + du * 0.5, v + dv * 0.5),
                ray_at(u - du * 0.5, v - dv * 0.5),
            ) {
                (Some(a), Some(b)) => [(a.x - b.x) as f32, (a.y - b.y) as f32],
                _ => [0.0, 0.0],
            }
        };
        let ray_du: Vec<[f32; 2]> = (0..width * height)
            .into_par_iter()
            .map(|i| derivative(i, 1.0, 0.0))
            .collect();
        let ray_dv: Vec<[f32; 2]> = (0..width * height)
            .into_par_iter()
            .map(|i| derivative(i, 0.0, 1.0))
            .collect();
        let tiles_x = width.div_ceil(TILE);
        let tiles_y = height.div_ceil(TILE);
        let mut tile_axis = Vec::with_capacity(tiles_x * tiles_y);
        let mut tile_half_angle = Vec::with_capacity(tiles_x * tiles_y);
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let (axis, half_angle) = tile_cone(&rays, &ray_du, &ray_dv, width, height, tx, ty);
                tile_axis.push(axis);
                tile_half_angle.push(half_angle);
            }
        }
        Ok(Self {
            camera,
            width,
            height,
            rays,
            ray_du,
            ray_dv,
            tiles_x,
            tiles_y,
            tile_axis,
            tile_half_angle,
        })
    }

    /// The camera this renderer shoots rays through.
    #[must_use]
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// Renders `scene` seen from `world_from_camera`.
    #[must_use]
    pub fn render(&self, scene: &Scene, world_from_camera: &Isometry3<f64>) -> Frame {
        let n = self.width * self.height;
        let mut frame = Frame {
            width: self.width,
            height: self.height,
            intensity: vec![0.0; n],
            depth: vec![0.0; n],
        };
        self.render_buffers(
            scene,
            world_from_camera,
            &mut frame.intensity,
            &mut frame.depth,
        );
        frame
    }

    /// Renders into caller-owned buffers (row-major, the camera's size).
    ///
    /// # Errors
    /// [`SynthError::BadOutput`] when a buffer has the wrong length.
    pub fn render_into(
        &self,
        scene: &Scene,
        world_from_camera: &Isometry3<f64>,
        intensity: &mut [f32],
        depth: &mut [f32],
    ) -> Result<()> {
        let expected = self.width * self.height;
        for len in [intensity.len(), depth.len()] {
            if len != expected {
                return Err(SynthError::BadOutput { len, expected });
            }
        }
        self.render_buffers(scene, world_from_camera, intensity, depth);
        Ok(())
    }

    fn render_buffers(
        &self,
        scene: &Scene,
        world_from_camera: &Isometry3<f64>,
        intensity: &mut [f32],
        depth: &mut [f32],
    ) {
        let placed = place_boxes(scene, world_from_camera);
        let tile_boxes = self.cull(scene, world_from_camera);
        let w = self.width;
        let mut ids = vec![MISS; w * self.height];
        // Pass 1: one sample at each pixel centre.
        intensity
            .par_chunks_mut(w)
            .zip(depth.par_chunks_mut(w))
            .zip(ids.par_chunks_mut(w))
            .enumerate()
            .for_each(|(v, ((irow, drow), idrow))| {
                for u in 0..w {
                    let i = v * w + u;
                    let [x, y] = self.rays[i];
                    let candidates = &tile_boxes[(v / TILE) * self.tiles_x + u / TILE];
                    match nearest_hit(&placed, candidates, x, y) {
                        Some(hit) => {
                            irow[u] =
                                shade(scene, &placed, &hit, [x, y], self.ray_du[i], self.ray_dv[i]);
                            drow[u] = hit.t;
                            #[allow(clippy::cast_possible_truncation)]
                            let id =
                                (hit.box_index * FACES + face_index(hit.axis, hit.positive)) as u32;
                            idrow[u] = id;
                        }
                        None => {
                            irow[u] = 0.0;
                            drow[u] = f32::INFINITY;
                        }
                    }
                }
            });
        // Pass 2: supersample pixels on a geometric edge.
        let h = self.height;
        let ids = &ids;
        intensity
            .par_chunks_mut(w)
            .enumerate()
            .for_each(|(v, irow)| {
                for u in 0..w {
                    let id = ids[v * w + u];
                    let differs = (u > 0 && ids[v * w + u - 1] != id)
                        || (u + 1 < w && ids[v * w + u + 1] != id)
                        || (v > 0 && ids[(v - 1) * w + u] != id)
                        || (v + 1 < h && ids[(v + 1) * w + u] != id);
                    if !differs {
                        continue;
                    }
                    let i = v * w + u;
                    let [x, y] = self.rays[i];
                    if !x.is_finite() {
                        continue;
                    }
                    let (du, dv) = (self.ray_du[i], self.ray_dv[i]);
                    let candidates = &tile_boxes[(v / TILE) * self.tiles_x + u / TILE];
                    let mut sum = 0.0;
                    for (ox, oy) in EDGE_SAMPLES {
                        let sx = x + ox * du[0] + oy * dv[0];
                        let sy = y + ox * du[1] + oy * dv[1];
                        if let Some(hit) = nearest_hit(&placed, candidates, sx, sy) {
                            sum += shade(scene, &placed, &hit, [sx, sy], du, dv);
                        }
                    }
                    #[allow(clippy::cast_precision_loss)]
                    let mean = sum / EDGE_SAMPLES.len() as f32;
                    irow[u] = mean;
                }
            });
    }

    /// Per tile, the boxes whose bounding sphere meets the tile's cone of rays.
    fn cull(&self, scene: &Scene, world_from_camera: &Isometry3<f64>) -> Vec<Vec<u32>> {
        let camera_from_world = world_from_camera.inverse();
        let spheres: Vec<(Vector3<f32>, f32, bool)> = scene
            .boxes
            .iter()
            .map(|b| {
                // A point, not a vector: the box centre must be translated too.
                let c =
                    (camera_from_world * Point3::from(b.world_from_box.translation.vector)).coords;
                #[allow(clippy::cast_possible_truncation)]
                (c.cast::<f32>(), b.half_extents.norm() as f32, b.inside)
            })
            .collect();
        (0..self.tiles_x * self.tiles_y)
            .into_par_iter()
            .map(|t| {
                let axis = self.tile_axis[t];
                let half_angle = self.tile_half_angle[t];
                let mut list = Vec::new();
                for (k, (c, r, inside)) in spheres.iter().enumerate() {
                    let dist = c.norm();
                    let visible = *inside || dist <= *r || {
                        let angle = (axis.dot(c) / dist).clamp(-1.0, 1.0).acos();
                        angle - (r / dist).asin() <= half_angle
                    };
                    if visible {
                        #[allow(clippy::cast_possible_truncation)]
                        list.push(k as u32);
                    }
                }
                list
            })
            .collect()
    }
}

fn tile_cone(
    rays: &[[f32; 2]],
    ray_du: &[[f32; 2]],
    ray_dv: &[[f32; 2]],
    width: usize,
    height: usize,
    tx: usize,
    ty: usize,
) -> (Vector3<f32>, f32) {
    let (u0, v0) = (tx * TILE, ty * TILE);
    let (u1, v1) = ((u0 + TILE).min(width), (v0 + TILE).min(height));
    let unit = |i: usize| Vector3::new(rays[i][0], rays[i][1], 1.0).normalize();
    let mut axis = Vector3::zeros();
    let mut valid = Vec::new();
    for v in v0..v1 {
        for u in u0..u1 {
            let i = v * width + u;
            if rays[i][0].is_finite() {
                valid.push(i);
                axis += unit(i);
            }
        }
    }
    if valid.is_empty() {
        return (Vector3::z(), std::f32::consts::PI);
    }
    let axis = axis.normalize();
    let mut half_angle: f32 = 0.0;
    for &i in &valid {
        // Pad by one pixel of ray motion so edge sub-samples stay inside the cone.
        let pad = Vector2::new(ray_du[i][0], ray_du[i][1]).norm()
            + Vector2::new(ray_dv[i][0], ray_dv[i][1]).norm();
        let angle = axis.dot(&unit(i)).clamp(-1.0, 1.0).acos() + pad;
        half_angle = half_angle.max(angle);
    }
    (axis, half_angle)
}

fn place_boxes(scene: &Scene, world_from_camera: &Isometry3<f64>) -> Vec<PlacedBox> {
    scene
        .boxes
        .iter()
        .map(|b| {
            let box_from_camera = b.world_from_box.inverse() * world_from_camera;
            let rot = box_from_camera
                .rotation
                .to_rotation_matrix()
                .into_inner()
                .cast::<f32>();
            let camera_in_box = box_from_camera.translation.vector.cast::<f32>();
            let world_rot = b.world_from_box.rotation;
            let mut shade = [0.0; FACES];
            for (face, s) in shade.iter_mut().enumerate() {
                let axis = face / 2;
                let positive = face % 2 == 0;
                let mut normal = Vector3::zeros();
                normal[axis] = if positive { 1.0 } else { -1.0 };
                if b.inside {
                    normal = -normal;
                }
                let lambert = (world_rot * normal).dot(&scene.light_towards).max(0.0);
                #[allow(clippy::cast_possible_truncation)]
                let lambert = lambert as f32;
                *s = scene.ambient + (1.0 - scene.ambient) * lambert;
            }
            #[allow(clippy::cast_possible_truncation)]
            PlacedBox {
                box_from_camera_rot: rot,
                camera_in_box,
                half: b.half_extents.cast::<f32>(),
                inside: b.inside,
                shade,
            }
        })
        .collect()
}

#[inline]
fn face_index(axis: usize, positive: bool) -> usize {
    axis * 2 + usize::from(!positive)
}

#[inline]
fn nearest_hit(placed: &[PlacedBox], candidates: &[u32], x: f32, y: f32) -> Option<Hit> {
    if !x.is_finite() {
        return None;
    }
    let ray = Vector3::new(x, y, 1.0);
    let mut best: Option<Hit> = None;
    for &k in candidates {
        let k = k as usize;
        let b = &placed[k];
        let d = b.box_from_camera_rot * ray;
        let o = b.camera_in_box;
        let (mut t_near, mut near_axis) = (f32::NEG_INFINITY, 0);
        let (mut t_far, mut far_axis) = (f32::INFINITY, 0);
        for a in 0..3 {
            let inv = 1.0 / d[a];
            let t1 = (-b.half[a] - o[a]) * inv;
            let t2 = (b.half[a] - o[a]) * inv;
            let (lo, hi) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
            if lo > t_near {
                t_near = lo;
                near_axis = a;
            }
            if hi < t_far {
                t_far = hi;
                far_axis = a;
            }
        }
        if t_near > t_far {
            continue;
        }
        let candidate = if b.inside {
            (t_far > MIN_DEPTH).then(|| Hit {
                t: t_far,
                box_index: k,
                axis: far_axis,
                positive: d[far_axis] > 0.0,
            })
        } else {
            (t_near > MIN_DEPTH).then(|| Hit {
                t: t_near,
                box_index: k,
                axis: near_axis,
                positive: d[near_axis] < 0.0,
            })
        };
        if let Some(c) = candidate {
            if best.is_none_or(|bh| c.t < bh.t) {
                best = Some(c);
            }
        }
    }
    best
}

#[inline]
fn shade(
    scene: &Scene,
    placed: &[PlacedBox],
    hit: &Hit,
    xy: [f32; 2],
    du: [f32; 2],
    dv: [f32; 2],
) -> f32 {
    let b = &placed[hit.box_index];
    let face = face_index(hit.axis, hit.positive);
    let material = &scene.boxes[hit.box_index].faces[face];
    let rot = &b.box_from_camera_rot;
    let d = rot * Vector3::new(xy[0], xy[1], 1.0);
    let p = b.camera_in_box + d * hit.t;
    // Ray differentials projected onto the face plane.
    let a = hit.axis;
    let footprint_of = |dd: [f32; 2]| {
        let ddl = rot * Vector3::new(dd[0], dd[1], 0.0);
        ((ddl - d * (ddl[a] / d[a])) * hit.t).norm()
    };
    let footprint = footprint_of(du).max(footprint_of(dv)) * material.texels_per_metre;
    let (s, t) = match a {
        0 => (p.y, -p.z),
        1 => (p.x, -p.z),
        _ => (p.x, p.y),
    };
    let texture = &scene.textures[material.texture];
    let u = s * material.texels_per_metre + material.offset[0];
    let v = t * material.texels_per_metre + material.offset[1];
    material.albedo * b.shade[face] * texture.sample(u, v, footprint)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{BoxPrimitive, FaceMaterial};
    use crate::texture::Texture;
    use nalgebra::{Translation3, UnitQuaternion};
    use vo_core::{Distortion, Pinhole};

    fn room_scene() -> Scene {
        let tex: Vec<f32> = (0..64 * 64)
            .map(|i| ((i * 7919) % 97) as f32 / 97.0)
            .collect();
        let material = FaceMaterial {
            texture: 0,
            texels_per_metre: 40.0,
            offset: [0.0, 0.0],
            albedo: 1.0,
        };
        let room = BoxPrimitive {
            world_from_box: Isometry3::identity(),
            half_extents: Vector3::new(3.0, 3.0, 1.5),
            inside: true,
            faces: [material; FACES],
        };
        let crate_box = BoxPrimitive {
            world_from_box: Isometry3::from_parts(
                Translation3::new(2.0, 0.0, -1.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
            ),
            half_extents: Vector3::new(0.4, 0.4, 0.5),
            inside: false,
            faces: [material; FACES],
        };
        Scene::new(
            vec![Texture::new(64, 64, tex).unwrap()],
            vec![room, crate_box],
            Vector3::new(0.3, 0.2, 1.0),
            0.4,
        )
        .unwrap()
    }

    fn camera() -> CameraModel {
        CameraModel::new(
            Pinhole::new(100.0, 100.0, 79.5, 59.5, 160, 120).unwrap(),
            Distortion::None,
        )
        .unwrap()
    }

    /// Camera at the room centre looking along +x (camera z = world x, camera y = world −z).
    fn looking_along_x() -> Isometry3<f64> {
        let rot = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
        ));
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_rotation_matrix(&rot),
        )
    }

    #[test]
    fn depth_of_the_far_wall_is_exact() {
        let r = Renderer::new(camera()).unwrap();
        let f = r.render(&room_scene(), &looking_along_x());
        // Top-left pixels see the far wall at x = 3 (the crate is lower right), so z-depth = 3.
        let d = f.depth[10 * 160 + 10];
        assert!((d - 3.0).abs() < 1e-5, "depth {d}");
        assert!(f.intensity.iter().all(|v| v.is_finite() && *v >= 0.0));
        assert!(f.depth.iter().all(|v| *v > 0.0 && v.is_finite()));
    }

    #[test]
    fn culling_does_not_change_the_image() {
        let r = Renderer::new(camera()).unwrap();
        let scene = room_scene();
        // Off-centre and turned, so a culling bug that ignores the camera position shows.
        let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, -0.4);
        let pose =
            Isometry3::from_parts(Translation3::new(-1.2, 0.9, 0.3), turn) * looking_along_x();
        let culled = r.render(&scene, &pose);
        let placed = place_boxes(&scene, &pose);
        let all: Vec<u32> = (0..scene.boxes.len() as u32).collect();
        let mut crate_pixels = 0;
        for i in 0..160 * 120 {
            let [x, y] = r.rays[i];
            let hit = nearest_hit(&placed, &all, x, y).unwrap();
            assert!((hit.t - culled.depth[i]).abs() < 1e-6, "pixel {i}");
            crate_pixels += usize::from(hit.box_index == 1);
        }
        assert!(
            crate_pixels > 100,
            "the crate must be in view ({crate_pixels} pixels)"
        );
    }

    #[test]
    fn renders_through_a_fov_lens() {
        let p = Pinhole::from_relative(0.35, 0.44, 0.5, 0.5, 160, 128).unwrap();
        let cam = CameraModel::new(p, Distortion::Fov { omega: 0.93 }).unwrap();
        let r = Renderer::new(cam).unwrap();
        let f = r.render(&room_scene(), &looking_along_x());
        // This wide lens sees past 90 degrees in its corners: those pixels have no ray.
        let finite = f.depth.iter().filter(|v| v.is_finite()).count();
        assert!(finite > f.depth.len() * 9 / 10, "{finite} finite depths");
        assert!(f.depth[64 * 160 + 80].is_finite());
        for (d, i) in f.depth.iter().zip(&f.intensity) {
            assert!(d.is_finite() || *i == 0.0);
        }
    }

    #[test]
    fn output_buffers_are_checked() {
        let r = Renderer::new(camera()).unwrap();
        let mut a = vec![0.0; 10];
        let mut b = vec![0.0; 160 * 120];
        assert!(r
            .render_into(&room_scene(), &looking_along_x(), &mut a, &mut b)
            .is_err());
    }
}
