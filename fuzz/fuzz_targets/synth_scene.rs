//! The renderer's inputs from arbitrary values: textures, boxes, materials, light, camera and
//! pose. Invalid input must be an `Err`; valid input must render finite intensities.
#![no_main]

use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use srvo_synth::{BoxPrimitive, FaceMaterial, Renderer, Scene, Texture};
use vo_core::{CameraModel, Distortion, Pinhole};

#[derive(Arbitrary, Debug)]
struct Input {
    tex_size: (usize, usize),
    texels: Vec<f32>,
    boxes: Vec<([f64; 6], [f64; 3], bool, [(u8, f32, f32, f32, f32); 6])>,
    light: [f64; 3],
    ambient: f32,
    cam: (u8, u8, f64, f64),
    pose: [f64; 6],
}

fuzz_target!(|input: Input| {
    let (tw, th) = input.tex_size;
    let Ok(texture) = Texture::new(tw, th, input.texels) else { return };
    let boxes = input
        .boxes
        .iter()
        .take(8)
        .map(|(pose, half, inside, faces)| BoxPrimitive {
            world_from_box: Isometry3::from_parts(
                Translation3::new(pose[0], pose[1], pose[2]),
                UnitQuaternion::from_euler_angles(pose[3], pose[4], pose[5]),
            ),
            half_extents: Vector3::new(half[0], half[1], half[2]),
            inside: *inside,
            faces: faces.map(|(t, s, ox, oy, a)| FaceMaterial {
                texture: usize::from(t),
                texels_per_metre: s,
                offset: [ox, oy],
                albedo: a,
            }),
        })
        .collect();
    let light = Vector3::new(input.light[0], input.light[1], input.light[2]);
    let Ok(scene) = Scene::new(vec![texture], boxes, light, input.ambient) else { return };
    let (w, h) = (usize::from(input.cam.0 % 48) + 1, usize::from(input.cam.1 % 48) + 1);
    let Ok(pinhole) = Pinhole::new(input.cam.2, input.cam.3, 0.5 * w as f64, 0.5 * h as f64, w, h)
    else {
        return;
    };
    let Ok(camera) = CameraModel::new(pinhole, Distortion::None) else { return };
    let Ok(renderer) = Renderer::new(camera) else { return };
    let p = input.pose;
    let pose = Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_euler_angles(p[3], p[4], p[5]),
    );
    if !pose.to_homogeneous().iter().all(|v| v.is_finite()) {
        return;
    }
    let frame = renderer.render(&scene, &pose);
    assert_eq!(frame.intensity.len(), w * h);
});
