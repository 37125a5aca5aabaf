"""Timestamp association between a ground-truth and an estimated trajectory.

Two rules are provided:

* :func:`associate` follows evo (``evo.core.sync.associate_trajectories``): the trajectory with
  fewer poses is iterated (the estimate when both are equally long) and each of its stamps is
  paired with the nearest stamp of the other one if ``|dt| <= max_diff_secs`` (default
  :data:`EVO_MAX_DIFF_SECS`). Ties go to the earlier stamp. The result is not one-to-one: two
  stamps of the shorter trajectory may pick the same stamp of the longer one.
* :func:`associate_every` is the TUM monoVO rule (``efficientEvalDrift.m``): every estimated
  stamp must have a ground-truth stamp within :data:`MONOVO_MAX_DIFF_SECS`, otherwise the
  evaluation fails.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from srvo.eval.errors import AssociationError
from srvo.eval.trajectory import Trajectory

__all__ = [
    "EVO_MAX_DIFF_SECS",
    "MONOVO_MAX_DIFF_SECS",
    "Association",
    "associate",
    "associate_every",
    "nearest_stamps",
]

EVO_MAX_DIFF_SECS = 0.01
"""evo's default ``--t_max_diff`` in seconds."""

MONOVO_MAX_DIFF_SECS = 0.001
"""Tolerance of the TUM monoVO evaluation code in seconds."""

IndexArray = NDArray[np.intp]


@dataclass(frozen=True, eq=False)
class Association:
    """Matched pose indices of a ground-truth and an estimated trajectory.

    Attributes:
        gt_indices: ``(k,)`` indices into the ground truth.
        est_indices: ``(k,)`` indices into the estimate, pairwise with ``gt_indices``.
        max_diff_secs: The tolerance that was used.
    """

    gt_indices: IndexArray
    est_indices: IndexArray
    max_diff_secs: float

    @property
    def pairs(self) -> int:
        """Number of matched pairs."""
        return len(self.gt_indices)

    def apply(self, gt: Trajectory, est: Trajectory) -> tuple[Trajectory, Trajectory]:
        """Returns the matched poses of ``gt`` and ``est``, pairwise in the same order."""
        return gt.select(self.gt_indices), est.select(self.est_indices)


def nearest_stamps(
    query_secs: NDArray[np.float64], stamps_secs: NDArray[np.float64]
) -> tuple[IndexArray, NDArray[np.float64]]:
    """Finds, for every query stamp, the nearest of ``stamps_secs`` (ties: the earlier stamp).

    Args:
        query_secs: ``(n,)`` stamps to look up, any order.
        stamps_secs: ``(m,)`` candidate stamps, ``m >= 1``, any order.

    Returns:
        ``(n,)`` indices into ``stamps_secs`` and the ``(n,)`` absolute differences in seconds.
    """
    order = np.argsort(stamps_secs, kind="stable")
    sorted_stamps = stamps_secs[order]
    upper = np.clip(np.searchsorted(sorted_stamps, query_secs, side="right"), 0, len(order) - 1)
    lower = np.clip(upper - 1, 0, len(order) - 1)
    diff_upper = np.abs(sorted_stamps[upper] - query_secs)
    diff_lower = np.abs(query_secs - sorted_stamps[lower])
    take_lower = diff_lower <= diff_upper
    best = np.where(take_lower, lower, upper)
    return order[best].astype(np.intp), np.where(take_lower, diff_lower, diff_upper)


def associate(
    gt: Trajectory, est: Trajectory, *, max_diff_secs: float = EVO_MAX_DIFF_SECS
) -> Association:
    """Pairs poses by nearest timestamp with evo's rule (see the module docstring).

    Args:
        gt: Ground-truth trajectory.
        est: Estimated trajectory.
        max_diff_secs: Largest accepted ``|t_gt - t_est|`` in seconds (inclusive).

    Returns:
        The matched indices, ordered along the shorter trajectory.

    Raises:
        ValueError: If ``max_diff_secs`` is negative.
        AssociationError: If no pair is within ``max_diff_secs``.
    """
    if not max_diff_secs >= 0.0:
        raise ValueError(f"max_diff_secs must be >= 0, got {max_diff_secs}")
    est_is_short = len(est) <= len(gt)
    short, long = (est, gt) if est_is_short else (gt, est)
    long_indices, diffs = nearest_stamps(short.timestamps_secs, long.timestamps_secs)
    accepted = diffs <= max_diff_secs
    short_indices = np.flatnonzero(accepted).astype(np.intp)
    long_indices = long_indices[accepted]
    if len(short_indices) == 0:
        raise AssociationError(
            f"no matching timestamps within {max_diff_secs} s: ground truth spans "
            f"[{gt.timestamps_secs.min():.6f}, {gt.timestamps_secs.max():.6f}] s, "
            f"estimate [{est.timestamps_secs.min():.6f}, {est.timestamps_secs.max():.6f}] s"
        )
    if est_is_short:
        return Association(long_indices, short_indices, max_diff_secs)
    return Association(short_indices, long_indices, max_diff_secs)


def associate_every(
    est_stamps_secs: NDArray[np.float64],
    gt_stamps_secs: NDArray[np.float64],
    *,
    max_diff_secs: float = MONOVO_MAX_DIFF_SECS,
) -> IndexArray:
    """Matches every estimated stamp to the nearest ground-truth stamp (TUM monoVO rule).

    Args:
        est_stamps_secs: ``(n,)`` estimated stamps.
        gt_stamps_secs: ``(m,)`` ground-truth stamps (for monoVO: every row of
            ``groundtruthSync.txt``, NaN rows included).
        max_diff_secs: Largest accepted ``|dt|`` in seconds.

    Returns:
        ``(n,)`` indices into ``gt_stamps_secs``.

    Raises:
        AssociationError: If any estimated stamp has no ground-truth stamp within
            ``max_diff_secs``; the message names the first such stamp.
    """
    if len(gt_stamps_secs) == 0:
        raise AssociationError("no ground-truth timestamps to associate with")
    indices, diffs = nearest_stamps(est_stamps_secs, gt_stamps_secs)
    bad = np.flatnonzero(diffs > max_diff_secs)
    if len(bad) > 0:
        first = int(bad[0])
        raise AssociationError(
            f"{len(bad)} of {len(est_stamps_secs)} estimated stamps have no ground-truth stamp "
            f"within {max_diff_secs} s, first at {est_stamps_secs[first]:.6f} s "
            f"(nearest {gt_stamps_secs[indices[first]]:.6f} s)"
        )
    return indices
