"""camera.txt: parsing rules, exact round trips, and errors that name the line."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from srvo._srvo import Camera
from srvo.data.camera_file import CameraCalibration, read_camera_file, write_camera_file
from srvo.errors import SequenceFormatError

TUM_WIDE = "0.349153 0.436593 0.493140 0.499021 0.933271\n1280 1024\ncrop\n640 480\n"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "camera.txt"
    path.write_text(text)
    return path


def test_tum_relative_fov_uses_the_half_pixel_convention(tmp_path: Path) -> None:
    cal = read_camera_file(write(tmp_path, TUM_WIDE))
    cam = cal.camera
    assert cam.distortion == "fov"
    assert cam.params == [0.933271]
    assert cam.fx == pytest.approx(0.349153 * 1280)
    assert cam.cx == pytest.approx(0.493140 * 1280 - 0.5)
    assert cam.cy == pytest.approx(0.499021 * 1024 - 0.5)
    assert (cal.output, cal.output_width, cal.output_height) == ("crop", 640, 480)


def test_five_values_with_zero_omega_is_a_pinhole(tmp_path: Path) -> None:
    cal = read_camera_file(write(tmp_path, "400 400 319.5 239.5 0\n640 480\nnone\n640 480\n"))
    assert cal.camera.distortion == "none"
    assert cal.camera.fx == 400.0  # absolute: cx > 1


def test_explicit_relative_output(tmp_path: Path) -> None:
    cal = read_camera_file(write(tmp_path, "FOV " + TUM_WIDE.replace("crop", "0.4 0.53 0.5 0.5 0")))
    out = cal.output
    assert isinstance(out, Camera)
    assert out.fx == pytest.approx(0.4 * 640)
    assert out.cy == pytest.approx(0.5 * 480 - 0.5)


@pytest.mark.parametrize(
    ("distortion", "params"),
    [
        ("none", []),
        ("fov", [0.9]),
        ("radtan", [-0.2, 0.05, 1e-3, -2e-3]),
        ("equidistant", [0.01, -0.002, 3e-4, -1e-5]),
    ],
)
def test_write_read_round_trip_is_exact(
    tmp_path: Path, distortion: str, params: list[float]
) -> None:
    cam = Camera(
        752, 480, 458.654321, 457.296789, 367.215, 248.375, distortion=distortion, params=params
    )
    output = "none" if distortion == "none" else Camera(640, 400, 300.1, 300.2, 319.5, 199.5)
    cal = CameraCalibration(
        cam, output, 752 if distortion == "none" else 640, 480 if distortion == "none" else 400
    )
    write_camera_file(tmp_path / "camera.txt", cal)
    assert read_camera_file(tmp_path / "camera.txt") == cal


@pytest.mark.parametrize(
    ("text", "line", "fragment"),
    [
        (
            "1 2 3\n640 480\ncrop\n640 480\n",
            1,
            "expected 5 (FOV/pinhole) or 8 (RadTan) values, got 3",
        ),
        ("RadTan 1 2 3 4 5\n640 480\ncrop\n640 480\n", 1, "model radtan expects 8 values"),
        ("Pinhole 400 400 319.5 239.5 0.2\n640 480\nnone\n640 480\n", 1, "trailing 0"),
        ("400 400 319.5 239.5 0\n640\nnone\n640 480\n", 2, "expected 2 values 'width height'"),
        ("400 400 319.5 239.5 0\n640 480\nsquash\n640 480\n", 3, "'crop', 'full', 'none'"),
        ("400 400 319.5 239.5 0\n640 480\nnone\n320 240\n", 4, "needs the input size"),
        ("400 x 319.5 239.5 0\n640 480\nnone\n640 480\n", 1, "expected 5 numbers"),
        ("-400 400 319.5 239.5 0\n640 480\nnone\n640 480\n", 1, "focal lengths must be positive"),
    ],
)
def test_malformed_lines_name_file_line_and_expectation(
    tmp_path: Path, text: str, line: int, fragment: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(SequenceFormatError, match=re.escape(fragment)) as info:
        read_camera_file(path)
    assert info.value.line == line
    assert f"camera.txt:{line}:" in str(info.value)
    assert isinstance(info.value, ValueError)


def test_too_few_lines_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(SequenceFormatError, match="expected 4 lines"):
        read_camera_file(write(tmp_path, "400 400 319.5 239.5 0\n640 480\n"))
    with pytest.raises(FileNotFoundError, match="nowhere"):
        read_camera_file(tmp_path / "nowhere" / "camera.txt")
