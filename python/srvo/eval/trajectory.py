"""Timestamped camera trajectories and the TUM trajectory file format.

A TUM file has one pose per row, ``timestamp tx ty tz qx qy qz qw``: the timestamp in seconds,
the camera position in the world frame and the unit quaternion (scalar last) of the camera
orientation, i.e. the pose is ``world_from_camera`` (camera-to-world). ``#`` starts a comment
line; commas and tabs are accepted as separators when reading.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from srvo.eval.errors import TrajectoryFormatError

__all__ = [
    "DUPLICATE_POLICIES",
    "QUATERNION_MIN_NORM",
    "QUATERNION_UNIT_TOLERANCE",
    "TUM_HEADER",
    "GroundTruthSync",
    "Trajectory",
    "path_length",
    "read_groundtruth_sync",
    "read_tum",
    "rotation_matrices_from_quaternions_xyzw",
    "write_tum",
]

logger = logging.getLogger(__name__)

TUM_HEADER = "# timestamp tx ty tz qx qy qz qw"
"""Header line written by :func:`write_tum`."""

QUATERNION_MIN_NORM = 1e-6
"""Quaternions with a smaller norm cannot be normalised and are rejected."""

QUATERNION_UNIT_TOLERANCE = 1e-3
"""Largest ``| |q| − 1 |`` a trajectory *file* may have (4-decimal files are within 3e-4); a
larger one means the columns are not ``qx qy qz qw`` or the file is corrupt."""

_TUM_ENTRIES = 8
_TUM_EXPECTED = f"{_TUM_ENTRIES} entries 'timestamp tx ty tz qx qy qz qw'"

Float64Array = NDArray[np.float64]


def _as_float_array(values: ArrayLike, name: str, shape_tail: tuple[int, ...]) -> Float64Array:
    array = np.array(values, dtype=np.float64)
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail:
        expected = "(n" + "".join(f", {k}" for k in shape_tail) + ")"
        raise TrajectoryFormatError(f"expected {name} of shape {expected}, got {array.shape}")
    return array


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sequence of timestamped camera poses, camera-to-world (``world_from_camera``).

    Arrays are copied to float64 on construction and quaternions are normalised; all values
    must be finite.

    Attributes:
        timestamps_secs: ``(n,)`` timestamps in seconds, in file order.
        positions: ``(n, 3)`` camera positions in the world frame (metres for ground truth,
            arbitrary scale for monocular estimates).
        quaternions_xyzw: ``(n, 4)`` unit quaternions ``(qx, qy, qz, qw)`` rotating camera
            coordinates into world coordinates.

    Examples:
        >>> traj = Trajectory([0.0, 0.1], [[0, 0, 0], [1, 0, 0]], [[0, 0, 0, 2], [0, 0, 0, 1]])
        >>> len(traj), traj.quaternions_xyzw[0].tolist()
        (2, [0.0, 0.0, 0.0, 1.0])
    """

    timestamps_secs: Float64Array
    positions: Float64Array
    quaternions_xyzw: Float64Array

    def __init__(
        self,
        timestamps_secs: ArrayLike,
        positions: ArrayLike,
        quaternions_xyzw: ArrayLike,
    ) -> None:
        """Validates and stores the pose arrays.

        Args:
            timestamps_secs: ``(n,)`` timestamps in seconds.
            positions: ``(n, 3)`` camera positions in the world frame.
            quaternions_xyzw: ``(n, 4)`` quaternions ``(qx, qy, qz, qw)``, any non-zero norm.

        Raises:
            TrajectoryFormatError: On wrong shapes, mismatched lengths, non-finite values or a
                quaternion with norm below :data:`QUATERNION_MIN_NORM`.
        """
        stamps = _as_float_array(timestamps_secs, "timestamps_secs", ())
        xyz = _as_float_array(positions, "positions", (3,))
        quats = _as_float_array(quaternions_xyzw, "quaternions_xyzw", (4,))
        if not len(stamps) == len(xyz) == len(quats):
            raise TrajectoryFormatError(
                f"expected equal lengths, got {len(stamps)} timestamps, {len(xyz)} positions "
                f"and {len(quats)} quaternions"
            )
        for name, array in (
            ("timestamps_secs", stamps),
            ("positions", xyz),
            ("quats", quats),
        ):
            if not np.all(np.isfinite(array)):
                row = int(np.argwhere(~np.isfinite(array))[0][0])
                raise TrajectoryFormatError(f"non-finite value in {name} at index {row}")
        norms = np.linalg.norm(quats, axis=1)
        if np.any(norms < QUATERNION_MIN_NORM):
            row = int(np.argmax(norms < QUATERNION_MIN_NORM))
            raise TrajectoryFormatError(
                f"quaternion at index {row} has norm {norms[row]:.3g}, expected a unit quaternion"
            )
        for array in (stamps, xyz, quats):
            array.setflags(write=False)
        object.__setattr__(self, "timestamps_secs", stamps)
        object.__setattr__(self, "positions", xyz)
        quats = quats / norms[:, None]
        quats.setflags(write=False)
        object.__setattr__(self, "quaternions_xyzw", quats)

    def __len__(self) -> int:
        """Returns the number of poses."""
        return len(self.timestamps_secs)

    def rotations(self) -> Float64Array:
        """Returns the ``(n, 3, 3)`` rotation matrices ``world_from_camera``."""
        return rotation_matrices_from_quaternions_xyzw(self.quaternions_xyzw)

    def select(self, indices: NDArray[np.intp]) -> Trajectory:
        """Returns the poses at ``indices`` (in that order) as a new trajectory."""
        return Trajectory(
            self.timestamps_secs[indices],
            self.positions[indices],
            self.quaternions_xyzw[indices],
        )


def path_length(positions: ArrayLike) -> float:
    """Length of the polyline through ``positions`` (``(n, 3)``, in order): the path a camera
    travelled, against which ATEs are given in percent. 0 for fewer than two positions."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def rotation_matrices_from_quaternions_xyzw(
    quaternions_xyzw: Float64Array,
) -> Float64Array:
    """Converts unit quaternions to rotation matrices.

    Args:
        quaternions_xyzw: ``(n, 4)`` unit quaternions, scalar last.

    Returns:
        ``(n, 3, 3)`` rotation matrices.
    """
    x, y, z, w = (quaternions_xyzw[:, k] for k in range(4))
    rot = np.empty((len(quaternions_xyzw), 3, 3))
    rot[:, 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    rot[:, 0, 1] = 2.0 * (x * y - z * w)
    rot[:, 0, 2] = 2.0 * (x * z + y * w)
    rot[:, 1, 0] = 2.0 * (x * y + z * w)
    rot[:, 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    rot[:, 1, 2] = 2.0 * (y * z - x * w)
    rot[:, 2, 0] = 2.0 * (x * z - y * w)
    rot[:, 2, 1] = 2.0 * (y * z + x * w)
    rot[:, 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return rot


DUPLICATE_POLICIES = ("error", "first")
"""What :func:`read_tum` does with a repeated timestamp: refuse the file, or keep the first row
(the TUM RGB-D ``fr2/desk`` ground truth repeats one 4-decimal stamp)."""


def _parse_rows(
    path: Path, *, allow_nan_poses: bool, duplicates: str = "error"
) -> tuple[list[int], Float64Array]:
    """Parses a TUM-style file into (1-based line numbers, (n, 8) values)."""
    if not path.is_file():
        raise FileNotFoundError(f"trajectory file not found: {path}")
    line_numbers: list[int] = []
    rows: list[list[float]] = []
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError as error:
        raise TrajectoryFormatError(
            f"{path}: not a UTF-8 text file ({error.reason} at byte {error.start})"
        ) from None
    for line_number, line in enumerate(lines, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        fields = text.replace(",", " ").replace("\t", " ").split()
        where = f"{path}:{line_number}"
        if len(fields) != _TUM_ENTRIES:
            raise TrajectoryFormatError(f"{where}: expected {_TUM_EXPECTED}, got {len(fields)}")
        try:
            values = [float(field) for field in fields]
        except ValueError as error:
            raise TrajectoryFormatError(
                f"{where}: expected {_TUM_EXPECTED} as numbers ({error})"
            ) from None
        finite = [math.isfinite(v) for v in values]
        all_pose_nan = all(math.isnan(v) for v in values[1:])
        if not finite[0] or not (all(finite[1:]) or (allow_nan_poses and all_pose_nan)):
            raise TrajectoryFormatError(f"{where}: expected finite {_TUM_EXPECTED}: {text!r}")
        if all(finite[1:]) and math.hypot(*values[4:]) < QUATERNION_MIN_NORM:
            raise TrajectoryFormatError(
                f"{where}: quaternion qx qy qz qw has norm ~0, expected a unit quaternion"
            )
        norm = math.hypot(*values[4:])
        if all(finite[1:]) and abs(norm - 1.0) > QUATERNION_UNIT_TOLERANCE:
            raise TrajectoryFormatError(
                f"{where}: quaternion qx qy qz qw has norm {norm:.6g}, expected a unit "
                f"quaternion (within {QUATERNION_UNIT_TOLERANCE:g})"
            )
        if rows and values[0] == rows[-1][0] and duplicates == "first":
            logger.warning(
                "%s: timestamp %s repeated, row dropped (kept line %d)",
                where,
                fields[0],
                line_numbers[-1],
            )
            continue
        if rows and not values[0] > rows[-1][0]:
            hint = (
                " (to keep the first row of a repeated timestamp: --duplicate-timestamps first)"
                if values[0] == rows[-1][0]
                else ""
            )
            raise TrajectoryFormatError(
                f"{where}: timestamp {fields[0]} does not increase (line "
                f"{line_numbers[-1]} has {rows[-1][0]!r}); timestamps must strictly increase" + hint
            )
        line_numbers.append(line_number)
        rows.append(values)
    if not rows:
        raise TrajectoryFormatError(f"{path}: no poses, expected rows of {_TUM_EXPECTED}")
    return line_numbers, np.array(rows, dtype=np.float64)


def read_tum(path: str | Path, *, duplicate_timestamps: str = "error") -> Trajectory:
    """Reads a TUM trajectory file.

    Args:
        path: File with rows ``timestamp tx ty tz qx qy qz qw`` (``#`` comments allowed;
            spaces, tabs or commas between values).
        duplicate_timestamps: ``"error"`` (default) refuses a repeated timestamp; ``"first"``
            keeps the first row of each and logs a warning naming the dropped line. A
            decreasing timestamp is always an error.

    Returns:
        The trajectory in file order, quaternions normalised.

    Raises:
        FileNotFoundError: If ``path`` is not a file.
        TrajectoryFormatError: On a row without 8 numbers, a non-finite value, a quaternion
            whose norm is off 1 by more than :data:`QUATERNION_UNIT_TOLERANCE`, a timestamp that
            does not strictly increase, or a file without poses; the message names the file
            and line.
    """
    path = Path(path)
    if duplicate_timestamps not in DUPLICATE_POLICIES:
        raise ValueError(
            f"duplicate_timestamps must be one of {DUPLICATE_POLICIES}, "
            f"got {duplicate_timestamps!r}"
        )
    _, values = _parse_rows(path, allow_nan_poses=False, duplicates=duplicate_timestamps)
    logger.debug("read %d poses from %s", len(values), path)
    return Trajectory(values[:, 0], values[:, 1:4], values[:, 4:8])


@dataclass(frozen=True, eq=False)
class GroundTruthSync:
    """A TUM monoVO ``groundtruthSync.txt``: one row per image, NaN where there is no GT.

    Attributes:
        all_timestamps_secs: ``(n,)`` timestamps of every row, including NaN rows.
        valid_rows: ``(m,)`` indices into ``all_timestamps_secs`` of the rows with a pose.
        trajectory: The ``m`` rows with a pose (NaN rows dropped).
    """

    all_timestamps_secs: Float64Array
    valid_rows: NDArray[np.intp]
    trajectory: Trajectory


def read_groundtruth_sync(path: str | Path) -> GroundTruthSync:
    """Reads a TUM monoVO ``groundtruthSync.txt`` (TUM rows, pose values all NaN without GT).

    Args:
        path: The file; a row is either a full finite TUM row or a finite timestamp followed
            by seven NaN values.

    Returns:
        All row timestamps plus the trajectory of the rows with ground truth.

    Raises:
        FileNotFoundError: If ``path`` is not a file.
        TrajectoryFormatError: On malformed rows, partially NaN rows, or no valid pose.
    """
    path = Path(path)
    _, values = _parse_rows(path, allow_nan_poses=True)
    valid_rows = np.flatnonzero(np.isfinite(values[:, 1])).astype(np.intp)
    if len(valid_rows) == 0:
        raise TrajectoryFormatError(f"{path}: every row is NaN, expected some ground-truth poses")
    rows = values[valid_rows]
    trajectory = Trajectory(rows[:, 0], rows[:, 1:4], rows[:, 4:8])
    stamps = values[:, 0].copy()
    stamps.setflags(write=False)
    return GroundTruthSync(stamps, valid_rows, trajectory)


def write_tum(path: str | Path, trajectory: Trajectory) -> None:
    """Writes a trajectory as a TUM file readable by evo and the TUM tools.

    The file starts with :data:`TUM_HEADER`; values use ``%.9f``, single spaces, no trailing
    space, quaternions ``qx qy qz qw``.

    Args:
        path: Output file (replaced atomically: a temporary sibling renamed into place).
        trajectory: The poses to write.
    """
    from srvo.outputs import atomic_write_text

    values = np.column_stack(
        (trajectory.timestamps_secs, trajectory.positions, trajectory.quaternions_xyzw)
    )
    lines = [TUM_HEADER]
    lines.extend(" ".join(f"{v:.9f}" for v in row) for row in values)
    atomic_write_text(path, "\n".join(lines) + "\n")
