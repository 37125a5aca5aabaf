//! Assembly of the window's Gauss–Newton system with the points eliminated (Schur complement)
//! and the back-substitution of their inverse depths.
//!
//! Per (host, target) pair the relative 8×8 blocks of all its residuals are summed first and
//! mapped to the absolute unknowns once ([`PairJacobian`]). Each point's inverse depth is a
//! scalar block, so its Schur term is the rank-one `c cᵀ / h_dd` with `c` its cross-coupling to
//! the keyframes. The reduced system has `8 N` unknowns (`N ≤ 16` keyframes): dense, solved by
//! Cholesky on the Jacobi-scaled, damped matrix.

// `!(x > t)` is the NaN-safe test (a NaN fails it) used on every input-derived value;
// index loops mirror the maths over fixed 8-pixel patterns and 8-DoF blocks.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector, Isometry3};

use rayon::prelude::*;

use super::linearize::{
    linearize_residual_into, residual_energy, JacobianPoint, PairJacobian, ResidualLinearization,
};
use super::marginalize::FRAME_DOF;
use super::point_schur::{host_schur_terms, PointTermsView};
use crate::frame::FrameState;
use crate::photometric::{AffineBrightness, Matrix8, Vector8, WarpModel};
use crate::points::{ActivePoint, ResidualState};
use crate::prefetch::prefetch;
use crate::pyramid::PyramidLevel;

/// One keyframe of the problem: its level-0 image and exposure (its state is separate).
#[derive(Debug, Clone, Copy)]
pub struct ProblemFrame<'a> {
    /// Level-0 image of the keyframe.
    pub level: &'a PyramidLevel,
    /// Exposure time, seconds.
    pub exposure: f64,
}

/// Host→target models of every ordered pair of the window: the warps of the current states
/// (residuals and image gradients) and those of the linearisation points (Jacobian factors and
/// the relative-to-absolute maps), which are the current states too unless first estimates
/// are given.
#[derive(Debug, Clone)]
pub struct PairModels {
    n: usize,
    warps: Vec<WarpModel>,
    /// `None`: the linearisation points are the current states (`warps`, `b_current`).
    first_estimates: Option<(Vec<WarpModel>, Vec<f32>)>,
    b_current: Vec<f32>,
    jacobians: Vec<PairJacobian>,
}

impl PairModels {
    /// Models for `states` (window order) seen through the level-0 cameras of `frames`, with
    /// the Jacobians at `first_estimates` (window order) when given, else at `states`.
    #[must_use]
    pub fn new(
        frames: &[ProblemFrame<'_>],
        states: &[FrameState],
        first_estimates: Option<&[FrameState]>,
    ) -> Self {
        let n = states.len();
        let (warps, jac_current) = pair_warps(frames, states);
        #[allow(clippy::cast_possible_truncation)]
        let b_of = |s: &[FrameState]| s.iter().map(|f| f.affine.b as f32).collect::<Vec<f32>>();
        let b_current = b_of(states);
        let (first_estimates, jacobians) = match first_estimates.filter(|f| f.len() == n) {
            Some(fej) => {
                let (w, j) = pair_warps(frames, fej);
                (Some((w, b_of(fej))), j)
            }
            None => (None, jac_current),
        };
        Self {
            n,
            warps,
            first_estimates,
            b_current,
            jacobians,
        }
    }

    /// The warp from keyframe `h` to `t` (window indices).
    #[must_use]
    pub fn warp(&self, h: usize, t: usize) -> &WarpModel {
        &self.warps[h * self.n + t]
    }

    /// Where the Jacobian factors of pair `(h, t)` are evaluated.
    #[must_use]
    pub fn jacobian_point(&self, h: usize, t: usize) -> JacobianPoint<'_> {
        match &self.first_estimates {
            Some((w, b)) => JacobianPoint {
                model: &w[h * self.n + t],
                b_host: b[h],
            },
            None => JacobianPoint {
                model: &self.warps[h * self.n + t],
                b_host: self.b_current[h],
            },
        }
    }

    /// The relative-to-absolute Jacobian of pair `(h, t)` (at the linearisation points).
    #[must_use]
    pub fn jacobian(&self, h: usize, t: usize) -> &PairJacobian {
        &self.jacobians[h * self.n + t]
    }
}

/// The warp and relative-to-absolute Jacobian of every ordered pair for `states`.
fn pair_warps(
    frames: &[ProblemFrame<'_>],
    states: &[FrameState],
) -> (Vec<WarpModel>, Vec<PairJacobian>) {
    let n = states.len();
    let mut warps = Vec::with_capacity(n * n);
    let mut jacobians = Vec::with_capacity(n * n);
    for h in 0..n {
        for t in 0..n {
            let t_th: Isometry3<f64> =
                states[t].cam_from_world * states[h].cam_from_world.inverse();
            let (a, b) = AffineBrightness::transfer(
                states[h].affine,
                states[t].affine,
                frames[h].exposure,
                frames[t].exposure,
            );
            warps.push(WarpModel::new(frames[t].level.camera(), &t_th, a, b));
            jacobians.push(PairJacobian::new(&t_th, a));
        }
    }
    (warps, jacobians)
}

/// The reduced system and what back-substitution needs.
#[derive(Debug, Clone, Default)]
pub struct Reduced {
    /// Reduced Hessian over the keyframes (`8N × 8N`), points eliminated.
    pub h: DMatrix<f64>,
    /// Reduced gradient.
    pub g: DVector<f64>,
    /// `½ Σ` inlier energies plus the point priors' energies.
    pub energy: f64,
    /// Inlier residuals in the system.
    pub num_inliers: usize,
    /// Per point: `h_dd` (with prior).
    pub h_dd: Vec<f64>,
    /// Per point: `g_d` (with prior).
    pub g_d: Vec<f64>,
    /// Per point: its host's window index.
    pub host: Vec<usize>,
    /// Per point: the range of its inlier residuals in `res_target` / `res_h_yd`.
    pub res_range: Vec<(u32, u32)>,
    /// Target window index of each inlier residual.
    pub res_target: Vec<u8>,
    /// `h_yd` (relative) of each inlier residual.
    pub res_h_yd: Vec<Vector8>,
    /// Scratch: per (host, t1, t2) relative Schur blocks.
    triples: Vec<Matrix8>,
    /// Scratch: which triples were touched.
    touched: Vec<bool>,
    /// Scratch: per (host, t) relative Schur gradient terms.
    pair_sg: Vec<Vector8>,
    /// Scratch: what each residual contributes to its point, filled in parallel (see
    /// [`linearize_window`]).
    slots: Vec<Slot>,
    /// Scratch: phase 1's sums per (task, host).
    task_sums: Vec<PairSums>,
    /// Scratch: every residual's blocks while the DSO thresholds are not yet known.
    held: Vec<PairSums>,
    /// Scratch: phase 2's sums per chunk of points.
    chunks: Vec<ChunkSums>,
    /// The per-keyframe outlier thresholds the last [`StatePolicy::AssignDso`] linearisation
    /// derived (window order; empty after the other policies).
    pub thresholds: Vec<f64>,
    /// A second system kept for [`Reduced::take_spare`]: the LM loop's trial system and the
    /// marginalisation's, which would otherwise start empty at every keyframe and grow their
    /// buffers again (fresh pages, reallocations).
    spare: Option<Box<Reduced>>,
}

impl Reduced {
    /// The spare system (empty the first time), for a second linearisation beside this one;
    /// give it back with [`Reduced::put_spare`]. Every [`linearize_window`] overwrites all
    /// of a system's results, so what it held before does not matter.
    #[must_use]
    pub fn take_spare(&mut self) -> Reduced {
        self.spare.take().map(|b| *b).unwrap_or_default()
    }

    /// Keeps `spare` for the next [`Reduced::take_spare`].
    pub fn put_spare(&mut self, mut spare: Reduced) {
        spare.spare = None;
        self.spare = Some(Box::new(spare));
    }

    /// Moves `other`'s linearisation buffers here when they are the larger ones. They are
    /// dead between calls of [`linearize_window`] (only reused), so the LM loop's current and
    /// trial systems can share them instead of holding two sets (at 2500 points and eight
    /// keyframes: 2 MB of slots, and 12 MB held while the DSO thresholds are decided).
    pub fn share_buffer_from(&mut self, other: &mut Reduced) {
        if other.slots.capacity() > self.slots.capacity() {
            std::mem::swap(&mut self.slots, &mut other.slots);
        }
        if other.held.capacity() > self.held.capacity() {
            std::mem::swap(&mut self.held, &mut other.held);
        }
    }
}

/// What phase 1 found for one (target, point) pair; the states and sums follow in phase 2.
#[derive(Debug, Clone, Copy, Default)]
enum Slot {
    /// The point has no residual into this target (or its host is not in the window).
    #[default]
    Absent,
    /// A residual the `Keep` policy does not linearise (not an inlier).
    Skip,
    /// The residual left the target image or went behind its camera.
    Failed,
    /// The residual's per-point terms at the current states (its pose/affine blocks went
    /// into its task's sums).
    Linearized(PointTerms),
}

/// The parts of a [`ResidualLinearization`] that concern its point: what phase 2 needs.
#[derive(Debug, Clone, Copy, Default)]
struct PointTerms {
    energy: f64,
    h_yd: Vector8,
    h_dd: f64,
    g_d: f64,
}

/// A (host, target) pair's relative 8×8 block and gradient, summed over residuals.
#[derive(Debug, Clone, Copy, Default)]
struct PairSums {
    h: Matrix8,
    g: Vector8,
}

/// One task of phase 1: target `target`, points `first ..` (as many as `slots`), its sums per
/// host, and where it holds each residual's blocks when the inliers are decided later.
struct PhaseOneTask<'a> {
    target: usize,
    first: usize,
    slots: &'a mut [Slot],
    sums: &'a mut [PairSums],
    held: Option<&'a mut [PairSums]>,
}

/// Points per parallel task. Fixed, so the split (and with it every result) does not depend
/// on the number of threads; the sums are formed afterwards in point order anyway.
const POINTS_PER_TASK: usize = 64;

/// How residual states are treated while linearising.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StatePolicy<'a> {
    /// Decide each residual's state: out of bounds, outlier above `thresholds[target]`, or
    /// inlier.
    Assign {
        /// Energy threshold per keyframe (window order).
        thresholds: &'a [f64],
    },
    /// Decide each residual's state like `Assign`, with DSO's per-keyframe thresholds
    /// ([`dso_threshold`]) taken from the energies of this same linearisation: the same
    /// thresholds as [`super::frame_thresholds`] at these states, without a separate pass
    /// over the residuals. They are left in [`Reduced::thresholds`].
    AssignDso,
    /// Keep the states; an inlier that left the image counts `penalty` energy.
    Keep {
        /// Energy charged for an inlier that left the image.
        penalty: f64,
    },
}

/// Looks up the window index of every point's host and residual targets.
#[must_use]
pub fn window_index(ids: &[u64], id: u64) -> Option<usize> {
    ids.iter().position(|&i| i == id)
}

/// Adds `a` into the `(r, c)` 8×8 block of `h`.
fn add_block(h: &mut DMatrix<f64>, r: usize, c: usize, a: &Matrix8) {
    for j in 0..FRAME_DOF {
        for i in 0..FRAME_DOF {
            h[(r * FRAME_DOF + i, c * FRAME_DOF + j)] += a[(i, j)];
        }
    }
}

/// Linearises every residual of `points` and eliminates the inverse depths.
///
/// `points` must only reference keyframes in `ids` (window order). The point Schur terms are
/// summed per (host, target₁, target₂) in relative coordinates and mapped to the absolute
/// blocks once per triple (DSO's `AccumulatedSCHessian`).
#[allow(clippy::too_many_lines, clippy::too_many_arguments)]
pub fn linearize_window(
    ids: &[u64],
    frames: &[ProblemFrame<'_>],
    states: &[FrameState],
    first_estimates: Option<&[FrameState]>,
    points: &mut [ActivePoint],
    huber: f32,
    policy: StatePolicy<'_>,
    out: &mut Reduced,
) {
    let n = states.len();
    let dim = n * FRAME_DOF;
    let models = PairModels::new(frames, states, first_estimates);
    let mut pair_h = vec![Matrix8::zeros(); n * n];
    let mut pair_g = vec![Vector8::zeros(); n * n];
    out.h = DMatrix::zeros(dim, dim);
    out.g = DVector::zeros(dim);
    out.energy = 0.0;
    out.num_inliers = 0;
    out.h_dd.clear();
    out.g_d.clear();
    out.host.clear();
    out.res_range.clear();
    out.res_target.clear();
    out.res_h_yd.clear();
    out.triples.clear();
    out.triples.resize(n * n * n, Matrix8::zeros());
    out.touched.clear();
    out.touched.resize(n * n * n, false);
    out.pair_sg.clear();
    out.pair_sg.resize(n * n, Vector8::zeros());
    // Phase 1, in parallel: every residual's linearisation, target-major. Slot `t·P + p`
    // holds point `p`'s residual into keyframe `t`, so a task reads one target image for 64
    // consecutive points (mostly of one host, in raster order): their patterns land close
    // together, and one target's intensity plane stays in cache while it is swept. A task
    // sums the pose/affine blocks of its inliers per host itself (`task_sums`), so only the
    // small per-point terms go through memory; when the inliers are known only afterwards
    // (DSO's thresholds come from these very energies) the blocks wait in `held` and are
    // summed in a second pass, in the same order.
    let num_points = points.len();
    let tasks_per_target = num_points.div_ceil(POINTS_PER_TASK);
    let num_tasks = n * tasks_per_target;
    let hold = policy == StatePolicy::AssignDso;
    let decide: Option<&[f64]> = match policy {
        StatePolicy::Assign { thresholds } => Some(thresholds),
        StatePolicy::Keep { .. } | StatePolicy::AssignDso => None,
    };
    // `slots` and `held` are not cleared, only sized: phase 1 writes every slot before it is
    // read, and a held block is read only where its slot says it was written in this call.
    // (Refilling them was a 3 MB memset per linearisation at 800 points and six keyframes.)
    let mut slots = std::mem::take(&mut out.slots);
    slots.truncate(n * num_points);
    slots.resize(n * num_points, Slot::Absent);
    let mut task_sums = std::mem::take(&mut out.task_sums);
    task_sums.clear();
    task_sums.resize(num_tasks * n, PairSums::default());
    let mut held = std::mem::take(&mut out.held);
    if hold {
        held.truncate(n * num_points);
        held.resize(n * num_points, PairSums::default());
    }
    {
        let points: &[ActivePoint] = points;
        let mut tasks: Vec<PhaseOneTask<'_>> = Vec::with_capacity(num_tasks);
        let mut sums_chunks = task_sums.chunks_mut(n.max(1));
        let mut held_targets = held.chunks_mut(num_points.max(1));
        for (t, target_slots) in slots.chunks_mut(num_points.max(1)).enumerate() {
            let mut held_chunks = held_targets
                .next()
                .filter(|_| hold)
                .map(|h| h.chunks_mut(POINTS_PER_TASK));
            for (c, chunk) in target_slots.chunks_mut(POINTS_PER_TASK).enumerate() {
                tasks.push(PhaseOneTask {
                    target: t,
                    first: c * POINTS_PER_TASK,
                    slots: chunk,
                    sums: sums_chunks.next().unwrap_or_default(),
                    held: held_chunks.as_mut().and_then(Iterator::next),
                });
            }
        }
        tasks.par_iter_mut().for_each(|task| {
            let mut lin = ResidualLinearization::default();
            for k in 0..task.slots.len() {
                let point = &points[task.first + k];
                let t = task.target;
                if let Some(next) = points.get(task.first + k + PREFETCH_AHEAD) {
                    prefetch_residual(ids, frames, &models, next, t);
                }
                let Some(h) = linearize_into_target(
                    ids,
                    frames,
                    &models,
                    point,
                    t,
                    huber,
                    policy,
                    &mut lin,
                    &mut task.slots[k],
                ) else {
                    continue;
                };
                if let Some(held) = task.held.as_deref_mut() {
                    held[k] = PairSums {
                        h: lin.h_yy,
                        g: lin.g_y,
                    };
                } else if decide.is_none_or(|th| !(lin.energy > th[t])) {
                    task.sums[h].h += lin.h_yy;
                    task.sums[h].g += lin.g_y;
                }
            }
        });
    }
    out.thresholds.clear();
    if hold {
        out.thresholds = slots
            .chunks(num_points.max(1))
            .map(|target_slots| {
                #[allow(clippy::cast_possible_truncation)]
                let mut energies: Vec<f32> = target_slots
                    .iter()
                    .filter_map(|slot| match slot {
                        Slot::Linearized(lin) => Some(lin.energy as f32),
                        _ => None,
                    })
                    .collect();
                dso_threshold(&mut energies)
            })
            .collect();
        out.thresholds.resize(n, dso_threshold(&mut []));
        // The held blocks of the inliers, summed per task in point order as above.
        let thresholds = &out.thresholds;
        let (slots, held, points) = (&slots, &held, &*points);
        task_sums
            .par_chunks_mut(n.max(1))
            .enumerate()
            .for_each(|(task, sums)| {
                let (t, c) = (task / tasks_per_target, task % tasks_per_target);
                let first = c * POINTS_PER_TASK;
                let last = (first + POINTS_PER_TASK).min(num_points);
                for p in first..last {
                    let Slot::Linearized(terms) = &slots[t * num_points + p] else {
                        continue;
                    };
                    if terms.energy > thresholds[t] {
                        continue;
                    }
                    let Some(h) = window_index(ids, points[p].host) else {
                        continue;
                    };
                    let b = &held[t * num_points + p];
                    sums[h].h += b.h;
                    sums[h].g += b.g;
                }
            });
    }
    // The tasks' sums per (host, target), in task order.
    for (task, sums) in task_sums.chunks(n.max(1)).enumerate() {
        let t = task / tasks_per_target.max(1);
        for (h, s) in sums.iter().enumerate() {
            pair_h[h * n + t] += s.h;
            pair_g[h * n + t] += s.g;
        }
    }
    out.task_sums = task_sums;
    out.held = held;
    // Phase 2, per chunk of points in parallel: residual states and the per-point terms. The
    // chunk size is fixed and the chunks are joined in order, so the result does not depend
    // on the thread count.
    let num_chunks = num_points.div_ceil(POINTS_PER_CHUNK);
    {
        let thresholds: Option<&[f64]> = match policy {
            StatePolicy::Assign { thresholds } => Some(thresholds),
            StatePolicy::AssignDso => Some(&out.thresholds),
            StatePolicy::Keep { .. } => None,
        };
        let penalty = match policy {
            StatePolicy::Keep { penalty } => Some(penalty),
            _ => None,
        };
        let slots = &slots;
        // Grown, never shrunk: a chunk dropped would drop its buffers with it.
        if out.chunks.len() < num_chunks {
            out.chunks.resize_with(num_chunks, ChunkSums::default);
        }
        out.chunks[..num_chunks]
            .par_iter_mut()
            .zip(points.par_chunks_mut(POINTS_PER_CHUNK))
            .enumerate()
            .for_each(|(c, (sums, chunk))| {
                sums.reset();
                for (k, point) in chunk.iter_mut().enumerate() {
                    let p = c * POINTS_PER_CHUNK + k;
                    let slot = |t: usize| &slots[t * num_points + p];
                    sum_point(ids, point, slot, thresholds, penalty, sums);
                }
            });
    }
    for sums in &out.chunks[..num_chunks] {
        out.energy += sums.energy;
        out.num_inliers += sums.num_inliers;
        #[allow(clippy::cast_possible_truncation)]
        let offset = out.res_target.len() as u32;
        out.h_dd.extend_from_slice(&sums.h_dd);
        out.g_d.extend_from_slice(&sums.g_d);
        out.host.extend_from_slice(&sums.host);
        out.res_range.extend(
            sums.res_range
                .iter()
                .map(|&(b, e)| (b + offset, e + offset)),
        );
        out.res_target.extend_from_slice(&sums.res_target);
        out.res_h_yd.extend_from_slice(&sums.res_h_yd);
    }
    out.slots = slots;
    // The points' Schur terms, per host in parallel: each host's (t1, t2) blocks and
    // gradient terms are its own, summed over its points in point order as a serial pass
    // would, so the result does not depend on the thread count.
    {
        let view = PointTermsView {
            host: &out.host,
            res_range: &out.res_range,
            h_dd: &out.h_dd,
            g_d: &out.g_d,
            res_target: &out.res_target,
            res_h_yd: &out.res_h_yd,
        };
        out.triples
            .par_chunks_mut(n * n)
            .zip(out.touched.par_chunks_mut(n * n))
            .zip(out.pair_sg.par_chunks_mut(n))
            .enumerate()
            .for_each(|(h, ((triples, touched), pair_sg))| {
                host_schur_terms(h, n, &view, triples, touched, pair_sg);
            });
    }
    // Pairs → absolute blocks.
    for h in 0..n {
        for t in 0..n {
            let hy = &pair_h[h * n + t];
            if hy.iter().all(|v| *v == 0.0) {
                continue;
            }
            let j = models.jacobian(h, t);
            let gy = &pair_g[h * n + t];
            let jh = &j.host;
            let ga = jh.transpose() * gy;
            for i in 0..FRAME_DOF {
                out.g[h * FRAME_DOF + i] += ga[i];
                out.g[t * FRAME_DOF + i] += gy[i];
            }
            add_block(&mut out.h, h, h, &(jh.transpose() * hy * jh));
            let ht = jh.transpose() * hy;
            add_block(&mut out.h, h, t, &ht);
            add_block(&mut out.h, t, h, &ht.transpose());
            add_block(&mut out.h, t, t, hy);
        }
    }
    // Schur terms, per (host, t1, t2): c cᵀ / h_dd with c = J_hᵀ h_yd at the host, h_yd at t.
    for h in 0..n {
        for ti in 0..n {
            let sg = out.pair_sg[h * n + ti];
            if sg.iter().any(|v| *v != 0.0) {
                let jh = &models.jacobian(h, ti).host;
                let a = jh.transpose() * sg;
                for i in 0..FRAME_DOF {
                    out.g[h * FRAME_DOF + i] -= a[i];
                    out.g[ti * FRAME_DOF + i] -= sg[i];
                }
            }
            for tj in ti..n {
                let k = (h * n + ti) * n + tj;
                if !out.touched[k] {
                    continue;
                }
                let m = out.triples[k];
                let jhi = &models.jacobian(h, ti).host;
                let jhj = &models.jacobian(h, tj).host;
                let mut add_pair =
                    |ti: usize, tj: usize, m: &Matrix8, jhi: &Matrix8, jhj: &Matrix8| {
                        add_block(&mut out.h, h, h, &(-(jhi.transpose() * m * jhj)));
                        add_block(&mut out.h, h, tj, &(-(jhi.transpose() * m)));
                        add_block(&mut out.h, ti, h, &(-(m * jhj)));
                        add_block(&mut out.h, ti, tj, &(-m));
                    };
                add_pair(ti, tj, &m, jhi, jhj);
                if tj != ti {
                    add_pair(tj, ti, &m.transpose(), jhj, jhi);
                }
            }
        }
    }
    // Exact symmetry (the float sums above are symmetric up to rounding).
    let sym = (&out.h + out.h.transpose()) * 0.5;
    out.h = sym;
}

/// Points per chunk of phase 2 of [`linearize_window`]. Fixed, like [`POINTS_PER_TASK`].
const POINTS_PER_CHUNK: usize = 256;

/// What phase 2 of [`linearize_window`] sums over one chunk of points (buffers reused across
/// calls): the same fields as [`Reduced`], local to the chunk (residual ranges relative to it).
#[derive(Debug, Clone, Default)]
struct ChunkSums {
    energy: f64,
    num_inliers: usize,
    h_dd: Vec<f64>,
    g_d: Vec<f64>,
    host: Vec<usize>,
    res_range: Vec<(u32, u32)>,
    res_target: Vec<u8>,
    res_h_yd: Vec<Vector8>,
}

impl ChunkSums {
    fn reset(&mut self) {
        self.energy = 0.0;
        self.num_inliers = 0;
        self.h_dd.clear();
        self.g_d.clear();
        self.host.clear();
        self.res_range.clear();
        self.res_target.clear();
        self.res_h_yd.clear();
    }
}

/// Phase 2 of [`linearize_window`] for one point: its residuals' states (under `thresholds`
/// per target when the policy assigns them; `penalty` charged for an inlier that left the
/// image when it keeps them) and its sums into `sums`. `slot(t)` is its phase-1 slot for
/// target `t`.
fn sum_point<'s>(
    ids: &[u64],
    point: &mut ActivePoint,
    slot: impl Fn(usize) -> &'s Slot,
    thresholds: Option<&[f64]>,
    penalty: Option<f64>,
    sums: &mut ChunkSums,
) {
    #[allow(clippy::cast_possible_truncation)]
    let begin = sums.res_target.len() as u32;
    let Some(h) = window_index(ids, point.host) else {
        sums.h_dd.push(0.0);
        sums.g_d.push(0.0);
        sums.host.push(0);
        sums.res_range.push((begin, begin));
        return;
    };
    let mut h_dd = point.idepth_prior;
    let mut g_d = point.idepth_prior * (point.idepth - point.idepth_prior_mean);
    sums.energy += 0.5 * point.idepth_prior * (point.idepth - point.idepth_prior_mean).powi(2);
    // Targets already met: a second residual into one keyframe has no slot of its own.
    let mut seen = 0u64;
    for res in &mut point.residuals {
        let Some(t) = window_index(ids, res.target) else {
            res.state = ResidualState::OutOfBounds;
            continue;
        };
        if seen & (1 << t) != 0 {
            continue;
        }
        seen |= 1 << t;
        let lin = match slot(t) {
            Slot::Absent | Slot::Skip => continue,
            Slot::Failed => {
                match penalty {
                    Some(penalty) => sums.energy += 0.5 * penalty,
                    None => res.state = ResidualState::OutOfBounds,
                }
                continue;
            }
            Slot::Linearized(lin) => lin,
        };
        #[allow(clippy::cast_possible_truncation)]
        {
            res.energy = lin.energy as f32;
        }
        if let Some(thresholds) = thresholds {
            if lin.energy > thresholds[t] {
                res.state = ResidualState::Outlier;
                continue;
            }
            res.state = ResidualState::Inlier;
        }
        sums.energy += 0.5 * lin.energy;
        sums.num_inliers += 1;
        h_dd += lin.h_dd;
        g_d += lin.g_d;
        #[allow(clippy::cast_possible_truncation)]
        sums.res_target.push(t as u8);
        sums.res_h_yd.push(lin.h_yd);
    }
    point.idepth_hessian = h_dd - point.idepth_prior;
    #[allow(clippy::cast_possible_truncation)]
    let end = sums.res_target.len() as u32;
    sums.h_dd.push(h_dd);
    sums.g_d.push(g_d);
    sums.host.push(h);
    sums.res_range.push((begin, end));
}

/// How many points ahead of the one being linearised a phase-1 task prefetches.
const PREFETCH_AHEAD: usize = 2;

/// Starts loading the target rows that `point`'s residual into window keyframe `t` will
/// sample (see [`PyramidLevel::prefetch_pattern_rows`]) and its residual list; a hint only.
fn prefetch_residual(
    ids: &[u64],
    frames: &[ProblemFrame<'_>],
    models: &PairModels,
    point: &ActivePoint,
    t: usize,
) {
    prefetch(&point.residuals, 0);
    let Some(h) = window_index(ids, point.host) else {
        return;
    };
    if h == t {
        return;
    }
    #[allow(clippy::cast_possible_truncation)]
    let (u, v, z) = models
        .warp(h, t)
        .warp(point.patch.u, point.patch.v, point.idepth as f32);
    if z > 0.0 {
        frames[t].level.prefetch_pattern_rows(u, v);
    }
}

/// Phase 1 of [`linearize_window`] for one (point, target) pair: the linearisation of the
/// point's residual into window keyframe `t`, if it has one the policy linearises, into `lin`
/// (its per-point terms into `slot`). Returns the host's window index when it linearised.
#[allow(clippy::too_many_arguments)]
fn linearize_into_target(
    ids: &[u64],
    frames: &[ProblemFrame<'_>],
    models: &PairModels,
    point: &ActivePoint,
    t: usize,
    huber: f32,
    policy: StatePolicy<'_>,
    lin: &mut ResidualLinearization,
    slot: &mut Slot,
) -> Option<usize> {
    *slot = Slot::Absent;
    let h = window_index(ids, point.host)?;
    let res = point.residuals.iter().find(|r| r.target == ids[t])?;
    if matches!(policy, StatePolicy::Keep { .. }) && res.state != ResidualState::Inlier {
        *slot = Slot::Skip;
        return None;
    }
    #[allow(clippy::cast_possible_truncation)]
    let ok = linearize_residual_into(
        &point.patch,
        point.idepth as f32,
        frames[t].level,
        models.warp(h, t),
        models.jacobian_point(h, t),
        huber,
        lin,
    );
    if !ok {
        *slot = Slot::Failed;
        return None;
    }
    *slot = Slot::Linearized(PointTerms {
        energy: lin.energy,
        h_yd: lin.h_yd,
        h_dd: lin.h_dd,
        g_d: lin.g_d,
    });
    Some(h)
}

/// DSO's outlier threshold of one keyframe from the energies of the residuals into it:
/// `(0.5 · 26 + 0.5 · 1.5 · √e₇₀)²` with `e₇₀` the 70th percentile (`8³` when there are none).
/// The order of `energies` does not matter (it is reordered).
#[must_use]
pub fn dso_threshold(energies: &mut [f32]) -> f64 {
    if energies.is_empty() {
        return 8.0 * 8.0 * 8.0;
    }
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        clippy::cast_precision_loss
    )]
    let k = ((energies.len() as f64 * 0.7) as usize).min(energies.len() - 1);
    energies.select_nth_unstable_by(k, f32::total_cmp);
    let q = f64::from(energies[k]).sqrt();
    (0.5 * 26.0 + 0.5 * 1.5 * q).powi(2)
}

/// Residual energy only (no system), for tests and diagnostics: `½ Σ` of the inliers.
#[must_use]
pub fn window_energy(
    ids: &[u64],
    frames: &[ProblemFrame<'_>],
    states: &[FrameState],
    points: &[ActivePoint],
    huber: f32,
) -> f64 {
    let models = PairModels::new(frames, states, None);
    let mut e = 0.0;
    for point in points {
        let Some(h) = window_index(ids, point.host) else {
            continue;
        };
        for res in &point.residuals {
            if res.state != ResidualState::Inlier {
                continue;
            }
            let Some(t) = window_index(ids, res.target) else {
                continue;
            };
            #[allow(clippy::cast_possible_truncation)]
            if let Some(en) = residual_energy(
                &point.patch,
                point.idepth as f32,
                frames[t].level,
                models.warp(h, t),
                huber,
            ) {
                e += 0.5 * en;
            }
        }
    }
    e
}

/// Solves `(S H S + λ I) y = −S g`, `δ = S y` with the Jacobi scaling `S = diag(1/√(H_ii+ε))`.
/// `None` when even the damped system is not positive definite.
#[must_use]
pub fn solve_damped(h: &DMatrix<f64>, g: &DVector<f64>, lambda: f64) -> Option<DVector<f64>> {
    let n = h.nrows();
    let s: Vec<f64> = (0..n)
        .map(|i| 1.0 / (h[(i, i)].max(0.0) + 1e-6).sqrt())
        .collect();
    let mut a = DMatrix::from_fn(n, n, |i, j| h[(i, j)] * s[i] * s[j]);
    for i in 0..n {
        a[(i, i)] += lambda + 1e-9;
    }
    let rhs = DVector::from_fn(n, |i, _| -g[i] * s[i]);
    let y = a.cholesky()?.solve(&rhs);
    let x = DVector::from_fn(n, |i, _| y[i] * s[i]);
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The relative step `y = J_h δx_h + δx_t` of every (host, target) pair for a frame step `dx`
/// (window order): what each residual's back-substitution dots with its `h_yd`, formed once
/// per pair instead of once per residual.
#[derive(Debug, Clone)]
pub struct PairSteps {
    n: usize,
    y: Vec<Vector8>,
}

impl PairSteps {
    /// The pair steps of `dx` through the Jacobians of `models`.
    #[must_use]
    pub fn new(models: &PairModels, dx: &DVector<f64>) -> Self {
        let n = models.n;
        let x = |f: usize| Vector8::from_fn(|k, _| dx[f * FRAME_DOF + k]);
        let mut y = Vec::with_capacity(n * n);
        for h in 0..n {
            let xh = x(h);
            for t in 0..n {
                y.push(models.jacobian(h, t).host * xh + x(t));
            }
        }
        Self { n, y }
    }
}

/// Back-substitutes the inverse-depth step of point `p`: `δd = −(g_d + cᵀ δx) / h_dd`, with
/// `cᵀ δx = Σ h_ydᵀ y` over the point's residuals (`y` from [`PairSteps`]).
#[must_use]
pub fn idepth_step(reduced: &Reduced, steps: &PairSteps, p: usize) -> f64 {
    let h_dd = reduced.h_dd[p];
    if !(h_dd > 1e-12) {
        return 0.0;
    }
    let h = reduced.host[p];
    let (b, e) = reduced.res_range[p];
    let mut dot = 0.0;
    for i in b as usize..e as usize {
        let t = reduced.res_target[i] as usize;
        dot += reduced.res_h_yd[i].dot(&steps.y[h * steps.n + t]);
    }
    -(reduced.g_d[p] + dot) / h_dd
}

#[cfg(test)]
mod tests {
    use super::super::linearize::linearize_residual;
    use super::*;
    use crate::camera::Pinhole;
    use crate::geometry::exp_se3;
    use crate::points::{HostPatch, PointResidual};
    use crate::pyramid::Pyramid;
    use nalgebra::Vector6;

    fn level(phase: f32) -> PyramidLevel {
        let cam = Pinhole::new(500.0, 500.0, 319.5, 239.5, 640, 480).unwrap();
        let img: Vec<f32> = (0..640 * 480)
            .map(|i| {
                let (x, y) = ((i % 640) as f32, (i / 640) as f32);
                128.0
                    + 60.0 * (x * 0.05 + phase).sin() * (y * 0.04).cos()
                    + 25.0 * (x * 0.021 - y * 0.033 + phase).sin()
            })
            .collect();
        Pyramid::from_f32(&cam, &img)
            .unwrap()
            .into_levels()
            .swap_remove(0)
    }

    /// The Schur-reduced system and back-substitution equal a plainly assembled dense f64
    /// system over all frames and inverse depths, eliminated by dense linear algebra.
    /// Three keyframes (window ids 10–12) and 40 points hosted round-robin, a residual into
    /// each other keyframe.
    fn problem(
        levels: &[PyramidLevel; 3],
    ) -> (
        Vec<ProblemFrame<'_>>,
        Vec<FrameState>,
        [u64; 3],
        Vec<ActivePoint>,
    ) {
        let frames: Vec<ProblemFrame<'_>> = levels
            .iter()
            .map(|l| ProblemFrame {
                level: l,
                exposure: 1.0,
            })
            .collect();
        let states: Vec<FrameState> = (0..3)
            .map(|k| FrameState {
                cam_from_world: exp_se3(&Vector6::new(
                    0.02 * f64::from(k),
                    -0.01 * f64::from(k),
                    0.005,
                    0.003 * f64::from(k),
                    0.0,
                    -0.002,
                )),
                affine: AffineBrightness {
                    a: 0.01 * f64::from(k),
                    b: f64::from(k),
                },
            })
            .collect();
        let ids = [10u64, 11, 12];
        let mut points = Vec::new();
        for i in 0..40u64 {
            let host = ids[(i % 3) as usize];
            let u = 80.0 + (i * 53 % 480) as f32;
            let v = 60.0 + (i * 37 % 360) as f32;
            let host_level = &levels[(i % 3) as usize];
            let patch = HostPatch::read(host_level, u, v, 2500.0).unwrap();
            points.push(ActivePoint {
                id: i,
                host,
                patch,
                idepth: 0.5 + 0.02 * i as f64,
                idepth_hessian: 0.0,
                idepth_prior: if i % 4 == 0 { 10.0 } else { 0.0 },
                idepth_prior_mean: 0.7,
                residuals: ids
                    .iter()
                    .filter(|&&t| t != host)
                    .map(|&t| PointResidual {
                        target: t,
                        state: ResidualState::Inlier,
                        energy: 0.0,
                    })
                    .collect(),
            });
        }
        (frames, states, ids, points)
    }

    #[test]
    fn dso_thresholds_from_the_linearisation_equal_the_separate_pass() {
        let levels = [level(0.0), level(0.3), level(0.7)];
        let (frames, states, ids, points) = problem(&levels);
        let thresholds = super::super::frame_thresholds(&ids, &frames, &states, &points, 9.0);
        let (mut by_pass, mut fused) = (points.clone(), points);
        let (mut a, mut b) = (Reduced::default(), Reduced::default());
        let assign = StatePolicy::Assign {
            thresholds: &thresholds,
        };
        linearize_window(
            &ids,
            &frames,
            &states,
            None,
            &mut by_pass,
            9.0,
            assign,
            &mut a,
        );
        linearize_window(
            &ids,
            &frames,
            &states,
            None,
            &mut fused,
            9.0,
            StatePolicy::AssignDso,
            &mut b,
        );
        assert_eq!(b.thresholds, thresholds);
        assert_eq!((&a.h, &a.g, a.energy), (&b.h, &b.g, b.energy));
        let states_of = |pts: &[ActivePoint]| -> Vec<ResidualState> {
            pts.iter()
                .flat_map(|p| p.residuals.iter().map(|r| r.state))
                .collect()
        };
        let fused_states = states_of(&fused);
        assert_eq!(states_of(&by_pass), fused_states);
        // Both outcomes occur, so the thresholds decided something.
        assert!(fused_states.contains(&ResidualState::Outlier));
        assert!(fused_states.contains(&ResidualState::Inlier));
    }

    /// With first-estimate Jacobians the window's reduced Hessian keeps the rigid gauge of
    /// the first estimates in its null space after the states have moved (a world motion
    /// changes no relative pose, and every Jacobian is taken at one point per keyframe);
    /// linearised at the moved states it does not. At the current states they equal the
    /// plain linearisation bit for bit.
    #[test]
    fn first_estimate_jacobians_keep_the_rigid_gauge_in_the_null_space() {
        let levels = [level(0.0), level(0.3), level(0.7)];
        let (frames, first, ids, points) = problem(&levels);
        let moved: Vec<FrameState> = first
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let f = f64::from(u8::try_from(k).unwrap()) + 1.0;
                FrameState {
                    cam_from_world: exp_se3(&Vector6::new(
                        0.004 * f,
                        -0.003,
                        0.002 * f,
                        0.004,
                        -0.003 * f,
                        0.002,
                    )) * s.cam_from_world,
                    affine: s.affine,
                }
            })
            .collect();
        let thresholds = [f64::INFINITY; 3];
        let policy = StatePolicy::Assign {
            thresholds: &thresholds,
        };
        let run = |states: &[FrameState], fej: Option<&[FrameState]>| {
            let mut pts = points.clone();
            let mut out = Reduced::default();
            linearize_window(&ids, &frames, states, fej, &mut pts, 9.0, policy, &mut out);
            out
        };
        let plain = run(&moved, None);
        let same = run(&moved, Some(&moved));
        assert_eq!(
            (&plain.h, &plain.g, plain.energy),
            (&same.h, &same.g, same.energy)
        );
        let fej = run(&moved, Some(&first));
        // The residuals come from the moved states either way.
        assert_eq!(fej.energy, plain.energy);
        let gauge = super::super::gauge_directions(&first);
        let relative = |h: &DMatrix<f64>, v: &DVector<f64>| (h * v).norm() / (h.norm() * v.norm());
        for v in gauge.iter().take(6) {
            let with_fej = relative(&fej.h, v);
            let without = relative(&plain.h, v);
            assert!(with_fej < 1e-9, "FEJ: |Hv|/(|H||v|) = {with_fej:e}");
            assert!(without > 1e3 * with_fej.max(1e-12), "current: {without:e}");
        }
    }

    #[test]
    fn schur_reduction_equals_the_dense_reference() {
        let levels = [level(0.0), level(0.3), level(0.7)];
        let (frames, states, ids, mut points) = problem(&levels);
        let mut reduced = Reduced::default();
        let thresholds = [f64::INFINITY; 3];
        linearize_window(
            &ids,
            &frames,
            &states,
            None,
            &mut points,
            9.0,
            StatePolicy::Assign {
                thresholds: &thresholds,
            },
            &mut reduced,
        );
        // Dense reference: unknowns [24 frame values, 40 inverse depths].
        let nf = 24;
        let np = points.len();
        let mut h = DMatrix::<f64>::zeros(nf + np, nf + np);
        let mut g = DVector::<f64>::zeros(nf + np);
        let models = PairModels::new(&frames, &states, None);
        for (p, point) in points.iter().enumerate() {
            let hw = window_index(&ids, point.host).unwrap();
            h[(nf + p, nf + p)] += point.idepth_prior;
            g[nf + p] += point.idepth_prior * (point.idepth - point.idepth_prior_mean);
            for res in &point.residuals {
                if res.state != ResidualState::Inlier {
                    continue;
                }
                let t = window_index(&ids, res.target).unwrap();
                let lin = linearize_residual(
                    &point.patch,
                    point.idepth as f32,
                    frames[t].level,
                    models.warp(hw, t),
                    states[hw].affine.b as f32,
                    9.0,
                )
                .unwrap();
                // A maps the 24 frame unknowns to the relative 8.
                let mut a = DMatrix::<f64>::zeros(8, nf);
                let j = models.jacobian(hw, t);
                for r in 0..8 {
                    for c in 0..8 {
                        a[(r, hw * 8 + c)] += j.host[(r, c)];
                        a[(r, t * 8 + c)] += j.target[(r, c)];
                    }
                }
                let hyy = DMatrix::from_fn(8, 8, |r, c| lin.h_yy[(r, c)]);
                let hyd = DVector::from_fn(8, |r, _| lin.h_yd[r]);
                let gy = DVector::from_fn(8, |r, _| lin.g_y[r]);
                let hff = a.transpose() * &hyy * &a;
                let hfd = a.transpose() * &hyd;
                let gf = a.transpose() * &gy;
                for r in 0..nf {
                    g[r] += gf[r];
                    h[(r, nf + p)] += hfd[r];
                    h[(nf + p, r)] += hfd[r];
                    for c in 0..nf {
                        h[(r, c)] += hff[(r, c)];
                    }
                }
                h[(nf + p, nf + p)] += lin.h_dd;
                g[nf + p] += lin.g_d;
            }
        }
        let hff = h.view((0, 0), (nf, nf)).into_owned();
        let hfd = h.view((0, nf), (nf, np)).into_owned();
        let hdd_inv = DMatrix::from_fn(np, np, |r, c| {
            if r == c && h[(nf + r, nf + r)] > 0.0 {
                1.0 / h[(nf + r, nf + r)]
            } else {
                0.0
            }
        });
        let gd = g.rows(nf, np).into_owned();
        let h_red = &hff - &hfd * &hdd_inv * hfd.transpose();
        let g_red = g.rows(0, nf).into_owned() - &hfd * &hdd_inv * &gd;
        let scale = h_red.abs().max();
        assert!(
            (&h_red - &reduced.h).abs().max() <= 1e-9 * scale,
            "reduced H differs by {}",
            (&h_red - &reduced.h).abs().max()
        );
        assert!((&g_red - &reduced.g).abs().max() <= 1e-9 * g_red.abs().max().max(1.0));
        // Full solve (damped identically on the frame block only through a gauge prior)
        // against reduced solve + back-substitution.
        let mut hfull = h.clone();
        for i in 0..8 {
            hfull[(i, i)] += 1e8; // hold the first frame (gauge)
        }
        let full = hfull.clone().lu().solve(&(-&g)).unwrap();
        let mut hr = reduced.h.clone();
        for i in 0..8 {
            hr[(i, i)] += 1e8;
        }
        let dx = hr.lu().solve(&(-&reduced.g)).unwrap();
        for r in 0..nf {
            assert!(
                (dx[r] - full[r]).abs() <= 1e-6 * (1.0 + full[r].abs()),
                "frame {r}"
            );
        }
        for p in 0..np {
            let d = idepth_step(&reduced, &PairSteps::new(&models, &dx), p);
            assert!(
                (d - full[nf + p]).abs() <= 1e-6 * (1.0 + full[nf + p].abs()),
                "point {p}: {d} vs {}",
                full[nf + p]
            );
        }
    }
}
