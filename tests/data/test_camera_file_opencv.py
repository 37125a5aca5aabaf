"""camera.txt carries the OpenCV models (PlumbBob, Rational) with exact write → read."""

from __future__ import annotations

from pathlib import Path

import pytest

from srvo._srvo import Camera
from srvo.data.camera_file import CameraCalibration, read_camera_file, write_camera_file
from srvo.errors import SequenceFormatError


@pytest.mark.parametrize(
    ("model", "params"),
    [
        ("plumb_bob", [0.2624, -0.9531, -0.0054, 0.0026, 1.1633]),
        ("rational", [0.81, 0.32, 1.2e-3, -2.1e-3, 0.012, 1.15, 0.46, 0.031]),
    ],
)
def test_opencv_models_round_trip(tmp_path: Path, model: str, params: list[float]) -> None:
    cam = Camera(640, 480, 517.3, 516.5, 318.6, 255.3, distortion=model, params=params)
    cal = CameraCalibration(cam, "crop", 640, 480)
    write_camera_file(tmp_path / "camera.txt", cal)
    first = (tmp_path / "camera.txt").read_text().splitlines()[0]
    assert first.split()[0] == {"plumb_bob": "PlumbBob", "rational": "Rational"}[model]
    assert read_camera_file(tmp_path / "camera.txt") == cal


def test_plumb_bob_needs_nine_values(tmp_path: Path) -> None:
    path = tmp_path / "camera.txt"
    path.write_text("PlumbBob 517.3 516.5 318.6 255.3 0.26 -0.95 0 0\n640 480\ncrop\n640 480\n")
    with pytest.raises(SequenceFormatError, match=r"camera.txt:1: model plumbbob expects 9"):
        read_camera_file(path)
