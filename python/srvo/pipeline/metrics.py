"""The scores of one run against its ground truth: what ``metrics.json`` holds.

- ``ate_sim3``: ATE after Umeyama Sim(3) alignment (``evo_ape -as``), the headline number.
- ``ate_paper``: ATE after the reference paper's Eq. 1–4 alignment (its scale rule), so our
  numbers can be read next to its Table 2.
- ``rpe``: translational / rotational RPE over consecutive frames, after the Sim(3) alignment
  (a monocular estimate has no metric scale).
- ``completeness`` and ``failed``: the failure rule of :mod:`srvo.eval.metrics` (fewer than 90 %
  of the ground-truth frames estimated, or a non-finite RMSE, is a failed run, ranked after
  every run that did not fail).

A run too short to align (fewer than 3 poses) still gets a completeness and ``failed: true``,
with the reason in ``error``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from srvo.eval import (
    DEFAULT_MIN_COMPLETENESS,
    AlignmentError,
    AssociationError,
    Trajectory,
    associate,
    ate,
    completeness,
    rpe,
)
from srvo.eval.align import MIN_ALIGNMENT_POSES

__all__ = ["trajectory_metrics"]


def _length(gt: Trajectory) -> float:
    return float(np.linalg.norm(np.diff(gt.positions, axis=0), axis=1).sum()) if len(gt) else 0.0


def trajectory_metrics(
    gt: Trajectory, est: Trajectory, *, min_completeness: float = DEFAULT_MIN_COMPLETENESS
) -> dict[str, Any]:
    """Scores ``est`` against ``gt`` (see the module docstring for the fields)."""
    metrics: dict[str, Any] = {
        "trajectory_length_m": _length(gt),
        "gt_frames": len(gt),
        "estimated_frames": len(est),
        "min_completeness": min_completeness,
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
        sim3 = ate(gt, est, align_method="sim3", min_completeness=min_completeness)
        paper = ate(gt, est, align_method="paper", min_completeness=min_completeness)
    except (AlignmentError, AssociationError, ValueError) as error:
        metrics.update(
            {
                "failed": True,
                "error": f"cannot align the estimate: {error}",
                "ate_rmse_m": math.nan,
            }
        )
        return metrics
    drop = ("rotation", "translation")
    metrics["ate_sim3"] = {k: v for k, v in sim3.to_dict().items() if k not in drop}
    metrics["ate_paper"] = {k: v for k, v in paper.to_dict().items() if k not in drop}
    metrics["ate_rmse_m"] = sim3.rmse
    metrics["ate_paper_rmse_m"] = paper.rmse
    metrics["failed"] = sim3.failed
    try:
        relative = rpe(gt, est, delta_frames=1, align_method="sim3")
        metrics["rpe"] = relative.to_dict()
    except (AlignmentError, AssociationError, ValueError) as error:
        metrics["rpe"] = {"error": str(error)}
    return metrics
