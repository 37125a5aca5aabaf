//! Pyramid and gradient construction at 640×480 (a rendered frame), the fast preset's
//! pixel-area reduction of that frame to 424×320, and the impulse filter every frame meets
//! first.
#![allow(missing_docs, clippy::unwrap_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use vo_core::impulse::suppress_impulses;
use vo_core::resample::AreaDownsampler;
use vo_core::Pyramid;

fn pyramid(c: &mut Criterion) {
    let frame = common::render(
        &common::renderer(),
        &common::room_scene(),
        &common::world_from_reference(),
    );
    let camera = common::pinhole();
    c.bench_function("pyramid_gradients_640x480", |b| {
        b.iter(|| Pyramid::from_f32(&camera, black_box(&frame.intensity)).unwrap());
    });
    let mut despiked = Vec::new();
    c.bench_function("impulse_filter_640x480", |b| {
        b.iter(|| suppress_impulses(black_box(&frame.intensity), 640, 480, 40.0, &mut despiked));
    });
    let mut reduce = AreaDownsampler::new(camera, 424, 320).unwrap();
    let mut out = Vec::new();
    c.bench_function("area_reduce_640x480_to_424x320", |b| {
        b.iter(|| {
            reduce
                .reduce_into(black_box(&frame.intensity), &mut out)
                .unwrap()
        });
    });
}

criterion_group!(benches, pyramid);
criterion_main!(benches);
