//! One windowed-BA iteration on a 7-keyframe, 2000-point window (rendered keyframes, true
//! depths): linearise every residual, reduce by the Schur complement, solve, back-substitute.
//! Single-threaded (the window uses no threads).
#![allow(missing_docs, clippy::unwrap_used, clippy::cast_precision_loss)]

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use vo_core::frame::FrameState;
use vo_core::points::{ActivePoint, HostPatch, PointResidual, ResidualState};
use vo_core::window::schur::{linearize_window, solve_damped, StatePolicy};
use vo_core::window::{optimize, BaParams, MarginalPrior, ProblemFrame, Reduced};
use vo_core::{AffineBrightness, Pyramid, SelectionConfig};

fn window(c: &mut Criterion) {
    let renderer = common::renderer();
    let scene = common::room_scene();
    let cam = common::pinhole();
    // Seven keyframes 1.5 cm / 0.3° apart.
    let poses: Vec<_> = (0..7)
        .map(|k| {
            let s = f64::from(k);
            common::moved([
                0.015 * s,
                -0.004 * s,
                0.006 * s,
                0.002 * s,
                -0.005 * s,
                0.001 * s,
            ])
        })
        .collect();
    let frames: Vec<_> = poses
        .iter()
        .map(|p| common::render(&renderer, &scene, p))
        .collect();
    let pyramids: Vec<Pyramid> = frames
        .iter()
        .map(|f| Pyramid::from_f32(&cam, &f.intensity).unwrap())
        .collect();
    let states: Vec<FrameState> = poses
        .iter()
        .map(|p| FrameState {
            cam_from_world: p.inverse(),
            affine: AffineBrightness::default(),
        })
        .collect();
    let ids: Vec<u64> = (0..7).collect();
    // 2000 points spread over the keyframes, true depths, a residual in every other keyframe.
    let per_host = 2000 / 7 + 1;
    let config = SelectionConfig {
        target_points: per_host,
        ..SelectionConfig::default()
    };
    let mut points = Vec::new();
    for (h, (pyr, frame)) in pyramids.iter().zip(&frames).enumerate() {
        for s in vo_core::select_pixels(pyr, &config).unwrap() {
            if points.len() >= 2000 {
                break;
            }
            let Some(patch) = HostPatch::read(&pyr.levels()[0], s.x as f32, s.y as f32, 2500.0)
            else {
                continue;
            };
            let z = f64::from(frame.depth[s.y as usize * common::WIDTH + s.x as usize]);
            points.push(ActivePoint {
                id: points.len() as u64,
                host: h as u64,
                patch,
                idepth: 1.0 / z,
                idepth_hessian: 0.0,
                idepth_prior: 0.0,
                idepth_prior_mean: 1.0 / z,
                residuals: ids
                    .iter()
                    .filter(|&&t| t != h as u64)
                    .map(|&t| PointResidual {
                        target: t,
                        state: ResidualState::Inlier,
                        energy: 0.0,
                    })
                    .collect(),
            });
        }
    }
    assert_eq!(points.len(), 2000);
    let problem: Vec<ProblemFrame<'_>> = pyramids
        .iter()
        .map(|p| ProblemFrame {
            level: &p.levels()[0],
            exposure: 1.0,
        })
        .collect();
    let thresholds = vec![f64::INFINITY; 7];
    let mut reduced = Reduced::default();
    c.bench_function("window_linearize_schur_7kf_2000_points", |b| {
        b.iter(|| {
            let mut pts = points.clone();
            linearize_window(
                &ids,
                &problem,
                black_box(&states),
                None,
                &mut pts,
                9.0,
                StatePolicy::Assign {
                    thresholds: &thresholds,
                },
                &mut reduced,
            );
            black_box(solve_damped(&reduced.h, &reduced.g, 1e-4))
        });
    });
    let mut prior = MarginalPrior::new();
    for (id, s) in ids.iter().zip(&states) {
        prior.push_frame(*id, *s);
    }
    let params = BaParams {
        iterations: 1,
        huber: 9.0,
        affine_prior: [1e12, 1e8],
        lambda: 1e-4,
        project_gauge: true,
        force_accept: false,
        first_estimate_jacobians: false,
        min_idepth: 1e-6,
    };
    c.bench_function("window_ba_iteration_7kf_2000_points", |b| {
        b.iter(|| {
            let mut s = states.clone();
            let mut pts = points.clone();
            black_box(optimize(
                &ids,
                &problem,
                &mut s,
                &mut pts,
                &prior,
                &params,
                &mut reduced,
            ))
        });
    });
}

criterion_group!(benches, window);
criterion_main!(benches);
