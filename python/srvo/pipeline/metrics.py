"""The scores of one run against its ground truth: what ``metrics.json`` holds.

A run may have several trajectory *segments* (the odometry gave its map up and started a new
one, with its own scale; see :mod:`srvo.eval.segments`). It is scored the way ``srvo vo``
scores it (:func:`srvo.vo.ate_summary`):

- ``ate_rmse_m`` (= ``ate_sim3_m``), the headline: every segment Sim(3)-aligned on its own,
  errors pooled; ``ate_percent_of_length`` against the ground truth's path length;
- ``ate_longest_segment_m`` / ``ate_longest_segment_percent``: the longest segment alone
  (against the path it covers), ``ate_per_segment_m`` every segment's, ``segments`` and
  ``longest_segment_frames`` the counts;
- ``ate_sim3`` / ``ate_paper``: the details of the longest segment (the whole run when there is
  one segment) after Umeyama Sim(3) (``evo_ape -as``) and after the reference paper's Eq. 1–4
  alignment (its scale rule), so our numbers can be read next to its Table 2
  (``ate_scope`` says which);
- ``rpe``: translational / rotational RPE over consecutive frames of the same segment, after
  the Sim(3) alignment (a monocular estimate has no metric scale);
- ``completeness`` (over all ground-truth frames, segments together) and ``failed``: the
  failure rule of :mod:`srvo.eval.metrics` (fewer than 90 % of the ground-truth frames
  estimated, or a non-finite RMSE, is a failed run, ranked after every run that did not fail).

A run too short to align (fewer than 3 poses) still gets a completeness and ``failed: true``,
with the reason in ``error``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from srvo.eval import (
    DEFAULT_MIN_COMPLETENESS,
    AlignmentError,
    AssociationError,
    Trajectory,
    associate,
    ate,
    completeness,
    is_failed,
    path_length,
    rpe,
)
from srvo.eval.align import MIN_ALIGNMENT_POSES

__all__ = ["trajectory_metrics"]


def trajectory_metrics(
    gt: Trajectory,
    est: Trajectory,
    *,
    segments: ArrayLike | None = None,
    min_completeness: float = DEFAULT_MIN_COMPLETENESS,
) -> dict[str, Any]:
    """Scores ``est`` against ``gt`` (see the module docstring for the fields).

    Args:
        gt: Ground truth.
        est: The estimate.
        segments: The segment of every row of ``est`` (default: one segment).
        min_completeness: The failure threshold.

    Raises:
        ValueError: If ``segments`` does not have one entry per estimated pose.
    """
    from srvo.vo import ate_summary

    ids = (
        np.zeros(len(est), dtype=np.int64)
        if segments is None
        else np.asarray(segments, dtype=np.int64).reshape(-1)
    )
    if len(ids) != len(est):
        raise ValueError(f"{len(ids)} segment ids for {len(est)} estimated poses")
    unique, counts = np.unique(ids, return_counts=True)
    metrics: dict[str, Any] = {
        "trajectory_length_m": path_length(gt.positions),
        "gt_frames": len(gt),
        "estimated_frames": len(est),
        "min_completeness": min_completeness,
        "segments": len(unique),
        "longest_segment_frames": int(counts.max()) if len(counts) else 0,
    }
    try:
        fraction = completeness(associate(gt, est), len(gt)) if len(est) else 0.0
    except AssociationError:
        fraction = 0.0
    metrics["completeness"] = fraction
    if len(est) < MIN_ALIGNMENT_POSES:
        metrics.update(
            {
                "failed": True,
                "error": f"{len(est)} pose(s) estimated, {MIN_ALIGNMENT_POSES} needed to align "
                "(the odometry did not initialise)",
                "ate_rmse_m": math.nan,
            }
        )
        return metrics
    try:
        segmented = ate_summary(gt, est, ids)
    except (AssociationError, ValueError) as error:
        segmented = {"ate_error": str(error)}
    if "ate_error" in segmented:
        metrics.update(
            {
                "failed": True,
                "error": f"cannot align the estimate: {segmented['ate_error']}",
                "ate_rmse_m": math.nan,
            }
        )
        return metrics
    metrics.update(segmented)
    metrics["ate_rmse_m"] = segmented["ate_sim3_m"]
    metrics["failed"] = is_failed(
        metrics["ate_rmse_m"], fraction, min_completeness=min_completeness
    )
    # The longest segment (most rows, the earliest on a tie): the whole run when only one.
    longest = int(unique[np.argmax(counts)])
    part = est if len(unique) == 1 else est.select(np.flatnonzero(ids == longest).astype(np.intp))
    metrics["ate_scope"] = "whole run" if len(unique) == 1 else f"longest segment ({longest})"
    try:
        # The longest of several segments is not meant to be complete: no threshold on it.
        threshold = min_completeness if len(unique) == 1 else 0.0
        sim3 = ate(gt, part, align_method="sim3", min_completeness=threshold)
        paper = ate(gt, part, align_method="paper", min_completeness=threshold)
    except (AlignmentError, AssociationError, ValueError) as error:
        metrics["ate_paper_rmse_m"] = math.nan
        metrics["ate_detail_error"] = f"cannot align the longest segment: {error}"
        return metrics
    drop = ("rotation", "translation")
    metrics["ate_sim3"] = {k: v for k, v in sim3.to_dict().items() if k not in drop}
    metrics["ate_paper"] = {k: v for k, v in paper.to_dict().items() if k not in drop}
    metrics["ate_paper_rmse_m"] = paper.rmse
    try:
        relative = rpe(gt, part, delta_frames=1, align_method="sim3")
        metrics["rpe"] = relative.to_dict()
    except (AlignmentError, AssociationError, ValueError) as error:
        metrics["rpe"] = {"error": str(error)}
    return metrics
