"""Rectification agrees with OpenCV (RadTan) and with the analytic FOV model."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from srvo._srvo import Camera, Rectifier


def output_grid(out: Camera) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(
        np.arange(out.width, dtype=np.float64), np.arange(out.height, dtype=np.float64)
    )
    return (u - out.cx) / out.fx, (v - out.cy) / out.fy


def test_radtan_remap_matches_opencv() -> None:
    k1, k2, p1, p2 = -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05
    cam = Camera(
        752, 480, 458.654, 457.296, 367.215, 248.375, distortion="radtan", params=[k1, k2, p1, p2]
    )
    rect = Rectifier(cam, "crop", 640, 400)
    out = rect.output
    k_in = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]])
    k_out = out.k_matrix()
    # OpenCV's pixel centres are at integers too, so the conventions agree without shifts.
    map_x, map_y = cv2.initUndistortRectifyMap(
        k_in, np.array([k1, k2, p1, p2]), np.eye(3), k_out, (640, 400), cv2.CV_32FC1
    )
    ours = rect.remap()
    assert ours.shape == (400, 640, 2)
    assert np.abs(ours[..., 0] - map_x).max() < 2e-3
    assert np.abs(ours[..., 1] - map_y).max() < 2e-3
    # And the image itself matches cv2.remap's bilinear sampling of the same table.
    raw = (np.random.default_rng(0).uniform(0, 255, (480, 752))).astype(np.float32)
    ref = cv2.remap(
        raw, ours[..., 0], ours[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
    )
    assert np.abs(rect.rectify(raw) - ref).max() < 0.05


def test_fov_remap_matches_the_analytic_model() -> None:
    omega = 0.933271
    cam = Camera(
        1280,
        1024,
        0.349153 * 1280,
        0.436593 * 1024,
        0.49314 * 1280 - 0.5,
        0.499021 * 1024 - 0.5,
        distortion="fov",
        params=[omega],
    )
    rect = Rectifier(cam, "crop", 640, 480)
    x, y = output_grid(rect.output)
    r = np.hypot(x, y)
    factor = np.arctan(r * 2 * math.tan(omega / 2)) / (omega * r)
    expected_u = cam.fx * factor * x + cam.cx
    expected_v = cam.fy * factor * y + cam.cy
    ours = rect.remap()
    assert np.abs(ours[..., 0] - expected_u).max() < 1e-3
    assert np.abs(ours[..., 1] - expected_v).max() < 1e-3
    # crop: every output pixel samples inside the raw image.
    assert ours[..., 0].min() >= 0 and ours[..., 0].max() <= 1279
    assert ours[..., 1].min() >= 0 and ours[..., 1].max() <= 1023


def test_full_keeps_the_field_of_view_with_black_borders() -> None:
    cam = Camera(640, 480, 300, 300, 319.5, 239.5, distortion="radtan", params=[-0.3, 0.08, 0, 0])
    crop, full = Rectifier(cam, "crop", 640, 480), Rectifier(cam, "full", 640, 480)
    assert full.output.fx < crop.output.fx
    image = full.rectify(np.full((480, 640), 100, dtype=np.uint8))
    assert image[0, 0] == 0.0 and image[240, 320] == pytest.approx(100.0)


def test_undistort_inverts_distort() -> None:
    cam = Camera(
        640, 480, 300, 300, 319.5, 239.5, distortion="radtan", params=[-0.3, 0.08, 1e-3, -1e-3]
    )
    xy = np.random.default_rng(1).uniform(-0.6, 0.6, (100, 2))
    back = cam.normalized_from_pixel(cam.pixel_from_normalized(xy))
    assert np.abs(back - xy).max() < 1e-9


def test_bad_images_are_value_errors() -> None:
    rect = Rectifier(Camera(64, 48, 50, 50, 31.5, 23.5), "none", 64, 48)
    with pytest.raises(
        ValueError, match=r"expected \(48, 64\) float32 or uint8 image, got shape \[48, 63\]"
    ):
        rect.rectify(np.zeros((48, 63), np.float32))
    with pytest.raises(ValueError, match="float64"):
        rect.rectify(np.zeros((48, 64), np.float64))
    with pytest.raises(ValueError, match="C-contiguous"):
        rect.rectify(np.zeros((64, 48), np.float32).T)
    with pytest.raises(ValueError, match="output must be"):
        Rectifier(Camera(64, 48, 50, 50, 31.5, 23.5), "squash", 64, 48)
