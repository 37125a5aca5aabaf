//! One full tracking call at 640×480 with 2000 points (rendered frames, true depths),
//! single-threaded (the tracker uses no threads).
#![allow(missing_docs, clippy::unwrap_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Isometry3;
use std::hint::black_box;
use vo_core::{Pyramid, SelectionConfig, Tracker, TrackerConfig, TrackingPrior};

fn track(c: &mut Criterion) {
    let renderer = common::renderer();
    let scene = common::room_scene();
    let reference_frame = common::render(&renderer, &scene, &common::world_from_reference());
    let (_, _, _, reference, _) =
        common::reference_from(&reference_frame, &SelectionConfig::default());
    assert_eq!(reference.num_given(), 2000);
    let target_frame = common::render(
        &renderer,
        &scene,
        &common::moved([0.02, -0.01, 0.015, 0.004, -0.012, 0.006]),
    );
    let target = Pyramid::from_f32(&common::pinhole(), &target_frame.intensity).unwrap();
    let mut tracker = Tracker::new(TrackerConfig::default()).unwrap();
    let prior = TrackingPrior::default();
    let result = tracker
        .track(&reference, &target, &[Isometry3::identity()], &prior)
        .unwrap();
    assert!(result.is_good());
    eprintln!(
        "iterations per level (finest first): {:?}",
        result.iterations_per_level
    );
    c.bench_function("track_640x480_2000_points", |b| {
        b.iter(|| {
            tracker
                .track(
                    black_box(&reference),
                    black_box(&target),
                    &[Isometry3::identity()],
                    &prior,
                )
                .unwrap()
        });
    });
    c.bench_function("track_reference_setup_2000_points", |b| {
        let pyramid = Pyramid::from_f32(&common::pinhole(), &reference_frame.intensity).unwrap();
        let (_, points, depths, _, _) =
            common::reference_from(&reference_frame, &SelectionConfig::default());
        b.iter(|| vo_core::TrackingReference::new(black_box(&pyramid), &points, &depths).unwrap());
    });
}

criterion_group!(benches, track);
criterion_main!(benches);
