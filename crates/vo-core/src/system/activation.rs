//! Points: new immature points on each keyframe, and their activation into the window
//! (DSO's `activatePointsMT`).

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::Point2;
use rayon::prelude::*;

use crate::camera::Pinhole;
use crate::frame::FrameState;

use crate::frame::KeyframeId;
use crate::points::{ActivePoint, ImmaturePoint, PointResidual, ResidualState};
use crate::window::linearize::linearize_residual;
use crate::window::schur::{PairModels, ProblemFrame};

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
        let grid = Grid { cell, gw, gh };
        let mut scratch = std::mem::take(&mut self.activation_scratch);
        let ActivationScratch {
            occupied,
            keep,
            activated,
            prepared,
        } = &mut scratch;
        occupied.clear();
        occupied.resize(gw * gh, false);
        let newest_state = newest.state;
        for p in &self.active {
            if let Some((u, v, _)) =
                self.project_into(p.host, p.patch.u, p.patch.v, p.idepth, &newest_state)
            {
                if let Some(c) = grid.cell_of(u, v) {
                    occupied[c] = true;
                }
            }
        }
        let ids = self.window_ids();
        let states = self.window_states();
        let frames = problem_frames(&self.window);
        let models = PairModels::new(&frames, &states, None);
        let context = Context {
            ids: &ids,
            states: &states,
            frames: &frames,
            models: &models,
            camera: &self.camera,
            newest: &newest_state,
            grid,
            huber: self.config.huber,
            energy_limit: 8.0 * f64::from(self.config.trace_outlier_energy) * 1.2,
            idepth_floor: self.config.idepth_floor(),
            min_hessian: self.config.min_idepth_hessian_activate,
        };
        let (min_q, max_i) = (
            self.config.min_trace_quality,
            self.config.max_activation_interval,
        );
        let prune = self.config.prune_immature;
        let cap = wanted + wanted / 4;
        let max_residuals = self.config.max_keyframes + 1;
        keep.clear();
        activated.clear();
        let immature = std::mem::take(&mut self.immature);
        // Segment by segment: first, in parallel, every candidate's cell and optimised inverse
        // depth (a pure function of the point and the window); then, in point order, the
        // decisions that depend on the points before it (the cap, the occupied cells), as one
        // serial pass makes them. A candidate whose cell an earlier one of its segment takes
        // was optimised for nothing; the result is the serial pass's whatever the threads.
        for segment in immature.chunks(ACTIVATION_SEGMENT) {
            let full = activated.len() + have >= cap;
            segment
                .par_iter()
                .map(|p| {
                    let candidate = !full && p.host != newest_id && p.is_activatable(min_q, max_i);
                    candidate.then(|| context.prepare(p, occupied))
                })
                .collect_into_vec(prepared);
            for (p, prep) in segment.iter().zip(prepared.iter()) {
                if p.host == newest_id
                    || !p.is_activatable(min_q, max_i)
                    || activated.len() + have >= cap
                {
                    if !p.is_hopeless(prune, p.host == newest_id) {
                        keep.push(p.clone());
                    }
                    continue;
                }
                let prep = prep.unwrap_or_else(|| context.prepare(p, occupied));
                let Some(Target { host, cell, fit }) = prep else {
                    continue; // host gone, behind the newest camera or outside it: drop
                };
                if occupied[cell] {
                    keep.push(p.clone());
                    continue;
                }
                let fit = fit.unwrap_or_else(|| context.optimise(p, host));
                let Some(Fit { idepth, hessian }) = fit else {
                    continue; // drop: not constrained or not seen
                };
                occupied[cell] = true;
                // Room for a residual into every other keyframe the window can hold (one
                // joins per keyframe): the list never grows again.
                let mut residuals = Vec::with_capacity(max_residuals);
                residuals.extend(
                    ids.iter()
                        .filter(|&&t| t != p.host)
                        .map(|&t| PointResidual {
                            target: t,
                            state: ResidualState::Inlier,
                            energy: 0.0,
                        }),
                );
                activated.push(ActivePoint {
                    id: p.id,
                    host: p.host,
                    patch: p.patch,
                    idepth,
                    idepth_hessian: hessian,
                    idepth_prior: 0.0,
                    idepth_prior_mean: idepth,
                    residuals,
                });
            }
        }
        // The kept points become the immature list; the old list's buffer is the next call's
        // `keep`.
        let mut old = immature;
        old.clear();
        self.immature = std::mem::replace(keep, old);
        self.active.append(activated);
        self.activation_scratch = scratch;
    }
}

/// The buffers of [`System::activate_points`], kept between keyframes: the activation grid,
/// the immature points kept, the points activated and the parallel pass's candidates.
#[derive(Debug, Default)]
pub(super) struct ActivationScratch {
    occupied: Vec<bool>,
    keep: Vec<ImmaturePoint>,
    activated: Vec<ActivePoint>,
    prepared: Vec<Option<Option<Target>>>,
}

/// Immature points per segment of [`System::activate_points`]' parallel pass.
const ACTIVATION_SEGMENT: usize = 256;

/// The newest keyframe's activation grid: cells of `cell` pixels, `gw × gh` of them.
#[derive(Debug, Clone, Copy)]
struct Grid {
    cell: f64,
    gw: usize,
    gh: usize,
}

impl Grid {
    /// The cell of pixel `(u, v)`; `None` outside the grid (or NaN).
    fn cell_of(&self, u: f64, v: f64) -> Option<usize> {
        if !(u >= 0.0 && v >= 0.0) {
            return None;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let (cx, cy) = ((u / self.cell) as usize, (v / self.cell) as usize);
        (cx < self.gw && cy < self.gh).then_some(cy * self.gw + cx)
    }
}

/// A candidate's inverse depth optimised against the window, with its Hessian.
#[derive(Debug, Clone, Copy)]
struct Fit {
    idepth: f64,
    hessian: f64,
}

/// Where a candidate lands: its host's window index, its cell in the newest keyframe and,
/// when that cell was free as its segment began, its fit (`Some(None)`: dropped).
#[derive(Debug, Clone, Copy)]
struct Target {
    host: usize,
    cell: usize,
    fit: Option<Option<Fit>>,
}

/// Everything an activation reads of the window (shared by the parallel pass).
struct Context<'a> {
    ids: &'a [KeyframeId],
    states: &'a [FrameState],
    frames: &'a [ProblemFrame<'a>],
    models: &'a PairModels,
    camera: &'a Pinhole,
    newest: &'a FrameState,
    grid: Grid,
    huber: f32,
    /// Residuals above this energy are left out of the fit.
    energy_limit: f64,
    idepth_floor: f64,
    /// A fit with less inverse-depth Hessian is dropped.
    min_hessian: f64,
}

impl Context<'_> {
    /// The candidate's [`Target`], fitted when its cell is free in `occupied`; `None` when its
    /// host left the window or it projects behind or outside the newest keyframe.
    fn prepare(&self, p: &ImmaturePoint, occupied: &[bool]) -> Option<Target> {
        let host = self.ids.iter().position(|&i| i == p.host)?;
        let t_nh = self.newest.cam_from_world * self.states[host].cam_from_world.inverse();
        let x = self.camera.unproject(
            Point2::new(f64::from(p.patch.u), f64::from(p.patch.v)),
            1.0 / p.idepth_best,
        );
        let y = t_nh * nalgebra::Point3::from(x);
        let uv = self.camera.project(&y.coords)?;
        let cell = self.grid.cell_of(uv.x, uv.y)?;
        let fit = (!occupied[cell]).then(|| self.optimise(p, host));
        Some(Target { host, cell, fit })
    }

    /// Gauss–Newton on the candidate's inverse depth against every other window keyframe;
    /// `None` when it ends unconstrained, unseen or not finite.
    fn optimise(&self, p: &ImmaturePoint, h: usize) -> Option<Fit> {
        let mut d = p.idepth_best;
        let mut h_dd = 0.0;
        let mut inliers = 0;
        for _ in 0..ACTIVATION_ITERATIONS {
            let (mut hs, mut gs, mut n_in) = (0.0, 0.0, 0);
            for t in 0..self.ids.len() {
                if t == h {
                    continue;
                }
                #[allow(clippy::cast_possible_truncation)]
                let Some(lin) = linearize_residual(
                    &p.patch,
                    d as f32,
                    self.frames[t].level,
                    self.models.warp(h, t),
                    self.states[h].affine.b as f32,
                    self.huber,
                ) else {
                    continue;
                };
                if lin.energy > self.energy_limit {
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
            d = (d - gs / hs).max(self.idepth_floor);
        }
        (inliers > 0 && !(h_dd < self.min_hessian) && d.is_finite()).then_some(Fit {
            idepth: d,
            hessian: h_dd,
        })
    }
}
