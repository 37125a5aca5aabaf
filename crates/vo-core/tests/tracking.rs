//! Tracking accuracy on rendered 640×480 frames with exact depth (srvo-synth).
//!
//! Each target frame is tracked against the reference's selected points with their true
//! inverse depths, and the estimate is compared with the true relative pose.
#![allow(clippy::unwrap_used, clippy::cast_precision_loss)]

mod common;

use std::sync::OnceLock;

use common::{
    moved, reference_from, render, renderer, room_scene, salt_and_pepper, world_from_reference,
    Rendered,
};
use nalgebra::{Isometry3, Vector6};
use vo_core::geometry::{exp_se3, pose_difference};
use vo_core::{Pyramid, SelectionConfig, Tracker, TrackerConfig, TrackingPrior, TrackingReference};

/// Translation error bound, fraction of the mean scene depth (the 0.1 %).
const MAX_TRANSLATION_ERROR: f64 = 1e-3;
/// Rotation error bound, degrees.
const MAX_ROTATION_ERROR_DEG: f64 = 0.05;

/// Relative motions of the target frames (in the reference frame): a few cm and about 1°.
const MOTIONS: [[f64; 6]; 3] = [
    [0.02, -0.01, 0.015, 0.004, -0.012, 0.006],
    [-0.015, 0.012, -0.02, -0.01, 0.008, -0.01],
    [0.03, 0.005, 0.01, 0.0, 0.015, 0.003],
];

struct Fixture {
    reference: TrackingReference,
    mean_depth: f64,
    targets: Vec<(Rendered, Isometry3<f64>)>,
}

/// The rendered frames (reference first), rendered once for all tests of this binary.
fn frames() -> &'static [(Rendered, Isometry3<f64>)] {
    static FRAMES: OnceLock<Vec<(Rendered, Isometry3<f64>)>> = OnceLock::new();
    FRAMES.get_or_init(|| {
        let renderer = renderer();
        let scene = room_scene();
        let mut out = vec![(
            render(&renderer, &scene, &world_from_reference()),
            Isometry3::identity(),
        )];
        for xi in MOTIONS {
            let world_from_target = moved(xi);
            out.push((
                render(&renderer, &scene, &world_from_target),
                world_from_target.inverse() * world_from_reference(),
            ));
        }
        out
    })
}

fn fixture(noise: Option<f64>) -> Fixture {
    let mut frames: Vec<(Rendered, Isometry3<f64>)> = frames()
        .iter()
        .map(|(f, t)| {
            (
                Rendered {
                    intensity: f.intensity.clone(),
                    depth: f.depth.clone(),
                },
                *t,
            )
        })
        .collect();
    if let Some(fraction) = noise {
        for (k, (frame, _)) in frames.iter_mut().enumerate() {
            salt_and_pepper(&mut frame.intensity, fraction, 99 + k as u64);
        }
    }
    let targets = frames.split_off(1);
    let (_, _, _, reference, mean_depth) =
        reference_from(&frames[0].0, &SelectionConfig::default());
    Fixture {
        reference,
        mean_depth,
        targets,
    }
}

fn track(
    f: &Fixture,
    frame: &Rendered,
    initial: &Isometry3<f64>,
) -> (f64, f64, vo_core::TrackingResult) {
    let target = Pyramid::from_f32(&common::pinhole(), &frame.intensity).unwrap();
    let mut tracker = Tracker::new(TrackerConfig::default()).unwrap();
    let r = tracker
        .track(
            &f.reference,
            &target,
            &[*initial],
            &TrackingPrior::default(),
        )
        .unwrap();
    (0.0, 0.0, r)
}

fn errors(f: &Fixture, estimate: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    let (dt, dr) = pose_difference(estimate, truth);
    (dt / f.mean_depth, dr.to_degrees())
}

fn assert_accurate(
    f: &Fixture,
    frame: &Rendered,
    truth: &Isometry3<f64>,
    initial: &Isometry3<f64>,
    what: &str,
) -> (f64, f64) {
    let (_, _, r) = track(f, frame, initial);
    let (t, d) = errors(f, &r.target_from_reference, truth);
    eprintln!(
        "{what}: translation error {:.4} % of mean depth {:.3} m, rotation error {:.4} deg, rmse {:?}, iterations {:?}, quality {:?}",
        t * 100.0,
        f.mean_depth,
        d,
        r.rmse_per_level,
        r.iterations_per_level,
        r.quality
    );
    assert!(r.is_good(), "{what}: {r:?}");
    assert!(t < MAX_TRANSLATION_ERROR, "{what}: translation error {t}");
    assert!(d < MAX_ROTATION_ERROR_DEG, "{what}: rotation error {d} deg");
    (t, d)
}

#[test]
fn clean_frames_recover_the_relative_pose() {
    let f = fixture(None);
    assert!(
        (0.6..1.2).contains(&f.mean_depth),
        "mean depth {}",
        f.mean_depth
    );
    for (k, (frame, truth)) in f.targets.iter().enumerate() {
        assert_accurate(
            &f,
            frame,
            truth,
            &Isometry3::identity(),
            &format!("clean frame {k}"),
        );
    }
}

#[test]
fn converges_from_3cm_and_2deg_initial_errors() {
    let f = fixture(None);
    let (frame, truth) = &f.targets[0];
    let (t, r) = (0.03, 2.0f64.to_radians());
    let perturbations = [
        [t, 0.0, 0.0, 0.0, r, 0.0],
        [0.0, -t, 0.0, r, 0.0, 0.0],
        [0.0, 0.0, t, 0.0, 0.0, -r],
        [
            -t / 3f64.sqrt(),
            t / 3f64.sqrt(),
            -t / 3f64.sqrt(),
            -r / 3f64.sqrt(),
            -r / 3f64.sqrt(),
            r / 3f64.sqrt(),
        ],
    ];
    // The four directions above and their mirrors.
    let mirrored = perturbations.map(|p| p.map(|x| -x));
    for (k, p) in perturbations.iter().chain(&mirrored).enumerate() {
        let error = exp_se3(&Vector6::from(*p));
        let initial = error * truth;
        let (dt, dr) = (error.translation.vector.norm(), error.rotation.angle());
        assert!(
            dt >= 0.0299 && dr.to_degrees() >= 1.99,
            "perturbation {k}: {dt} {dr}"
        );
        assert_accurate(&f, frame, truth, &initial, &format!("perturbation {k}"));
    }
}

#[test]
fn converges_with_salt_and_pepper_noise() {
    let f = fixture(Some(0.004));
    for (k, (frame, truth)) in f.targets.iter().enumerate() {
        assert_accurate(
            &f,
            frame,
            truth,
            &Isometry3::identity(),
            &format!("salt-and-pepper frame {k}"),
        );
    }
}
