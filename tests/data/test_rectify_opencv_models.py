"""The OpenCV camera models (plumb-bob with k3, rational, equidistant/fisheye) rectify exactly
as OpenCV does: every pixel of the remap table within 1e-3 px of cv2's."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from srvo._srvo import Camera, Rectifier

TOLERANCE_PX = 1e-3

# TUM RGB-D fr1's colour camera: k3 = 1.1633, which the 4-parameter RadTan cannot express.
FR1 = (640, 480, 517.3, 516.5, 318.6, 255.3)
FR1_DIST = [0.2624, -0.9531, -0.0054, 0.0026, 1.1633]
# A rational lens (k4..k6 != 0), the kind cv2.calibrateCamera(CALIB_RATIONAL_MODEL) returns.
RATIONAL_DIST = [0.81, 0.32, 1.2e-3, -2.1e-3, 0.012, 1.15, 0.46, 0.031]
# EuRoC-like fisheye (Kannala–Brandt / cv2.fisheye) coefficients on a 752x480 sensor.
FISHEYE = (752, 480, 350.0, 349.0, 375.2, 241.8)
FISHEYE_DIST = [-0.0125, 0.0432, -0.0512, 0.0213]


def _k(cam: Camera) -> np.ndarray:
    return np.asarray(cam.k_matrix(), dtype=np.float64)


def _max_error(ours: np.ndarray, map_x: np.ndarray, map_y: np.ndarray) -> float:
    assert ours.shape[:2] == map_x.shape == map_y.shape
    assert np.isfinite(ours).all() and np.isfinite(map_x).all()
    return float(max(np.abs(ours[..., 0] - map_x).max(), np.abs(ours[..., 1] - map_y).max()))


@pytest.mark.parametrize("output", ["crop", "full"])
@pytest.mark.parametrize(
    ("model", "params"), [("plumb_bob", FR1_DIST), ("rational", RATIONAL_DIST)]
)
def test_opencv_radial_models_match_init_undistort_rectify_map(
    model: str, params: list[float], output: str
) -> None:
    cam = Camera(*FR1, distortion=model, params=params)
    rect = Rectifier(cam, output, 640, 480)
    map_x, map_y = cv2.initUndistortRectifyMap(
        _k(cam), np.array(params), np.eye(3), _k(rect.output), (640, 480), cv2.CV_32FC1
    )
    assert _max_error(rect.remap(), map_x, map_y) < TOLERANCE_PX


def test_k3_matters() -> None:
    """Dropping k3 (what RadTan would do) moves the corners by pixels, not by 1e-3."""
    with_k3 = Rectifier(Camera(*FR1, distortion="plumb_bob", params=FR1_DIST), "crop", 640, 480)
    out = with_k3.output
    map_x, map_y = cv2.initUndistortRectifyMap(
        _k(with_k3.input),
        np.array([*FR1_DIST[:4], 0.0]),
        np.eye(3),
        _k(out),
        (640, 480),
        cv2.CV_32FC1,
    )
    assert _max_error(with_k3.remap(), map_x, map_y) > 1.0


@pytest.mark.parametrize("output", ["crop", "full"])
def test_equidistant_matches_cv2_fisheye(output: str) -> None:
    cam = Camera(*FISHEYE, distortion="equidistant", params=FISHEYE_DIST)
    rect = Rectifier(cam, output, 640, 400)
    map_x, map_y = cv2.fisheye.initUndistortRectifyMap(
        _k(cam), np.array(FISHEYE_DIST), np.eye(3), _k(rect.output), (640, 400), cv2.CV_32FC1
    )
    assert _max_error(rect.remap(), map_x, map_y) < TOLERANCE_PX


def test_plumb_bob_projection_matches_cv2_project_points(rng: np.random.Generator) -> None:
    cam = Camera(*FR1, distortion="plumb_bob", params=FR1_DIST)
    points = np.column_stack([rng.uniform(-0.6, 0.6, (200, 2)), np.ones(200)]) * rng.uniform(
        0.5, 4.0, (200, 1)
    )
    ref, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), _k(cam), np.array(FR1_DIST))
    assert np.abs(cam.project(points) - ref[:, 0, :]).max() < 1e-9
    # And undistortion inverts it.
    xy = points[:, :2] / points[:, 2:]
    assert np.abs(cam.normalized_from_pixel(cam.pixel_from_normalized(xy)) - xy).max() < 1e-9


def test_parameter_counts_are_checked() -> None:
    with pytest.raises(ValueError, match="'plumb_bob' takes 5 parameters, got 4"):
        Camera(*FR1, distortion="plumb_bob", params=FR1_DIST[:4])
    with pytest.raises(ValueError, match="'rational' takes 8 parameters"):
        Camera(*FR1, distortion="rational", params=FR1_DIST)
    cam = Camera(*FR1, distortion="rational", params=RATIONAL_DIST)
    assert cam.distortion == "rational" and cam.params == RATIONAL_DIST
