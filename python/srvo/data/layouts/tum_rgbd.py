"""TUM RGB-D recordings (``rgbd_dataset_freiburgN_*``): the colour stream as a monocular sequence.

```
SEQ/
  rgb.txt           '# ...' header, then 'timestamp filename' per frame (seconds)
  rgb/              the colour frames (converted to grey on read)
  groundtruth.txt   optional TUM trajectory 'timestamp tx ty tz qx qy qz qw', camera-to-world
  camera.txt        optional, our format (srvo.data.camera_file)
```

The recordings carry no calibration file. The calibration is, in order: a ``camera.txt`` beside
``rgb.txt``; else the ``camera_file`` argument (``--camera-file FILE``); else the published
intrinsics and distortion of the Freiburg 1/2/3 colour camera when ``rgb.txt``'s header
(``# file: 'rgbd_dataset_freiburg1_xyz.bag'``) or the folder name says which one; else an error
saying how to supply one.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from srvo._srvo import Camera
from srvo.data.camera_file import CameraCalibration, read_camera_file
from srvo.data.layouts.association import check_overlap
from srvo.data.layouts.rows import ImageFiles, check_increasing, parse_float, read_rows
from srvo.data.sequence import Sequence
from srvo.data.times import FrameTimes
from srvo.errors import SequenceFormatError
from srvo.eval.trajectory import read_tum

__all__ = ["TUM_RGBD_CAMERAS", "is_tum_rgbd", "published_calibration", "read_tum_rgbd"]

TUM_RGBD_SIZE = (640, 480)
"""Width and height of every TUM RGB-D colour frame."""

TUM_RGBD_CAMERAS: dict[str, tuple[tuple[float, float, float, float], tuple[float, ...]]] = {
    # (fx, fy, cx, cy), OpenCV (k1, k2, p1, p2, k3): the colour cameras as published on the
    # dataset's "file formats" page. Freiburg 3's images are already undistorted.
    "freiburg1": ((517.3, 516.5, 318.6, 255.3), (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)),
    "freiburg2": ((520.9, 521.0, 325.1, 249.7), (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)),
    "freiburg3": ((535.4, 539.2, 320.1, 247.6), ()),
}
"""Published colour-camera calibrations by Freiburg camera."""

_FREIBURG = re.compile(r"(?:freiburg|fr)([123])(?![0-9])", re.IGNORECASE)


def is_tum_rgbd(root: Path) -> bool:
    """Whether ``root`` looks like a TUM RGB-D recording."""
    return (root / "rgb.txt").is_file()


def published_calibration(name: str) -> CameraCalibration:
    """The published calibration of ``"freiburg1"``, ``"freiburg2"`` or ``"freiburg3"``,
    rectified by ``crop`` at the raw size (Freiburg 3: no distortion, no rectification)."""
    (fx, fy, cx, cy), dist = TUM_RGBD_CAMERAS[name]
    w, h = TUM_RGBD_SIZE
    if not dist:
        return CameraCalibration(Camera(w, h, fx, fy, cx, cy), "none", w, h)
    camera = Camera(w, h, fx, fy, cx, cy, distortion="plumb_bob", params=list(dist))
    return CameraCalibration(camera, "crop", w, h)


def _freiburg_camera(index: Path, root: Path) -> str | None:
    header = [ln for ln in index.read_text(encoding="utf-8-sig").splitlines() if ln.startswith("#")]
    for text in ("\n".join(header), root.resolve().name):
        match = _FREIBURG.search(text)
        if match:
            return f"freiburg{match.group(1)}"
    return None


def _calibration(root: Path, index: Path, camera_file: Path | None) -> CameraCalibration:
    beside = index.parent / "camera.txt"
    if beside.is_file():
        calibration = read_camera_file(beside)
        if camera_file is not None and read_camera_file(camera_file) != calibration:
            raise SequenceFormatError(
                beside, f"disagrees with the camera file {camera_file}: remove one of them"
            )
        return calibration
    if camera_file is not None:
        return read_camera_file(camera_file)
    name = _freiburg_camera(index, root)
    if name is None:
        raise SequenceFormatError(
            index,
            "TUM RGB-D folders carry no calibration and neither the header nor the folder name "
            "says which Freiburg camera recorded this one: put a camera.txt beside rgb.txt, "
            "pass --camera-file FILE, or keep the original folder name "
            "(rgbd_dataset_freiburg1_...)",
        )
    return published_calibration(name)


def read_tum_rgbd(root: str | Path, *, camera_file: str | Path | None = None) -> Sequence:
    """Opens a TUM RGB-D recording as a :class:`~srvo.data.sequence.Sequence`.

    Raises:
        FileNotFoundError: ``rgb.txt`` is missing.
        SequenceFormatError: A malformed ``rgb.txt`` line, a listed image that does not exist,
            timestamps out of order, no calibration, or ground truth that does not overlap the
            images in time.
    """
    root = Path(root)
    index = root / "rgb.txt"
    rows = read_rows(index, expected="'timestamp filename'", columns=range(2, 3))
    lines = [line_no for line_no, _ in rows]
    stamps = np.array(
        [parse_float(index, n, fields[0], "timestamp") for n, fields in rows], dtype=np.float64
    )
    check_increasing(index, lines, stamps)
    files = [root / fields[1] for _, fields in rows]
    images = ImageFiles(root / "rgb", files, index, lines)
    calibration = _calibration(root, index, None if camera_file is None else Path(camera_file))
    gt_path = root / "groundtruth.txt"
    groundtruth = read_tum(gt_path) if gt_path.exists() else None
    if groundtruth is not None:
        check_overlap(gt_path, stamps, groundtruth)
    times = FrameTimes(np.arange(len(stamps), dtype=np.int64), stamps, None)
    return Sequence.from_parts(
        root,
        layout="tum-rgbd",
        images=images,
        calibration=calibration,
        times=times,
        groundtruth=groundtruth,
    )
