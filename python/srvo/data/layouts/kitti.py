"""KITTI odometry sequences: the left grey camera (``image_0``) as a monocular sequence.

```
dataset/sequences/NN/
  image_0/000000.png ...   rectified left grey frames, sorted by name
  times.txt                one timestamp (seconds) per frame
  calib.txt                'P0: ' and 12 numbers (3×4 projection, row-major), P1..P3, Tr
dataset/poses/NN.txt       optional: 12 numbers per frame, the 3×4 [R | t] world_from_camera0
                           (a poses.txt inside the sequence folder is read too)
```

The frames are already rectified, so the camera is the pinhole of ``P0`` with no distortion.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from srvo._srvo import Camera
from srvo.data.camera_file import CameraCalibration
from srvo.data.images import IMAGE_SUFFIXES
from srvo.data.layouts.rows import ImageFiles, check_increasing, parse_float, read_rows
from srvo.data.sequence import Sequence, trajectory_from_poses
from srvo.data.times import FrameTimes
from srvo.errors import SequenceFormatError
from srvo.eval.trajectory import Trajectory

__all__ = ["is_kitti", "kitti_poses_path", "read_kitti", "read_kitti_poses"]


def is_kitti(root: Path) -> bool:
    """Whether ``root`` looks like a KITTI odometry sequence folder."""
    return (root / "calib.txt").is_file() and (root / "image_0").is_dir()


def kitti_poses_path(root: Path) -> Path | None:
    """``dataset/poses/NN.txt`` for ``dataset/sequences/NN``, else ``NN/poses.txt``, if any."""
    for path in (
        root.resolve().parent.parent / "poses" / f"{root.resolve().name}.txt",
        root / "poses.txt",
    ):
        if path.is_file():
            return path
    return None


def _read_p0(path: Path) -> tuple[int, list[float]]:
    if not path.is_file():
        raise FileNotFoundError(f"KITTI calibration not found: {path}")
    for line_no, line in enumerate(path.read_text().splitlines(), start=1):
        if line.startswith("P0:"):
            fields = line[3:].split()
            if len(fields) != 12:
                raise SequenceFormatError(
                    path, f"P0 expects 12 numbers (3×4, row-major), got {len(fields)}", line=line_no
                )
            return line_no, [parse_float(path, line_no, f, "P0 entry") for f in fields]
    raise SequenceFormatError(path, "no 'P0:' line (the left grey camera's projection matrix)")


def read_kitti_poses(path: Path, stamps_secs: np.ndarray) -> Trajectory:
    """A KITTI pose file (12 numbers per line, one line per frame) at the frame timestamps.

    Raises:
        SequenceFormatError: A malformed line, a non-rigid rotation, or a line count that differs
            from the number of frames.
    """
    rows = read_rows(path, expected="12 numbers (3×4 [R | t], row-major)", columns=range(12, 13))
    if len(rows) != len(stamps_secs):
        raise SequenceFormatError(
            path, f"{len(rows)} poses for {len(stamps_secs)} frames (one line per frame expected)"
        )
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    for i, (line_no, fields) in enumerate(rows):
        m = np.array([parse_float(path, line_no, f, "pose entry") for f in fields]).reshape(3, 4)
        if not np.allclose(m[:, :3] @ m[:, :3].T, np.eye(3), atol=1e-5):
            raise SequenceFormatError(path, "the 3×3 block is not a rotation", line=line_no)
        poses[i, :3] = m
    return trajectory_from_poses(np.asarray(stamps_secs, dtype=np.float64), poses)


def read_kitti(root: str | Path) -> Sequence:
    """Opens a KITTI odometry sequence folder as a :class:`~srvo.data.sequence.Sequence`.

    Raises:
        FileNotFoundError: ``image_0/``, ``times.txt`` or ``calib.txt`` is missing.
        SequenceFormatError: A malformed line (naming the file and line), or files that disagree
            in frame count.
    """
    root = Path(root)
    folder = root / "image_0"
    if not folder.is_dir():
        raise FileNotFoundError(f"no image_0/ folder in {root}")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise FileNotFoundError(f"no .png/.jpg frames in {folder}")
    times_path = root / "times.txt"
    rows = read_rows(times_path, expected="one timestamp in seconds", columns=range(1, 2))
    lines = [n for n, _ in rows]
    stamps = np.array([parse_float(times_path, n, f[0], "timestamp") for n, f in rows])
    check_increasing(times_path, lines, stamps)
    if len(stamps) != len(files):
        raise SequenceFormatError(
            times_path, f"{len(stamps)} timestamps for {len(files)} images in {folder}"
        )
    calib_path = root / "calib.txt"
    line_no, p0 = _read_p0(calib_path)
    first = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED)
    if first is None:
        raise SequenceFormatError(files[0], "unreadable image (not a valid PNG/JPEG)")
    height, width = first.shape[:2]
    try:
        camera = Camera(width, height, p0[0], p0[5], p0[2], p0[6])
    except ValueError as e:
        raise SequenceFormatError(calib_path, str(e), line=line_no) from None
    calibration = CameraCalibration(camera, "none", width, height)
    poses_path = kitti_poses_path(root)
    groundtruth = read_kitti_poses(poses_path, stamps) if poses_path is not None else None
    times = FrameTimes(np.arange(len(stamps), dtype=np.int64), stamps, None)
    images = ImageFiles(folder, files, folder, list(range(1, len(files) + 1)))
    return Sequence.from_parts(
        root,
        layout="kitti",
        images=images,
        calibration=calibration,
        times=times,
        groundtruth=groundtruth,
    )
