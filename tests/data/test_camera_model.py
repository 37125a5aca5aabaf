"""The low-cost camera model: every stage checked on its own, then the whole pipeline."""

from __future__ import annotations

import hashlib
import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from srvo._srvo import Camera
from srvo.data.camera_model import PRESETS, CameraModel, CameraModelConfig, FrameContext, preset
from srvo.data.camera_model.motion import blur_and_shutter, image_velocity
from srvo.data.camera_model.sensor import (
    exposure_gain,
    inverse_response,
    jpeg_round_trip,
    quantize,
    sensor_noise,
    vignette_factor,
)
from srvo.data.degrade import DegradeConfig, degrade_sequence, plan_resize
from srvo.data.sequence import Sequence


def dot(h: int = 101, w: int = 121, sigma: float = 0.8) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    return (255 * np.exp(-((xx - 60) ** 2 + (yy - 50) ** 2) / (2 * sigma**2))).astype(np.float32)


def moments(image: np.ndarray) -> tuple[float, float, float]:
    yy, xx = np.mgrid[0 : image.shape[0], 0 : image.shape[1]].astype(np.float64)
    m = image.astype(np.float64) / image.sum()
    cx = float((m * xx).sum())
    return cx, float((m * yy).sum()), float((m * (xx - cx) ** 2).sum())


def test_blur_length_follows_the_velocity() -> None:
    image = dot()
    velocity = np.zeros((*image.shape, 2), np.float32)
    velocity[..., 0] = 1200.0  # px/s
    exposure = 0.02  # 24 px of motion
    blurred = blur_and_shutter(image, velocity, exposure_secs=exposure, readout_secs=0.0)
    cx0, cy0, var0 = moments(image)
    cx1, cy1, var1 = moments(blurred)
    length = 1200.0 * exposure
    assert abs(cx1 - cx0) < 0.05 and abs(cy1 - cy0) < 0.05  # centred on the reference instant
    # A uniform streak of length L adds L²/12 to the variance along the motion.
    assert var1 - var0 == pytest.approx(length**2 / 12, rel=0.03)


def test_rolling_shutter_shifts_each_row_by_its_readout_time() -> None:
    h, w = 60, 200
    image = np.zeros((h, w), np.float32)
    image[:, 100] = 255.0
    velocity = np.zeros((h, w, 2), np.float32)
    velocity[..., 0] = 500.0
    readout = 0.03
    sheared = blur_and_shutter(image, velocity, exposure_secs=0.0, readout_secs=readout)
    xs = np.arange(w, dtype=np.float64)
    for row in (0, 29, 59):
        centroid = float((sheared[row] * xs).sum() / sheared[row].sum())
        tau = (row - (h - 1) / 2) / h * readout
        assert centroid == pytest.approx(100 + 500.0 * tau, abs=0.02)


def test_image_velocity_of_a_translating_camera_before_a_plane() -> None:
    camera = Camera(160, 120, 100.0, 100.0, 79.5, 59.5)
    depth = np.full((120, 160), 4.0, np.float32)
    speed, dt = 0.8, 1 / 30  # m/s along camera x
    before, now, after = np.eye(4), np.eye(4), np.eye(4)
    before[0, 3], after[0, 3] = -speed * dt / 2, speed * dt / 2
    velocity = image_velocity(camera, depth, now, before, after, dt)
    # A camera moving right sees the plane move left at f·V/Z px/s.
    assert np.allclose(velocity[..., 0], -100.0 * speed / 4.0, rtol=1e-4)  # float32 planes
    assert np.allclose(velocity[..., 1], 0.0, atol=1e-3)


def test_vignetting_and_exposure_factors_are_exact() -> None:
    w, h, v = 64, 48, 0.3
    factor = vignette_factor(w, h, v)
    r2 = ((np.arange(w) - 31.5)[None, :] ** 2 + (np.arange(h) - 23.5)[:, None] ** 2) / (
        0.5 * math.hypot(w, h)
    ) ** 2
    assert np.allclose(factor, 1 - v * r2, atol=1e-7)
    rng = np.random.default_rng(0)
    gain = exposure_gain(1.3, drift_stops=0.5, period_secs=6.0, phase=0.2, jitter=0.0, rng=rng)
    assert gain == pytest.approx(2 ** (0.5 * math.sin(2 * math.pi * 1.3 / 6.0 + 0.2)), rel=1e-12)
    # Through the pipeline: a flat frame comes out as round(level · V · gain).
    config = CameraModelConfig(vignette=v, exposure_drift_stops=0.5, exposure_period_secs=6.0)
    model = CameraModel(config, plan_resize(w, h, w, h), seed=4, base_exposure_ms=10.0)
    ctx = FrameContext(7, 1.3)
    out, exposure_ms = model.apply(np.full((h, w), 120, np.uint8), ctx)
    expected_gain = model.gain(ctx)
    assert exposure_ms == pytest.approx(10.0 * expected_gain, rel=1e-12)
    assert np.array_equal(
        out, np.rint(np.clip(120 * factor * np.float32(expected_gain), 0, 255)).astype(np.uint8)
    )


def test_noise_has_the_requested_variance() -> None:
    flat = np.full((512, 512), 100.0, np.float32)
    full_well, read = 4000.0, 1.5
    noisy = sensor_noise(
        flat, full_well_electrons=full_well, read_noise_dn=read, rng=np.random.default_rng(1)
    )
    expected = 100.0 * 255.0 / full_well + read**2
    assert float(noisy.mean()) == pytest.approx(100.0, abs=0.05)
    assert float(noisy.var()) == pytest.approx(expected, rel=0.03)
    # Dark pixels take exact Poisson draws: at 0.5 DN the mean and variance still match.
    dark = sensor_noise(
        np.full((512, 512), 0.5, np.float32),
        full_well_electrons=full_well,
        read_noise_dn=0.0,
        rng=np.random.default_rng(2),
    )
    assert float(dark.mean()) == pytest.approx(0.5, rel=0.03)
    assert float(dark.var()) == pytest.approx(0.5 * 255 / full_well, rel=0.05)


def test_response_and_its_inverse_agree() -> None:
    g = inverse_response(2.2)
    levels = np.arange(256, dtype=np.float32)
    assert np.all(np.diff(g) > 0)
    # quantize applies the response; the inverse response maps its output back to irradiance.
    back = g[quantize(levels, 2.2)]
    assert np.abs(back - levels).max() < 2.5  # 8-bit rounding in the compressed shadows


def test_jpeg_round_trips() -> None:
    image = np.asarray(
        cv2.GaussianBlur(np.random.default_rng(3).uniform(0, 255, (96, 128)), (0, 0), 2), np.uint8
    )
    q95, q40 = jpeg_round_trip(image, 95), jpeg_round_trip(image, 40)
    assert q95.shape == image.shape and q95.dtype == np.uint8
    assert np.array_equal(q95, jpeg_round_trip(image, 95))  # deterministic
    err95 = np.abs(q95.astype(int) - image).mean()
    err40 = np.abs(q40.astype(int) - image).mean()
    assert err95 < 1.0 < err40


@pytest.mark.parametrize("name", list(PRESETS))
def test_impulse_fraction_is_exact_after_every_other_stage(name: str) -> None:
    config = preset(name).replace(exposure_ms=0.0, readout_ms=0.0)  # no velocity needed here
    source = np.full((60, 80), 128, np.uint8)
    plan = plan_resize(80, 60, 40, 30)
    with_sp, _ = CameraModel(config.replace(salt_pepper=0.01), plan, seed=5).apply(
        source, FrameContext(3, 0.5)
    )
    without, _ = CameraModel(config.replace(salt_pepper=0.0), plan, seed=5).apply(
        source, FrameContext(3, 0.5)
    )
    changed = with_sp != without
    assert int(changed.sum()) == round(0.01 * 40 * 30)
    assert set(np.unique(with_sp[changed]).tolist()) <= {0, 255}


def test_presets_validate_and_increase_in_severity() -> None:
    for config in PRESETS.values():
        config.validate()
    mild, moderate, severe = preset("mild"), preset("moderate"), preset("severe")
    for field in ("exposure_ms", "vignette", "exposure_drift_stops", "read_noise_dn"):
        assert getattr(mild, field) < getattr(moderate, field) < getattr(severe, field)
    assert mild.jpeg_quality > moderate.jpeg_quality > severe.jpeg_quality
    with pytest.raises(ValueError, match="unknown camera preset"):
        preset("potato")
    with pytest.raises(ValueError, match="jpeg_quality"):
        preset("mild").replace(jpeg_quality=101)


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


def test_mild_sequence_is_deterministic_and_recorded(room_sequence: Path, tmp_path: Path) -> None:
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    degrade_sequence(room_sequence, a, DegradeConfig(80, 60, seed=2, camera="mild"))
    degrade_sequence(room_sequence, b, DegradeConfig(80, 60, seed=2, camera="mild"))
    degrade_sequence(room_sequence, c, DegradeConfig(80, 60, seed=3, camera="mild"))
    assert _digest(a / "images") == _digest(b / "images") != _digest(c / "images")
    seq = Sequence(a)
    assert seq.photometric.vignette is not None and seq.photometric.vignette.shape == (60, 80)
    assert seq.photometric.inverse_response is not None
    assert np.allclose(
        seq.photometric.inverse_response, inverse_response(preset("mild").response_gamma), atol=1e-3
    )
    assert seq.exposures_ms is not None and np.ptp(seq.exposures_ms) > 0
    severe = tmp_path / "severe"
    degrade_sequence(room_sequence, severe, DegradeConfig(80, 60, camera="severe"))
    assert Sequence(severe).exposures_ms is None  # severe reports no exposure, like cheap cameras


def test_motion_stages_need_depth_and_poses(room_sequence: Path, tmp_path: Path) -> None:
    no_depth = tmp_path / "nodepth"
    shutil.copytree(room_sequence, no_depth)
    shutil.rmtree(no_depth / "depth")
    with pytest.raises(ValueError, match="needs depth maps"):
        degrade_sequence(no_depth, tmp_path / "o1", DegradeConfig(80, 60, camera="mild"))
    (no_depth / "groundtruth.txt").unlink()
    with pytest.raises(ValueError, match="needs ground-truth poses"):
        degrade_sequence(no_depth, tmp_path / "o2", DegradeConfig(80, 60, camera="mild"))
    # Presets without motion stages work without either.
    degrade_sequence(no_depth, tmp_path / "o3", DegradeConfig(80, 60, camera="vignette"))
