"""Degradations: exact noise fraction, the resampling kernels, intrinsics under resizing."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from srvo._srvo import Camera
from srvo.data.degrade import DegradeConfig, degrade_sequence, plan_resize, salt_and_pepper
from srvo.data.resize import bicubic_resize
from srvo.data.sequence import Sequence


@pytest.mark.parametrize("fraction", [0.0, 0.004, 0.01, 0.5])
def test_salt_and_pepper_hits_an_exact_fraction(rng: np.random.Generator, fraction: float) -> None:
    image = np.full((240, 320), 128, dtype=np.uint8)
    noisy, mask = salt_and_pepper(image, fraction, rng)
    count = round(fraction * image.size)
    assert int(mask.sum()) == count
    assert int((noisy == 0).sum()) == count // 2
    assert int((noisy == 255).sum()) == count - count // 2
    assert np.array_equal(noisy[~mask], image[~mask])
    assert image[0, 0] == 128  # input untouched


def test_salt_and_pepper_is_seeded_and_validated() -> None:
    image = np.zeros((50, 60), np.uint8)
    a, _ = salt_and_pepper(image, 0.1, np.random.default_rng(4))
    b, _ = salt_and_pepper(image, 0.1, np.random.default_rng(4))
    c, _ = salt_and_pepper(image, 0.1, np.random.default_rng(5))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        salt_and_pepper(image, 1.5, np.random.default_rng(0))
    with pytest.raises(ValueError, match="uint8"):
        salt_and_pepper(image.astype(np.float32), 0.1, np.random.default_rng(0))  # type: ignore[arg-type]


@pytest.mark.parametrize(("w", "h"), [(704, 528), (320, 240), (192, 144), (101, 77)])
def test_antialiased_downscale_matches_pil_bicubic(
    rng: np.random.Generator, w: int, h: int
) -> None:
    image = rng.uniform(0, 255, (480, 640)).astype(np.float32)
    image = cv2.GaussianBlur(image, (0, 0), 1.0)
    ours = bicubic_resize(image, w, h) if w < 640 else bicubic_resize(image[:, :], w, h)
    if w >= 640:  # upscale: OpenCV's cubic
        assert np.array_equal(ours, cv2.resize(image, (w, h), interpolation=cv2.INTER_CUBIC))
        return
    pil = np.asarray(Image.fromarray(image, mode="F").resize((w, h), Image.Resampling.BICUBIC))
    assert np.abs(ours - pil).max() < 1e-3


def test_antialiasing_suppresses_aliasing() -> None:
    stripes = np.tile(np.array([0, 255], np.float32), (100, 100))  # Nyquist-rate stripes
    smooth = bicubic_resize(stripes, 55, 45)
    aliased = bicubic_resize(stripes, 55, 45, antialias=False)
    assert smooth.std() < 5.0 < aliased.std()


def test_crop_rule_for_tum_to_paper_size() -> None:
    plan = plan_resize(1280, 1024, 704, 528, "crop")
    assert (plan.left, plan.top, plan.crop_width, plan.crop_height) == (0, 32, 1280, 960)
    assert plan.scale_x == plan.scale_y == pytest.approx(0.55)
    stretch = plan_resize(1280, 1024, 704, 528, "stretch")
    assert (stretch.crop_width, stretch.crop_height) == (1280, 1024)
    with pytest.raises(ValueError, match="aspect"):
        plan_resize(1280, 1024, 704, 528, "squash")


@pytest.mark.parametrize("aspect", ["crop", "stretch"])
@pytest.mark.parametrize(("w", "h"), [(704, 528), (320, 240), (192, 144)])
def test_a_point_projects_to_the_same_place_at_both_resolutions(
    aspect: str, w: int, h: int
) -> None:
    camera = Camera(1280, 1024, 446.9, 447.1, 630.7, 510.5)
    plan = plan_resize(1280, 1024, w, h, aspect)
    small = plan.camera(camera)
    points = np.random.default_rng(2).uniform([-1, -1, 1], [1, 1, 4], (50, 3))
    big_px, small_px = camera.project(points), small.project(points)
    # Pixel edges scale: (x_small + 0.5) = (x_big - left + 0.5) * s.
    expected_x = (big_px[:, 0] - plan.left + 0.5) * plan.scale_x - 0.5
    expected_y = (big_px[:, 1] - plan.top + 0.5) * plan.scale_y - 0.5
    assert np.abs(small_px[:, 0] - expected_x).max() < 1e-6
    assert np.abs(small_px[:, 1] - expected_y).max() < 1e-6


def test_resampling_agrees_with_the_scaled_intrinsics() -> None:
    """A bright dot rendered at a projected point stays at the projection after downscaling."""
    camera = Camera(640, 480, 500.0, 500.0, 319.5, 239.5)
    point = np.array([[0.123, -0.071, 2.0]])
    u, v = camera.project(point)[0]
    yy, xx = np.mgrid[0:480, 0:640]
    blob = np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * 6.0**2)).astype(np.float32)
    plan = plan_resize(640, 480, 320, 240)
    small = plan.apply(blob)
    su, sv = plan.camera(camera).project(point)[0]
    ys, xs = np.mgrid[0:240, 0:320]
    cu, cv = float((small * xs).sum() / small.sum()), float((small * ys).sum() / small.sum())
    assert abs(cu - su) < 0.02 and abs(cv - sv) < 0.02


def test_degrade_sequence_carries_everything_over(fov_sequence: Path, tmp_path: Path) -> None:
    out = tmp_path / "deg"
    summary = degrade_sequence(fov_sequence, out, DegradeConfig(160, 120, noise=0.004, seed=3))
    src, dst = Sequence(fov_sequence), Sequence(out)
    assert summary.frames == len(dst) == len(src)
    assert np.array_equal(src.timestamps_secs, dst.timestamps_secs)
    assert src.exposures_ms is not None and dst.exposures_ms is not None
    assert np.array_equal(src.exposures_ms, dst.exposures_ms)
    assert (out / "groundtruth.txt").read_text() == (fov_sequence / "groundtruth.txt").read_text()
    assert dst.photometric.vignette is not None and dst.photometric.vignette.shape == (120, 160)
    assert dst.calibration.camera.distortion == "fov"
    assert dst.calibration.output == "crop"
    frame = dst.frame(0)
    assert frame.shape == (120, 160)
    record = json.loads((out / "degrade.json").read_text())
    assert record["noise"] == 0.004 and record["crop"]["crop_height"] == 240
    again = tmp_path / "again"
    degrade_sequence(fov_sequence, again, DegradeConfig(160, 120, noise=0.004, seed=3))
    for i in range(len(dst)):
        assert np.array_equal(Sequence(again).frame(i), dst.frame(i))
