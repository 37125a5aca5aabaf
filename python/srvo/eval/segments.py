"""Segmented trajectories: the sidecar file and the ATE of a run that restarted.

When the odometry gives up a map it starts a new one, a new *segment*. A monocular map fixes
its scale when it is initialised, so two segments share no scale (and, in general, no exact
origin): one Sim(3) alignment over the whole run would charge the system for a scale it never
claimed. :func:`segmented_ate` therefore aligns every segment separately with Sim(3) and
reports

* the ATE of each segment, and of the longest one (the most frames),
* the ATE pooled over every segment (each aligned on its own), and
* the completeness over all ground-truth frames, segments together,

so a run that recovers (high completeness, several good segments) ranks above one that dies
(:func:`srvo.eval.ranking_key` fails a run below the completeness threshold).

The sidecar file (``srvo vo`` writes ``<trajectory stem>.segments.txt``) has one row per
trajectory row, ``timestamp segment``, with a ``#`` header; the TUM file itself stays plain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from srvo.eval.associate import EVO_MAX_DIFF_SECS, associate
from srvo.eval.errors import AlignmentError, TrajectoryFormatError
from srvo.eval.metrics import DEFAULT_MIN_COMPLETENESS, AteResult, ate, error_stats, is_failed
from srvo.eval.trajectory import Trajectory

__all__ = [
    "SEGMENTS_HEADER",
    "SegmentedAteResult",
    "read_segments",
    "segmented_ate",
    "segments_path",
    "write_segments",
]

SEGMENTS_HEADER = "# timestamp segment"
"""Header line written by :func:`write_segments`."""

_MIN_SEGMENT_FRAMES = 3


def segments_path(trajectory_path: str | Path) -> Path:
    """The sidecar next to a trajectory file: ``traj.txt`` → ``traj.segments.txt``.

    Examples:
        >>> segments_path("out/traj.tum").as_posix()
        'out/traj.segments.txt'
    """
    path = Path(trajectory_path)
    return path.with_name(f"{path.stem}.segments.txt")


def write_segments(path: str | Path, timestamps_secs: ArrayLike, segments: ArrayLike) -> None:
    """Writes the sidecar ``timestamp segment`` rows (atomically).

    Raises:
        ValueError: If the arrays differ in length or a segment is negative.
    """
    from srvo.outputs import atomic_write_text

    stamps = np.asarray(timestamps_secs, dtype=np.float64).reshape(-1)
    ids = np.asarray(segments, dtype=np.int64).reshape(-1)
    if len(stamps) != len(ids):
        raise ValueError(f"{len(stamps)} timestamps for {len(ids)} segments")
    if len(ids) and ids.min() < 0:
        raise ValueError(f"segments must be non-negative, got {ids.min()}")
    rows = [SEGMENTS_HEADER, *(f"{t:.9f} {s}" for t, s in zip(stamps, ids, strict=True))]
    atomic_write_text(path, "\n".join(rows) + "\n")


def read_segments(path: str | Path) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Reads a sidecar file: ``(timestamps (n,), segments (n,))``.

    Raises:
        FileNotFoundError: If the file does not exist.
        TrajectoryFormatError: For a row that is not ``timestamp segment``.
    """
    stamps: list[float] = []
    ids: list[int] = []
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        fields = text.split()
        try:
            if len(fields) != 2:
                raise ValueError
            stamp, segment = float(fields[0]), int(fields[1])
        except ValueError:
            raise TrajectoryFormatError(
                f"{path}:{number}: expected 'timestamp segment', got {text!r}"
            ) from None
        if not math.isfinite(stamp) or segment < 0:
            raise TrajectoryFormatError(f"{path}:{number}: bad row {text!r}")
        stamps.append(stamp)
        ids.append(segment)
    return np.array(stamps, dtype=np.float64), np.array(ids, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class SegmentedAteResult:
    """ATE of a segmented run, every segment Sim(3)-aligned on its own.

    Attributes:
        per_segment: Segment id → its :class:`AteResult` (segments with fewer than 3 matched
            frames cannot be aligned and are left out).
        frames_per_segment: Segment id → its number of estimated frames (all segments).
        longest: Id of the segment with the most estimated frames.
        pooled_rmse: RMSE over the pairs of every aligned segment.
        completeness: Fraction of ground-truth frames with an estimate, segments together.
        failed: Whether the run counts as failed (completeness or RMSE; see
            :func:`srvo.eval.is_failed`).
    """

    per_segment: dict[int, AteResult]
    frames_per_segment: dict[int, int]
    longest: int
    pooled_rmse: float
    completeness: float
    failed: bool

    @property
    def rmse(self) -> float:
        """The pooled RMSE, for :func:`srvo.eval.ranking_key`."""
        return self.pooled_rmse

    @property
    def longest_rmse(self) -> float:
        """ATE RMSE of the longest segment (NaN when it could not be aligned)."""
        result = self.per_segment.get(self.longest)
        return math.nan if result is None else result.rmse

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready summary."""
        return {
            "segments": len(self.frames_per_segment),
            "longest_segment": self.longest,
            "longest_frames": self.frames_per_segment[self.longest],
            # None, not NaN, when the longest segment could not be aligned (strict JSON).
            "longest_rmse": None if math.isnan(self.longest_rmse) else self.longest_rmse,
            "pooled_rmse": self.pooled_rmse,
            "completeness": self.completeness,
            "failed": self.failed,
            "per_segment": {
                str(k): {
                    "frames": self.frames_per_segment[k],
                    "rmse": r.rmse,
                    "scale": r.alignment.scale,
                }
                for k, r in sorted(self.per_segment.items())
            },
        }


def segmented_ate(
    gt: Trajectory,
    est: Trajectory,
    segments: ArrayLike,
    *,
    max_diff_secs: float = EVO_MAX_DIFF_SECS,
    min_completeness: float = DEFAULT_MIN_COMPLETENESS,
) -> SegmentedAteResult:
    """ATE of ``est`` whose rows belong to ``segments`` (one id per row), each Sim(3)-aligned.

    Raises:
        ValueError: If ``segments`` does not have one entry per estimated pose.
        AssociationError: If no timestamp of the estimate matches the ground truth.
        AlignmentError: If no segment has 3 matched, non-degenerate frames.

    Examples:
        >>> stamps = np.arange(8.0)
        >>> xyz = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]] * 2)
        >>> quats = np.tile([0.0, 0, 0, 1], (8, 1))
        >>> gt = Trajectory(stamps, xyz, quats)
        >>> est = Trajectory(stamps, np.vstack((2 * xyz[:4], 5 * xyz[4:] + 1)), quats)
        >>> result = segmented_ate(gt, est, [0, 0, 0, 0, 1, 1, 1, 1])
        >>> round(result.pooled_rmse, 12), result.longest, result.completeness
        (0.0, 0, 1.0)
    """
    ids = np.asarray(segments, dtype=np.int64).reshape(-1)
    if len(ids) != len(est):
        raise ValueError(f"{len(ids)} segment ids for {len(est)} estimated poses")
    # Completeness over all frames, segments together.
    fraction = len(np.unique(associate(gt, est, max_diff_secs=max_diff_secs).gt_indices)) / len(gt)
    frames = {int(s): int(np.count_nonzero(ids == s)) for s in np.unique(ids)}
    per_segment: dict[int, AteResult] = {}
    for segment, count in frames.items():
        if count < _MIN_SEGMENT_FRAMES:
            continue
        part = est.select(np.flatnonzero(ids == segment).astype(np.intp))
        try:
            per_segment[segment] = ate(
                gt, part, align_method="sim3", max_diff_secs=max_diff_secs, min_completeness=0.0
            )
        except (AlignmentError, ValueError):
            continue  # too few matched or degenerate (e.g. a segment that never moved)
    if not per_segment:
        raise AlignmentError("no segment has 3 matched, non-degenerate frames to align")
    errors = np.concatenate([r.errors for r in per_segment.values()])
    pooled = error_stats(errors).rmse
    # The longest segment: most frames, the earliest on a tie.
    longest = max(frames, key=lambda s: (frames[s], -s))
    return SegmentedAteResult(
        per_segment=per_segment,
        frames_per_segment=frames,
        longest=longest,
        pooled_rmse=pooled,
        completeness=fraction,
        failed=is_failed(pooled, fraction, min_completeness=min_completeness),
    )
