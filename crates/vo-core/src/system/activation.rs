//! Points: new immature points on each keyframe, and their activation into the window
//! (DSO's `activatePointsMT`).

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::Point2;

use crate::frame::KeyframeId;
use crate::points::{ActivePoint, ImmaturePoint, PointResidual, ResidualState};
use crate::window::linearize::linearize_residual;
use crate::window::schur::PairModels;

use super::{problem_frames, System};

/// Gauss–Newton iterations of a point being activated.
const ACTIVATION_ITERATIONS: usize = 3;

impl System {
    pub(super) fn make_immature_points(&mut self, host: KeyframeId) {
        let Some(kf) = self.window.iter_mut().find(|k| k.id == host) else {
            return;
        };
        let Ok(pixels) = self.selector.select(&kf.pyramid) else {
            return;
        };
        let level = &kf.pyramid.levels()[0];
        let mut made = 0;
        for px in pixels {
            #[allow(clippy::cast_precision_loss)]
            let Some(patch) = crate::points::HostPatch::read(
                level,
                px.x as f32,
                px.y as f32,
                self.config.gradient_weight_c2,
            ) else {
                continue;
            };
            self.immature.push(ImmaturePoint::new(
                self.next_point_id,
                host,
                patch,
                px.block_factor,
            ));
            self.next_point_id += 1;
            made += 1;
        }
        kf.points_made += made;
    }

    /// Activates immature points of the older keyframes into the window (DSO
    /// `activatePointsMT`): spread over the newest keyframe by an adaptive minimum distance,
    /// each optimised in inverse depth against the window before it joins.
    #[allow(clippy::too_many_lines)]
    pub(super) fn activate_points(&mut self) {
        let Some(newest) = self.window.last() else {
            return;
        };
        let newest_id = newest.id;
        let wanted = self.config.active_points;
        // Adapt the minimum distance (DSO's currentMinActDist).
        let have = self.active.len();
        if have < wanted * 2 / 3 {
            self.activation_distance -= 0.8;
        } else if have < wanted * 9 / 10 {
            self.activation_distance -= 0.4;
        } else if have > wanted * 3 / 2 {
            self.activation_distance += 0.8;
        } else if have > wanted {
            self.activation_distance += 0.4;
        }
        self.activation_distance = self.activation_distance.clamp(1.0, 16.0);
        let cell = self.activation_distance;
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let (gw, gh) = (
            (self.camera.width as f64 / cell).ceil() as usize + 1,
            (self.camera.height as f64 / cell).ceil() as usize + 1,
        );
        let mut occupied = vec![false; gw * gh];
        let newest_state = newest.state;
        let cell_of = |u: f64, v: f64| -> Option<usize> {
            if !(u >= 0.0 && v >= 0.0) {
                return None;
            }
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let (cx, cy) = ((u / cell) as usize, (v / cell) as usize);
            (cx < gw && cy < gh).then_some(cy * gw + cx)
        };
        for p in &self.active {
            if let Some((u, v, _)) =
                self.project_into(p.host, p.patch.u, p.patch.v, p.idepth, &newest_state)
            {
                if let Some(c) = cell_of(u, v) {
                    occupied[c] = true;
                }
            }
        }
        let ids = self.window_ids();
        let states = self.window_states();
        let frames = problem_frames(&self.window);
        let models = PairModels::new(&frames, &states, None);
        let min_q = self.config.min_trace_quality;
        let max_i = self.config.max_activation_interval;
        let mut keep = Vec::with_capacity(self.immature.len());
        let mut activated = Vec::new();
        let immature = std::mem::take(&mut self.immature);
        let energy_limit = 8.0 * f64::from(self.config.trace_outlier_energy) * 1.2;
        for p in immature {
            if p.host == newest_id
                || !p.is_activatable(min_q, max_i)
                || activated.len() + have >= wanted + wanted / 4
            {
                if !p.is_hopeless(self.config.prune_immature, p.host == newest_id) {
                    keep.push(p);
                }
                continue;
            }
            let Some(h) = ids.iter().position(|&i| i == p.host) else {
                continue;
            };
            let proj = {
                let t_nh = newest_state.cam_from_world * states[h].cam_from_world.inverse();
                let x = self.camera.unproject(
                    Point2::new(f64::from(p.patch.u), f64::from(p.patch.v)),
                    1.0 / p.idepth_best,
                );
                let y = t_nh * nalgebra::Point3::from(x);
                self.camera.project(&y.coords)
            };
            let Some(uv) = proj else {
                continue; // behind the newest camera: drop
            };
            let Some(c) = cell_of(uv.x, uv.y) else {
                continue; // outside the newest image: it left the view
            };
            if occupied[c] {
                keep.push(p);
                continue;
            }
            // Optimise the inverse depth against every other window keyframe.
            let mut d = p.idepth_best;
            let mut h_dd = 0.0;
            let mut inliers = 0;
            for _ in 0..ACTIVATION_ITERATIONS {
                let (mut hs, mut gs, mut n_in) = (0.0, 0.0, 0);
                for (t, _) in ids.iter().enumerate() {
                    if t == h {
                        continue;
                    }
                    #[allow(clippy::cast_possible_truncation)]
                    let Some(lin) = linearize_residual(
                        &p.patch,
                        d as f32,
                        frames[t].level,
                        models.warp(h, t),
                        states[h].affine.b as f32,
                        self.config.huber,
                    ) else {
                        continue;
                    };
                    if lin.energy > energy_limit {
                        continue;
                    }
                    hs += lin.h_dd;
                    gs += lin.g_d;
                    n_in += 1;
                }
                h_dd = hs;
                inliers = n_in;
                if !(hs > 1e-9) {
                    break;
                }
                d = (d - gs / hs).max(self.config.idepth_floor());
            }
            if inliers == 0 || h_dd < self.config.min_idepth_hessian_activate || !d.is_finite() {
                continue; // drop: not constrained or not seen
            }
            occupied[c] = true;
            let residuals = ids
                .iter()
                .filter(|&&t| t != p.host)
                .map(|&t| PointResidual {
                    target: t,
                    state: ResidualState::Inlier,
                    energy: 0.0,
                })
                .collect();
            activated.push(ActivePoint {
                id: p.id,
                host: p.host,
                patch: p.patch,
                idepth: d,
                idepth_hessian: h_dd,
                idepth_prior: 0.0,
                idepth_prior_mean: d,
                residuals,
            });
        }
        self.immature = keep;
        self.active.extend(activated);
    }
}
