//! Mapping on a new keyframe: residuals into it, activation, the window's BA, outlier
//! removal, and the marginalisation of points and keyframes.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::{Isometry3, Point2};

use crate::frame::{FrameRecord, FrameState, FrameStatus, KeyframeId};
use crate::keyframe::{frames_to_marginalize, WindowFrameInfo};
use crate::photometric::AffineBrightness;
use crate::points::{ActivePoint, PointResidual, ResidualState};
use crate::pyramid::Pyramid;
use crate::window::schur::{linearize_window, StatePolicy};
use crate::window::{optimize, BaParams};

use super::{problem_frames, FrameResult, System};

impl System {
    /// Inserts a keyframe and runs the mapping: activation, BA, marginalisation, new points.
    #[allow(clippy::too_many_lines)]
    pub(super) fn make_keyframe(
        &mut self,
        pyramid: Pyramid,
        index: usize,
        timestamp: f64,
        exposure: f64,
        state: FrameState,
        rmse: f64,
    ) -> FrameResult {
        // The frame's segment (`build_reference` below may give up the map).
        let segment = self.segment;
        let new_id = self.push_keyframe(pyramid, index, timestamp, exposure, state);
        // Residuals of every active point into the new keyframe.
        for p in &mut self.active {
            p.residuals.push(PointResidual {
                target: new_id,
                state: ResidualState::Inlier,
                energy: 0.0,
            });
        }
        self.activate_points();
        // Window optimisation.
        let ids = self.window_ids();
        let mut states = self.window_states();
        let params = BaParams {
            iterations: self.config.ba_iterations,
            huber: self.config.huber,
            affine_prior: self.affine_prior(),
            lambda: 1e-4,
            project_gauge: true,
            force_accept: false,
            first_estimate_jacobians: self.config.first_estimate_jacobians,
            min_idepth: self.config.idepth_floor(),
        };
        {
            let frames = problem_frames(&self.window);
            optimize(
                &ids,
                &frames,
                &mut states,
                &mut self.active,
                &self.prior,
                &params,
                &mut self.scratch,
            );
        }
        for (k, s) in self.window.iter_mut().zip(&states) {
            k.state = *s;
        }
        self.update_keyframe_poses();
        // Outliers: points held at the inverse-depth floor (pushed behind their host, or past
        // the allowed distance beyond infinity) or without an inlier residual go.
        let keep_above = self.config.idepth_keep_above();
        self.active
            .retain(|p| p.idepth > keep_above && p.idepth.is_finite() && p.inliers() > 0);
        let drop_outliers = self.config.drop_outlier_residuals;
        for p in &mut self.active {
            p.drop_spent_residuals(new_id, drop_outliers);
        }
        // Keyframes to marginalise (decided with the new keyframe in the window).
        let flagged = self.flag_keyframes();
        let flagged_ids: Vec<KeyframeId> = flagged.iter().map(|&i| self.window[i].id).collect();
        self.marginalize_points(new_id, &flagged_ids);
        for id in &flagged_ids {
            self.marginalize_keyframe(*id);
        }
        // New immature points on the new keyframe.
        self.make_immature_points(new_id);
        self.build_reference();
        // Only the bundle adjustment reads the older keyframes now (see `Pyramid::compact`).
        if let Some((_, older)) = self.window.split_last_mut() {
            for kf in older {
                self.pyramids.compact(&mut kf.pyramid);
            }
        }
        self.frames_since_keyframe = 0;
        self.last_frame_from_kf = Isometry3::identity();
        self.last_affine = AffineBrightness::default();
        let cam_from_world = self
            .window
            .iter()
            .find(|k| k.id == new_id)
            .map_or(state.cam_from_world, |k| k.state.cam_from_world);
        self.last_world_from_cam = cam_from_world.inverse();
        self.last_good_index = index;
        let rec = FrameRecord {
            index,
            timestamp,
            status: FrameStatus::Tracking,
            reference: Some(new_id),
            frame_from_reference: Isometry3::identity(),
            cam_from_world,
            is_keyframe: true,
            segment,
        };
        let mut r = self.record(rec);
        r.tracking_rmse = rmse;
        r
    }

    pub(super) fn update_keyframe_poses(&mut self) {
        for kf in &self.window {
            if let Some(p) = self.keyframe_poses.iter_mut().rev().find(|p| p.id == kf.id) {
                p.world_from_cam = kf.state.cam_from_world.inverse();
            }
        }
    }

    pub(super) fn flag_keyframes(&self) -> Vec<usize> {
        let Some(newest) = self.window.last() else {
            return Vec::new();
        };
        let infos: Vec<WindowFrameInfo> = self
            .window
            .iter()
            .map(|k| {
                let hosted = self.active.iter().filter(|p| p.host == k.id).count()
                    + self.immature.iter().filter(|p| p.host == k.id).count();
                #[allow(clippy::cast_precision_loss)]
                let remaining = if k.points_made == 0 {
                    1.0
                } else {
                    hosted as f64 / k.points_made as f64
                };
                let (a, _) = AffineBrightness::transfer(
                    k.state.affine,
                    newest.state.affine,
                    k.exposure,
                    newest.exposure,
                );
                WindowFrameInfo {
                    centre: k.centre(),
                    points_remaining: remaining,
                    log_affine_to_newest: a.ln().abs(),
                }
            })
            .collect();
        frames_to_marginalize(&infos, &self.config)
    }

    /// Marginalises (or drops) the points that leave: those hosted in a flagged keyframe and
    /// those whose residual into the newest keyframe left the image.
    pub(super) fn marginalize_points(&mut self, newest: KeyframeId, flagged: &[KeyframeId]) {
        // The leaving points that are marginalised (the others are dropped) and the staying
        // ones, in order, in buffers kept between keyframes.
        let mut good = std::mem::take(&mut self.leaving_points);
        let mut staying = std::mem::take(&mut self.staying_points);
        let min_h = self.config.min_idepth_hessian_marginalize;
        for p in self.active.drain(..) {
            let host_goes = flagged.contains(&p.host);
            let left_view = p.host != newest && !p.residuals.iter().any(|r| r.target == newest);
            if !(host_goes || left_view) {
                staying.push(p);
            } else if p.inliers() >= 2 && p.idepth_hessian > min_h {
                good.push(p);
            }
        }
        self.staying_points = std::mem::replace(&mut self.active, staying);
        self.marginalize_into_prior(&mut good);
        good.clear();
        self.leaving_points = good;
    }

    /// Adds the marginal information of the leaving points `good` to the prior (and their
    /// positions to the map, when it keeps them).
    fn marginalize_into_prior(&mut self, good: &mut [ActivePoint]) {
        if self.config.keep_map_points {
            for p in good.iter() {
                if let Some(w) = self.world_point(p) {
                    self.marginalized_points.push(w);
                }
            }
        }
        if good.is_empty() {
            return;
        }
        let ids = self.window_ids();
        let states = self.window_states();
        let frames = problem_frames(&self.window);
        let mut reduced = self.scratch.take_spare();
        reduced.share_buffer_from(&mut self.scratch);
        let first_estimates = (self.config.first_estimate_jacobians
            && self.prior.ids() == ids.as_slice())
        .then(|| self.prior.linearization_points().to_vec());
        let fej_used = first_estimates.is_some();
        linearize_window(
            &ids,
            &frames,
            &states,
            first_estimates.as_deref(),
            good,
            self.config.huber,
            StatePolicy::Keep { penalty: 0.0 },
            &mut reduced,
        );
        self.scratch.share_buffer_from(&mut reduced);
        // With first-estimate Jacobians the marginal information (H, g) is linearised at the
        // prior's points and enters whole, as in DSO. Without them only its Hessian enters,
        // as a quadratic centred on the current estimate: a gradient evaluated off the first
        // estimates pulls the window along the weakly observed scale and gauge directions
        // (measured: scale runaway within 60 frames).
        let w = self.config.marginalization_weight;
        let h = &reduced.h * w;
        let g: nalgebra::DVector<f64> = if self.config.keep_marginal_gradient && fej_used {
            &reduced.g * w
        } else {
            nalgebra::DVector::zeros(reduced.g.len())
        };
        if h.iter().all(|v| v.is_finite()) && g.iter().all(|v| v.is_finite()) {
            self.prior.add(&h, &g, &states);
        }
        self.scratch.put_spare(reduced);
    }

    pub(super) fn marginalize_keyframe(&mut self, id: KeyframeId) {
        let states = self.window_states();
        self.prior.marginalize_frame(id, &states);
        if let Some(pos) = self.window.iter().position(|k| k.id == id) {
            let gone = self.window.remove(pos);
            self.pyramids.give_back(gone.pyramid);
        }
        for p in &mut self.active {
            p.residuals.retain(|r| r.target != id);
        }
        self.active.retain(|p| p.host != id);
        self.immature.retain(|p| p.host != id);
    }

    /// World coordinates of an active point.
    pub(super) fn world_point(&self, p: &ActivePoint) -> Option<[f32; 3]> {
        if !(p.idepth > 0.0) {
            return None; // at or beyond infinity (`min_idepth` < 0): no finite position
        }
        let host = self.window.iter().find(|k| k.id == p.host)?;
        let x = self.camera.unproject(
            Point2::new(f64::from(p.patch.u), f64::from(p.patch.v)),
            1.0 / p.idepth,
        );
        let w = host.state.cam_from_world.inverse() * nalgebra::Point3::from(x);
        #[allow(clippy::cast_possible_truncation)]
        Some([w.x as f32, w.y as f32, w.z as f32])
    }
}
