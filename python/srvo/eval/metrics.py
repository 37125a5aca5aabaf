"""Trajectory error metrics: ATE, RPE, TUM monoVO drift, completeness and run ranking.

Conventions follow evo 1.38 (``evo_ape`` / ``evo_rpe``) so that numbers can be compared:

* ATE (absolute trajectory error) is the translational APE: after associating the poses and
  aligning the estimate, ``error_i = ||aligned_est_i - gt_i||``; statistics as
  :class:`ErrorStats` (``std`` is the population standard deviation).
* RPE over ``delta`` frames: ``E_i = (Q_i^-1 Q_{i+d})^-1 (P_i^-1 P_{i+d})`` on associated poses
  (``Q`` ground truth, ``P`` estimate); translation error ``||trans(E_i)||``, rotation error the
  angle of ``rot(E_i)`` in degrees. Pairs are consecutive (``0-d, d-2d, ...``) unless
  ``all_pairs`` (``i, i+d`` for every ``i``).
* TUM monoVO drift (``efficientEvalDrift.m``): start and end segments are Sim(3)-aligned
  separately; see :func:`monovo_drift`.

Completeness and the failure rule: ``completeness`` is the fraction of ground-truth frames that
have an associated estimate. A run whose completeness is below ``min_completeness`` (default
:data:`DEFAULT_MIN_COMPLETENESS` = 0.9, i.e. tracking was lost for more than a tenth of the
frames) or whose RMSE is not finite counts as *failed*; :func:`ranking_key` sorts every failed
run after every non-failed one, so a method cannot win by tracking only the easy part of a
sequence. Completeness is only meaningful when the ground truth has one row per image (TUM
monoVO ``groundtruthSync.txt``, rendered sequences); against 100 Hz motion capture or a
keyframe-only estimate it is small by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from srvo.eval.align import Alignment, AlignMethod, align
from srvo.eval.associate import (
    EVO_MAX_DIFF_SECS,
    MONOVO_MAX_DIFF_SECS,
    Association,
    associate,
    associate_every,
)
from srvo.eval.errors import AlignmentError
from srvo.eval.trajectory import GroundTruthSync, Trajectory

__all__ = [
    "DEFAULT_MIN_COMPLETENESS",
    "AteResult",
    "DriftResult",
    "ErrorStats",
    "RpeResult",
    "Scored",
    "ate",
    "completeness",
    "error_stats",
    "is_failed",
    "monovo_drift",
    "ranking_key",
    "rotation_angles_deg",
    "rpe",
]

DEFAULT_MIN_COMPLETENESS = 0.9
"""Runs with a smaller fraction of ground-truth frames estimated count as failed."""

Float64Array = NDArray[np.float64]


@dataclass(frozen=True)
class ErrorStats:
    """Summary statistics of per-pose errors, named as evo prints them."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    sse: float
    count: int

    def to_dict(self) -> dict[str, float | int]:
        """Returns the statistics as a JSON-ready dict."""
        return {
            "rmse": self.rmse,
            "mean": self.mean,
            "median": self.median,
            "std": self.std,
            "min": self.min,
            "max": self.max,
            "sse": self.sse,
            "count": self.count,
        }


def error_stats(errors: Float64Array) -> ErrorStats:
    """Computes rmse, mean, median, std (population), min, max and sse of ``errors``.

    Raises:
        ValueError: If ``errors`` is empty.
    """
    if len(errors) == 0:
        raise ValueError("no errors to summarise")
    squared = errors**2
    return ErrorStats(
        rmse=math.sqrt(float(np.mean(squared))),
        mean=float(np.mean(errors)),
        median=float(np.median(errors)),
        std=float(np.std(errors)),
        min=float(np.min(errors)),
        max=float(np.max(errors)),
        sse=float(np.sum(squared)),
        count=len(errors),
    )


def completeness(association: Association, gt_frames: int) -> float:
    """Fraction of the ``gt_frames`` ground-truth frames matched by at least one estimate."""
    if gt_frames <= 0:
        raise ValueError(f"gt_frames must be positive, got {gt_frames}")
    return len(np.unique(association.gt_indices)) / gt_frames


class Scored(Protocol):
    """Anything with an RMSE and a completeness, e.g. :class:`AteResult`."""

    @property
    def rmse(self) -> float:
        """Trajectory RMSE."""
        ...

    @property
    def completeness(self) -> float:
        """Fraction of ground-truth frames with an estimate."""
        ...


def is_failed(
    rmse: float,
    completeness: float,
    *,
    min_completeness: float = DEFAULT_MIN_COMPLETENESS,
) -> bool:
    """Whether a run counts as failed: completeness below the threshold or RMSE not finite."""
    return completeness < min_completeness or not math.isfinite(rmse)


def ranking_key(
    result: Scored, *, min_completeness: float = DEFAULT_MIN_COMPLETENESS
) -> tuple[int, float, float]:
    """Sort key that ranks runs best first, every failed run after every non-failed one.

    Non-failed runs are ordered by RMSE (then higher completeness first); failed runs by
    higher completeness, then RMSE.

    Examples:
        >>> from types import SimpleNamespace as Run
        >>> runs = [Run(rmse=0.01, completeness=0.5), Run(rmse=0.05, completeness=1.0)]
        >>> [run.rmse for run in sorted(runs, key=ranking_key)]
        [0.05, 0.01]
    """
    rmse = result.rmse if math.isfinite(result.rmse) else math.inf
    if is_failed(result.rmse, result.completeness, min_completeness=min_completeness):
        return (1, -result.completeness, rmse)
    return (0, rmse, -result.completeness)


@dataclass(frozen=True, eq=False)
class AteResult:
    """Absolute trajectory error of one estimate.

    Attributes:
        stats: Statistics of the per-pair position errors (ground-truth units).
        errors: ``(k,)`` per-pair position errors.
        timestamps_secs: ``(k,)`` estimate timestamps of the pairs.
        gt_positions: ``(k, 3)`` matched ground-truth positions.
        est_positions: ``(k, 3)`` matched estimated positions after alignment.
        alignment: The transform applied to the estimate.
        pairs: Number of matched pairs ``k``.
        completeness: Fraction of ground-truth frames with an estimate.
        failed: Whether the run counts as failed (see the module docstring).
        max_diff_secs: Association tolerance used.
    """

    stats: ErrorStats
    errors: Float64Array
    timestamps_secs: Float64Array
    gt_positions: Float64Array
    est_positions: Float64Array
    alignment: Alignment
    pairs: int
    completeness: float
    failed: bool
    max_diff_secs: float

    @property
    def rmse(self) -> float:
        """ATE RMSE."""
        return self.stats.rmse

    def to_dict(self) -> dict[str, object]:
        """Returns a JSON-ready summary (statistics, scale, pairs, completeness, alignment)."""
        return {
            **self.stats.to_dict(),
            "scale": self.alignment.scale,
            "pairs": self.pairs,
            "completeness": self.completeness,
            "failed": self.failed,
            "align": self.alignment.method,
            "max_diff_secs": self.max_diff_secs,
            "rotation": self.alignment.rotation.tolist(),
            "translation": self.alignment.translation.tolist(),
        }


def ate(
    gt: Trajectory,
    est: Trajectory,
    *,
    align_method: AlignMethod = "sim3",
    max_diff_secs: float = EVO_MAX_DIFF_SECS,
    min_completeness: float = DEFAULT_MIN_COMPLETENESS,
) -> AteResult:
    """Absolute trajectory error (translation part), as ``evo_ape tum GT EST`` computes it.

    Args:
        gt: Ground truth.
        est: Estimate.
        align_method: ``"sim3"`` (``evo_ape -as``), ``"se3"`` (``-a``), ``"paper"`` or
            ``"none"``; see :mod:`srvo.eval.align`.
        max_diff_secs: Association tolerance (evo's ``--t_max_diff``).
        min_completeness: Completeness below which the run is marked failed.

    Returns:
        The errors, statistics and alignment.

    Raises:
        AssociationError: If no timestamps match.
        AlignmentError: If the matched positions are too few or degenerate.

    Examples:
        >>> stamps = np.arange(4.0)
        >>> xyz = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
        >>> quats = np.tile([0.0, 0, 0, 1], (4, 1))
        >>> result = ate(Trajectory(stamps, xyz, quats), Trajectory(stamps, 3 * xyz, quats))
        >>> round(result.rmse, 12), round(result.alignment.scale, 12), result.pairs
        (0.0, 0.333333333333, 4)
    """
    association = associate(gt, est, max_diff_secs=max_diff_secs)
    gt_matched, est_matched = association.apply(gt, est)
    alignment = align(gt_matched.positions, est_matched.positions, align_method)
    aligned = alignment.apply_to_positions(est_matched.positions)
    errors = np.linalg.norm(aligned - gt_matched.positions, axis=1)
    stats = error_stats(errors)
    fraction = completeness(association, len(gt))
    return AteResult(
        stats=stats,
        errors=errors,
        timestamps_secs=est_matched.timestamps_secs,
        gt_positions=gt_matched.positions,
        est_positions=aligned,
        alignment=alignment,
        pairs=association.pairs,
        completeness=fraction,
        failed=is_failed(stats.rmse, fraction, min_completeness=min_completeness),
        max_diff_secs=max_diff_secs,
    )


def rotation_angles_deg(rotations: Float64Array) -> Float64Array:
    """Rotation angles in degrees, in ``[0, 180]``, of ``(n, 3, 3)`` rotation matrices."""
    cos_angle = (np.trace(rotations, axis1=1, axis2=2) - 1.0) / 2.0
    axis = np.stack(
        (
            rotations[:, 2, 1] - rotations[:, 1, 2],
            rotations[:, 0, 2] - rotations[:, 2, 0],
            rotations[:, 1, 0] - rotations[:, 0, 1],
        ),
        axis=1,
    )
    sin_angle = np.linalg.norm(axis, axis=1) / 2.0
    result: Float64Array = np.degrees(np.arctan2(sin_angle, cos_angle))
    return result


@dataclass(frozen=True, eq=False)
class RpeResult:
    """Relative pose error over ``delta_frames``.

    Attributes:
        trans: Statistics of the translation errors (ground-truth units).
        rot_deg: Statistics of the rotation errors in degrees.
        trans_errors: ``(k,)`` translation errors.
        rot_errors_deg: ``(k,)`` rotation errors in degrees.
        timestamps_secs: ``(k,)`` estimate timestamps at the end of each pair.
        delta_frames: Frame distance of the pairs, on the associated poses.
        all_pairs: Whether every ``(i, i + delta)`` was used instead of consecutive pairs.
        alignment: The transform applied to the estimate first (usually ``none``).
        pairs: Number of associated poses.
        rpe_pairs: Number of relative-pose pairs ``k``.
        completeness: Fraction of ground-truth frames with an estimate.
    """

    trans: ErrorStats
    rot_deg: ErrorStats
    trans_errors: Float64Array
    rot_errors_deg: Float64Array
    timestamps_secs: Float64Array
    delta_frames: int
    all_pairs: bool
    alignment: Alignment
    pairs: int
    rpe_pairs: int
    completeness: float

    def to_dict(self) -> dict[str, object]:
        """Returns a JSON-ready summary."""
        return {
            "trans": {**self.trans.to_dict(), "unit": "m"},
            "rot": {**self.rot_deg.to_dict(), "unit": "deg"},
            "delta": self.delta_frames,
            "delta_unit": "frames",
            "all_pairs": self.all_pairs,
            "pairs": self.pairs,
            "rpe_pairs": self.rpe_pairs,
            "completeness": self.completeness,
            "align": self.alignment.method,
            "scale": self.alignment.scale,
        }


def rpe(
    gt: Trajectory,
    est: Trajectory,
    *,
    delta_frames: int = 1,
    all_pairs: bool = False,
    align_method: AlignMethod = "none",
    max_diff_secs: float = EVO_MAX_DIFF_SECS,
) -> RpeResult:
    """Relative pose error, as ``evo_rpe tum GT EST --delta D --delta_unit f`` computes it.

    Args:
        gt: Ground truth.
        est: Estimate.
        delta_frames: Frame distance of each pair (on the associated poses), >= 1.
        all_pairs: Use every ``(i, i + delta)`` instead of consecutive pairs.
        align_method: Alignment applied to the estimate first (``"none"`` by default, as evo;
            use ``"sim3"`` for monocular estimates, whose scale is arbitrary).
        max_diff_secs: Association tolerance.

    Returns:
        Translation and rotation error statistics.

    Raises:
        ValueError: If ``delta_frames`` < 1 or leaves no pair.
        AssociationError: If no timestamps match.
        AlignmentError: If the alignment is degenerate.
    """
    if delta_frames < 1:
        raise ValueError(f"delta_frames must be >= 1, got {delta_frames}")
    association = associate(gt, est, max_diff_secs=max_diff_secs)
    gt_matched, est_matched = association.apply(gt, est)
    count = association.pairs
    if all_pairs:
        first = np.arange(0, max(count - delta_frames, 0), dtype=np.intp)
    else:
        first = np.arange(0, count, delta_frames, dtype=np.intp)[:-1]
    if len(first) == 0:
        raise ValueError(f"delta_frames={delta_frames} leaves no pair among {count} poses")
    second = first + delta_frames
    alignment = align(gt_matched.positions, est_matched.positions, align_method)
    est_rot = alignment.rotation @ est_matched.rotations()
    est_pos = alignment.apply_to_positions(est_matched.positions)
    gt_rot = gt_matched.rotations()
    gt_pos = gt_matched.positions

    def relative(
        rot: Float64Array, pos: Float64Array
    ) -> tuple[Float64Array, Float64Array]:  # i_from_j
        rot_i_t = np.transpose(rot[first], (0, 2, 1))
        delta_pos = np.einsum("nij,nj->ni", rot_i_t, pos[second] - pos[first])
        return rot_i_t @ rot[second], delta_pos

    gt_rel_rot, gt_rel_pos = relative(gt_rot, gt_pos)
    est_rel_rot, est_rel_pos = relative(est_rot, est_pos)
    # E = gt_rel^-1 est_rel: translation R_gt^T (t_est - t_gt) has the norm of t_est - t_gt.
    trans_errors = np.linalg.norm(est_rel_pos - gt_rel_pos, axis=1)
    rot_errors = rotation_angles_deg(np.transpose(gt_rel_rot, (0, 2, 1)) @ est_rel_rot)
    return RpeResult(
        trans=error_stats(trans_errors),
        rot_deg=error_stats(rot_errors),
        trans_errors=trans_errors,
        rot_errors_deg=rot_errors,
        timestamps_secs=est_matched.timestamps_secs[second],
        delta_frames=delta_frames,
        all_pairs=all_pairs,
        alignment=alignment,
        pairs=count,
        rpe_pairs=len(first),
        completeness=completeness(association, len(gt)),
    )


@dataclass(frozen=True, eq=False)
class DriftResult:
    """TUM monoVO drift metrics of one estimate (Engel et al. 2016, ``efficientEvalDrift.m``).

    Attributes:
        e_align: Alignment error: RMS distance, over all estimated frames, between the
            estimate aligned to the start segment and to the end segment (GT units).
        e_r_deg: Rotation drift, the angle of ``R_end R_start^T`` in degrees.
        e_s: Scale drift ``s_start / s_end``.
        e_rmse: RMSE of one Sim(3) alignment over both segments together.
        rmse_start: RMSE of the start-segment alignment.
        rmse_end: RMSE of the end-segment alignment.
        drift_transform: ``(4, 4)`` Sim(3) ``S_end S_start^-1``.
        start: Sim(3) alignment fitted on the start segment.
        end: Sim(3) alignment fitted on the end segment.
        frames: Number of estimated frames.
        frames_start: Estimated frames used for the start alignment.
        frames_end: Estimated frames used for the end alignment.
        completeness: Fraction of ground-truth rows with a pose that have an estimate.
    """

    e_align: float
    e_r_deg: float
    e_s: float
    e_rmse: float
    rmse_start: float
    rmse_end: float
    drift_transform: Float64Array
    start: Alignment
    end: Alignment
    frames: int
    frames_start: int
    frames_end: int
    completeness: float

    @property
    def rmse(self) -> float:
        """The both-segment RMSE ``e_rmse``, for :func:`ranking_key`."""
        return self.e_rmse


def _sim3_matrix(alignment: Alignment) -> Float64Array:
    matrix = np.eye(4)
    matrix[:3, :3] = alignment.scale * alignment.rotation
    matrix[:3, 3] = alignment.translation
    return matrix


def _rms_distance(a: Float64Array, b: Float64Array) -> float:
    return math.sqrt(float(np.sum((a - b) ** 2)) / len(a))


def monovo_drift(
    gt: GroundTruthSync, est: Trajectory, *, max_diff_secs: float = MONOVO_MAX_DIFF_SECS
) -> DriftResult:
    """TUM monoVO drift evaluation (start/end segments aligned separately with Sim(3)).

    The estimate is sorted by time and every frame is associated with a row of
    ``groundtruthSync.txt`` (NaN rows included) within ``max_diff_secs``. With ``n`` rows, the
    start segment spans the times of rows ``1 .. floor(n/2)`` and the end segment rows
    ``ceil(n/2) .. n`` (1-based, as the Matlab code); each is Sim(3)-aligned on its frames whose
    row has ground truth (NaN rows dropped).

    Args:
        gt: The ground truth with all row timestamps (:func:`read_groundtruth_sync`).
        est: The estimate (keyframes or all frames).
        max_diff_secs: Association tolerance, 1 ms in the reference code.

    Returns:
        ``e_align``, ``e_r``, ``e_s`` and the segment RMSEs.

    Raises:
        AssociationError: If an estimated frame has no ground-truth row within the tolerance.
        AlignmentError: If a segment has fewer than 3 frames with ground truth or is degenerate.
    """
    est = est.select(np.argsort(est.timestamps_secs, kind="stable").astype(np.intp))
    stamps = est.timestamps_secs
    rows = associate_every(stamps, gt.all_timestamps_secs, max_diff_secs=max_diff_secs)
    gt_index_of_row = np.full(len(gt.all_timestamps_secs), -1, dtype=np.intp)
    gt_index_of_row[gt.valid_rows] = np.arange(len(gt.valid_rows), dtype=np.intp)
    gt_index = gt_index_of_row[rows]
    has_gt = gt_index >= 0
    gt_positions = gt.trajectory.positions[np.where(has_gt, gt_index, 0)]

    n_rows = len(gt.all_timestamps_secs)
    all_stamps = gt.all_timestamps_secs
    start_span = (all_stamps[0], all_stamps[max(n_rows // 2 - 1, 0)])
    end_span = (all_stamps[(n_rows + 1) // 2 - 1], all_stamps[-1])

    def segment(span: tuple[float, float], name: str) -> NDArray[np.intp]:
        mask = (stamps >= span[0]) & (stamps <= span[1]) & has_gt
        indices = np.flatnonzero(mask).astype(np.intp)
        if len(indices) < 3:
            raise AlignmentError(
                f"{name} segment [{span[0]:.6f}, {span[1]:.6f}] s has {len(indices)} estimated "
                "frames with ground truth, need at least 3"
            )
        return indices

    start_ids = segment(start_span, "start")
    end_ids = segment(end_span, "end")
    start = align(gt_positions[start_ids], est.positions[start_ids], "sim3")
    end = align(gt_positions[end_ids], est.positions[end_ids], "sim3")
    both_ids = np.concatenate((start_ids, end_ids))
    both = align(gt_positions[both_ids], est.positions[both_ids], "sim3")

    def rmse(alignment: Alignment, ids: NDArray[np.intp]) -> float:
        return _rms_distance(alignment.apply_to_positions(est.positions[ids]), gt_positions[ids])

    matched_rows = np.unique(gt_index[has_gt])
    return DriftResult(
        e_align=_rms_distance(
            end.apply_to_positions(est.positions),
            start.apply_to_positions(est.positions),
        ),
        e_r_deg=float(rotation_angles_deg((end.rotation @ start.rotation.T)[None])[0]),
        e_s=start.scale / end.scale,
        e_rmse=rmse(both, both_ids),
        rmse_start=rmse(start, start_ids),
        rmse_end=rmse(end, end_ids),
        drift_transform=_sim3_matrix(end) @ np.linalg.inv(_sim3_matrix(start)),
        start=start,
        end=end,
        frames=len(est),
        frames_start=len(start_ids),
        frames_end=len(end_ids),
        completeness=len(matched_rows) / len(gt.valid_rows),
    )
