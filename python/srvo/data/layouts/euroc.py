"""EuRoC MAV recordings (ASL format): one camera of ``mav0`` as a monocular sequence.

```
SEQ/mav0/                          (SEQ may also be the mav0 folder itself)
  cam0/data.csv                    '#timestamp [ns],filename' then 'stamp_ns,name.png' per frame
  cam0/data/                       the frames
  cam0/sensor.yaml                 T_BS (body_from_camera), resolution, intrinsics, distortion
  state_groundtruth_estimate0/data.csv
                                   optional: 'stamp_ns, p_RS_R xyz, q_RS wxyz, ...' per row,
                                   the body (IMU) frame in the world
```

Ground truth is returned for the camera: ``world_from_camera = world_from_body · T_BS``.
Timestamps are nanoseconds in the files and seconds (float64) here. ``sensor.yaml`` is the
restricted YAML the dataset ships (a ``%YAML:1.0`` line, ``key: value`` pairs, one nested block
for ``T_BS``, flow lists that may span lines); it is parsed here so that errors name the line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from srvo._srvo import Camera
from srvo.data.camera_file import CameraCalibration
from srvo.data.layouts.association import check_overlap
from srvo.data.layouts.rows import (
    ImageFiles,
    check_increasing,
    parse_float,
    parse_int,
    read_rows,
)
from srvo.data.sequence import Sequence, trajectory_from_poses
from srvo.data.times import FrameTimes
from srvo.errors import SequenceFormatError
from srvo.eval.trajectory import Trajectory, rotation_matrices_from_quaternions_xyzw

__all__ = ["euroc_root", "parse_sensor_yaml", "read_euroc", "stamps_secs_from_ns"]

_GT_FOLDER = "state_groundtruth_estimate0"
# distortion_model -> (srvo Camera distortion, coefficient count), keyed by coefficient count
# for radial-tangential (4: RadTan, 5: OpenCV plumb-bob, 8: OpenCV rational).
_RADTAN_BY_COUNT = {4: "radtan", 5: "plumb_bob", 8: "rational"}
_RADTAN_NAMES = ("radial-tangential", "radtan", "plumb_bob", "rational")
_EQUIDISTANT_NAMES = ("equidistant", "fisheye", "kannala-brandt")


def euroc_root(root: Path, camera: str = "cam0") -> Path | None:
    """The ``mav0`` folder of a EuRoC recording at ``root`` (or ``root`` itself), if any."""
    for mav in (root / "mav0", root):
        if (mav / camera / "data.csv").is_file():
            return mav
    return None


def stamps_secs_from_ns(ns: list[int]) -> NDArray[np.float64]:
    """Nanosecond integers to float64 seconds, correctly rounded (Python's int / int is)."""
    return np.array([n / 1_000_000_000 for n in ns], dtype=np.float64)


def parse_sensor_yaml(path: Path) -> dict[str, tuple[int, str]]:
    """The keys of a EuRoC ``sensor.yaml`` with their line numbers and raw values.

    Nested keys are joined with dots (``T_BS.data``); a flow list ``[...]`` that spans several
    lines is joined into one value.

    Raises:
        FileNotFoundError: No such file.
        SequenceFormatError: A line that is not ``key: value``, or an unterminated list.
    """
    if not path.is_file():
        raise FileNotFoundError(f"EuRoC camera calibration not found: {path}")
    entries: dict[str, tuple[int, str]] = {}
    parent = ""
    pending: tuple[str, int, str] | None = None
    for line_no, raw in enumerate(path.read_text(encoding="utf-8-sig").splitlines(), start=1):
        line = raw.split("#", 1)[0].rstrip()
        if pending is not None:
            key, start, text = pending
            text += " " + line.strip()
            if "]" in line:
                entries[key] = (start, text)
                pending = None
            else:
                pending = (key, start, text)
            continue
        if not line.strip() or line.lstrip().startswith("%") or line.strip() == "---":
            continue
        if ":" not in line:
            raise SequenceFormatError(
                path, f"expected 'key: value', got {raw.strip()!r}", line=line_no
            )
        key, value = (s.strip() for s in line.split(":", 1))
        indented = line[0] in " \t"
        if not indented:
            parent = key
        full = f"{parent}.{key}" if indented and parent else key
        if value.startswith("[") and "]" not in value:
            pending = (full, line_no, value)
        elif value or indented:
            entries[full] = (line_no, value)
    if pending is not None:
        raise SequenceFormatError(path, f"list for {pending[0]!r} is never closed", line=pending[1])
    return entries


def _numbers(
    path: Path, entries: dict[str, tuple[int, str]], key: str, counts: tuple[int, ...]
) -> list[float]:
    if key not in entries:
        raise SequenceFormatError(path, f"missing key {key!r}")
    line_no, text = entries[key]
    body = text.strip()
    if not (body.startswith("[") and body.endswith("]")):
        raise SequenceFormatError(path, f"{key}: expected a list [...], got {text!r}", line=line_no)
    fields = [f.strip() for f in body[1:-1].split(",") if f.strip()]
    if len(fields) not in counts:
        want = " or ".join(str(c) for c in counts)
        raise SequenceFormatError(
            path, f"{key}: expected {want} values, got {len(fields)}", line=line_no
        )
    return [parse_float(path, line_no, f, key) for f in fields]


def _word(path: Path, entries: dict[str, tuple[int, str]], key: str) -> tuple[int, str]:
    if key not in entries:
        raise SequenceFormatError(path, f"missing key {key!r}")
    line_no, text = entries[key]
    return line_no, text.strip().strip("'\"").lower()


def read_camera_yaml(path: Path) -> tuple[CameraCalibration, NDArray[np.float64]]:
    """The camera and ``T_BS`` (``body_from_camera``, 4×4) of a EuRoC camera ``sensor.yaml``.

    Raises:
        FileNotFoundError: No such file.
        SequenceFormatError: A missing key, a wrong count, an unknown camera or distortion model.
    """
    entries = parse_sensor_yaml(path)
    line_no, model = _word(path, entries, "camera_model")
    if model != "pinhole":
        raise SequenceFormatError(
            path, f"camera_model {model!r}: only 'pinhole' is read", line=line_no
        )
    w, h = _numbers(path, entries, "resolution", (2,))
    if w != int(w) or h != int(h) or w < 1 or h < 1:
        raise SequenceFormatError(
            path,
            f"resolution must be positive integers, got {w} {h}",
            line=entries["resolution"][0],
        )
    fx, fy, cx, cy = _numbers(path, entries, "intrinsics", (4,))
    line_no, dist = _word(path, entries, "distortion_model")
    if dist in _RADTAN_NAMES:
        coeffs = _numbers(path, entries, "distortion_coefficients", tuple(_RADTAN_BY_COUNT))
        name = _RADTAN_BY_COUNT[len(coeffs)]
    elif dist in _EQUIDISTANT_NAMES:
        coeffs = _numbers(path, entries, "distortion_coefficients", (4,))
        name = "equidistant"
    elif dist in ("none", "pinhole"):
        coeffs, name = [], "none"
    else:
        raise SequenceFormatError(
            path,
            f"distortion_model {dist!r}: expected radial-tangential or equidistant",
            line=line_no,
        )
    if name != "none" and not any(coeffs):
        name, coeffs = "none", []
    try:
        camera = Camera(int(w), int(h), fx, fy, cx, cy, distortion=name, params=coeffs)
    except ValueError as e:
        raise SequenceFormatError(path, str(e), line=entries["intrinsics"][0]) from None
    rows = _numbers(path, entries, "T_BS.data", (16,))
    body_from_camera = np.array(rows, dtype=np.float64).reshape(4, 4)
    if not np.allclose(body_from_camera[3], [0, 0, 0, 1]) or not np.allclose(
        body_from_camera[:3, :3] @ body_from_camera[:3, :3].T, np.eye(3), atol=1e-6
    ):
        raise SequenceFormatError(
            path, "T_BS.data is not a rigid transform", line=entries["T_BS.data"][0]
        )
    output = "none" if name == "none" else "crop"
    return CameraCalibration(camera, output, int(w), int(h)), body_from_camera


def read_euroc_groundtruth(path: Path, body_from_camera: NDArray[np.float64]) -> Trajectory:
    """``state_groundtruth_estimate0/data.csv`` as the camera's camera-to-world trajectory.

    Raises:
        SequenceFormatError: A malformed row (naming the line) or timestamps out of order.
    """
    rows = read_rows(
        path,
        expected="'timestamp_ns, px, py, pz, qw, qx, qy, qz, ...'",
        columns=range(8, 64),
        sep=",",
    )
    lines = [n for n, _ in rows]
    ns = [parse_int(path, n, f[0], "timestamp [ns]") for n, f in rows]
    values = np.array(
        [[parse_float(path, n, v, "pose value") for v in f[1:8]] for n, f in rows], dtype=np.float64
    )
    stamps = stamps_secs_from_ns(ns)
    check_increasing(path, lines, stamps)
    norms = np.linalg.norm(values[:, 3:7], axis=1)
    if np.any(norms < 1e-6):
        i = int(np.argmax(norms < 1e-6))
        raise SequenceFormatError(path, "quaternion has norm ~0", line=lines[i])
    world_from_body = np.tile(np.eye(4), (len(rows), 1, 1))
    quats_xyzw = values[:, [4, 5, 6, 3]] / norms[:, None]
    world_from_body[:, :3, :3] = rotation_matrices_from_quaternions_xyzw(quats_xyzw)
    world_from_body[:, :3, 3] = values[:, :3]
    return trajectory_from_poses(stamps, world_from_body @ body_from_camera)


def read_euroc(root: str | Path, *, camera: str = "cam0") -> Sequence:
    """Opens camera ``camera`` of a EuRoC recording as a :class:`~srvo.data.sequence.Sequence`.

    Raises:
        FileNotFoundError: No ``mav0/<camera>/data.csv`` or ``sensor.yaml``.
        SequenceFormatError: A malformed row or key (naming the file and line), a listed image
            that does not exist, or ground truth that does not overlap the images in time.
    """
    root = Path(root)
    mav = euroc_root(root, camera)
    if mav is None:
        raise FileNotFoundError(f"no mav0/{camera}/data.csv in {root}")
    cam_dir = mav / camera
    calibration, body_from_camera = read_camera_yaml(cam_dir / "sensor.yaml")
    index = cam_dir / "data.csv"
    rows = read_rows(index, expected="'timestamp_ns,filename'", columns=range(2, 3), sep=",")
    lines = [n for n, _ in rows]
    stamps = stamps_secs_from_ns([parse_int(index, n, f[0], "timestamp [ns]") for n, f in rows])
    check_increasing(index, lines, stamps)
    images = ImageFiles(cam_dir / "data", [cam_dir / "data" / f[1] for _, f in rows], index, lines)
    gt_path = mav / _GT_FOLDER / "data.csv"
    groundtruth = None
    if gt_path.exists():
        groundtruth = read_euroc_groundtruth(gt_path, body_from_camera)
        check_overlap(gt_path, stamps, groundtruth)
    times = FrameTimes(np.arange(len(stamps), dtype=np.int64), stamps, None)
    return Sequence.from_parts(
        root,
        layout="euroc",
        images=images,
        calibration=calibration,
        times=times,
        groundtruth=groundtruth,
    )
