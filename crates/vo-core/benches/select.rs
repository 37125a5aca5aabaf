//! Pixel selection at 640×480 with the default target of 2000 points (a rendered frame).
#![allow(missing_docs, clippy::unwrap_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use vo_core::{select_pixels, PixelSelector, Pyramid, SelectionConfig};

fn select(c: &mut Criterion) {
    let frame = common::render(
        &common::renderer(),
        &common::room_scene(),
        &common::world_from_reference(),
    );
    let pyramid = Pyramid::from_f32(&common::pinhole(), &frame.intensity).unwrap();
    let config = SelectionConfig::default();
    assert_eq!(select_pixels(&pyramid, &config).unwrap().len(), 2000);
    c.bench_function("select_pixels_640x480_2000", |b| {
        b.iter(|| select_pixels(black_box(&pyramid), &config).unwrap());
    });
    // The same with the buffers kept between calls (a `PixelSelector`).
    let mut selector = PixelSelector::new(config).unwrap();
    c.bench_function("pixel_selector_640x480_2000", |b| {
        b.iter(|| selector.select(black_box(&pyramid)).unwrap().len());
    });
}

criterion_group!(benches, select);
criterion_main!(benches);
