//! Renderer speed: one 640×480 frame of a furnished room (criterion).
//!
//! The target is ≥ 20 frames/s at 640×480 on the 2-core CI machine, i.e. ≤ 50 ms a frame
//! including the Python side; this bench measures the ray caster alone, on all cores and on one.

#![allow(clippy::expect_used, missing_docs)] // a bench: setup failures should abort loudly

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use srvo_synth::{BoxPrimitive, FaceMaterial, Renderer, Scene, Texture};
use vo_core::{CameraModel, Distortion, Pinhole};

/// A deterministic pseudo-random texture (xorshift), so the bench needs no files.
fn texture(seed: u64, size: usize) -> Texture {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let data = (0..size * size)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            #[allow(clippy::cast_precision_loss)]
            let v = (state % 1000) as f32 / 1000.0;
            v
        })
        .collect();
    Texture::new(size, size, data).expect("valid texture")
}

fn room() -> Scene {
    let textures: Vec<Texture> = (0..6).map(|s| texture(s, 256)).collect();
    let face = |t: usize| FaceMaterial {
        texture: t,
        texels_per_metre: 180.0,
        offset: [0.0; 2],
        albedo: 0.9,
    };
    let faces = |k: usize| {
        [
            face(k % 6),
            face((k + 1) % 6),
            face((k + 2) % 6),
            face((k + 3) % 6),
            face((k + 4) % 6),
            face((k + 5) % 6),
        ]
    };
    let mut boxes = vec![BoxPrimitive {
        world_from_box: Isometry3::translation(0.0, 0.0, 1.4),
        half_extents: Vector3::new(3.0, 2.5, 1.4),
        inside: true,
        faces: faces(0),
    }];
    for k in 0..10 {
        #[allow(clippy::cast_precision_loss)]
        let a = k as f64 * 0.63;
        boxes.push(BoxPrimitive {
            world_from_box: Isometry3::from_parts(
                Translation3::new(2.3 * a.cos(), 1.9 * a.sin(), 0.5),
                UnitQuaternion::from_euler_angles(0.0, 0.0, a),
            ),
            half_extents: Vector3::new(0.4, 0.3, 0.5),
            inside: false,
            faces: faces(k),
        });
    }
    Scene::new(textures, boxes, Vector3::new(0.3, 0.2, 1.0), 0.45).expect("valid scene")
}

fn bench_render(c: &mut Criterion) {
    let camera = CameraModel::new(
        Pinhole::new(384.0, 384.0, 319.5, 239.5, 640, 480).expect("valid pinhole"),
        Distortion::None,
    )
    .expect("valid camera");
    let renderer = Renderer::new(camera).expect("renderer");
    let scene = room();
    let look_along_x = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
    ));
    let pose = Isometry3::from_parts(
        Translation3::new(0.3, -0.2, 1.3),
        UnitQuaternion::from_rotation_matrix(&look_along_x),
    );
    c.bench_function("render_room_640x480_all_cores", |b| {
        b.iter(|| renderer.render(&scene, &pose))
    });
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool");
    c.bench_function("render_room_640x480_one_core", |b| {
        b.iter(|| single.install(|| renderer.render(&scene, &pose)))
    });
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
