"""How a sequence's frames pair with its ground truth, by evo's rule.

evo (``evo.core.sync.associate_trajectories``) walks the shorter of the two trajectories and pairs
each stamp with the nearest stamp of the other when ``|dt| <= t_max_diff`` (0.01 s by default).
Here the frame timestamps play the estimate, so the report says how many frames an evaluation of
this sequence can score and how far apart the pairs are.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from srvo.errors import SequenceFormatError
from srvo.eval.associate import EVO_MAX_DIFF_SECS, associate
from srvo.eval.errors import AssociationError
from srvo.eval.trajectory import Trajectory

__all__ = ["GroundTruthAssociation", "associate_frames", "check_overlap"]


@dataclass(frozen=True)
class GroundTruthAssociation:
    """Frames matched to ground-truth poses.

    Attributes:
        frames: Number of frames.
        poses: Number of ground-truth poses.
        pairs: Matched (frame, pose) pairs.
        max_diff_secs: The tolerance used.
        mean_dt_secs: Mean ``|t_frame − t_gt|`` over the pairs.
        max_dt_secs: Largest ``|t_frame − t_gt|`` over the pairs.
        frame_indices: ``(pairs,)`` matched frame indices.
        pose_indices: ``(pairs,)`` matched ground-truth indices.
    """

    frames: int
    poses: int
    pairs: int
    max_diff_secs: float
    mean_dt_secs: float
    max_dt_secs: float
    frame_indices: NDArray[np.intp]
    pose_indices: NDArray[np.intp]

    def __str__(self) -> str:
        return (
            f"{self.pairs} of {self.frames} frames matched to {self.poses} poses "
            f"(evo rule, |dt| <= {self.max_diff_secs * 1e3:g} ms): "
            f"mean |dt| {self.mean_dt_secs * 1e3:.3f} ms, max {self.max_dt_secs * 1e3:.3f} ms"
        )


def _stamps_only(stamps: NDArray[np.float64]) -> Trajectory:
    n = len(stamps)
    quats = np.zeros((n, 4))
    quats[:, 3] = 1.0
    return Trajectory(stamps, np.zeros((n, 3)), quats)


def associate_frames(
    frame_stamps_secs: NDArray[np.float64],
    groundtruth: Trajectory,
    *,
    max_diff_secs: float = EVO_MAX_DIFF_SECS,
) -> GroundTruthAssociation:
    """Pairs frame timestamps with ground-truth poses as evo pairs an estimate with them.

    Raises:
        AssociationError: No frame lies within ``max_diff_secs`` of a pose.
    """
    match = associate(groundtruth, _stamps_only(frame_stamps_secs), max_diff_secs=max_diff_secs)
    dt = np.abs(
        groundtruth.timestamps_secs[match.gt_indices] - frame_stamps_secs[match.est_indices]
    )
    return GroundTruthAssociation(
        len(frame_stamps_secs),
        len(groundtruth),
        match.pairs,
        max_diff_secs,
        float(dt.mean()),
        float(dt.max()),
        match.est_indices,
        match.gt_indices,
    )


def check_overlap(
    path: Path,
    frame_stamps_secs: NDArray[np.float64],
    groundtruth: Trajectory,
    *,
    max_diff_secs: float = EVO_MAX_DIFF_SECS,
) -> None:
    """Raises when no frame can be paired with the ground truth read from ``path``.

    Raises:
        SequenceFormatError: Naming ``path`` and both time spans.
    """
    try:
        associate_frames(frame_stamps_secs, groundtruth, max_diff_secs=max_diff_secs)
    except AssociationError:
        g, f = groundtruth.timestamps_secs, frame_stamps_secs
        raise SequenceFormatError(
            path,
            f"ground truth spans [{g.min():.6f}, {g.max():.6f}] s but the images span "
            f"[{f.min():.6f}, {f.max():.6f}] s: no frame is within {max_diff_secs} s of a pose "
            "(wrong file, or timestamps in other units)",
        ) from None
